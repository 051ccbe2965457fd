//! Operator resets through the pure tick, with time passed in: a reset is refused while the
//! stop's cause persists, accepted once it clears (to SlowDown, then the holds), never clears
//! a later stop than the one it names, and allocates nothing.

use tipguard_core::ResetRefusal;
use tipguard_core::{NoClock, OfflineReset, Silence, Tick, run_offline, run_offline_with_resets};
use tipguard_lstm_kernel::testing::{CountingAllocator, counted, golden_model};
use tipguard_policies::Decision;
use tipguard_policies::testing::{event_stream, warning_detector_policy};
use tipguard_wire::{Cause, ImuSample, Level};

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

const MS: u64 = 1_000_000;
const PERIOD_NS: u64 = 10 * MS;

fn tick() -> Tick {
    Tick::new(&golden_model(), &warning_detector_policy(50.0)).unwrap()
}

/// Roll (deg) of the rover at sample `i`: level, then `tilts` episodes, each a 1.5 s roll from
/// 0 to 50 degrees (beyond the 45 degree static tip angle), held, and a 1.5 s roll back.
fn roll_deg(i: u64, tilts: &[(u64, u64)]) -> (f32, f32) {
    const RAMP: u64 = 150;
    const MAX_DEG: f32 = 50.0;
    let rate = MAX_DEG / (RAMP as f32 * 0.01);
    for &(up, down) in tilts {
        if (up..up + RAMP).contains(&i) {
            return ((i - up) as f32 / RAMP as f32 * MAX_DEG, rate);
        }
        if (up + RAMP..down).contains(&i) {
            return (MAX_DEG, 0.0);
        }
        if (down..down + RAMP).contains(&i) {
            return (MAX_DEG - (i - down) as f32 / RAMP as f32 * MAX_DEG, -rate);
        }
    }
    (0.0, 0.0)
}

/// A 100 Hz stream of `n` samples at rest with LSB-sized noise (as `event_stream`), rolled
/// over and back in each of the `tilts` episodes (start of the roll, start of the roll back).
fn tilt_stream(n: u64, tilts: &[(u64, u64)]) -> Vec<ImuSample> {
    event_stream(n, false)
        .into_iter()
        .map(|mut s| {
            let (roll, rate_degps) = roll_deg(s.seq, tilts);
            let roll = roll.to_radians();
            s.values[1] += 9.81 * roll.sin();
            s.values[2] += 9.81 * roll.cos() - 9.81;
            s.values[3] += rate_degps.to_radians();
            s
        })
        .collect()
}

fn at_s(s: f64) -> u64 {
    (s * 1e9) as u64
}

fn first_stop(decisions: &[Decision]) -> usize {
    decisions
        .iter()
        .position(|d| d.level == Level::EmergencyStop)
        .expect("a stop")
}

#[test]
fn a_reset_is_refused_while_the_tilt_persists_and_releases_the_stop_once_it_clears() {
    // Rolled over from 3 s, held to 7 s, level again from 8.5 s.
    let samples = tilt_stream(2000, &[(300, 700)]);
    let resets = [
        OfflineReset {
            at_ns: at_s(6.005),
            stop_id: None,
        },
        OfflineReset {
            at_ns: at_s(12.005),
            stop_id: None,
        },
    ];
    let run = run_offline_with_resets(&mut tick(), &samples, &resets);
    let stop = first_stop(&run.decisions);
    assert!(run.decisions[stop].cause.contains(Cause::TILT));
    assert_eq!(
        run.resets[0],
        Err(ResetRefusal::CausePersists { cause: Cause::TILT }),
        "tilted at 6 s"
    );
    let released = run.resets[1].expect("level again at 12 s");
    assert_eq!(released.level, Level::SlowDown);
    assert_eq!(released.speed_scale, 0.5);
    // Latched from the stop to the reset, whatever the requests said meanwhile...
    assert!(
        run.decisions[stop..=1200]
            .iter()
            .all(|d| d.level == Level::EmergencyStop)
    );
    assert!(run.decisions[1000].requested < Level::EmergencyStop);
    // ... then SlowDown, stepping down through the 2 s hold.
    let after = &run.decisions[1201..];
    assert!(after.iter().all(|d| d.level < Level::EmergencyStop));
    assert_eq!(after[0].level, Level::SlowDown);
    assert!(after[250..].iter().all(|d| d.level < Level::SlowDown));
}

/// `ns` after the last sample was ticked (host clock), `ns` before the first.
fn after(tick: &Tick, ns: u64) -> u64 {
    tick.last_tick_ns().map_or(ns, |last| last + ns)
}

#[test]
fn without_resets_the_offline_run_is_run_offline() {
    let samples = tilt_stream(1500, &[(300, 700)]);
    let plain = run_offline(&mut tick(), &samples);
    let run = run_offline_with_resets(&mut tick(), &samples, &[]);
    assert_eq!(run.decisions, plain);
    assert!(run.resets.is_empty());
}

#[test]
fn a_reset_names_its_stop_and_never_clears_a_later_one() {
    // Two tilt episodes: stop #1 at about 4 s, released at 12 s; stop #2 at about 17 s.
    let samples = tilt_stream(3000, &[(300, 700), (1600, 2000)]);
    let mut tick = tick();
    let (mut stale_refused, mut released_second, mut again) = (None, None, None);
    for (i, sample) in samples.iter().enumerate() {
        tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock);
        match i {
            1200 => {
                assert_eq!(tick.stop_id(), 1);
                tick.reset(1, after(&tick, 5 * MS))
                    .expect("stop #1 released");
            }
            2400 => {
                assert_eq!(tick.stop_id(), 2, "a second stop latched");
                // The request for stop #1 (say, delayed or replayed) cannot clear stop #2,
                // although its cause has cleared.
                stale_refused = Some(tick.reset(1, after(&tick, 5 * MS)));
                released_second = Some(tick.reset(2, after(&tick, 5 * MS)));
                again = Some(tick.reset(2, after(&tick, 6 * MS)));
            }
            _ => {}
        }
    }
    assert_eq!(
        stale_refused.unwrap(),
        Err(ResetRefusal::StaleStop {
            asked: 1,
            current: 2
        })
    );
    assert_eq!(released_second.unwrap().unwrap().level, Level::SlowDown);
    assert_eq!(
        again.unwrap(),
        Err(ResetRefusal::NotLatched {
            level: Level::SlowDown
        }),
        "a second reset of the same stop"
    );
}

#[test]
fn no_input_no_stop_and_stale_input_are_refused() {
    let mut tick = tick();
    assert_eq!(
        tick.reset(0, after(&tick, 0)),
        Err(ResetRefusal::AwaitingInput)
    );
    let samples = tilt_stream(400, &[]);
    for sample in &samples {
        tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock);
    }
    assert_eq!(tick.stop_id(), 0);
    assert!(matches!(
        tick.reset(0, after(&tick, 0)),
        Err(ResetRefusal::NotLatched { level }) if level < Level::EmergencyStop
    ));
    // Silence past the 50 ms deadline: stop #1, stale input. By default a protective stop,
    // not latched: nothing to reset (it clears by itself after a clean window).
    assert!(
        matches!(tick.on_silence(after(&tick, 60 * MS)), Silence::Deadline(d) if d.level == Level::EmergencyStop)
    );
    assert_eq!(tick.stop_id(), 1);
    assert_eq!(
        tick.reset(1, after(&tick, 60 * MS)),
        Err(ResetRefusal::NotLatched {
            level: Level::EmergencyStop
        })
    );
    // Latched (`sample_guard.stale_latches`): a reset is refused for it while it persists,
    // even one asked for at the deadline's own moment.
    let mut config = warning_detector_policy(50.0);
    config.sample_guard.stale_latches = true;
    let mut tick = Tick::new(&golden_model(), &config).unwrap();
    for sample in &samples {
        tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock);
    }
    assert!(
        matches!(tick.on_silence(after(&tick, 60 * MS)), Silence::Deadline(d) if d.level == Level::EmergencyStop)
    );
    assert_eq!(
        tick.reset(1, after(&tick, 60 * MS)),
        Err(ResetRefusal::CausePersists {
            cause: Cause::STALE_INPUT
        })
    );
}

#[test]
fn after_a_reset_heartbeats_repeat_the_release() {
    let samples = tilt_stream(1300, &[(300, 700)]);
    let mut tick = tick();
    for sample in &samples {
        tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock);
    }
    let released = tick.reset(tick.stop_id(), after(&tick, 3 * MS)).unwrap();
    assert_eq!(tick.last_decision(), Some(released));
    assert_eq!(
        tick.on_silence(after(&tick, 10 * MS)),
        Silence::Repeat(released)
    );
}

#[test]
fn a_reset_at_a_time_before_the_first_sample_awaits_input() {
    let samples = tilt_stream(10, &[]);
    let run = run_offline_with_resets(
        &mut tick(),
        &samples,
        &[OfflineReset {
            at_ns: 0,
            stop_id: Some(0),
        }],
    );
    // Sample 0 is stamped 0: the reset comes after it, and there is no stop.
    assert!(matches!(
        run.resets[0],
        Err(ResetRefusal::NotLatched { .. })
    ));
    let mut late = samples.clone();
    for s in &mut late {
        s.stamp_ns += PERIOD_NS;
    }
    let run = run_offline_with_resets(
        &mut tick(),
        &late,
        &[OfflineReset {
            at_ns: 0,
            stop_id: None,
        }],
    );
    assert_eq!(run.resets[0], Err(ResetRefusal::AwaitingInput));
}

#[test]
fn resets_do_not_allocate() {
    let samples = tilt_stream(1300, &[(300, 700)]);
    let mut tick = tick();
    tick.warm_up().unwrap();
    for sample in &samples[..600] {
        tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock);
    }
    let (results, allocations) = counted(|| {
        let tilted = tick.reset(tick.stop_id(), after(&tick, MS));
        for sample in &samples[600..] {
            core::hint::black_box(tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock));
        }
        let another = tick.reset(tick.stop_id() + 1, after(&tick, MS));
        let accepted = tick.reset(tick.stop_id(), after(&tick, MS));
        [tilted.is_ok(), another.is_ok(), accepted.is_ok()]
    });
    assert_eq!(allocations, 0);
    assert_eq!(
        results,
        [false, false, true],
        "refused while tilted, refused for another stop, accepted"
    );
}
