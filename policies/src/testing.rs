//! Configurations for tests (feature `testing`, and this crate's own unit tests): the values the
//! mechanics tests are written against, not the shipped defaults. The defaults are the measured
//! policy, whose learned-detector ladder needs 12 of 20 forecasts and whose tilt margins sit
//! 1 deg apart; a test of debounce, escalation or fusion mechanics reads better with a ladder
//! that answers in two to five forecasts and the round tip angle of a 0.5 m track under a
//! 0.25 m centre of mass (45 deg sideways), margins 20, 14 and 8 deg.

use crate::{
    DebounceConfig, DetectorConfig, FusionConfig, Level, PolicyConfig, StabilityConfig, TiltConfig,
};
use tipguard_wire::ImuSample;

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

/// The default policy with a stale deadline of `stale_after_ms` (process tests use >= 1 s:
/// these VMs stall for up to 120 ms), and a detector that only warns: the golden test model
/// has the paper's shape but was not trained on this motion, so its residuals are large
/// everywhere; the tilt guard, the sample guard and the stale deadline decide the stops.
pub fn warning_detector_policy_toml(stale_after_ms: f64) -> String {
    format!(
        "extends = \"defaults\"\n[sample_guard]\nstale_after_ms = {stale_after_ms:.1}\n\
         [detector.slow_down]\nenabled = false\n\
         [detector.emergency_stop]\nenabled = false\n"
    )
}

/// [`warning_detector_policy_toml`], parsed.
pub fn warning_detector_policy(stale_after_ms: f64) -> PolicyConfig {
    PolicyConfig::from_toml_str(&warning_detector_policy_toml(stale_after_ms))
        .expect("the test policy parses")
}

/// A deterministic xorshift noise source, `amplitude` peak to peak.
pub fn noise(seed: u64, amplitude: f32) -> impl FnMut() -> f32 {
    let mut state = seed | 1;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * amplitude
    }
}

/// A deterministic 100 Hz stream: level rover at rest with LSB-sized noise, and with
/// `events` a NaN sample at 400, a lost sample at 700 and a roll from 0 to 50 degrees
/// (beyond the 45 degree static tip angle of [`round_tilt`] and the defaults) between 1000
/// and 1150, held after.
pub fn event_stream(n: u64, events: bool) -> Vec<ImuSample> {
    let mut noise = noise(0x2545_F491_4F6C_DD1D, 0.02);
    let mut out = Vec::new();
    let mut seq = 0u64;
    for i in 0..n {
        if events && i == 700 {
            seq += 1; // one sample lost
        }
        let mut values = [
            noise(),
            noise(),
            9.81 + noise(),
            noise() * 0.1,
            noise() * 0.1,
            noise() * 0.1,
        ];
        if events && i >= 1000 {
            let max_rad = 50f32.to_radians();
            let rate_radps = max_rad / 1.5;
            let roll = (rate_radps * (i - 1000) as f32 * 0.01).min(max_rad);
            values[1] += 9.81 * roll.sin();
            values[2] += 9.81 * roll.cos() - 9.81;
            if i < 1150 {
                values[3] += rate_radps;
            }
        }
        if events && i == 400 {
            values[4] = f32::NAN;
        }
        out.push(ImuSample {
            seq,
            stamp_ns: seq * 10_000_000,
            values,
        });
        seq += 1;
    }
    out
}
