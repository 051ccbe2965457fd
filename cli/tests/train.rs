//! `tipguard train` end to end on a small synthetic dataset: the model file, its thresholds,
//! the report, the window export; and a clear error for unusable data.

use std::path::PathBuf;
use std::process::Command;

use tipguard_lstm_kernel::ModelFile;

use tipguard_tests::fixtures::write_trial;

fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tipguard-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn tipguard(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_tipguard"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn train_writes_a_calibrated_model_a_report_and_exports_windows() {
    let d = temp_dir("ok");
    for i in 0..5 {
        write_trial(&d.join("train"), &format!("tr{i}"), 150, i);
    }
    write_trial(&d.join("test"), "te0", 150, 9);
    let out = d.join("model.json");
    let data = d.to_str().unwrap();
    let common = [
        "--data",
        data,
        "--hidden",
        "4",
        "--input-len",
        "8",
        "--output-len",
        "2",
        "--step",
        "5",
    ];
    let o = tipguard(
        &[
            &["train"][..],
            &common,
            &["--out", out.to_str().unwrap(), "--epochs", "2"],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("test R^2"), "{stdout}");
    let model = ModelFile::load(&out).unwrap();
    assert_eq!(model.architecture.hidden, 4);
    assert!(model.thresholds.is_some());
    let report = d.join("model_report");
    for f in ["summary.json", "loss.png", "errors.png", "forecast.png"] {
        assert!(report.join(f).is_file(), "{f} missing");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(report.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["history"].as_array().unwrap().len(), 2);

    let w = d.join("windows.bin");
    let o = tipguard(
        &[
            &["train"][..],
            &common,
            &["--out", "x.json", "--export-windows", w.to_str().unwrap()],
        ]
        .concat(),
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(&w).unwrap();
    assert_eq!(&bytes[..16], tipguard_training::export::MAGIC);
    assert!(ModelFile::load(format!("{}.init.json", w.display())).is_ok());
}

#[test]
fn too_short_a_trial_fails_with_its_file_named() {
    let d = temp_dir("short");
    for i in 0..4 {
        write_trial(&d, &format!("fine{i}"), 100, i);
    }
    write_trial(&d, "stub", 20, 7);
    let out = d.join("m.json");
    let o = tipguard(&[
        "train",
        "--data",
        d.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--epochs",
        "1",
        "--test-fraction",
        "0.2",
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("stub.csv") && err.contains("fewer than one window"),
        "{err}"
    );
    assert!(!out.exists());
}
