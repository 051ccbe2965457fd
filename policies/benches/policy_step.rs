//! One policy step, and one whole tick of the policies (sample guard, residual scorer, tilt
//! guard, policy; the forecaster is not included), each beside a naive baseline: the obvious
//! implementation that keeps its history in `VecDeque`s of `Vec`s, allocates per tick and
//! recounts the debounce window from scratch.
//!
//! Run: `cargo bench -p tipguard-policies`. Figures go to BENCHMARKS.md with the machine.

use std::collections::VecDeque;
use std::hint::black_box;
use std::time::Duration;

use criterion::{Criterion, criterion_group, criterion_main};
use tipguard_policies::*;
use tipguard_wire::{AXES, AXIS_NAMES, ImuSample, Level};

const PERIOD_NS: u64 = 10_000_000;
const SHAPE: ForecastShape = ForecastShape::PAPER;
const G: f32 = 9.81;

/// A plausible raw sample at tick `seq`: level, with small varying noise (never stuck).
fn reading(seq: u64) -> ImuSample {
    let w = ((seq * 2_654_435_761) % 1000) as f32 * 1.0e-4 - 0.05;
    ImuSample {
        seq,
        stamp_ns: seq * PERIOD_NS,
        values: [w, -w, G + w, 0.1 * w, -0.1 * w, 0.05 * w],
    }
}

/// Residual ratios that vote on one axis every third tick (the debounce does real work).
fn ratios(seq: u64) -> [f32; AXES] {
    let mut r = [0.3, 0.5, 0.2, 0.4, 0.6, 0.1];
    if seq.is_multiple_of(3) {
        r[seq as usize % AXES] = 1.2;
    }
    r
}

fn policy_input(seq: u64) -> PolicyInput {
    PolicyInput {
        now_ns: seq * PERIOD_NS,
        seq,
        verdict: SampleVerdict {
            accepted: true,
            reset_window: seq == 0,
            ..SampleVerdict::default()
        },
        residual: (seq >= 5).then(|| Residual {
            issued_seq: seq - 5,
            completed_seq: seq,
            mse: [0.0; AXES],
            mae: [0.0; AXES],
            mse_ratio: ratios(seq),
            mae_ratio: ratios(seq + 1),
        }),
        tilt: Some(TiltReading {
            roll_rad: 0.01,
            pitch_rad: -0.02,
            margin_rad: 0.7,
            margin_rate_radps: 0.0,
            level: Level::Nominal,
        }),
        stability: None,
        motion: None,
        overruns: 0,
    }
}

/// The naive baseline of the detector and escalation: same rules, obvious data structures.
struct NaivePolicy {
    config: PolicyConfig,
    /// Every judged forecast's combined ratios, newest last, at most 64 kept.
    history: VecDeque<Vec<f32>>,
    level: Level,
    below_since_ns: Option<u64>,
}

impl NaivePolicy {
    fn new(config: PolicyConfig) -> NaivePolicy {
        NaivePolicy {
            config,
            history: VecDeque::new(),
            level: Level::Nominal,
            below_since_ns: None,
        }
    }

    fn step(&mut self, input: &PolicyInput) -> (Level, Vec<&'static str>) {
        let mut causes = Vec::new();
        if let Some(r) = &input.residual {
            let combined: Vec<f32> = r
                .mse_ratio
                .iter()
                .zip(&r.mae_ratio)
                .map(|(m, a)| m.max(*a))
                .collect();
            self.history.push_back(combined);
            if self.history.len() > 64 {
                self.history.pop_front();
            }
        }
        let mut request = Level::Nominal;
        for level in [Level::Warning, Level::SlowDown, Level::EmergencyStop] {
            let d = self.config.detector.debounce(level).unwrap();
            let counted = self
                .history
                .iter()
                .rev()
                .take(d.m_ticks as usize)
                .filter(|ratios| {
                    ratios
                        .iter()
                        .filter(|&&x| f64::from(x) >= d.severity)
                        .count()
                        >= d.k_axes as usize
                })
                .count();
            if counted >= d.n_ticks as usize {
                request = level;
                for (axis, x) in self.history.back().unwrap().iter().enumerate() {
                    if f64::from(*x) >= d.severity {
                        causes.push(AXIS_NAMES[axis]);
                    }
                }
            }
        }
        if let Some(t) = &input.tilt
            && t.level > request
        {
            request = t.level;
            causes.push("tilt");
        }
        if request > self.level {
            self.level = request;
            self.below_since_ns = None;
        } else if request < self.level && self.level != Level::EmergencyStop {
            let since = *self.below_since_ns.get_or_insert(input.now_ns);
            let hold_ms = match self.level {
                Level::Warning => self.config.escalation.warning_hold_ms,
                _ => self.config.escalation.slow_down_hold_ms,
            };
            if (input.now_ns - since) as f64 >= hold_ms * 1.0e6 {
                self.level = self.level.step_down();
                self.below_since_ns = None;
            }
        }
        (self.level, causes)
    }
}

/// The naive baseline of the residual scorer: pending forecasts as a list of `Vec`s, actuals
/// in a `VecDeque`, recomputed from the history at completion.
struct NaiveScorer {
    output_len: usize,
    pending: Vec<(u64, usize, Vec<f32>)>,
    actuals: VecDeque<Vec<f32>>,
    ticks: usize,
}

impl NaiveScorer {
    fn push(&mut self, seq: u64, actual: &[f32], forecast: Option<&[f32]>) -> Option<Vec<f32>> {
        self.actuals.push_back(actual.to_vec());
        if self.actuals.len() > self.output_len {
            self.actuals.pop_front();
        }
        self.ticks += 1;
        let now = self.ticks - 1;
        let mut result = None;
        if let Some(position) = self
            .pending
            .iter()
            .position(|(_, issued, _)| issued + self.output_len == now)
        {
            let (_, _, f) = self.pending.remove(position);
            let mut mse = vec![0.0f32; AXES];
            for (j, actual) in self.actuals.iter().enumerate() {
                for axis in 0..AXES {
                    let e = actual[axis] - f[j * AXES + axis];
                    mse[axis] += e * e / self.output_len as f32;
                }
            }
            result = Some(mse);
        }
        if let Some(f) = forecast {
            self.pending.push((seq, now, f.to_vec()));
        }
        result
    }
}

fn bench_policy_step(c: &mut Criterion) {
    let config = PolicyConfig::default();
    let inputs: Vec<PolicyInput> = (0..4096).map(policy_input).collect();
    let mut group = c.benchmark_group("policy_step");
    group
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));

    // Warm both past the refill so the steady state is measured; inputs replay cyclically with
    // time moving on, so the state stays a steady judged state.
    let mut policy = Policy::new(&config, SHAPE).unwrap();
    let mut seq = 0u64;
    group.bench_function("policy", |b| {
        b.iter(|| {
            let mut input = inputs[(seq % 4096) as usize];
            input.seq = seq;
            input.now_ns = seq * PERIOD_NS;
            input.verdict.reset_window = seq == 0;
            if let Some(r) = &mut input.residual {
                r.issued_seq = seq.saturating_sub(5);
            }
            seq += 1;
            black_box(policy.step(black_box(&input)))
        })
    });
    println!(
        "policy ended at {:?} after {seq} steps",
        policy.check_deadline(seq * PERIOD_NS).level
    );

    let mut naive = NaivePolicy::new(config.clone());
    let mut seq = 0u64;
    group.bench_function("naive_baseline", |b| {
        b.iter(|| {
            let mut input = inputs[(seq % 4096) as usize];
            input.now_ns = seq * PERIOD_NS;
            seq += 1;
            black_box(naive.step(black_box(&input)))
        })
    });

    // Worst case of the debounce: every level with a 64-tick window.
    let mut wide = config.clone();
    for d in [
        &mut wide.detector.warning,
        &mut wide.detector.slow_down,
        &mut wide.detector.emergency_stop,
    ] {
        d.m_ticks = 64;
        d.n_ticks = 32;
    }
    let mut policy = Policy::new(&wide, SHAPE).unwrap();
    let mut seq = 0u64;
    group.bench_function("policy_m64", |b| {
        b.iter(|| {
            let mut input = inputs[(seq % 4096) as usize];
            input.seq = seq;
            input.now_ns = seq * PERIOD_NS;
            input.verdict.reset_window = seq == 0;
            if let Some(r) = &mut input.residual {
                r.issued_seq = seq.saturating_sub(5);
            }
            seq += 1;
            black_box(policy.step(black_box(&input)))
        })
    });
    group.finish();
}

/// One tick of the rules' stages (guard, scorer, tilt guard, with `motion` the stop check's
/// motion guard, then the policy), benchmarked as `name`.
fn bench_tick(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    name: &str,
    config: &PolicyConfig,
    forecast: &[f32],
    motion: bool,
) {
    let mut guard = SampleGuard::new(&config.sample_guard);
    let mut scorer = ResidualScorer::from_config(&config.detector, SHAPE.output_len).unwrap();
    let mut tilt = TiltGuard::new(&config.tilt);
    let mut motion_guard = motion.then(|| MotionGuard::new(&config.stop_check));
    let mut policy = Policy::new(config, SHAPE).unwrap();
    let mut seq = 0u64;
    group.bench_function(name, |b| {
        b.iter(|| {
            let raw = reading(seq);
            seq += 1;
            let verdict = guard.check(black_box(&raw), raw.stamp_ns);
            if verdict.reset_window {
                scorer.reset();
            }
            let (mut residual, mut reading_tilt, mut reading_motion) = (None, None, None);
            if verdict.accepted {
                let mut x = raw.values;
                x[2] -= G;
                residual = scorer.push(raw.seq, &x, Some(forecast)).unwrap();
                let (accel, gyro) = (raw.accel_mps2(), raw.gyro_radps());
                reading_tilt = Some(tilt.update(raw.stamp_ns, accel, gyro));
                reading_motion = motion_guard
                    .as_mut()
                    .map(|g| g.update(raw.stamp_ns, accel, gyro));
            }
            black_box(policy.step(&PolicyInput {
                now_ns: raw.stamp_ns,
                seq: raw.seq,
                verdict,
                residual,
                tilt: reading_tilt,
                stability: None,
                motion: reading_motion,
                overruns: 0,
            }))
        })
    });
}

fn bench_full_tick(c: &mut Criterion) {
    let config = PolicyConfig::default();
    let mut group = c.benchmark_group("policies_tick");
    group
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3));
    // A forecast that is off by a little, so the residuals are non-zero.
    let forecast: Vec<f32> = (0..SHAPE.output_len * AXES)
        .map(|i| (i % 7) as f32 * 0.01)
        .collect();

    bench_tick(
        &mut group,
        "guard_scorer_tilt_policy",
        &config,
        &forecast,
        false,
    );
    // The same with the stop check's motion guard, as the shipped tick runs it (issue 30
    // item 6): its added cost per tick.
    bench_tick(
        &mut group,
        "guard_scorer_tilt_motion_policy",
        &config,
        &forecast,
        true,
    );

    let mut naive_scorer = NaiveScorer {
        output_len: SHAPE.output_len,
        pending: Vec::new(),
        actuals: VecDeque::new(),
        ticks: 0,
    };
    let mut naive = NaivePolicy::new(config.clone());
    let mut seq = 0u64;
    group.bench_function("naive_baseline", |b| {
        b.iter(|| {
            let raw = reading(seq);
            seq += 1;
            // Naive guard: collect and check.
            let values: Vec<f32> = raw.values.to_vec();
            let finite = values.iter().all(|v| v.is_finite());
            let mut x = values.clone();
            x[2] -= G;
            let mse = naive_scorer.push(raw.seq, &x, Some(&forecast));
            let mut input = policy_input(raw.seq);
            input.verdict.accepted = finite;
            if let (Some(r), Some(mse)) = (&mut input.residual, mse) {
                for (ratio, mse) in r.mse_ratio.iter_mut().zip(&mse) {
                    *ratio = mse / 0.04;
                }
            }
            let f = raw.accel_mps2();
            let roll = f[1].atan2(f[2]);
            let pitch = (-f[0]).atan2(f[2]);
            black_box((roll, pitch));
            black_box(naive.step(&input))
        })
    });
    group.finish();
}

criterion_group!(benches, bench_policy_step, bench_full_tick);
criterion_main!(benches);
