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
