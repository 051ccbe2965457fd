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
