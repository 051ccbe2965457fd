//! Configurations for tests (feature `testing`, and this crate's own unit tests): the values the
//! mechanics tests are written against, not the shipped defaults. The defaults are the measured
//! policy, whose learned-detector ladder needs 12 of 20 forecasts and whose tilt margins sit
//! 1 deg apart; a test of debounce, escalation or fusion mechanics reads better with a ladder
//! that answers in two to five forecasts and the round tip angle of a 0.5 m track under a
//! 0.25 m centre of mass (45 deg sideways), margins 20, 14 and 8 deg.

use crate::{
    DebounceConfig, DetectorConfig, FusionConfig, Level, PolicyConfig, StabilityConfig, TiltConfig,
};

/// A detector ladder that answers fast: Warning for one axis on 2 of 3 forecasts, SlowDown for
/// two axes on 3 of 4, EmergencyStop for three axes at 1.5x on 3 of 5.
pub fn fast_detector() -> DetectorConfig {
    let level = |k_axes, n_ticks, m_ticks, severity| DebounceConfig {
        enabled: true,
        k_axes,
        n_ticks,
        m_ticks,
        severity,
    };
    DetectorConfig {
        warning: level(1, 2, 3, 1.0),
        slow_down: level(2, 3, 4, 1.0),
        emergency_stop: level(3, 3, 5, 1.5),
        ..DetectorConfig::default()
    }
}

/// The tilt guard of a 45 deg sideways tip angle (track 0.5 m, centre of mass 0.25 m high),
/// margins 20, 14 and 8 deg.
pub fn round_tilt() -> TiltConfig {
    TiltConfig {
        com_height_m: 0.25,
        slow_down_margin_deg: 14.0,
        emergency_stop_margin_deg: 8.0,
        ..TiltConfig::default()
    }
}

/// The stability guard with a 100 ms filter and margins 20, 14 and 8 deg.
pub fn quick_stability() -> StabilityConfig {
    StabilityConfig {
        filter_time_constant_ms: 100.0,
        slow_down_margin_deg: 14.0,
        ..StabilityConfig::default()
    }
}

/// Fusion off: each source requests its own levels.
pub fn no_fusion() -> FusionConfig {
    FusionConfig {
        learned_stop_needs_tilt: Level::Nominal,
        agreement_stop_level: Level::Nominal,
    }
}

/// The defaults with [`fast_detector`], [`round_tilt`], [`quick_stability`] and
/// [`no_fusion`].
pub fn mechanics_policy() -> PolicyConfig {
    PolicyConfig {
        detector: fast_detector(),
        tilt: round_tilt(),
        stability: quick_stability(),
        fusion: no_fusion(),
        ..PolicyConfig::default()
    }
}
