//! The value parsers of every numeric flag, one per kind of flag: a bad value is a clap usage
//! error (exit code 2, naming the flag and the allowed range), never a panic further on
//! (`Duration::from_secs_f64(1e30)` panics, `u64::MAX * 1_000_000` overflows).
//!
//! | kind | parser | allowed | used by |
//! |------|--------|---------|---------|
//! | seconds | [`seconds`] | 0 to 86,400 s (a day), finite | `--linger-s`, `--max-seconds`, `--pre-onset-s`, `--post-episode-s`, `--settle-s` |
//! | timeout | [`timeout_s`] | 0.001 to 86,400 s | `reset --timeout-s` |
//! | speed factor | [`speed_factor`] | 0 to 1e6 times real time (0: as fast as possible) | `replay --speed`, `demo --speed` |
//! | probability | [`probability`] | 0 to 1 | `--drop-rate`, `--dropout`, `--validation-fraction`, `--test-fraction`, `--quantile` |
//! | milliseconds | [`milliseconds`] | 0 to 60,000 ms | `replay --jitter-ms` |
//! | interval | [`interval_ms`] | 1 to 3,600,000 ms (an hour), integer | `controller --period-ms` (and `--deadline-ms`, capped at 2000 ms) |
//! | speed | [`speed_mps`] | 0 to 100 m/s | `controller --speed-mps` |
//! | learning rate | [`learning_rate`] | 1e-9 to 1 | `train --lr` |
//! | threads | [`threads`] | 1 to 64 (`train`: 1 or 2, checked by the trainer) | `--threads` |
//! | count | [`count`] | 1 to 1e9, integer | `train --step`, `--epochs`, `--batch-size`, `--calibration-step` |
//! | patience | [`patience`] | 0 to 1e9, integer | `train --patience` |
//! | model sizes | [`input_len`], [`output_len`], [`hidden`] | the model file's `limits` | `train` |
//!
//! Seeds, sample indices and stop ids take any `u64`/`usize`: no value of them can panic. The
//! supervisor's own flags (`supervise`, and the lean `tipguard-supervisor`) are parsed by
//! `tipguard_supervisor::args::SupervisorArgs`, with their ranges there.

use std::fmt::Display;
use std::str::FromStr;

use tipguard_lstm_kernel::limits;

/// A finite `f64` in `[lo, hi]`.
fn real_in(text: &str, lo: f64, hi: f64, unit: &str) -> Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a number"))?;
    if value.is_finite() && (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(format!(
            "{} is out of range: allowed {lo} to {hi}{unit}",
            text.trim()
        ))
    }
}

/// An integer in `[lo, hi]`.
fn integer_in<T>(text: &str, lo: T, hi: T) -> Result<T, String>
where
    T: FromStr + PartialOrd + Display + Copy,
{
    let value: T = text
        .trim()
        .parse()
        .map_err(|_| format!("{text:?} is not a whole number from {lo} to {hi}"))?;
    if (lo..=hi).contains(&value) {
        Ok(value)
    } else {
        Err(format!("{value} is out of range: allowed {lo} to {hi}"))
    }
}

/// Seconds, 0 to a day.
pub fn seconds(text: &str) -> Result<f64, String> {
    real_in(text, 0.0, 86_400.0, " s")
}

/// A timeout in seconds, 1 ms to a day.
pub fn timeout_s(text: &str) -> Result<f64, String> {
    real_in(text, 0.001, 86_400.0, " s")
}

/// Times real time, 0 (as fast as possible) to 1e6.
pub fn speed_factor(text: &str) -> Result<f64, String> {
    real_in(text, 0.0, 1.0e6, "")
}

/// A probability or fraction, 0 to 1.
pub fn probability(text: &str) -> Result<f64, String> {
    real_in(text, 0.0, 1.0, "")
}

/// Milliseconds, 0 to a minute.
pub fn milliseconds(text: &str) -> Result<f64, String> {
    real_in(text, 0.0, 60_000.0, " ms")
}

/// A whole number of milliseconds, 1 to an hour.
pub fn interval_ms(text: &str) -> Result<u64, String> {
    integer_in(text, 1, 3_600_000)
}

/// A speed in m/s, 0 to 100.
pub fn speed_mps(text: &str) -> Result<f64, String> {
    real_in(text, 0.0, 100.0, " m/s")
}

/// Adam's learning rate, 1e-9 to 1.
pub fn learning_rate(text: &str) -> Result<f64, String> {
    real_in(text, 1.0e-9, 1.0, "")
}

/// Worker threads, 1 to 64.
pub fn threads(text: &str) -> Result<usize, String> {
    integer_in(text, 1, 64)
}

/// A positive count (steps, epochs, batch size), 1 to 1e9.
pub fn count(text: &str) -> Result<usize, String> {
    integer_in(text, 1, 1_000_000_000)
}

/// Epochs without improvement, 0 to 1e9.
pub fn patience(text: &str) -> Result<usize, String> {
    integer_in(text, 0, 1_000_000_000)
}

/// Input window, samples, within the model file's limits.
pub fn input_len(text: &str) -> Result<usize, String> {
    integer_in(text, limits::INPUT_LEN.0, limits::INPUT_LEN.1)
}

/// Forecast horizon, samples, within the model file's limits.
pub fn output_len(text: &str) -> Result<usize, String> {
    integer_in(text, limits::OUTPUT_LEN.0, limits::OUTPUT_LEN.1)
}

/// LSTM hidden units, within the model file's limits.
pub fn hidden(text: &str) -> Result<usize, String> {
    integer_in(text, limits::HIDDEN.0, limits::HIDDEN.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reals_must_be_finite_and_in_range() {
        assert_eq!(seconds("1.5"), Ok(1.5));
        assert_eq!(seconds("0"), Ok(0.0));
        for bad in ["1e30", "inf", "NaN", "-1", "x", ""] {
            assert!(seconds(bad).is_err(), "{bad}");
        }
        assert_eq!(
            seconds("1e30").unwrap_err(),
            "1e30 is out of range: allowed 0 to 86400 s"
        );
    }

    #[test]
    fn integers_must_be_in_range() {
        assert_eq!(interval_ms("200"), Ok(200));
        assert!(interval_ms("0").is_err());
        assert!(interval_ms("18446744073709551615").is_err());
        assert!(interval_ms("-5").is_err());
        assert_eq!(hidden("256"), Ok(256));
        assert!(hidden("257").is_err());
    }
}
