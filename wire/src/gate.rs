//! The controller's side of the command contract: which [`SafetyCommand`]s come from the
//! supervisor it follows. Pure, with the publisher's identity passed in (iceoryx2's
//! `Sample::origin()` in the adapters), so every controller in Rust checks the same rule.

use thiserror::Error;

use crate::{CommandKind, SafetyCommand, WIRE_VERSION};

/// Why a controller refused a command. Each one is a stop: the controller cannot tell which
/// source to trust, so it trusts none until it is restarted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum CommandRefusal {
    /// Another wire version.
    #[error("command of wire version {found}; this controller speaks {expected}")]
    WrongVersion {
        /// The command's.
        found: u8,
        /// [`WIRE_VERSION`].
        expected: u8,
    },
    /// A second publisher on the command service: the same run id from another origin, or a
    /// command from another origin that is not a fresh start.
    #[error(
        "command #{seq} from publisher {origin:#034x}, but this controller follows {pinned:#034x}: a second command source"
    )]
    ForeignOrigin {
        /// The command's sequence number.
        seq: u64,
        /// Its origin.
        origin: u128,
        /// The origin followed.
        pinned: u128,
    },
    /// A new run id without a fresh start-up sequence (`seq` 0, [`CommandKind::AwaitingInput`]).
    #[error(
        "command #{seq} names supervisor run {run_id:#018x} without a fresh start (this controller follows run {pinned:#018x})"
    )]
    NewRunWithoutStart {
        /// The command's sequence number.
        seq: u64,
        /// Its run id.
        run_id: u64,
        /// The run followed.
        pinned: u64,
    },
    /// The sequence number went back (or repeated) within one run.
    #[error("command #{seq} after #{last}: the sequence went back")]
    SequenceBack {
        /// The command's sequence number.
        seq: u64,
        /// The last one accepted.
        last: u64,
    },
    /// Run id 0: no supervisor sends it.
    #[error("command #{seq} has run id 0")]
    NoRun {
        /// The command's sequence number.
        seq: u64,
    },
}

/// Pins the one supervisor a controller follows: its run id and its publisher's origin.
///
/// - The first command pins its run and origin (a controller may start after the supervisor;
///   the supervisor itself verifies that its command service admits one publisher only).
/// - Within a run, the origin must stay and the sequence must rise.
/// - A new run (a restarted supervisor) is followed only from its fresh start: `seq` 0 and
///   [`CommandKind::AwaitingInput`], a stop; then its origin is pinned.
/// - Anything else is a [`CommandRefusal`], and the gate stays refused ([`CommandGate::refused`])
///   until the controller is restarted: a second source on the command path is a fault to
///   investigate, not to wait out.
#[derive(Debug, Clone, Default)]
pub struct CommandGate {
    pinned: Option<(u64, u128)>,
    last_seq: u64,
    refused: Option<CommandRefusal>,
}

impl CommandGate {
    /// A gate that follows no supervisor yet.
    pub fn new() -> CommandGate {
        CommandGate::default()
    }

    /// The refusal that latched the gate, if any.
    pub fn refused(&self) -> Option<CommandRefusal> {
        self.refused
    }

    /// The run and origin followed, once a command was admitted.
    pub fn pinned(&self) -> Option<(u64, u128)> {
        self.pinned
    }

    /// Checks one command from publisher `origin`. `Ok` means obey it (through
    /// [`SafetyCommand::speed_limit`]).
    ///
    /// # Errors
    /// The first [`CommandRefusal`] met, and every command after it (the gate latches).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn admit(&mut self, command: &SafetyCommand, origin: u128) -> Result<(), CommandRefusal> {
        if let Some(refusal) = self.refused {
            return Err(refusal);
        }
        let verdict = self.check(command, origin);
        match verdict {
            Ok(()) => {
                self.pinned = Some((command.run_id, origin));
                self.last_seq = command.seq;
            }
            Err(refusal) => self.refused = Some(refusal),
        }
        verdict
    }

    fn check(&self, command: &SafetyCommand, origin: u128) -> Result<(), CommandRefusal> {
        let seq = command.seq;
        if command.version != WIRE_VERSION {
            return Err(CommandRefusal::WrongVersion {
                found: command.version,
                expected: WIRE_VERSION,
            });
        }
        if command.run_id == 0 {
            return Err(CommandRefusal::NoRun { seq });
        }
        let Some((run, pinned_origin)) = self.pinned else {
            return Ok(());
        };
        if command.run_id == run {
            if origin != pinned_origin {
                return Err(CommandRefusal::ForeignOrigin {
                    seq,
                    origin,
                    pinned: pinned_origin,
                });
            }
            if seq <= self.last_seq {
                return Err(CommandRefusal::SequenceBack {
                    seq,
                    last: self.last_seq,
                });
            }
            return Ok(());
        }
        let fresh = seq == 0 && command.kind() == Some(CommandKind::AwaitingInput);
        if !fresh {
            return Err(CommandRefusal::NewRunWithoutStart {
                seq,
                run_id: command.run_id,
                pinned: run,
            });
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Cause, Level};

    const RUN: u64 = 0x5EED;
    const ORIGIN: u128 = 0xA11CE;

    fn command(seq: u64, run_id: u64, kind: CommandKind) -> SafetyCommand {
        let mut c = SafetyCommand::stop(seq, 0, seq, kind, Cause::NONE);
        c.run_id = run_id;
        c.level = Level::Nominal.as_u8();
        c.speed_scale = 1.0;
        c
    }

    #[test]
    fn one_supervisor_is_followed_from_any_command() {
        let mut gate = CommandGate::new();
        for seq in 40..50 {
            assert_eq!(
                gate.admit(&command(seq, RUN, CommandKind::Sample), ORIGIN),
                Ok(())
            );
        }
        assert_eq!(gate.pinned(), Some((RUN, ORIGIN)));
    }

    #[test]
    fn a_second_publisher_of_the_same_run_is_refused_and_latches() {
        // The red team's takeover: a service created with 8 publisher slots, a second process
        // publishing Nominal beside the supervisor's latched stop.
        let mut gate = CommandGate::new();
        gate.admit(&command(1, RUN, CommandKind::Sample), ORIGIN)
            .unwrap();
        let refusal = gate
            .admit(&command(2, RUN, CommandKind::Sample), ORIGIN + 1)
            .unwrap_err();
        assert!(matches!(refusal, CommandRefusal::ForeignOrigin { .. }));
        assert_eq!(
            gate.admit(&command(3, RUN, CommandKind::Sample), ORIGIN),
            Err(refusal),
            "latched"
        );
    }

    #[test]
    fn a_new_run_is_followed_only_from_its_fresh_start() {
        let mut gate = CommandGate::new();
        gate.admit(&command(9, RUN, CommandKind::Sample), ORIGIN)
            .unwrap();
        let mut restarted = gate.clone();
        assert_eq!(
            restarted.admit(&command(0, RUN + 1, CommandKind::AwaitingInput), ORIGIN + 7),
            Ok(())
        );
        assert_eq!(restarted.pinned(), Some((RUN + 1, ORIGIN + 7)));
        assert!(matches!(
            gate.admit(&command(5, RUN + 1, CommandKind::Sample), ORIGIN + 7),
            Err(CommandRefusal::NewRunWithoutStart { .. })
        ));
    }

    #[test]
    fn a_sequence_that_goes_back_is_refused() {
        let mut gate = CommandGate::new();
        gate.admit(&command(9, RUN, CommandKind::Sample), ORIGIN)
            .unwrap();
        assert_eq!(
            gate.admit(&command(9, RUN, CommandKind::Sample), ORIGIN),
            Err(CommandRefusal::SequenceBack { seq: 9, last: 9 })
        );
    }

    #[test]
    fn another_version_or_run_zero_is_refused() {
        let mut c = command(0, RUN, CommandKind::Sample);
        c.version = 1;
        assert!(matches!(
            CommandGate::new().admit(&c, ORIGIN),
            Err(CommandRefusal::WrongVersion { found: 1, .. })
        ));
        assert_eq!(
            CommandGate::new().admit(&command(0, 0, CommandKind::Sample), ORIGIN),
            Err(CommandRefusal::NoRun { seq: 0 })
        );
    }
}
