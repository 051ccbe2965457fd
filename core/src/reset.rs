//! Operator resets: the checks a [`ResetRequest`] must pass before the policy is asked to
//! release a latched EmergencyStop, and why a reset was refused.
//!
//! A reset is handled in two pure steps, both with time passed in:
//!
//! 0. The receiver checks the black channel first (`tipguard_wire::auth`, with keys deployed):
//!    a request whose MAC fails is refused ([`ResetRefusal::Unauthenticated`]) and never
//!    reaches the gate.
//! 1. [`ResetGate::admit`] checks the message itself: a nonzero request id, not the one handled
//!    last (a duplicate delivery) nor one refused as stamped in the future, addressed to this
//!    supervisor run, fresh (no older than the maximum age by the host's monotonic clock, not
//!    stamped after it), and stamped after the last request admitted (an earlier request
//!    replayed). This is what keeps a recorded or delayed request from acting later.
//! 2. [`Tick::reset`](crate::Tick::reset) checks the stop: samples have arrived, the request
//!    acknowledges the current stop (its `stop_id`), and the policy agrees
//!    ([`Policy::reset`](tipguard_policies::Policy::reset): only a latched EmergencyStop,
//!    only while no source requests EmergencyStop, stale input included). An accepted reset
//!    releases to SlowDown; the holds step down from there.
//!
//! Every refusal is a [`ResetRefusal`] naming what failed; its wire code is a
//! [`ResetResult`], reported in the supervisor's status.

use thiserror::Error;
use tipguard_policies::ResetError;
use tipguard_wire::{Cause, Level};
use tipguard_wire::{ResetKind, ResetRequest, ResetResult, WIRE_VERSION};

/// Default maximum age of a reset request (ns): 2 s. A person's reset is not in a hurry, and
/// this VM's stalls (up to 120 ms) stay well inside it; a request older than this was not
/// meant for now.
pub const DEFAULT_RESET_MAX_AGE_NS: u64 = 2_000_000_000;

/// Why an operator reset was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum ResetRefusal {
    /// Request id 0: not a request.
    #[error("request id 0 is not a valid request")]
    Invalid,
    /// Another wire version than this supervisor's.
    #[error("the request is of wire version {found}; this supervisor speaks {expected}")]
    WrongVersion {
        /// The request's version.
        found: u8,
        /// [`WIRE_VERSION`].
        expected: u8,
    },
    /// The same request id as the last request handled (a duplicate delivery).
    #[error("request {request_id} was already handled")]
    Duplicate {
        /// The repeated id.
        request_id: u64,
    },
    /// Stamped no later than the last request admitted: a replay of an earlier request (or
    /// one delivered out of order), whatever its id (issue 34 item 5).
    #[error(
        "the request is stamped {stamp_ns} ns, not after the last request admitted ({last_ns} \
         ns): an earlier request replayed"
    )]
    Replayed {
        /// The request's stamp (ns).
        stamp_ns: u64,
        /// The stamp of the last request admitted (ns).
        last_ns: u64,
    },
    /// Addressed to another supervisor run (a request is for one run; stop numbers go on
    /// across runs through the latch store, run ids never repeat one).
    #[error("the request names supervisor run {asked:#018x}; this run is {current:#018x}")]
    OtherRun {
        /// The run named by the request.
        asked: u64,
        /// This run.
        current: u64,
    },
    /// Older than the maximum age.
    #[error("the request is {age_ns} ns old, over the maximum age of {max_age_ns} ns")]
    Expired {
        /// How old it is (ns, host monotonic clock).
        age_ns: u64,
        /// The maximum age (ns).
        max_age_ns: u64,
    },
    /// Stamped after the supervisor's clock: not from this host's monotonic clock.
    #[error("the request is stamped {ahead_ns} ns in the future of this host's monotonic clock")]
    FromTheFuture {
        /// How far ahead (ns).
        ahead_ns: u64,
    },
    /// No IMU sample yet: a reset is judged once samples flow (the start-up stop lifts by
    /// itself then, unless the latch store held a latched stop).
    #[error(
        "no IMU sample yet: a reset is judged once samples flow (the start-up stop lifts by \
         itself then, unless a stored stop is latched)"
    )]
    AwaitingInput,
    /// The request acknowledges another stop than the current one.
    #[error("the request acknowledges stop #{asked}; the current stop is #{current}")]
    StaleStop {
        /// The stop named by the request.
        asked: u64,
        /// The current (or last) stop.
        current: u64,
    },
    /// The level is not a latched EmergencyStop.
    #[error("the level is {level}, not a latched emergency_stop")]
    NotLatched {
        /// The current level.
        level: Level,
    },
    /// A source still requests EmergencyStop.
    #[error("the emergency stop's cause persists ({cause})")]
    CausePersists {
        /// The causes still requesting EmergencyStop.
        cause: Cause,
    },
    /// A reset while the restart interlock holds: the operator's start comes first.
    #[error(
        "the restart interlock holds (the last run did not end cleanly): the operator's start \
         (`tipguard reset --start`) releases it, not a reset"
    )]
    Interlocked,
    /// A start without a restart interlock to lift.
    #[error("there is no restart interlock to lift: a latched stop needs a reset, not a start")]
    NotInterlocked,
    /// The request's black channel failed (issue 34): unsigned, another role or key epoch,
    /// or a MAC that does not match. Nothing else was judged, and the gate keeps no trace of
    /// it.
    #[error(
        "the request's MAC failed (unsigned, another role or key epoch, or forged): not the \
         operator's"
    )]
    Unauthenticated,
    /// A request kind this supervisor does not know.
    #[error("request kind {kind}: this supervisor knows 1 (reset) and 2 (start)")]
    UnknownKind {
        /// The request's kind.
        kind: u8,
    },
}

impl ResetRefusal {
    /// The wire code of the refusal (`SupervisorStatus::reset_result`).
    pub fn result(&self) -> ResetResult {
        match self {
            ResetRefusal::Invalid => ResetResult::Invalid,
            ResetRefusal::WrongVersion { .. } => ResetResult::WrongVersion,
            ResetRefusal::Duplicate { .. } | ResetRefusal::Replayed { .. } => {
                ResetResult::Duplicate
            }
            ResetRefusal::OtherRun { .. } => ResetResult::OtherRun,
            ResetRefusal::Expired { .. } | ResetRefusal::FromTheFuture { .. } => {
                ResetResult::Expired
            }
            ResetRefusal::AwaitingInput => ResetResult::AwaitingInput,
            ResetRefusal::StaleStop { .. } => ResetResult::StaleStop,
            ResetRefusal::NotLatched { .. } => ResetResult::NotLatched,
            ResetRefusal::CausePersists { .. } => ResetResult::CausePersists,
            ResetRefusal::Interlocked => ResetResult::Interlocked,
            ResetRefusal::NotInterlocked => ResetResult::NotInterlocked,
            ResetRefusal::UnknownKind { .. } => ResetResult::UnknownKind,
            ResetRefusal::Unauthenticated => ResetResult::Unauthenticated,
        }
    }

    /// The causes that persist (`SupervisorStatus::reset_cause`); empty for other refusals.
    pub fn cause(&self) -> Cause {
        match self {
            ResetRefusal::CausePersists { cause } => *cause,
            _ => Cause::NONE,
        }
    }
}

impl From<ResetError> for ResetRefusal {
    fn from(error: ResetError) -> ResetRefusal {
        match error {
            ResetError::NotLatched { level } => ResetRefusal::NotLatched { level },
            ResetError::CausePersists { cause } => ResetRefusal::CausePersists { cause },
        }
    }
}

/// Whether a request of `kind` may be judged while the restart interlock does (`true`) or
/// does not hold: a start is for the interlock only and a reset is refused while it holds,
/// so the two stay two acts ([`Tick::reset`](crate::Tick::reset),
/// [`Tick::start`](crate::Tick::start)).
///
/// # Errors
/// [`ResetRefusal::Interlocked`] for a reset while the interlock holds;
/// [`ResetRefusal::NotInterlocked`] for a start without it.
///
/// # Real-time
/// Does not allocate, lock or block.
pub fn admit_kind(kind: ResetKind, interlocked: bool) -> Result<(), ResetRefusal> {
    match (kind, interlocked) {
        (ResetKind::Reset, true) => Err(ResetRefusal::Interlocked),
        (ResetKind::Start, false) => Err(ResetRefusal::NotInterlocked),
        _ => Ok(()),
    }
}

/// The checks of the reset message itself, before the stop is looked at (step 1 above).
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
pub struct ResetGate {
    run_id: u64,
    max_age_ns: u64,
    last_request_id: u64,
    /// The stamp of the last request admitted.
    last_admitted_ns: Option<u64>,
    /// The last request refused as stamped in the future: its id is never admitted later,
    /// when the clock has caught up with its stamp (a replay after other requests).
    future_refused_id: Option<u64>,
}

impl ResetGate {
    /// A gate for the supervisor run `run_id` (nonzero) that admits requests up to
    /// `max_age_ns` old.
    pub fn new(run_id: u64, max_age_ns: u64) -> ResetGate {
        ResetGate {
            run_id,
            max_age_ns,
            last_request_id: 0,
            last_admitted_ns: None,
            future_refused_id: None,
        }
    }

    /// This run's id.
    pub fn run_id(&self) -> u64 {
        self.run_id
    }

    /// The maximum age of a request (ns).
    pub fn max_age_ns(&self) -> u64 {
        self.max_age_ns
    }

    /// Checks `request` at `now_ns` (the host's monotonic clock, the clock requests are
    /// stamped with). Every request with a nonzero id counts as handled, admitted or not, so
    /// a second delivery of it is refused as a duplicate; and an admitted request's stamp is
    /// a sequence: a request stamped no later than the last one admitted is a replay of an
    /// earlier one, refused whatever its id (the operator's requests are separate acts,
    /// stamped on one clock).
    ///
    /// # Errors
    /// [`ResetRefusal::WrongVersion`], [`ResetRefusal::Invalid`], [`ResetRefusal::Duplicate`],
    /// [`ResetRefusal::UnknownKind`], [`ResetRefusal::OtherRun`], [`ResetRefusal::Expired`]
    /// or [`ResetRefusal::FromTheFuture`], [`ResetRefusal::Replayed`], checked in that order.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn admit(
        &mut self,
        request: &ResetRequest,
        now_ns: u64,
    ) -> Result<ResetKind, ResetRefusal> {
        if request.version != WIRE_VERSION {
            return Err(ResetRefusal::WrongVersion {
                found: request.version,
                expected: WIRE_VERSION,
            });
        }
        if request.request_id == 0 {
            return Err(ResetRefusal::Invalid);
        }
        if request.request_id == self.last_request_id
            || self.future_refused_id == Some(request.request_id)
        {
            return Err(ResetRefusal::Duplicate {
                request_id: request.request_id,
            });
        }
        self.last_request_id = request.request_id;
        let Some(kind) = request.kind() else {
            return Err(ResetRefusal::UnknownKind { kind: request.kind });
        };
        if request.run_id != self.run_id {
            return Err(ResetRefusal::OtherRun {
                asked: request.run_id,
                current: self.run_id,
            });
        }
        if request.stamp_ns > now_ns {
            self.future_refused_id = Some(request.request_id);
            return Err(ResetRefusal::FromTheFuture {
                ahead_ns: request.stamp_ns - now_ns,
            });
        }
        let age_ns = now_ns - request.stamp_ns;
        if age_ns > self.max_age_ns {
            return Err(ResetRefusal::Expired {
                age_ns,
                max_age_ns: self.max_age_ns,
            });
        }
        if let Some(last_ns) = self.last_admitted_ns
            && request.stamp_ns <= last_ns
        {
            return Err(ResetRefusal::Replayed {
                stamp_ns: request.stamp_ns,
                last_ns,
            });
        }
        self.last_admitted_ns = Some(request.stamp_ns);
        Ok(kind)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const RUN: u64 = 0xABCD;
    const MS: u64 = 1_000_000;

    fn request(request_id: u64, stamp_ns: u64) -> ResetRequest {
        ResetRequest::new(request_id, RUN, 1, stamp_ns)
    }

    #[test]
    fn a_fresh_request_for_this_run_is_admitted() {
        let mut gate = ResetGate::new(RUN, 2000 * MS);
        assert_eq!(
            gate.admit(&request(1, 10 * MS), 10 * MS),
            Ok(ResetKind::Reset)
        );
        assert_eq!(
            gate.admit(&request(2, 11 * MS), 2011 * MS),
            Ok(ResetKind::Reset),
            "at the limit"
        );
    }

    /// Issue 34 item 5: an admitted request's stamp is a sequence; an earlier request
    /// replayed (whatever its id, which is not the last one) is refused.
    #[test]
    fn a_request_stamped_no_later_than_the_last_admitted_is_a_replay() {
        let mut gate = ResetGate::new(RUN, 2000 * MS);
        assert!(gate.admit(&request(1, 10 * MS), 10 * MS).is_ok());
        assert!(gate.admit(&request(2, 20 * MS), 20 * MS).is_ok());
        for (id, stamp) in [(1, 10 * MS), (3, 20 * MS)] {
            let refusal = gate.admit(&request(id, stamp), 30 * MS).unwrap_err();
            assert_eq!(
                refusal,
                ResetRefusal::Replayed {
                    stamp_ns: stamp,
                    last_ns: 20 * MS
                }
            );
            assert_eq!(refusal.result(), ResetResult::Duplicate);
        }
        // A request the gate refused for its age does not move the sequence on.
        assert!(gate.admit(&request(4, 0), 2100 * MS).is_err());
        assert!(gate.admit(&request(5, 2000 * MS), 2100 * MS).is_ok());
    }

    /// Red team of issue 34: a request refused as stamped in the future was admitted when
    /// replayed after another request, once the clock had caught up with its stamp.
    #[test]
    fn a_request_refused_from_the_future_is_never_admitted_later() {
        let mut gate = ResetGate::new(RUN, 2000 * MS);
        assert!(gate.admit(&request(1, 10 * MS), 10 * MS).is_ok());
        let ahead = request(2, 500 * MS);
        assert!(matches!(
            gate.admit(&ahead, 20 * MS),
            Err(ResetRefusal::FromTheFuture { .. })
        ));
        // Another request moves the last id on; the clock passes the early stamp.
        assert!(gate.admit(&request(1, 10 * MS), 30 * MS).is_err());
        assert_eq!(
            gate.admit(&ahead, 600 * MS),
            Err(ResetRefusal::Duplicate { request_id: 2 })
        );
        // The operator's next request is judged as usual.
        assert!(gate.admit(&request(3, 700 * MS), 700 * MS).is_ok());
    }

    #[test]
    fn an_old_or_future_request_is_refused() {
        let mut gate = ResetGate::new(RUN, 2000 * MS);
        assert_eq!(
            gate.admit(&request(1, 10 * MS), 2010 * MS + 1),
            Err(ResetRefusal::Expired {
                age_ns: 2000 * MS + 1,
                max_age_ns: 2000 * MS
            })
        );
        assert_eq!(
            gate.admit(&request(2, 10 * MS), 9 * MS),
            Err(ResetRefusal::FromTheFuture { ahead_ns: MS })
        );
    }

    #[test]
    fn another_run_id_zero_and_duplicates_are_refused() {
        let mut gate = ResetGate::new(RUN, 2000 * MS);
        let mut other = request(1, 0);
        other.run_id = RUN + 1;
        assert_eq!(
            gate.admit(&other, 0),
            Err(ResetRefusal::OtherRun {
                asked: RUN + 1,
                current: RUN
            })
        );
        assert_eq!(gate.admit(&request(0, 0), 0), Err(ResetRefusal::Invalid));
        assert_eq!(gate.admit(&request(5, 0), 0), Ok(ResetKind::Reset));
        assert_eq!(
            gate.admit(&request(5, 0), 0),
            Err(ResetRefusal::Duplicate { request_id: 5 })
        );
        // A refused request counts as handled too.
        assert_eq!(
            gate.admit(&request(6, 0), 3000 * MS).unwrap_err().result(),
            ResetResult::Expired
        );
        assert_eq!(
            gate.admit(&request(6, 3000 * MS), 3000 * MS),
            Err(ResetRefusal::Duplicate { request_id: 6 })
        );
    }

    #[test]
    fn a_request_of_another_wire_version_is_refused() {
        let mut gate = ResetGate::new(RUN, 2000 * MS);
        let mut old = request(1, 10 * MS);
        old.version = 1;
        assert_eq!(
            gate.admit(&old, 10 * MS),
            Err(ResetRefusal::WrongVersion {
                found: 1,
                expected: WIRE_VERSION
            })
        );
        assert_eq!(
            gate.admit(&request(2, 10 * MS), 10 * MS),
            Ok(ResetKind::Reset)
        );
    }

    #[test]
    fn refusals_map_to_their_wire_codes() {
        assert_eq!(
            ResetRefusal::CausePersists { cause: Cause::TILT }.result(),
            ResetResult::CausePersists
        );
        assert_eq!(
            ResetRefusal::CausePersists { cause: Cause::TILT }.cause(),
            Cause::TILT
        );
        assert_eq!(
            ResetRefusal::StaleStop {
                asked: 1,
                current: 2
            }
            .result(),
            ResetResult::StaleStop
        );
        assert_eq!(ResetRefusal::AwaitingInput.cause(), Cause::NONE);
    }

    #[test]
    fn a_request_of_an_unknown_kind_is_refused_and_a_start_is_admitted_as_one() {
        let mut gate = ResetGate::new(RUN, 2000 * MS);
        let mut r = request(1, 10 * MS);
        r.kind = 0;
        assert_eq!(
            gate.admit(&r, 10 * MS),
            Err(ResetRefusal::UnknownKind { kind: 0 })
        );
        let start = ResetRequest::of_kind(ResetKind::Start, 2, RUN, 1, 10 * MS);
        assert_eq!(gate.admit(&start, 10 * MS), Ok(ResetKind::Start));
    }
}
