//! The supervisor loop's per-wake-up steps, independent of the transport and of the clock:
//! [`Engine`] ticks a received sample, publishes its command and status, accounts the budget
//! and the stages, answers silence and operator resets. What it reads from outside comes
//! through a [`Host`] (the monotonic clock, the allocation counters), what it sends goes
//! through an [`Outbox`] (iceoryx2 publishers in the supervisor, UDP sockets in the latency
//! benchmark's baseline, a recorder in tests and the closed loop).

use tipguard_policies::Decision;
use tipguard_wire::{Cause, Level};
use tipguard_wire::{
    CommandKind, ImuSample, Interlock, LatchStoreState, ResetKind, ResetRequest, ResetResult,
    STAGES, SafetyCommand, SupervisorStatus, WIRE_VERSION,
};

use crate::reset::{ResetGate, ResetRefusal};
use crate::tick::{Silence, Stage, StageClock, Tick};

/// What the engine reads from its host.
pub trait Host {
    /// The host's monotonic clock (ns; CLOCK_MONOTONIC in the supervisor, so the stamps it
    /// publishes compare with every other process's on the host). Never goes back.
    ///
    /// # Real-time
    /// Must not allocate, lock or block.
    fn now_ns(&mut self) -> u64;

    /// Heap allocations on the loop's thread so far (0 where nothing counts them).
    ///
    /// # Real-time
    /// Must not allocate, lock or block.
    fn heap_allocations(&self) -> u64 {
        0
    }

    /// Allocations on the loop's thread served from a fixed pool so far.
    ///
    /// # Real-time
    /// Must not allocate, lock or block.
    fn pool_allocations(&self) -> u64 {
        0
    }
}

/// One thing worth a log line, from the loop. Built from what was sent, so a log line and the
/// command it reports can never disagree.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum LogEvent {
    /// The first sample arrived.
    FirstSample {
        /// Its sequence number.
        seq: u64,
    },
    /// The commanded level changed.
    Level {
        /// Sample that caused it (the last one seen).
        sample_seq: u64,
        /// Previous level.
        from: Level,
        /// New level.
        to: Level,
        /// Cause bits of the new level.
        cause: Cause,
    },
    /// The stop-effectiveness alarm: a stop the rover did not follow (the IMU still shows
    /// motion once the stop has held its stopping time and margin). Logged once, when the
    /// command first names `STOP_INEFFECTIVE`, whatever the level did.
    StopIneffective {
        /// The sample that showed it.
        sample_seq: u64,
        /// Every cause of the stop.
        cause: Cause,
    },
    /// A tick went over its compute budget.
    Overrun {
        /// The tick's sample.
        sample_seq: u64,
        /// Its compute time (ns).
        tick_ns: u64,
        /// Consecutive overruns so far.
        consecutive: u32,
    },
    /// No sample for the stale deadline: what was commanded about it.
    Stale {
        /// Time since the last sample (ns).
        since_ns: u64,
        /// The level commanded (EmergencyStop unless a bug says otherwise, and then the log
        /// says so too).
        level: Level,
    },
    /// Samples taken from the queue older than the stale deadline (a backlog after a stall)
    /// are being dropped unjudged: logged at the first of each run of drops.
    StaleSamples {
        /// The first sample of this run of drops.
        first_seq: u64,
        /// Samples dropped as stale since start, this one included.
        total: u64,
    },
    /// A sample came from another publisher than the pinned IMU driver: rejected, and the
    /// rover stops.
    ForeignSample {
        /// Its sequence number.
        seq: u64,
    },
    /// An operator reset was handled.
    Reset {
        /// The request's id.
        request_id: u64,
        /// The stop it acknowledged.
        stop_id: u64,
        /// `Ok(level after the release)` or why it was refused.
        outcome: Result<Level, ResetRefusal>,
    },
}

/// Where the loop's commands, statuses and log events go: iceoryx2 publishers and a log queue
/// in the supervisor process, UDP sockets in the latency benchmark's baseline, a recorder in
/// tests. Only the transport differs; the loop ([`Engine`]) is one.
pub trait Outbox {
    /// Sends one command; a failure is the outbox's to count or log.
    ///
    /// # Real-time
    /// Must not allocate (beyond a pool-served loan), lock or block.
    fn send_command(&mut self, command: &SafetyCommand);
    /// Sends one status; a failure is the outbox's to count or log.
    ///
    /// # Real-time
    /// Must not allocate (beyond a pool-served loan), lock or block.
    fn send_status(&mut self, status: &SupervisorStatus);
    /// Queues one log event (formatting happens elsewhere, off the loop's thread).
    ///
    /// # Real-time
    /// Must not allocate, lock or block.
    fn log(&mut self, event: LogEvent);
    /// Log events dropped so far because the log queue was full (for the summary).
    fn log_dropped(&self) -> u64 {
        0
    }
    /// Hands the latch's new state to the durable latch store, to be written off the loop's
    /// thread after the command that made it (already sent); false when it could not be
    /// queued (the engine offers it again with the next command). An outbox without a store
    /// (evaluation, the closed loop, tests: each run starts afresh) says so in its doc.
    ///
    /// # Real-time
    /// Must not allocate, lock or block.
    fn persist_latch(&mut self, latch: &LatchRecord) -> bool;
    /// Whether the durable latch store has failed a write (the rover is then stopped,
    /// `LATCH_STORE`, until a write succeeds and an operator resets the stop).
    ///
    /// # Real-time
    /// Must not allocate, lock or block.
    fn latch_store_failed(&self) -> bool;
}

/// The latch as the durable store keeps it: written whenever the stop number or the latch
/// changes, read at the next start ([`Tick::restore`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LatchRecord {
    /// The stop number ([`Tick::stop_id`]): stop numbers go on across runs.
    pub stop_id: u64,
    /// Whether that stop is latched now.
    pub latched: bool,
    /// Its cause (the command's), while latched.
    pub cause: Cause,
    /// The run that wrote it.
    pub run_id: u64,
    /// When (ns, the host's monotonic clock; the store adds the boot id it belongs to).
    pub stamp_ns: u64,
}

/// What a run did, printed when it ends.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Summary {
    /// Sample ticks.
    pub ticks: u64,
    /// Commands published.
    pub commands: u64,
    /// Heap allocations on the tick thread during the loop.
    pub heap_allocs: u64,
    /// Tick-thread allocations served by the fixed pool during the loop.
    pub pool_allocs: u64,
    /// Ticks over budget.
    pub overruns: u64,
    /// Largest tick compute time (ns).
    pub tick_max_ns: u64,
    /// Log events dropped (queue full).
    pub log_dropped: u64,
    /// Samples dropped unjudged as older than the stale deadline when taken from the queue.
    pub samples_stale: u64,
    /// Samples never judged: the stale ones and the sequence numbers missing at gaps (lost to
    /// a queue overflow, or never sent); `SupervisorStatus::samples_dropped`.
    pub samples_unjudged: u64,
    /// The level of the last command before the shutdown command.
    pub last_level: Level,
    /// Whether the store was handed the run's last latch state (stop number and latch), after
    /// the shutdown command: false when the writer's queue refused it (a writer stuck on a
    /// slow disk), so the run must not be stored as ended cleanly over an older record.
    pub latch_handed_over: bool,
}

impl std::fmt::Display for Summary {
    /// The summary line both supervisor binaries print when the run ends.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ticks, {} commands, last level {}, heap allocations on the tick thread {}, \
             pool allocations {}, overruns {}, max tick {} us, log events dropped {}, \
             samples dropped stale {}, samples never judged {}",
            self.ticks,
            self.commands,
            self.last_level.name(),
            self.heap_allocs,
            self.pool_allocs,
            self.overruns,
            self.tick_max_ns / 1000,
            self.log_dropped,
            self.samples_stale,
            self.samples_unjudged
        )
    }
}

/// Stage laps read from the host's clock.
struct Laps<'h, H: Host> {
    host: &'h mut H,
    last_ns: u64,
    ns: [u32; STAGES],
}

impl<H: Host> StageClock for Laps<'_, H> {
    /// # Real-time
    /// Does not allocate, lock or block (one clock read of the host's).
    #[inline]
    fn mark(&mut self, stage: Stage) {
        let now = self.host.now_ns();
        self.ns[stage as usize] = saturate_ns(now.saturating_sub(self.last_ns));
        self.last_ns = now;
    }
}

fn saturate_ns(ns: u64) -> u32 {
    u32::try_from(ns).unwrap_or(u32::MAX)
}

/// The supervisor loop's state and its per-wake-up steps, transport and clock aside: a
/// sample's tick, command and status with the budget and stage accounting; silence
/// (heartbeat, stale input, awaiting input); an operator reset; and the summary at the end.
/// The caller waits, receives and calls these with the host times it read.
pub struct Engine<O: Outbox, H: Host> {
    tick: Tick,
    outbox: O,
    host: H,
    gate: ResetGate,
    budget_ns: u64,
    status: SupervisorStatus,
    command_seq: u64,
    last_level: Option<Level>,
    last_sample_seq: u64,
    consecutive_overruns: u32,
    stale_logged: bool,
    /// The last sample taken was dropped as stale (the next drop is not logged again).
    dropping: bool,
    heap_base: u64,
    pool_base: u64,
    /// The latch state the store was last handed: (stop number, latched).
    persisted: (u64, bool),
    /// The drive permit every command grants (ns): the stale deadline, the silence after
    /// which the supervisor would stop the rover itself.
    permit_ns: u32,
    /// The last command named `STOP_INEFFECTIVE` (its alarm is logged once).
    alarmed: bool,
}

impl<O: Outbox, H: Host> Engine<O, H> {
    /// The loop's state at start: `status` carries the fields fixed for the run (thresholds,
    /// budget, wake mode, policy hash; its run id is the gate's); `gate` checks reset
    /// requests.
    pub fn new(
        tick: Tick,
        outbox: O,
        host: H,
        gate: ResetGate,
        budget_ns: u64,
        status: SupervisorStatus,
    ) -> Engine<O, H> {
        let status = SupervisorStatus {
            run_id: gate.run_id(),
            version: WIRE_VERSION,
            ..status
        };
        let persisted = (tick.stop_id(), tick.is_latched());
        let permit_ns = u32::try_from(tick.stale_after_ns()).unwrap_or(u32::MAX);
        Engine {
            tick,
            outbox,
            host,
            gate,
            budget_ns,
            status,
            command_seq: 0,
            last_level: None,
            last_sample_seq: 0,
            consecutive_overruns: 0,
            stale_logged: false,
            dropping: false,
            heap_base: 0,
            pool_base: 0,
            persisted,
            permit_ns,
            alarmed: false,
        }
    }

    /// Takes the host's allocation counts as the base: from here on the status and the
    /// summary count the loop's allocations (call it once init is done).
    pub fn start_counting(&mut self) {
        self.heap_base = self.host.heap_allocations();
        self.pool_base = self.host.pool_allocations();
    }

    /// Whether the restart interlock holds.
    pub fn is_interlocked(&self) -> bool {
        self.tick.is_interlocked()
    }

    /// Sample ticks so far.
    pub fn ticks(&self) -> u64 {
        self.status.ticks
    }

    /// The outbox (for the caller's own receive and wait failures).
    pub fn outbox(&mut self) -> &mut O {
        &mut self.outbox
    }

    /// Sends the final EmergencyStop ([`CommandKind::Shutdown`]: silence would stop the
    /// controllers within their deadline; this says it at once) and returns the run's summary
    /// and the outbox.
    pub fn finish(mut self) -> (Summary, O) {
        let mut summary = Summary {
            ticks: self.status.ticks,
            commands: self.command_seq,
            heap_allocs: self.host.heap_allocations() - self.heap_base,
            pool_allocs: self.host.pool_allocations() - self.pool_base,
            overruns: self.status.overruns_total,
            tick_max_ns: u64::from(self.status.tick_max_ns),
            log_dropped: self.outbox.log_dropped(),
            samples_stale: self.tick.samples_stale(),
            samples_unjudged: self.tick.samples_unjudged(),
            last_level: self.last_level.unwrap_or(Level::EmergencyStop),
            latch_handed_over: false,
        };
        let stop = SafetyCommand::stop(
            0,
            0,
            self.last_sample_seq,
            CommandKind::Shutdown,
            Cause::NONE,
        );
        // The last offer of a pending latch change to the store.
        self.publish_command(stop);
        summary.latch_handed_over = self.persisted == (self.tick.stop_id(), self.tick.is_latched());
        (summary, self.outbox)
    }

    /// One sample, received at `received_ns` (host clock, the tick's time input) on a
    /// wake-up whose receive began at `start_ns`: decide, publish the command, then forecast
    /// ahead ([`Tick::forecast_ahead`]), publish the status, account the budget (the forecast
    /// included).
    ///
    /// Returns whether it published: a sample older than the stale deadline when received (a
    /// backlog after a stall) is dropped unjudged, counted in the status's `samples_dropped`
    /// and logged at the first of a run of drops, and nothing is published for it.
    ///
    /// # Real-time
    /// Does not allocate (counted), lock or block; publishes two samples.
    pub fn on_sample(&mut self, sample: &ImuSample, start_ns: u64, received_ns: u64) -> bool {
        self.sample_tick(sample, start_ns, received_ns, false)
    }

    /// [`Engine::on_sample`] for a sample from a publisher other than the IMU driver pinned at
    /// the first sample: [`Tick::on_foreign_sample`] (rejected, EmergencyStop), logged.
    ///
    /// # Real-time
    /// As [`Engine::on_sample`].
    pub fn on_foreign_sample(&mut self, sample: &ImuSample, start_ns: u64, received_ns: u64) {
        self.sample_tick(sample, start_ns, received_ns, true);
    }

    /// The sample tick of [`Engine::on_sample`] and [`Engine::on_foreign_sample`].
    ///
    /// # Real-time
    /// As [`Engine::on_sample`].
    fn sample_tick(
        &mut self,
        sample: &ImuSample,
        start_ns: u64,
        received_ns: u64,
        foreign: bool,
    ) -> bool {
        self.check_store();
        let mut ns = [0; STAGES];
        ns[Stage::Receive as usize] = saturate_ns(received_ns.saturating_sub(start_ns));
        if self.tick.last_tick_ns().is_none() {
            self.outbox.log(LogEvent::FirstSample { seq: sample.seq });
        }
        let mut laps = Laps {
            host: &mut self.host,
            last_ns: received_ns,
            ns,
        };
        let out = if foreign {
            self.outbox.log(LogEvent::ForeignSample { seq: sample.seq });
            self.tick
                .on_foreign_sample(sample, received_ns, self.consecutive_overruns)
        } else {
            self.tick
                .on_sample(sample, received_ns, self.consecutive_overruns, &mut laps)
        };
        let (mut ns, policy_end_ns) = (laps.ns, laps.last_ns);
        if out.verdict.stale {
            self.status.samples_dropped = self.tick.samples_unjudged();
            if !self.dropping {
                self.dropping = true;
                self.outbox.log(LogEvent::StaleSamples {
                    first_seq: sample.seq,
                    total: self.tick.samples_stale(),
                });
            }
            return false;
        }
        self.dropping = false;
        self.last_sample_seq = sample.seq;
        self.stale_logged = false;
        self.publish_decision(CommandKind::Sample, &out.decision);
        let published_ns = self.host.now_ns();
        ns[Stage::Publish as usize] = saturate_ns(published_ns.saturating_sub(policy_end_ns));
        // The command is out: now the forecast for the next samples, inside the same budget.
        let mut laps = Laps {
            host: &mut self.host,
            last_ns: published_ns,
            ns,
        };
        self.tick.forecast_ahead(&mut laps);
        let (ns, end_ns) = (laps.ns, laps.last_ns);

        let tick_ns = end_ns.saturating_sub(start_ns);
        if tick_ns > self.budget_ns {
            self.consecutive_overruns = self.consecutive_overruns.saturating_add(1);
            self.status.overruns_total += 1;
            self.outbox.log(LogEvent::Overrun {
                sample_seq: sample.seq,
                tick_ns,
                consecutive: self.consecutive_overruns,
            });
        } else {
            self.consecutive_overruns = 0;
        }

        let s = &mut self.status;
        s.ticks += 1;
        if !out.verdict.accepted {
            s.samples_rejected += 1;
        }
        if let Some(r) = &out.residual {
            s.residual_seq = r.completed_seq;
            s.mse = r.mse;
            s.mae = r.mae;
        }
        if let Some(t) = &out.tilt {
            s.roll_rad = t.roll_rad;
            s.pitch_rad = t.pitch_rad;
            s.tilt_margin_rad = t.margin_rad;
        }
        s.tick_ns = saturate_ns(tick_ns);
        s.tick_max_ns = s.tick_max_ns.max(s.tick_ns);
        s.stage_ns = ns;
        for (max, ns) in s.stage_max_ns.iter_mut().zip(ns) {
            *max = (*max).max(ns);
        }
        s.faults = out.verdict.faults.bits();
        s.samples_until_judged = out.decision.samples_until_judged;
        s.samples_dropped = self.tick.samples_unjudged();
        // Stamped at the end of the tick just read: no second clock read on the tick path.
        self.publish_status(&out.decision, end_ns);
        true
    }

    /// No sample on this wake-up at `now_ns` (host clock): heartbeat, stale check or awaiting
    /// input.
    ///
    /// # Real-time
    /// Does not allocate (counted), lock or block.
    pub fn on_silence(&mut self, now_ns: u64) {
        self.check_store();
        match self.tick.on_silence(now_ns) {
            Silence::AwaitingInput => {
                let command =
                    SafetyCommand::stop(0, 0, 0, CommandKind::AwaitingInput, Cause::STALE_INPUT);
                self.publish_command(command);
                self.status.level = Level::EmergencyStop.as_u8();
                self.status.active = Cause::STALE_INPUT.bits();
                self.publish_status_raw(now_ns);
            }
            Silence::Repeat(decision) => {
                self.publish_decision(CommandKind::Heartbeat, &decision);
                self.publish_status(&decision, now_ns);
            }
            Silence::Deadline(decision) => {
                let command = self.publish_decision(CommandKind::Deadline, &decision);
                if !self.stale_logged {
                    self.stale_logged = true;
                    self.outbox.log(LogEvent::Stale {
                        since_ns: now_ns.saturating_sub(self.last_received_ns()),
                        level: command.level(),
                    });
                }
                self.publish_status(&decision, now_ns);
            }
        }
    }

    /// One operator reset request handled at `now_ns` (host clock): the gate's checks, then
    /// the tick's reset of the stop it names. Accepted: the release is commanded at once
    /// ([`CommandKind::Reset`]). Either way a status with the answer goes out at once, and a
    /// log event.
    ///
    /// # Real-time
    /// Does not allocate (beyond a pool-served loan), lock or block.
    pub fn on_reset(&mut self, request: &ResetRequest, now_ns: u64) {
        let admitted = self.gate.admit(request, now_ns);
        self.answer(request, admitted, now_ns);
    }

    /// A request whose black channel the receiver refused (issue 34: its MAC failed under
    /// the reset key): answered `unauthenticated` in the status; the reset gate, the stop and
    /// the latch are untouched, so a forged request can neither release a stop nor spend an
    /// id or a stamp the operator's next request needs.
    ///
    /// # Real-time
    /// Does not allocate (beyond a pool-served loan), lock or block.
    pub fn on_forged_reset(&mut self, request: &ResetRequest, now_ns: u64) {
        self.answer(request, Err(ResetRefusal::Unauthenticated), now_ns);
    }

    /// Judges a request the reset gate `admitted` (or refused) against the stop, and answers
    /// it: logged, the status published, a release commanded.
    ///
    /// # Real-time
    /// Does not allocate (beyond a pool-served loan), lock or block.
    fn answer(
        &mut self,
        request: &ResetRequest,
        admitted: Result<ResetKind, ResetRefusal>,
        now_ns: u64,
    ) {
        self.check_store();
        let outcome = admitted.and_then(|kind| self.tick.request(kind, request.stop_id, now_ns));
        self.outbox.log(LogEvent::Reset {
            request_id: request.request_id,
            stop_id: request.stop_id,
            outcome: outcome.map(|d| d.level),
        });
        self.status.reset_request_id = request.request_id;
        match outcome {
            Ok(decision) => {
                self.status.reset_cause = 0;
                self.status.resets_accepted = self.status.resets_accepted.saturating_add(1);
                if admitted == Ok(ResetKind::Start) {
                    // The interlock is lifted; its protective stop clears on the next tick
                    // (a latched stop stays): nothing new to command yet.
                    self.status.reset_result = ResetResult::Started as u8;
                } else {
                    self.status.reset_result = ResetResult::Accepted as u8;
                    self.publish_decision(CommandKind::Reset, &decision);
                }
                self.publish_status(&decision, now_ns);
            }
            Err(refusal) => {
                self.status.reset_result = refusal.result() as u8;
                self.status.reset_cause = refusal.cause().bits();
                match self.tick.last_decision() {
                    Some(decision) => self.publish_status(&decision, now_ns),
                    None => self.publish_status_raw(now_ns),
                }
            }
        }
    }

    /// Publishes the command for `decision` and logs a level change from the command sent.
    ///
    /// # Real-time
    /// Does not allocate (beyond a pool-served loan), lock or block.
    fn publish_decision(&mut self, kind: CommandKind, decision: &Decision) -> SafetyCommand {
        self.publish_command(command_for(kind, decision))
    }

    /// Fills the fields every command carries (sequence, stamp, run, the last sample and its
    /// receive time, the drive permit, version), sends it, and logs a change of the level
    /// sent.
    ///
    /// # Real-time
    /// Does not allocate (beyond a pool-served loan), lock or block.
    fn publish_command(&mut self, command: SafetyCommand) -> SafetyCommand {
        let command = SafetyCommand {
            seq: self.command_seq,
            stamp_ns: self.host.now_ns(),
            run_id: self.gate.run_id(),
            sample_seq: self.last_sample_seq,
            received_ns: self.last_received_ns(),
            permit_ns: self.permit_ns,
            version: WIRE_VERSION,
            ..command
        };
        let level = command.level();
        // The start-up stop is the state before the first command: no change to log.
        let first_stop = self.last_level.is_none() && level == Level::EmergencyStop;
        if first_stop {
            self.last_level = Some(level);
        }
        if self.last_level != Some(level) {
            self.outbox.log(LogEvent::Level {
                sample_seq: self.last_sample_seq,
                from: self.last_level.unwrap_or(Level::EmergencyStop),
                to: level,
                cause: Cause::from_bits_truncate(command.cause),
            });
            self.last_level = Some(level);
        }
        let alarm = Cause::from_bits_truncate(command.cause).contains(Cause::STOP_INEFFECTIVE);
        if alarm && !self.alarmed {
            self.outbox.log(LogEvent::StopIneffective {
                sample_seq: self.last_sample_seq,
                cause: Cause::from_bits_truncate(command.cause),
            });
        }
        self.alarmed = alarm;
        self.outbox.send_command(&command);
        self.command_seq += 1;
        // The stop is out first; then the store is told (it writes off this thread).
        let latch = (self.tick.stop_id(), self.tick.is_latched());
        if latch != self.persisted {
            let record = LatchRecord {
                stop_id: latch.0,
                latched: latch.1,
                cause: if latch.1 {
                    Cause::from_bits_truncate(command.cause)
                } else {
                    Cause::NONE
                },
                run_id: command.run_id,
                stamp_ns: command.stamp_ns,
            };
            if self.outbox.persist_latch(&record) {
                self.persisted = latch;
            }
        }
        command
    }

    /// Tells the tick whether the latch store is failing, before a decision.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    fn check_store(&mut self) {
        self.tick.set_store_fault(self.outbox.latch_store_failed());
    }

    /// The host time the last sample was received (the tick's clock; 0 before the first).
    fn last_received_ns(&self) -> u64 {
        self.tick.last_tick_ns().unwrap_or(0)
    }

    /// Publishes the status of `decision`, stamped `stamp_ns` (host clock).
    ///
    /// # Real-time
    /// Does not allocate (beyond a pool-served loan), lock or block.
    fn publish_status(&mut self, decision: &Decision, stamp_ns: u64) {
        self.status.level = decision.level.as_u8();
        self.status.active = decision.active.bits();
        self.publish_status_raw(stamp_ns);
    }

    /// Publishes the status as it stands, stamped `stamp_ns` (host clock).
    ///
    /// # Real-time
    /// Does not allocate (beyond a pool-served loan), lock or block.
    fn publish_status_raw(&mut self, stamp_ns: u64) {
        self.status.stamp_ns = stamp_ns;
        self.status.sample_seq = self.last_sample_seq;
        self.status.received_ns = self.last_received_ns();
        self.status.stop_id = self.tick.stop_id();
        self.status.interlock = if self.tick.is_interlocked() {
            Interlock::AwaitingStart
        } else {
            Interlock::None
        } as u8;
        self.status.latch_store = if self.outbox.latch_store_failed() {
            LatchStoreState::Failed
        } else {
            LatchStoreState::Ok
        } as u8;
        self.status.consecutive_overruns = self.consecutive_overruns;
        self.status.heap_allocs = self.host.heap_allocations() - self.heap_base;
        self.status.pool_allocs = self.host.pool_allocations() - self.pool_base;
        self.outbox.send_status(&self.status);
        self.status.seq += 1;
    }
}

/// The command for a policy decision: the algorithm's [`Decision`] mapped onto the wire (the
/// per-command fields, sequence, stamp, run and sample, are the publisher's to fill).
pub fn command_for(kind: CommandKind, decision: &Decision) -> SafetyCommand {
    SafetyCommand {
        cause_seq: decision.cause_seq,
        cause: decision.cause.bits(),
        active: decision.active.bits(),
        speed_scale: decision.speed_scale,
        level: decision.level.as_u8(),
        requested: decision.requested.as_u8(),
        kind: kind as u8,
        ..SafetyCommand::stop(0, 0, 0, kind, Cause::NONE)
    }
}
