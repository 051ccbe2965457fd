//! Files and data of the tests: the workspace root, service prefixes apart from every other
//! test's, a temporary directory per test, the shipped and golden models, the test policies,
//! and synthetic IMU streams and trials.

use std::path::{Path, PathBuf};

use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_policies::testing::noise;

/// The workspace root (the shipped models are under it).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The files of `dir` whose extension is `ext`, sorted (a test's fixed inputs: the shipped
/// models, a fuzz corpus). Panics naming `dir` when it cannot be listed.
pub fn files_with_extension(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| {
            entry
                .unwrap_or_else(|e| panic!("an entry of {}: {e}", dir.display()))
                .path()
        })
        .filter(|path| path.extension().is_some_and(|e| e == ext))
        .collect();
    files.sort();
    files
}

/// Service names apart from every other test's (tests run in parallel, in several binaries).
pub fn prefix(test: &str) -> String {
    format!("tipguard-test-{}-{test}", std::process::id())
}

/// A fresh directory for one test's files, removed on drop.
pub struct TempDir(PathBuf);

impl TempDir {
    /// `tipguard-test-<pid>-<test>` under the system's temporary directory, made anew.
    pub fn new(test: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("tipguard-test-{}-{test}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.0
    }

    /// Writes `text` to `name` in the directory and returns its path.
    pub fn write(&self, name: &str, text: &str) -> PathBuf {
        let path = self.0.join(name);
        std::fs::write(&path, text).unwrap();
        path
    }

    /// Writes `config` as a policy file and returns its path.
    pub fn policy(&self, name: &str, config: &PolicyConfig) -> PathBuf {
        self.write(name, &config.to_toml_string())
    }

    /// A fresh durable latch store in this directory (`latch`: stop 0, not latched), made
    /// once; the path to give `--latch-store`.
    pub fn latch_store(&self) -> PathBuf {
        let path = self.0.join("latch");
        if !path.exists() {
            tipguard_supervisor::latch::LatchFile::new(&path)
                .create_fresh()
                .unwrap();
        }
        path
    }

    /// Writes the [`golden_model`] and returns its path.
    pub fn golden_model(&self) -> PathBuf {
        self.write("model.json", &golden_model().to_json_string())
    }

    /// Writes the shipped model as if trained at `imu_rate_hz` (the supervisor refuses a model
    /// at another rate than its `--imu-rate-hz`): for tests that replay a 100 Hz trial
    /// faster than real time. Returns its path.
    pub fn shipped_model_at(&self, imu_rate_hz: f64) -> PathBuf {
        let mut model = ModelFile::load(shipped_model()).unwrap();
        model.imu_rate_hz = Some(imu_rate_hz);
        self.write(
            &format!("model-{imu_rate_hz}hz.json"),
            &model.to_json_string(),
        )
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The paper-sized golden model of the kernel's tests (trained weights, 6 axes, 25 in, 5 out).
pub fn golden_model() -> ModelFile {
    tipguard_lstm_kernel::testing::golden_model()
}

/// The shipped simulated-rover policy with a stale deadline this VM can keep (its stalls
/// reach 120 ms; a rover keeps 50 ms), as the demo runs it.
pub fn shipped_policy(stale_after_ms: f64) -> PolicyConfig {
    let mut config =
        tipguard_supervisor::runner::load_policy(Some(&root().join("models/policy_sim.toml")))
            .unwrap();
    config.sample_guard.stale_after_ms = stale_after_ms;
    config
}

/// [`shipped_policy`] with a learned detector that only warns: synthetic IMU streams are not
/// the motion the shipped model learned, so there the tilt guard, the sample guard and the
/// stale deadline decide the stops.
pub fn warning_only_policy(stale_after_ms: f64) -> PolicyConfig {
    let mut config = shipped_policy(stale_after_ms);
    config.detector.slow_down.enabled = false;
    config.detector.emergency_stop.enabled = false;
    config
}

/// The shipped model, trained on the default simulated dataset.
pub fn shipped_model() -> String {
    root()
        .join("models/paper_sim.json")
        .to_string_lossy()
        .into_owned()
}

/// A trial CSV of a level rover at rest with sensor noise on every axis (no axis stuck),
/// `seconds` long at 100 Hz.
pub fn write_rest_trial(dir: &TempDir, seconds: f64) -> PathBuf {
    let mut accel = noise(0x2545_F491_4F6C_DD1D, 0.02);
    let mut gyro = noise(0x9E37_79B9_7F4A_7C15, 0.002);
    let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
    for i in 0..(seconds * 100.0) as usize {
        csv.push_str(&format!(
            "{:.2},{},{},{},{},{},{}\n",
            i as f64 * 0.01,
            accel(),
            accel(),
            9.81 + accel(),
            gyro(),
            gyro(),
            gyro()
        ));
    }
    let path = dir.path().join("rest.csv");
    std::fs::write(&path, csv).unwrap();
    path
}

/// A smooth, unlabelled six-axis trial of `n` samples at 100 Hz (for training tests).
pub fn write_trial(dir: &Path, name: &str, n: usize, seed: u64) {
    let samples = (0..n)
        .map(|i| {
            let t = i as f32 * 0.01 + seed as f32;
            let g = (t * 8.0).sin();
            [
                0.3 * g,
                0.2 * (t * 3.0).cos(),
                9.81 + 0.5 * g.abs(),
                0.1 * g,
                0.2 * (t * 5.0).sin(),
                0.05 * t.sin(),
            ]
        })
        .collect();
    let stamps = (0..n as u64).map(|i| i * 10_000_000).collect();
    let t = tipguard_trials::Trial::new(
        tipguard_trials::TrialMeta::named(name),
        stamps,
        samples,
        None,
        None,
    )
    .unwrap();
    std::fs::create_dir_all(dir).unwrap();
    t.write(dir.join(format!("{name}.csv"))).unwrap();
}
