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
    let fixture = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../lstm_kernel/tests/fixtures/golden_paper.json"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture).unwrap()).unwrap();
    let path = dir.join("model.json");
    std::fs::write(&path, v["model"].to_string()).unwrap();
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
    assert_eq!(detectors.len(), 8);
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
        String::from_utf8_lossy(&out.stderr).contains("no trial CSV found"),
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
