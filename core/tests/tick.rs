//! The pure tick: determinism, time semantics and allocation, all with time passed in.

use tipguard_core::{NoClock, Silence, Stage, StageClock, Tick, TickBuildError, run_offline};
use tipguard_lstm_kernel::testing::{CountingAllocator, counted, golden_model};
use tipguard_lstm_kernel::{EncoderSchedule, ModelFile};
use tipguard_policies::Decision;
use tipguard_policies::testing::{event_stream, warning_detector_policy};
use tipguard_wire::{Cause, ImuSample, Level};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

fn tick() -> Tick {
    Tick::new(&golden_model(), &warning_detector_policy(50.0)).unwrap()
}

/// Each decision's fields as the wire carries them (the speed scale's bits, not its value: -0
/// and 0, or two NaNs, are not the same command).
fn bits(samples: &[ImuSample], decisions: &[Decision]) -> Vec<(u64, u8, u32, u32, u64, u32, u8)> {
    samples
        .iter()
        .zip(decisions)
        .map(|(s, d)| {
            (
                s.seq,
                d.level.as_u8(),
                d.speed_scale.to_bits(),
                d.cause.bits(),
                d.cause_seq,
                d.active.bits(),
                d.requested.as_u8(),
            )
        })
        .collect()
}

#[test]
fn the_event_stream_is_not_trivial() {
    let decisions = run_offline(&mut tick(), &event_stream(1500, true));
    let levels: Vec<Level> = decisions.iter().map(|d| d.level).collect();
    assert_eq!(levels[0], Level::Warning, "the window refills first");
    assert!(
        levels[200..399].iter().all(|&l| l < Level::SlowDown),
        "the detector only warns in the test policy"
    );
    assert!(decisions[400].active.contains(Cause::NON_FINITE));
    assert!(decisions[700].active.contains(Cause::SEQUENCE_GAP));
    let stop = levels
        .iter()
        .position(|&l| l == Level::EmergencyStop)
        .unwrap();
    assert!(
        (1000..1150).contains(&stop),
        "the roll towards the tip angle stops the rover"
    );
    assert!(decisions[stop].cause.contains(Cause::TILT));
    assert_eq!(levels[1499], Level::EmergencyStop, "and the stop latches");
}

#[test]
fn record_a_equals_record_b_equals_replay_of_a() {
    let samples = event_stream(1500, true);
    let a = run_offline(&mut tick(), &samples);
    let b = run_offline(&mut tick(), &samples);
    assert_eq!(a, b);
    assert_eq!(bits(&samples, &a), bits(&samples, &b));
    // Replay from a byte record of A's input (as a log file would hold it).
    let record: Vec<u8> = samples
        .iter()
        .flat_map(|s| {
            let mut row = s.seq.to_le_bytes().to_vec();
            row.extend(s.stamp_ns.to_le_bytes());
            s.values.iter().for_each(|v| row.extend(v.to_le_bytes()));
            row
        })
        .collect();
    let replayed: Vec<_> = record
        .chunks_exact(40)
        .map(|row| ImuSample {
            seq: u64::from_le_bytes(row[0..8].try_into().unwrap()),
            stamp_ns: u64::from_le_bytes(row[8..16].try_into().unwrap()),
            values: core::array::from_fn(|i| {
                f32::from_le_bytes(row[16 + 4 * i..20 + 4 * i].try_into().unwrap())
            }),
        })
        .collect();
    let c = run_offline(&mut tick(), &replayed);
    assert_eq!(c, a);
    assert_eq!(bits(&replayed, &c), bits(&samples, &a));
}

#[test]
fn a_stage_clock_observes_but_never_changes_a_decision() {
    struct Counting(Vec<Stage>);
    impl StageClock for Counting {
        fn mark(&mut self, stage: Stage) {
            self.0.push(stage);
        }
    }
    let samples = event_stream(300, true);
    let (mut plain, mut timed) = (tick(), tick());
    let mut clock = Counting(Vec::new());
    for sample in &samples {
        let a = plain.on_sample(sample, sample.stamp_ns, 0, &mut NoClock);
        let b = timed.on_sample(sample, sample.stamp_ns, 0, &mut clock);
        timed.forecast_ahead(&mut clock);
        assert_eq!(a, b);
    }
    // Decide first (the engine publishes between the two calls), forecast after.
    assert_eq!(
        &clock.0[..3],
        &[Stage::Guard, Stage::Policy, Stage::Forecast]
    );
}

#[test]
fn silence_awaits_input_then_repeats_then_stops_at_the_deadline() {
    let mut tick = tick();
    assert_eq!(tick.on_silence(1_000_000_000), Silence::AwaitingInput);
    let samples = event_stream(300, false);
    let last = run_offline(&mut tick, &samples).pop().unwrap();
    assert!(last.level < Level::EmergencyStop);
    // Up to the 50 ms deadline the decision repeats, the policy is not stepped.
    let last_ns = samples[299].stamp_ns;
    assert_eq!(tick.on_silence(last_ns + 50_000_000), Silence::Repeat(last));
    match tick.on_silence(last_ns + 50_000_001) {
        Silence::Deadline(d) => {
            assert_eq!(d.level, Level::EmergencyStop);
            assert!(d.cause.contains(Cause::STALE_INPUT));
        }
        other => panic!("expected the deadline, got {other:?}"),
    }
    // Latched: a new sample does not release it.
    let next = tipguard_wire::ImuSample {
        seq: 300,
        stamp_ns: 300 * 10_000_000,
        ..samples[299]
    };
    assert_eq!(
        tick.on_sample(&next, last_ns + 60_000_000, 0, &mut NoClock)
            .decision
            .level,
        Level::EmergencyStop
    );
}

#[test]
fn a_stamp_going_back_is_rejected_and_the_host_clock_ticks_on() {
    let mut tick = tick();
    let samples = event_stream(100, false);
    run_offline(&mut tick, &samples);
    let back = tipguard_wire::ImuSample {
        seq: 100,
        stamp_ns: 5,
        ..samples[99]
    };
    let received_ns = samples[99].stamp_ns + 10_000_000;
    let out = tick.on_sample(&back, received_ns, 0, &mut NoClock);
    assert_eq!(out.now_ns, received_ns);
    assert!(!out.verdict.accepted);
    assert!(out.decision.active.contains(Cause::TIME_ORDER));
}

/// Regression (red team, issue 12 case 1): one sample stamped u64::MAX (or an underflowed
/// 0 - 1) stuck the old stamp clock at u64::MAX, so the stale deadline never fired again and
/// the rover kept driving at Warning while the log said "emergency stop".
#[test]
fn a_sample_stamped_u64_max_cannot_stop_the_stale_deadline() {
    let mut tick = tick();
    let samples = event_stream(300, false);
    run_offline(&mut tick, &samples);
    let last_ns = samples[299].stamp_ns;
    let forged = tipguard_wire::ImuSample {
        seq: 300,
        stamp_ns: u64::MAX,
        ..samples[299]
    };
    let out = tick.on_sample(&forged, last_ns + 10_000_000, 0, &mut NoClock);
    assert!(
        !out.verdict.accepted,
        "a stamp ahead of the host clock is rejected"
    );
    assert!(out.verdict.faults.contains(Cause::STAMP_AHEAD));
    assert_eq!(
        out.now_ns,
        last_ns + 10_000_000,
        "the stamp is not the clock"
    );
    // The IMU then goes quiet: the stale deadline stops the rover on the host clock.
    match tick.on_silence(last_ns + 10_000_000 + 50_000_001) {
        Silence::Deadline(d) => {
            assert_eq!(d.level, Level::EmergencyStop);
            assert_eq!(d.speed_scale, 0.0);
            assert!(d.cause.contains(Cause::STALE_INPUT));
        }
        other => panic!("expected the stale deadline's stop, got {other:?}"),
    }
}

/// The same case as a stream: samples keep coming, all stamped at u64::MAX, so none is
/// accepted; the stale deadline (no accepted sample) stops the rover on the host clock.
#[test]
fn a_stream_of_forged_stamps_is_stale_input() {
    let mut tick = tick();
    let samples = event_stream(300, false);
    run_offline(&mut tick, &samples);
    let last_ns = samples[299].stamp_ns;
    let mut level = Level::Nominal;
    for i in 1..=10u64 {
        let forged = tipguard_wire::ImuSample {
            seq: 299 + i,
            stamp_ns: u64::MAX - 1000 + i,
            ..samples[299]
        };
        level = tick
            .on_sample(&forged, last_ns + i * 10_000_000, 0, &mut NoClock)
            .decision
            .level;
    }
    assert_eq!(
        level,
        Level::EmergencyStop,
        "100 ms without an accepted sample"
    );
}

#[test]
fn overruns_fed_in_raise_the_level() {
    let mut tick = tick();
    let samples = event_stream(300, false);
    run_offline(&mut tick, &samples[..299]);
    let d = tick
        .on_sample(&samples[299], samples[299].stamp_ns, 5, &mut NoClock)
        .decision;
    assert_eq!(d.level, Level::EmergencyStop);
    assert!(d.cause.contains(Cause::OVERRUN));
}

#[test]
fn a_model_of_another_feature_count_is_refused() {
    let mut model = golden_model();
    model.architecture.features = 3;
    assert!(matches!(
        Tick::new(&model, &warning_detector_policy(50.0)),
        Err(TickBuildError::FeatureMismatch {
            expected: 6,
            found: 3
        })
    ));
}

#[test]
fn the_tick_does_not_allocate_after_warm_up() {
    let samples = event_stream(3000, true);
    let mut tick = tick();
    tick.warm_up().unwrap();
    let ((), allocations) = counted(|| {
        for sample in &samples {
            let out = tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock);
            core::hint::black_box(out);
        }
        let last_ns = samples[2999].stamp_ns;
        for since in [1_000_000u64, 60_000_000] {
            core::hint::black_box(tick.on_silence(last_ns + since));
        }
    });
    assert_eq!(allocations, 0);
}

/// Issue 15 item 4: `detector.forecast_every = k` runs the LSTM on every k-th sample from the
/// first full window on. It skips forecasts and never changes one: every residual the k = 5
/// tick completes is bit for bit the k = 1 tick's residual of the forecast issued at the
/// same sample, and the gap at sample 700 restarts the cadence at the new full window.
/// With a forecast cadence above 1 the tick keeps the encoder's steps at the forecast: with
/// every window in flight, each push would pay the whole encoder for a forecast made on one
/// push in k. At a forecast every push, a model of 56 units or more runs in flight.
#[test]
fn a_forecast_cadence_keeps_the_encoders_steps_at_the_forecast() {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/tuned_borealtc.json");
    let large = ModelFile::load(path).unwrap();
    assert!(large.architecture.hidden >= EncoderSchedule::IN_FLIGHT_FROM_HIDDEN);
    let mut config = warning_detector_policy(50.0);
    let every = Tick::new(&large, &config).unwrap();
    assert_eq!(every.encoder_schedule(), EncoderSchedule::InFlight);
    config.detector.forecast_every = 5;
    let fifth = Tick::new(&large, &config).unwrap();
    assert_eq!(fifth.encoder_schedule(), EncoderSchedule::AtForecast);
    assert_eq!(tick().encoder_schedule(), EncoderSchedule::AtForecast);
}

#[test]
fn a_forecast_cadence_skips_forecasts_and_never_changes_one() {
    let samples = event_stream(1500, true);
    let mut every = warning_detector_policy(50.0);
    every.detector.forecast_every = 5;
    let mut each = tick();
    let mut fifth = Tick::new(&golden_model(), &every).unwrap();
    let (mut all, mut some) = (Vec::new(), Vec::new());
    for s in &samples {
        all.extend(each.on_sample(s, s.stamp_ns, 0, &mut NoClock).residual);
        each.forecast_ahead(&mut NoClock);
        some.extend(fifth.on_sample(s, s.stamp_ns, 0, &mut NoClock).residual);
        fifth.forecast_ahead(&mut NoClock);
    }
    // Three windows (start, after the NaN at 400, after the gap at 700): a fifth of the
    // forecasts in each, give or take one per window.
    assert!(
        some.len() + 3 >= all.len() / 5 && some.len() <= all.len() / 5 + 3,
        "{} residuals at k = 5 against {} at k = 1",
        some.len(),
        all.len()
    );
    let input_len = each.shape().input_len as u64;
    for r in &some {
        let same = all.iter().find(|a| a.issued_seq == r.issued_seq);
        assert_eq!(same, Some(r), "the forecast at {} differs", r.issued_seq);
        let window_start = match r.issued_seq {
            0..401 => 0,
            401..701 => 401,
            _ => 701,
        };
        let first = window_start + input_len - 1;
        assert_eq!(
            (r.issued_seq - first) % 5,
            0,
            "forecast at {} off the cadence",
            r.issued_seq
        );
    }
}

/// Found while reworking the stale path (red first): the stale deadline runs from the last
/// *accepted* sample (policies' rule 9), but a wake-up without a sample repeated the last
/// decision for a deadline after the last sample of any kind. After an accepted sample at t0
/// and a rejected one at t0 + 40 ms, silence at t0 + 60 ms repeated the Warning of 40 ms
/// before, and the stop came only at t0 + 91 ms: up to twice the deadline late.
#[test]
fn silence_after_a_rejected_sample_stops_at_the_deadline_from_the_last_accepted_one() {
    const MS: u64 = 1_000_000;
    let mut tick = tick();
    let samples = event_stream(300, false);
    run_offline(&mut tick, &samples[..299]);
    let last_accepted_ns = samples[298].stamp_ns;
    let mut broken = samples[299];
    broken.values[0] = f32::NAN;
    let out = tick.on_sample(&broken, last_accepted_ns + 40 * MS, 0, &mut NoClock);
    assert!(!out.verdict.accepted, "a non-finite sample is rejected");
    assert!(
        out.decision.level < Level::EmergencyStop,
        "40 ms: not stale yet"
    );
    match tick.on_silence(last_accepted_ns + 60 * MS) {
        Silence::Deadline(d) => {
            assert_eq!(d.level, Level::EmergencyStop);
            assert!(d.cause.contains(Cause::STALE_INPUT), "{d:?}");
        }
        other => panic!("60 ms after the last accepted sample (deadline 50 ms): {other:?}"),
    }
}
