//! The gate's rules: one supervisor followed, motion only under an unexpired permit.

use tipguard_gate::{
    Command, Gate, GateConfig, GateConfigError, MAX_DEADLINE_NS, Refusal, SLOW_DOWN_CEILING,
    WIRE_VERSION, kind, level, speed_limit,
};

const MS: u64 = 1_000_000;
const RUN: u64 = 0x5EED;
const ORIGIN: u128 = 0xA11CE;

fn go(seq: u64, stamp_ns: u64) -> Command {
    Command {
        run_id: RUN,
        seq,
        stamp_ns,
        permit_ns: (50 * MS) as u32,
        speed_scale: 1.0,
        level: level::NOMINAL,
        kind: kind::SAMPLE,
        version: WIRE_VERSION,
    }
}

fn gate(deadline_ms: u64, shared_clock: bool) -> Gate {
    Gate::new(GateConfig::new(deadline_ms * MS, SLOW_DOWN_CEILING, shared_clock).unwrap())
}

#[test]
fn nothing_moves_before_a_command() {
    let g = gate(200, false);
    assert_eq!(g.speed(0), 0.0);
    assert_eq!(g.speed(u64::MAX), 0.0);
    assert_eq!(g.expires_ns(0), None);
}

#[test]
fn a_permit_expires_at_the_shorter_of_its_length_and_the_deadline_from_receipt() {
    // The command's 50 ms permit under a 200 ms deadline.
    let mut g = gate(200, false);
    assert_eq!(g.admit(&go(1, 0), ORIGIN, 1000 * MS), Ok(1.0));
    assert_eq!(g.speed(1049 * MS), 1.0);
    assert_eq!(g.expires_ns(1000 * MS), Some(1050 * MS));
    assert_eq!(g.speed(1050 * MS), 0.0, "expired: no command renewed it");
    assert_eq!(g.expires_ns(1050 * MS), None);
    // A 20 ms deadline caps the command's 50 ms.
    let mut g = gate(20, false);
    g.admit(&go(1, 0), ORIGIN, 0).unwrap();
    assert_eq!(g.speed(19 * MS), 1.0);
    assert_eq!(g.speed(20 * MS), 0.0);
}

#[test]
fn each_command_renews_the_permit_and_a_stop_ends_it_at_once() {
    let mut g = gate(200, false);
    for k in 0..10 {
        g.admit(&go(k + 1, 0), ORIGIN, k * 10 * MS).unwrap();
        assert_eq!(g.speed(k * 10 * MS + 9 * MS), 1.0);
    }
    let mut stop = go(11, 0);
    stop.level = level::EMERGENCY_STOP;
    stop.speed_scale = 0.0;
    assert_eq!(g.admit(&stop, ORIGIN, 100 * MS), Ok(0.0));
    assert_eq!(g.speed(100 * MS), 0.0);
}

#[test]
fn on_a_shared_clock_a_delayed_command_grants_only_what_is_left_of_its_permit() {
    // Stamped at 0, received 40 ms later (a stalled queue): 10 ms left of 50.
    let mut g = gate(200, true);
    assert_eq!(g.admit(&go(1, 0), ORIGIN, 40 * MS), Ok(1.0));
    assert_eq!(g.speed(49 * MS), 1.0);
    assert_eq!(g.speed(50 * MS), 0.0);
    // Received after its permit ended: no motion at all.
    assert_eq!(g.admit(&go(2, 0), ORIGIN, 60 * MS), Ok(0.0));
    // Without a shared clock the receipt alone counts.
    let mut g = gate(200, false);
    g.admit(&go(1, 0), ORIGIN, 60 * MS).unwrap();
    assert_eq!(g.speed(109 * MS), 1.0);
}

#[test]
fn a_command_stamped_in_the_future_grants_no_more_than_from_its_receipt() {
    let mut g = gate(200, true);
    g.admit(&go(1, 10_000 * MS), ORIGIN, 0).unwrap();
    assert_eq!(g.speed(49 * MS), 1.0);
    assert_eq!(g.speed(50 * MS), 0.0);
}

#[test]
fn a_clock_that_goes_back_is_no_licence_to_drive() {
    let mut g = gate(200, false);
    g.admit(&go(1, 0), ORIGIN, 100 * MS).unwrap();
    assert_eq!(g.speed(99 * MS), 0.0);
    assert_eq!(g.speed(0), 0.0);
}

#[test]
fn a_zero_permit_grants_no_motion() {
    let mut g = gate(200, false);
    let mut c = go(1, 0);
    c.permit_ns = 0;
    assert_eq!(g.admit(&c, ORIGIN, 0), Ok(0.0));
    assert_eq!(g.speed(0), 0.0);
}

#[test]
fn a_permit_near_the_end_of_the_clock_does_not_wrap() {
    let mut g = gate(200, false);
    g.admit(&go(1, 0), ORIGIN, u64::MAX - MS).unwrap();
    assert_eq!(g.speed(u64::MAX - 1), 1.0);
}

#[test]
fn a_refusal_ends_the_permit_and_latches() {
    let mut g = gate(200, false);
    g.admit(&go(1, 0), ORIGIN, 0).unwrap();
    let refusal = g.admit(&go(2, 0), ORIGIN + 1, MS).unwrap_err();
    assert!(
        matches!(refusal, Refusal::ForeignOrigin { .. }),
        "{refusal}"
    );
    assert_eq!(
        g.speed(MS),
        0.0,
        "the first command's permit ends with the refusal"
    );
    assert_eq!(g.admit(&go(3, 0), ORIGIN, 2 * MS), Err(refusal), "latched");
    assert_eq!(g.speed(2 * MS), 0.0);
    assert_eq!(g.refused(), Some(refusal));
}

#[test]
fn one_supervisor_is_followed_from_any_command() {
    let mut g = gate(200, false);
    for seq in 40..50 {
        assert_eq!(g.admit(&go(seq, 0), ORIGIN, 0), Ok(1.0));
    }
    assert_eq!(g.pinned(), Some((RUN, ORIGIN)));
}

#[test]
fn a_new_run_is_followed_only_from_its_fresh_start() {
    let mut g = gate(200, false);
    g.admit(&go(9, 0), ORIGIN, 0).unwrap();
    let mut restarted = g.clone();
    let mut fresh = go(0, 0);
    fresh.run_id = RUN + 1;
    fresh.kind = kind::AWAITING_INPUT;
    fresh.level = level::EMERGENCY_STOP;
    assert_eq!(restarted.admit(&fresh, ORIGIN + 7, MS), Ok(0.0));
    assert_eq!(restarted.pinned(), Some((RUN + 1, ORIGIN + 7)));
    let mut mid_run = go(5, 0);
    mid_run.run_id = RUN + 1;
    assert!(matches!(
        g.admit(&mid_run, ORIGIN + 7, MS),
        Err(Refusal::NewRunWithoutStart { .. })
    ));
}

#[test]
fn a_sequence_that_goes_back_is_refused() {
    let mut g = gate(200, false);
    g.admit(&go(9, 0), ORIGIN, 0).unwrap();
    assert_eq!(
        g.admit(&go(9, 0), ORIGIN, 0),
        Err(Refusal::SequenceBack { seq: 9, last: 9 })
    );
}

#[test]
fn another_version_or_run_zero_is_refused() {
    let mut c = go(0, 0);
    c.version = 2;
    assert!(matches!(
        gate(200, false).admit(&c, ORIGIN, 0),
        Err(Refusal::WrongVersion { found: 2, .. })
    ));
    let mut c = go(0, 0);
    c.run_id = 0;
    assert_eq!(
        gate(200, false).admit(&c, ORIGIN, 0),
        Err(Refusal::NoRun { seq: 0 })
    );
}

#[test]
fn the_speed_never_exceeds_the_levels_ceiling() {
    let mut c = go(1, 0);
    c.level = level::SLOW_DOWN;
    assert_eq!(speed_limit(&c, SLOW_DOWN_CEILING), SLOW_DOWN_CEILING);
    assert_eq!(speed_limit(&c, f32::NAN), 0.0);
    c.level = level::NOMINAL;
    for k in [
        kind::DEADLINE,
        kind::AWAITING_INPUT,
        kind::SHUTDOWN,
        kind::LAST + 1,
    ] {
        c.kind = k;
        assert_eq!(speed_limit(&c, 1.0), 0.0, "kind {k}");
    }
    c.kind = kind::SAMPLE;
    c.speed_scale = f32::NAN;
    assert_eq!(speed_limit(&c, 1.0), 0.0);
    c.speed_scale = 7.0;
    assert_eq!(speed_limit(&c, 1.0), 1.0);
    c.level = 4;
    assert_eq!(speed_limit(&c, 1.0), 0.0);
}

#[test]
fn settings_that_defeat_the_gate_are_refused() {
    assert_eq!(
        GateConfig::new(0, 0.5, false),
        Err(GateConfigError::Deadline { deadline_ns: 0 })
    );
    assert!(GateConfig::new(MAX_DEADLINE_NS, 0.5, false).is_ok());
    assert!(GateConfig::new(MAX_DEADLINE_NS + 1, 0.5, false).is_err());
    assert!(GateConfig::new(MS, f32::NAN, false).is_err());
    assert!(GateConfig::new(MS, 1.5, false).is_err());
}
