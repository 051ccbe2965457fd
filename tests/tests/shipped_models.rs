//! Every model file shipped in `models/` is one the supervisor starts with: it loads and
//! validates, carries calibrated thresholds and its training IMU rate, and builds the tick
//! with the shipped policy, exactly as `tipguard supervise --model` would.

use tipguard_lstm_kernel::ModelFile;
use tipguard_supervisor::runner::{Options, load_tick};
use tipguard_tests::fixtures::{files_with_extension, root};

#[test]
fn every_shipped_model_starts_the_supervisor_with_the_shipped_policy() {
    let dir = root().join("models");
    let models = files_with_extension(&dir, "json");
    assert!(
        models.len() >= 4,
        "expected the paper-architecture and tuned models for both datasets in {}, found {models:?}",
        dir.display()
    );
    for path in &models {
        let model = ModelFile::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert!(
            model.thresholds.is_some(),
            "{}: no calibrated thresholds",
            path.display()
        );
        let rate = model
            .imu_rate_hz
            .unwrap_or_else(|| panic!("{}: no training IMU rate", path.display()));
        let options = Options {
            policy: Some(root().join("models/policy_sim.toml")),
            imu_rate_hz: rate,
            ..Options::new(path.clone())
        };
        let tick = load_tick(&options).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        assert_eq!(
            tick.shape().input_len,
            model.architecture.input_len,
            "{}",
            path.display()
        );
    }
}

/// Issue 31 item 7: the Husky-like rover's policy (`models/policy_husky.toml`, for the BorealTC
/// models) is the Husky profile's rover: the supervisor starts with it and the Husky profile,
/// and refuses it with the AsguardIV-like one, whose geometry it contradicts.
#[test]
fn the_husky_policy_starts_the_supervisor_with_the_husky_profile_only() {
    for model in ["models/paper_borealtc.json", "models/tuned_borealtc.json"] {
        let with = |profile: &str| Options {
            policy: Some(root().join("models/policy_husky.toml")),
            profile: Some(root().join(profile)),
            imu_rate_hz: 100.0,
            ..Options::new(root().join(model))
        };
        load_tick(&with("profiles/husky.toml")).unwrap_or_else(|e| panic!("{model}: {e}"));
        let e = load_tick(&with("profiles/asguard.toml"))
            .err()
            .unwrap_or_else(|| panic!("{model}: the asguard profile was accepted"));
        assert!(
            e.to_string().contains("contradicts the rover profile"),
            "{e}"
        );
    }
}
