//! The policy configuration: TOML through serde, validated once at construction. Each guard's
//! section is configured beside its type (`TiltConfig` in `tilt.rs`, `DetectorConfig` in
//! `detector.rs`, ...); this module holds the whole file, its loading and checks, and the
//! policy's own sections (`[fusion]`, `[overrun]`).
//!
//! Every key, its unit, its default and the reason for the default are listed in the crate docs
//! (the table there is the reference); `policy.default.toml` beside the crate's `Cargo.toml` is
//! the same defaults as a file, and a test keeps the two equal.

use serde::{Deserialize, Serialize};

use crate::checks::{ConfigError, out_of_range};
use crate::tilt::TiltConfig;
use crate::{DetectorConfig, EscalationConfig, Level, SampleGuardConfig};

/// The largest policy file [`PolicyConfig::load`] reads: 1 MiB (the commented defaults are
/// under 10 kB).
pub const POLICY_MAX_BYTES: u64 = tipguard_fileio::MIB;

/// Loading a policy file from disk failed.
#[derive(Debug, thiserror::Error)]
pub enum LoadPolicyError {
    /// The file could not be read: missing, not a regular file (a FIFO, a device), or larger
    /// than [`POLICY_MAX_BYTES`].
    #[error("cannot read policy file: {source}")]
    Read {
        /// The file.
        path: std::path::PathBuf,
        /// Why (the message names the path).
        source: tipguard_fileio::ReadFileError,
    },
    /// The file was read but is not a valid policy.
    #[error("policy file {}: {source}", path.display())]
    Invalid {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        source: ConfigError,
    },
}

/// The whole policy configuration.
///
/// A file names every key (a truncated file is refused, not completed with defaults), or says
/// at its top `extends = "defaults"`, and then the keys it leaves out take their defaults and
/// [`PolicyConfig::parse`] lists them. Unknown keys are refused, so a typo is an error and not
/// a silent default.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PolicyConfig {
    /// Accept a policy under which no tip-over source (tilt guard, learned detector) can
    /// request EmergencyStop; loading it then warns ([`PolicyWarning::NoTipOverStop`]).
    pub allow_no_stop: bool,
    /// Sample guard and stale deadline (`[sample_guard]`).
    pub sample_guard: SampleGuardConfig,
    /// Residual detector and its debounce (`[detector]`).
    pub detector: DetectorConfig,
    /// Tilt guard (`[tilt]`).
    pub tilt: TiltConfig,
    /// Dynamic stability guard (`[stability]`; its geometry is `[tilt]`'s).
    pub stability: crate::StabilityConfig,
    /// Whether a stop brings the rover to rest (`[stop_check]`).
    pub stop_check: crate::StopCheckConfig,
    /// Escalation holds and speed scale (`[escalation]`).
    pub escalation: EscalationConfig,
    /// Tick overrun levels (`[overrun]`).
    pub overrun: OverrunConfig,
    /// How the learned detector and the tilt guard combine (`[fusion]`).
    pub fusion: FusionConfig,
}

/// Something a loaded policy allows but the caller should log (the policy crate does not log).
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum PolicyWarning {
    /// `allow_no_stop = true` and no tip-over source can request EmergencyStop: only faults
    /// (stale input, and the sample guard and overruns where configured so) stop the rover.
    #[error(
        "allow_no_stop = true: no tip-over source can request EmergencyStop (tilt guard \
         disabled, learned detector's stop disabled or tied to the tilt guard); only faults \
         and stale input stop the rover"
    )]
    NoTipOverStop,
}

/// A policy as read from a file, with what the caller should report beside it.
#[derive(Debug, Clone, PartialEq)]
pub struct LoadedPolicy {
    /// The effective, validated configuration.
    pub config: PolicyConfig,
    /// The dotted keys that took their default because the file `extends = "defaults"` and
    /// leaves them out (empty for a complete file).
    pub defaulted: Vec<String>,
    /// Warnings to log (see [`PolicyWarning`]).
    pub warnings: Vec<PolicyWarning>,
}

/// The keys that describe the rover itself: the geometry the tilt and stability guards judge
/// by. Their defaults are placeholders of AsguardIV's size class, so a supervisor that runs on
/// them (no policy file, or one that leaves them to the defaults) must say so loudly.
pub const GEOMETRY_KEYS: [&str; 6] = [
    "tilt.track_m",
    "tilt.wheelbase_m",
    "tilt.com_height_m",
    "tilt.com_forward_m",
    "tilt.com_left_m",
    "tilt.imu_rotation_rpy_deg",
];

impl LoadedPolicy {
    /// The rover geometry keys ([`GEOMETRY_KEYS`]) this file left to their placeholder
    /// defaults (empty for a complete file, or one that sets them all).
    pub fn defaulted_geometry(&self) -> Vec<&'static str> {
        GEOMETRY_KEYS
            .into_iter()
            .filter(|k| self.defaulted.iter().any(|d| d == k))
            .collect()
    }
}

impl PolicyConfig {
    /// Parses a TOML document and validates it, reporting the keys that took their default
    /// and any warning to log. Init-time: allocates.
    ///
    /// The file must name every key, unless its top-level `extends = "defaults"` asks for the
    /// defaults of the keys it leaves out. Arrays must have exactly their length. A policy under
    /// which no tip-over source can request EmergencyStop needs `allow_no_stop = true` and
    /// then warns. (That check is here, on files, and not in [`PolicyConfig::validate`]: the
    /// evaluation builds such variants in code on purpose, to score each source alone.)
    ///
    /// # Errors
    /// [`ConfigError::Truncated`] for text that does not end with a newline,
    /// [`ConfigError::Parse`] for malformed TOML or a wrong type, [`ConfigError::UnknownKey`],
    /// [`ConfigError::Extends`], [`ConfigError::ArrayLength`], [`ConfigError::MissingKeys`]
    /// (all of them), [`ConfigError::OutOfRange`] naming the first key out of range,
    /// [`ConfigError::NoTipOverStop`].
    pub fn parse(text: &str) -> Result<LoadedPolicy, ConfigError> {
        if !text.is_empty() && !text.ends_with('\n') {
            let last_line = text.lines().last().unwrap_or_default();
            return Err(ConfigError::Truncated {
                last_line: last_line.chars().take(80).collect(),
            });
        }
        let mut table: toml::Table = toml::from_str(text)?;
        let extends = match table.remove(EXTENDS_KEY) {
            None => false,
            Some(toml::Value::String(base)) if base == EXTENDS_DEFAULTS => true,
            Some(other) => {
                return Err(ConfigError::Extends {
                    found: other.to_string(),
                });
            }
        };
        let defaults = PolicyConfig::default().to_table();
        let mut missing = Vec::new();
        compare_keys(&defaults, &table, "", &mut missing)?;
        if !extends && !missing.is_empty() {
            return Err(ConfigError::MissingKeys { keys: missing });
        }
        let config: PolicyConfig = if extends {
            fill_defaults(&mut table, &defaults);
            toml::Value::Table(table).try_into()?
        } else {
            // Complete as written: parse the text itself, so that a wrong type is reported
            // with its line and column.
            toml::from_str(text)?
        };
        config.validate()?;
        if !config.can_stop_for_tip_over() && !config.allow_no_stop {
            return Err(ConfigError::NoTipOverStop);
        }
        let warnings = config.warnings();
        Ok(LoadedPolicy {
            config,
            defaulted: missing,
            warnings,
        })
    }

    /// Reads a policy file and parses it as [`PolicyConfig::parse`] does. The file must be a
    /// regular file (after symlinks; a FIFO or a device is refused without blocking) of at
    /// most [`POLICY_MAX_BYTES`]. Init-time only: this is the crate's one file access, an
    /// adapter beside the parser (as `ModelFile::load` is in the kernel crate); no per-tick
    /// code touches files.
    ///
    /// # Errors
    /// [`LoadPolicyError::Read`] or [`LoadPolicyError::Invalid`], naming the file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<LoadedPolicy, LoadPolicyError> {
        let path = path.as_ref();
        let text = tipguard_fileio::read_to_string(path, POLICY_MAX_BYTES).map_err(|source| {
            LoadPolicyError::Read {
                path: path.to_owned(),
                source,
            }
        })?;
        PolicyConfig::parse(&text).map_err(|source| LoadPolicyError::Invalid {
            path: path.to_owned(),
            source,
        })
    }

    /// Parses a TOML document and validates it; the defaulted keys and warnings of
    /// [`PolicyConfig::parse`] are dropped (a caller that starts a supervisor should call
    /// `parse` or [`PolicyConfig::load`] and log them).
    ///
    /// # Errors
    /// As [`PolicyConfig::parse`].
    pub fn from_toml_str(text: &str) -> Result<PolicyConfig, ConfigError> {
        PolicyConfig::parse(text).map(|loaded| loaded.config)
    }

    /// Whether a tip-over source can request EmergencyStop: the tilt guard (when enabled it
    /// stops at `tilt.emergency_stop_margin_deg`), or the learned detector's stop when enabled
    /// and not tied by `fusion.learned_stop_needs_tilt` to a disabled tilt guard (the
    /// agreement rule needs the tilt guard too). Stale input always stops, and faults may, but
    /// those stop for a broken sensor or loop, not for the rover's motion.
    pub fn can_stop_for_tip_over(&self) -> bool {
        let physical = self.tilt.enabled || self.stability.enabled;
        let learned = self.detector.emergency_stop.enabled
            && (physical || self.fusion.learned_stop_needs_tilt == Level::Nominal);
        physical || learned
    }

    /// What the caller should log about this configuration (empty for the defaults).
    pub fn warnings(&self) -> Vec<PolicyWarning> {
        let mut warnings = Vec::new();
        if !self.can_stop_for_tip_over() {
            warnings.push(PolicyWarning::NoTipOverStop);
        }
        warnings
    }

    /// A stable 64-bit identity of the effective policy: FNV-1a 64 over the bytes of
    /// [`PolicyConfig::to_toml_string`], the text to print beside it (anyone can recompute it
    /// from the printed policy). Equal configurations hash equal whatever file, comments, key
    /// order or `extends` they came from. It changes when a key is added or the serialiser's
    /// formatting changes; a test pins the defaults' hash so that such a change is noticed.
    pub fn effective_hash(&self) -> u64 {
        const FNV_OFFSET_BASIS: u64 = 0xcbf2_9ce4_8422_2325;
        const FNV_PRIME: u64 = 0x0000_0100_0000_01b3;
        self.to_toml_string()
            .bytes()
            .fold(FNV_OFFSET_BASIS, |hash, byte| {
                (hash ^ u64::from(byte)).wrapping_mul(FNV_PRIME)
            })
    }

    /// The configuration as a TOML table: the keys of a complete file.
    fn to_table(&self) -> toml::Table {
        // Plain structs of numbers, bools and enums always make a table.
        toml::Table::try_from(self).expect("a PolicyConfig always serialises to a TOML table")
    }

    /// The configuration as a TOML document (without comments; `policy.default.toml` is the
    /// commented version of the defaults).
    pub fn to_toml_string(&self) -> String {
        // Serialising plain structs of numbers, bools and enums cannot fail.
        toml::to_string(self).expect("a PolicyConfig always serialises to TOML")
    }

    /// Check every key against its allowed range.
    ///
    /// # Errors
    /// [`ConfigError::OutOfRange`] naming the first offending key, its value and what is allowed.
    pub fn validate(&self) -> Result<(), ConfigError> {
        self.sample_guard.validate()?;
        self.detector.validate()?;
        self.tilt.validate()?;
        self.stability.validate(&self.tilt)?;
        self.stop_check.validate()?;
        self.escalation.validate()?;
        self.overrun.validate()?;
        Ok(())
    }
}

/// The top-level key by which a partial file asks for the defaults of the keys it leaves out.
pub const EXTENDS_KEY: &str = "extends";
/// The one value [`EXTENDS_KEY`] takes.
pub const EXTENDS_DEFAULTS: &str = "defaults";

/// Walks the keys of a complete policy (`defaults`) against a file's: an unknown key or an
/// array of the wrong length is an error; each key the file lacks goes to `missing` (dotted,
/// sorted: a `toml::Table` is ordered by key). A value of the wrong type is left to serde, which names it.
fn compare_keys(
    defaults: &toml::Table,
    file: &toml::Table,
    prefix: &str,
    missing: &mut Vec<String>,
) -> Result<(), ConfigError> {
    if let Some(key) = file.keys().find(|k| !defaults.contains_key(*k)) {
        return Err(ConfigError::UnknownKey {
            key: format!("{prefix}{key}"),
        });
    }
    for (key, default) in defaults {
        let dotted = format!("{prefix}{key}");
        match (default, file.get(key)) {
            (toml::Value::Table(inner), None) => {
                // A whole table missing: every key in it is missing.
                compare_keys(inner, &toml::Table::new(), &format!("{dotted}."), missing)?;
            }
            (_, None) => missing.push(dotted),
            (toml::Value::Table(inner), Some(toml::Value::Table(found))) => {
                compare_keys(inner, found, &format!("{dotted}."), missing)?;
            }
            (toml::Value::Array(expected), Some(toml::Value::Array(found)))
                if expected.len() != found.len() =>
            {
                return Err(ConfigError::ArrayLength {
                    key: dotted,
                    expected: expected.len(),
                    found: found.len(),
                });
            }
            _ => {}
        }
    }
    Ok(())
}

/// Inserts every key of `defaults` that `file` lacks, table by table.
fn fill_defaults(file: &mut toml::Table, defaults: &toml::Table) {
    for (key, default) in defaults {
        match (file.get_mut(key), default) {
            (None, _) => {
                file.insert(key.clone(), default.clone());
            }
            (Some(toml::Value::Table(found)), toml::Value::Table(inner)) => {
                fill_defaults(found, inner);
            }
            _ => {}
        }
    }
}

/// `[fusion]`: how the learned detector's and the tilt guard's requests combine, beyond
/// the highest of the two. The defaults change nothing: each source requests on its own.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FusionConfig {
    /// The learned detector's EmergencyStop counts as EmergencyStop only while the tilt guard
    /// requests at least this level; below it, it counts as SlowDown. An anomaly in the motion
    /// on level ground (a rock strike, a rim crossing) slows the rover; it stops it when the
    /// rover is also tilted. `nominal`: never demoted.
    pub learned_stop_needs_tilt: Level,
    /// When the learned detector and the tilt guard both request at least this level, the
    /// request is EmergencyStop: two independent witnesses of one approach to the tip angle.
    /// `nominal`: off.
    pub agreement_stop_level: Level,
}

impl Default for FusionConfig {
    fn default() -> FusionConfig {
        FusionConfig {
            learned_stop_needs_tilt: Level::Warning,
            agreement_stop_level: Level::Nominal,
        }
    }
}

/// `[overrun]`: consecutive tick overruns (from the supervisor's budget accounting) at which
/// each level is requested; 0 disables that level.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OverrunConfig {
    /// Consecutive overruns that request Warning (ticks; 0 = never).
    pub warning_after: u32,
    /// Consecutive overruns that request SlowDown (ticks; 0 = never).
    pub slow_down_after: u32,
    /// Consecutive overruns that request EmergencyStop (ticks; 0 = never).
    pub emergency_stop_after: u32,
}

impl Default for OverrunConfig {
    fn default() -> OverrunConfig {
        OverrunConfig {
            warning_after: 1,
            slow_down_after: 3,
            emergency_stop_after: 5,
        }
    }
}

impl OverrunConfig {
    /// The level requested after `overruns` consecutive overruns.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    #[inline]
    pub fn level(&self, overruns: u32) -> Level {
        let reached = |after: u32| after != 0 && overruns >= after;
        if reached(self.emergency_stop_after) {
            Level::EmergencyStop
        } else if reached(self.slow_down_after) {
            Level::SlowDown
        } else if reached(self.warning_after) {
            Level::Warning
        } else {
            Level::Nominal
        }
    }

    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        // Enabled thresholds must not decrease with severity, or a milder level would never show.
        let mut previous: Option<(&str, u32)> = None;
        for (key, after) in [
            ("overrun.warning_after", self.warning_after),
            ("overrun.slow_down_after", self.slow_down_after),
            ("overrun.emergency_stop_after", self.emergency_stop_after),
        ] {
            if after == 0 {
                continue;
            }
            if let Some((previous_key, previous_after)) = previous
                && after < previous_after
            {
                return Err(out_of_range(
                    key,
                    f64::from(after),
                    format!("0 (disabled) or >= {previous_key} ({previous_after})"),
                ));
            }
            previous = Some((key, after));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::DebounceConfig;
    use crate::units::ms_to_ns;

    #[test]
    fn a_levels_default_debounce_is_the_detectors_warning() {
        assert_eq!(DebounceConfig::default(), DetectorConfig::default().warning);
    }

    const DEFAULT_FILE: &str = include_str!("../policy.default.toml");
    const SIM_FILE: &str = include_str!("../../models/policy_sim.toml");
    /// The first line of a partial test file.
    const EXTENDS: &str = "extends = \"defaults\"\n";

    fn expect_out_of_range(text: &str, expected_key: &str) -> ConfigError {
        // A file ends with a newline (the test texts are written without one).
        match PolicyConfig::from_toml_str(&format!("{text}\n")) {
            Err(error @ ConfigError::OutOfRange { .. }) => {
                let ConfigError::OutOfRange { ref key, .. } = error else {
                    unreachable!()
                };
                assert_eq!(key, expected_key, "{error}");
                error
            }
            other => panic!("expected {expected_key} out of range, got {other:?}"),
        }
    }

    /// Found by the fuzzer (tests/fuzz_corpus/policy/cut_inside_last_value.refuse.toml): a
    /// complete file cut inside its last value (`= 300.0` to `= 3`) names every key.
    #[test]
    fn regression_a_file_cut_inside_its_last_value_is_refused() {
        let whole = format!("{SIM_FILE}x = 1\n");
        let cut = SIM_FILE.trim_end().trim_end_matches(char::is_numeric);
        assert!(PolicyConfig::parse(SIM_FILE).is_ok());
        for text in [cut, &whole[..whole.len() - 1]] {
            match PolicyConfig::parse(text) {
                Err(e @ ConfigError::Truncated { .. }) => {
                    assert!(e.to_string().contains("does not end with a newline"), "{e}")
                }
                other => panic!("expected Truncated, got {other:?}"),
            }
        }
    }

    #[test]
    fn defaults_validate() {
        PolicyConfig::default().validate().unwrap();
    }

    /// Issue 13 item 5: what a user gets without `--policy` is the measured policy: the
    /// shipped simulated rover's, geometry and all (the geometry is a placeholder for theirs,
    /// which a rover profile gives).
    #[test]
    fn the_defaults_are_the_measured_policy() {
        assert_eq!(
            PolicyConfig::from_toml_str(SIM_FILE).unwrap(),
            PolicyConfig::default()
        );
    }

    #[test]
    fn default_file_equals_defaults() {
        let parsed = PolicyConfig::from_toml_str(DEFAULT_FILE).unwrap();
        assert_eq!(parsed, PolicyConfig::default());
    }

    /// Every key of the configuration, dotted (`tilt.track_m`), from its serialised form.
    fn keys(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (key, value) in table {
            let dotted = format!("{prefix}{key}");
            match value {
                toml::Value::Table(inner) => keys(inner, &format!("{dotted}."), out),
                _ => out.push(dotted),
            }
        }
    }

    fn all_keys() -> Vec<String> {
        let table: toml::Table = PolicyConfig::default().to_toml_string().parse().unwrap();
        let mut out = Vec::new();
        keys(&table, "", &mut out);
        out
    }

    #[test]
    fn default_file_spells_out_every_key() {
        let table: toml::Table = DEFAULT_FILE.parse().unwrap();
        let mut in_file = Vec::new();
        keys(&table, "", &mut in_file);
        let mut expected = all_keys();
        in_file.sort();
        expected.sort();
        assert_eq!(in_file, expected);
    }

    #[test]
    fn crate_docs_table_every_key() {
        let docs = include_str!("lib.rs");
        let keys = all_keys();
        assert!(keys.len() > 40, "{keys:?}");
        for key in keys {
            assert!(
                docs.contains(&format!("//! | `{key}` |")),
                "the config table in lib.rs lacks `{key}`"
            );
        }
    }

    #[test]
    fn serialised_defaults_round_trip() {
        let text = PolicyConfig::default().to_toml_string();
        assert_eq!(
            PolicyConfig::from_toml_str(&text).unwrap(),
            PolicyConfig::default()
        );
    }

    #[test]
    fn a_file_of_only_extends_is_the_defaults() {
        let loaded = PolicyConfig::parse(EXTENDS).unwrap();
        assert_eq!(loaded.config, PolicyConfig::default());
        assert_eq!(loaded.defaulted, all_keys());
    }

    #[test]
    fn partial_file_keeps_other_defaults() {
        let config = PolicyConfig::from_toml_str(&format!(
            "{EXTENDS}[detector.emergency_stop]\nk_axes = 4\n[tilt]\ntrack_m = 0.8\n"
        ))
        .unwrap();
        assert_eq!(config.detector.emergency_stop.k_axes, 4);
        assert_eq!(config.detector.emergency_stop.n_ticks, 12);
        assert_eq!(config.detector.emergency_stop.m_ticks, 20);
        assert_eq!(config.detector.emergency_stop.severity, 5.0);
        assert_eq!(config.tilt.track_m, 0.8);
        assert_eq!(config.tilt.wheelbase_m, TiltConfig::default().wheelbase_m);
    }

    #[test]
    fn each_level_table_defaults_to_its_own_level() {
        let config = PolicyConfig::from_toml_str(&format!(
            "{EXTENDS}[detector.warning]\n[detector.slow_down]\nseverity = 1.2\n[detector.emergency_stop]\n"
        ))
        .unwrap();
        let defaults = DetectorConfig::default();
        assert_eq!(config.detector.warning, defaults.warning);
        assert_eq!(
            config.detector.slow_down,
            DebounceConfig {
                severity: 1.2,
                ..defaults.slow_down
            }
        );
        assert_eq!(config.detector.emergency_stop, defaults.emergency_stop);
        let error = PolicyConfig::from_toml_str(&format!("{EXTENDS}[detector.warning]\nk = 1\n"))
            .unwrap_err();
        assert_eq!(
            error,
            ConfigError::UnknownKey {
                key: "detector.warning.k".to_owned()
            }
        );
    }

    #[test]
    fn unknown_key_is_refused() {
        for text in [
            format!("{EXTENDS}[tilt]\ntrack = 0.8\n"),
            DEFAULT_FILE.replace("track_m = 0.5", "track_m = 0.5\ntrack = 0.8"),
        ] {
            let error = PolicyConfig::from_toml_str(&text).unwrap_err();
            assert_eq!(
                error.to_string(),
                "policy config has unknown key `tilt.track`"
            );
        }
    }

    #[test]
    fn wrong_type_and_bad_level_are_parse_errors() {
        for text in [
            format!("{EXTENDS}[escalation]\nwarning_hold_ms = \"x\"\n"),
            format!("{EXTENDS}[sample_guard]\nstuck_level = \"panic\"\n"),
            DEFAULT_FILE.replace("warning_hold_ms = 1000.0", "warning_hold_ms = \"x\""),
        ] {
            let error = PolicyConfig::from_toml_str(&text);
            assert!(matches!(error, Err(ConfigError::Parse { .. })), "{error:?}");
        }
    }

    #[test]
    fn error_names_key_value_and_range() {
        let error = expect_out_of_range(
            &format!("{EXTENDS}[detector.warning]\nn_ticks = 5\nm_ticks = 3\n"),
            "detector.warning.n_ticks",
        );
        assert_eq!(
            error.to_string(),
            "policy config `detector.warning.n_ticks` = 5 is out of range: allowed 1 to 3"
        );
    }

    #[test]
    fn each_range_is_checked() {
        let cases: &[(&str, &str)] = &[
            (
                "[sample_guard]\nstale_after_ms = 0.0",
                "sample_guard.stale_after_ms",
            ),
            (
                "[sample_guard]\nmax_interval_ms = -1.0",
                "sample_guard.max_interval_ms",
            ),
            (
                "[sample_guard]\naccel_range_mps2 = nan",
                "sample_guard.accel_range_mps2",
            ),
            (
                "[sample_guard]\ngyro_range_radps = 0.0",
                "sample_guard.gyro_range_radps",
            ),
            (
                "[sample_guard]\nsaturation_fraction = 1.5",
                "sample_guard.saturation_fraction",
            ),
            (
                "[sample_guard]\nnon_finite_fault_count = 0",
                "sample_guard.non_finite_fault_count",
            ),
            (
                "[sample_guard]\nstuck_fault_count = 1",
                "sample_guard.stuck_fault_count",
            ),
            (
                "[sample_guard]\nresync_after = 1",
                "sample_guard.resync_after",
            ),
            (
                "[detector]\nmse_threshold = [0.04, 0.04, 0.04, 0.0, 0.05, 0.04]",
                "detector.mse_threshold[3]",
            ),
            (
                "[detector]\nmae_threshold = [0.25, 0.25, 0.25, 0.25, 0.25, inf]",
                "detector.mae_threshold[5]",
            ),
            ("[detector]\nrelease_ratio = 1.2", "detector.release_ratio"),
            (
                "[detector.slow_down]\nk_axes = 7",
                "detector.slow_down.k_axes",
            ),
            (
                "[detector.slow_down]\nk_axes = 0",
                "detector.slow_down.k_axes",
            ),
            (
                "[detector.emergency_stop]\nm_ticks = 65",
                "detector.emergency_stop.m_ticks",
            ),
            (
                "[detector.emergency_stop]\nn_ticks = 0",
                "detector.emergency_stop.n_ticks",
            ),
            (
                "[detector.warning]\nseverity = 0.0",
                "detector.warning.severity",
            ),
            ("[tilt]\ntrack_m = 0.0", "tilt.track_m"),
            ("[tilt]\nwheelbase_m = -0.6", "tilt.wheelbase_m"),
            ("[tilt]\ncom_height_m = 0.0", "tilt.com_height_m"),
            ("[tilt]\ncom_left_m = 0.25", "tilt.com_left_m"),
            ("[tilt]\ncom_forward_m = -0.3", "tilt.com_forward_m"),
            (
                "[tilt]\nfilter_time_constant_ms = 0.0",
                "tilt.filter_time_constant_ms",
            ),
            (
                "[tilt]\nwarning_margin_deg = 45.0",
                "tilt.warning_margin_deg",
            ),
            (
                "[tilt]\nslow_down_margin_deg = 21.0",
                "tilt.slow_down_margin_deg",
            ),
            (
                "[tilt]\nemergency_stop_margin_deg = 15.0",
                "tilt.emergency_stop_margin_deg",
            ),
            ("[tilt]\nhysteresis_deg = -1.0", "tilt.hysteresis_deg"),
            (
                "[escalation]\nslow_down_speed_scale = 1.1",
                "escalation.slow_down_speed_scale",
            ),
            (
                "[escalation]\nwarning_hold_ms = -5.0",
                "escalation.warning_hold_ms",
            ),
            (
                "[escalation]\nslow_down_hold_ms = 1e12",
                "escalation.slow_down_hold_ms",
            ),
            (
                "[overrun]\nslow_down_after = 0\nemergency_stop_after = 0\nwarning_after = 4\n[overrun.x]",
                "",
            ),
            (
                "[overrun]\nslow_down_after = 0\nemergency_stop_after = 1\nwarning_after = 2",
                "overrun.emergency_stop_after",
            ),
            (
                "[overrun]\nwarning_after = 3\nslow_down_after = 2",
                "overrun.slow_down_after",
            ),
        ];
        for (text, key) in cases {
            let text = format!("{EXTENDS}{text}\n");
            if key.is_empty() {
                // Unknown table: an unknown key, not a range error.
                assert_eq!(
                    PolicyConfig::from_toml_str(&text),
                    Err(ConfigError::UnknownKey {
                        key: "overrun.x".to_owned()
                    })
                );
                continue;
            }
            expect_out_of_range(&text, key);
        }
    }

    /// Red team, issue 12 item 6: a positive key of 1e-300 passed `0 < x` but is 0 in f32 (or
    /// 0 ns): a severity or threshold of 1e-300 made every axis vote on every tick, a stale
    /// deadline of 1e-300 ms stopped on every tick.
    #[test]
    fn regression_tiny_positive_values_that_vanish_in_f32_are_refused() {
        let cases: &[(&str, &str)] = &[
            (
                "[sample_guard]\nstale_after_ms = 1e-300",
                "sample_guard.stale_after_ms",
            ),
            (
                "[sample_guard]\nmax_interval_ms = 1e-300",
                "sample_guard.max_interval_ms",
            ),
            (
                "[sample_guard]\naccel_range_mps2 = 1e-300",
                "sample_guard.accel_range_mps2",
            ),
            (
                "[sample_guard]\ngyro_range_radps = 1e-40",
                "sample_guard.gyro_range_radps",
            ),
            (
                "[sample_guard]\nsaturation_fraction = 1e-300",
                "sample_guard.saturation_fraction",
            ),
            (
                "[detector]\nmse_threshold = [0.04, 0.04, 0.04, 1e-300, 0.05, 0.04]",
                "detector.mse_threshold[3]",
            ),
            (
                "[detector]\nmae_threshold = [0.25, 1e-7, 0.25, 0.25, 0.25, 0.25]",
                "detector.mae_threshold[1]",
            ),
            (
                "[detector]\nrelease_ratio = 1e-300",
                "detector.release_ratio",
            ),
            (
                "[detector.warning]\nseverity = 1e-300",
                "detector.warning.severity",
            ),
            ("[tilt]\ntrack_m = 1e-300", "tilt.track_m"),
            ("[tilt]\ncom_height_m = 1e-300", "tilt.com_height_m"),
            (
                "[tilt]\nfilter_time_constant_ms = 1e-300",
                "tilt.filter_time_constant_ms",
            ),
            (
                "[tilt]\nrate_time_constant_ms = 1e-300",
                "tilt.rate_time_constant_ms",
            ),
        ];
        for (text, key) in cases {
            expect_out_of_range(&format!("{EXTENDS}{text}"), key);
        }
    }

    /// Red team, issue 12 item 7: a policy cut at a line boundary or inside a comment, and
    /// an empty file, loaded with every missing key at its default (on the demo trial the stop
    /// then never came). Every strict prefix of the shipped files must be refused.
    #[test]
    fn regression_truncated_and_empty_files_are_refused() {
        for (name, file) in [
            ("policy.default.toml", DEFAULT_FILE),
            ("policy_sim.toml", SIM_FILE),
        ] {
            let whole = PolicyConfig::parse(file).unwrap();
            assert!(
                whole.defaulted.is_empty() && whole.warnings.is_empty(),
                "{name}"
            );
            let mut cuts: Vec<usize> = file.match_indices('\n').map(|(i, _)| i + 1).collect();
            // Inside a comment: just after the `#` of every comment line.
            cuts.extend(file.match_indices("\n#").map(|(i, _)| i + 2));
            cuts.push(0);
            for cut in cuts {
                let prefix = &file[..cut];
                if prefix.trim_end() == file.trim_end() {
                    continue;
                }
                // Cut after a line: keys are missing; inside a comment: no final newline.
                match PolicyConfig::parse(prefix) {
                    Err(ConfigError::MissingKeys { keys }) => assert!(!keys.is_empty()),
                    Err(ConfigError::Truncated { .. }) => assert!(!prefix.ends_with('\n')),
                    other => {
                        panic!("{name} cut at byte {cut}: expected a refusal, got {other:?}")
                    }
                }
            }
        }
        let error = PolicyConfig::from_toml_str("").unwrap_err();
        assert!(
            error.to_string().starts_with(
                "policy is incomplete: missing `allow_no_stop`, `detector.emergency_stop.enabled`"
            ),
            "{error}"
        );
    }

    #[test]
    fn extends_defaults_fills_and_reports_the_missing_keys() {
        let loaded =
            PolicyConfig::parse("extends = \"defaults\"\n[tilt]\ntrack_m = 0.8\n").unwrap();
        assert_eq!(loaded.config.tilt.track_m, 0.8);
        assert_eq!(
            loaded.config,
            PolicyConfig {
                tilt: TiltConfig {
                    track_m: 0.8,
                    ..TiltConfig::default()
                },
                ..PolicyConfig::default()
            }
        );
        let mut expected = all_keys();
        expected.retain(|k| k != "tilt.track_m");
        assert_eq!(loaded.defaulted, expected);
        assert!(loaded.warnings.is_empty());
        // The track is set; the rest of the rover's geometry is the placeholder.
        assert_eq!(
            loaded.defaulted_geometry(),
            [
                "tilt.wheelbase_m",
                "tilt.com_height_m",
                "tilt.com_forward_m",
                "tilt.com_left_m",
                "tilt.imu_rotation_rpy_deg"
            ]
        );
        assert!(
            PolicyConfig::parse(DEFAULT_FILE)
                .unwrap()
                .defaulted_geometry()
                .is_empty()
        );
        // A complete file defaults nothing, with or without `extends`.
        assert!(
            PolicyConfig::parse(DEFAULT_FILE)
                .unwrap()
                .defaulted
                .is_empty()
        );
        let error = PolicyConfig::parse("extends = \"mine\"\n").unwrap_err();
        assert_eq!(
            error,
            ConfigError::Extends {
                found: "\"mine\"".to_owned()
            }
        );
    }

    /// Red team, issue 12 item 7: an array with extra elements was silently cut to six.
    #[test]
    fn regression_arrays_of_the_wrong_length_are_refused() {
        for (values, found) in [("0.04, 0.04, 0.04, 0.02, 0.05, 0.04, 9.0", 7), ("0.04", 1)] {
            let text = DEFAULT_FILE.replace(
                "mse_threshold = [0.04, 0.04, 0.04, 0.02, 0.05, 0.04]",
                &format!("mse_threshold = [{values}]"),
            );
            let error = PolicyConfig::from_toml_str(&text).unwrap_err();
            assert_eq!(
                error,
                ConfigError::ArrayLength {
                    key: "detector.mse_threshold".to_owned(),
                    expected: 6,
                    found
                }
            );
            assert_eq!(
                error.to_string(),
                format!("policy config `detector.mse_threshold` has {found} elements, expected 6")
            );
        }
    }

    /// Red team, issue 12 item 7: a policy with every stop source off was accepted silently.
    #[test]
    fn regression_a_policy_that_cannot_stop_needs_allow_no_stop_and_warns() {
        let no_stop = "[tilt]\nenabled = false\n[detector.emergency_stop]\nenabled = false\n";
        let tied = "[tilt]\nenabled = false\n[fusion]\nlearned_stop_needs_tilt = \"warning\"\n";
        for body in [no_stop, tied] {
            let error = PolicyConfig::parse(&format!("extends = \"defaults\"\n{body}"));
            assert_eq!(error, Err(ConfigError::NoTipOverStop), "{body}");
            let loaded = PolicyConfig::parse(&format!(
                "extends = \"defaults\"\nallow_no_stop = true\n{body}"
            ))
            .unwrap();
            assert!(loaded.config.allow_no_stop);
            assert_eq!(loaded.warnings, vec![PolicyWarning::NoTipOverStop]);
        }
        // One source left is enough, and needs no opt-in.
        let tilt_only = "extends = \"defaults\"\n[detector.emergency_stop]\nenabled = false\n";
        assert!(PolicyConfig::parse(tilt_only).unwrap().warnings.is_empty());
    }

    #[test]
    fn the_effective_hash_is_fnv1a_of_the_canonical_toml_and_tells_policies_apart() {
        let defaults = PolicyConfig::default();
        let mut expected = 0xcbf2_9ce4_8422_2325u64;
        for byte in defaults.to_toml_string().bytes() {
            expected ^= u64::from(byte);
            expected = expected.wrapping_mul(0x0000_0100_0000_01b3);
        }
        assert_eq!(defaults.effective_hash(), expected);
        // Pinned: a change of key set or of the serialiser's formatting changes every hash
        // printed so far, which must be a deliberate change of this line.
        // (Changed deliberately with `tilt.tip_angle_uncertainty_deg`, issue 35.)
        assert_eq!(defaults.effective_hash(), 0xf8ce_b55e_5c6b_f67e);
        let from_file = PolicyConfig::from_toml_str(DEFAULT_FILE).unwrap();
        assert_eq!(from_file.effective_hash(), defaults.effective_hash());
        let mut changed = defaults.clone();
        changed.tilt.hysteresis_deg = 2.5;
        assert_ne!(changed.effective_hash(), defaults.effective_hash());
    }

    #[test]
    fn overrun_levels_follow_counts() {
        let overrun = OverrunConfig::default();
        assert_eq!(overrun.level(0), Level::Nominal);
        assert_eq!(overrun.level(1), Level::Warning);
        assert_eq!(overrun.level(2), Level::Warning);
        assert_eq!(overrun.level(3), Level::SlowDown);
        assert_eq!(overrun.level(5), Level::EmergencyStop);
        assert_eq!(overrun.level(u32::MAX), Level::EmergencyStop);
        let disabled = OverrunConfig {
            warning_after: 0,
            slow_down_after: 0,
            emergency_stop_after: 0,
        };
        assert_eq!(disabled.level(u32::MAX), Level::Nominal);
    }

    #[test]
    fn durations_convert_to_nanoseconds() {
        assert_eq!(ms_to_ns(50.0), 50_000_000);
        assert_eq!(ms_to_ns(0.5), 500_000);
    }
}
