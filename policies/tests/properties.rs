//! Properties of the policy over arbitrary input sequences (proptest).
//!
//! - no path leaves EmergencyStop without a reset;
//! - with the defaults, one noisy axis alone never reaches EmergencyStop;
//! - k axes over threshold for n judged forecasts always reach their level within n;
//! - the same inputs always give the same outputs (and a clone continues identically);
//! - the level drops at most one step per tick, and the speed scale always matches the level;
//! - the residual scorer equals a naive re-computation;
//! - the sample guard never accepts a non-finite sample;
//! - any valid configuration round-trips through TOML.

use proptest::prelude::*;
use tipguard_policies::*;
use tipguard_wire::{AXES, Cause, ImuSample, Level};

const PERIOD_NS: u64 = 10_000_000;
const SHAPE: ForecastShape = ForecastShape::PAPER;
const H: u64 = SHAPE.output_len as u64;

fn level() -> impl Strategy<Value = Level> {
    (0u8..4).prop_map(|v| Level::from_u8(v).unwrap())
}

fn ratios() -> impl Strategy<Value = [f32; AXES]> {
    proptest::array::uniform6(prop_oneof![
        8 => 0.0f32..3.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
    ])
}

#[derive(Debug, Clone)]
enum Event {
    Sample {
        dt_ns: u64,
        accepted: bool,
        reset_window: bool,
        faults: u32,
        level: Level,
        mse_ratio: Option<[f32; AXES]>,
        mae_ratio: [f32; AXES],
        tilt: Option<Level>,
        overruns: u32,
    },
    Deadline {
        dt_ns: u64,
    },
    Reset {
        dt_ns: u64,
    },
}

fn event(with_resets: bool) -> impl Strategy<Value = Event> {
    let sample = (
        1u64..30_000_000,
        prop::bool::weighted(0.95),
        prop::bool::weighted(0.03),
        prop::bits::u32::masked(Cause::SAMPLE_FAULT_MASK.bits()),
        prop_oneof![6 => Just(Level::Nominal), 1 => level()],
        prop::option::weighted(0.9, ratios()),
        ratios(),
        prop::option::weighted(0.95, prop_oneof![6 => Just(Level::Nominal), 1 => level()]),
        prop_oneof![9 => Just(0u32), 1 => 0u32..8],
    )
        .prop_map(
            |(
                dt_ns,
                accepted,
                reset_window,
                faults,
                level,
                mse_ratio,
                mae_ratio,
                tilt,
                overruns,
            )| Event::Sample {
                dt_ns,
                accepted,
                reset_window,
                faults,
                level,
                mse_ratio,
                mae_ratio,
                tilt,
                overruns,
            },
        );
    let deadline = (1u64..100_000_000).prop_map(|dt_ns| Event::Deadline { dt_ns });
    let reset = (0u64..10_000_000).prop_map(|dt_ns| Event::Reset { dt_ns });
    let reset_weight = if with_resets { 1 } else { 0 };
    prop_oneof![30 => sample, 2 => deadline, reset_weight => reset]
}

/// What one event produced: a decision, or the result of a reset.
#[derive(Debug, Clone, PartialEq)]
enum Outcome {
    Decision(Decision),
    Reset(Result<Decision, ResetError>),
}

/// Feed events to a policy; the stream starts with a clean window so residuals get judged.
fn run(policy: &mut Policy, events: &[Event]) -> Vec<Outcome> {
    let mut now_ns = 0u64;
    let mut seq = 0u64;
    let mut outcomes = Vec::with_capacity(events.len());
    for event in events {
        match event {
            Event::Sample {
                dt_ns,
                accepted,
                reset_window,
                faults,
                level,
                mse_ratio,
                mae_ratio,
                tilt,
                overruns,
            } => {
                now_ns += dt_ns;
                seq += 1;
                let verdict = SampleVerdict {
                    accepted: *accepted,
                    reset_window: *reset_window || seq == 1,
                    faults: Cause::from_bits_truncate(*faults),
                    level: *level,
                    ..SampleVerdict::default()
                };
                let residual = mse_ratio.filter(|_| *accepted).map(|mse_ratio| Residual {
                    issued_seq: seq.saturating_sub(H),
                    completed_seq: seq,
                    mse: [0.0; AXES],
                    mae: [0.0; AXES],
                    mse_ratio,
                    mae_ratio: *mae_ratio,
                });
                let tilt = tilt.filter(|_| *accepted).map(|level| TiltReading {
                    roll_rad: 0.0,
                    pitch_rad: 0.0,
                    margin_rad: 0.3,
                    margin_rate_radps: 0.0,
                    level,
                });
                outcomes.push(Outcome::Decision(policy.step(&PolicyInput {
                    now_ns,
                    seq,
                    verdict,
                    residual,
                    tilt,
                    stability: None,
                    motion: None,
                    overruns: *overruns,
                })));
            }
            Event::Deadline { dt_ns } => {
                now_ns += dt_ns;
                outcomes.push(Outcome::Decision(policy.check_deadline(now_ns)));
            }
            Event::Reset { dt_ns } => {
                now_ns += dt_ns;
                outcomes.push(Outcome::Reset(policy.reset(now_ns)));
            }
        }
    }
    outcomes
}

fn policy() -> Policy {
    Policy::new(&tipguard_policies::testing::mechanics_policy(), SHAPE).unwrap()
}

/// A clean, judged tick with the given ratios (MSE and MAE).
fn clean_tick(seq: u64, mse_ratio: [f32; AXES], mae_ratio: [f32; AXES]) -> PolicyInput {
    PolicyInput {
        now_ns: seq * PERIOD_NS,
        seq,
        verdict: SampleVerdict {
            accepted: true,
            reset_window: seq == 0,
            ..SampleVerdict::default()
        },
        residual: (seq >= H).then(|| Residual {
            issued_seq: seq - H,
            completed_seq: seq,
            mse: [0.0; AXES],
            mae: [0.0; AXES],
            mse_ratio,
            mae_ratio,
        }),
        tilt: Some(TiltReading {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            margin_rad: 0.5,
            margin_rate_radps: 0.0,
            level: Level::Nominal,
        }),
        stability: None,
        motion: None,
        overruns: 0,
    }
}

fn debounce_config() -> impl Strategy<Value = DebounceConfig> {
    (1u32..=6, 1u32..=64, 0.1f64..5.0).prop_flat_map(|(k_axes, m_ticks, severity)| {
        (1u32..=m_ticks).prop_map(move |n_ticks| DebounceConfig {
            enabled: true,
            k_axes,
            n_ticks,
            m_ticks,
            severity,
        })
    })
}

proptest! {
    #[test]
    fn no_path_leaves_a_latched_emergency_stop_without_a_reset(
        events in prop::collection::vec(event(false), 1..400)
    ) {
        // Every stop latches here, stale input's too.
        let mut config = tipguard_policies::testing::mechanics_policy();
        config.sample_guard.stale_latches = true;
        let mut p = Policy::new(&config, SHAPE).unwrap();
        let mut stopped = false;
        for outcome in run(&mut p, &events) {
            let Outcome::Decision(d) = outcome else { unreachable!("no resets generated") };
            if stopped {
                prop_assert_eq!(d.level, Level::EmergencyStop);
                prop_assert_eq!(d.speed_scale, 0.0);
            }
            stopped |= d.level == Level::EmergencyStop;
        }
    }

    /// With the default protective stale stop, the only stop that ends without a reset is one
    /// held for stale input alone, and it ends at SlowDown once stale input is no longer
    /// requested.
    #[test]
    fn only_a_stop_for_stale_input_alone_ends_by_itself_and_then_at_slow_down(
        events in prop::collection::vec(event(false), 1..400)
    ) {
        let mut p = policy();
        let mut stop_cause = None;
        for outcome in run(&mut p, &events) {
            let Outcome::Decision(d) = outcome else { unreachable!("no resets generated") };
            if let Some(cause) = stop_cause
                && d.level < Level::EmergencyStop
            {
                prop_assert_eq!(cause, Cause::STALE_INPUT);
                prop_assert_eq!(d.level, Level::SlowDown);
                prop_assert!(!d.active.contains(Cause::STALE_INPUT), "{:?}", d);
            }
            stop_cause = (d.level == Level::EmergencyStop).then_some(d.cause);
        }
    }

    #[test]
    fn level_drops_one_step_at_most_and_speed_matches_level(
        events in prop::collection::vec(event(true), 1..400)
    ) {
        let mut p = policy();
        let mut previous = Level::Nominal;
        for outcome in run(&mut p, &events) {
            let d = match outcome {
                Outcome::Decision(d) | Outcome::Reset(Ok(d)) => d,
                Outcome::Reset(Err(_)) => continue,
            };
            prop_assert!(d.level >= previous.step_down(), "{:?} -> {:?}", previous, d.level);
            let expected_scale = match d.level {
                Level::Nominal | Level::Warning => 1.0,
                Level::SlowDown => 0.5,
                Level::EmergencyStop => 0.0,
            };
            prop_assert_eq!(d.speed_scale, expected_scale);
            if d.level == Level::Nominal {
                prop_assert!(d.cause.is_empty());
            }
            prop_assert!(d.level >= d.requested, "a request takes effect at once");
            previous = d.level;
        }
    }

    #[test]
    fn with_defaults_one_noisy_axis_never_reaches_emergency_stop(
        axis in 0usize..AXES,
        noise in prop::collection::vec(
            (prop_oneof![
                6 => 0.0f32..1.0e6,
                1 => Just(f32::NAN),
                1 => Just(f32::INFINITY),
            ], prop_oneof![
                6 => 0.0f32..1.0e6,
                1 => Just(f32::NAN),
            ]),
            1..300,
        ),
        quiet in prop::collection::vec(proptest::array::uniform6(0.0f32..0.99), 300),
    ) {
        let mut p = policy();
        for (i, &(mse, mae)) in noise.iter().enumerate() {
            let mut mse_ratio = quiet[i];
            let mut mae_ratio = quiet[(i + 1) % quiet.len()];
            mse_ratio[axis] = mse;
            mae_ratio[axis] = mae;
            let d = p.step(&clean_tick(i as u64, mse_ratio, mae_ratio));
            prop_assert!(d.level < Level::EmergencyStop, "tick {}: {:?}", i, d);
            prop_assert!(d.level <= Level::Warning, "tick {}: {:?}", i, d);
        }
    }

    #[test]
    fn k_axes_over_threshold_for_n_ticks_reach_their_level_within_n(
        level_index in 0usize..3,
        under_test in debounce_config(),
        prefix in prop::collection::vec(ratios(), 30..80),
        axis_order in Just([0usize, 1, 2, 3, 4, 5]).prop_shuffle(),
        extra_axes in 0usize..6,
        over_factor in prop::collection::vec(1.0f32..100.0, 64),
        via_mae in any::<bool>(),
    ) {
        let level = [Level::Warning, Level::SlowDown, Level::EmergencyStop][level_index];
        let mut config = tipguard_policies::testing::mechanics_policy();
        match level {
            Level::Warning => config.detector.warning = under_test,
            Level::SlowDown => config.detector.slow_down = under_test,
            _ => config.detector.emergency_stop = under_test,
        }
        let mut p = Policy::new(&config, SHAPE).unwrap();
        // An arbitrary judged history first (the window is full from sample 29 on).
        let mut seq = 0u64;
        for r in &prefix {
            p.step(&clean_tick(seq, *r, *r));
            seq += 1;
        }
        let voting = (under_test.k_axes as usize + extra_axes).min(AXES);
        let severity = under_test.severity as f32;
        let mut reached = false;
        for factor in &over_factor[..under_test.n_ticks as usize] {
            let mut over = [0.0f32; AXES];
            for &axis in &axis_order[..voting] {
                over[axis] = severity * factor;
            }
            let (mse, mae) = if via_mae { ([0.0; AXES], over) } else { (over, [0.0; AXES]) };
            let d = p.step(&clean_tick(seq, mse, mae));
            seq += 1;
            reached |= d.level >= level;
        }
        prop_assert!(reached, "{:?} with {:?} not reached", level, under_test);
    }

    #[test]
    fn same_inputs_give_same_outputs(events in prop::collection::vec(event(true), 1..300)) {
        let mut a = policy();
        let mut b = policy();
        let first = run(&mut a, &events);
        prop_assert_eq!(&first, &run(&mut b, &events));
        // A clone taken mid-run continues exactly like the original.
        let half = events.len() / 2;
        let mut c = policy();
        run(&mut c, &events[..half]);
        let mut d = c.clone();
        prop_assert_eq!(run(&mut c, &events[half..]), run(&mut d, &events[half..]));
    }

    #[test]
    fn scorer_equals_a_naive_recomputation(
        output_len in 1usize..8,
        actuals in prop::collection::vec(proptest::array::uniform6(-5.0f32..5.0), 1..60),
        issue in prop::collection::vec(any::<bool>(), 60),
        forecast_values in prop::collection::vec(-5.0f32..5.0, 60 * 8 * AXES),
    ) {
        let mse_t = [0.04f32, 0.04, 0.04, 0.02, 0.05, 0.04];
        let mae_t = [0.25f32; AXES];
        let mut scorer = ResidualScorer::<AXES>::new(output_len, mse_t, mae_t).unwrap();
        let block = output_len * AXES;
        let forecast_at = |t: usize| &forecast_values[t * block..(t + 1) * block];
        for (t, actual) in actuals.iter().enumerate() {
            let forecast = issue[t].then(|| forecast_at(t));
            let got = scorer.push(t as u64, actual, forecast).unwrap();
            // Naive: the forecast issued at t - output_len, if any, against t-output_len+1..=t.
            let expected = t.checked_sub(output_len).filter(|&i| issue[i]).map(|i| {
                let f = forecast_at(i);
                let mut mse = [0.0f32; AXES];
                let mut mae = [0.0f32; AXES];
                for axis in 0..AXES {
                    let (mut sq, mut ab) = (0.0f64, 0.0f64);
                    for j in 0..output_len {
                        let e = f64::from(actuals[i + 1 + j][axis]) - f64::from(f[j * AXES + axis]);
                        sq += e * e;
                        ab += e.abs();
                    }
                    mse[axis] = (sq / output_len as f64) as f32;
                    mae[axis] = (ab / output_len as f64) as f32;
                }
                (i as u64, mse, mae)
            });
            match (got, expected) {
                (None, None) => {}
                (Some(r), Some((issued, mse, mae))) => {
                    prop_assert_eq!(r.issued_seq, issued);
                    prop_assert_eq!(r.completed_seq, t as u64);
                    prop_assert_eq!(r.mse, mse);
                    prop_assert_eq!(r.mae, mae);
                    for axis in 0..AXES {
                        let ratio = (f64::from(mse[axis]) / f64::from(mse_t[axis])) as f32;
                        prop_assert!((r.mse_ratio[axis] - ratio).abs() <= ratio * 1e-6);
                    }
                }
                (got, expected) => prop_assert!(false, "t {}: {:?} vs {:?}", t, got, expected),
            }
        }
    }

    #[test]
    fn sample_guard_never_accepts_a_non_finite_sample(
        samples in prop::collection::vec(
            (0u64..3, 1u64..20_000_000, proptest::array::uniform6(prop_oneof![
                20 => -200.0f32..200.0,
                1 => Just(f32::NAN),
                1 => Just(f32::NEG_INFINITY),
            ])),
            1..200,
        )
    ) {
        let mut guard = SampleGuard::new(&SampleGuardConfig::default());
        let (mut seq, mut stamp_ns) = (0u64, 0u64);
        for (seq_step, dt_ns, values) in samples {
            seq += seq_step;
            stamp_ns += dt_ns;
            let v = guard.check(&ImuSample { seq, stamp_ns, values }, stamp_ns);
            let finite = values.iter().all(|x| x.is_finite());
            if v.accepted {
                prop_assert!(finite);
            }
            if finite {
                prop_assert!(!v.faults.contains(Cause::NON_FINITE));
            } else {
                prop_assert!(v.faults.intersects(Cause::NON_FINITE | Cause::TIME_ORDER));
            }
            prop_assert!(Cause::SAMPLE_FAULT_MASK.contains(v.faults));
        }
    }

    #[test]
    fn valid_configs_round_trip_through_toml(
        warning in debounce_config(),
        slow_down in debounce_config(),
        emergency_stop in debounce_config(),
        stale_after_ms in 1.0f64..1000.0,
        hold_ms in 0.0f64..10_000.0,
        scale in 0.0f64..=1.0,
        mode in prop_oneof![
            Just(DetectorMode::Mse),
            Just(DetectorMode::Mae),
            Just(DetectorMode::Either),
            Just(DetectorMode::Both),
        ],
        refill_level in level(),
    ) {
        let mut config = tipguard_policies::testing::mechanics_policy();
        config.detector.warning = warning;
        config.detector.slow_down = slow_down;
        config.detector.emergency_stop = emergency_stop;
        config.detector.mode = mode;
        config.detector.refill_level = refill_level;
        config.sample_guard.stale_after_ms = stale_after_ms;
        config.escalation.warning_hold_ms = hold_ms;
        config.escalation.slow_down_speed_scale = scale;
        let text = config.to_toml_string();
        prop_assert_eq!(PolicyConfig::from_toml_str(&text).unwrap(), config);
    }
}

/// Guards the first property against passing vacuously: the generated paths do reach
/// EmergencyStop (and a good share of them come back from it through a reset in the
/// determinism property's generator).
#[test]
fn generated_paths_reach_emergency_stop_often() {
    use proptest::strategy::ValueTree;
    use proptest::test_runner::TestRunner;
    let mut runner = TestRunner::deterministic();
    let strategy = prop::collection::vec(event(false), 1..400);
    let cases = 200;
    let mut stopped = 0;
    for _ in 0..cases {
        let events = strategy.new_tree(&mut runner).unwrap().current();
        let mut p = policy();
        let outcomes = run(&mut p, &events);
        if outcomes
            .iter()
            .any(|o| matches!(o, Outcome::Decision(d) if d.level == Level::EmergencyStop))
        {
            stopped += 1;
        }
    }
    assert!(
        stopped * 5 >= cases,
        "only {stopped} of {cases} paths stopped"
    );
}
