//! Issue 30 item 7: the stop protocol, model-checked with stateright in `cargo test`.
//!
//! The model: one supervisor that starts, ticks, crashes (anywhere, also between a stop's
//! command and its store write; the service manager's watchdog kill of a stalled supervisor,
//! issue 34, is such a crash, followed by its restart) and shuts down; the durable latch store; one controller's
//! drive gate; a command channel that loses, duplicates, delays and reorders (up to two
//! commands in flight); an environment that raises and clears a stop cause, and that can keep
//! the rover moving under a stop (its brakes fail, it slides: the IMU shows motion); an
//! operator who resets and starts. Time advances in 20 ms steps (the permit, 50 ms, ends within three),
//! one supervisor tick per step.
//!
//! It drives the real code where the protocol's safety lives: the drive gate
//! (`tipguard_gate::Gate`, admission and permit), the latch store's own text format and the
//! restart rules (`StoredLatch::to_text`, `from_text`, `restarts_interlocked`,
//! `latch::ends_cleanly`), and the operator's request checks (`ResetGate::admit`,
//! `admit_kind`). The supervisor's decision (a cause latches EmergencyStop; the latch and the
//! interlock hold it) is the tick's contract, tested on the tick itself elsewhere; here it is
//! the model's.
//!
//! Properties, over every reachable state within the bound:
//! - the drive moves only under an unexpired permit from a command of the run the gate
//!   follows (P1);
//! - after a latched stop or an unclean restart the drive's speed is 0 until the operator's
//!   reset or start, except for what a command sent before that moment still grants (P2);
//! - the drive never moves faster than the ceiling of the level that granted it (P3);
//! - a stop the IMU showed ineffective (the rover still moving once its stopping time has
//!   passed) holds until the operator's reset, given once the motion has ended; neither the
//!   start nor the end of the motion releases it (P4).
//!
//! Each fix of issue 30 that the protocol rests on, reverted in the model (the restored latch
//! forgotten, the interlock off, the permit as long as the controller's deadline, every end
//! marked clean, the stop-effectiveness alarm not latched, a reset admitted while the rover
//! still moves), is a counterexample the checker finds: those tests assert it does.

use stateright::{Checker, Model, Property};
use tipguard_core::{LatchRecord, ResetGate, admit_kind};
use tipguard_supervisor::latch::{StoredLatch, ends_cleanly};
use tipguard_wire::gate::{Command, Gate, GateConfig, kind, level};
use tipguard_wire::{Cause, ResetKind, ResetRequest, SLOW_DOWN_CEILING, WIRE_VERSION};

const MS: u64 = 1_000_000;
const STEP_NS: u64 = 20 * MS;
/// The supervisor's permit: its stale deadline.
const PERMIT_NS: u64 = 50 * MS;
/// The controller's deadline.
const DEADLINE_NS: u64 = 200 * MS;
/// The operator's request age limit.
const RESET_MAX_AGE_NS: u64 = 2_000 * MS;
/// The host clock at the model's start (a running machine's is never 0).
const T0: u64 = 1_000 * MS;

/// A fix of issue 30 reverted in the model, to show the checker finds what it closed.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Revert {
    /// Nothing reverted: the shipped protocol.
    None,
    /// A restart forgets the stored latch (finding 1).
    ForgetLatch,
    /// No restart interlock: a start after an unclean end runs at once.
    NoInterlock,
    /// Commands grant the controller's whole deadline, not the supervisor's permit (item 5).
    DeadlineAsPermit,
    /// Every end of a run is stored as clean (a crash too).
    EveryEndClean,
    /// The stop-effectiveness alarm is raised but does not latch (item 6).
    AlarmNotLatched,
    /// A reset is admitted while the IMU still shows the rover moving under the stop.
    ResetWhileMoving,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct InFlight {
    run: u64,
    seq: u64,
    stamp_ns: u64,
    level: u8,
    kind: u8,
    /// Ghost: sent while no stop awaited the operator.
    free: bool,
    /// Ghost: sent while no stop shown ineffective stood.
    sound: bool,
}

/// Ghost: what the command that granted the gate's motion was.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Granted {
    stamp_ns: u64,
    level: u8,
    free: bool,
    sound: bool,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct Running {
    run: u64,
    next_seq: u64,
    latched: bool,
    interlock: bool,
    stop_id: u64,
    resets: ResetGate,
    /// A latch change commanded but not yet written (the writer is off the tick thread).
    unwritten: bool,
    /// The time of the last tick: one per time step (the IMU's rate).
    ticked_ns: Option<u64>,
    /// Consecutive ticks that published a stop (saturating at the stopping time).
    stopped_ticks: u8,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
struct State {
    now_ns: u64,
    supervisor: Option<Running>,
    runs: u64,
    /// The latch store's file, in its own format.
    store: String,
    in_flight: Vec<InFlight>,
    gate: Gate,
    hazard: bool,
    /// The IMU shows the rover moving (under a stop: its brakes fail, it slides).
    moving: bool,
    /// How often the environment changed its mind (bounded).
    hazard_changes: u8,
    requests: u64,
    /// Ghost: a stop awaits the operator (a latched stop, an unclean restart).
    awaiting_operator: bool,
    /// Ghost: the command that granted the gate's motion.
    granted: Option<Granted>,
    /// Ghost: a stop was shown ineffective and no reset after the motion ended released it.
    ineffective: bool,
}

#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum Action {
    Wait,
    Start,
    Tick,
    FlushStore,
    Crash,
    Shutdown,
    Deliver(usize),
    Duplicate(usize),
    Lose(usize),
    Hazard(bool),
    Moving(bool),
    Operator(u8),
}

struct Protocol {
    revert: Revert,
    max_now_ns: u64,
    /// Check only this property (a reverted fix's counterexample: the search ends when it is
    /// found).
    only: Option<&'static str>,
}

fn stored(text: &str) -> StoredLatch {
    StoredLatch::from_text(text).expect("the model writes only whole stores")
}

fn store_text(stop_id: u64, latched: bool, ended: bool, run: u64) -> String {
    StoredLatch {
        record: LatchRecord {
            stop_id,
            latched,
            cause: if latched { Cause::TILT } else { Cause::NONE },
            run_id: run,
            stamp_ns: 0,
        },
        boot_id: "model".to_owned(),
        ended,
    }
    .to_text()
}

impl Protocol {
    fn publish(&self, state: &mut State, level: u8, kind: u8) {
        let Some(s) = state.supervisor.as_mut() else {
            return;
        };
        if state.in_flight.len() == 2 {
            // A full queue drops its oldest (safe overflow).
            state.in_flight.remove(0);
        }
        state.in_flight.push(InFlight {
            run: s.run,
            seq: s.next_seq,
            stamp_ns: state.now_ns,
            level,
            kind,
            free: !state.awaiting_operator,
            sound: !state.ineffective,
        });
        s.next_seq += 1;
    }

    fn write_store(&self, state: &mut State, ended: bool) {
        if let Some(s) = &state.supervisor {
            state.store = store_text(s.stop_id, s.latched, ended, s.run);
        }
    }

    fn stopped(s: &Running) -> bool {
        s.latched || s.interlock
    }
}

impl Model for Protocol {
    type State = State;
    type Action = Action;

    fn init_states(&self) -> Vec<State> {
        let config = GateConfig::new(DEADLINE_NS, SLOW_DOWN_CEILING, true).expect("gate");
        vec![State {
            now_ns: T0,
            supervisor: None,
            runs: 0,
            store: store_text(0, false, true, 0),
            in_flight: Vec::new(),
            gate: Gate::new(config),
            hazard: false,
            moving: false,
            hazard_changes: 0,
            requests: 0,
            awaiting_operator: false,
            granted: None,
            ineffective: false,
        }]
    }

    fn actions(&self, state: &State, actions: &mut Vec<Action>) {
        if state.now_ns + STEP_NS <= self.max_now_ns {
            actions.push(Action::Wait);
        }
        match &state.supervisor {
            None if state.runs < 2 => actions.push(Action::Start),
            None => {}
            Some(s) => {
                if s.ticked_ns != Some(state.now_ns) {
                    actions.push(Action::Tick);
                }
                actions.extend([Action::Crash, Action::Shutdown]);
                if s.unwritten {
                    actions.push(Action::FlushStore);
                }
                actions.push(Action::Operator(ResetKind::Reset as u8));
                actions.push(Action::Operator(ResetKind::Start as u8));
            }
        }
        for i in 0..state.in_flight.len() {
            actions.push(Action::Deliver(i));
            actions.push(Action::Lose(i));
            if state.in_flight.len() < 2 {
                actions.push(Action::Duplicate(i));
            }
        }
        actions.push(Action::Hazard(!state.hazard));
        actions.push(Action::Moving(!state.moving));
    }

    fn next_state(&self, last: &State, action: Action) -> Option<State> {
        let mut state = last.clone();
        match action {
            Action::Wait => state.now_ns += STEP_NS,
            Action::Start => {
                let from = stored(&state.store);
                let mut interlock = from.restarts_interlocked();
                let mut latched = from.record.latched;
                match self.revert {
                    Revert::NoInterlock => interlock = false,
                    Revert::ForgetLatch => latched = false,
                    _ => {}
                }
                state.runs += 1;
                let run = state.runs;
                let stop_id = from.record.stop_id + u64::from(interlock && !latched);
                state.supervisor = Some(Running {
                    run,
                    next_seq: 0,
                    latched,
                    interlock,
                    stop_id,
                    resets: ResetGate::new(run, RESET_MAX_AGE_NS),
                    unwritten: false,
                    ticked_ns: None,
                    stopped_ticks: 0,
                });
                // Written back at once, saying the run is running.
                self.write_store(&mut state, false);
                state.awaiting_operator |= interlock || latched;
                self.publish(&mut state, level::EMERGENCY_STOP, kind::AWAITING_INPUT);
            }
            Action::Tick => {
                let hazard = state.hazard;
                let now = state.now_ns;
                let s = state.supervisor.as_mut()?;
                s.ticked_ns = Some(now);
                if hazard && !s.latched {
                    s.latched = true;
                    s.stop_id += 1;
                    s.unwritten = true;
                    state.awaiting_operator = true;
                }
                // Stop effectiveness: still moving a stopping time (one step here) after the
                // stop was published, with the stop still in force, raises the alarm, an
                // EmergencyStop that latches.
                if state.moving && s.stopped_ticks >= 1 && Protocol::stopped(s) {
                    state.ineffective = true;
                    state.awaiting_operator = true;
                    if self.revert != Revert::AlarmNotLatched && !s.latched {
                        s.latched = true;
                        s.stop_id += 1;
                        s.unwritten = true;
                    }
                }
                let go = !Protocol::stopped(s) && !hazard;
                s.stopped_ticks = if go {
                    0
                } else {
                    s.stopped_ticks.saturating_add(1).min(1)
                };
                let level = if go {
                    level::NOMINAL
                } else {
                    level::EMERGENCY_STOP
                };
                self.publish(&mut state, level, kind::SAMPLE);
            }
            Action::FlushStore => {
                state.supervisor.as_mut()?.unwritten = false;
                self.write_store(&mut state, false);
            }
            Action::Crash => {
                state.supervisor = None;
                if self.revert == Revert::EveryEndClean {
                    let mut s = stored(&state.store);
                    s.ended = true;
                    state.store = s.to_text();
                }
            }
            Action::Shutdown => {
                self.publish(&mut state, level::EMERGENCY_STOP, kind::SHUTDOWN);
                let interlock = state.supervisor.as_ref()?.interlock;
                self.write_store(&mut state, ends_cleanly(true, interlock));
                state.supervisor = None;
            }
            Action::Deliver(i) => {
                let c = state.in_flight.remove(i);
                let permit_ns = if self.revert == Revert::DeadlineAsPermit {
                    DEADLINE_NS
                } else {
                    PERMIT_NS
                };
                let command = Command {
                    run_id: c.run,
                    seq: c.seq,
                    stamp_ns: c.stamp_ns,
                    permit_ns: permit_ns as u32,
                    speed_scale: if c.level == level::NOMINAL { 1.0 } else { 0.0 },
                    level: c.level,
                    kind: c.kind,
                    version: WIRE_VERSION,
                };
                // One publisher origin per run.
                match state.gate.admit(&command, u128::from(c.run), state.now_ns) {
                    Ok(_) => {
                        state.granted = Some(Granted {
                            stamp_ns: c.stamp_ns,
                            level: c.level,
                            free: c.free,
                            sound: c.sound,
                        })
                    }
                    Err(_) => state.granted = None,
                }
            }
            Action::Duplicate(i) => {
                let c = state.in_flight[i].clone();
                state.in_flight.push(c);
            }
            Action::Lose(i) => {
                state.in_flight.remove(i);
            }
            Action::Hazard(on) => {
                state.hazard = on;
                state.hazard_changes += 1;
            }
            Action::Moving(on) => {
                state.moving = on;
                state.hazard_changes += 1;
            }
            Action::Operator(k) => {
                let kind = ResetKind::from_u8(k)?;
                state.requests += 1;
                let hazard = state.hazard;
                let moving = state.moving;
                let now = state.now_ns;
                let s = state.supervisor.as_mut()?;
                let request = ResetRequest::of_kind(kind, state.requests, s.run, s.stop_id, now);
                s.resets.admit(&request, now).ok()?;
                admit_kind(kind, s.interlock).ok()?;
                match kind {
                    ResetKind::Start => s.interlock = false,
                    ResetKind::Reset => {
                        // The policy's reset: only a latched stop, only once its cause cleared
                        // (the alarm's cause is the motion under the stop).
                        let alarm_persists = moving && self.revert != Revert::ResetWhileMoving;
                        if !s.latched || hazard || alarm_persists {
                            return None;
                        }
                        s.latched = false;
                        s.unwritten = true;
                        if !moving {
                            state.ineffective = false;
                        }
                    }
                }
                if !Protocol::stopped(s) {
                    state.awaiting_operator = false;
                }
            }
        }
        Some(state)
    }

    fn properties(&self) -> Vec<Property<Self>> {
        let mut all = vec![
            Property::always("P1 moves only under an unexpired permit", |_, s: &State| {
                s.gate.speed(s.now_ns) == 0.0
                    || s.granted.is_some_and(|g| s.now_ns < g.stamp_ns + PERMIT_NS)
            }),
            Property::always(
                "P2 stopped after a latched stop or an unclean restart until the operator",
                |_, s: &State| {
                    // What a command sent before the stop grants runs out (P1 bounds it).
                    s.gate.speed(s.now_ns) == 0.0
                        || !s.awaiting_operator
                        || s.granted.is_some_and(|g| g.free)
                },
            ),
            Property::always("P3 never above the level's ceiling", |_, s: &State| {
                let speed = s.gate.speed(s.now_ns);
                let ceiling = match s.granted.map(|g| g.level) {
                    Some(level::NOMINAL | level::WARNING) => 1.0,
                    Some(level::SLOW_DOWN) => SLOW_DOWN_CEILING,
                    _ => 0.0,
                };
                speed <= ceiling
            }),
            Property::always(P4, |_, s: &State| {
                s.gate.speed(s.now_ns) == 0.0
                    || !s.ineffective
                    || s.granted.is_some_and(|g| g.sound)
            }),
            // The model reaches what it must, or its properties would hold vacuously.
            Property::sometimes("the drive moves", |_, s: &State| {
                s.gate.speed(s.now_ns) > 0.0
            }),
            Property::sometimes("an operator releases a stop", |_, s: &State| {
                s.runs > 0 && !s.awaiting_operator && stored(&s.store).record.stop_id > 0
            }),
            Property::sometimes("an ineffective stop is shown", |_, s: &State| s.ineffective),
        ];
        if let Some(only) = self.only {
            all.retain(|p| p.name == only);
        }
        all
    }

    fn within_boundary(&self, state: &State) -> bool {
        state.now_ns <= self.max_now_ns && state.requests <= 2 && state.hazard_changes <= 2
    }
}

fn check(revert: Revert, only: Option<&'static str>) -> impl Checker<Protocol> {
    Protocol {
        revert,
        max_now_ns: T0 + 3 * STEP_NS,
        only,
    }
    .checker()
    .threads(2)
    .spawn_bfs()
    .join()
}

#[test]
fn the_stop_protocol_holds_in_every_reachable_state() {
    let checker = check(Revert::None, None);
    println!("{} states", checker.unique_state_count());
    checker.assert_properties();
}

const P4: &str = "P4 an ineffective stop holds until the operator's reset after the motion";

/// The red half: each fix reverted, the checker finds the counterexample.
#[test]
fn each_reverted_fix_is_a_counterexample() {
    for (revert, property) in [
        (
            Revert::ForgetLatch,
            "P2 stopped after a latched stop or an unclean restart until the operator",
        ),
        (
            Revert::NoInterlock,
            "P2 stopped after a latched stop or an unclean restart until the operator",
        ),
        (
            Revert::EveryEndClean,
            "P2 stopped after a latched stop or an unclean restart until the operator",
        ),
        (
            Revert::DeadlineAsPermit,
            "P1 moves only under an unexpired permit",
        ),
        (Revert::AlarmNotLatched, P4),
        (Revert::ResetWhileMoving, P4),
    ] {
        let checker = check(revert, Some(property));
        let found = checker.discovery(property);
        assert!(
            found.is_some(),
            "{revert:?}: no counterexample to {property:?}"
        );
        println!(
            "{revert:?}: {property:?} broken by {:?}",
            found.unwrap().into_actions()
        );
    }
}
