//! `tipguard simulate` as a user runs it.

use std::process::Command;

fn tipguard() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tipguard"))
}

#[test]
fn list_prints_the_whole_catalogue() {
    let out = tipguard().args(["simulate", "--list"]).output().unwrap();
    assert!(out.status.success());
    let names: Vec<String> = String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(str::to_owned)
        .collect();
    assert_eq!(names, tipguard_rover_sim::SCENARIOS);
}

#[test]
fn an_unknown_scenario_fails_and_names_the_catalogue() {
    let out = tipguard()
        .args([
            "simulate",
            "--scenario",
            "moon_walk",
            "--out",
            "/tmp/unused",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr).unwrap();
    assert!(
        err.contains("unknown scenario \"moon_walk\"") && err.contains("near_tip_over_descent"),
        "{err}"
    );
}

#[test]
fn a_scenario_writes_a_trial_that_loads_and_matches_the_library() {
    let dir = std::env::temp_dir().join(format!("tipguard-simulate-test-{}", std::process::id()));
    let out = tipguard()
        .args([
            "simulate",
            "--scenario",
            "flat",
            "--seed",
            "3",
            "--no-picture",
            "--out",
        ])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let trial = tipguard_trials::Trial::load(dir.join("flat_s3.csv")).unwrap();
    let direct =
        tipguard_rover_sim::simulate(&tipguard_rover_sim::scenario("flat").unwrap(), 3).unwrap();
    assert_eq!(trial.samples(), direct.samples());
    assert!(!dir.join("flat_s3.png").exists());
    std::fs::remove_dir_all(&dir).ok();
}

/// Issue 18 item 1: `--profile` builds the simulated rover from the profile (here the shipped
/// Husky-like one), and the trial's sidecar says which rover drove it.
#[test]
fn a_scenario_driven_by_the_husky_profile_is_the_husky() {
    let dir = std::env::temp_dir().join(format!("tipguard-simulate-husky-{}", std::process::id()));
    let profile = concat!(env!("CARGO_MANIFEST_DIR"), "/../profiles/husky.toml");
    let out = tipguard()
        .args([
            "simulate",
            "--scenario",
            "flat",
            "--seed",
            "3",
            "--no-picture",
        ])
        .args(["--profile", profile, "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let trial = tipguard_trials::Trial::load(dir.join("flat_s3.csv")).unwrap();
    let husky = tipguard_rover_sim::RoverProfile::husky();
    let direct = tipguard_rover_sim::simulate(
        &tipguard_rover_sim::scenario("flat")
            .unwrap()
            .with_rover(&husky),
        3,
    )
    .unwrap();
    assert_eq!(trial.samples(), direct.samples());
    let asguard =
        tipguard_rover_sim::simulate(&tipguard_rover_sim::scenario("flat").unwrap(), 3).unwrap();
    assert_ne!(trial.samples(), asguard.samples());
    let sidecar = std::fs::read_to_string(dir.join("flat_s3.json")).unwrap();
    assert!(sidecar.contains("\"chassis_mass_kg\": 46.0"), "{sidecar}");
    std::fs::remove_dir_all(&dir).ok();
}
