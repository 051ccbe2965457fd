//! Escalation: immediate up, one level at a time down after a hold, EmergencyStop latched.

use crate::units::ms_to_ns;
use crate::{Cause, EscalationConfig, Level};

/// A level requested on one tick and the causes of the sources that requested it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Request {
    /// The most severe level any source requests.
    pub level: Level,
    /// The causes of the sources requesting exactly `level` (empty at Nominal).
    pub cause: Cause,
}

/// Why [`Escalation::reset`] (and [`crate::Policy::reset`]) refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum ResetError {
    /// There is no emergency stop to reset.
    #[error("reset refused: the level is {level}, not a latched emergency_stop")]
    NotLatched {
        /// The current level.
        level: Level,
    },
    /// A source still requests EmergencyStop; the reset would latch again at once.
    #[error("reset refused: the emergency stop's cause persists ({cause})")]
    CausePersists {
        /// The causes still requesting EmergencyStop.
        cause: Cause,
    },
}

/// The escalation state machine.
///
/// - A request above the current level takes effect at once, skipping levels if need be; the
///   cause and the causing sample's sequence number are recorded.
/// - A request at the current level adds its causes.
/// - A request below the current level steps down one level once it has stayed below for the
///   level's hold time (`warning_hold_ms`, `slow_down_hold_ms`); each step restarts the hold.
/// - EmergencyStop latches: no request lowers it. [`Escalation::reset`] releases it to SlowDown
///   (from where the holds apply) unless a source still requests EmergencyStop.
#[derive(Debug, Clone)]
pub struct Escalation {
    /// Hold time per level (ns), indexed by `Level as usize`; EmergencyStop never times out.
    hold_ns: [u64; 4],
    level: Level,
    cause: Cause,
    cause_seq: u64,
    /// Since when the request has been below the current level.
    below_since_ns: Option<u64>,
}

impl Escalation {
    /// An escalation at Nominal, from a validated configuration.
    pub fn new(config: &EscalationConfig) -> Escalation {
        Escalation {
            hold_ns: [
                0,
                ms_to_ns(config.warning_hold_ms),
                ms_to_ns(config.slow_down_hold_ms),
                u64::MAX,
            ],
            level: Level::Nominal,
            cause: Cause::NONE,
            cause_seq: 0,
            below_since_ns: None,
        }
    }

    /// The current level.
    #[inline]
    pub fn level(&self) -> Level {
        self.level
    }

    /// Why the current level holds (the causes that raised it, or that requested it since).
    #[inline]
    pub fn cause(&self) -> Cause {
        self.cause
    }

    /// Sequence number of the sample at which the current level was raised.
    #[inline]
    pub fn cause_seq(&self) -> u64 {
        self.cause_seq
    }

    /// True while EmergencyStop is latched.
    #[inline]
    pub fn is_latched(&self) -> bool {
        self.level == Level::EmergencyStop
    }

    /// Apply one tick's request at `now_ns`; `seq` is the sample of this tick (or the last one
    /// seen, on a tick without a sample). Returns the new level.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn update(&mut self, now_ns: u64, request: Request, seq: u64) -> Level {
        if request.level > self.level {
            self.level = request.level;
            self.cause = request.cause;
            self.cause_seq = seq;
            self.below_since_ns = None;
        } else if request.level == self.level {
            self.cause |= request.cause;
            self.below_since_ns = None;
        } else if !self.is_latched() {
            let since = *self.below_since_ns.get_or_insert(now_ns);
            if now_ns.saturating_sub(since) >= self.hold_ns[self.level as usize] {
                self.step_down(now_ns, request);
            }
        }
        self.level
    }

    fn step_down(&mut self, now_ns: u64, request: Request) {
        self.level = self.level.step_down();
        if self.level == Level::Nominal {
            self.cause = Cause::NONE;
            self.below_since_ns = None;
        } else if request.level == self.level {
            // The level now matches what is still requested: that is its cause now.
            self.cause = request.cause;
            self.below_since_ns = None;
        } else {
            // Still above the request: hold this level afresh, keeping the old cause.
            self.below_since_ns = Some(now_ns);
        }
    }

    /// Release a latched EmergencyStop to SlowDown at `now_ns`, given the request as it stands.
    ///
    /// # Errors
    /// [`ResetError::NotLatched`] below EmergencyStop; [`ResetError::CausePersists`] while the
    /// request is still EmergencyStop.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn reset(&mut self, now_ns: u64, request: Request) -> Result<(), ResetError> {
        if !self.is_latched() {
            return Err(ResetError::NotLatched { level: self.level });
        }
        if request.level == Level::EmergencyStop {
            return Err(ResetError::CausePersists {
                cause: request.cause,
            });
        }
        self.level = Level::SlowDown;
        if request.level == Level::SlowDown {
            self.cause = request.cause;
            self.below_since_ns = None;
        } else {
            self.below_since_ns = Some(now_ns);
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn escalation() -> Escalation {
        // Holds: Warning 1000 ms, SlowDown 2000 ms.
        Escalation::new(&EscalationConfig::default())
    }

    fn req(level: Level, cause: Cause) -> Request {
        Request { level, cause }
    }

    const NOMINAL: Request = Request {
        level: Level::Nominal,
        cause: Cause::NONE,
    };

    #[test]
    fn escalates_at_once_and_may_skip_levels() {
        let mut e = escalation();
        assert_eq!(
            e.update(0, req(Level::SlowDown, Cause::TILT), 7),
            Level::SlowDown
        );
        assert_eq!(e.cause(), Cause::TILT);
        assert_eq!(e.cause_seq(), 7);
        assert_eq!(
            e.update(MS, req(Level::EmergencyStop, Cause::STALE_INPUT), 8),
            Level::EmergencyStop
        );
        assert_eq!(e.cause(), Cause::STALE_INPUT);
        assert_eq!(e.cause_seq(), 8);
    }

    #[test]
    fn same_level_requests_add_causes_but_keep_the_first_sequence() {
        let mut e = escalation();
        e.update(0, req(Level::Warning, Cause::ACCEL_X), 1);
        e.update(MS, req(Level::Warning, Cause::TILT), 2);
        assert_eq!(e.cause(), Cause::ACCEL_X | Cause::TILT);
        assert_eq!(e.cause_seq(), 1);
    }

    #[test]
    fn steps_down_one_level_per_hold() {
        let mut e = escalation();
        e.update(0, req(Level::SlowDown, Cause::GYRO_Y), 1);
        // Request drops at 10 ms; SlowDown holds 2000 ms from then.
        assert_eq!(e.update(10 * MS, NOMINAL, 2), Level::SlowDown);
        assert_eq!(e.update(2009 * MS, NOMINAL, 3), Level::SlowDown);
        assert_eq!(e.update(2010 * MS, NOMINAL, 4), Level::Warning);
        assert_eq!(e.cause(), Cause::GYRO_Y, "the cause of the episode is kept");
        // Warning holds 1000 ms from the step.
        assert_eq!(e.update(3009 * MS, NOMINAL, 5), Level::Warning);
        assert_eq!(e.update(3010 * MS, NOMINAL, 6), Level::Nominal);
        assert_eq!(e.cause(), Cause::NONE);
    }

    #[test]
    fn a_renewed_request_restarts_the_hold() {
        let mut e = escalation();
        e.update(0, req(Level::Warning, Cause::TILT), 1);
        e.update(10 * MS, NOMINAL, 2);
        e.update(900 * MS, req(Level::Warning, Cause::TILT), 3);
        assert_eq!(e.update(1500 * MS, NOMINAL, 4), Level::Warning);
        assert_eq!(e.update(2499 * MS, NOMINAL, 5), Level::Warning);
        assert_eq!(e.update(2500 * MS, NOMINAL, 6), Level::Nominal);
    }

    #[test]
    fn stepping_onto_a_still_requested_level_takes_its_cause() {
        let mut e = escalation();
        e.update(0, req(Level::SlowDown, Cause::OVERRUN), 1);
        let warning = req(Level::Warning, Cause::WINDOW_REFILLING);
        e.update(MS, warning, 2);
        assert_eq!(e.update(2001 * MS, warning, 3), Level::Warning);
        assert_eq!(e.cause(), Cause::WINDOW_REFILLING);
        // And it stays while requested, however long.
        assert_eq!(e.update(100_000 * MS, warning, 4), Level::Warning);
    }

    #[test]
    fn emergency_stop_latches() {
        let mut e = escalation();
        e.update(0, req(Level::EmergencyStop, Cause::TILT), 1);
        for t in 1..100u64 {
            assert_eq!(e.update(t * 1000 * MS, NOMINAL, t), Level::EmergencyStop);
        }
        assert_eq!(e.cause(), Cause::TILT);
        assert_eq!(e.cause_seq(), 1);
    }

    #[test]
    fn reset_is_refused_while_the_cause_persists() {
        let mut e = escalation();
        e.update(0, req(Level::EmergencyStop, Cause::TILT), 1);
        assert_eq!(
            e.reset(MS, req(Level::EmergencyStop, Cause::TILT)),
            Err(ResetError::CausePersists { cause: Cause::TILT })
        );
        assert!(e.is_latched());
    }

    #[test]
    fn reset_releases_to_slow_down_then_holds_apply() {
        let mut e = escalation();
        e.update(0, req(Level::EmergencyStop, Cause::TILT), 1);
        e.reset(100 * MS, NOMINAL).unwrap();
        assert_eq!(e.level(), Level::SlowDown);
        assert_eq!(e.update(2099 * MS, NOMINAL, 2), Level::SlowDown);
        assert_eq!(e.update(2100 * MS, NOMINAL, 3), Level::Warning);
    }

    #[test]
    fn reset_below_emergency_stop_is_refused() {
        let mut e = escalation();
        e.update(0, req(Level::SlowDown, Cause::TILT), 1);
        assert_eq!(
            e.reset(MS, NOMINAL),
            Err(ResetError::NotLatched {
                level: Level::SlowDown
            })
        );
    }

    #[test]
    fn zero_holds_step_down_one_level_per_tick() {
        let mut e = Escalation::new(&EscalationConfig {
            warning_hold_ms: 0.0,
            slow_down_hold_ms: 0.0,
            ..EscalationConfig::default()
        });
        e.update(0, req(Level::SlowDown, Cause::TILT), 1);
        assert_eq!(e.update(1, NOMINAL, 2), Level::Warning);
        assert_eq!(e.update(2, NOMINAL, 3), Level::Nominal);
    }
}
