//! The loop around the tick (`Engine`) through its seams: a recording `Outbox` and a host
//! clock the test sets. What a live supervisor publishes, with no process and no shared
//! memory: every command stamped and numbered by the engine, the log line built from the very
//! command sent, the stale deadline, a foreign sample, resets and the budget.

use tipguard_core::{Engine, Host, LatchRecord, LogEvent, Outbox, ResetGate, Tick};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_wire::{Cause, ImuSample, Level};
use tipguard_wire::{
    CommandKind, ResetRequest, ResetResult, SafetyCommand, SupervisorStatus, WIRE_VERSION,
};

const RUN: u64 = 0x5eed;
const MS: u64 = 1_000_000;
/// The host clock at the first sample: a running machine's monotonic clock is never 0.
const T0: u64 = 5_000_000_000;

fn model() -> ModelFile {
    tipguard_lstm_kernel::testing::golden_model()
}

/// Everything the engine sent, in order.
#[derive(Default)]
struct Recorder {
    commands: Vec<SafetyCommand>,
    statuses: Vec<SupervisorStatus>,
    log: Vec<LogEvent>,
    latches: Vec<LatchRecord>,
    /// What `latch_store_failed` answers.
    store_failed: bool,
    /// The writer's queue is full: `persist_latch` refuses every record.
    queue_full: bool,
    /// `'c'` per command sent and `'l'` per latch record, in the order they came.
    order: String,
}

impl Outbox for Recorder {
    fn send_command(&mut self, command: &SafetyCommand) {
        self.commands.push(*command);
        self.order.push('c');
    }
    fn send_status(&mut self, status: &SupervisorStatus) {
        self.statuses.push(*status);
    }
    fn log(&mut self, event: LogEvent) {
        self.log.push(event);
    }
    fn persist_latch(&mut self, latch: &LatchRecord) -> bool {
        if self.queue_full {
            return false;
        }
        self.latches.push(*latch);
        self.order.push('l');
        true
    }
    fn latch_store_failed(&self) -> bool {
        self.store_failed
    }
}

/// A host clock that advances by `step_ns` on every read (the engine's stage marks read it).
struct Clock {
    now_ns: u64,
    step_ns: u64,
}

impl Host for Clock {
    fn now_ns(&mut self) -> u64 {
        self.now_ns += self.step_ns;
        self.now_ns
    }
}

/// The default policy without the learned detector's levels: this synthetic rover at rest is
/// no normal driving the model has seen, and these tests are about the loop, not the model.
fn policy() -> PolicyConfig {
    let mut config = PolicyConfig::default();
    for level in [
        &mut config.detector.warning,
        &mut config.detector.slow_down,
        &mut config.detector.emergency_stop,
    ] {
        level.enabled = false;
    }
    config
}

fn engine(step_ns: u64, budget_ns: u64) -> Engine<Recorder, Clock> {
    engine_over(Tick::new(&model(), &policy()).unwrap(), step_ns, budget_ns)
}

/// An engine over a tick the caller prepared (restored from a store, say).
fn engine_over(tick: Tick, step_ns: u64, budget_ns: u64) -> Engine<Recorder, Clock> {
    Engine::new(
        tick,
        Recorder::default(),
        Clock {
            now_ns: T0,
            step_ns,
        },
        ResetGate::new(RUN, 2_000 * MS),
        budget_ns,
        SupervisorStatus::default(),
    )
}

/// Sample `i` of a level rover at rest (small deterministic wobble, no stuck axis), rolled
/// by `roll_deg`.
fn sample(i: u64, roll_deg: f32) -> ImuSample {
    let w = ((i * 7919) % 13) as f32 * 1e-3;
    let (s, c) = roll_deg.to_radians().sin_cos();
    ImuSample::new(
        i,
        i * 10 * MS,
        [w, 9.81 * s + w, 9.81 * c - w],
        [w, -w, 0.5 * w],
    )
}

/// Feeds samples `from..to` at 10 ms on the host clock.
fn feed(e: &mut Engine<Recorder, Clock>, from: u64, to: u64, roll_deg: f32) {
    for i in from..to {
        let at = T0 + i * 10 * MS;
        e.on_sample(&sample(i, roll_deg), at, at);
    }
}

#[test]
fn every_command_is_numbered_stamped_and_names_its_run_sample_and_receive_time() {
    let mut e = engine(1_000, u64::MAX);
    feed(&mut e, 0, 50, 0.0);
    let (summary, out) = e.finish();
    assert_eq!(summary.ticks, 50);
    // 50 sample commands and the Shutdown stop.
    assert_eq!(out.commands.len(), 51);
    for (k, c) in out.commands.iter().enumerate() {
        assert_eq!(c.seq, k as u64);
        assert_eq!((c.run_id, c.version), (RUN, WIRE_VERSION));
        assert!(c.stamp_ns > T0, "stamped on the host clock");
        // The drive permit is the stale deadline: the silence after which the supervisor
        // would stop the rover itself.
        assert_eq!(
            u64::from(c.permit_ns),
            (policy().sample_guard.stale_after_ms * 1e6).round() as u64
        );
    }
    for (i, c) in out.commands[..50].iter().enumerate() {
        assert_eq!(c.kind(), Some(CommandKind::Sample));
        assert_eq!(c.sample_seq, i as u64);
        assert_eq!(c.received_ns, T0 + i as u64 * 10 * MS);
    }
    let last = out.commands.last().unwrap();
    assert_eq!(last.kind(), Some(CommandKind::Shutdown));
    assert_eq!(last.level(), Level::EmergencyStop);
    assert_eq!(out.statuses.len(), 50, "a status per sample tick");
}

#[test]
fn every_level_change_is_logged_from_the_command_that_made_it() {
    let mut e = engine(1_000, u64::MAX);
    feed(&mut e, 0, 100, 0.0);
    // Rolled far past the 39.8 deg static tip angle of the default policy's rover.
    feed(&mut e, 100, 160, 60.0);
    let (_, out) = e.finish();
    let logged: Vec<(u64, Level)> = out
        .log
        .iter()
        .filter_map(|l| match l {
            LogEvent::Level { sample_seq, to, .. } => Some((*sample_seq, *to)),
            _ => None,
        })
        .collect();
    let mut changes = Vec::new();
    let mut previous = Level::EmergencyStop; // the state before the first command
    for c in &out.commands {
        if c.level() != previous {
            changes.push((c.sample_seq, c.level()));
            previous = c.level();
        }
    }
    assert_eq!(logged, changes);
    assert!(
        changes.iter().any(|&(_, l)| l == Level::EmergencyStop),
        "{changes:?}"
    );
}

#[test]
fn silence_past_the_deadline_commands_a_stop_and_logs_the_level_commanded() {
    let mut e = engine(1_000, u64::MAX);
    feed(&mut e, 0, 50, 0.0);
    let last_received = T0 + 49 * 10 * MS;
    let stale = policy().sample_guard.stale_after_ms as u64 * MS;
    e.on_silence(last_received + stale);
    e.on_silence(last_received + stale + 1);
    let (_, out) = e.finish();
    let [.., repeat, deadline, _shutdown] = &out.commands[..] else {
        unreachable!()
    };
    assert_eq!(repeat.kind(), Some(CommandKind::Heartbeat));
    assert_ne!(repeat.level(), Level::EmergencyStop);
    assert_eq!(deadline.kind(), Some(CommandKind::Deadline));
    assert_eq!(deadline.level(), Level::EmergencyStop);
    assert!(Cause::from_bits_truncate(deadline.cause).contains(Cause::STALE_INPUT));
    assert_eq!(deadline.speed_limit(0.5), 0.0);
    let stale_logs: Vec<_> = out
        .log
        .iter()
        .filter_map(|l| match l {
            LogEvent::Stale { level, .. } => Some(*level),
            _ => None,
        })
        .collect();
    assert_eq!(stale_logs, [Level::EmergencyStop]);
}

#[test]
fn a_foreign_sample_stops_and_the_stop_is_released_only_once_the_driver_alone_feeds() {
    let mut e = engine(1_000, u64::MAX);
    feed(&mut e, 0, 50, 0.0);
    let at = T0 + 50 * 10 * MS;
    e.on_foreign_sample(&sample(50, 0.0), at, at);
    let reset = |stop_id, at| ResetRequest::new(7 + at / MS, RUN, stop_id, at);
    // The next foreign sample keeps the cause; a reset now is refused.
    let at = T0 + 51 * 10 * MS;
    e.on_foreign_sample(&sample(51, 0.0), at, at);
    e.on_reset(&reset(1, at + MS), at + MS);
    // The driver feeds again: the operator's reset releases the stop.
    feed(&mut e, 52, 60, 0.0);
    let at = T0 + 60 * 10 * MS;
    e.on_reset(&reset(1, at), at);
    let (_, out) = e.finish();

    let foreign = out.commands.iter().find(|c| c.sample_seq == 50).unwrap();
    assert_eq!(foreign.level(), Level::EmergencyStop);
    assert!(Cause::from_bits_truncate(foreign.cause).contains(Cause::FOREIGN_SOURCE));
    assert!(out.log.contains(&LogEvent::ForeignSample { seq: 50 }));
    // Latched while the driver feeds, until the reset.
    assert!(
        out.commands
            .iter()
            .filter(|c| (52..60).contains(&c.sample_seq) && c.kind() == Some(CommandKind::Sample))
            .all(|c| c.level() == Level::EmergencyStop)
    );
    let answers: Vec<u8> = out
        .statuses
        .iter()
        .filter(|s| s.reset_request_id != 0)
        .map(|s| s.reset_result)
        .collect();
    assert_eq!(answers.first(), Some(&(ResetResult::CausePersists as u8)));
    assert_eq!(answers.last(), Some(&(ResetResult::Accepted as u8)));
    let released = out
        .commands
        .iter()
        .find(|c| c.kind() == Some(CommandKind::Reset))
        .unwrap();
    assert_eq!(released.level(), Level::SlowDown);
}

#[test]
fn ticks_over_budget_are_counted_logged_and_raise_the_level() {
    // Every clock read advances 10 ms: a tick takes tens of ms against a 1 us budget.
    let mut e = engine(10 * MS, 1_000);
    feed(&mut e, 0, 30, 0.0);
    let (summary, out) = e.finish();
    assert_eq!(summary.overruns, 30);
    assert!(
        out.log
            .iter()
            .any(|l| matches!(l, LogEvent::Overrun { .. }))
    );
    assert!(out.commands.iter().any(|c| {
        Cause::from_bits_truncate(c.cause).contains(Cause::OVERRUN) && c.level() > Level::Nominal
    }));
}

/// Issue 15 item 2: after a stall, the queue holds samples the supervisor never saw in time.
/// Judging them now would judge the past as the present (holds and debounce compressed into
/// one burst at one host time). Samples older than the stale deadline are dropped unjudged
/// and counted; the first judged sample after them carries the gap.
#[test]
fn a_backlog_older_than_the_stale_deadline_is_dropped_counted_and_flagged_as_a_gap() {
    let mut e = engine(1_000, u64::MAX);
    feed(&mut e, 0, 100, 0.0);
    // The supervisor stalls 300 ms: samples 100..130 (stamps 1.00 to 1.29 s) queue and are
    // drained at once, 10 us apart, from host time T0 + 1.30 s.
    let drained_from = T0 + 1_300 * MS;
    for (k, i) in (100..130).enumerate() {
        let at = drained_from + k as u64 * 10_000;
        e.on_sample(&sample(i, 0.0), at, at);
    }
    let (summary, out) = e.finish();
    // With the 50 ms default deadline, samples stamped before 1.25 s were older than it when
    // taken (stale by the host time since their stamp, against the stream's delay so far).
    let stale = policy().sample_guard.stale_after_ms as u64 * MS;
    assert_eq!(stale, 50 * MS);
    let judged: Vec<u64> = out
        .commands
        .iter()
        .filter(|c| c.kind() == Some(CommandKind::Sample))
        .map(|c| c.sample_seq)
        .collect();
    let expected: Vec<u64> = (0..100).chain(125..130).collect();
    assert_eq!(
        judged, expected,
        "only samples within the deadline are judged"
    );
    assert_eq!(summary.ticks, 105);
    let first_after = out.commands.iter().find(|c| c.sample_seq == 125).unwrap();
    assert!(
        Cause::from_bits_truncate(first_after.active).contains(Cause::SEQUENCE_GAP),
        "the first judged sample after the drop is a gap: {:#x}",
        first_after.active
    );
    let last_status = out.statuses.last().unwrap();
    assert_eq!(
        last_status.samples_dropped, 25,
        "every unjudged sample counted"
    );
    let drops: Vec<_> = out
        .log
        .iter()
        .filter(|l| matches!(l, LogEvent::StaleSamples { .. }))
        .collect();
    assert_eq!(
        drops,
        [&LogEvent::StaleSamples {
            first_seq: 100,
            total: 1
        }],
        "the drop is logged once, naming the first sample"
    );
    assert_eq!((summary.samples_stale, summary.samples_unjudged), (25, 25));
}

/// Issue 30 item 1: the engine hands the durable store every change of the stop number or the
/// latch, each after the command that made it was sent, with that command's run, stamp and
/// cause; a stop restored from the store starts latched with its number and is not handed
/// back; a failed store stops the rover with LATCH_STORE.
#[test]
fn every_latch_change_goes_to_the_store_after_its_command() {
    let mut e = engine(1_000, u64::MAX);
    feed(&mut e, 0, 100, 0.0);
    feed(&mut e, 100, 160, 60.0);
    let (_, out) = e.finish();
    let stop = out
        .commands
        .iter()
        .position(|c| c.level() == Level::EmergencyStop && c.kind() == Some(CommandKind::Sample))
        .expect("the roll latches a stop");
    let command = out.commands[stop];
    assert_eq!(
        out.latches,
        [LatchRecord {
            stop_id: 1,
            latched: true,
            cause: Cause::from_bits_truncate(command.cause),
            run_id: RUN,
            stamp_ns: command.stamp_ns,
        }],
        "one change, the stop, stored with its command's cause"
    );
    // Handed over right after the stop's command, never before it.
    let commands_before_latch = out.order.find('l').unwrap();
    assert_eq!(commands_before_latch, stop + 1, "{}", out.order);

    // Restored: latched from the first sample, stop 4 still, nothing handed back until the
    // reset of stop 4 releases it.
    let mut tick = Tick::new(&model(), &policy()).unwrap();
    tick.restore(4, true, Cause::NON_FINITE);
    let mut e = engine_with(tick);
    feed(&mut e, 0, 50, 0.0);
    let at = T0 + 50 * 10 * MS;
    e.on_reset(&ResetRequest::new(1, RUN, 4, at), at);
    let (_, out) = e.finish();
    let judged = judged(&out);
    assert!(judged.iter().all(|c| c.level() == Level::EmergencyStop
        && Cause::from_bits_truncate(c.cause) == Cause::NON_FINITE));
    assert_eq!(out.statuses.last().unwrap().stop_id, 4);
    assert_eq!(out.latches.len(), 1, "{:?}", out.latches);
    assert_eq!(
        (out.latches[0].stop_id, out.latches[0].latched),
        (4, false),
        "the release is stored"
    );

    // A failed store: EmergencyStop LATCH_STORE on the next decision.
    let mut e = engine(1_000, u64::MAX);
    feed(&mut e, 0, 50, 0.0);
    e.outbox().store_failed = true;
    feed(&mut e, 50, 51, 0.0);
    let (_, out) = e.finish();
    let last = out
        .commands
        .iter()
        .rfind(|c| c.kind() == Some(CommandKind::Sample))
        .unwrap();
    assert_eq!(last.level(), Level::EmergencyStop);
    assert!(Cause::from_bits_truncate(last.cause).contains(Cause::LATCH_STORE));
}

/// The commands of sample ticks.
fn judged(out: &Recorder) -> Vec<&SafetyCommand> {
    out.commands
        .iter()
        .filter(|c| c.kind() == Some(CommandKind::Sample))
        .collect()
}

/// An engine over a prepared tick, with the clock step and budget of the store tests.
fn engine_with(tick: Tick) -> Engine<Recorder, Clock> {
    engine_over(tick, 1_000, u64::MAX)
}

/// Issue 30 item 1, the restart interlock: after a run that did not end cleanly the engine
/// commands EmergencyStop with RESTART on a rover at rest, at a new stop; a reset is refused
/// (`interlocked`), the operator's start of that stop releases it (`started`), and the
/// status says the interlock while it holds.
#[test]
fn after_an_unclean_end_only_the_operators_start_releases_the_interlock() {
    let mut tick = Tick::new(&model(), &policy()).unwrap();
    // The store said: stop 4, not latched, and the run never ended cleanly.
    tick.restore_interlocked(4, false, Cause::NONE);
    assert!(tick.is_interlocked());
    let mut e = engine_with(tick);
    feed(&mut e, 0, 50, 0.0);
    let at = T0 + 50 * 10 * MS;
    e.on_reset(&ResetRequest::new(1, RUN, 5, at), at);
    e.on_reset(
        &ResetRequest::of_kind(tipguard_wire::ResetKind::Start, 2, RUN, 5, at + MS),
        at + MS,
    );
    feed(&mut e, 50, 60, 0.0);
    let (_, out) = e.finish();
    let judged = judged(&out);
    assert!(
        judged[..50]
            .iter()
            .all(|c| c.level() == Level::EmergencyStop
                && c.speed_limit(1.0) == 0.0
                && Cause::from_bits_truncate(c.cause).contains(Cause::RESTART)),
        "stopped with RESTART until the start"
    );
    assert!(
        judged[50..]
            .iter()
            .all(|c| c.level() < Level::EmergencyStop),
        "released by the start"
    );
    let answers: Vec<(u8, u8)> = out
        .statuses
        .iter()
        .filter(|s| s.reset_request_id != 0)
        .map(|s| (s.reset_result, s.interlock))
        .collect();
    assert_eq!(answers.first(), Some(&(ResetResult::Interlocked as u8, 1)));
    assert!(
        answers.contains(&(ResetResult::Started as u8, 0)),
        "{answers:?}"
    );
    assert_eq!(out.statuses[0].interlock, 1);
    assert_eq!(
        out.statuses[0].stop_id, 5,
        "a new stop after the stored one"
    );
}

/// A start is not a reset: without an interlock it is refused, and a stored latched stop
/// from a run that ended uncleanly keeps its number and its cause beside RESTART.
#[test]
fn a_start_without_an_interlock_is_refused_and_a_stored_stop_keeps_its_cause() {
    let mut tick = Tick::new(&model(), &policy()).unwrap();
    tick.restore(4, true, Cause::NON_FINITE);
    let mut e = engine_with(tick);
    feed(&mut e, 0, 50, 0.0);
    let at = T0 + 50 * 10 * MS;
    e.on_reset(
        &ResetRequest::of_kind(tipguard_wire::ResetKind::Start, 1, RUN, 4, at),
        at,
    );
    let (_, out) = e.finish();
    let last = out.statuses.last().unwrap();
    assert_eq!(last.reset_result, ResetResult::NotInterlocked as u8);
    assert_eq!(last.level, Level::EmergencyStop.as_u8());

    // Two states kept apart: the start lifts the interlock, the stored stop stays latched
    // until its own reset.
    let mut tick = Tick::new(&model(), &policy()).unwrap();
    tick.restore_interlocked(4, true, Cause::NON_FINITE);
    assert_eq!(tick.stop_id(), 4);
    let mut e = engine_with(tick);
    feed(&mut e, 0, 50, 0.0);
    let at = T0 + 50 * 10 * MS;
    e.on_reset(
        &ResetRequest::of_kind(tipguard_wire::ResetKind::Start, 1, RUN, 4, at),
        at,
    );
    feed(&mut e, 50, 60, 0.0);
    let later = T0 + 60 * 10 * MS;
    e.on_reset(&ResetRequest::new(2, RUN, 4, later), later);
    feed(&mut e, 60, 70, 0.0);
    let (_, out) = e.finish();
    let cause = Cause::from_bits_truncate(out.commands[0].cause);
    assert!(
        cause.contains(Cause::NON_FINITE | Cause::RESTART),
        "{cause}"
    );
    let judged = judged(&out);
    assert!(
        judged[..60]
            .iter()
            .all(|c| c.level() == Level::EmergencyStop),
        "latched through the start"
    );
    assert!(
        judged[60..]
            .iter()
            .all(|c| c.level() < Level::EmergencyStop)
    );
    let answers: Vec<u8> = out
        .statuses
        .iter()
        .filter(|s| s.reset_request_id != 0)
        .map(|s| s.reset_result)
        .collect();
    assert!(
        answers.contains(&(ResetResult::Started as u8)),
        "{answers:?}"
    );
    assert!(
        answers.contains(&(ResetResult::Accepted as u8)),
        "{answers:?}"
    );
}

/// Issue 34 item 5, found by the protocol model's rogue (red first): after a restart into the
/// interlock with a stored latched stop, the operator's reset is refused (`interlocked`) and
/// the start lifts the interlock; a replay of that first reset, genuine bytes with the
/// operator's MAC and not the last id handled, then released the latched stop without the
/// operator's act. A request stamped no later than the last one the gate admitted is a replay
/// now, refused as a duplicate.
#[test]
fn a_replayed_earlier_request_cannot_release_a_stop() {
    let mut tick = Tick::new(&model(), &policy()).unwrap();
    tick.restore_interlocked(4, true, Cause::NON_FINITE);
    let mut e = engine_with(tick);
    feed(&mut e, 0, 50, 0.0);
    let at = T0 + 50 * 10 * MS;
    let reset = ResetRequest::new(1, RUN, 4, at);
    e.on_reset(&reset, at);
    let start = ResetRequest::of_kind(tipguard_wire::ResetKind::Start, 2, RUN, 4, at + MS);
    e.on_reset(&start, at + MS);
    feed(&mut e, 50, 60, 0.0);
    let later = T0 + 60 * 10 * MS;
    e.on_reset(&reset, later);
    feed(&mut e, 60, 70, 0.0);
    let (_, out) = e.finish();
    let answers: Vec<u8> = out
        .statuses
        .iter()
        .filter(|s| s.reset_request_id != 0)
        .map(|s| s.reset_result)
        .collect();
    assert_eq!(
        answers.last(),
        Some(&(ResetResult::Duplicate as u8)),
        "{answers:?}"
    );
    assert!(
        judged(&out)
            .iter()
            .all(|c| c.level() == Level::EmergencyStop),
        "the stored stop stays latched: only a new request of the operator's releases it"
    );
}

/// Red team (review of issue 30 item 1): a latch change the writer's queue refused (a writer
/// stuck on a slow disk) was offered again with each command, the shutdown's the last; the run
/// was then stored as ended cleanly over the older record, so the next start came up without
/// the stop and without the interlock. The summary now says whether the last latch state was
/// handed over, and the supervisor stores no clean end without it.
#[test]
fn a_latch_change_the_store_never_got_is_no_clean_end() {
    let mut e = engine(1_000, u64::MAX);
    feed(&mut e, 0, 100, 0.0);
    e.outbox().queue_full = true;
    feed(&mut e, 100, 160, 60.0);
    let (summary, out) = e.finish();
    assert!(
        out.commands
            .iter()
            .any(|c| c.level() == Level::EmergencyStop && c.kind() == Some(CommandKind::Sample)),
        "the roll latches a stop"
    );
    assert!(out.latches.is_empty(), "the queue refused it");
    assert!(!summary.latch_handed_over);

    let mut e = engine(1_000, u64::MAX);
    feed(&mut e, 0, 100, 0.0);
    feed(&mut e, 100, 160, 60.0);
    let (summary, _) = e.finish();
    assert!(summary.latch_handed_over, "a store that took every change");
}

/// Issue 30 item 6 through the engine: a rover that keeps turning under the restart
/// interlock's stop (0.5 rad/s of yaw: its drive does not hold it). Once the stop has held its
/// stopping time and margin, every command names `STOP_INEFFECTIVE`, the alarm is logged once,
/// and the operator's start no longer releases the rover: the alarm latched.
#[test]
fn a_rover_moving_under_a_stop_is_alarmed_once_and_held_past_the_start() {
    let mut tick = Tick::new(&model(), &policy()).unwrap();
    tick.restore_interlocked(4, false, Cause::NONE);
    let mut e = engine_with(tick);
    let judge = policy().stop_check.judge_after_ns() / (10 * MS);
    let turning = |i: u64| {
        let mut s = sample(i, 0.0);
        s.values[5] += 0.5;
        s
    };
    let n = judge + 50;
    for i in 0..n {
        let at = T0 + i * 10 * MS;
        e.on_sample(&turning(i), at, at);
    }
    let at = T0 + n * 10 * MS;
    e.on_reset(
        &ResetRequest::of_kind(tipguard_wire::ResetKind::Start, 1, RUN, 5, at),
        at,
    );
    feed(&mut e, n, n + 50, 0.0);
    let (_, out) = e.finish();
    let judged = judged(&out);
    let first = judged
        .iter()
        .position(|c| Cause::from_bits_truncate(c.cause).contains(Cause::STOP_INEFFECTIVE))
        .expect("the alarm");
    assert!(
        first as u64 >= judge && first as u64 <= judge + 20,
        "alarm at sample {first}, judged from {judge}"
    );
    assert!(
        judged[first..]
            .iter()
            .all(|c| c.level() == Level::EmergencyStop
                && Cause::from_bits_truncate(c.cause).contains(Cause::STOP_INEFFECTIVE)),
        "held, naming the alarm, past the operator's start"
    );
    let alarms = out
        .log
        .iter()
        .filter(|l| matches!(l, LogEvent::StopIneffective { .. }))
        .count();
    assert_eq!(alarms, 1, "{:?}", out.log);
}
