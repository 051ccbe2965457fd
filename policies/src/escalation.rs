//! Escalation: immediate up, one level at a time down after a hold, EmergencyStop latched.

use serde::{Deserialize, Serialize};

use crate::checks::{MAX_DURATION_MS, check_closed};
use crate::units::ms_to_ns;
use crate::{Cause, ConfigError, Level};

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
/// - A *protective* stop does not latch: an EmergencyStop requested only for causes in the
///   protective set (given at construction; the policy puts `STALE_INPUT` there unless
///   `sample_guard.stale_latches`) steps down to SlowDown on the first tick its request falls
///   below EmergencyStop, and the holds apply from there (IEC 60204-1 stop category 1: stop,
///   resume once the cause has cleared). Any other stop cause joining it latches it.
#[derive(Debug, Clone)]
pub struct Escalation {
    /// Hold time per level (ns), indexed by `Level as usize`; EmergencyStop never times out.
    hold_ns: [u64; 4],
    /// Causes whose EmergencyStop alone does not latch.
    protective: Cause,
    /// At EmergencyStop: whether it is latched (false for a protective stop).
    latched: bool,
    level: Level,
    cause: Cause,
    cause_seq: u64,
    /// Since when the request has been below the current level.
    below_since_ns: Option<u64>,
}

impl Escalation {
    /// An escalation at Nominal, from a validated configuration; an EmergencyStop requested
    /// only for `protective` causes does not latch.
    pub fn new(config: &EscalationConfig, protective: Cause) -> Escalation {
        Escalation {
            hold_ns: [
                0,
                ms_to_ns(config.warning_hold_ms),
                ms_to_ns(config.slow_down_hold_ms),
                u64::MAX,
            ],
            protective,
            latched: false,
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

    /// True while EmergencyStop is latched (false at a protective stop).
    #[inline]
    pub fn is_latched(&self) -> bool {
        self.level == Level::EmergencyStop && self.latched
    }

    /// Starts latched at EmergencyStop for `cause` (a stop restored from the durable latch
    /// store at start, before any sample: its causing sample is 0).
    pub fn restore_latch(&mut self, cause: Cause) {
        self.level = Level::EmergencyStop;
        self.latched = true;
        self.cause = cause;
        self.cause_seq = 0;
        self.below_since_ns = None;
    }

    /// Whether an EmergencyStop for `cause` latches: any cause outside the protective set
    /// (and a stop with no cause at all) does.
    #[inline]
    fn latches(&self, cause: Cause) -> bool {
        cause.is_empty() || !cause.without(self.protective).is_empty()
    }

    /// Apply one tick's request at `now_ns`; `seq` is the sample of this tick (or the last one
    /// seen, on a tick without a sample). Returns the new level.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn update(&mut self, now_ns: u64, request: Request, seq: u64) -> Level {
        let stop = request.level == Level::EmergencyStop;
        if request.level > self.level {
            self.level = request.level;
            self.cause = request.cause;
            self.cause_seq = seq;
            self.below_since_ns = None;
            self.latched = stop && self.latches(request.cause);
        } else if request.level == self.level {
            self.cause |= request.cause;
            self.below_since_ns = None;
            self.latched |= stop && self.latches(request.cause);
        } else if self.level == Level::EmergencyStop {
            if !self.latched {
                // A protective stop whose cause has cleared: to SlowDown, holds from there.
                self.step_down(now_ns, request);
            }
        } else {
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
        self.latched = false;
        if request.level == Level::SlowDown {
            self.cause = request.cause;
            self.below_since_ns = None;
        } else {
            self.below_since_ns = Some(now_ns);
        }
        Ok(())
    }
}

/// `[escalation]`: how long a level holds before it steps down, and the slow-down speed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EscalationConfig {
    /// Speed scale commanded at SlowDown (dimensionless, 0 to 1).
    pub slow_down_speed_scale: f64,
    /// Time the request must stay below Warning before Warning steps down to Nominal (ms).
    pub warning_hold_ms: f64,
    /// Time the request must stay below SlowDown before SlowDown steps down to Warning (ms).
    pub slow_down_hold_ms: f64,
}

impl Default for EscalationConfig {
    fn default() -> EscalationConfig {
        EscalationConfig {
            slow_down_speed_scale: 0.5,
            warning_hold_ms: 1000.0,
            slow_down_hold_ms: 2000.0,
        }
    }
}

impl EscalationConfig {
    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        check_closed(
            "escalation.slow_down_speed_scale",
            self.slow_down_speed_scale,
            0.0,
            1.0,
        )?;
        check_closed(
            "escalation.warning_hold_ms",
            self.warning_hold_ms,
            0.0,
            MAX_DURATION_MS,
        )?;
        check_closed(
            "escalation.slow_down_hold_ms",
            self.slow_down_hold_ms,
            0.0,
            MAX_DURATION_MS,
        )?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;

    fn escalation() -> Escalation {
        // Holds: Warning 1000 ms, SlowDown 2000 ms.
        Escalation::new(&EscalationConfig::default(), Cause::NONE)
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
        let mut e = Escalation::new(
            &EscalationConfig {
                warning_hold_ms: 0.0,
                slow_down_hold_ms: 0.0,
                ..EscalationConfig::default()
            },
            Cause::NONE,
        );
        e.update(0, req(Level::SlowDown, Cause::TILT), 1);
        assert_eq!(e.update(1, NOMINAL, 2), Level::Warning);
        assert_eq!(e.update(2, NOMINAL, 3), Level::Nominal);
    }

    fn protective() -> Escalation {
        Escalation::new(&EscalationConfig::default(), Cause::STALE_INPUT)
    }

    #[test]
    fn a_protective_stop_clears_to_slow_down_when_its_cause_clears() {
        let mut e = protective();
        e.update(0, req(Level::EmergencyStop, Cause::STALE_INPUT), 1);
        assert_eq!(e.level(), Level::EmergencyStop);
        assert!(!e.is_latched());
        // Held while requested, however long.
        for t in 1..100 {
            let level = e.update(
                t * 100 * MS,
                req(Level::EmergencyStop, Cause::STALE_INPUT),
                2,
            );
            assert_eq!(level, Level::EmergencyStop);
        }
        // Not something to reset: there is no latch.
        assert_eq!(
            e.reset(10_000 * MS, NOMINAL),
            Err(ResetError::NotLatched {
                level: Level::EmergencyStop
            })
        );
        // The first tick without the request: SlowDown, then the holds as for any SlowDown.
        assert_eq!(e.update(10_001 * MS, NOMINAL, 3), Level::SlowDown);
        assert_eq!(e.update(12_000 * MS, NOMINAL, 4), Level::SlowDown);
        assert_eq!(e.update(12_001 * MS, NOMINAL, 5), Level::Warning);
    }

    #[test]
    fn another_stop_cause_latches_a_protective_stop() {
        // Joining while stopped.
        let mut e = protective();
        e.update(0, req(Level::EmergencyStop, Cause::STALE_INPUT), 1);
        e.update(MS, req(Level::EmergencyStop, Cause::TILT), 2);
        assert!(e.is_latched());
        assert_eq!(e.update(2 * MS, NOMINAL, 3), Level::EmergencyStop);
        // Together from the start.
        let mut e = protective();
        e.update(
            0,
            req(Level::EmergencyStop, Cause::STALE_INPUT | Cause::NON_FINITE),
            1,
        );
        assert!(e.is_latched());
        assert_eq!(e.update(MS, NOMINAL, 2), Level::EmergencyStop);
        // A stop with no cause named latches (fail safe).
        let mut e = protective();
        e.update(0, req(Level::EmergencyStop, Cause::NONE), 1);
        assert!(e.is_latched());
        // And without the protective set, a stale stop latches as any other.
        let mut e = escalation();
        e.update(0, req(Level::EmergencyStop, Cause::STALE_INPUT), 1);
        assert!(e.is_latched());
        assert_eq!(e.update(MS, NOMINAL, 2), Level::EmergencyStop);
    }
}
