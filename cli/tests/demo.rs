//! `tipguard demo`: three processes over shared memory replay the shipped near tip-over to
//! the shipped model; the controller is stopped before the closest approach, and the live
//! run equals the offline run of the same tick code.

use std::process::Command;

/// Runs `tipguard demo --speed 10` from the repository root with `extra` arguments into a
/// fresh folder named `name`; its standard output, after checking that it succeeded.
fn demo(name: &str, extra: &[&str]) -> (String, std::path::PathBuf) {
    let dir = std::env::temp_dir().join(format!("tipguard-{name}-{}", std::process::id()));
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/..");
    let out = Command::new(env!("CARGO_BIN_EXE_tipguard"))
        .current_dir(root)
        .args(["demo", "--speed", "10", "--out"])
        .arg(&dir)
        .args(extra)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (stdout, dir)
}

#[test]
fn the_demo_stops_the_rover_before_the_closest_approach_and_live_equals_offline() {
    let (stdout, dir) = demo("demo-test", &[]);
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

/// Issue 13 item 6: the second shipped demo trial, a held-out slide across a loose slope into a
/// curb, is the one the learned detector leads: its stop (cause bits of the forecast residuals,
/// no TILT) comes seconds before the point of no return, and the tilt guard joins only after
/// it, too late to have stopped the rover by itself.
#[test]
fn on_the_second_demo_trial_the_learned_detector_stops_first_and_in_time() {
    let (stdout, dir) = demo(
        "demo2-test",
        &["--trial", "models/demo/tip_over_slip_cross_slope_s1001.csv"],
    );
    // Timeline lines: "   6.09  emergency_stop   ACCEL_Y|GYRO_Z|MSE|MAE".
    let timeline: Vec<(f64, &str, &str)> = stdout
        .lines()
        .filter_map(|l| {
            let mut f = l.split_whitespace();
            let t = f.next()?.parse().ok()?;
            Some((t, f.next()?, f.next()?))
        })
        .collect();
    let (stop_s, _, cause) = *timeline
        .iter()
        .find(|(_, level, _)| *level == "emergency_stop")
        .unwrap_or_else(|| panic!("no stop in {stdout}"));
    assert!(
        !cause.contains("TILT") && (cause.contains("MSE") || cause.contains("MAE")),
        "the first stop's cause is {cause}: {stdout}"
    );
    let tilt_stop_s = timeline
        .iter()
        .find(|(_, level, cause)| *level == "emergency_stop" && cause.contains("TILT"))
        .map(|(t, _, _)| *t);
    let no_return_s = timeline
        .iter()
        .find(|(_, level, cause)| *level == "point" && cause.starts_with("of"))
        .map(|(t, _, _)| *t)
        .unwrap_or_else(|| panic!("no point of no return in {stdout}"));
    assert!(
        stop_s + 1.0 < no_return_s,
        "stop {stop_s} s, no return {no_return_s} s"
    );
    assert!(
        tilt_stop_s.is_none_or(|t| t > no_return_s),
        "the tilt guard stopped at {tilt_stop_s:?} s, no return at {no_return_s} s"
    );
    assert!(
        stdout.contains("live commands for 1316 of 1316 samples; 1316 equal the offline run"),
        "{stdout}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
