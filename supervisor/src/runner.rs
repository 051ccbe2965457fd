//! The supervisor process's loop: init allocates, the loop receives, ticks and publishes.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use thiserror::Error;
use tipguard_blackbox::{Record, RecordError, Recorder, RecorderConfig};
use tipguard_ipc::{
    Endpoint, NodeError, Publisher, PublisherError, ServiceNames, Subscriber, SubscriberError,
    Waiter, WaiterError, Wake, WakeMode, new_waitset,
};
use tipguard_lstm_kernel::{ForecastError, LoadModelError, ModelFile, SealError};
use tipguard_policies::{LoadPolicyError, LoadedPolicy, PolicyConfig};
use tipguard_profile::{PROFILE_KEYS, ProfileConflict, ProfileError, RoverProfile};
use tipguard_wire::Cause;
use tipguard_wire::auth::{
    COMMAND_KEY_FILE, KeyError, MacKey, RESET_KEY_FILE, STATUS_KEY_FILE, sign, source, verify,
};
use tipguard_wire::{ImuSample, ResetRequest, SafetyCommand, SupervisorStatus};

use tipguard_core::{
    DEFAULT_RESET_MAX_AGE_NS, Engine, Host, LatchRecord, LogEvent, Outbox, ResetGate, Summary,
    Tick, TickBuildError,
};

use crate::alloc;
use crate::latch::{self, LatchFile, LatchSender, LatchWriter, StoredLatch};
use crate::log::{LogQueue, Logger, QUEUE_CAPACITY, SupervisorEvent};
use crate::notify::{Notifier, NotifyError};
use crate::rt;

/// Default per-tick compute budget (ns): 1 ms, a tenth of the 100 Hz period.
pub const DEFAULT_BUDGET_NS: u64 = 1_000_000;
/// Default heartbeat interval (ns): without samples a command still goes out this often.
pub const DEFAULT_HEARTBEAT_NS: u64 = 10_000_000;
/// Default IMU rate (Hz): the paper's 100 Hz. The IMU queue is sized from it.
pub const DEFAULT_IMU_RATE_HZ: f64 = 100.0;
/// Reset requests handled per wake-up at most: the work between two ticks stays bounded
/// however many requests are queued (the rest wait for the next wake-up).
pub const RESETS_PER_WAKE: usize = 4;

/// Everything the process is started with.
#[derive(Debug, Clone)]
pub struct Options {
    /// The model file (JSON, `tipguard-lstm-autoencoder`).
    pub model: PathBuf,
    /// The policy file (TOML); `None` runs the documented defaults.
    pub policy: Option<PathBuf>,
    /// The rover profile (TOML): the guards take the rover's geometry from it, and a policy
    /// or an IMU rate that contradicts it is refused. `None`: the policy's geometry alone.
    pub profile: Option<PathBuf>,
    /// Service names.
    pub services: ServiceNames,
    /// Per-tick compute budget (ns), receive to publish.
    pub budget_ns: u64,
    /// Heartbeat interval without samples (ns).
    pub heartbeat_ns: u64,
    /// How the loop sleeps.
    pub wake: WakeMode,
    /// Pin the tick thread to this CPU.
    pub cpu: Option<usize>,
    /// Run the tick thread under SCHED_FIFO at this priority.
    pub fifo_priority: Option<i32>,
    /// mlockall the process.
    pub lock_memory: bool,
    /// Stop after this many sample ticks (tests, benchmarks).
    pub max_ticks: Option<u64>,
    /// Oldest reset request admitted (ns, by the host's monotonic clock).
    pub reset_max_age_ns: u64,
    /// The IMU's sample rate (Hz): the IMU queue holds one stale deadline of samples at it
    /// ([`imu_queue_len`]).
    pub imu_rate_hz: f64,
    /// Record the black box (MCAP) there, rotated and pruned as configured.
    pub record: Option<RecorderConfig>,
    /// The durable latch store ([`crate::latch`]); required to run.
    pub latch_store: Option<PathBuf>,
    /// The model's seal the deployment expects (`content_sha256`, 64 hex digits): another
    /// model is refused. `None`: any model with an intact seal.
    pub expect_model_sha256: Option<String>,
    /// Run a model without calibrated thresholds on the policy's (a deliberate choice; without
    /// it such a model is refused).
    pub policy_thresholds: bool,
    /// The effective policy's hash the deployment expects (thresholds from the model
    /// included, as printed at start): another policy is refused. `None`: any valid one.
    pub expect_policy_hash: Option<u64>,
    /// The key directory (issue 34's black channel): commands and statuses are signed, and a
    /// reset request whose MAC fails is refused. `None`: unsigned, and any process of the
    /// user can reset.
    pub keys: Option<PathBuf>,
}

/// The supervisor's keys, read once at start from `--keys DIR`.
#[derive(Debug, Clone)]
pub struct SupervisorKeys {
    /// Signs every command ([`COMMAND_KEY_FILE`]).
    pub command: MacKey,
    /// Signs every status ([`STATUS_KEY_FILE`]).
    pub status: MacKey,
    /// Verifies every reset and start request ([`RESET_KEY_FILE`]).
    pub reset: MacKey,
}

impl SupervisorKeys {
    /// The three keys in `dir`; all three are required.
    ///
    /// # Errors
    /// [`KeyError`] naming the file that is missing, open to every user or not a key.
    pub fn load(dir: &Path) -> Result<SupervisorKeys, KeyError> {
        Ok(SupervisorKeys {
            command: MacKey::load(&dir.join(COMMAND_KEY_FILE))?,
            status: MacKey::load(&dir.join(STATUS_KEY_FILE))?,
            reset: MacKey::load(&dir.join(RESET_KEY_FILE))?,
        })
    }
}

impl Options {
    /// The defaults for a model file.
    pub fn new(model: PathBuf) -> Options {
        Options {
            model,
            policy: None,
            profile: None,
            services: ServiceNames::default(),
            budget_ns: DEFAULT_BUDGET_NS,
            heartbeat_ns: DEFAULT_HEARTBEAT_NS,
            wake: WakeMode::default(),
            cpu: None,
            fifo_priority: None,
            lock_memory: false,
            max_ticks: None,
            reset_max_age_ns: DEFAULT_RESET_MAX_AGE_NS,
            imu_rate_hz: DEFAULT_IMU_RATE_HZ,
            record: None,
            latch_store: None,
            expect_model_sha256: None,
            policy_thresholds: false,
            expect_policy_hash: None,
            keys: None,
        }
    }
}

/// The supervisor refused to start: it never runs half-configured.
#[derive(Debug, Error)]
pub enum InitError {
    /// `--keys`: a key is missing, open to every user or not a key (the message names the
    /// file): a deployment that asked for the black channel never runs without it.
    #[error("--keys: {0}")]
    Key(#[from] KeyError),
    /// The model file is missing or corrupt.
    #[error(transparent)]
    Model(#[from] LoadModelError),
    /// The policy file could not be read (missing, not a regular file, too large) or is not a
    /// complete, valid policy; the message names the file.
    #[error(transparent)]
    Policy(#[from] LoadPolicyError),
    /// The model was trained at another IMU rate than the one given.
    #[error(
        "model {}: trained at an IMU rate of {trained_hz} Hz, but --imu-rate-hz is {given_hz}: \
         its {{input_len}}-sample window would be another stretch of time; give the IMU's true \
         rate, or train a model at it",
        path.display()
    )]
    ImuRate {
        /// The model file.
        path: PathBuf,
        /// The rate it was trained at, Hz.
        trained_hz: f64,
        /// The rate given, Hz.
        given_hz: f64,
    },
    /// The model file's seal does not hold: changed after it was written, or never sealed.
    #[error("model {}: {source}", path.display())]
    ModelSeal {
        /// The model file.
        path: PathBuf,
        /// What is wrong.
        source: SealError,
    },
    /// The forecaster failed its warm-up on the tick's thread (a model that built never
    /// does: the supervisor does not start on a kernel it cannot trust).
    #[error("model {}: the forecaster's warm-up on the tick thread failed: {source}", path.display())]
    WarmUp {
        /// The model file.
        path: PathBuf,
        /// What the forecaster said.
        source: ForecastError,
    },
    /// The model is not the one the deployment names.
    #[error(
        "model {}: its seal is {found}, but this supervisor must run the model sealed \
         {expected} (--expect-model-sha256): another model than the deployment's",
        path.display()
    )]
    UnexpectedModel {
        /// The model file.
        path: PathBuf,
        /// The seal expected.
        expected: String,
        /// The model's.
        found: String,
    },
    /// The effective policy is not the one the deployment names.
    #[error(
        "policy {policy}: the effective policy's hash is {found:#018x}, but this supervisor must \
         run {expected:#018x} (--expect-policy-hash): another policy, profile or model \
         thresholds than the deployment's"
    )]
    UnexpectedPolicy {
        /// The policy file (`defaults` for none).
        policy: String,
        /// The hash expected.
        expected: u64,
        /// The effective policy's.
        found: u64,
    },
    /// The model has no calibrated thresholds and the policy's were not asked for.
    #[error(
        "model {} has no calibrated thresholds: the policy's would stand in for them; \
         calibrate the model, or say the policy's are meant (--policy-thresholds)",
        path.display()
    )]
    NoThresholds {
        /// The model file.
        path: PathBuf,
    },
    /// The rover profile could not be read or is not a rover.
    #[error(transparent)]
    Profile(#[from] ProfileError),
    /// The policy sets rover geometry the profile contradicts.
    #[error("policy {policy} and rover profile {}: {source}", profile.display())]
    ProfileConflict {
        /// The policy file (`defaults` for none).
        policy: String,
        /// The profile file.
        profile: PathBuf,
        /// The key and both values (boxed: the error stays small).
        source: Box<ProfileConflict>,
    },
    /// The policy with the profile's geometry is not one the guards can judge by (a tip angle
    /// smaller than a margin, say).
    #[error("policy {policy} with rover profile {}: {source}", profile.display())]
    ProfileGeometry {
        /// The policy file (`defaults` for none).
        policy: String,
        /// The profile file.
        profile: PathBuf,
        /// What is out of range.
        source: tipguard_policies::ConfigError,
    },
    /// The rover profile's IMU rate is not the one given.
    #[error(
        "rover profile {}: its IMU runs at {profile_hz} Hz, but --imu-rate-hz is {given_hz}",
        path.display()
    )]
    ProfileRate {
        /// The profile file.
        path: PathBuf,
        /// The profile's rate, Hz.
        profile_hz: f64,
        /// The rate given, Hz.
        given_hz: f64,
    },
    /// Model and policy do not make a tick (mismatched model).
    #[error("model {path}: {source}")]
    Tick {
        /// The model file.
        path: PathBuf,
        /// What is wrong.
        source: TickBuildError,
    },
    /// The budget does not fit the status's 32-bit nanosecond fields, or is zero.
    #[error("budget {budget_ns} ns out of range (1 ns to 4.29 s)")]
    Budget {
        /// The budget asked for.
        budget_ns: u64,
    },
    /// The IMU rate is not a positive finite rate, or one stale deadline of samples at it
    /// does not fit the IMU service's longest queue.
    #[error(
        "IMU rate {rate_hz} Hz with a {stale_after_ms} ms stale deadline needs a queue of \
         {needed} samples; the IMU service allows 1 to {max} (lower the rate or the \
         sample_guard.stale_after_ms of the policy)"
    )]
    ImuQueue {
        /// The rate asked for (Hz).
        rate_hz: f64,
        /// The policy's stale deadline (ms).
        stale_after_ms: f64,
        /// The queue it needs (samples; 0 for a rate that is not positive and finite).
        needed: u64,
        /// The service's longest queue.
        max: usize,
    },
    /// The heartbeat is above half the stale deadline: a supervisor that wakes only at its
    /// heartbeat would notice a silent driver up to a heartbeat after the deadline.
    #[error(
        "--heartbeat-ms {heartbeat_ms} is above half the policy's stale deadline \
         (sample_guard.stale_after_ms = {stale_after_ms}): the supervisor would notice a \
         silent driver up to a heartbeat late; give at most half of it (the default is 10 ms)"
    )]
    Heartbeat {
        /// The heartbeat asked for (ms).
        heartbeat_ms: f64,
        /// The policy's stale deadline (ms).
        stale_after_ms: f64,
    },
    /// No latch store was given: a supervisor without one would forget its latch.
    #[error(
        "no latch store given (--latch-store PATH): a supervisor without one forgets its latch"
    )]
    NoLatchStore,
    /// The latch store's writer thread could not be started.
    #[error("cannot start the latch store's writer: {0}")]
    LatchWriter(std::io::Error),
    /// The service manager's notification socket or watchdog cannot be used.
    #[error(transparent)]
    Notify(#[from] NotifyError),
    /// The black box asked for cannot be recorded (its directory or first file).
    #[error(transparent)]
    Record(#[from] RecordError),
    /// The iceoryx2 node could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// A publisher could not be created; `AlreadyPublished` on the command service means
    /// another supervisor runs.
    #[error(transparent)]
    Publisher(#[from] PublisherError),
    /// The IMU or the reset subscriber could not be created.
    #[error(transparent)]
    Subscriber(#[from] SubscriberError),
    /// The wake-up could not be set up.
    #[error(transparent)]
    Waiter(#[from] WaiterError),
}

/// The log queue: [`QUEUE_CAPACITY`] events, and when recording half a second of records at
/// the IMU rate besides (a sample, a command and a status a tick), so the logger thread's
/// 20 ms drains and 80 ms syncs never fill it in steady state.
fn log_queue_len(options: &Options) -> usize {
    if options.record.is_none() {
        return QUEUE_CAPACITY;
    }
    let records = (options.imu_rate_hz * 3.0 * 0.5).ceil();
    QUEUE_CAPACITY + (records.clamp(0.0, 1.0e6) as usize)
}

/// What every black-box file says about the run besides its messages.
fn recording_metadata(
    options: &Options,
    tick: &Tick,
    restored: Restored,
) -> BTreeMap<String, String> {
    let mut meta = BTreeMap::new();
    // The latch the run started from (the offline check starts there too, through
    // `restore_start`).
    let from = restored.from;
    meta.insert("latch_stop_id".to_owned(), from.stop_id.to_string());
    meta.insert("latch_latched".to_owned(), from.latched.to_string());
    meta.insert(
        "latch_cause".to_owned(),
        format!("{:#010x}", from.cause.bits()),
    );
    meta.insert("latch_interlock".to_owned(), restored.interlock.to_string());
    meta.insert("model".to_owned(), options.model.display().to_string());
    if let Some(sha256) = tick.model_sha256() {
        meta.insert("model_sha256".to_owned(), sha256.to_owned());
    }
    meta.insert(
        "policy".to_owned(),
        options
            .policy
            .as_ref()
            .map_or_else(|| "defaults".to_owned(), |p| p.display().to_string()),
    );
    meta.insert(
        "profile".to_owned(),
        options
            .profile
            .as_ref()
            .map_or_else(|| "none".to_owned(), |p| p.display().to_string()),
    );
    meta.insert(
        "policy_hash".to_owned(),
        format!("{:#018x}", tick.policy_hash()),
    );
    meta.insert("kernel".to_owned(), tick.kernel_path().to_owned());
    meta.insert("imu_rate_hz".to_owned(), options.imu_rate_hz.to_string());
    // The reset gate's age limit: the offline check ([`tipguard_blackbox::reproduce`]) needs it.
    meta.insert(
        "reset_max_age_ns".to_owned(),
        options.reset_max_age_ns.to_string(),
    );
    meta.insert(
        "stale_after_ms".to_owned(),
        (tick.stale_after_ns() as f64 * 1e-6).to_string(),
    );
    meta.insert(
        "wire_version".to_owned(),
        tipguard_wire::WIRE_VERSION.to_string(),
    );
    meta.insert(
        "started_monotonic_ns".to_owned(),
        rt::monotonic_ns().to_string(),
    );
    meta.insert(
        "started_unix_ns".to_owned(),
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos())
            .to_string(),
    );
    meta
}

/// The heartbeat against the stale deadline: at most half of it, so a silent driver is
/// noticed within one and a half deadlines (a supervisor waiting for a longer heartbeat sleeps
/// through the gap it must judge).
///
/// # Errors
/// [`InitError::Heartbeat`] above half the deadline.
pub fn check_heartbeat(heartbeat_ns: u64, stale_after_ns: u64) -> Result<(), InitError> {
    if heartbeat_ns.saturating_mul(2) > stale_after_ns {
        return Err(InitError::Heartbeat {
            heartbeat_ms: heartbeat_ns as f64 * 1e-6,
            stale_after_ms: stale_after_ns as f64 * 1e-6,
        });
    }
    Ok(())
}

/// The IMU queue for a stale deadline at an IMU rate: the samples of one deadline and the
/// one arriving, `floor(deadline x rate) + 1`, at least 2. A sample that waited longer was
/// older than the deadline, so a stall leaves no backlog to judge as the present (what
/// overflows is a sequence gap, and the sample guard drops what is older still).
///
/// # Errors
/// [`InitError::ImuQueue`] for a rate that is not positive and finite, or a queue longer
/// than [`IMU_SETTINGS`](tipguard_ipc::IMU_SETTINGS) allows.
pub fn imu_queue_len(stale_after_ns: u64, rate_hz: f64) -> Result<usize, InitError> {
    let max = tipguard_ipc::IMU_SETTINGS.buffer_size;
    let needed = if rate_hz.is_finite() && rate_hz > 0.0 {
        ((stale_after_ns as f64 * 1e-9 * rate_hz).floor() + 1.0).clamp(2.0, u64::MAX as f64) as u64
    } else {
        0
    };
    match usize::try_from(needed) {
        Ok(len) if (1..=max).contains(&len) => Ok(len),
        _ => Err(InitError::ImuQueue {
            rate_hz,
            stale_after_ms: stale_after_ns as f64 * 1e-6,
            needed,
            max,
        }),
    }
}

/// Reads and validates a policy file; `None` gives the documented defaults. Every command that
/// takes `--policy` loads it here, so they report a bad file alike. Without a rover profile the
/// policy's own geometry is judged by ([`load_policy_for`] takes one).
///
/// # Errors
/// [`InitError::Policy`], naming the file.
pub fn load_policy(path: Option<&Path>) -> Result<PolicyConfig, InitError> {
    load_policy_with(path, None)
}

/// [`load_policy`] for a rover: with a `profile`, the geometry keys the policy leaves to their
/// defaults (all of them without a policy file) take the profile's values, and a policy that
/// sets one against the profile is refused ([`RoverProfile::apply_to`]). Returns the policy
/// and the profile read.
///
/// # Errors
/// [`InitError::Policy`] or [`InitError::Profile`] naming the file;
/// [`InitError::ProfileConflict`] naming the key and both values.
pub fn load_policy_for(
    path: Option<&Path>,
    profile: Option<&Path>,
) -> Result<(PolicyConfig, Option<RoverProfile>), InitError> {
    let rover = profile.map(RoverProfile::load).transpose()?;
    let config = load_policy_with(path, rover.as_ref().zip(profile))?;
    Ok((config, rover))
}

/// [`load_policy_for`] with a profile already read (`rover`: the profile and the file it is
/// named by in messages), for a command whose default rover is a shipped one.
///
/// # Errors
/// As [`load_policy_for`].
pub fn load_policy_with(
    path: Option<&Path>,
    rover: Option<(&RoverProfile, &Path)>,
) -> Result<PolicyConfig, InitError> {
    let mut loaded = match path {
        Some(path) => PolicyConfig::load(path)?,
        None => LoadedPolicy {
            config: PolicyConfig::default(),
            defaulted: PROFILE_KEYS.map(String::from).to_vec(),
            warnings: Vec::new(),
        },
    };
    let named = path.map_or_else(|| "defaults".to_owned(), |p| p.display().to_string());
    match rover {
        Some((rover, profile_path)) => {
            rover
                .apply_to(&mut loaded.config, &loaded.defaulted)
                .map_err(|source| InitError::ProfileConflict {
                    policy: named.clone(),
                    profile: profile_path.to_path_buf(),
                    source: Box::new(source),
                })?;
            // The profile's figures pass its own ranges; the policy's rules (a tip angle
            // above the warning margin, a centre of mass inside the wheels) are checked on
            // the result here, so a profile no policy can guard is named as the cause.
            loaded
                .config
                .validate()
                .map_err(|source| InitError::ProfileGeometry {
                    policy: named.clone(),
                    profile: profile_path.to_path_buf(),
                    source,
                })?;
            if loaded.config.tilt.imu_rotation_rpy_deg != [0.0; 3] {
                tracing::warn!(
                    profile = %profile_path.display(),
                    mount_rpy_deg = ?loaded.config.tilt.imu_rotation_rpy_deg,
                    "the IMU is turned on its mount: the tilt and stability guards judge the \
                     body frame, but the learned detector judges the sensor frame as its model \
                     was trained on; a model trained with another mount forecasts this one badly"
                );
            }
            let tip = tipguard_policies::TipAngles::from_config(&loaded.config.tilt);
            let tip_deg = [
                tip.left_rad,
                tip.right_rad,
                tip.forward_rad,
                tip.backward_rad,
            ]
            .map(|a| (a.to_degrees() * 100.0).round() / 100.0);
            tracing::info!(
                policy = %named,
                profile = %profile_path.display(),
                rover = %rover.name,
                tip_angles_left_right_forward_backward_deg = ?tip_deg,
                measured = %rover
                    .measured_geometry
                    .as_ref()
                    .map_or("no (the [rover] masses' centre of mass)", |m| m.source.as_str()),
                "the guards judge by the rover profile's geometry (the policy agrees with it)"
            );
        }
        None => {
            let geometry = loaded.defaulted_geometry();
            if path.is_none() {
                tracing::warn!(
                    geometry = %tipguard_policies::GEOMETRY_KEYS.join(", "),
                    "no --policy and no --profile: the tilt and stability guards judge by \
                     PLACEHOLDER rover geometry (the defaults of AsguardIV's size class); give \
                     the rover's --profile, or set [tilt] for this rover in a policy file"
                );
            } else if !geometry.is_empty() {
                tracing::warn!(
                    policy = %named,
                    defaulted = %geometry.join(", "),
                    "the policy leaves rover geometry to its PLACEHOLDER defaults and no \
                     --profile gives it: the tilt and stability guards judge by a rover of \
                     AsguardIV's size class, not this one"
                );
            }
        }
    }
    if path.is_some() && !loaded.defaulted.is_empty() {
        tracing::warn!(
            policy = %named,
            defaulted = %loaded.defaulted.join(", "),
            "the policy extends the defaults: these keys take their default (or the profile's)"
        );
    }
    for warning in &loaded.warnings {
        tracing::warn!(policy = %named, "{warning}");
    }
    Ok(loaded.config)
}

/// Loads and checks the model, the policy and the rover profile, and builds the tick.
///
/// # Errors
/// [`InitError`] naming the file and what is wrong with it.
pub fn load_tick(options: &Options) -> Result<Tick, InitError> {
    let model = ModelFile::load(&options.model)?;
    let sha256 = check_model(&model, options)?;
    check_imu_rate(&model, &options.model, options.imu_rate_hz)?;
    let (config, rover) = load_policy_for(options.policy.as_deref(), options.profile.as_deref())?;
    if let (Some(rover), Some(path)) = (&rover, &options.profile) {
        let profile_hz = f64::from(rover.imu_rate_hz);
        if ((options.imu_rate_hz - profile_hz) / profile_hz).abs() > 0.01 {
            return Err(InitError::ProfileRate {
                path: path.clone(),
                profile_hz,
                given_hz: options.imu_rate_hz,
            });
        }
    }
    let mut tick = build_tick(&model, &options.model, &config)?;
    if let Some(expected) = options.expect_policy_hash
        && tick.policy_hash() != expected
    {
        return Err(InitError::UnexpectedPolicy {
            policy: options
                .policy
                .as_ref()
                .map_or("defaults".to_owned(), |p| p.display().to_string()),
            expected,
            found: tick.policy_hash(),
        });
    }
    tick.set_model_sha256(sha256);
    tick.expect_imu_rate_hz(options.imu_rate_hz)
        .map_err(|source| InitError::Tick {
            path: options.model.clone(),
            source,
        })?;
    Ok(tick)
}

/// The model is the one that was written (its seal holds), the one the deployment names (when
/// it names one), and calibrated (unless the policy's thresholds are asked for). Returns its
/// seal.
fn check_model(model: &ModelFile, options: &Options) -> Result<String, InitError> {
    let path = || options.model.clone();
    model.check_seal().map_err(|source| InitError::ModelSeal {
        path: path(),
        source,
    })?;
    let found = model.content_sha256();
    if let Some(expected) = &options.expect_model_sha256
        && !expected.eq_ignore_ascii_case(&found)
    {
        return Err(InitError::UnexpectedModel {
            path: path(),
            expected: expected.clone(),
            found,
        });
    }
    if model.thresholds.is_none() && !options.policy_thresholds {
        return Err(InitError::NoThresholds { path: path() });
    }
    tracing::info!(
        model = %options.model.display(),
        content_sha256 = %found,
        expected = options.expect_model_sha256.is_some(),
        "model sealed and intact"
    );
    Ok(found)
}

/// The rate the model was trained at against the rate the supervisor is told the IMU runs at:
/// a window of `input_len` samples is another stretch of time at another rate, and the
/// thresholds were calibrated on the trained one. More than 1 % apart is refused. A model file
/// written before it carried its rate cannot be checked: that is logged, and it runs.
fn check_imu_rate(
    model: &ModelFile,
    path: &std::path::Path,
    imu_rate_hz: f64,
) -> Result<(), InitError> {
    match model.imu_rate_hz {
        Some(trained) if ((imu_rate_hz - trained) / trained).abs() > 0.01 => {
            Err(InitError::ImuRate {
                path: path.to_path_buf(),
                trained_hz: trained,
                given_hz: imu_rate_hz,
            })
        }
        Some(_) => Ok(()),
        None => {
            tracing::warn!(
                model = %path.display(),
                imu_rate_hz,
                "the model file does not say the IMU rate it was trained at: --imu-rate-hz \
                 cannot be checked against it"
            );
            Ok(())
        }
    }
}

/// [`load_tick`] from a model file, a policy file (`None`: the defaults) and a rover profile
/// (`None`: none), as the supervisor
/// loads them: for a tool that must build the very tick a run used (the black box's offline
/// check).
///
/// # Errors
/// [`InitError`] naming the file and what is wrong with it.
pub fn load_tick_from(
    model_path: &Path,
    policy: Option<&Path>,
    profile: Option<&Path>,
) -> Result<Tick, InitError> {
    let (config, _) = load_policy_for(policy, profile)?;
    build_tick(&ModelFile::load(model_path)?, model_path, &config)
}

fn build_tick(
    model: &ModelFile,
    model_path: &Path,
    config: &PolicyConfig,
) -> Result<Tick, InitError> {
    if model.thresholds.is_some() {
        tracing::info!("using the model file's calibrated thresholds (they replace the policy's)");
    }
    let tick = Tick::new(model, config).map_err(|source| InitError::Tick {
        path: model_path.to_path_buf(),
        source,
    })?;
    // A config that changes safety behaviour is printed in full, with its hash (also in every
    // status), when it takes effect.
    tracing::info!(
        policy_hash = %format_args!("{:#018x}", tick.policy_hash()),
        "effective policy:\n{}",
        tipguard_core::policy_for_model(config, model).to_toml_string()
    );
    Ok(tick)
}

/// The supervisor process's host: CLOCK_MONOTONIC and the tick thread's allocation counters.
#[derive(Debug, Clone, Copy, Default)]
pub struct ProcessHost;

impl Host for ProcessHost {
    /// # Real-time
    /// Does not allocate, lock or block (a vDSO clock read).
    #[inline]
    fn now_ns(&mut self) -> u64 {
        rt::monotonic_ns()
    }

    fn heap_allocations(&self) -> u64 {
        alloc::heap_allocations()
    }

    fn pool_allocations(&self) -> u64 {
        alloc::pool_allocations()
    }
}

/// The supervisor process's outbox: the command and status publishers, the log queue and the
/// latch store's writer.
struct Publishers<'a> {
    commands: &'a Publisher<SafetyCommand>,
    statuses: &'a Publisher<SupervisorStatus>,
    log: LogQueue,
    latch: LatchSender,
    /// Signs what goes out (`--keys`); `None`: unsigned.
    keys: Option<&'a SupervisorKeys>,
}

impl Outbox for Publishers<'_> {
    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn send_command(&mut self, command: &SafetyCommand) {
        let mut command = *command;
        if let Some(keys) = self.keys {
            sign(&mut command, &keys.command, source::SUPERVISOR);
        }
        let command = &command;
        if let Err(error) = self.commands.publish(command) {
            self.log.try_send(SupervisorEvent::PublishFailed {
                what: "command",
                error,
            });
        }
        self.log.try_record(Record::Command(*command));
    }

    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn send_status(&mut self, status: &SupervisorStatus) {
        let mut status = *status;
        if let Some(keys) = self.keys {
            sign(&mut status, &keys.status, source::SUPERVISOR);
        }
        let status = &status;
        if let Err(error) = self.statuses.publish(status) {
            self.log.try_send(SupervisorEvent::PublishFailed {
                what: "status",
                error,
            });
        }
        self.log.try_record(Record::Status(*status));
    }

    /// # Real-time
    /// Does not allocate, lock or block.
    fn log(&mut self, event: LogEvent) {
        self.log.try_send(event);
    }

    fn log_dropped(&self) -> u64 {
        self.log.dropped()
    }

    /// # Real-time
    /// Does not allocate, lock or block (a bounded queue's try_send).
    fn persist_latch(&mut self, latch: &LatchRecord) -> bool {
        self.latch.try_send(latch)
    }

    /// # Real-time
    /// Does not allocate, lock or block.
    fn latch_store_failed(&self) -> bool {
        self.latch.failed()
    }
}

/// Where a run started from: what the latch store said, and what it says now.
#[derive(Debug, Clone, Copy)]
struct Restored {
    /// The tick's start as the store gave it (or the `LATCH_STORE` stop that replaced it): the
    /// offline check restores the very same.
    from: LatchRecord,
    /// Whether the restart interlock holds from the start.
    interlock: bool,
    /// The record written back at start, saying the run is running; `None` when the write
    /// failed (the store's content is then not known).
    running: Option<LatchRecord>,
}

/// Starts `tick` from `from`, with the restart interlock when `interlock`: the one place the
/// live run and the offline check (`tipguard blackbox --check`) restore a start.
pub fn restore_start(tick: &mut Tick, from: &LatchRecord, interlock: bool) {
    if interlock {
        tick.restore_interlocked(from.stop_id, from.latched, from.cause);
    } else {
        tick.restore(from.stop_id, from.latched, from.cause);
    }
}

/// The latch store's record at start, into the tick: stop numbers go on from it, and a stop
/// latched there starts latched. A store whose run did not end cleanly (a kill, crash,
/// watchdog or power cut: `ended` false) starts the restart interlock (`RESTART`), which only
/// the operator's start lifts; a stored latched stop still needs its reset after it. The
/// tick's start is written back at once, saying the run is running, so a store that can be
/// read but not written is found at start, and a crash of this run leaves the interlock
/// behind. A store that cannot be trusted starts the tick latched for `LATCH_STORE` (stop 1,
/// or the stored number when only the write failed).
fn restore_latch(tick: &mut Tick, store: &LatchFile) -> Restored {
    let record = |stop_id: u64, latched: bool, cause: Cause| LatchRecord {
        stop_id,
        latched,
        cause,
        run_id: 0,
        stamp_ns: 0,
    };
    let stored = match store.load() {
        Ok(stored) => stored,
        Err(error) => {
            tracing::error!(
                "{error}: starting stopped (LATCH_STORE, stop 1) until the operator's reset, \
                 which rewrites the store"
            );
            let from = record(1, true, Cause::LATCH_STORE);
            restore_start(tick, &from, false);
            return Restored {
                from,
                interlock: false,
                running: None,
            };
        }
    };
    let r = stored.record;
    let interlock = stored.restarts_interlocked();
    restore_start(tick, &r, interlock);
    let running = LatchRecord {
        stop_id: tick.stop_id(),
        ..r
    };
    let write = store.write(&StoredLatch {
        record: running,
        boot_id: stored.boot_id.clone(),
        ended: false,
    });
    if let Err(error) = write {
        // Readable but not writable: the stored stop (or a new one after it) holds, with
        // LATCH_STORE, until a write succeeds and the operator resets it.
        let from = if r.latched {
            record(r.stop_id, true, r.cause | Cause::LATCH_STORE)
        } else {
            record(r.stop_id + 1, true, Cause::LATCH_STORE)
        };
        tracing::error!(
            "{error}: starting stopped ({}, stop {}) until the store can be written and the \
             operator resets",
            from.cause,
            from.stop_id
        );
        // Over the start from `r`: the same stop number or the next, latched now.
        restore_start(tick, &from, interlock);
        return Restored {
            from,
            interlock,
            running: None,
        };
    }
    if interlock {
        tracing::warn!(
            store = %store.path().display(),
            stop_id = tick.stop_id(),
            latched = r.latched,
            cause = %r.cause,
            last_run = format_args!("{:#018x}", r.run_id),
            boot_id = %stored.boot_id,
            "restart interlock: the last run did not end cleanly (a kill, crash, watchdog or \
             power cut); the rover stays stopped (RESTART) until the operator's start of stop \
             {} (`tipguard reset --start`){}",
            tick.stop_id(),
            if r.latched {
                ", then the stored stop's reset"
            } else {
                ""
            }
        );
    } else if r.latched {
        tracing::warn!(
            store = %store.path().display(),
            stop_id = r.stop_id,
            cause = %r.cause,
            boot_id = %stored.boot_id,
            "starting latched: the stored EmergencyStop holds until the operator's reset of \
             stop {}",
            r.stop_id
        );
    } else {
        tracing::info!(
            store = %store.path().display(),
            stop_id = r.stop_id,
            "latch store read: not latched, the last run ended cleanly"
        );
    }
    Restored {
        from: r,
        interlock,
        running: Some(running),
    }
}

/// Runs the supervisor on the calling thread until `shutdown` is set (by a signal handler) or
/// `max_ticks` sample ticks have run; publishes a final EmergencyStop command with
/// [`tipguard_wire::CommandKind::Shutdown`].
///
/// # Errors
/// [`InitError`] when it cannot start; after start it does not fail (a failed publish or
/// receive is logged and the loop goes on: silence makes the controllers stop).
pub fn run(options: &Options, shutdown: &AtomicBool) -> Result<Summary, InitError> {
    if options.budget_ns == 0 || options.budget_ns > u64::from(u32::MAX) {
        return Err(InitError::Budget {
            budget_ns: options.budget_ns,
        });
    }
    // A unit that asked for a watchdog never runs without one.
    let mut notifier = Notifier::from_env()?;
    let mut tick = load_tick(options)?;
    let keys = options
        .keys
        .as_deref()
        .map(SupervisorKeys::load)
        .transpose()?;
    check_heartbeat(options.heartbeat_ns, tick.stale_after_ns())?;
    if let Some(notifier) = &notifier {
        notifier.check_heartbeat(options.heartbeat_ns)?;
    }
    let imu_queue = imu_queue_len(tick.stale_after_ns(), options.imu_rate_hz)?;
    let store = LatchFile::new(options.latch_store.clone().ok_or(InitError::NoLatchStore)?);
    let restored = restore_latch(&mut tick, &store);

    let cleaned = tipguard_ipc::cleanup_dead_nodes();
    if cleaned > 0 {
        tracing::info!(cleaned, "removed the resources of dead iceoryx2 nodes");
    }
    let endpoint = Endpoint::new("tipguard-supervisor", options.services.clone())?;
    let commands = endpoint.publisher::<SafetyCommand>()?;
    let statuses = endpoint.publisher::<SupervisorStatus>()?;
    let imu = endpoint.subscriber_with_queue::<ImuSample>(imu_queue)?;
    let resets = endpoint.subscriber::<ResetRequest>()?;
    let waitset = new_waitset()?;
    let waiter = Waiter::new(options.wake, &imu, &waitset)?;

    let run_id = crate::new_run_id();
    let recorder = options
        .record
        .clone()
        .map(|config| {
            Recorder::create(
                config,
                run_id,
                recording_metadata(options, &tick, restored),
                rt::clock_anchor,
            )
        })
        .transpose()?;
    // Before the RT options: the logger thread must not inherit the tick thread's CPU and
    // SCHED_FIFO (threads inherit both from their creator); it also keeps off the tick's CPU,
    // so the logger and the black box never preempt the tick.
    let (logger, log) = Logger::spawn_recording(log_queue_len(options), recorder, options.cpu);
    let latch_writer = LatchWriter::spawn(store, latch::boot_id(), options.cpu, restored.running)
        .map_err(InitError::LatchWriter)?;
    rt::apply_thread_options(options.cpu, options.fifo_priority, options.lock_memory);

    tick.warm_up().map_err(|source| InitError::WarmUp {
        path: options.model.clone(),
        source,
    })?;
    let (mse_threshold, mae_threshold) = tick.thresholds();
    tracing::info!(
        model = %options.model.display(),
        kernel = tick.kernel_path(),
        input_len = tick.shape().input_len,
        output_len = tick.shape().output_len,
        stale_after_ms = tick.stale_after_ns() / 1_000_000,
        imu_rate_hz = options.imu_rate_hz,
        imu_queue,
        budget_us = options.budget_ns / 1000,
        wake = options.wake.name(),
        imu = %options.services.imu,
        command = %options.services.command,
        status = %options.services.status,
        reset = %options.services.reset,
        reset_max_age_ms = options.reset_max_age_ns / 1_000_000,
        black_channel = if keys.is_some() {
            "signed commands and statuses, verified requests"
        } else {
            "off (no --keys): unsigned, any process of this user can reset"
        },
        "supervisor running"
    );
    let gate = ResetGate::new(run_id, options.reset_max_age_ns);

    let status = SupervisorStatus {
        mse_threshold,
        mae_threshold,
        budget_ns: options.budget_ns as u32,
        wake_mode: options.wake as u8,
        policy_hash: tick.policy_hash(),
        model_hash: tick.model_hash(),
        ..SupervisorStatus::default()
    };
    let outbox = Publishers {
        commands: &commands,
        statuses: &statuses,
        log,
        latch: latch_writer.sender(),
        keys: keys.as_ref(),
    };
    let mut state = Engine::new(tick, outbox, ProcessHost, gate, options.budget_ns, status);
    if let Some(notifier) = notifier.as_mut() {
        notifier.ready().map_err(|source| NotifyError::Socket {
            path: std::env::var("NOTIFY_SOCKET").unwrap_or_default(),
            source,
        })?;
        tracing::info!(
            watchdog_ping_ms = notifier.ping_every_ns().map(|ns| ns / 1_000_000),
            "told the service manager: ready"
        );
    }
    let heartbeat_ns = options.heartbeat_ns;
    let max_ticks = options.max_ticks.unwrap_or(u64::MAX);

    // From here on the tick thread does not touch the heap.
    alloc::track_this_thread();
    state.start_counting();
    let mut last_publish_ns = rt::monotonic_ns();
    // The IMU driver is the publisher of the first sample; a sample from any other (the
    // driver died and another process took its slot) is rejected and stops the rover.
    let mut driver: Option<u128> = None;
    while !shutdown.load(Ordering::Relaxed) && state.ticks() < max_ticks {
        let elapsed_ns = rt::monotonic_ns().saturating_sub(last_publish_ns);
        let timeout = Duration::from_nanos(heartbeat_ns.saturating_sub(elapsed_ns));
        let wake = waiter.wait(timeout);
        let mut start_ns = rt::monotonic_ns();
        let mut ticked = false;
        if wake.is_err() {
            state.outbox().log.try_send(SupervisorEvent::InputFailed);
        }
        while state.ticks() < max_ticks {
            match imu.receive() {
                Ok(Some(sample)) => {
                    let received_ns = rt::monotonic_ns();
                    let origin = sample.origin().value();
                    let value = *sample;
                    drop(sample);
                    let foreign = *driver.get_or_insert(origin) != origin;
                    state.outbox().log.try_record(Record::Imu {
                        sample: value,
                        received_ns,
                        foreign,
                    });
                    if !foreign {
                        ticked |= state.on_sample(&value, start_ns, received_ns);
                    } else {
                        state.on_foreign_sample(&value, start_ns, received_ns);
                        ticked = true;
                    }
                    start_ns = rt::monotonic_ns();
                }
                Ok(None) => break,
                Err(_) => {
                    state.outbox().log.try_send(SupervisorEvent::InputFailed);
                    break;
                }
            }
        }
        let now_ns = rt::monotonic_ns();
        if ticked {
            last_publish_ns = now_ns;
        } else if matches!(wake, Ok(Wake::TimedOut))
            || now_ns.saturating_sub(last_publish_ns) >= heartbeat_ns
        {
            state.on_silence(now_ns);
            last_publish_ns = now_ns;
        }
        poll_resets(&mut state, &resets);
        // Only this loop pings: a stalled or hung loop stops the pings.
        if let Some(notifier) = notifier.as_mut() {
            notifier.pet(rt::monotonic_ns());
        }
    }
    if let Some(notifier) = notifier.as_mut() {
        notifier.stopping();
        if notifier.missed() > 0 {
            tracing::warn!(
                missed = notifier.missed(),
                "the service manager's socket refused notifications (its queue was full)"
            );
        }
    }
    // An interlock the operator never lifted outlives a clean shutdown too.
    let interlocked = state.is_interlocked();
    let (summary, outbox) = state.finish();
    alloc::untrack_this_thread();
    drop(outbox);
    // The last latch change is on disk before the process ends, and the store says this run
    // ended cleanly (its Shutdown command went out, in `finish`), unless the interlock holds
    // or the writer never got the last latch state (its queue was full: a stuck disk), which
    // must not be stored as a clean end over an older record.
    if !summary.latch_handed_over {
        tracing::error!(
            "the last latch change never reached the store's writer: the run is not stored as \
             ended cleanly, so the next start holds the restart interlock"
        );
    }
    latch_writer.stop(latch::ends_cleanly(summary.latch_handed_over, interlocked));
    logger.stop();
    Ok(summary)
}

/// Handles up to [`RESETS_PER_WAKE`] queued reset requests; never waits for one (the reset
/// service has no wake-up of its own: a request is seen on the next tick or heartbeat, within
/// the heartbeat interval).
///
/// # Real-time
/// Does not allocate (counted; beyond iceoryx2's per-loan box, pool-served), lock or block.
fn poll_resets(state: &mut Engine<Publishers<'_>, ProcessHost>, resets: &Subscriber<ResetRequest>) {
    for _ in 0..RESETS_PER_WAKE {
        match resets.receive() {
            Ok(Some(sample)) => {
                // Copied out of shared memory, then verified before any other field.
                let request = *sample;
                drop(sample);
                let received_ns = rt::monotonic_ns();
                let forged = state
                    .outbox()
                    .keys
                    .is_some_and(|keys| verify(&request, &keys.reset, source::OPERATOR).is_err());
                state.outbox().log.try_record(Record::Reset {
                    request,
                    received_ns,
                    forged,
                });
                if forged {
                    state.on_forged_reset(&request, received_ns);
                } else {
                    state.on_reset(&request, received_ns);
                }
            }
            Ok(None) => break,
            Err(_) => {
                state
                    .outbox()
                    .log
                    .try_send(SupervisorEvent::ResetInputFailed);
                break;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    #[test]
    fn a_heartbeat_must_be_below_the_stale_deadline() {
        assert!(check_heartbeat(5 * MS, 50 * MS).is_ok());
        assert!(check_heartbeat(25 * MS, 50 * MS).is_ok());
        for heartbeat in [25 * MS + 1, 50 * MS, 3_600_000 * MS] {
            let text = check_heartbeat(heartbeat, 50 * MS).unwrap_err().to_string();
            assert!(
                text.contains("heartbeat") && text.contains("stale_after_ms = 50"),
                "{text}"
            );
        }
    }

    #[test]
    fn the_imu_queue_holds_one_stale_deadline_at_the_imu_rate() {
        assert_eq!(imu_queue_len(50 * MS, 100.0).unwrap(), 6);
        assert_eq!(imu_queue_len(200 * MS, 100.0).unwrap(), 21);
        assert_eq!(imu_queue_len(400 * MS, 10_000.0).unwrap(), 4001);
        // Never fewer than the sample arriving and one more.
        assert_eq!(imu_queue_len(MS / 1000, 100.0).unwrap(), 2);
    }

    #[test]
    fn an_imu_queue_the_service_cannot_hold_or_a_bad_rate_is_refused_saying_why() {
        let text = imu_queue_len(1000 * MS, 10_000.0).unwrap_err().to_string();
        assert!(text.contains("10001") && text.contains("4096"), "{text}");
        assert!(text.contains("stale_after_ms"), "{text}");
        for rate in [0.0, -100.0, f64::NAN, f64::INFINITY] {
            assert!(
                matches!(
                    imu_queue_len(50 * MS, rate),
                    Err(InitError::ImuQueue { needed: 0, .. })
                ),
                "rate {rate}"
            );
        }
    }

    #[test]
    fn a_model_trained_at_another_imu_rate_is_refused_naming_both_rates() {
        let shipped =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/paper_sim.json");
        let mut options = Options::new(shipped.clone());
        options.policy = Some(shipped.with_file_name("policy_sim.toml"));
        // The shipped model says 100 Hz.
        options.imu_rate_hz = 100.0;
        assert!(load_tick(&options).is_ok());
        // Within 1 %: the same rate, measured.
        options.imu_rate_hz = 100.5;
        assert!(load_tick(&options).is_ok());
        for rate in [50.0, 1000.0] {
            options.imu_rate_hz = rate;
            let e = load_tick(&options).unwrap_err();
            assert!(
                matches!(e, InitError::ImuRate { trained_hz: 100.0, given_hz, .. } if given_hz == rate),
                "{e}"
            );
            let text = e.to_string();
            assert!(
                text.contains("paper_sim.json") && text.contains("100 Hz"),
                "{text}"
            );
        }
    }

    #[test]
    fn a_rover_profile_at_another_imu_rate_is_refused_naming_both_rates() {
        let shipped =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/paper_sim.json");
        let mut options = Options::new(shipped.clone());
        options.policy = Some(shipped.with_file_name("policy_sim.toml"));
        options.profile = Some(shipped.with_file_name("../profiles/asguard.toml"));
        assert!(load_tick(&options).is_ok());
        let dir =
            std::env::temp_dir().join(format!("tipguard-profile-rate-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let fast = dir.join("fast.toml");
        let text = tipguard_profile::ASGUARD_TOML.replace("imu_rate_hz = 100", "imu_rate_hz = 200");
        std::fs::write(&fast, text).unwrap();
        options.profile = Some(fast);
        let e = load_tick(&options).unwrap_err();
        assert!(
            matches!(
                e,
                InitError::ProfileRate {
                    profile_hz: 200.0,
                    given_hz: 100.0,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("fast.toml"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// Red team (issue 30 finding 6): a model file changed after it was written (one weight,
    /// as a bit flip or an edit would), and a model whose thresholds were removed (the policy's
    /// took their place without a word), ran. Both are refused at start, naming the file.
    #[test]
    fn a_model_changed_after_it_was_written_or_without_thresholds_is_refused() {
        let shipped =
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/paper_sim.json");
        let dir = std::env::temp_dir().join(format!("tipguard-model-seal-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let mut options = Options::new(shipped.clone());
        options.policy = Some(shipped.with_file_name("policy_sim.toml"));
        assert!(load_tick(&options).is_ok(), "the shipped model runs");

        // One weight changed in the text: the first digit after "weight_ih".
        let text = std::fs::read_to_string(&shipped).unwrap();
        let at = text.find("\"weight_ih\"").unwrap();
        let digit = at
            + text[at..]
                .find(|c: char| c.is_ascii_digit() && c != '0')
                .unwrap();
        let mut changed = text.clone().into_bytes();
        changed[digit] = if changed[digit] == b'9' {
            b'8'
        } else {
            changed[digit] + 1
        };
        let edited = dir.join("edited.json");
        std::fs::write(&edited, changed).unwrap();
        options.model = edited;
        let e = load_tick(&options).expect_err("a changed weight must be refused");
        assert!(e.to_string().contains("edited.json"), "{e}");

        // The thresholds removed, the file otherwise intact as a writer would leave it.
        let mut model = ModelFile::load(&shipped).unwrap();
        model.thresholds = None;
        let bare = dir.join("bare.json");
        std::fs::write(&bare, model.to_json_string()).unwrap();
        options.model = bare;
        let e = load_tick(&options).expect_err("a model without thresholds must be refused");
        assert!(e.to_string().contains("bare.json"), "{e}");
        assert!(matches!(e, InitError::NoThresholds { .. }), "{e}");
        // Unless the policy's are meant, said by a flag.
        options.policy_thresholds = true;
        assert!(load_tick(&options).is_ok());
        options.policy_thresholds = false;

        // The architecture edited (output_len 5 to 1), the seal left as it was.
        let edited_len = dir.join("len.json");
        std::fs::write(
            &edited_len,
            text.replacen("\"output_len\": 5", "\"output_len\": 1", 1),
        )
        .unwrap();
        options.model = edited_len;
        let e = load_tick(&options).expect_err("an edited size must be refused");
        assert!(
            matches!(
                e,
                InitError::ModelSeal {
                    source: SealError::Broken { .. },
                    ..
                }
            ),
            "{e}"
        );

        // The deployment names the model it must run: another (intact) one is refused.
        options.model = shipped.clone();
        let sealed = ModelFile::load(&shipped).unwrap().content_sha256();
        options.expect_model_sha256 = Some(sealed.clone());
        let tick = load_tick(&options).unwrap();
        assert_eq!(tick.model_sha256(), Some(sealed.as_str()));
        assert_ne!(tick.model_hash(), 0);
        options.model = shipped.with_file_name("tuned_sim.json");
        let e = load_tick(&options).expect_err("another model than the deployment's");
        assert!(matches!(e, InitError::UnexpectedModel { .. }), "{e}");
        assert!(e.to_string().contains("tuned_sim.json"), "{e}");

        // And the policy it must run: its effective hash.
        options.model = shipped.clone();
        options.expect_model_sha256 = None;
        options.expect_policy_hash = Some(tick.policy_hash());
        assert!(load_tick(&options).is_ok());
        options.expect_policy_hash = Some(tick.policy_hash() ^ 1);
        let e = load_tick(&options).expect_err("another policy than the deployment's");
        assert!(matches!(e, InitError::UnexpectedPolicy { .. }), "{e}");
        assert!(e.to_string().contains("policy_sim.toml"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_model_file_that_does_not_say_its_rate_runs_at_any() {
        let mut model = ModelFile::load(
            std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../models/paper_sim.json"),
        )
        .unwrap();
        model.imu_rate_hz = None;
        for rate in [10.0, 100.0, 10_000.0] {
            assert!(check_imu_rate(&model, std::path::Path::new("m.json"), rate).is_ok());
        }
    }
}
