//! The severity ladder the supervisor commands.

use core::fmt;

use serde::{Deserialize, Serialize};

/// Severity of the safety command, ordered `Nominal < Warning < SlowDown < EmergencyStop`.
///
/// The discriminants are a stable wire format: the ipc crate stores the level as a `u8` with
/// exactly these values, so they never change.
///
/// | value | level           | speed scale                         |
/// |-------|-----------------|-------------------------------------|
/// | 0     | `Nominal`       | 1.0                                 |
/// | 1     | `Warning`       | 1.0 (operators and logs are told)   |
/// | 2     | `SlowDown`      | `escalation.slow_down_speed_scale`  |
/// | 3     | `EmergencyStop` | 0.0; latched until an explicit reset, unless every cause is protective (a stall's `STALE_INPUT`, `RESTART`, no input yet): then held while the cause lasts |
///
/// In TOML a level is written in snake case: `"nominal"`, `"warning"`, `"slow_down"`,
/// `"emergency_stop"`.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Default, Serialize, Deserialize,
)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Level {
    /// Normal driving.
    #[default]
    Nominal = 0,
    /// Something is unusual; drive on, tell the operator.
    Warning = 1,
    /// Drive slower: the speed is scaled by the configured slow-down factor.
    SlowDown = 2,
    /// Stop now; stay stopped until an explicit reset, or, for a protective stop only (every
    /// cause protective), until its cause ends.
    EmergencyStop = 3,
}

impl Level {
    /// All levels, in severity order.
    pub const ALL: [Level; 4] = [
        Level::Nominal,
        Level::Warning,
        Level::SlowDown,
        Level::EmergencyStop,
    ];

    /// The stable wire value (0 to 3).
    #[inline]
    pub const fn as_u8(self) -> u8 {
        self as u8
    }

    /// The level of a wire value, or `None` for a value above 3.
    #[inline]
    pub const fn from_u8(value: u8) -> Option<Level> {
        match value {
            0 => Some(Level::Nominal),
            1 => Some(Level::Warning),
            2 => Some(Level::SlowDown),
            3 => Some(Level::EmergencyStop),
            _ => None,
        }
    }

    /// One level less severe; `Nominal` stays `Nominal`.
    #[inline]
    pub const fn step_down(self) -> Level {
        match self {
            Level::Nominal | Level::Warning => Level::Nominal,
            Level::SlowDown => Level::Warning,
            Level::EmergencyStop => Level::SlowDown,
        }
    }

    /// The snake-case name used in TOML and logs.
    pub const fn name(self) -> &'static str {
        match self {
            Level::Nominal => "nominal",
            Level::Warning => "warning",
            Level::SlowDown => "slow_down",
            Level::EmergencyStop => "emergency_stop",
        }
    }
}

impl From<Level> for u8 {
    #[inline]
    fn from(level: Level) -> u8 {
        level.as_u8()
    }
}

/// A wire value that is not a [`Level`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("level value {value} is not a level: allowed 0 (nominal) to 3 (emergency_stop)")]
pub struct InvalidLevel {
    /// The value that was read.
    pub value: u8,
}

impl TryFrom<u8> for Level {
    type Error = InvalidLevel;

    fn try_from(value: u8) -> Result<Level, InvalidLevel> {
        Level::from_u8(value).ok_or(InvalidLevel { value })
    }
}

impl fmt::Display for Level {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wire_values_are_stable() {
        assert_eq!(Level::Nominal.as_u8(), 0);
        assert_eq!(Level::Warning.as_u8(), 1);
        assert_eq!(Level::SlowDown.as_u8(), 2);
        assert_eq!(Level::EmergencyStop.as_u8(), 3);
        for level in Level::ALL {
            assert_eq!(Level::try_from(level.as_u8()), Ok(level));
        }
        assert_eq!(Level::try_from(4), Err(InvalidLevel { value: 4 }));
    }

    #[test]
    fn severity_is_ordered() {
        assert!(Level::Nominal < Level::Warning);
        assert!(Level::Warning < Level::SlowDown);
        assert!(Level::SlowDown < Level::EmergencyStop);
    }

    #[test]
    fn step_down_goes_one_level() {
        assert_eq!(Level::EmergencyStop.step_down(), Level::SlowDown);
        assert_eq!(Level::SlowDown.step_down(), Level::Warning);
        assert_eq!(Level::Warning.step_down(), Level::Nominal);
        assert_eq!(Level::Nominal.step_down(), Level::Nominal);
    }
}
