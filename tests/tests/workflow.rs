//! README's "Your own rover" as one system test, on simulated recordings: record normal driving
//! in the supervisor's black box, train and calibrate a model on the black boxes, evaluate it
//! on held-out recordings, measure the rover's geometry on a tilt table, and deploy the model
//! and the measured profile. Every step is the `tipguard` command a rover team runs, as a
//! process; the rover's IMU driver is `tipguard replay`.

use std::path::{Path, PathBuf};
use std::time::Duration;

use tipguard_profile::RoverProfile;
use tipguard_tests::fixtures::files_with_extension;
use tipguard_tests::{Commands, Proc, TempDir, supervise, supervise_model, tipguard};
use tipguard_wire::{CommandKind, SafetyCommand};

const WITHIN: Duration = Duration::from_secs(120);

fn run(dir: &TempDir, args: &[&str]) -> String {
    let (ok, out, err) = tipguard(dir, args).finish(WITHIN);
    assert!(ok, "tipguard {}: {out}\n{err}", args.join(" "));
    out
}

fn path(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

fn samples(c: &SafetyCommand) -> bool {
    c.kind() == Some(CommandKind::Sample)
}

/// `tipguard replay` of the first `n` samples of `trial` into `prefix`, five times real time.
fn replay(dir: &TempDir, prefix: &str, trial: &Path, n: usize) -> Proc {
    let n = n.to_string();
    tipguard(
        dir,
        &[
            "replay",
            path(trial),
            "--prefix",
            prefix,
            "--speed",
            "5",
            "--stop-after",
            &n,
        ],
    )
}

#[test]
fn record_train_evaluate_measure_and_deploy_a_rover_of_ones_own() {
    let dir = TempDir::new("workflow");
    let sim = dir.path().join("sim");
    // 1. Normal driving, recorded by the supervisor's black box: one drive, one recording.
    let black_box = dir.path().join("black-box");
    // 0. A policy that takes the rover's geometry from its profile.
    let policy = dir.write("my_policy.toml", "extends = \"defaults\"\n");
    let rover = tipguard_tests::root().join("profiles/asguard.toml");
    for seed in 1..=4 {
        let seed_text = seed.to_string();
        run(
            &dir,
            &[
                "simulate",
                "--scenario",
                "flat",
                "--seed",
                &seed_text,
                "--no-picture",
                "--out",
                path(&sim),
            ],
        );
        let prefix = tipguard_tests::prefix(&format!("workflow-record-{seed}"));
        let record = black_box.join(format!("drive-{seed}"));
        let supervisor = supervise(
            &dir,
            &prefix,
            &policy,
            &["--profile", path(&rover), "--record", path(&record)],
        );
        let trial = sim.join(format!("flat_s{seed}.csv"));
        let (ok, out, err) = replay(&dir, &prefix, &trial, 1500).finish(WITHIN);
        assert!(ok, "replay: {out}\n{err}");
        supervisor.signal(libc::SIGTERM);
        let (ok, out, err) = supervisor.finish(WITHIN);
        assert!(ok, "supervisor: {out}\n{err}");
    }
    let recordings: Vec<PathBuf> = (1..=4)
        .flat_map(|s| files_with_extension(&black_box.join(format!("drive-{s}")), "mcap"))
        .collect();
    assert_eq!(recordings.len(), 4, "{recordings:?}");

    // 2. Train and calibrate on the black boxes themselves.
    let model = dir.path().join("my_rover.json");
    let out = run(
        &dir,
        &[
            "train",
            "--data",
            path(&black_box),
            "--out",
            path(&model),
            "--epochs",
            "2",
            "--validation-fraction",
            "0.25",
            "--test-fraction",
            "0.25",
            "--no-report",
            "--quiet",
        ],
    );
    assert!(
        out.contains("trials: 2 train, 1 validation, 1 test"),
        "{out}"
    );

    // 3. Evaluate on held-out recordings: normal driving on another seed and a near tip-over.
    let held_out = dir.path().join("held-out");
    for (scenario, seed) in [("flat", "9"), ("near_tip_over_descent", "9")] {
        run(
            &dir,
            &[
                "simulate",
                "--scenario",
                scenario,
                "--seed",
                seed,
                "--no-picture",
                "--out",
                path(&held_out),
            ],
        );
    }
    let report = dir.path().join("report");
    run(
        &dir,
        &[
            "evaluate",
            "--model",
            path(&model),
            "--policy",
            path(&policy),
            "--data",
            path(&held_out),
            "--out",
            path(&report),
            "--no-figures",
        ],
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("summary.json")).unwrap())
            .unwrap();
    assert!(summary.is_object(), "{summary}");

    // 4. The rover's geometry from tilt-table tests (simulated here).
    let tilt = dir.path().join("tilt");
    run(&dir, &["simulate", "--tilt-test", "--out", path(&tilt)]);
    let profile = dir.path().join("my_rover.toml");
    let mut args = vec![
        "geometry",
        "--profile",
        path(&rover),
        "--profile-out",
        path(&profile),
    ];
    let tests: Vec<PathBuf> = files_with_extension(&tilt, "csv");
    args.extend(tests.iter().map(|p| path(p)));
    run(&dir, &args);
    let measured = RoverProfile::load(&profile).unwrap();
    assert!(measured.measured_geometry.is_some());

    // 5. Deploy: the supervisor on the new model and the measured profile, with the policy that
    // takes the rover's geometry from the profile; it judges by the measured tip angles.
    let deployed = TempDir::new("workflow-deploy");
    let prefix = tipguard_tests::prefix("workflow-deploy");
    let commands = Commands::new(&prefix);
    let supervisor = supervise_model(
        &deployed,
        &model,
        &prefix,
        &policy,
        &["--profile", path(&profile)],
    );
    let feeder = replay(&deployed, &prefix, &held_out.join("flat_s9.csv"), 300);
    let mut n = 0;
    commands.until(WITHIN, |c| {
        n += usize::from(samples(c));
        n >= 100
    });
    let (ok, out, err) = feeder.finish(WITHIN);
    assert!(ok, "replay: {out}\n{err}");
    supervisor.signal(libc::SIGTERM);
    let (ok, _, err) = supervisor.finish(WITHIN);
    assert!(ok, "supervisor: {err}");
    let judged = measured.guard_tip_angles();
    let left = (judged.left_rad.to_degrees() * 100.0).round() / 100.0;
    assert!(
        err.contains("tipguard geometry: 4 tilt tests") && err.contains(&format!("[{left}, ")),
        "the supervisor does not say it judges by the measured geometry: {err}"
    );
}
