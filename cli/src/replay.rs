//! `tipguard replay TRIAL`: publishes a trial's IMU samples on the IMU service at real time or
//! N times faster, with fault injection: dropped samples (a rate or a burst), NaN, a stuck axis,
//! spikes, delay and jitter, duplicates, reordering, stopping mid-stream, and dying.
//!
//! `TRIAL` may be an MCAP file: a supervisor's black box (`--record`), whose samples are
//! re-sent as the IMU driver sent them (another publisher's left out, and counted), or a trial
//! converted with `tipguard convert`.
//!
//! `tipguard_supervisor::faults::plan` turns the trial and the faults into the exact
//! emissions (pure, seeded, tested); `run` only sleeps until each emission's time and
//! publishes it.
//!
//! Each fault and the reaction it should get: `tipguard_supervisor::faults`.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use tipguard_ipc::{
    Endpoint, NodeError, PublishError, PublisherError, ServiceNames, SubscriberError,
};
use tipguard_supervisor::faults::{End, Faults, plan};
use tipguard_trials::{LoadError, Trial};
use tipguard_wire::{AXES, AXIS_NAMES};
use tipguard_wire::{ImuSample, SafetyCommand};

/// Arguments of `tipguard replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The trial (project CSV or BorealTC layout), or an MCAP file (a black box, or a trial
    /// converted to MCAP).
    trial: PathBuf,
    /// Service prefix: PREFIX/imu (the supervisor's `--prefix`).
    #[arg(long, default_value = "tipguard")]
    prefix: String,
    /// Times real time (1 = the trial's own pace; 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0, value_parser = crate::flags::speed_factor)]
    speed: f64,
    /// Seed of the random faults (drop rate, jitter).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Drop each sample with this probability.
    #[arg(long, default_value_t = 0.0, value_parser = crate::flags::probability)]
    drop_rate: f64,
    /// Drop LEN samples from index AT (repeatable).
    #[arg(long, value_name = "AT:LEN")]
    drop_burst: Vec<String>,
    /// NaN on every axis for LEN samples (default 1) from index AT (repeatable).
    #[arg(long, value_name = "AT[:LEN]")]
    nan: Vec<String>,
    /// Hold AXIS (ax ay az gx gy gz, or 0-5) at its value at AT for LEN samples (repeatable).
    #[arg(long, value_name = "AXIS:AT:LEN")]
    stuck: Vec<String>,
    /// Add VALUE to AXIS at sample AT (repeatable).
    #[arg(long, value_name = "AXIS:AT:VALUE")]
    spike: Vec<String>,
    /// Pause MS milliseconds before sample AT; later samples shift (repeatable).
    #[arg(long, value_name = "AT:MS")]
    delay: Vec<String>,
    /// Send each sample up to this many ms late (uniform, not cumulative).
    #[arg(long, default_value_t = 0.0, value_parser = crate::flags::milliseconds)]
    jitter_ms: f64,
    /// Send sample AT twice (repeatable).
    #[arg(long, value_name = "AT")]
    duplicate: Vec<usize>,
    /// Send sample AT+1 before sample AT (repeatable).
    #[arg(long, value_name = "AT")]
    reorder: Vec<usize>,
    /// Stop publishing after N samples and stay silent for `--linger-s`.
    #[arg(long, value_name = "N")]
    stop_after: Option<usize>,
    /// Die (abort, no clean-up) after N samples.
    #[arg(long, value_name = "N")]
    die_after: Option<usize>,
    /// Seconds to stay alive and silent after the last sample.
    #[arg(long, default_value_t = 0.0, value_parser = crate::flags::seconds)]
    linger_s: f64,
    /// Start at once instead of waiting (up to 30 s) for the supervisor's first command.
    #[arg(long)]
    no_wait: bool,
}

/// Why `tipguard replay` failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayCommandError {
    /// The trial could not be loaded.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The MCAP file could not be read.
    #[error(transparent)]
    Mcap(#[from] tipguard_blackbox::ConvertError),
    /// A fault argument is malformed.
    #[error("--{flag} {value:?}: {problem}")]
    Fault {
        /// The flag.
        flag: &'static str,
        /// Its value.
        value: String,
        /// What is wrong.
        problem: String,
    },
    /// The node could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The IMU publisher could not be created.
    #[error(transparent)]
    Publisher(#[from] PublisherError),
    /// The command subscriber (to wait for the supervisor) could not be created.
    #[error(transparent)]
    Subscriber(#[from] SubscriberError),
    /// No supervisor answered.
    #[error(
        "no supervisor command on {service:?} within 30 s (start the supervisor, or --no-wait)"
    )]
    NoSupervisor {
        /// The command service.
        service: String,
    },
    /// Publishing failed.
    #[error(transparent)]
    Publish(#[from] PublishError),
}

fn fault(flag: &'static str, value: &str, problem: impl Into<String>) -> ReplayCommandError {
    ReplayCommandError::Fault {
        flag,
        value: value.to_owned(),
        problem: problem.into(),
    }
}

fn fields<'a>(
    flag: &'static str,
    value: &'a str,
    min: usize,
    max: usize,
) -> Result<Vec<&'a str>, ReplayCommandError> {
    let parts: Vec<&str> = value.split(':').collect();
    if !(min..=max).contains(&parts.len()) {
        return Err(fault(
            flag,
            value,
            format!("expected {min} to {max} fields separated by ':'"),
        ));
    }
    Ok(parts)
}

fn index(flag: &'static str, value: &str, text: &str) -> Result<usize, ReplayCommandError> {
    text.parse()
        .map_err(|_| fault(flag, value, format!("{text:?} is not a sample index")))
}

fn axis(flag: &'static str, value: &str, text: &str) -> Result<usize, ReplayCommandError> {
    let short = ["ax", "ay", "az", "gx", "gy", "gz"];
    short
        .iter()
        .position(|&s| s == text)
        .or_else(|| AXIS_NAMES.iter().position(|&s| s == text))
        .or_else(|| text.parse().ok().filter(|&i: &usize| i < AXES))
        .ok_or_else(|| {
            fault(
                flag,
                value,
                format!("{text:?} is no axis (ax ay az gx gy gz or 0-5)"),
            )
        })
}

/// The faults of the command line.
///
/// # Errors
/// [`ReplayCommandError::Fault`] naming the flag and what is wrong.
fn faults_from_args(args: &Args) -> Result<Faults, ReplayCommandError> {
    // --drop-rate, --jitter-ms, --speed and --linger-s are range-checked by clap
    // (crate::flags).
    let mut f = Faults {
        drop_rate: args.drop_rate,
        jitter_ns: (args.jitter_ms * 1e6) as u64,
        duplicates: args.duplicate.clone(),
        reorders: args.reorder.clone(),
        stop_after: args.stop_after,
        die_after: args.die_after,
        seed: args.seed,
        ..Faults::default()
    };
    for v in &args.drop_burst {
        let p = fields("drop-burst", v, 2, 2)?;
        f.drop_bursts
            .push((index("drop-burst", v, p[0])?, index("drop-burst", v, p[1])?));
    }
    for v in &args.nan {
        let p = fields("nan", v, 1, 2)?;
        let len = if p.len() == 2 {
            index("nan", v, p[1])?
        } else {
            1
        };
        f.nans.push((index("nan", v, p[0])?, len));
    }
    for v in &args.stuck {
        let p = fields("stuck", v, 3, 3)?;
        f.stuck.push((
            axis("stuck", v, p[0])?,
            index("stuck", v, p[1])?,
            index("stuck", v, p[2])?,
        ));
    }
    for v in &args.spike {
        let p = fields("spike", v, 3, 3)?;
        let value: f32 = p[2]
            .parse()
            .map_err(|_| fault("spike", v, format!("{:?} is not a number", p[2])))?;
        f.spikes
            .push((axis("spike", v, p[0])?, index("spike", v, p[1])?, value));
    }
    for v in &args.delay {
        let p = fields("delay", v, 2, 2)?;
        let ms = crate::flags::milliseconds(p[1]).map_err(|problem| fault("delay", v, problem))?;
        f.delays.push((index("delay", v, p[0])?, (ms * 1e6) as u64));
    }
    Ok(f)
}

/// The stamps and IMU values to send: a trial's, or an MCAP file's driver samples.
///
/// # Errors
/// The file cannot be loaded; the error names it.
fn load_samples(path: &Path) -> Result<(Vec<u64>, Vec<[f32; AXES]>), ReplayCommandError> {
    if tipguard_blackbox::is_mcap(path) {
        let (imu, foreign) = tipguard_blackbox::read_imu(path)?;
        if foreign > 0 {
            println!(
                "replay: {foreign} samples of {} came from another publisher than its IMU \
                 driver; they are not re-sent",
                path.display()
            );
        }
        return Ok(imu.iter().map(|s| (s.stamp_ns, s.values)).unzip());
    }
    let trial = Trial::load_any(path)?;
    Ok((trial.stamps_ns().to_vec(), trial.samples().to_vec()))
}

/// Runs `tipguard replay`.
pub fn run(args: Args) -> Result<(), ReplayCommandError> {
    let faults = faults_from_args(&args)?;
    let (stamps, samples) = load_samples(&args.trial)?;
    let plan = plan(&stamps, &samples, &faults, args.speed);

    let names = ServiceNames::with_prefix(&args.prefix);
    let endpoint = Endpoint::new("tipguard-replay", names)?;
    let imu = endpoint.publisher::<ImuSample>()?;
    if !args.no_wait {
        // The IMU service keeps no history: samples before the supervisor subscribed are lost.
        let commands = endpoint.subscriber::<SafetyCommand>()?;
        let start = Instant::now();
        while commands.receive_latest().ok().flatten().is_none() {
            if start.elapsed() > Duration::from_secs(30) {
                return Err(ReplayCommandError::NoSupervisor {
                    service: commands.service().to_owned(),
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    println!(
        "replay: {} ({} samples) on {} at {}x: {} to send, {} dropped, then {:?}",
        args.trial.display(),
        samples.len(),
        imu.service(),
        args.speed,
        plan.emissions.len(),
        plan.dropped,
        plan.end
    );
    let start = Instant::now();
    for emission in &plan.emissions {
        let due = start + Duration::from_nanos(emission.at_ns);
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
        imu.publish(&emission.sample)?;
    }
    match plan.end {
        End::Die => {
            println!("replay: dying after {} samples", plan.emissions.len());
            std::process::abort();
        }
        End::Stop => println!("replay: stopped after {} samples", plan.emissions.len()),
        End::Finish => println!("replay: done, {} samples sent", plan.emissions.len()),
    }
    std::thread::sleep(Duration::from_secs_f64(args.linger_s));
    Ok(())
}
