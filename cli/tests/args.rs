//! No argument value may panic (red team, issue 12 item 10): every numeric flag of every
//! subcommand is checked by clap, so a bad value exits with code 2 and a message naming the
//! flag, never with a panic (101) or a hang.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use tipguard_tests::{TempDir, fixtures::write_rest_trial, prefix, root};

const TIPGUARD: &str = env!("CARGO_BIN_EXE_tipguard");

/// Runs `tipguard ARGS` (killed after 30 s); returns its exit code and stderr.
fn run(dir: &TempDir, args: &[&str]) -> (Option<i32>, String) {
    let stderr_path = dir.path().join("stderr.txt");
    let mut child = Command::new(TIPGUARD)
        .current_dir(root())
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&stderr_path).unwrap())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().unwrap() {
            break Some(status);
        }
        if start.elapsed() > Duration::from_secs(30) {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let stderr = std::fs::read_to_string(&stderr_path).unwrap_or_default();
    (status.and_then(|s| s.code()), stderr)
}

/// `tipguard <base> --flag value` exits 2 naming the flag, for every bad value.
fn refused(dir: &TempDir, base: &[&str], flag: &str, values: &[&str]) {
    for value in values {
        let mut args = base.to_vec();
        let assignment = format!("--{flag}={value}");
        args.push(&assignment);
        let (code, stderr) = run(dir, &args);
        assert_eq!(
            code,
            Some(2),
            "{args:?}: expected a usage error (exit 2), got {code:?} (101 is a panic, None a hang)\n{stderr}"
        );
        assert!(
            stderr.contains(&format!("--{flag}")),
            "{args:?}: the message does not name --{flag}:\n{stderr}"
        );
    }
}

const NON_FINITE: [&str; 3] = ["inf", "NaN", "-inf"];

/// The red team's case: `--linger-s 1e30` panicked in `Duration::from_secs_f64` after the
/// last sample; so did inf, NaN and negative values.
#[test]
fn regression_replay_linger_out_of_range_is_a_usage_error_not_a_panic() {
    let dir = TempDir::new("args-replay");
    let trial = write_rest_trial(&dir, 0.05);
    let prefix = prefix("args-replay");
    let trial = trial.to_string_lossy().into_owned();
    let base = [
        "replay",
        &trial,
        "--prefix",
        &prefix,
        "--no-wait",
        "--speed",
        "0",
    ];
    refused(&dir, &base, "linger-s", &["1e30", "inf", "NaN", "-1"]);
    refused(&dir, &base, "speed", &["1e30", "-1", "inf", "NaN"]);
    refused(&dir, &base, "drop-rate", &["1.5", "-0.1", "NaN"]);
    refused(&dir, &base, "jitter-ms", &["1e30", "-1", "inf"]);
    refused(&dir, &base, "seed", &["-1", "1e3"]);
}

/// `--deadline-ms 18446744073709551615` overflowed `deadline_ms * 1_000_000` (a panic).
#[test]
fn regression_controller_numbers_out_of_range_are_usage_errors() {
    let dir = TempDir::new("args-controller");
    let prefix = prefix("args-controller");
    let base = ["controller", "--prefix", &prefix, "--max-seconds", "0"];
    refused(
        &dir,
        &base,
        "deadline-ms",
        &["18446744073709551615", "0", "-5"],
    );
    refused(&dir, &base, "period-ms", &["0", "18446744073709551615"]);
    refused(&dir, &base, "speed-mps", &["1e30", "-1", "NaN"]);
    refused(
        &dir,
        &["controller", "--prefix", &prefix],
        "max-seconds",
        &["1e30", "-1", "NaN"],
    );
}

/// Red team (issue 30, finding 4): `--period-ms 5000 --deadline-ms 200` stopped 5 s after the
/// supervisor died (the deadline was checked only when the controller woke), and
/// `--deadline-ms 3600000` was accepted. A deadline above 2 s is a usage error, and so is a
/// wake period above the deadline.
#[test]
fn regression_controller_timing_that_defeats_its_deadline_is_refused() {
    let dir = TempDir::new("args-controller-timing");
    let prefix = prefix("args-controller-timing");
    let base = ["controller", "--prefix", &prefix, "--max-seconds", "0"];
    refused(&dir, &base, "deadline-ms", &["2001", "3600000"]);
    let controller = |deadline: &str, period: &str| {
        let mut args = base.to_vec();
        args.extend(["--deadline-ms", deadline, "--period-ms", period]);
        run(&dir, &args)
    };
    let (code, stderr) = controller("200", "5000");
    assert_eq!(code, Some(2), "a period above the deadline: {stderr}");
    assert!(
        stderr.contains("--period-ms") && stderr.contains("--deadline-ms"),
        "the message names both flags: {stderr}"
    );
    // At the deadline itself, and at the cap, it runs.
    for (deadline, period) in [("200", "200"), ("2000", "10")] {
        let (code, stderr) = controller(deadline, period);
        assert_eq!(
            code,
            Some(0),
            "deadline {deadline}, period {period}: {stderr}"
        );
    }
}

#[test]
fn reset_supervise_demo_numbers_out_of_range_are_usage_errors() {
    let dir = TempDir::new("args-other");
    let prefix = prefix("args-other");
    refused(
        &dir,
        &["reset", "--prefix", &prefix],
        "timeout-s",
        &["1e30", "0", "-1", "NaN"],
    );
    refused(
        &dir,
        &[
            "supervise",
            "--model",
            "/nonexistent.json",
            "--prefix",
            &prefix,
            "--latch-store",
            "/nonexistent/latch",
        ],
        "budget-us",
        &["0", "18446744073709551615"],
    );
    refused(
        &dir,
        &["demo", "--out", "/nonexistent/demo"],
        "speed",
        &["1e30", "-1", "NaN"],
    );
}

#[test]
fn evaluate_train_simulate_numbers_out_of_range_are_usage_errors() {
    let dir = TempDir::new("args-offline");
    let eval = [
        "evaluate",
        "--model",
        "/nonexistent.json",
        "--data",
        "/nonexistent",
        "--out",
        "/nonexistent/eval",
    ];
    refused(&dir, &eval, "threads", &["0", "100000"]);
    for flag in ["pre-onset-s", "post-episode-s", "settle-s"] {
        refused(&dir, &eval, flag, &NON_FINITE);
        refused(&dir, &eval, flag, &["-1", "1e30"]);
    }
    let train = [
        "train",
        "--data",
        "/nonexistent",
        "--out",
        "/nonexistent/model.json",
    ];
    for flag in [
        "lr",
        "dropout",
        "validation-fraction",
        "test-fraction",
        "quantile",
    ] {
        refused(&dir, &train, flag, &NON_FINITE);
        refused(&dir, &train, flag, &["-1", "1e30"]);
    }
    for (flag, bad) in [
        ("input-len", ["0", "1001"]),
        ("output-len", ["0", "101"]),
        ("hidden", ["0", "257"]),
        ("step", ["0", "18446744073709551615"]),
        ("epochs", ["0", "18446744073709551615"]),
        ("batch-size", ["0", "18446744073709551615"]),
        ("patience", ["-1", "18446744073709551615"]),
        ("threads", ["0", "100000"]),
        ("calibration-step", ["0", "18446744073709551615"]),
    ] {
        refused(&dir, &train, flag, &bad);
    }
    refused(
        &dir,
        &[
            "simulate",
            "--scenario",
            "nonexistent",
            "--out",
            "/nonexistent/sim",
        ],
        "threads",
        &["0", "100000"],
    );
}
