//! Whether the Python peer tests can run here: without `python3` importing iceoryx2 (and
//! without `TIPGUARD_REQUIRE_PYTHON=1`, which CI sets) they are compiled `#[ignore]`, so
//! `cargo test` reports them as ignored, with the reason, instead of as passed.
//!
//! Cargo re-runs this only when the variable changes: after installing the module
//! (`pip install iceoryx2==0.10.0`), `touch ipc/build.rs` to run them.

use std::process::Command;

fn main() {
    println!("cargo::rerun-if-changed=build.rs");
    println!("cargo::rerun-if-env-changed=TIPGUARD_REQUIRE_PYTHON");
    println!("cargo::rustc-check-cfg=cfg(tipguard_no_python)");
    let required = std::env::var_os("TIPGUARD_REQUIRE_PYTHON").is_some_and(|v| v == "1");
    let available = Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !required && !available {
        println!("cargo::rustc-cfg=tipguard_no_python");
        println!(
            "cargo::warning=python3 cannot import iceoryx2: the Python peer tests are ignored \
             (pip install iceoryx2==0.10.0, then touch ipc/build.rs)"
        );
    }
}
