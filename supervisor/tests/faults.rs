//! Every replay fault gets its defined reaction (the table in `tipguard_supervisor::faults`):
//! the planned emissions go through the tick as the live loop would take them, on a virtual
//! clock (send time = arrival time, a heartbeat every 10 ms without samples), so the time
//! semantics are exact and nothing depends on this VM's stalls.

use tipguard_policies::testing::{event_stream, warning_detector_policy};

use tipguard_core::{NoClock, Silence, Tick};
use tipguard_policies::Decision;
use tipguard_supervisor::faults::{End, Faults, plan};
use tipguard_wire::{Cause, Level};

const MS: u64 = 1_000_000;
const HEARTBEAT_NS: u64 = 10 * MS;

/// One command as the live loop would publish it: from a sample (its seq) or from silence.
#[derive(Debug, Clone, Copy)]
struct Out {
    seq: Option<u64>,
    decision: Decision,
}

fn run(faults: &Faults) -> (Vec<Out>, End) {
    let samples = event_stream(600, false);
    let stamps: Vec<u64> = samples.iter().map(|s| s.stamp_ns).collect();
    let values: Vec<[f32; 6]> = samples.iter().map(|s| s.values).collect();
    let plan = plan(&stamps, &values, faults, 1.0);
    let mut tick = Tick::new(
        &tipguard_lstm_kernel::testing::golden_model(),
        &warning_detector_policy(50.0),
    )
    .unwrap();
    let mut out = Vec::new();
    let mut last_arrival: Option<u64> = None;
    let silence = |tick: &mut Tick, out: &mut Vec<Out>, from: u64, until: u64| {
        let mut t = from + HEARTBEAT_NS;
        while t < until {
            match tick.on_silence(t) {
                Silence::Repeat(d) | Silence::Deadline(d) => out.push(Out {
                    seq: None,
                    decision: d,
                }),
                Silence::AwaitingInput => {}
            }
            t += HEARTBEAT_NS;
        }
    };
    for e in &plan.emissions {
        if let Some(last) = last_arrival {
            silence(&mut tick, &mut out, last, e.at_ns);
        }
        let d = tick.on_sample(&e.sample, e.at_ns, 0, &mut NoClock).decision;
        out.push(Out {
            seq: Some(e.sample.seq),
            decision: d,
        });
        last_arrival = Some(e.at_ns);
    }
    let last = last_arrival.unwrap();
    silence(&mut tick, &mut out, last, last + 2_000 * MS);
    (out, plan.end)
}

fn at(out: &[Out], seq: u64) -> Vec<Decision> {
    out.iter()
        .filter(|o| o.seq == Some(seq))
        .map(|o| o.decision)
        .collect()
}

fn any_active(out: &[Out], cause: Cause) -> bool {
    out.iter().any(|o| o.decision.active.contains(cause))
}

fn stopped_by(out: &[Out], cause: Cause) -> bool {
    out.iter()
        .any(|o| o.decision.level == Level::EmergencyStop && o.decision.cause.contains(cause))
}

#[test]
fn the_clean_stream_raises_no_sample_fault_and_never_stops() {
    let (out, end) = run(&Faults::default());
    assert_eq!(end, End::Finish);
    let faults = Cause::SAMPLE_FAULT_MASK;
    assert!(out.iter().all(|o| (o.decision.active & faults).is_empty()));
    let until_end: Vec<_> = out.iter().filter(|o| o.seq.is_some()).collect();
    assert!(
        until_end
            .iter()
            .all(|o| o.decision.level < Level::EmergencyStop)
    );
    // And after the last sample the stream is stale: stopped.
    assert!(stopped_by(&out, Cause::STALE_INPUT));
}

#[test]
fn a_dropped_burst_is_a_sequence_gap_with_a_window_refill() {
    let (out, _) = run(&Faults {
        drop_bursts: vec![(300, 3)],
        ..Faults::default()
    });
    let d = at(&out, 303)[0];
    assert!(d.active.contains(Cause::SEQUENCE_GAP) && d.reset_window);
    assert!(d.level >= Level::Warning && d.level < Level::EmergencyStop);
    let (out, _) = run(&Faults {
        drop_rate: 0.02,
        seed: 3,
        ..Faults::default()
    });
    assert!(any_active(&out, Cause::SEQUENCE_GAP));
}

#[test]
fn one_nan_is_rejected_three_stop_the_rover() {
    let (out, _) = run(&Faults {
        nans: vec![(300, 1)],
        ..Faults::default()
    });
    let d = at(&out, 300)[0];
    assert!(d.active.contains(Cause::NON_FINITE));
    assert!(d.level < Level::EmergencyStop);
    let (out, _) = run(&Faults {
        nans: vec![(300, 3)],
        ..Faults::default()
    });
    assert!(stopped_by(&out[..at_index(&out, 303)], Cause::NON_FINITE));
}

/// Red team: one NaN every 20 samples never makes three in a row, but each breaks the
/// window, which needs 30 samples to refill: the learned detector stayed blind for ever at
/// Warning, full speed. Blind longer than `detector.max_blind_ms` (2 s) is a stop.
#[test]
fn a_window_broken_again_and_again_stops_the_rover() {
    let (out, _) = run(&Faults {
        nans: (0..25).map(|k| (100 + 20 * k, 1)).collect(),
        ..Faults::default()
    });
    let first = out[..at_index(&out, 400)]
        .iter()
        .find(|o| o.decision.level == Level::EmergencyStop)
        .expect("still driving blind at sample 400");
    // The blind detector stops it, not the single NaNs.
    assert!(
        first.decision.cause.contains(Cause::WINDOW_REFILLING)
            && !first.decision.cause.contains(Cause::NON_FINITE),
        "{:?}",
        first.decision.cause
    );
}

fn at_index(out: &[Out], seq: u64) -> usize {
    out.iter().position(|o| o.seq == Some(seq)).unwrap()
}

#[test]
fn a_stuck_axis_stops_the_rover() {
    let (out, _) = run(&Faults {
        stuck: vec![(5, 200, 150)],
        ..Faults::default()
    });
    assert!(stopped_by(&out[..at_index(&out, 350)], Cause::STUCK_AXIS));
    // 100 equal values (samples 200 to 299) make the axis stuck, not fewer.
    assert!(!at(&out, 298)[0].active.contains(Cause::STUCK_AXIS));
    assert!(at(&out, 299)[0].active.contains(Cause::STUCK_AXIS));
}

#[test]
fn a_spike_at_full_scale_is_saturation_and_slows_down() {
    let (out, _) = run(&Faults {
        spikes: vec![(0, 300, 200.0)],
        ..Faults::default()
    });
    let d = at(&out, 300)[0];
    assert!(d.active.contains(Cause::SATURATED));
    assert!(d.level >= Level::SlowDown);
}

#[test]
fn a_delay_past_the_deadline_stops_and_the_stop_latches() {
    let (out, _) = run(&Faults {
        delays: vec![(300, 500 * MS)],
        ..Faults::default()
    });
    let pause = &out[at_index(&out, 299)..at_index(&out, 300)];
    assert!(
        stopped_by(pause, Cause::STALE_INPUT),
        "stale during the pause"
    );
    assert_eq!(
        at(&out, 400)[0].level,
        Level::EmergencyStop,
        "latched after resume"
    );
}

#[test]
fn jitter_under_the_deadline_changes_nothing() {
    let clean = run(&Faults::default()).0;
    let (out, _) = run(&Faults {
        jitter_ns: 8 * MS,
        seed: 5,
        ..Faults::default()
    });
    let sample_decisions = |o: &[Out]| -> Vec<Decision> {
        o.iter()
            .filter(|o| o.seq.is_some())
            .map(|o| o.decision)
            .collect()
    };
    assert_eq!(sample_decisions(&out), sample_decisions(&clean));
}

#[test]
fn a_duplicate_is_rejected_as_time_order() {
    let (out, _) = run(&Faults {
        duplicates: vec![300],
        ..Faults::default()
    });
    let both = at(&out, 300);
    assert_eq!(both.len(), 2);
    assert!(!both[0].active.contains(Cause::TIME_ORDER));
    assert!(both[1].active.contains(Cause::TIME_ORDER));
    assert!(both[1].level < Level::EmergencyStop);
}

#[test]
fn a_reordered_pair_is_a_gap_then_a_rejected_late_sample() {
    let (out, _) = run(&Faults {
        reorders: vec![300],
        ..Faults::default()
    });
    assert!(at_index(&out, 301) < at_index(&out, 300));
    assert!(at(&out, 301)[0].active.contains(Cause::SEQUENCE_GAP));
    assert!(at(&out, 300)[0].active.contains(Cause::TIME_ORDER));
}

#[test]
fn stopping_or_dying_mid_stream_is_stale_input() {
    for faults in [
        Faults {
            stop_after: Some(300),
            ..Faults::default()
        },
        Faults {
            die_after: Some(300),
            ..Faults::default()
        },
    ] {
        let (out, end) = run(&faults);
        assert!(matches!(end, End::Stop | End::Die));
        assert_eq!(out.iter().filter(|o| o.seq.is_some()).count(), 300);
        assert!(stopped_by(&out, Cause::STALE_INPUT));
        let first_stop = out
            .iter()
            .position(|o| o.decision.level == Level::EmergencyStop)
            .unwrap();
        let silences_before = out[at_index(&out, 299)..first_stop].len() - 1;
        // 50 ms deadline, 10 ms heartbeats: stopped at the sixth heartbeat (60 ms > 50 ms).
        assert_eq!(silences_before, 5);
    }
}
