//! Helpers shared by the supervisor's tests: a model, policies and synthetic IMU streams.
#![allow(dead_code)] // each test binary uses a different subset

use std::path::{Path, PathBuf};

use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::{ImuSample, PolicyConfig};

/// The paper-sized golden model of the kernel's tests (trained weights, 6 axes, 25 in, 5 out).
pub fn model() -> ModelFile {
    let text = include_str!("../../../lstm_kernel/tests/fixtures/golden_paper.json");
    let doc: serde_json::Value = serde_json::from_str(text).unwrap();
    ModelFile::from_json_str(&doc["model"].to_string()).unwrap()
}

/// A fresh directory for one test's files, removed by [`TempDir`]'s drop.
pub struct TempDir(pub PathBuf);

impl TempDir {
    pub fn new(test: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!("tipguard-{}-{test}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    /// Writes the test model and returns its path.
    pub fn model(&self) -> PathBuf {
        let path = self.0.join("model.json");
        std::fs::write(&path, model().to_json_string()).unwrap();
        path
    }

    /// Writes a policy file and returns its path.
    pub fn policy(&self, toml: &str) -> PathBuf {
        let path = self.0.join("policy.toml");
        std::fs::write(&path, toml).unwrap();
        path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The default policy with a stale deadline of `stale_after_ms` (process tests use >= 1 s:
/// this VM stalls for up to 120 ms), and a detector that only warns: the golden test model
/// has the paper's shape but was not trained on this motion, so its residuals are large
/// everywhere; the tilt guard, the sample guard and the stale deadline decide the stops.
pub fn policy_toml(stale_after_ms: f64) -> String {
    format!(
        "extends = \"defaults\"\n[sample_guard]\nstale_after_ms = {stale_after_ms:.1}\n\
         [detector.slow_down]\nenabled = false\n\
         [detector.emergency_stop]\nenabled = false\n"
    )
}

pub fn policy(stale_after_ms: f64) -> PolicyConfig {
    PolicyConfig::from_toml_str(&policy_toml(stale_after_ms)).unwrap()
}

/// A deterministic 100 Hz stream: level rover at rest with LSB-sized noise, and with
/// `events` a NaN sample at 400, a lost sample at 700 and a roll from 0 to 50 degrees
/// (beyond the 45 degree static tip angle) between 1000 and 1150, held after.
pub fn stream(n: u64, events: bool) -> Vec<ImuSample> {
    let mut state = 0x2545_F491_4F6C_DD1Du64;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.02
    };
    let mut out = Vec::new();
    let mut seq = 0u64;
    for i in 0..n {
        if events && i == 700 {
            seq += 1; // one sample lost
        }
        let mut values = [
            noise(),
            noise(),
            9.81 + noise(),
            noise() * 0.1,
            noise() * 0.1,
            noise() * 0.1,
        ];
        if events && i >= 1000 {
            let max_rad = 50f32.to_radians();
            let rate_radps = max_rad / 1.5;
            let roll = (rate_radps * (i - 1000) as f32 * 0.01).min(max_rad);
            values[1] += 9.81 * roll.sin();
            values[2] += 9.81 * roll.cos() - 9.81;
            if i < 1150 {
                values[3] += rate_radps;
            }
        }
        if events && i == 400 {
            values[4] = f32::NAN;
        }
        out.push(ImuSample {
            seq,
            stamp_ns: seq * 10_000_000,
            values,
        });
        seq += 1;
    }
    out
}

/// What a `SafetyCommand` carries of a decision, as bits: equal means bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandBits {
    pub sample_seq: u64,
    pub level: u8,
    pub speed_scale: u32,
    pub cause: u32,
    pub cause_seq: u64,
    pub active: u32,
    pub requested: u8,
}

impl CommandBits {
    pub fn of_decision(sample_seq: u64, d: &tipguard_policies::Decision) -> CommandBits {
        CommandBits {
            sample_seq,
            level: d.level.as_u8(),
            speed_scale: d.speed_scale.to_bits(),
            cause: d.cause.bits(),
            cause_seq: d.cause_seq,
            active: d.active.bits(),
            requested: d.requested.as_u8(),
        }
    }

    pub fn of_command(c: &tipguard_ipc::SafetyCommand) -> CommandBits {
        CommandBits {
            sample_seq: c.sample_seq,
            level: c.level,
            speed_scale: c.speed_scale.to_bits(),
            cause: c.cause,
            cause_seq: c.cause_seq,
            active: c.active,
            requested: c.requested,
        }
    }
}

/// Offline decisions of `samples` as command bits.
pub fn offline_bits(
    samples: &[ImuSample],
    received_ns: &[u64],
    config: &PolicyConfig,
) -> Vec<CommandBits> {
    let mut tick = tipguard_supervisor::Tick::new(&model(), config).unwrap();
    let decisions = tipguard_supervisor::run_recorded(&mut tick, samples, received_ns);
    samples
        .iter()
        .zip(&decisions)
        .map(|(s, d)| CommandBits::of_decision(s.seq, d))
        .collect()
}
