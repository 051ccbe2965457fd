//! `tipguard demo`: three processes over shared memory, and the live run equals the offline one.

use std::process::Command;

#[test]
fn the_demo_runs_the_system_and_the_live_run_equals_the_offline_run() {
    let dir = std::env::temp_dir().join(format!("tipguard-demo-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    // The golden fixture's paper-sized model stands in for a trained one: the plumbing and
    // the live-offline agreement do not depend on the weights.
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../lstm_kernel/tests/fixtures/golden_paper.json"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture).unwrap()).unwrap();
    let model = dir.join("model.json");
    std::fs::write(&model, v["model"].to_string()).unwrap();
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = Command::new(env!("CARGO_BIN_EXE_tipguard"))
        .current_dir(root)
        .args(["demo", "--speed", "10", "--model"])
        .arg(&model)
        .arg("--out")
        .arg(dir.join("out"))
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("tip-over risk onset"), "{stdout}");
    assert!(
        stdout.contains("live commands for 4500 of 4500 samples; 4500 equal the offline run"),
        "{stdout}"
    );
    assert!(stdout.contains("controller: listening"), "{stdout}");
    assert!(dir.join("out/demo.png").exists());
    std::fs::remove_dir_all(&dir).ok();
}
