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
//! - a peer without the keys never raises any speed (P5, issue 34 item 5): the drive moves only
//!   on a command the supervisor made. The rogue of the second model
//!   (`a_rogue_without_the_keys_never_drives_the_rover`) runs beside the rest: it forges a
//!   fresh start and a go from its own publisher (the slot after a crash, or before the
//!   supervisor), forges resets and starts naming the current run and stop, and replays the
//!   operator's last request. Its messages go through the real black channel
//!   (`tipguard_wire::auth::verify`) before the gates; its forged resets that P2 would catch
//!   are the operator's act it lacks.
//!
//! Each fix of issue 30 that the protocol rests on, reverted in the model (the restored latch
//! forgotten, the interlock off, the permit as long as the controller's deadline, every end
//! marked clean, the stop-effectiveness alarm not latched, a reset admitted while the rover
//! still moves), and each check of issue 34's black channel left out (the controller's, the
//! supervisor's), is a counterexample the checker finds: those tests assert it does.

use stateright::{Checker, Model, Property};
use tipguard_core::{LatchRecord, ResetGate, admit_kind};
use tipguard_gate::{Gate, GateConfig, kind, level};
use tipguard_supervisor::latch::{StoredLatch, ends_cleanly};
use tipguard_wire::auth::{KEY_LEN, MacKey, sign, source, verify};
use tipguard_wire::{
    Cause, CommandKind, ResetKind, ResetRequest, SLOW_DOWN_CEILING, SafetyCommand,
};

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
    /// The controller drives on a command without checking its MAC (issue 34).
    NoCommandMac,
    /// The supervisor judges a request without checking its MAC (issue 34).
    NoResetMac,
}

/// The rogue's own publisher origin and run id (it forges a supervisor's fresh start).
const ROGUE_ORIGIN: u128 = 1 << 100;
const ROGUE_RUN: u64 = 99;
/// The rogue's request ids (the operator's count up from 1).
const ROGUE_REQUEST: u64 = 1 << 40;
/// Acts of the rogue within the bound.
const ROGUE_ACTS: u8 = 2;

/// The deployment's keys, and the one the rogue has (a key of its own: it has not the
/// deployment's).
struct Keys {
    command: MacKey,
    reset: MacKey,
    rogue: MacKey,
}

impl Keys {
    fn new() -> Keys {
        let key = |fill| MacKey::new(&[fill; KEY_LEN], 1).expect("a key");
        Keys {
            command: key(1),
            reset: key(2),
            rogue: key(9),
        }
    }
}

/// A request as sent: what the rogue records and replays (signed again on sending; the same
/// bytes give the same MAC).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct SentRequest {
    id: u64,
    run: u64,
    stop: u64,
    stamp_ns: u64,
    kind: u8,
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
    /// Made by the rogue, signed with its own key.
    forged: bool,
    /// The publisher it came from.
    origin: u128,
}

/// Ghost: what the command that granted the gate's motion was.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
struct Granted {
    stamp_ns: u64,
    level: u8,
    free: bool,
    sound: bool,
    /// Made by the supervisor.
    genuine: bool,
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
    /// The rogue's acts so far (bounded), and the operator's last request as it heard it.
    rogue_acts: u8,
    heard_request: Option<SentRequest>,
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
    /// The rogue sends a forged command from its own publisher.
    RogueCommand,
    /// The rogue sends a forged request of this kind, naming the current run and stop.
    RogueRequest(u8),
    /// The rogue replays the operator's last request.
    ReplayRequest,
}

/// What the rogue peer without the keys does (issue 34 item 5). Each is its own search, and
/// beside it the rover does not move under a stop (P4 is the first model's).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Rogue {
    /// No rogue: the first model.
    Absent,
    /// It forges commands from its own publisher.
    Commands,
    /// It forges requests and replays the operator's.
    Requests,
}

struct Protocol {
    revert: Revert,
    rogue: Rogue,
    keys: Keys,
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
            forged: false,
            origin: u128::from(s.run),
        });
        s.next_seq += 1;
    }

    /// A request reaches the supervisor: the black channel first, then the real request
    /// checks and the policy's reset. `by_operator` is the ghost of whose act it is.
    fn request(
        &self,
        state: &mut State,
        sent: SentRequest,
        key: &MacKey,
        by_operator: bool,
    ) -> bool {
        let hazard = state.hazard;
        let moving = state.moving;
        let now = state.now_ns;
        let Some(s) = state.supervisor.as_mut() else {
            return false;
        };
        let Some(kind) = ResetKind::from_u8(sent.kind) else {
            return false;
        };
        let mut request = ResetRequest::of_kind(kind, sent.id, sent.run, sent.stop, sent.stamp_ns);
        sign(&mut request, key, source::OPERATOR);
        if self.revert != Revert::NoResetMac
            && verify(&request, &self.keys.reset, source::OPERATOR).is_err()
        {
            return false;
        }
        // Every request admitted or refused by the gate counts as handled (the real gate's
        // state is kept either way).
        if s.resets.admit(&request, now).is_err()
            || request.stop_id != s.stop_id
            || admit_kind(kind, s.interlock).is_err()
        {
            return false;
        }
        match kind {
            ResetKind::Start => s.interlock = false,
            ResetKind::Reset => {
                // The policy's reset: only a latched stop, only once its cause cleared
                // (the alarm's cause is the motion under the stop).
                let alarm_persists = moving && self.revert != Revert::ResetWhileMoving;
                if !s.latched || hazard || alarm_persists {
                    return false;
                }
                s.latched = false;
                s.unwritten = true;
                if !moving && by_operator {
                    state.ineffective = false;
                }
            }
        }
        if !Protocol::stopped(s) && by_operator {
            state.awaiting_operator = false;
        }
        true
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
            rogue_acts: 0,
            heard_request: None,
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
            if state.in_flight.len() < 2 && self.rogue == Rogue::Absent {
                actions.push(Action::Duplicate(i));
            }
        }
        actions.push(Action::Hazard(!state.hazard));
        if state.rogue_acts < ROGUE_ACTS {
            match self.rogue {
                Rogue::Absent => actions.push(Action::Moving(!state.moving)),
                Rogue::Commands => actions.push(Action::RogueCommand),
                Rogue::Requests if state.supervisor.is_some() => {
                    actions.push(Action::RogueRequest(ResetKind::Reset as u8));
                    actions.push(Action::RogueRequest(ResetKind::Start as u8));
                    if state.heard_request.is_some() {
                        actions.push(Action::ReplayRequest);
                    }
                }
                Rogue::Requests => {}
            }
        }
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
                let mut command =
                    SafetyCommand::stop(c.seq, c.stamp_ns, 0, CommandKind::Sample, Cause::NONE);
                command.run_id = c.run;
                command.permit_ns = permit_ns as u32;
                command.speed_scale = if c.level == level::NOMINAL { 1.0 } else { 0.0 };
                command.level = c.level;
                command.requested = c.level;
                command.kind = c.kind;
                let key = if c.forged {
                    &self.keys.rogue
                } else {
                    &self.keys.command
                };
                sign(&mut command, key, source::SUPERVISOR);
                // The controller's black channel: a command that fails it is never heard.
                if self.revert != Revert::NoCommandMac
                    && verify(&command, &self.keys.command, source::SUPERVISOR).is_err()
                {
                    return Some(state);
                }
                match state
                    .gate
                    .admit(&command.gate_view(), c.origin, state.now_ns)
                {
                    Ok(_) => {
                        state.granted = Some(Granted {
                            stamp_ns: c.stamp_ns,
                            level: c.level,
                            free: c.free,
                            sound: c.sound,
                            genuine: !c.forged,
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
                state.requests += 1;
                let s = state.supervisor.as_ref()?;
                // Each act of the operator stamped after the last, also within one step.
                let sent = SentRequest {
                    id: state.requests,
                    run: s.run,
                    stop: s.stop_id,
                    stamp_ns: state.now_ns - 10 * MS + state.requests * MS,
                    kind: k,
                };
                // Without the rogue a refused request changes nothing the model tracks (the
                // operator's ids never repeat): no new state, a smaller search.
                // The rogue keeps the first request it hears (a replay of the last one is a
                // plain duplicate; an earlier one is the replay to fear).
                let recorded = self.rogue == Rogue::Requests;
                if recorded && state.heard_request.is_none() {
                    state.heard_request = Some(sent);
                }
                if !self.request(&mut state, sent, &self.keys.reset, true) && !recorded {
                    return None;
                }
            }
            Action::RogueCommand => {
                // Its own fresh start first (a stop, seq 0), then a go: what a controller
                // that lost its supervisor follows.
                state.rogue_acts += 1;
                let first = state.rogue_acts == 1;
                if state.in_flight.len() == 2 {
                    state.in_flight.remove(0);
                }
                state.in_flight.push(InFlight {
                    run: ROGUE_RUN,
                    seq: u64::from(!first),
                    stamp_ns: state.now_ns,
                    level: if first {
                        level::EMERGENCY_STOP
                    } else {
                        level::NOMINAL
                    },
                    kind: if first {
                        kind::AWAITING_INPUT
                    } else {
                        kind::SAMPLE
                    },
                    free: true,
                    sound: true,
                    forged: true,
                    origin: ROGUE_ORIGIN,
                });
            }
            Action::RogueRequest(k) => {
                state.rogue_acts += 1;
                let s = state.supervisor.as_ref()?;
                let sent = SentRequest {
                    id: ROGUE_REQUEST + u64::from(state.rogue_acts),
                    run: s.run,
                    stop: s.stop_id,
                    stamp_ns: state.now_ns,
                    kind: k,
                };
                self.request(&mut state, sent, &self.keys.rogue, false);
            }
            Action::ReplayRequest => {
                state.rogue_acts += 1;
                let sent = state.heard_request?;
                // The operator's own bytes: its key's MAC.
                self.request(&mut state, sent, &self.keys.reset, false);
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
            Property::always(P5, |_, s: &State| {
                s.gate.speed(s.now_ns) == 0.0 || s.granted.is_some_and(|g| g.genuine)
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
        if self.rogue != Rogue::Absent {
            // Beside the rogue the rover never moves under a stop.
            all.retain(|p| p.name != "an ineffective stop is shown");
        }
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
    let rogue = match revert {
        Revert::NoCommandMac => Rogue::Commands,
        Revert::NoResetMac => Rogue::Requests,
        _ => Rogue::Absent,
    };
    model(revert, rogue, only)
}

fn model(revert: Revert, rogue: Rogue, only: Option<&'static str>) -> impl Checker<Protocol> {
    // Beside the rogue, two time steps (its attacks need none: a forged start and go, a replay
    // within one step) and no duplicated command (the gate's sequence check is the first
    // model's): a search small enough for `cargo test`.
    let steps = if rogue == Rogue::Absent { 3 } else { 1 };
    Protocol {
        revert,
        rogue,
        keys: Keys::new(),
        max_now_ns: T0 + steps * STEP_NS,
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
const P2: &str = "P2 stopped after a latched stop or an unclean restart until the operator";
const P5: &str = "P5 a peer without the keys never raises any speed";

/// Issue 34 item 5: the same protocol beside a rogue without the keys. Every property holds.
#[test]
fn a_rogue_without_the_keys_never_drives_the_rover() {
    for rogue in [Rogue::Commands, Rogue::Requests] {
        let checker = model(Revert::None, rogue, None);
        println!("{rogue:?}: {} states", checker.unique_state_count());
        checker.assert_properties();
    }
}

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
        (Revert::NoCommandMac, P5),
        (Revert::NoResetMac, P2),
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
