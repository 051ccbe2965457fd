//! The gate builds for a motor microcontroller: `thumbv7em-none-eabihf` (Cortex-M4F), which
//! has no `std` and no allocator, so a `std` or `alloc` use anywhere in the crate fails this
//! test. `.ci/run` installs the target (`rustup target add thumbv7em-none-eabihf`); without
//! it this test fails and says how to install it, never passes unchecked.

use std::process::Command;

const TARGET: &str = "thumbv7em-none-eabihf";

#[test]
fn the_gate_builds_for_a_bare_metal_microcontroller() {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".to_owned());
    let target_dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("gate-no-std");
    let output = Command::new(cargo)
        .args([
            "build",
            "--quiet",
            "--offline",
            "-p",
            "tipguard-gate",
            "--target",
            TARGET,
        ])
        .env("CARGO_TARGET_DIR", &target_dir)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("run cargo");
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "cargo build -p tipguard-gate --target {TARGET} failed (install the target with \
         `rustup target add {TARGET}`):\n{stderr}"
    );
}
