//! `tipguard geometry` as a rover team runs it: simulated tilt-table tests of a rover whose
//! centre of mass sits off centre, measured into a profile the tilt guard then judges by.

use std::path::Path;
use std::process::{Command, Output};

use tipguard_profile::{RoverProfile, TipDirection};
use tipguard_tests::TempDir;

fn tipguard(args: &[&str], paths: &[&Path]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_tipguard"))
        .args(args)
        .args(paths)
        .output()
        .unwrap()
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout.clone()).unwrap()
}

#[test]
fn tilt_tests_become_a_profile_whose_guard_stops_before_the_rover_tips() {
    let dir = TempDir::new("geometry");
    let profile = dir.path().join("offset.toml");
    let text = tipguard_profile::ASGUARD_TOML.replace(
        "chassis_com_offset_m = [0.0, 0.0]",
        "chassis_com_offset_m = [0.04, -0.03]",
    );
    assert_ne!(text, tipguard_profile::ASGUARD_TOML);
    std::fs::write(&profile, text).unwrap();
    let tests = dir.path().join("tests");
    let printed = ok(&tipguard(
        &["simulate", "--tilt-test", "--seed", "4", "--profile"],
        &[&profile, Path::new("--out"), &tests],
    ));
    // The physics' own tip angle of each side, as the simulator printed it.
    let truth = |side: TipDirection| -> f64 {
        let line = printed
            .lines()
            .find(|l| l.contains(&format!("tips {side} at")))
            .unwrap();
        let at = line.split(" at ").nth(1).unwrap();
        at.split(' ').next().unwrap().parse().unwrap()
    };
    let recordings: Vec<_> = TipDirection::ALL
        .iter()
        .map(|s| tests.join(format!("tilt_{s}.csv")))
        .collect();
    let measured = dir.path().join("measured.toml");
    let json = dir.path().join("geometry.json");
    let mut paths: Vec<&Path> = recordings.iter().map(|p| p.as_path()).collect();
    paths.extend([
        Path::new("--profile"),
        &profile,
        Path::new("--profile-out"),
        &measured,
        Path::new("--json"),
        &json,
    ]);
    let report = ok(&tipguard(&["geometry"], &paths));
    assert!(report.contains("the tilt guard judges by"), "{report}");
    let written = RoverProfile::load(&measured).unwrap();
    let m = written.measured_geometry.clone().unwrap();
    assert!(m.source.contains("4 tilt tests"), "{}", m.source);
    assert!(m.com_forward_m > 0.015 && m.com_left_m < -0.01, "{m:?}");
    // Everything else is the profile's, comments included.
    let original = RoverProfile::load(&profile).unwrap();
    assert_eq!(written.rover, original.rover);
    assert!(
        std::fs::read_to_string(&measured)
            .unwrap()
            .contains("# The AsguardIV-like rover")
    );
    // The guard's angles are below the physics' on every side.
    let judged = written.guard_tip_angles();
    for side in TipDirection::ALL {
        assert!(
            side.of(&judged).to_degrees() < truth(side),
            "{side}: {} against {}",
            side.of(&judged).to_degrees(),
            truth(side)
        );
    }
    let value: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(value["tests"].as_array().unwrap().len(), 4);
    // Measuring again into the same file is refused, and the file is kept.
    let before = std::fs::read(&measured).unwrap();
    let again = tipguard(&["geometry"], &paths);
    assert!(!again.status.success());
    assert!(String::from_utf8_lossy(&again.stderr).contains("exists"));
    assert_eq!(std::fs::read(&measured).unwrap(), before);
    // A profile measured already is measured again: its table is replaced, not doubled.
    let remeasured = dir.path().join("remeasured.toml");
    let mut paths: Vec<&Path> = recordings.iter().map(|p| p.as_path()).collect();
    paths.extend([
        Path::new("--profile"),
        &measured,
        Path::new("--profile-out"),
        &remeasured,
    ]);
    ok(&tipguard(&["geometry"], &paths));
    let text = std::fs::read_to_string(&remeasured).unwrap();
    assert_eq!(text.matches("[measured_geometry]").count(), 1, "{text}");
    assert_eq!(
        RoverProfile::load(&remeasured).unwrap().measured_geometry,
        Some(m)
    );
}

#[test]
fn a_recording_that_is_no_tilt_test_or_an_unpaired_side_is_refused_by_name() {
    let dir = TempDir::new("geometry-refused");
    let drive = dir.path().join("drive");
    ok(&tipguard(
        &["simulate", "--scenario", "flat", "--no-picture", "--out"],
        &[&drive],
    ));
    let csv = drive.join("flat_s1.csv");
    let rover = tipguard_tests::root().join("profiles/asguard.toml");
    let out = tipguard(&["geometry", "--profile"], &[&rover, &csv]);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("flat_s1.csv"), "{err}");
    let tests = dir.path().join("tests");
    ok(&tipguard(&["simulate", "--tilt-test", "--out"], &[&tests]));
    let out = tipguard(
        &["geometry", "--profile"],
        &[&rover, &tests.join("tilt_left.csv")],
    );
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("a tilt test toward left needs one toward right too"),
        "{err}"
    );
    // Without the rover's profile there is no track to fit for: refused.
    let out = tipguard(&["geometry"], &[&tests.join("tilt_left.csv")]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("--profile"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}
