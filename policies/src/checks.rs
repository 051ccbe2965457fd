//! The validation vocabulary every config shares: [`ConfigError`], the range checks, and the
//! limits of durations, thresholds and lengths. A leaf: it depends on nothing in the crate, so
//! each config can live beside its type (`TiltConfig` in `tilt`, `StabilityConfig` in
//! `stability`, `DebounceConfig` in `debounce`) without a cycle through `config`.

/// A configuration value outside its allowed range, or a file that does not parse.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The TOML text does not parse, has an unknown key or a value of the wrong type; the message
    /// names the line and the key.
    #[error("cannot parse the policy TOML: {message}")]
    Parse {
        /// The parser's message (line, column, key).
        message: String,
    },
    /// The text does not end with a newline: a file cut short. A cut inside the last value
    /// can leave a shorter value that still parses (`= 300.0` cut to `= 3`), which no
    /// completeness check can see; every editor and `to_toml_string` end a file with one.
    #[error(
        "the policy does not end with a newline: the file looks cut short (its last line \
         reads {last_line:?}); a cut inside the last value would silently change it"
    )]
    Truncated {
        /// The last line as read.
        last_line: String,
    },
    /// A file without `extends = "defaults"` lacks keys: a safety policy names every key, so
    /// a truncated file is refused rather than silently completed with defaults.
    #[error(
        "policy is incomplete: missing {} (name every key, or start the file with \
         `extends = \"defaults\"` to take the defaults for the keys it leaves out)",
        keys.iter().map(|k| format!("`{k}`")).collect::<Vec<_>>().join(", ")
    )]
    MissingKeys {
        /// Every missing dotted key, sorted.
        keys: Vec<String>,
    },
    /// A key that no policy has (a typo, or a table at the wrong level).
    #[error("policy config has unknown key `{key}`")]
    UnknownKey {
        /// The dotted key, e.g. `tilt.track`.
        key: String,
    },
    /// An array with more or fewer elements than the key has.
    #[error("policy config `{key}` has {found} elements, expected {expected}")]
    ArrayLength {
        /// The dotted key, e.g. `detector.mse_threshold`.
        key: String,
        /// Elements the key has (one per axis).
        expected: usize,
        /// Elements found.
        found: usize,
    },
    /// `extends` names something other than `"defaults"`.
    #[error("policy config `extends` = {found}: the only base is \"defaults\"")]
    Extends {
        /// The value found, as TOML.
        found: String,
    },
    /// No tip-over source can request EmergencyStop, and the file does not say that this is
    /// meant (`allow_no_stop = true`).
    #[error(
        "policy can never stop for a tip-over: the tilt guard is disabled (`tilt.enabled`) and \
         the learned detector's stop is disabled (`detector.emergency_stop.enabled`) or needs \
         the tilt guard (`fusion.learned_stop_needs_tilt`); set `allow_no_stop = true` if \
         that is meant"
    )]
    NoTipOverStop,
    /// A key holds a value outside its allowed range.
    #[error("policy config `{key}` = {value} is out of range: allowed {allowed}")]
    OutOfRange {
        /// The dotted key, e.g. `detector.warning.n_ticks` or `detector.mse_threshold[3]`.
        key: String,
        /// The value found.
        value: f64,
        /// The allowed range, in words and numbers.
        allowed: String,
    },
}

impl From<toml::de::Error> for ConfigError {
    fn from(error: toml::de::Error) -> ConfigError {
        ConfigError::Parse {
            message: error.to_string(),
        }
    }
}

pub(crate) fn out_of_range(
    key: impl Into<String>,
    value: f64,
    allowed: impl Into<String>,
) -> ConfigError {
    ConfigError::OutOfRange {
        key: key.into(),
        value,
        allowed: allowed.into(),
    }
}

/// `lo <= value <= hi` (and finite).
pub(crate) fn check_closed(key: &str, value: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
    if value.is_finite() && value >= lo && value <= hi {
        Ok(())
    } else {
        Err(out_of_range(key, value, format!("{lo} <= x <= {hi}")))
    }
}

pub(crate) fn check_count(key: &str, value: u32, lo: u32, hi: u32) -> Result<(), ConfigError> {
    if (lo..=hi).contains(&value) {
        Ok(())
    } else {
        Err(out_of_range(key, f64::from(value), format!("{lo} to {hi}")))
    }
}

/// The longest duration any `_ms` key accepts: one hour. Longer holds or deadlines are typos.
pub(crate) const MAX_DURATION_MS: f64 = 3_600_000.0;

// The smallest value of each key that must be positive. `0 < x` alone let 1e-300 through,
// which is 0 in f32 (or 0 ns): a severity or threshold of 1e-300 made every axis vote on
// every tick, a deadline of 1e-300 ms was stale on every tick. Each minimum is far below any
// sensible setting and far above where f32 (normal from 1.2e-38) or the nanosecond clock
// lose it.

/// Smallest positive duration (ms): 1 us, 1000 ns after conversion.
pub(crate) const MIN_DURATION_MS: f64 = 1.0e-3;
/// Smallest MSE or MAE threshold (normalised units), as for a model file's thresholds.
pub(crate) const MIN_THRESHOLD: f64 = 1.0e-6;
/// Smallest positive ratio, fraction, sensor range or length (1, m/s^2, rad/s, m).
pub(crate) const MIN_POSITIVE: f64 = 1.0e-3;
