//! The rover as a profile: one TOML file holds what a user must say about their rover (its
//! geometry and masses, the IMU's position and rate, and how it stops), so the simulator, the
//! guards and the closed-loop evaluation read one description. `profiles/asguard.toml` is the
//! simulator's default rover, `profiles/husky.toml` a Husky-like one for the BorealTC runs.
//!
//! A crate of its own, without the simulator's physics engine, so the supervisor can read a
//! profile: [`RoverProfile::apply_to`] gives a policy the rover's geometry, or refuses one whose
//! geometry contradicts it.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use thiserror::Error;

mod geometry;
pub mod measure;
mod rover;

pub use geometry::{
    MEASURED_TIP_ANGLE_TOLERANCE_DEG, PROFILE_KEYS, ProfileConflict, TIP_ANGLE_TOLERANCE_DEG,
};
pub use measure::{MeasuredGeometry, TipDirection};
pub use rover::RoverConfig;

/// Profile files are small; anything larger is not one.
const PROFILE_CAP_BYTES: u64 = tipguard_fileio::MIB;

/// Where the shipped AsguardIV-like profile lives, from the repository root.
const ASGUARD_PATH: &str = "profiles/asguard.toml";
/// The shipped AsguardIV-like profile's text.
pub const ASGUARD_TOML: &str = include_str!("../../profiles/asguard.toml");
/// The shipped Husky-like profile's text.
pub const HUSKY_TOML: &str = include_str!("../../profiles/husky.toml");

/// How the rover stops when told to: the controller model of the closed loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StoppingModel {
    /// From a command leaving the supervisor to the wheels acting on it, in s.
    pub actuation_delay_s: f32,
    /// Deceleration the drive achieves when told to slow or stop, in m/s^2; a stop brakes to
    /// standstill and holds.
    pub braking_decel_mps2: f32,
    /// The fastest the rover drives, in m/s: with the two above, how long a stop takes at
    /// worst ([`StoppingModel::stopping_time_s`]), which the stop check waits for.
    pub top_speed_mps: f32,
    /// A crawl instead of an immediate stop (`SafetyCommand.stop_profile` CRAWL), in the
    /// simulator's controller model only: issue 31 item 3 measures it on the training split
    /// before any profile may choose it, so it is not a profile key (`None`: brake and hold).
    #[serde(skip)]
    pub crawl: Option<Crawl>,
}

/// How a crawl stop is carried out: the drive keeps at most `scale` of the commanded speed for
/// `for_s` after the stop's first command acts, then brakes to rest and holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Crawl {
    /// The speed ceiling while crawling, a fraction of the commanded speed in [0, 1].
    pub scale: f32,
    /// How long the crawl lasts before brake and hold, in s.
    pub for_s: f32,
}

impl StoppingModel {
    /// The lead a stop needs at `speed_mps` to bring the rover to rest before the moment it
    /// was needed: `latency_s` (the supervisor's, detection to command) plus the actuation
    /// delay plus the braking time.
    pub fn required_lead_s(&self, speed_mps: f32, latency_s: f32) -> f32 {
        latency_s + self.actuation_delay_s + speed_mps.abs() / self.braking_decel_mps2
    }

    /// From a stop's command to rest at top speed: the actuation delay plus the braking time.
    pub fn stopping_time_s(&self) -> f32 {
        self.required_lead_s(self.top_speed_mps, 0.0)
    }
}

/// One rover: its name, mechanics, IMU rate and stopping model, and its centre of mass as
/// measured on a tilt table where it has been.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoverProfile {
    /// Short name (`asguard`).
    pub name: String,
    /// IMU sample rate, in Hz.
    pub imu_rate_hz: u32,
    /// Geometry, masses and drive.
    pub rover: RoverConfig,
    /// How it stops.
    pub stopping: StoppingModel,
    /// The centre of mass measured on a tilt table (`tipguard geometry`), if it has been: the
    /// tilt guard judges by it, and by its uncertainty, instead of by the centre of mass the
    /// `[rover]` masses imply (the simulator still builds the rover from those).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_geometry: Option<MeasuredGeometry>,
}

/// A profile could not be read or is not a usable rover.
#[derive(Debug, Error)]
pub enum ProfileError {
    /// The file could not be read.
    #[error(transparent)]
    Read(#[from] tipguard_fileio::ReadFileError),
    /// The text is not a complete profile (a key missing, unknown or of the wrong type).
    #[error("{}: not a rover profile: {message}", path.display())]
    Parse {
        /// The file (`<text>` for a string).
        path: PathBuf,
        /// The TOML parser's reason, with the line.
        message: String,
    },
    /// The measured geometry was measured on another rover than the profile now describes.
    #[error(
        "{}: [measured_geometry] was measured with `{key}` = {measured:?}, but the profile now \
         gives {rover:?}: the measured centre of mass does not hold for it; measure again \
         (`tipguard geometry`) or remove [measured_geometry]",
        path.display()
    )]
    MeasuredOnAnother {
        /// The file (`<text>` for a string).
        path: PathBuf,
        /// The rover key that changed.
        key: &'static str,
        /// Its value at the measurement.
        measured: Box<[f64]>,
        /// Its value now.
        rover: Box<[f64]>,
    },
    /// A value is outside the range that makes a physical rover.
    #[error("{}: `{key}` = {value} is outside {range}", path.display())]
    Range {
        /// The file (`<text>` for a string).
        path: PathBuf,
        /// The key.
        key: &'static str,
        /// Its value.
        value: f64,
        /// The accepted range.
        range: &'static str,
    },
}

impl RoverProfile {
    /// The shipped AsguardIV-like profile (the simulator's default rover).
    pub fn asguard() -> RoverProfile {
        // The shipped text is checked by this crate's tests; it cannot fail to parse.
        RoverProfile::parse(ASGUARD_TOML, Path::new(ASGUARD_PATH))
            .expect("the shipped asguard profile is valid")
    }

    /// The profile at `path`, or the shipped AsguardIV-like one without it (every command's
    /// default rover), with the file messages name it by.
    ///
    /// # Errors
    /// As [`RoverProfile::load`].
    pub fn load_or_shipped(path: Option<&Path>) -> Result<(RoverProfile, PathBuf), ProfileError> {
        match path {
            Some(path) => Ok((RoverProfile::load(path)?, path.to_path_buf())),
            None => Ok((RoverProfile::asguard(), PathBuf::from(ASGUARD_PATH))),
        }
    }

    /// The shipped Husky-like profile.
    pub fn husky() -> RoverProfile {
        RoverProfile::parse(HUSKY_TOML, Path::new("profiles/husky.toml"))
            .expect("the shipped husky profile is valid")
    }

    /// Reads and validates a profile file (a regular file of at most 1 MiB).
    ///
    /// # Errors
    /// [`ProfileError`] naming the file and the key.
    pub fn load(path: impl AsRef<Path>) -> Result<RoverProfile, ProfileError> {
        let path = path.as_ref();
        let text = tipguard_fileio::read_to_string(path, PROFILE_CAP_BYTES)?;
        RoverProfile::parse(&text, path)
    }

    /// Parses and validates profile text; `path` names it in errors.
    ///
    /// # Errors
    /// [`ProfileError::Parse`] for a missing, unknown or mistyped key; [`ProfileError::Range`]
    /// for a value no rover has.
    pub fn parse(text: &str, path: &Path) -> Result<RoverProfile, ProfileError> {
        let profile: RoverProfile = toml::from_str(text).map_err(|e| ProfileError::Parse {
            path: path.to_owned(),
            message: e.to_string(),
        })?;
        profile.validate(path)?;
        Ok(profile)
    }

    /// The centre of mass the tilt guard judges by, height, forward and left, in m: the
    /// measured one if the profile has it, else the one the `[rover]` masses imply.
    pub fn guard_com_m(&self) -> [f64; 3] {
        match &self.measured_geometry {
            Some(m) => [m.com_height_m, m.com_forward_m, m.com_left_m],
            None => {
                let r = &self.rover;
                [r.com_height_m(), r.com_forward_m(), r.com_left_m()].map(f64::from)
            }
        }
    }

    /// How uncertain the tip angles are, in degrees (the measured geometry's; 0 without one).
    pub fn tip_angle_uncertainty_deg(&self) -> f64 {
        self.measured_geometry
            .as_ref()
            .map_or(0.0, |m| m.tip_angle_uncertainty_deg)
    }

    /// The tip angles the tilt guard judges by: those of [`RoverProfile::guard_com_m`], each
    /// less [`RoverProfile::tip_angle_uncertainty_deg`].
    pub fn guard_tip_angles(&self) -> tipguard_policies::TipAngles {
        let [h, x, y] = self.guard_com_m();
        tipguard_policies::TipAngles::new(
            f64::from(self.rover.track_m),
            f64::from(self.rover.wheelbase_m),
            h,
            x,
            y,
        )
        .less(self.tip_angle_uncertainty_deg().to_radians())
    }

    fn validate(&self, path: &Path) -> Result<(), ProfileError> {
        let r = &self.rover;
        let s = &self.stopping;
        let [cx, cy, cz] = r.chassis_size_m.map(f64::from);
        let [mx, my, mz] = r.imu_mount_m.map(f64::from);
        let [rr, rp, ry] = r.imu_rotation_rpy_deg.map(f64::from);
        // (key, value, lowest, highest): every length and mass of a ground rover.
        let mut checks: Vec<(&'static str, f64, f64, f64, &'static str)> = vec![
            (
                "imu_rate_hz",
                f64::from(self.imu_rate_hz),
                10.0,
                2000.0,
                "[10, 2000]",
            ),
            (
                "rover.wheelbase_m",
                r.wheelbase_m.into(),
                0.05,
                10.0,
                "[0.05, 10]",
            ),
            ("rover.track_m", r.track_m.into(), 0.05, 10.0, "[0.05, 10]"),
            (
                "rover.wheel_radius_m",
                r.wheel_radius_m.into(),
                0.01,
                2.0,
                "[0.01, 2]",
            ),
            ("rover.spokes", f64::from(r.spokes), 3.0, 64.0, "[3, 64]"),
            (
                "rover.spoke_radius_m",
                r.spoke_radius_m.into(),
                0.001,
                0.5,
                "[0.001, 0.5]",
            ),
            (
                "rover.wheel_mass_kg",
                r.wheel_mass_kg.into(),
                0.01,
                1000.0,
                "[0.01, 1000]",
            ),
            (
                "rover.chassis_mass_kg",
                r.chassis_mass_kg.into(),
                0.1,
                10000.0,
                "[0.1, 10000]",
            ),
            (
                "rover.chassis_com_over_hubs_m",
                r.chassis_com_over_hubs_m.into(),
                -2.0,
                5.0,
                "[-2, 5]",
            ),
            ("rover.chassis_size_m[0]", cx, 0.01, 20.0, "[0.01, 20]"),
            ("rover.chassis_size_m[1]", cy, 0.01, 20.0, "[0.01, 20]"),
            ("rover.chassis_size_m[2]", cz, 0.01, 20.0, "[0.01, 20]"),
            (
                "rover.imu_rotation_rpy_deg[0]",
                rr,
                -360.0,
                360.0,
                "[-360, 360]",
            ),
            (
                "rover.imu_rotation_rpy_deg[1]",
                rp,
                -360.0,
                360.0,
                "[-360, 360]",
            ),
            (
                "rover.imu_rotation_rpy_deg[2]",
                ry,
                -360.0,
                360.0,
                "[-360, 360]",
            ),
            ("rover.imu_mount_m[0]", mx, -10.0, 10.0, "[-10, 10]"),
            ("rover.imu_mount_m[1]", my, -10.0, 10.0, "[-10, 10]"),
            ("rover.imu_mount_m[2]", mz, -10.0, 10.0, "[-10, 10]"),
            (
                "rover.motor_max_torque_nm",
                r.motor_max_torque_nm.into(),
                0.01,
                10000.0,
                "[0.01, 10000]",
            ),
            (
                "rover.motor_gain",
                r.motor_gain.into(),
                0.01,
                1.0e6,
                "[0.01, 1e6]",
            ),
            (
                "rover.wheel_friction",
                r.wheel_friction.into(),
                0.0,
                10.0,
                "[0, 10]",
            ),
            (
                "stopping.actuation_delay_s",
                s.actuation_delay_s.into(),
                0.0,
                5.0,
                "[0, 5]",
            ),
            (
                "stopping.braking_decel_mps2",
                s.braking_decel_mps2.into(),
                0.01,
                100.0,
                "[0.01, 100]",
            ),
            (
                "stopping.top_speed_mps",
                s.top_speed_mps.into(),
                0.01,
                100.0,
                "[0.01, 100]",
            ),
        ];
        // The centre of mass inside the wheel rectangle (a rover outside it is already tipping);
        // checked after the lengths it is measured against.
        let [ox, oy] = r.chassis_com_offset_m.map(f64::from);
        let (half_base, half_track) = (f64::from(r.wheelbase_m) / 2.0, f64::from(r.track_m) / 2.0);
        if let Some(m) = &self.measured_geometry {
            checks.extend([
                (
                    "measured_geometry.com_height_m",
                    m.com_height_m,
                    0.01,
                    10.0,
                    "[0.01, 10]",
                ),
                (
                    "measured_geometry.com_forward_m",
                    m.com_forward_m,
                    -half_base,
                    half_base,
                    "[-wheelbase/2, wheelbase/2]",
                ),
                (
                    "measured_geometry.com_left_m",
                    m.com_left_m,
                    -half_track,
                    half_track,
                    "[-track/2, track/2]",
                ),
                (
                    "measured_geometry.tip_angle_uncertainty_deg",
                    m.tip_angle_uncertainty_deg,
                    0.0,
                    20.0,
                    "[0, 20]",
                ),
            ]);
        }
        checks.push((
            "rover.chassis_com_offset_m[0]",
            ox,
            -half_base,
            half_base,
            "[-wheelbase/2, wheelbase/2]",
        ));
        checks.push((
            "rover.chassis_com_offset_m[1]",
            oy,
            -half_track,
            half_track,
            "[-track/2, track/2]",
        ));
        if let Some(m) = &self.measured_geometry {
            let same = |a: f64, b: f64| (a - b).abs() <= 1e-6 * b.abs().max(1.0);
            let rover_mount = r.imu_rotation_rpy_deg.map(f64::from);
            let tied: [(&'static str, Vec<f64>, Vec<f64>); 3] = [
                ("rover.track_m", vec![m.track_m], vec![f64::from(r.track_m)]),
                (
                    "rover.wheelbase_m",
                    vec![m.wheelbase_m],
                    vec![f64::from(r.wheelbase_m)],
                ),
                (
                    "rover.imu_rotation_rpy_deg",
                    m.imu_rotation_rpy_deg.to_vec(),
                    rover_mount.to_vec(),
                ),
            ];
            for (key, measured, rover) in tied {
                if measured.iter().zip(&rover).any(|(&a, &b)| !same(a, b)) {
                    return Err(ProfileError::MeasuredOnAnother {
                        path: path.to_owned(),
                        key,
                        measured: measured.into(),
                        rover: rover.into(),
                    });
                }
            }
        }
        for (key, value, lo, hi, range) in checks {
            // NaN fails both comparisons' negation: `!(lo <= v && v <= hi)`.
            if !(lo <= value && value <= hi) {
                return Err(ProfileError::Range {
                    path: path.to_owned(),
                    key,
                    value,
                    range,
                });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_profiles_parse_and_the_default_rover_is_asguard() {
        assert_eq!(RoverProfile::asguard().rover, RoverConfig::default());
        assert_eq!(RoverProfile::asguard().imu_rate_hz, 100);
        let husky = RoverProfile::husky();
        assert_eq!(husky.name, "husky");
        assert!(husky.rover.total_mass_kg() > 40.0);
    }

    #[test]
    fn a_missing_or_unknown_key_is_refused_by_name() {
        let cut = ASGUARD_TOML.replace("braking_decel_mps2 = 1.0", "");
        let e = RoverProfile::parse(&cut, Path::new("p.toml")).unwrap_err();
        assert!(e.to_string().contains("braking_decel_mps2"), "{e}");
        let extra = ASGUARD_TOML.replace("spokes = 5", "spokes = 5\nspokez = 5");
        let e = RoverProfile::parse(&extra, Path::new("p.toml")).unwrap_err();
        assert!(e.to_string().contains("spokez"), "{e}");
    }

    #[test]
    fn a_value_no_rover_has_is_refused_by_name() {
        for (from, to, key) in [
            ("track_m = 0.50", "track_m = -0.5", "rover.track_m"),
            (
                "braking_decel_mps2 = 1.0",
                "braking_decel_mps2 = nan",
                "stopping.braking_decel_mps2",
            ),
            (
                "actuation_delay_s = 0.05",
                "actuation_delay_s = inf",
                "stopping.actuation_delay_s",
            ),
            ("imu_rate_hz = 100", "imu_rate_hz = 0", "imu_rate_hz"),
            (
                "chassis_com_offset_m = [0.0, 0.0]",
                "chassis_com_offset_m = [0.31, 0.0]",
                "rover.chassis_com_offset_m[0]",
            ),
            (
                "imu_rotation_rpy_deg = [0.0, 0.0, 0.0]",
                "imu_rotation_rpy_deg = [0.0, 400.0, 0.0]",
                "rover.imu_rotation_rpy_deg[1]",
            ),
        ] {
            let text = ASGUARD_TOML.replace(from, to);
            assert_ne!(text, ASGUARD_TOML, "{from}");
            let e = RoverProfile::parse(&text, Path::new("p.toml")).unwrap_err();
            assert!(
                matches!(e, ProfileError::Range { key: k, .. } if k == key),
                "{e}"
            );
        }
    }

    #[test]
    fn the_required_lead_is_latency_delay_and_braking_time() {
        let s = StoppingModel {
            actuation_delay_s: 0.05,
            braking_decel_mps2: 1.0,
            top_speed_mps: 0.5,
            crawl: None,
        };
        assert!((s.required_lead_s(0.3, 0.01) - 0.36).abs() < 1e-6);
        assert!((s.stopping_time_s() - 0.55).abs() < 1e-6);
        assert!((s.required_lead_s(-0.3, 0.0) - 0.35).abs() < 1e-6);
    }
}
