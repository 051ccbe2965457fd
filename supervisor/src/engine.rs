//! The supervisor loop's per-wake-up steps, independent of the transport: [`Engine`] ticks
//! a received sample, publishes its command and status, accounts the budget and the stages,
//! answers silence and operator resets, through an [`Outbox`] (iceoryx2 publishers in
//! [`crate::runner`], UDP sockets in the latency benchmark's baseline).

use std::time::{Duration, Instant};

use tipguard_ipc::{
    CommandKind, ImuSample, ResetRequest, ResetResult, STAGES, SafetyCommand, SupervisorStatus,
};
use tipguard_policies::{Cause, Decision, Level};

use crate::alloc;
use crate::log::{LogEvent, LogQueue};
use crate::reset::ResetGate;
use crate::rt;
use crate::runner::Summary;
use crate::tick::{Silence, Stage, StageClock, Tick};

/// Stage laps read from the monotonic clock.
pub(crate) struct Laps {
    last: Instant,
    ns: [u32; STAGES],
}

impl Laps {
    fn start(now: Instant) -> Laps {
        Laps {
            last: now,
            ns: [0; STAGES],
        }
    }
}

impl StageClock for Laps {
    /// # Real-time
    /// Does not allocate, lock or block (a vDSO clock read).
    #[inline]
    fn mark(&mut self, stage: Stage) {
        let now = Instant::now();
        self.ns[stage as usize] = saturate_ns(now - self.last);
        self.last = now;
    }
}

fn saturate_ns(d: Duration) -> u32 {
    u32::try_from(d.as_nanos()).unwrap_or(u32::MAX)
}

/// Where the loop's commands and statuses go: iceoryx2 publishers in the supervisor
/// process, UDP sockets in the latency benchmark's baseline. Only the transport differs; the
/// loop ([`Engine`]) is one.
pub trait Outbox {
    /// Sends one command; a failure is the outbox's to count or log (on `log`).
    ///
    /// # Real-time
    /// Must not allocate (beyond a pool-served loan), lock or block.
    fn send_command(&mut self, command: &SafetyCommand, log: &mut LogQueue);
    /// Sends one status; a failure is the outbox's to count or log (on `log`).
    ///
    /// # Real-time
    /// Must not allocate (beyond a pool-served loan), lock or block.
    fn send_status(&mut self, status: &SupervisorStatus, log: &mut LogQueue);
}

/// The supervisor loop's state and its per-wake-up steps, transport aside: a sample's tick,
/// command and status with the budget and stage accounting; silence (heartbeat, stale input,
/// awaiting input); an operator reset; and the summary at the end. The caller waits, receives
/// and calls these.
pub struct Engine<O: Outbox> {
    tick: Tick,
    outbox: O,
    log: LogQueue,
    gate: ResetGate,
    epoch: Instant,
    budget_ns: u64,
    status: SupervisorStatus,
    command_seq: u64,
    last_level: Option<Level>,
    last_sample_seq: u64,
    last_sample_at: Option<Instant>,
    consecutive_overruns: u32,
    stale_logged: bool,
    heap_base: u64,
    pool_base: u64,
}

impl<O: Outbox> Engine<O> {
    /// The loop's state at start: `status` carries the fields fixed for the run (thresholds,
    /// budget, wake mode, run id); `gate` checks reset requests.
    pub fn new(
        tick: Tick,
        outbox: O,
        log: LogQueue,
        gate: ResetGate,
        budget_ns: u64,
        status: SupervisorStatus,
    ) -> Engine<O> {
        Engine {
            tick,
            outbox,
            log,
            gate,
            epoch: Instant::now(),
            budget_ns,
            status,
            command_seq: 0,
            last_level: None,
            last_sample_seq: 0,
            last_sample_at: None,
            consecutive_overruns: 0,
            stale_logged: false,
            heap_base: 0,
            pool_base: 0,
        }
    }

    /// Starts counting this thread's allocations: from here on the thread must not touch
    /// the heap (call it on the loop's thread, after init).
    pub fn start_counting(&mut self) {
        alloc::track_this_thread();
        self.heap_base = alloc::heap_allocations();
        self.pool_base = alloc::pool_allocations();
    }

    /// Sample ticks so far.
    pub fn ticks(&self) -> u64 {
        self.status.ticks
    }

    /// The off-hot-path log queue (for the caller's receive and wait failures).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn log(&mut self) -> &mut LogQueue {
        &mut self.log
    }

    /// Stops counting, sends the final EmergencyStop ([`CommandKind::Shutdown`]: silence
    /// would stop the controllers within their deadline; this says it at once) and returns
    /// the run's summary and the outbox.
    pub fn finish(mut self) -> (Summary, O) {
        alloc::untrack_this_thread();
        let summary = Summary {
            ticks: self.status.ticks,
            commands: self.command_seq,
            heap_allocs: alloc::heap_allocations() - self.heap_base,
            pool_allocs: alloc::pool_allocations() - self.pool_base,
            overruns: self.status.overruns_total,
            tick_max_ns: u64::from(self.status.tick_max_ns),
            log_dropped: self.log.dropped(),
            last_level: self.last_level.unwrap_or(Level::EmergencyStop),
        };
        let stop = SafetyCommand::stop(
            self.command_seq,
            self.clock_ns(Instant::now()),
            self.last_sample_seq,
            CommandKind::Shutdown,
            Cause::NONE,
        );
        self.outbox.send_command(&stop, &mut self.log);
        (summary, self.outbox)
    }

    fn clock_ns(&self, at: Instant) -> u64 {
        u64::try_from((at - self.epoch).as_nanos()).unwrap_or(u64::MAX)
    }

    /// One sample: tick, publish command and status, account the budget.
    ///
    /// # Real-time
    /// Does not allocate (counted), lock or block; publishes two samples.
    pub fn on_sample(&mut self, sample: &ImuSample, start: Instant, received: Instant) {
        let mut laps = Laps::start(start);
        laps.ns[Stage::Receive as usize] = saturate_ns(received - start);
        laps.last = received;
        if self.last_sample_at.is_none() {
            self.log.try_send(LogEvent::FirstSample { seq: sample.seq });
        }
        let out = self
            .tick
            .on_sample(&sample.reading(), self.consecutive_overruns, &mut laps);
        self.last_sample_seq = sample.seq;
        self.last_sample_at = Some(received);
        self.stale_logged = false;
        self.publish_decision(CommandKind::Sample, &out.decision);
        laps.mark(Stage::Publish);

        let tick_ns = (laps.last - start).as_nanos() as u64;
        if tick_ns > self.budget_ns {
            self.consecutive_overruns = self.consecutive_overruns.saturating_add(1);
            self.status.overruns_total += 1;
            self.log.try_send(LogEvent::Overrun {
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
        s.tick_ns = u32::try_from(tick_ns).unwrap_or(u32::MAX);
        s.tick_max_ns = s.tick_max_ns.max(s.tick_ns);
        s.stage_ns = laps.ns;
        for (max, ns) in s.stage_max_ns.iter_mut().zip(laps.ns) {
            *max = (*max).max(ns);
        }
        s.faults = out.verdict.faults.bits();
        s.samples_until_judged = out.decision.samples_until_judged;
        self.publish_status(&out.decision, received);
    }

    /// No sample on this wake-up: heartbeat, stale check or awaiting input.
    ///
    /// # Real-time
    /// Does not allocate (counted), lock or block.
    pub fn on_silence(&mut self, now: Instant) {
        let since_ns = self.since_last_sample_ns(now);
        match self.tick.on_silence(since_ns) {
            Silence::AwaitingInput => {
                let command = SafetyCommand::stop(
                    self.command_seq,
                    self.clock_ns(Instant::now()),
                    0,
                    CommandKind::AwaitingInput,
                    Cause::STALE_INPUT,
                );
                self.publish_command(&command);
                self.status.level = Level::EmergencyStop.as_u8();
                self.status.active = Cause::STALE_INPUT.bits();
                self.publish_status_raw(now);
            }
            Silence::Repeat(decision) => {
                self.publish_decision(CommandKind::Heartbeat, &decision);
                self.publish_status(&decision, now);
            }
            Silence::Deadline(decision) => {
                if !self.stale_logged {
                    self.stale_logged = true;
                    self.log.try_send(LogEvent::Stale { since_ns });
                }
                self.publish_decision(CommandKind::Deadline, &decision);
                self.publish_status(&decision, now);
            }
        }
    }

    /// Since the last sample was received, by the monotonic clock (0 before the first).
    fn since_last_sample_ns(&self, now: Instant) -> u64 {
        self.last_sample_at.map_or(0, |at| {
            u64::try_from(now.saturating_duration_since(at).as_nanos()).unwrap_or(u64::MAX)
        })
    }

    /// One operator reset request: the gate's checks, then the tick's reset of the stop it
    /// names. Accepted: the release is commanded at once ([`CommandKind::Reset`]). Either way
    /// a status with the answer goes out at once, and a log event.
    ///
    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    pub fn on_reset(&mut self, request: &ResetRequest, now: Instant) {
        let since_ns = self.since_last_sample_ns(now);
        let outcome = self
            .gate
            .admit(request, rt::monotonic_ns())
            .and_then(|()| self.tick.reset(request.stop_id, since_ns));
        self.log.try_send(LogEvent::Reset {
            request_id: request.request_id,
            stop_id: request.stop_id,
            outcome: outcome.map(|d| d.level),
        });
        self.status.reset_request_id = request.request_id;
        match outcome {
            Ok(decision) => {
                self.status.reset_result = ResetResult::Accepted as u8;
                self.status.reset_cause = 0;
                self.status.resets_accepted = self.status.resets_accepted.saturating_add(1);
                self.publish_decision(CommandKind::Reset, &decision);
                self.publish_status(&decision, now);
            }
            Err(refusal) => {
                self.status.reset_result = refusal.result() as u8;
                self.status.reset_cause = refusal.cause().bits();
                match self.tick.last_decision() {
                    Some(decision) => self.publish_status(&decision, now),
                    None => self.publish_status_raw(now),
                }
            }
        }
    }

    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn publish_decision(&mut self, kind: CommandKind, decision: &Decision) {
        if self.last_level != Some(decision.level) {
            self.log.try_send(LogEvent::Level {
                sample_seq: self.last_sample_seq,
                from: self.last_level.unwrap_or(Level::EmergencyStop),
                to: decision.level,
                cause: decision.cause,
            });
            self.last_level = Some(decision.level);
        }
        let command = SafetyCommand::from_decision(
            self.command_seq,
            self.clock_ns(Instant::now()),
            self.last_sample_seq,
            kind,
            decision,
        );
        self.publish_command(&command);
    }

    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn publish_command(&mut self, command: &SafetyCommand) {
        self.outbox.send_command(command, &mut self.log);
        self.command_seq += 1;
    }

    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn publish_status(&mut self, decision: &Decision, now: Instant) {
        self.status.level = decision.level.as_u8();
        self.status.active = decision.active.bits();
        self.publish_status_raw(now);
    }

    /// # Real-time
    /// Does not allocate (beyond iceoryx2's per-loan box, pool-served), lock or block.
    fn publish_status_raw(&mut self, now: Instant) {
        self.status.stamp_ns = self.clock_ns(now);
        self.status.sample_seq = self.last_sample_seq;
        self.status.stop_id = self.tick.stop_id();
        self.status.consecutive_overruns = self.consecutive_overruns;
        self.status.heap_allocs = alloc::heap_allocations() - self.heap_base;
        self.status.pool_allocs = alloc::pool_allocations() - self.pool_base;
        self.outbox.send_status(&self.status, &mut self.log);
        self.status.seq += 1;
    }
}
