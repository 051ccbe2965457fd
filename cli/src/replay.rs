//! `tipguard replay TRIAL`: publishes a trial's IMU samples on the IMU service at real time or
//! N times faster, with fault injection: dropped samples (a rate or a burst), NaN, a stuck axis,
//! spikes, delay and jitter, duplicates, reordering, stopping mid-stream, and dying.
//!
//! [`plan`] turns the trial and the faults into the exact emissions (pure, seeded, tested);
//! `run` only sleeps until each emission's time and publishes it.
//!
//! What each fault should make the supervisor do (the policies' sample guard and deadline):
//!
//! | fault | `--flag` | the supervisor |
//! |---|---|---|
//! | dropped sample(s) | `--drop-rate P`, `--drop-burst AT:LEN` | `SEQUENCE_GAP` (warning), window refill |
//! | NaN | `--nan AT[:LEN]` | sample rejected, `NON_FINITE`; 3 in a row: EmergencyStop |
//! | stuck axis | `--stuck AXIS:AT:LEN` | `STUCK_AXIS` after 100 equal values: EmergencyStop |
//! | spike | `--spike AXIS:AT:VALUE` | large residual; at full scale `SATURATED` (slow down) |
//! | delay | `--delay AT:MS` | past the stale deadline: `STALE_INPUT` EmergencyStop; a time gap on resume |
//! | jitter | `--jitter-ms J` | none while J stays under the stale deadline |
//! | duplicate | `--duplicate AT` | the copy is rejected, `TIME_ORDER` (warning) |
//! | reorder | `--reorder AT` | the late one is rejected, `TIME_ORDER` and a gap |
//! | stop mid-stream | `--stop-after N` | `STALE_INPUT` EmergencyStop after the deadline |
//! | die | `--die-after N` | as stop; the dead node's resources are cleaned by the next start |

use std::path::PathBuf;
use std::time::{Duration, Instant};

use tipguard_ipc::{
    Endpoint, ImuSample, NodeError, PublishError, PublisherError, SafetyCommand, ServiceNames,
    SubscriberError,
};
use tipguard_policies::{AXES, AXIS_NAMES};
use tipguard_trials::{LoadError, Trial};

/// Arguments of `tipguard replay`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The trial (project CSV or BorealTC layout).
    trial: PathBuf,
    /// Service prefix: PREFIX/imu (the supervisor's `--prefix`).
    #[arg(long, default_value = "tipguard")]
    prefix: String,
    /// Times real time (1 = the trial's own pace; 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    speed: f64,
    /// Seed of the random faults (drop rate, jitter).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Drop each sample with this probability.
    #[arg(long, default_value_t = 0.0)]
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
    #[arg(long, default_value_t = 0.0)]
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
    #[arg(long, default_value_t = 0.0)]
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

/// The faults to inject, parsed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Faults {
    /// Probability of dropping each sample.
    pub drop_rate: f64,
    /// `(at, len)` bursts of dropped samples.
    pub drop_bursts: Vec<(usize, usize)>,
    /// `(at, len)` runs of NaN samples.
    pub nans: Vec<(usize, usize)>,
    /// `(axis, at, len)` stuck axes.
    pub stuck: Vec<(usize, usize, usize)>,
    /// `(axis, at, value)` spikes.
    pub spikes: Vec<(usize, usize, f32)>,
    /// `(at, ns)` pauses.
    pub delays: Vec<(usize, u64)>,
    /// Largest jitter (ns).
    pub jitter_ns: u64,
    /// Samples sent twice.
    pub duplicates: Vec<usize>,
    /// Samples sent after their successor.
    pub reorders: Vec<usize>,
    /// Stop after this many emissions.
    pub stop_after: Option<usize>,
    /// Die after this many emissions.
    pub die_after: Option<usize>,
    /// Seed of the random faults.
    pub seed: u64,
}

/// One sample to publish `at_ns` after the start.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Emission {
    /// Send time after the start (ns).
    pub at_ns: u64,
    /// The sample (the trial's stamp; `seq` = index in the trial).
    pub sample: ImuSample,
}

/// How the replay ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum End {
    /// After the last sample.
    Finish,
    /// Silent after `--stop-after`.
    Stop,
    /// `abort()` after `--die-after`.
    Die,
}

/// The whole replay, decided before the first sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Plan {
    /// In send order.
    pub emissions: Vec<Emission>,
    /// What happens after them.
    pub end: End,
    /// Samples dropped.
    pub dropped: usize,
}

/// xorshift64*: small, seeded, the same stream everywhere.
struct Rng(u64);

impl Rng {
    fn unit(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// The emissions of a trial (`stamps_ns`, `samples` of equal length) under `faults`, paced at
/// `speed` times real time (0: all at once).
pub fn plan(stamps_ns: &[u64], samples: &[[f32; AXES]], faults: &Faults, speed: f64) -> Plan {
    let mut rng = Rng(faults.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1);
    let t0 = stamps_ns.first().copied().unwrap_or(0);
    let within = |ranges: &[(usize, usize)], i: usize| {
        ranges
            .iter()
            .any(|&(at, len)| (at..at.saturating_add(len)).contains(&i))
    };
    let mut emissions = Vec::with_capacity(samples.len());
    let mut dropped = 0;
    let mut shift_ns = 0u64;
    for (i, (&stamp, raw)) in stamps_ns.iter().zip(samples).enumerate() {
        for &(at, ns) in &faults.delays {
            if at == i {
                shift_ns += ns;
            }
        }
        let random_drop = faults.drop_rate > 0.0 && rng.unit() < faults.drop_rate;
        let jitter = if faults.jitter_ns > 0 {
            (rng.unit() * faults.jitter_ns as f64) as u64
        } else {
            0
        };
        if random_drop || within(&faults.drop_bursts, i) {
            dropped += 1;
            continue;
        }
        let mut values = *raw;
        for &(axis, at, len) in &faults.stuck {
            if (at..at.saturating_add(len)).contains(&i) {
                values[axis] = samples[at.min(samples.len() - 1)][axis];
            }
        }
        for &(axis, at, value) in &faults.spikes {
            if at == i {
                values[axis] += value;
            }
        }
        if within(&faults.nans, i) {
            values = [f32::NAN; AXES];
        }
        let paced = if speed > 0.0 {
            ((stamp - t0) as f64 / speed) as u64
        } else {
            0
        };
        let emission = Emission {
            at_ns: paced + shift_ns + jitter,
            sample: ImuSample {
                seq: i as u64,
                stamp_ns: stamp,
                values,
            },
        };
        emissions.push(emission);
        if faults.duplicates.contains(&i) {
            emissions.push(emission);
        }
    }
    // Reorder by sample index: the emission of sample AT goes after that of AT + 1.
    for &at in &faults.reorders {
        let pos = emissions.iter().position(|e| e.sample.seq == at as u64);
        if let Some(p) = pos
            && p + 1 < emissions.len()
        {
            let (a, b) = (emissions[p], emissions[p + 1]);
            emissions[p] = Emission {
                at_ns: a.at_ns,
                ..b
            };
            emissions[p + 1] = Emission {
                at_ns: b.at_ns,
                ..a
            };
        }
    }
    let mut end = End::Finish;
    let cut = match (faults.stop_after, faults.die_after) {
        (Some(s), Some(d)) if d <= s => Some((d, End::Die)),
        (Some(s), _) => Some((s, End::Stop)),
        (None, Some(d)) => Some((d, End::Die)),
        (None, None) => None,
    };
    if let Some((n, kind)) = cut
        && n < emissions.len()
    {
        emissions.truncate(n);
        end = kind;
    }
    Plan {
        emissions,
        end,
        dropped,
    }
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

impl Faults {
    /// The faults of the command line.
    ///
    /// # Errors
    /// [`ReplayCommandError::Fault`] naming the flag and what is wrong.
    pub fn from_args(args: &Args) -> Result<Faults, ReplayCommandError> {
        if !(0.0..=1.0).contains(&args.drop_rate) {
            return Err(fault(
                "drop-rate",
                &args.drop_rate.to_string(),
                "not within 0 to 1",
            ));
        }
        if !(args.jitter_ms >= 0.0 && args.jitter_ms.is_finite()) {
            return Err(fault(
                "jitter-ms",
                &args.jitter_ms.to_string(),
                "not a duration",
            ));
        }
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
            let ms: f64 = p[1]
                .parse()
                .ok()
                .filter(|ms: &f64| *ms >= 0.0 && ms.is_finite())
                .ok_or_else(|| fault("delay", v, format!("{:?} is not a duration in ms", p[1])))?;
            f.delays.push((index("delay", v, p[0])?, (ms * 1e6) as u64));
        }
        Ok(f)
    }
}

/// Runs `tipguard replay`.
pub fn run(args: Args) -> Result<(), ReplayCommandError> {
    let faults = Faults::from_args(&args)?;
    if !(args.speed >= 0.0 && args.speed.is_finite()) {
        return Err(fault("speed", &args.speed.to_string(), "not a factor >= 0"));
    }
    let trial = Trial::load_any(&args.trial)?;
    let plan = plan(trial.stamps_ns(), trial.samples(), &faults, args.speed);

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
        trial.len(),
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
    std::thread::sleep(Duration::from_secs_f64(args.linger_s.max(0.0)));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn trial(n: usize) -> (Vec<u64>, Vec<[f32; AXES]>) {
        let stamps = (0..n as u64).map(|i| 1_000 * MS + i * 10 * MS).collect();
        let samples = (0..n)
            .map(|i| [i as f32, 0.0, 9.81, 0.0, 0.0, 0.01])
            .collect();
        (stamps, samples)
    }

    fn seqs(plan: &Plan) -> Vec<u64> {
        plan.emissions.iter().map(|e| e.sample.seq).collect()
    }

    #[test]
    fn without_faults_every_sample_goes_at_its_pace() {
        let (t, s) = trial(5);
        let p = plan(&t, &s, &Faults::default(), 2.0);
        assert_eq!(seqs(&p), [0, 1, 2, 3, 4]);
        assert_eq!(p.emissions[4].at_ns, 20 * MS, "40 ms of trial at 2x");
        assert_eq!(
            p.emissions[4].sample.stamp_ns, t[4],
            "stamps are the trial's"
        );
        assert_eq!(p.end, End::Finish);
        assert!(
            plan(&t, &s, &Faults::default(), 0.0)
                .emissions
                .iter()
                .all(|e| e.at_ns == 0)
        );
    }

    #[test]
    fn drops_leave_sequence_gaps() {
        let (t, s) = trial(10);
        let f = Faults {
            drop_bursts: vec![(3, 2)],
            ..Faults::default()
        };
        let p = plan(&t, &s, &f, 1.0);
        assert_eq!(seqs(&p), [0, 1, 2, 5, 6, 7, 8, 9]);
        assert_eq!(p.dropped, 2);
        let rate = Faults {
            drop_rate: 0.5,
            seed: 7,
            ..Faults::default()
        };
        let (t, s) = trial(1000);
        let p = plan(&t, &s, &rate, 1.0);
        assert!((400..600).contains(&p.dropped), "{}", p.dropped);
        assert_eq!(p, plan(&t, &s, &rate, 1.0), "seeded: the same plan");
    }

    #[test]
    fn value_faults_change_only_their_samples() {
        let (t, s) = trial(10);
        let f = Faults {
            nans: vec![(2, 2)],
            stuck: vec![(0, 5, 3)],
            spikes: vec![(3, 9, 4.0)],
            ..Faults::default()
        };
        let p = plan(&t, &s, &f, 1.0);
        let v = |i: usize| p.emissions[i].sample.values;
        assert!(v(1).iter().all(|x| x.is_finite()));
        assert!(v(2).iter().chain(&v(3)).all(|x| x.is_nan()));
        assert_eq!([v(5)[0], v(6)[0], v(7)[0], v(8)[0]], [5.0, 5.0, 5.0, 8.0]);
        assert_eq!(v(9)[3], 4.0);
    }

    #[test]
    fn delay_shifts_later_samples_and_jitter_does_not_accumulate() {
        let (t, s) = trial(5);
        let f = Faults {
            delays: vec![(2, 500 * MS)],
            ..Faults::default()
        };
        let p = plan(&t, &s, &f, 1.0);
        assert_eq!(p.emissions[1].at_ns, 10 * MS);
        assert_eq!(p.emissions[2].at_ns, 520 * MS);
        assert_eq!(p.emissions[4].at_ns, 540 * MS);
        let j = Faults {
            jitter_ns: 5 * MS,
            ..Faults::default()
        };
        let p = plan(&t, &s, &j, 1.0);
        for (i, e) in p.emissions.iter().enumerate() {
            let paced = i as u64 * 10 * MS;
            assert!((paced..paced + 5 * MS).contains(&e.at_ns));
        }
    }

    #[test]
    fn duplicates_reorders_stops_and_deaths() {
        let (t, s) = trial(6);
        let f = Faults {
            duplicates: vec![1],
            reorders: vec![3],
            ..Faults::default()
        };
        assert_eq!(seqs(&plan(&t, &s, &f, 1.0)), [0, 1, 1, 2, 4, 3, 5]);
        let stop = Faults {
            stop_after: Some(4),
            ..Faults::default()
        };
        let p = plan(&t, &s, &stop, 1.0);
        assert_eq!((p.emissions.len(), p.end), (4, End::Stop));
        let die = Faults {
            stop_after: Some(4),
            die_after: Some(2),
            ..Faults::default()
        };
        let p = plan(&t, &s, &die, 1.0);
        assert_eq!((p.emissions.len(), p.end), (2, End::Die));
    }
}
