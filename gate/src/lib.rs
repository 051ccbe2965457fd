//! The drive gate: the final stop authority at the actuator.
//!
//! The supervisor decides; the gate, in the motion controller (or on the motor's
//! microcontroller), is the last thing between a decision and the wheels. It lets the drive
//! move only under an unexpired **drive permit** from the one supervisor run it follows:
//!
//! - every admitted command grants its speed ([`speed_limit`]: the scale capped by the
//!   level's ceiling) for at most `min(permit_ns, deadline)` from its receipt on the gate's own
//!   clock, and, when the gate shares the supervisor's clock (one host's CLOCK_MONOTONIC), from
//!   the command's stamp too; past that expiry the gate's speed is 0, whatever the cause
//!   (supervisor crash or stall, kernel trouble, lost or delayed messages);
//! - it follows one supervisor: the first command pins its run id and publisher origin; within
//!   a run the origin must stay and the sequence rise; a new run (a restarted supervisor) only
//!   from its fresh start (`seq` 0, kind awaiting input, a stop); anything else is a
//!   [`Refusal`], latched until the controller restarts;
//! - a clock that goes back (before the permit's start) is no licence: speed 0.
//!
//! `#![no_std]`, no allocation, no dependency: a motor microcontroller runs this crate as it
//! is, and the Rust controller (`tipguard controller`), the closed-loop evaluation and the
//! protocol model use it unchanged. `wire/include/tipguard.h` (`tipguard_gate_*`) and
//! `wire/python/tipguard.py` (`Gate`) mirror it; `wire/tests/gate_mirrors.rs` runs one
//! script of commands and clock readings through all three and compares every answer.

#![no_std]
#![forbid(unsafe_code)]

use core::fmt;

/// The wire contract's version this gate speaks (tipguard-wire's `WIRE_VERSION` is this).
pub const WIRE_VERSION: u8 = 3;

/// Default speed ceiling of a SlowDown: the gate never grants more on one.
pub const SLOW_DOWN_CEILING: f32 = 0.5;

/// The longest deadline a gate accepts (ns): a permit of more than 2 s is not a deadline (at
/// 0.5 m/s the rover drives a metre unsupervised).
pub const MAX_DEADLINE_NS: u64 = 2_000_000_000;

/// Wire values of the command's level (tipguard-wire's `Level`).
pub mod level {
    /// Normal driving.
    pub const NOMINAL: u8 = 0;
    /// Drive on, the operator is told.
    pub const WARNING: u8 = 1;
    /// Drive at most at the SlowDown ceiling.
    pub const SLOW_DOWN: u8 = 2;
    /// Stop.
    pub const EMERGENCY_STOP: u8 = 3;
}

/// Wire values of the command's kind (tipguard-wire's `CommandKind`).
pub mod kind {
    /// The tick of a received sample.
    pub const SAMPLE: u8 = 0;
    /// The last decision repeated.
    pub const HEARTBEAT: u8 = 1;
    /// No sample past the stale deadline: always a stop.
    pub const DEADLINE: u8 = 2;
    /// No sample since start (a run's fresh start): always a stop.
    pub const AWAITING_INPUT: u8 = 3;
    /// The supervisor shuts down: always a stop.
    pub const SHUTDOWN: u8 = 4;
    /// An operator's reset or start was accepted.
    pub const RESET: u8 = 5;
    /// The highest kind this version knows.
    pub const LAST: u8 = RESET;
}

/// The fields of a safety command the gate judges (tipguard-wire's `SafetyCommand`, read by
/// `SafetyCommand::gate_view`; a C or Python peer reads the same fields of its message).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Command {
    /// The supervisor run, nonzero.
    pub run_id: u64,
    /// Command sequence number, +1 per command, 0 for a run's first.
    pub seq: u64,
    /// The supervisor's CLOCK_MONOTONIC at publish (ns).
    pub stamp_ns: u64,
    /// How long this command lets the drive move (ns), before the gate's own deadline caps it.
    pub permit_ns: u32,
    /// The commanded speed scale.
    pub speed_scale: f32,
    /// The commanded level's wire value.
    pub level: u8,
    /// The command kind's wire value.
    pub kind: u8,
    /// The command's wire version.
    pub version: u8,
}

/// The fastest a controller may drive on `command`, as a fraction of full speed in [0, 1]: its
/// `speed_scale` capped by the ceiling of its level (Nominal and Warning 1.0, SlowDown
/// `slow_down_ceiling`, EmergencyStop 0.0). 0.0, a stop, for anything a controller cannot
/// trust: another [`WIRE_VERSION`], an unknown level or kind, a kind that is always a stop
/// (deadline, awaiting input, shutdown), a scale or ceiling that is NaN. A message can lower a
/// speed, never raise it past its level. The permit is not looked at here ([`Gate`] does).
///
/// # Real-time
/// Does not allocate, lock or block.
pub fn speed_limit(command: &Command, slow_down_ceiling: f32) -> f32 {
    if command.version != WIRE_VERSION || command.kind > kind::LAST {
        return 0.0;
    }
    if matches!(
        command.kind,
        kind::DEADLINE | kind::AWAITING_INPUT | kind::SHUTDOWN
    ) {
        return 0.0;
    }
    let ceiling = match command.level {
        level::NOMINAL | level::WARNING => 1.0,
        // A NaN ceiling (a controller's bad setting) is no licence to drive.
        level::SLOW_DOWN if slow_down_ceiling.is_nan() => return 0.0,
        level::SLOW_DOWN => slow_down_ceiling.clamp(0.0, 1.0),
        _ => return 0.0,
    };
    if command.speed_scale.is_nan() {
        return 0.0;
    }
    command.speed_scale.clamp(0.0, 1.0).min(ceiling)
}

/// Why a gate refused a command. Each one is a stop: the gate cannot tell which source to
/// trust, so it trusts none until the controller is restarted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Refusal {
    /// Another wire version.
    WrongVersion {
        /// The command's.
        found: u8,
        /// [`WIRE_VERSION`].
        expected: u8,
    },
    /// A second publisher on the command service: the same run id from another origin.
    ForeignOrigin {
        /// The command's sequence number.
        seq: u64,
        /// Its origin.
        origin: u128,
        /// The origin followed.
        pinned: u128,
    },
    /// A new run id without a fresh start-up sequence (`seq` 0, kind awaiting input).
    NewRunWithoutStart {
        /// The command's sequence number.
        seq: u64,
        /// Its run id.
        run_id: u64,
        /// The run followed.
        pinned: u64,
    },
    /// The sequence number went back (or repeated) within one run.
    SequenceBack {
        /// The command's sequence number.
        seq: u64,
        /// The last one accepted.
        last: u64,
    },
    /// Run id 0: no supervisor sends it.
    NoRun {
        /// The command's sequence number.
        seq: u64,
    },
}

impl fmt::Display for Refusal {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Refusal::WrongVersion { found, expected } => write!(
                f,
                "command of wire version {found}; this controller speaks {expected}"
            ),
            Refusal::ForeignOrigin {
                seq,
                origin,
                pinned,
            } => write!(
                f,
                "command #{seq} from publisher {origin:#034x}, but this controller follows {pinned:#034x}: a second command source"
            ),
            Refusal::NewRunWithoutStart {
                seq,
                run_id,
                pinned,
            } => write!(
                f,
                "command #{seq} names supervisor run {run_id:#018x} without a fresh start (this controller follows run {pinned:#018x})"
            ),
            Refusal::SequenceBack { seq, last } => {
                write!(f, "command #{seq} after #{last}: the sequence went back")
            }
            Refusal::NoRun { seq } => write!(f, "command #{seq} has run id 0"),
        }
    }
}

impl core::error::Error for Refusal {}

/// A gate's settings, checked by [`GateConfig::new`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GateConfig {
    deadline_ns: u64,
    slow_down_ceiling: f32,
    shared_clock: bool,
}

/// A gate setting that cannot be trusted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GateConfigError {
    /// The deadline is 0 or above [`MAX_DEADLINE_NS`].
    Deadline {
        /// The deadline asked for (ns).
        deadline_ns: u64,
    },
    /// The SlowDown ceiling is NaN or outside [0, 1].
    Ceiling {
        /// The ceiling asked for.
        ceiling: f32,
    },
}

impl fmt::Display for GateConfigError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            GateConfigError::Deadline { deadline_ns } => write!(
                f,
                "a deadline of {deadline_ns} ns: it must be above 0 and at most {MAX_DEADLINE_NS} ns"
            ),
            GateConfigError::Ceiling { ceiling } => {
                write!(f, "a SlowDown ceiling of {ceiling}: it must lie in [0, 1]")
            }
        }
    }
}

impl core::error::Error for GateConfigError {}

impl GateConfig {
    /// A gate that lets no command drive longer than `deadline_ns` past its receipt, at most
    /// `slow_down_ceiling` on a SlowDown; with `shared_clock`, the gate reads the clock the
    /// supervisor stamps with (one host's CLOCK_MONOTONIC), so a permit also ends
    /// `min(permit_ns, deadline)` after the command's stamp (a command delayed in a queue
    /// grants only what is left of its permit).
    ///
    /// # Errors
    /// [`GateConfigError`] for a deadline of 0 or above [`MAX_DEADLINE_NS`], or a ceiling that
    /// is NaN or outside [0, 1].
    pub fn new(
        deadline_ns: u64,
        slow_down_ceiling: f32,
        shared_clock: bool,
    ) -> Result<GateConfig, GateConfigError> {
        if deadline_ns == 0 || deadline_ns > MAX_DEADLINE_NS {
            return Err(GateConfigError::Deadline { deadline_ns });
        }
        if !(0.0..=1.0).contains(&slow_down_ceiling) {
            return Err(GateConfigError::Ceiling {
                ceiling: slow_down_ceiling,
            });
        }
        Ok(GateConfig {
            deadline_ns,
            slow_down_ceiling,
            shared_clock,
        })
    }

    /// The deadline (ns).
    pub fn deadline_ns(&self) -> u64 {
        self.deadline_ns
    }

    /// The SlowDown ceiling.
    pub fn slow_down_ceiling(&self) -> f32 {
        self.slow_down_ceiling
    }

    /// Whether the gate shares the supervisor's clock.
    pub fn shared_clock(&self) -> bool {
        self.shared_clock
    }
}

/// The motion one admitted command grants.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Permit {
    /// The gate's clock when the command was admitted (ns): a reading before it is a clock
    /// that went back.
    from_ns: u64,
    /// The first instant the permit no longer holds (ns).
    until_ns: u64,
    /// The speed granted, in [0, 1].
    speed: f32,
}

/// [`Gate`]'s fields, floats as their bits.
type GateKey = (
    u64,
    u32,
    bool,
    Option<(u64, u128)>,
    u64,
    Option<Refusal>,
    Option<(u64, u64, u32)>,
);

/// The gate: follows one supervisor and lets the drive move only under an unexpired permit.
/// See the crate docs for the rules. Equal (and hashed) by every field, speeds and ceilings
/// by their bits, so a model checker can tell its states apart.
#[derive(Debug, Clone)]
pub struct Gate {
    config: GateConfig,
    pinned: Option<(u64, u128)>,
    last_seq: u64,
    refused: Option<Refusal>,
    permit: Option<Permit>,
}

impl Gate {
    /// Every field, floats as bits: the identity of the gate's state.
    fn key(&self) -> GateKey {
        (
            self.config.deadline_ns,
            self.config.slow_down_ceiling.to_bits(),
            self.config.shared_clock,
            self.pinned,
            self.last_seq,
            self.refused,
            self.permit
                .map(|p| (p.from_ns, p.until_ns, p.speed.to_bits())),
        )
    }

    /// A gate that follows no supervisor yet and grants no motion.
    pub const fn new(config: GateConfig) -> Gate {
        Gate {
            config,
            pinned: None,
            last_seq: 0,
            refused: None,
            permit: None,
        }
    }

    /// Its settings.
    pub fn config(&self) -> GateConfig {
        self.config
    }

    /// The refusal that latched the gate, if any.
    pub fn refused(&self) -> Option<Refusal> {
        self.refused
    }

    /// The run and origin followed, once a command was admitted.
    pub fn pinned(&self) -> Option<(u64, u128)> {
        self.pinned
    }

    /// Checks one command from publisher `origin`, received at `now_ns` on the gate's clock.
    /// `Ok` holds the speed it grants now (0 for a stop, or a permit already spent); the
    /// admitted command's permit replaces the last one, so a stop takes effect at once.
    ///
    /// # Errors
    /// The first [`Refusal`] met, and every command after it (the gate latches, and grants
    /// nothing from then on).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn admit(&mut self, command: &Command, origin: u128, now_ns: u64) -> Result<f32, Refusal> {
        if let Some(refusal) = self.refused {
            return Err(refusal);
        }
        if let Err(refusal) = self.check(command, origin) {
            self.refused = Some(refusal);
            self.permit = None;
            return Err(refusal);
        }
        self.pinned = Some((command.run_id, origin));
        self.last_seq = command.seq;
        let length = u64::from(command.permit_ns).min(self.config.deadline_ns);
        let mut until_ns = now_ns.saturating_add(length);
        if self.config.shared_clock {
            until_ns = until_ns.min(command.stamp_ns.saturating_add(length));
        }
        self.permit = Some(Permit {
            from_ns: now_ns,
            until_ns,
            speed: speed_limit(command, self.config.slow_down_ceiling),
        });
        Ok(self.speed(now_ns))
    }

    /// The speed the gate lets the drive move at `now_ns`, in [0, 1]: the last admitted
    /// command's while its permit holds, 0 before any, after a refusal, once the permit
    /// expired, or when the clock reads earlier than the permit's start.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn speed(&self, now_ns: u64) -> f32 {
        match self.permit {
            Some(p) if self.refused.is_none() && p.from_ns <= now_ns && now_ns < p.until_ns => {
                p.speed
            }
            _ => 0.0,
        }
    }

    /// When the motion granted now ends (ns on the gate's clock), `None` when nothing is
    /// granted at `now_ns`: a controller wakes by then to stop the drive.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn expires_ns(&self, now_ns: u64) -> Option<u64> {
        match self.permit {
            Some(p) if self.speed(now_ns) > 0.0 => Some(p.until_ns),
            _ => None,
        }
    }

    fn check(&self, command: &Command, origin: u128) -> Result<(), Refusal> {
        let seq = command.seq;
        if command.version != WIRE_VERSION {
            return Err(Refusal::WrongVersion {
                found: command.version,
                expected: WIRE_VERSION,
            });
        }
        if command.run_id == 0 {
            return Err(Refusal::NoRun { seq });
        }
        let Some((run, pinned_origin)) = self.pinned else {
            return Ok(());
        };
        if command.run_id == run {
            if origin != pinned_origin {
                return Err(Refusal::ForeignOrigin {
                    seq,
                    origin,
                    pinned: pinned_origin,
                });
            }
            if seq <= self.last_seq {
                return Err(Refusal::SequenceBack {
                    seq,
                    last: self.last_seq,
                });
            }
            return Ok(());
        }
        if !(seq == 0 && command.kind == kind::AWAITING_INPUT) {
            return Err(Refusal::NewRunWithoutStart {
                seq,
                run_id: command.run_id,
                pinned: run,
            });
        }
        Ok(())
    }
}

impl PartialEq for Gate {
    fn eq(&self, other: &Gate) -> bool {
        self.key() == other.key()
    }
}

impl Eq for Gate {}

impl core::hash::Hash for Gate {
    fn hash<H: core::hash::Hasher>(&self, state: &mut H) {
        self.key().hash(state);
    }
}
