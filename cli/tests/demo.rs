//! `tipguard demo`: three processes over shared memory replay the shipped near tip-over to
//! the shipped model; the controller is stopped before the closest approach, and the live
//! run equals the offline run of the same tick code.

use std::process::Command;

#[test]
fn the_demo_stops_the_rover_before_the_closest_approach_and_live_equals_offline() {
    let dir = std::env::temp_dir().join(format!("tipguard-demo-test-{}", std::process::id()));
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = Command::new(env!("CARGO_BIN_EXE_tipguard"))
        .current_dir(root)
        .args(["demo", "--speed", "10", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("tip-over risk onset"), "{stdout}");
    let stop = stdout
        .lines()
        .find(|l| l.trim_start().starts_with("emergency_stop  "))
        .unwrap_or_else(|| panic!("no stop lead time in {stdout}"));
    let lead: f64 = stop
        .split_whitespace()
        .nth(1)
        .and_then(|s| s.trim_end_matches('s').parse().ok())
        .unwrap_or(f64::NAN);
    assert!(
        lead > 0.0,
        "the stop came {lead} s before the closest approach: {stop}"
    );
    assert!(
        stdout.contains("live commands for 4500 of 4500 samples; 4500 equal the offline run"),
        "{stdout}"
    );
    assert!(
        stdout.contains("emergency_stop (sample) cause"),
        "the controller never stopped: {stdout}"
    );
    assert!(dir.join("demo.png").exists());
    std::fs::remove_dir_all(&dir).ok();
}
