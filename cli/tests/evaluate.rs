//! `tipguard evaluate` as a user runs it.

use std::path::PathBuf;
use std::process::Command;

fn tipguard() -> Command {
    Command::new(env!("CARGO_BIN_EXE_tipguard"))
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!(
        "tipguard-evaluate-test-{}-{name}",
        std::process::id()
    ));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The golden fixture's model (random weights, the paper's size) as a model file.
fn model_file(dir: &std::path::Path) -> PathBuf {
    let path = dir.join("model.json");
    std::fs::write(&path, tipguard_lstm_kernel::testing::golden_model_json()).unwrap();
    path
}

/// `tipguard evaluate --model M --data <one BorealTC run> --out DIR/report` with `flags`;
/// asserts it succeeded and returns its stdout.
fn evaluate_asphalt(dir: &std::path::Path, flags: &[&str]) -> String {
    let model = model_file(dir);
    let asphalt = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../shared/data/borealtc/ASPHALT/imu_00.csv"
    );
    let out = tipguard()
        .arg("evaluate")
        .args(flags)
        .arg("--model")
        .arg(&model)
        .arg("--data")
        .arg(asphalt)
        .arg("--out")
        .arg(dir.join("report"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

#[test]
fn it_scores_every_detector_on_real_borealtc_runs_and_writes_its_report() {
    let dir = scratch("borealtc");
    let stdout = evaluate_asphalt(&dir, &["--json"]);
    let summary: serde_json::Value = serde_json::from_str(&stdout).unwrap();
    let detectors = summary["detectors"].as_array().unwrap();
    // The shipped policy, the six other combinations of its three sources, five baselines.
    assert_eq!(detectors.len(), 12);
    assert_eq!(detectors[0]["detector"], "tipguard");
    // A BorealTC run is unlabelled: all normal driving, no risk episode.
    assert_eq!(detectors[0]["summary"]["risk_episodes"], 0);
    assert!(detectors[0]["summary"]["normal_hours"].as_f64().unwrap() > 0.0);
    assert!(dir.join("report/summary.json").exists());
    assert!(
        std::fs::read_to_string(dir.join("report/report.html"))
            .unwrap()
            .contains("<table>")
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_missing_model_is_named() {
    let dir = scratch("missing");
    let out = tipguard()
        .args(["evaluate", "--model", "/nonexistent/model.json", "--data"])
        .arg(&dir)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("/nonexistent/model.json"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_folder_without_trials_is_an_error() {
    let dir = scratch("empty");
    let model = model_file(&dir);
    let empty = dir.join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let out = tipguard()
        .args(["evaluate", "--model"])
        .arg(&model)
        .arg("--data")
        .arg(&empty)
        .arg("--out")
        .arg(&dir)
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("no trial file (CSV, or MCAP) found"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn the_stop_curve_is_a_table_a_json_file_and_a_figure() {
    let dir = scratch("curve");
    let stdout = evaluate_asphalt(&dir, &["--stop-curve"]);
    assert!(stdout.contains("stop curve"), "{stdout}");
    let points: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report/stop_curve.json")).unwrap())
            .unwrap();
    // Nine margins, four detectors each; every BorealTC run is normal driving.
    let points = points.as_array().unwrap();
    assert_eq!(points.len(), 36);
    assert!(points.iter().all(|p| p["episodes"] == 0));
    assert!(dir.join("report/stop_curve.png").exists());
    assert!(
        std::fs::read_to_string(dir.join("report/report.html"))
            .unwrap()
            .contains("stop_curve.png")
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Red team, issue 12 item 9: the HTML report put trial names and paths into the page as they
/// were, so a sidecar `name` of `<img src=x onerror=alert(1)>` ran script in the reader's
/// browser. Every text from a file or the command line must arrive escaped.
#[test]
fn regression_a_hostile_trial_name_and_model_path_are_escaped_in_the_html_report() {
    let dir = scratch("hostile");
    let hostile = "<img src=x onerror=alert(1)>";
    // The model's path, printed in the page, holds markup too.
    let model_dir = dir.join("<script>alert(2)</script>");
    std::fs::create_dir_all(&model_dir).unwrap();
    let model = model_file(&model_dir);
    let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
    for i in 0..200 {
        let wobble = (i % 7) as f64 * 1e-3;
        csv.push_str(&format!(
            "{:.2},{wobble},{},{},{},{wobble},{}\n",
            i as f64 * 0.01,
            -wobble,
            9.81 + wobble,
            0.5 * wobble,
            -0.5 * wobble
        ));
    }
    std::fs::write(dir.join("trial.csv"), csv).unwrap();
    std::fs::write(
        dir.join("trial.json"),
        serde_json::json!({"format": tipguard_trials::FORMAT_TAG, "name": hostile}).to_string(),
    )
    .unwrap();
    let out = tipguard()
        .args(["evaluate", "--no-figures", "--model"])
        .arg(&model)
        .arg("--data")
        .arg(dir.join("trial.csv"))
        .arg("--out")
        .arg(dir.join("report"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let html = std::fs::read_to_string(dir.join("report/report.html")).unwrap();
    assert!(
        !html.contains("<img src=x"),
        "unescaped trial name:\n{html}"
    );
    assert!(!html.contains("<script>"), "unescaped model path:\n{html}");
    assert!(
        html.contains("&lt;img src=x onerror=alert(1)&gt;"),
        "the trial name is missing:\n{html}"
    );
    assert!(
        html.contains("&lt;script&gt;alert(2)&lt;/script&gt;"),
        "the model path is missing:\n{html}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
