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
    let husky = tipguard_profile::RoverProfile::husky();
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

/// Issue 31 item 4: `--scenario-file` runs a scenario file of the user's own, open or closed
/// loop; its rover is the file's; a bad file is refused naming the file and the key.
#[test]
fn a_users_scenario_file_simulates_and_runs_in_closed_loop() {
    let dir = std::env::temp_dir().join(format!("tipguard-scenario-file-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let shipped = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../scenarios/cross_slope_25.toml"
    );
    let text = std::fs::read_to_string(shipped)
        .unwrap()
        .replace("name = \"cross_slope_25\"", "name = \"my_traverse\"")
        .replace("duration_s = 50.0", "duration_s = 6.0");
    let file = dir.join("my_traverse.toml");
    std::fs::write(&file, &text).unwrap();
    let run = |extra: &[&str], out: &std::path::Path| {
        tipguard()
            .args(["simulate", "--seed", "2", "--no-picture", "--scenario-file"])
            .arg(&file)
            .args(extra)
            .arg("--out")
            .arg(out)
            .current_dir(concat!(env!("CARGO_MANIFEST_DIR"), "/.."))
            .output()
            .unwrap()
    };
    let open = dir.join("open");
    let out = run(&[], &open);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let trial = tipguard_trials::Trial::load(open.join("my_traverse_s2.csv")).unwrap();
    let direct =
        tipguard_rover_sim::simulate(&tipguard_rover_sim::Scenario::load(&file).unwrap(), 2)
            .unwrap();
    assert_eq!(trial.samples(), direct.samples());
    assert_eq!(trial.len(), 600);

    let closed = dir.join("closed");
    let out = run(&["--closed-loop"], &closed);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let json = std::fs::read_to_string(closed.join("closed_loop.json")).unwrap();
    assert!(
        json.contains("\"tips_without_supervisor\": false"),
        "{json}"
    );

    // The file's rover, never another one beside it.
    let out = tipguard()
        .args(["simulate", "--scenario-file"])
        .arg(&file)
        .args(["--profile", "profiles/husky.toml", "--out"])
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());

    std::fs::write(&file, text.replace("size_m = 32.0", "size_m = -32.0")).unwrap();
    let out = run(&[], &open);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("my_traverse.toml") && err.contains("`terrain.size_m` = -32"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
