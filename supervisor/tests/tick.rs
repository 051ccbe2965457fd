//! The pure tick: determinism, time semantics and allocation, all with time passed in.

mod common;

use tipguard_policies::{Cause, Decision, ImuReading, Level};
use tipguard_supervisor::alloc::{self, TickAllocator};
use tipguard_supervisor::{NoClock, Silence, Stage, StageClock, Tick, TickBuildError, run_offline};

#[global_allocator]
static ALLOCATOR: TickAllocator = TickAllocator;

fn tick() -> Tick {
    Tick::new(&common::model(), &common::policy(50.0)).unwrap()
}

fn bits(samples: &[ImuReading], decisions: &[Decision]) -> Vec<common::CommandBits> {
    samples
        .iter()
        .zip(decisions)
        .map(|(s, d)| common::CommandBits::of_decision(s.seq, d))
        .collect()
}

#[test]
fn the_event_stream_is_not_trivial() {
    let decisions = run_offline(&mut tick(), &common::stream(1500, true));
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
    let samples = common::stream(1500, true);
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
        .map(|row| ImuReading {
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
    let samples = common::stream(300, true);
    let (mut plain, mut timed) = (tick(), tick());
    let mut clock = Counting(Vec::new());
    for sample in &samples {
        let a = plain.on_sample(sample, 0, &mut NoClock);
        let b = timed.on_sample(sample, 0, &mut clock);
        assert_eq!(a, b);
    }
    assert_eq!(
        &clock.0[..3],
        &[Stage::Guard, Stage::Forecast, Stage::Policy]
    );
}

#[test]
fn silence_awaits_input_then_repeats_then_stops_at_the_deadline() {
    let mut tick = tick();
    assert_eq!(tick.on_silence(1_000_000_000), Silence::AwaitingInput);
    let samples = common::stream(300, false);
    let last = run_offline(&mut tick, &samples).pop().unwrap();
    assert!(last.level < Level::EmergencyStop);
    // Up to the 50 ms deadline the decision repeats, the policy is not stepped.
    assert_eq!(tick.on_silence(50_000_000), Silence::Repeat(last));
    match tick.on_silence(50_000_001) {
        Silence::Deadline(d) => {
            assert_eq!(d.level, Level::EmergencyStop);
            assert!(d.cause.contains(Cause::STALE_INPUT));
        }
        other => panic!("expected the deadline, got {other:?}"),
    }
    // Latched: a new sample does not release it.
    let next = tipguard_policies::ImuReading {
        seq: 300,
        stamp_ns: 300 * 10_000_000,
        ..samples[299]
    };
    assert_eq!(
        tick.on_sample(&next, 0, &mut NoClock).decision.level,
        Level::EmergencyStop
    );
}

#[test]
fn a_stamp_going_back_is_ticked_at_the_previous_time_and_rejected() {
    let mut tick = tick();
    let samples = common::stream(100, false);
    run_offline(&mut tick, &samples);
    let back = tipguard_policies::ImuReading {
        seq: 100,
        stamp_ns: 5,
        ..samples[99]
    };
    let out = tick.on_sample(&back, 0, &mut NoClock);
    assert_eq!(out.now_ns, samples[99].stamp_ns);
    assert!(!out.verdict.accepted);
    assert!(out.decision.active.contains(Cause::TIME_ORDER));
}

#[test]
fn overruns_fed_in_raise_the_level() {
    let mut tick = tick();
    let samples = common::stream(300, false);
    run_offline(&mut tick, &samples[..299]);
    let d = tick.on_sample(&samples[299], 5, &mut NoClock).decision;
    assert_eq!(d.level, Level::EmergencyStop);
    assert!(d.cause.contains(Cause::OVERRUN));
}

#[test]
fn a_model_of_another_feature_count_is_refused() {
    let mut model = common::model();
    model.architecture.features = 3;
    assert!(matches!(
        Tick::new(&model, &common::policy(50.0)),
        Err(TickBuildError::FeatureMismatch {
            expected: 6,
            found: 3
        })
    ));
}

#[test]
fn the_tick_does_not_allocate_after_warm_up() {
    let samples = common::stream(3000, true);
    let mut tick = tick();
    tick.warm_up();
    alloc::track_this_thread();
    let (heap, pool) = (alloc::heap_allocations(), alloc::pool_allocations());
    for sample in &samples {
        let out = tick.on_sample(sample, 0, &mut NoClock);
        core::hint::black_box(out);
    }
    for since in [1_000_000u64, 60_000_000] {
        core::hint::black_box(tick.on_silence(since));
    }
    assert_eq!(alloc::heap_allocations() - heap, 0);
    assert_eq!(alloc::pool_allocations() - pool, 0);
}
