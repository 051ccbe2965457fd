//! The supervisor's command line, one parser for every way to start its loop: the lean
//! `tipguard-supervisor` binary and `tipguard supervise` flatten [`SupervisorArgs`], and the
//! latency benchmark's UDP baseline flattens its transport-free part, [`LoopArgs`], so a flag,
//! its range and its help text exist once. A bad value is a usage error (clap's exit code 2)
//! naming the flag and its range, before anything starts.

use std::path::PathBuf;
use std::time::Duration;

use tipguard_blackbox::RecorderConfig;
use tipguard_ipc::{ServiceNames, WakeMode};

use tipguard_core::DEFAULT_RESET_MAX_AGE_NS;

use crate::runner::{DEFAULT_BUDGET_NS, DEFAULT_HEARTBEAT_NS, DEFAULT_IMU_RATE_HZ, Options};

/// What the loop is started with whatever carries its samples and commands: the model, the
/// policy, the per-tick budget and heartbeat, and where and how the tick thread runs.
#[derive(Debug, Clone, clap::Args)]
pub struct LoopArgs {
    /// The model file (JSON).
    #[arg(long)]
    pub model: PathBuf,
    /// The policy file (TOML); default: the documented defaults.
    #[arg(long)]
    pub policy: Option<PathBuf>,
    /// The rover profile (TOML, `profiles/`): the guards take the rover's geometry from it; a
    /// policy whose geometry contradicts it, or an --imu-rate-hz other than its rate, is
    /// refused.
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Per-tick compute budget, microseconds (1 to 4,000,000: the status's 32-bit ns fields).
    #[arg(long, default_value_t = DEFAULT_BUDGET_NS / 1000, value_parser = budget_us)]
    pub budget_us: u64,
    /// Command interval without samples, ms (1 to 3,600,000).
    #[arg(long, default_value_t = DEFAULT_HEARTBEAT_NS / 1_000_000, value_parser = interval_ms)]
    pub heartbeat_ms: u64,
    /// Pin the tick thread to this CPU.
    #[arg(long)]
    pub cpu: Option<usize>,
    /// Run the tick thread under SCHED_FIFO at this priority (1 to 99).
    #[arg(long, value_parser = clap::value_parser!(i32).range(1..=99))]
    pub fifo: Option<i32>,
    /// mlockall the process.
    #[arg(long)]
    pub mlockall: bool,
}

impl LoopArgs {
    /// The budget in ns.
    pub fn budget_ns(&self) -> u64 {
        self.budget_us * 1000
    }

    /// The heartbeat interval in ns.
    pub fn heartbeat_ns(&self) -> u64 {
        self.heartbeat_ms * 1_000_000
    }
}

/// Everything a supervisor is started with: [`LoopArgs`] and the iceoryx2 services, the IMU
/// rate, the wake mode, the reset gate and the black box.
#[derive(Debug, Clone, clap::Args)]
pub struct SupervisorArgs {
    /// Model, policy, budget, heartbeat, CPU placement.
    #[command(flatten)]
    pub run: LoopArgs,
    /// Services PREFIX/imu, PREFIX/command, PREFIX/status, PREFIX/reset.
    #[arg(long, default_value = "tipguard")]
    pub prefix: String,
    /// Override the IMU service's name.
    #[arg(long)]
    pub imu_service: Option<String>,
    /// Override the command service's name.
    #[arg(long)]
    pub command_service: Option<String>,
    /// Override the status service's name.
    #[arg(long)]
    pub status_service: Option<String>,
    /// Override the reset service's name.
    #[arg(long)]
    pub reset_service: Option<String>,
    /// Oldest operator reset request admitted, ms (1 to 3,600,000).
    #[arg(long, default_value_t = DEFAULT_RESET_MAX_AGE_NS / 1_000_000, value_parser = interval_ms)]
    pub reset_max_age_ms: u64,
    /// The IMU's sample rate, Hz (above 0, at most 1e6): the IMU queue holds one stale
    /// deadline of samples at it.
    #[arg(long, default_value_t = DEFAULT_IMU_RATE_HZ, value_parser = rate_hz)]
    pub imu_rate_hz: f64,
    /// How the loop sleeps.
    #[arg(long, default_value = "waitset", value_parser = wake_mode)]
    pub wake: WakeMode,
    /// The durable latch store, one file per rover (mode 0600, owned by this user; not per
    /// --prefix): a latched EmergencyStop and the stop number survive a crash, a restart and
    /// a power cut. Missing, unreadable or corrupt: the supervisor starts stopped
    /// (LATCH_STORE) until the operator's reset, which rewrites it.
    #[arg(long, value_name = "PATH")]
    pub latch_store: PathBuf,
    /// The model the deployment must run: its seal (`content_sha256`, 64 hex digits, as
    /// `tipguard model-hash FILE` prints it); any other model is refused.
    #[arg(long, value_name = "SHA256", value_parser = sha256_hex)]
    pub expect_model_sha256: Option<String>,
    /// Run a model without calibrated thresholds on the policy's thresholds (without it such a
    /// model is refused: the policy's would stand in without a word).
    #[arg(long)]
    pub policy_thresholds: bool,
    /// The effective policy the deployment must run: its hash as the supervisor prints it at
    /// start (`policy_hash=0x...`, 16 hex digits); any other policy is refused.
    #[arg(long, value_name = "HASH", value_parser = hash64_hex)]
    pub expect_policy_hash: Option<u64>,
    /// The black channel (issue 34): a directory with command.key, status.key and reset.key
    /// (`tipguard keys DIR` writes them; under systemd the unit's credentials, `%d`). Commands
    /// and statuses are signed, and a reset or start request whose MAC fails is refused.
    /// Without it nothing is signed and any process of this user can reset.
    #[arg(long, value_name = "DIR")]
    pub keys: Option<PathBuf>,
    /// Exit after this many sample ticks (tests, benchmarks).
    #[arg(long)]
    pub max_ticks: Option<u64>,
    /// Record the black box into DIR: every IMU sample, command, status and reset request as
    /// MCAP (Foxglove opens it): a kill -9 loses about the last 12 ms (median of 21 kills;
    /// at most 24 ms measured), a power cut at most
    /// 100 ms (written every 20 ms, fdatasynced every 80 ms).
    #[arg(long, value_name = "DIR")]
    pub record: Option<PathBuf>,
    /// With --record: start a new file past this size, MiB (1 to 65,536).
    #[arg(long, default_value_t = 256, value_parser = clap::value_parser!(u64).range(1..=65_536))]
    pub record_max_mib: u64,
    /// With --record: start a new file past this age, seconds (1 to 86,400).
    #[arg(long, default_value_t = 600, value_parser = clap::value_parser!(u64).range(1..=86_400))]
    pub record_max_s: u64,
    /// With --record: keep the newest this many files in DIR, delete older ones (1 to 100,000).
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub record_keep: u64,
}

impl SupervisorArgs {
    /// The runner's options.
    pub fn options(&self) -> Options {
        let mut services = ServiceNames::with_prefix(&self.prefix);
        for (name, given) in [
            (&mut services.imu, &self.imu_service),
            (&mut services.command, &self.command_service),
            (&mut services.status, &self.status_service),
            (&mut services.reset, &self.reset_service),
        ] {
            if let Some(given) = given {
                name.clone_from(given);
            }
        }
        let run = &self.run;
        let mut options = Options::new(run.model.clone());
        options.policy = run.policy.clone();
        options.profile = run.profile.clone();
        options.services = services;
        options.budget_ns = run.budget_ns();
        options.heartbeat_ns = run.heartbeat_ns();
        options.reset_max_age_ns = self.reset_max_age_ms * 1_000_000;
        options.imu_rate_hz = self.imu_rate_hz;
        options.expect_model_sha256 = self.expect_model_sha256.clone();
        options.policy_thresholds = self.policy_thresholds;
        options.expect_policy_hash = self.expect_policy_hash;
        options.wake = self.wake;
        options.cpu = run.cpu;
        options.fifo_priority = run.fifo;
        options.lock_memory = run.mlockall;
        options.max_ticks = self.max_ticks;
        options.latch_store = Some(self.latch_store.clone());
        options.keys = self.keys.clone();
        options.record = self.record.as_ref().map(|dir| RecorderConfig {
            dir: dir.clone(),
            max_file_bytes: self.record_max_mib << 20,
            max_file_age: Duration::from_secs(self.record_max_s),
            keep_files: self.record_keep as usize,
        });
        options
    }
}

/// A whole number in `[lo, hi]`.
fn integer_in(text: &str, lo: u64, hi: u64) -> Result<u64, String> {
    match text.trim().parse::<u64>() {
        Ok(value) if (lo..=hi).contains(&value) => Ok(value),
        Ok(_) => Err(format!(
            "{} is out of range: allowed {lo} to {hi}",
            text.trim()
        )),
        Err(_) => Err(format!("{text:?} is not a whole number")),
    }
}

fn budget_us(text: &str) -> Result<u64, String> {
    integer_in(text, 1, 4_000_000)
}

fn interval_ms(text: &str) -> Result<u64, String> {
    integer_in(text, 1, 3_600_000)
}

fn rate_hz(text: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(hz) if hz.is_finite() && hz > 0.0 && hz <= 1.0e6 => Ok(hz),
        Ok(_) => Err(format!(
            "{} is out of range: allowed above 0 to 1e6 Hz",
            text.trim()
        )),
        Err(_) => Err(format!("{text:?} is not a number")),
    }
}

fn sha256_hex(text: &str) -> Result<String, String> {
    if text.len() == 64 && text.bytes().all(|b| b.is_ascii_hexdigit()) {
        Ok(text.to_ascii_lowercase())
    } else {
        Err(format!(
            "{text:?}: a model's seal is 64 hex digits (`tipguard model-hash FILE` prints it)"
        ))
    }
}

fn hash64_hex(text: &str) -> Result<u64, String> {
    let digits = text.strip_prefix("0x").unwrap_or(text);
    if digits.len() == 16 && digits.bytes().all(|b| b.is_ascii_hexdigit()) {
        u64::from_str_radix(digits, 16).map_err(|e| e.to_string())
    } else {
        Err(format!(
            "{text:?}: a policy hash is 16 hex digits, as the supervisor prints it at start"
        ))
    }
}

fn wake_mode(text: &str) -> Result<WakeMode, String> {
    WakeMode::parse(text)
        .ok_or_else(|| format!("{text:?} is none of {}", WakeMode::NAMES.join(", ")))
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use super::*;

    #[derive(Debug, Parser)]
    struct Cli {
        #[command(flatten)]
        args: SupervisorArgs,
    }

    fn parse(extra: &[&str]) -> Result<Options, clap::Error> {
        let argv = [
            "tipguard-supervisor",
            "--model",
            "m.json",
            "--latch-store",
            "latch",
        ]
        .into_iter()
        .chain(extra.iter().copied());
        Cli::try_parse_from(argv).map(|cli| cli.args.options())
    }

    #[test]
    fn the_defaults_are_the_runners() {
        let parsed = parse(&[]).unwrap();
        let mut defaults = Options::new(PathBuf::from("m.json"));
        // The one flag without a default: the rover's store.
        defaults.latch_store = Some(PathBuf::from("latch"));
        assert_eq!(format!("{parsed:?}"), format!("{defaults:?}"));
    }

    #[test]
    fn every_flag_reaches_the_options() {
        let o = parse(&[
            "--prefix",
            "rover2",
            "--imu-service",
            "x/imu",
            "--budget-us",
            "250",
            "--heartbeat-ms",
            "5",
            "--reset-max-age-ms",
            "900",
            "--imu-rate-hz",
            "1000",
            "--wake",
            "busy-poll",
            "--cpu",
            "1",
            "--fifo",
            "80",
            "--mlockall",
            "--max-ticks",
            "7",
            "--policy",
            "p.toml",
            "--profile",
            "rover.toml",
        ])
        .unwrap();
        assert_eq!(o.profile, Some(PathBuf::from("rover.toml")));
        assert_eq!(o.services.imu, "x/imu");
        assert_eq!(o.services.command, "rover2/command");
        assert_eq!((o.budget_ns, o.heartbeat_ns), (250_000, 5_000_000));
        assert_eq!(o.reset_max_age_ns, 900_000_000);
        assert_eq!(o.imu_rate_hz, 1000.0);
        assert_eq!(o.wake, WakeMode::BusyPoll);
        assert_eq!(
            (o.cpu, o.fifo_priority, o.lock_memory),
            (Some(1), Some(80), true)
        );
        assert_eq!(o.max_ticks, Some(7));
        assert_eq!(o.policy, Some(PathBuf::from("p.toml")));
        assert_eq!(o.latch_store, Some(PathBuf::from("latch")));
    }

    #[test]
    fn a_bad_value_is_a_usage_error_naming_the_flag_and_its_range() {
        for (flag, value, says) in [
            ("--budget-us", "0", "1 to 4000000"),
            ("--budget-us", "18446744073709551615", "1 to 4000000"),
            ("--heartbeat-ms", "0", "1 to 3600000"),
            ("--reset-max-age-ms", "x", "not a whole number"),
            ("--imu-rate-hz", "0", "above 0"),
            ("--imu-rate-hz", "NaN", "above 0"),
            ("--fifo", "100", "1..=99"),
            ("--wake", "sleepy", "waitset, listener, busy-poll"),
        ] {
            let error = parse(&[flag, value]).unwrap_err();
            assert_eq!(error.exit_code(), 2, "{flag} {value}");
            let text = error.to_string();
            assert!(
                text.contains(flag) && text.contains(says),
                "{flag} {value}: {text}"
            );
        }
        assert!(
            Cli::try_parse_from(["tipguard-supervisor", "--latch-store", "l"]).is_err(),
            "--model is required"
        );
        let error = Cli::try_parse_from(["tipguard-supervisor", "--model", "m.json"]).unwrap_err();
        assert!(
            error.to_string().contains("--latch-store"),
            "--latch-store is required: {error}"
        );
    }
}
