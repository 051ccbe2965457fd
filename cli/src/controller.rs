//! `tipguard controller`: an example motion controller. It subscribes to the supervisor's
//! safety commands and drives through the drive gate ([`Gate`], the `no_std` crate
//! `tipguard-gate` a motor microcontroller runs too): it follows one supervisor only (one run,
//! one publisher origin, a rising sequence; anything else is a latched stop), drives at the
//! command's [`SafetyCommand::speed_limit`] (never faster than its level allows) and only
//! while the last command's drive permit holds (at most its deadline from the command's stamp
//! and receipt on the shared CLOCK_MONOTONIC): a dead, stalled or silent supervisor, lost or
//! delayed commands all end in a stop. It prints each transition.
//!
//! The logic is [`Drive`], pure and with time passed in; `run` is the thin loop around it.

use std::net::{Ipv4Addr, UdpSocket};
use std::time::{Duration, Instant};

use tipguard_gate::{Gate, GateConfig, Refusal as CommandRefusal};
use tipguard_ipc::{
    Endpoint, NodeError, ServiceNames, SubscriberError, Waiter, WaiterError, Wake, WakeMode,
    monotonic_ns, new_waitset,
};
use tipguard_wire::auth::{COMMAND_KEY_FILE, KeyError, MacKey, MacRefusal, source, verify};
use tipguard_wire::{Cause, Level};
use tipguard_wire::{CommandKind, SLOW_DOWN_CEILING, SafetyCommand};

use crate::motor_bus::{MotorCommand, OWN_STOP};

/// Arguments of `tipguard controller`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Service prefix: PREFIX/command (the supervisor's `--prefix`).
    #[arg(long, default_value = "tipguard")]
    prefix: String,
    /// Stop by itself after this long without a command (ms), 1 to 2000 (`MAX_DEADLINE_MS`).
    /// 50 ms suits a rover (five supervisor heartbeats); this 2-core VM stalls for up to
    /// 120 ms, so tests use 1000.
    #[arg(long, default_value_t = 200, value_parser = deadline_ms)]
    deadline_ms: u64,
    /// Drive speed at scale 1.0 (m/s).
    #[arg(long, default_value_t = 0.5, value_parser = crate::flags::speed_mps)]
    speed_mps: f64,
    /// Drive update period (ms): the longest wait for a command, at most the deadline (a
    /// wait also ends when the deadline falls due).
    #[arg(long, default_value_t = 10, value_parser = crate::flags::interval_ms)]
    period_ms: u64,
    /// Exit after this many seconds (default: run until killed).
    #[arg(long, value_parser = crate::flags::seconds)]
    max_seconds: Option<f64>,
    /// Wake-up mode: waitset, listener or busy-poll.
    #[arg(long, default_value = "waitset")]
    wake: String,
    /// Also drive a simulated motor bus: a datagram to 127.0.0.1:PORT per command handled and
    /// per stop of its own (`tipguard simulate --closed-loop --hil` is the rover there).
    #[arg(long, value_name = "PORT")]
    motor_bus: Option<u16>,
    /// The black channel (issue 34): a directory with command.key (the supervisor's `--keys`
    /// has the same key). A command whose MAC fails is never heard: the drive stops when its
    /// permit runs out. Without it every command is taken unsigned.
    #[arg(long, value_name = "DIR")]
    keys: Option<std::path::PathBuf>,
}

/// Commands taken from the queue per wake-up at most: the command service's subscriber
/// buffer (`COMMAND_SETTINGS` in ipc/src/services.rs).
const COMMANDS_PER_WAKE: usize = 256;

/// The longest deadline a controller accepts (ms): a drive permit of more than 2 s is not a
/// deadline (at 0.5 m/s the rover drives a metre unsupervised). The C header and the Python
/// controller (`wire/python/controller.py`, `MAX_DEADLINE_MS`) state the same cap.
pub const MAX_DEADLINE_MS: u64 = 2000;

fn deadline_ms(text: &str) -> Result<u64, String> {
    crate::flags::interval_ms(text).and_then(|ms| {
        if ms <= MAX_DEADLINE_MS {
            Ok(ms)
        } else {
            Err(format!(
                "{ms} is out of range: allowed 1 to {MAX_DEADLINE_MS} (a drive permit longer than \
                 {MAX_DEADLINE_MS} ms is not a deadline)"
            ))
        }
    })
}

impl Args {
    /// The flags that clap cannot check one by one: a wake period above the deadline would
    /// let the controller sleep past it.
    ///
    /// # Errors
    /// A message naming both flags.
    pub fn check(&self) -> Result<(), String> {
        if self.period_ms > self.deadline_ms {
            return Err(format!(
                "--period-ms {} is above --deadline-ms {}: the controller would sleep past its \
                 deadline; give a period at most the deadline",
                self.period_ms, self.deadline_ms
            ));
        }
        Ok(())
    }
}

/// Why `tipguard controller` failed.
#[derive(Debug, thiserror::Error)]
pub enum ControllerCommandError {
    /// The timing flags defeat the deadline (see [`Args::check`]).
    #[error("{0}")]
    Timing(String),
    /// `--wake` names no mode.
    #[error("--wake {0:?}: not one of waitset, listener, busy-poll")]
    WakeMode(String),
    /// The node could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The command subscriber could not be created.
    #[error(transparent)]
    Subscriber(#[from] SubscriberError),
    /// The wake-up could not be set up.
    #[error(transparent)]
    Waiter(#[from] WaiterError),
    /// `--keys`: the command key is missing, open to every user or not a key.
    #[error("--keys: {0}")]
    Key(#[from] KeyError),
    /// The motor bus socket could not be set up.
    #[error("cannot set up the motor bus to 127.0.0.1:{port}: {source}")]
    MotorBus {
        /// The bus's port.
        port: u16,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Why the drive is in its state.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reason {
    /// No command heard yet.
    NoCommandYet,
    /// The supervisor's command.
    Commanded {
        /// Level commanded.
        level: Level,
        /// Its cause bits.
        cause: Cause,
        /// The command's kind.
        kind: Option<CommandKind>,
    },
    /// No command within the deadline, or the last one's drive permit ended: stopped by
    /// itself.
    Silence,
    /// A command the controller cannot trust (a second source, a run without a fresh start,
    /// a sequence going back, another wire version): stopped until restarted.
    Refused(CommandRefusal),
    /// A signed command reached a controller without `--keys`: the deployment signs, this
    /// controller cannot tell the supervisor from a forger (issue 34). Stopped until restarted
    /// with the command key.
    SignedWithoutKey,
}

/// The drive's state after a transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveState {
    /// Speed scale applied (0.0 stopped).
    pub scale: f32,
    /// Why.
    pub reason: Reason,
}

/// The controller's logic: the applied speed scale from the commands and their timing.
/// Starts stopped; obeys every command through the [`Gate`]; stops when none came within the
/// deadline or the last one's permit ended.
#[derive(Debug, Clone)]
pub struct Drive {
    last_heard_ns: Option<u64>,
    state: DriveState,
    gate: Gate,
    /// The command key (issue 34): `None` takes every command unsigned.
    key: Option<MacKey>,
    /// Commands whose black channel failed, and the last reason.
    unauthenticated: u64,
    last_refusal: Option<MacRefusal>,
}

impl Drive {
    /// A stopped drive behind a gate with `config` (its deadline, SlowDown ceiling and clock).
    pub fn new(config: GateConfig) -> Drive {
        Drive {
            last_heard_ns: None,
            state: DriveState {
                scale: 0.0,
                reason: Reason::NoCommandYet,
            },
            gate: Gate::new(config),
            key: None,
            unauthenticated: 0,
            last_refusal: None,
        }
    }

    /// A stopped drive that hears only commands signed under `key` by the supervisor.
    pub fn with_key(config: GateConfig, key: MacKey) -> Drive {
        Drive {
            key: Some(key),
            ..Drive::new(config)
        }
    }

    /// Commands refused by the black channel so far, and why the last one was.
    pub fn unauthenticated(&self) -> (u64, Option<MacRefusal>) {
        (self.unauthenticated, self.last_refusal)
    }

    /// The current state.
    pub fn state(&self) -> DriveState {
        self.state
    }

    /// How long to wait for a command at `now_ns` (ns): `period_ns`, or less when the drive
    /// permit ends sooner (then the wake-up finds it ended). A controller that waits this long
    /// never drives past its permit by more than its wake-up latency.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn wait_ns(&self, now_ns: u64, period_ns: u64) -> u64 {
        match self.gate.expires_ns(now_ns) {
            Some(until_ns) if self.state.scale > 0.0 => {
                period_ns.min(until_ns.saturating_sub(now_ns)).max(1)
            }
            _ => period_ns,
        }
    }

    /// How long no command has been heard at `now_ns` (ns); `None` before the first.
    pub fn silent_for_ns(&self, now_ns: u64) -> Option<u64> {
        self.last_heard_ns.map(|heard| now_ns.saturating_sub(heard))
    }

    /// A command from publisher `origin` heard at `now_ns`; the new state if it changed. The
    /// speed is what the gate grants: the command's [`SafetyCommand::speed_limit`] (an
    /// unknown level or kind, NaN, a scale above the level's ceiling: capped or a stop) while
    /// its permit holds; a command the gate refuses stops the drive for good.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn on_command(
        &mut self,
        now_ns: u64,
        command: &SafetyCommand,
        origin: u128,
    ) -> Option<DriveState> {
        if self.state.reason == Reason::SignedWithoutKey {
            return None;
        }
        // The black channel first, on the copy: a command that fails it is never heard (no
        // permit, no sign of life), so the drive stops when the last permit runs out.
        match &self.key {
            Some(key) => {
                if let Err(refusal) = verify(command, key, source::SUPERVISOR) {
                    self.unauthenticated += 1;
                    self.last_refusal = Some(refusal);
                    return None;
                }
            }
            // Fail safe: a keyless controller in a signing deployment (started without
            // --keys by mistake) would follow any forger; it stops instead.
            None if command.key_epoch != 0 => {
                return self.transition(DriveState {
                    scale: 0.0,
                    reason: Reason::SignedWithoutKey,
                });
            }
            None => {}
        }
        let granted = match self.gate.admit(&command.gate_view(), origin, now_ns) {
            Ok(granted) => granted,
            Err(refusal) => {
                if self.state.reason == Reason::Refused(refusal) {
                    return None;
                }
                return self.transition(DriveState {
                    scale: 0.0,
                    reason: Reason::Refused(refusal),
                });
            }
        };
        self.last_heard_ns = Some(now_ns);
        let spent =
            granted == 0.0 && command.speed_limit(self.gate.config().slow_down_ceiling()) > 0.0;
        let reason = if spent {
            // A go whose permit was spent before it arrived (a delayed queue): no licence.
            Reason::Silence
        } else {
            Reason::Commanded {
                level: command.level(),
                cause: Cause::from_bits(command.cause).unwrap_or(Cause::ALL),
                kind: command.kind(),
            }
        };
        self.transition(DriveState {
            scale: granted,
            reason,
        })
    }

    /// Time passes without a command; the new state if the drive stopped by itself: no
    /// command within the deadline, or the last one's permit ended.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn on_tick(&mut self, now_ns: u64) -> Option<DriveState> {
        let deadline_ns = self.gate.config().deadline_ns();
        let silent = self
            .last_heard_ns
            .is_some_and(|heard| now_ns.saturating_sub(heard) >= deadline_ns);
        let expired = self.state.scale > 0.0 && self.gate.speed(now_ns) == 0.0;
        let refused = matches!(
            self.state.reason,
            Reason::Refused(_) | Reason::SignedWithoutKey
        );
        if (silent || expired) && !refused && self.state.reason != Reason::Silence {
            return self.transition(DriveState {
                scale: 0.0,
                reason: Reason::Silence,
            });
        }
        None
    }

    fn transition(&mut self, next: DriveState) -> Option<DriveState> {
        let changed = match (self.state.reason, next.reason) {
            (Reason::Commanded { level: a, .. }, Reason::Commanded { level: b, .. }) => {
                a != b || self.state.scale != next.scale
            }
            _ => true,
        };
        self.state = next;
        changed.then_some(next)
    }
}

fn describe(state: &DriveState) -> String {
    match state.reason {
        Reason::NoCommandYet => "no command yet".to_owned(),
        Reason::Silence => {
            "no command within the deadline (or its drive permit ended): stopped by itself"
                .to_owned()
        }
        Reason::Refused(refusal) => {
            format!("REFUSED, stopped until restarted: {refusal}")
        }
        Reason::SignedWithoutKey => "REFUSED, stopped until restarted: a signed command, and \
             this controller has no --keys to verify it (the deployment signs; give it the \
             command key)"
            .to_owned(),
        Reason::Commanded { level, cause, kind } => {
            let kind = kind.map_or("unknown", |k| match k {
                CommandKind::Sample => "sample",
                CommandKind::Heartbeat => "heartbeat",
                CommandKind::Deadline => "stale input",
                CommandKind::AwaitingInput => "awaiting input",
                CommandKind::Shutdown => "supervisor shutdown",
                CommandKind::Reset => "operator reset",
            });
            format!("{} ({kind}) cause {cause}", level.name())
        }
    }
}

/// Runs `tipguard controller`.
pub fn run(args: Args) -> Result<(), ControllerCommandError> {
    args.check().map_err(ControllerCommandError::Timing)?;
    let wake = WakeMode::parse(&args.wake).ok_or(ControllerCommandError::WakeMode(args.wake))?;
    let endpoint = Endpoint::new(
        "tipguard-controller",
        ServiceNames::with_prefix(&args.prefix),
    )?;
    let commands = endpoint.subscriber::<SafetyCommand>()?;
    let waitset = new_waitset()?;
    let waiter = Waiter::new(wake, &commands, &waitset)?;
    let period_ns = args.period_ms * 1_000_000;
    // The supervisor stamps with this host's CLOCK_MONOTONIC, the clock the gate reads: a
    // command delayed in the queue grants only what is left of its permit.
    let config = GateConfig::new(args.deadline_ms * 1_000_000, SLOW_DOWN_CEILING, true)
        .map_err(|e| ControllerCommandError::Timing(e.to_string()))?;
    let mut drive = match &args.keys {
        Some(dir) => Drive::with_key(config, MacKey::load(&dir.join(COMMAND_KEY_FILE))?),
        None => Drive::new(config),
    };
    let mut reported_refusals = 0u64;
    let start = Instant::now();
    let mut distance_m = 0.0f64;
    let mut last = start;
    let bus = args
        .motor_bus
        .map(|port| {
            let socket = UdpSocket::bind((Ipv4Addr::LOCALHOST, 0))?;
            socket.connect((Ipv4Addr::LOCALHOST, port))?;
            socket.set_nonblocking(true)?;
            Ok(socket)
        })
        .transpose()
        .map_err(|source| ControllerCommandError::MotorBus {
            port: args.motor_bus.unwrap_or_default(),
            source,
        })?;
    let bus_errors = std::cell::Cell::new(0u64);
    let tell_motors = |m: MotorCommand| {
        if let Some(bus) = &bus
            && bus.send(&m.encode()).is_err()
        {
            bus_errors.set(bus_errors.get() + 1);
        }
    };
    println!(
        "controller: listening on {}, deadline {} ms, {} m/s at scale 1.0; stopped until \
         commanded; black channel {}",
        commands.service(),
        args.deadline_ms,
        args.speed_mps,
        if args.keys.is_some() {
            "on (only commands signed under the command key are heard)"
        } else {
            "off (no --keys: unsigned commands are taken)"
        }
    );
    loop {
        let wait_ns = drive.wait_ns(monotonic_ns(), period_ns);
        let woke = waiter.wait(Duration::from_nanos(wait_ns));
        let now = Instant::now();
        let now_ns = monotonic_ns();
        let since_start_ns = (now - start).as_nanos() as u64;
        distance_m += f64::from(drive.state().scale) * args.speed_mps * (now - last).as_secs_f64();
        last = now;
        let print = |state: &DriveState, at: String| {
            println!(
                "t={:.3}s{at}: {} -> speed {:.2} m/s (scale {:.2}), {:.2} m driven",
                since_start_ns as f64 * 1e-9,
                describe(state),
                f64::from(state.scale) * args.speed_mps,
                state.scale,
                distance_m
            );
        };
        // Every queued command goes through the gate (a second source hides between two
        // commands of the first); the last one stands. At most a full queue per wake-up: a
        // flood (of forgeries, say) cannot keep the loop from its permit check below.
        for _ in 0..COMMANDS_PER_WAKE {
            let Ok(Some(sample)) = commands.receive() else {
                break;
            };
            let command = *sample;
            let origin = sample.origin().value();
            drop(sample);
            let unheard_before = drive.unauthenticated().0;
            if let Some(state) = drive.on_command(now_ns, &command, origin) {
                print(
                    &state,
                    format!(" command #{} sample #{}", command.seq, command.sample_seq),
                );
            }
            if drive.unauthenticated().0 != unheard_before {
                // Never heard: nothing of it reaches the motors.
                continue;
            }
            tell_motors(MotorCommand {
                sample_seq: command.sample_seq,
                command_seq: command.seq,
                scale: drive.state().scale,
                level: command.level,
                kind: command.kind,
            });
        }
        let (refused, why) = drive.unauthenticated();
        if refused > reported_refusals {
            // Once per wake-up at most: a flood of forgeries cannot flood the log.
            println!(
                "t={:.3}s: {} command(s) refused by the black channel, not heard ({} in all): {}",
                since_start_ns as f64 * 1e-9,
                refused - reported_refusals,
                refused,
                why.map_or(String::new(), |why| why.to_string())
            );
            reported_refusals = refused;
        }
        if let Some(state) = drive.on_tick(now_ns) {
            let silent_ms = drive.silent_for_ns(now_ns).unwrap_or(0) / 1_000_000;
            print(&state, format!(" (last command {silent_ms} ms ago)"));
            tell_motors(MotorCommand {
                sample_seq: 0,
                command_seq: 0,
                scale: 0.0,
                level: Level::EmergencyStop.as_u8(),
                kind: OWN_STOP,
            });
        }
        if matches!(woke, Ok(Wake::Interrupted))
            || args
                .max_seconds
                .is_some_and(|s| (now - start).as_secs_f64() >= s)
        {
            if bus_errors.get() > 0 {
                println!(
                    "controller: {} motor bus datagrams could not be sent",
                    bus_errors.get()
                );
            }
            println!(
                "controller: exit after {:.2} m; {} command(s) refused by the black channel",
                distance_m,
                drive.unauthenticated().0
            );
            return Ok(());
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    const ORIGIN: u128 = 7;

    /// Commands of one supervisor run, numbered as they are made.
    fn command(level: Level, scale: f32) -> SafetyCommand {
        use std::sync::atomic::{AtomicU64, Ordering};
        static SEQ: AtomicU64 = AtomicU64::new(1);
        let seq = SEQ.fetch_add(1, Ordering::Relaxed);
        let mut c = SafetyCommand::stop(seq, 0, 0, CommandKind::Sample, Cause::NONE);
        c.run_id = 0xBEEF;
        c.level = level.as_u8();
        c.speed_scale = scale;
        // Long enough that the controller's deadline is what ends it.
        c.permit_ns = u32::MAX;
        c
    }

    /// A drive whose gate keeps its own clock only (the commands here are stamped 0).
    fn drive(deadline_ms: u64) -> Drive {
        Drive::new(GateConfig::new(deadline_ms * MS, SLOW_DOWN_CEILING, false).unwrap())
    }

    /// Issue 34: behind the black channel a forged command (another key), an unsigned one and
    /// one signed for another role are never heard: no motion, no sign of life, the permit of
    /// the last genuine command runs out; the genuine supervisor's commands drive.
    #[test]
    fn with_a_key_a_forged_or_unsigned_command_is_silence() {
        use tipguard_wire::auth::{KEY_LEN, sign};
        let key = MacKey::new(&[7; KEY_LEN], 1).unwrap();
        let rogue = MacKey::new(&[8; KEY_LEN], 1).unwrap();
        let config = GateConfig::new(50 * MS, SLOW_DOWN_CEILING, false).unwrap();
        let mut drive = Drive::with_key(config, key.clone());
        // The rogue's fresh start and go (what a keyless controller follows at once).
        let mut start = command(Level::EmergencyStop, 0.0);
        start.seq = 0;
        start.kind = CommandKind::AwaitingInput as u8;
        let mut go = command(Level::Nominal, 1.0);
        go.seq = 1;
        for (at, mut forged) in [(0, start), (MS, go)] {
            sign(&mut forged, &rogue, source::SUPERVISOR);
            assert_eq!(drive.on_command(at, &forged, ORIGIN), None);
        }
        assert_eq!(drive.on_command(2 * MS, &go, ORIGIN), None, "unsigned");
        let mut other_role = go;
        sign(&mut other_role, &key, source::OPERATOR);
        assert_eq!(drive.on_command(3 * MS, &other_role, ORIGIN), None);
        assert_eq!(drive.state().scale, 0.0);
        assert_eq!(
            drive.state().reason,
            Reason::NoCommandYet,
            "nothing was heard"
        );
        assert_eq!(
            drive.unauthenticated(),
            (
                4,
                Some(MacRefusal::WrongSource {
                    expected: source::SUPERVISOR,
                    found: source::OPERATOR
                })
            )
        );
        // The supervisor's own commands are heard and drive.
        let (mut start, mut go) = (start, go);
        sign(&mut start, &key, source::SUPERVISOR);
        sign(&mut go, &key, source::SUPERVISOR);
        drive.on_command(4 * MS, &start, ORIGIN);
        assert_eq!(drive.on_command(5 * MS, &go, ORIGIN).unwrap().scale, 1.0);
        // A forged go is not heard either: the last genuine go's permit ends the motion.
        let mut forged_go = command(Level::Nominal, 1.0);
        sign(&mut forged_go, &rogue, source::SUPERVISOR);
        assert_eq!(drive.on_command(6 * MS, &forged_go, ORIGIN), None);
        assert_eq!(drive.on_tick(5 * MS + 50 * MS).unwrap().scale, 0.0);
    }

    /// Red team of issue 34: a controller started without `--keys` in a deployment that signs
    /// followed any forger. A signed command now stops it for good: it cannot verify it.
    #[test]
    fn without_a_key_a_signed_command_stops_the_drive_for_good() {
        use tipguard_wire::auth::{KEY_LEN, sign};
        let key = MacKey::new(&[7; KEY_LEN], 1).unwrap();
        let mut drive = drive(50);
        assert_eq!(
            drive
                .on_command(0, &command(Level::Nominal, 1.0), ORIGIN)
                .unwrap()
                .scale,
            1.0,
            "unsigned commands drive a keyless controller"
        );
        let mut signed = command(Level::Nominal, 1.0);
        sign(&mut signed, &key, source::SUPERVISOR);
        let state = drive.on_command(MS, &signed, ORIGIN).unwrap();
        assert_eq!((state.scale, state.reason), (0.0, Reason::SignedWithoutKey));
        assert_eq!(
            drive.on_command(2 * MS, &command(Level::Nominal, 1.0), ORIGIN),
            None
        );
        assert_eq!(drive.state().scale, 0.0);
        assert_eq!(drive.on_tick(100 * MS), None, "stays refused, not silent");
    }

    /// Regression (red team, issue 12 case 4): a SlowDown with scale 1.0 drove at full speed,
    /// and a Shutdown with level Nominal was obeyed as nominal.
    #[test]
    fn a_speed_never_exceeds_its_levels_ceiling() {
        let mut drive = drive(50);
        let s = drive
            .on_command(0, &command(Level::SlowDown, 1.0), ORIGIN)
            .unwrap();
        assert_eq!(s.scale, SLOW_DOWN_CEILING);
        let mut shutdown = command(Level::Nominal, 1.0);
        shutdown.kind = CommandKind::Shutdown as u8;
        assert_eq!(drive.on_command(MS, &shutdown, ORIGIN).unwrap().scale, 0.0);
        let mut unknown = command(Level::Nominal, 1.0);
        unknown.kind = 99;
        drive.on_command(2 * MS, &command(Level::Nominal, 1.0), ORIGIN);
        assert_eq!(
            drive.on_command(3 * MS, &unknown, ORIGIN).unwrap().scale,
            0.0
        );
    }

    /// Regression (red team, issue 12 case 2): a second publisher on the command service
    /// flipped the controller between its Nominal commands and the supervisor's stop.
    #[test]
    fn a_second_command_source_stops_the_drive_for_good() {
        let mut drive = drive(50);
        drive.on_command(0, &command(Level::EmergencyStop, 0.0), ORIGIN);
        let s = drive
            .on_command(MS, &command(Level::Nominal, 1.0), ORIGIN + 1)
            .unwrap();
        assert_eq!(s.scale, 0.0);
        assert!(matches!(
            s.reason,
            Reason::Refused(CommandRefusal::ForeignOrigin { .. })
        ));
        // The supervisor's own next command does not lift it either; nor does silence.
        assert_eq!(
            drive.on_command(2 * MS, &command(Level::Nominal, 1.0), ORIGIN),
            None
        );
        assert_eq!(drive.state().scale, 0.0);
        assert_eq!(drive.on_tick(500 * MS), None);
    }

    #[test]
    fn starts_stopped_and_obeys_the_speed_scale() {
        let mut drive = drive(50);
        assert_eq!(drive.state().scale, 0.0);
        assert_eq!(
            drive
                .on_command(0, &command(Level::Nominal, 1.0), ORIGIN)
                .unwrap()
                .scale,
            1.0
        );
        assert_eq!(
            drive.on_command(MS, &command(Level::Nominal, 1.0), ORIGIN),
            None,
            "no change"
        );
        assert_eq!(
            drive
                .on_command(2 * MS, &command(Level::SlowDown, 0.5), ORIGIN)
                .unwrap()
                .scale,
            0.5
        );
    }

    #[test]
    fn an_emergency_stop_stops_whatever_the_scale_says() {
        let mut drive = drive(50);
        drive.on_command(0, &command(Level::Nominal, 1.0), ORIGIN);
        let s = drive
            .on_command(MS, &command(Level::EmergencyStop, 1.0), ORIGIN)
            .unwrap();
        assert_eq!(s.scale, 0.0);
    }

    /// Issue 30 finding 4: the controller woke only every period, so a period above the
    /// deadline let it drive on past the deadline. It waits at most until the deadline.
    #[test]
    fn the_wait_for_a_command_ends_when_the_deadline_falls_due() {
        let mut drive = drive(200);
        // Stopped (nothing heard yet): no deadline to keep, the whole period.
        assert_eq!(drive.wait_ns(0, 5000 * MS), 5000 * MS);
        drive.on_command(0, &command(Level::Nominal, 1.0), ORIGIN);
        assert_eq!(drive.wait_ns(0, 5000 * MS), 200 * MS);
        assert_eq!(drive.wait_ns(150 * MS, 5000 * MS), 50 * MS);
        assert_eq!(drive.wait_ns(150 * MS, 10 * MS), 10 * MS);
        // Woken at the deadline: the permit ended, stopped.
        assert!(drive.on_tick(200 * MS).is_some());
        assert_eq!(drive.state().scale, 0.0);
        // Stopped by silence: nothing to keep.
        assert_eq!(drive.wait_ns(300 * MS, 5000 * MS), 5000 * MS);
    }

    #[test]
    fn silence_past_the_deadline_stops_once() {
        let mut drive = drive(50);
        drive.on_command(0, &command(Level::Nominal, 1.0), ORIGIN);
        assert_eq!(
            drive.on_tick(50 * MS - 1),
            None,
            "just before the deadline still driving"
        );
        let s = drive.on_tick(50 * MS).unwrap();
        assert_eq!((s.scale, s.reason), (0.0, Reason::Silence));
        assert_eq!(drive.silent_for_ns(50 * MS), Some(50 * MS));
        assert_eq!(drive.on_tick(60 * MS), None, "printed once");
        // A command again resumes.
        assert_eq!(
            drive
                .on_command(70 * MS, &command(Level::Nominal, 1.0), ORIGIN)
                .unwrap()
                .scale,
            1.0
        );
    }

    #[test]
    fn bad_wire_values_fail_safe() {
        let mut drive = drive(50);
        let mut c = command(Level::Nominal, f32::NAN);
        assert_eq!(drive.on_command(0, &c, ORIGIN).unwrap().scale, 0.0);
        c = command(Level::Nominal, 7.0);
        assert_eq!(drive.on_command(MS, &c, ORIGIN).unwrap().scale, 1.0);
        c = command(Level::Nominal, 1.0);
        c.level = 42;
        assert_eq!(drive.on_command(2 * MS, &c, ORIGIN).unwrap().scale, 0.0);
    }

    /// Issue 30 item 5: the permit, not the wake-up, ends the motion. A command granting 20 ms
    /// under a 200 ms deadline stops the drive at 20 ms, and the wait ends then.
    #[test]
    fn the_drive_stops_when_the_commands_permit_ends() {
        let mut drive = drive(200);
        let mut c = command(Level::Nominal, 1.0);
        c.permit_ns = (20 * MS) as u32;
        assert_eq!(drive.on_command(0, &c, ORIGIN).unwrap().scale, 1.0);
        assert_eq!(drive.wait_ns(0, 5000 * MS), 20 * MS);
        assert_eq!(drive.on_tick(19 * MS), None);
        let s = drive.on_tick(20 * MS).unwrap();
        assert_eq!((s.scale, s.reason), (0.0, Reason::Silence));
    }

    /// On the shared clock a command that waited in a queue past its permit is no licence.
    #[test]
    fn a_command_delayed_past_its_permit_does_not_drive() {
        let config = GateConfig::new(200 * MS, SLOW_DOWN_CEILING, true).unwrap();
        let mut drive = Drive::new(config);
        let mut c = command(Level::Nominal, 1.0);
        c.stamp_ns = 1000 * MS;
        c.permit_ns = (50 * MS) as u32;
        let s = drive.on_command(1060 * MS, &c, ORIGIN).unwrap();
        assert_eq!((s.scale, s.reason), (0.0, Reason::Silence));
    }
}
