//! Scenarios as files (issue 31 item 4): a scenario is a TOML file saying its terrain, start,
//! driving, duration, hazard and rover, so a rover team describes its own ground without
//! writing Rust, and the catalogue itself is such files (`scenarios/`, one per name).
//!
//! ```toml
//! name = "my_slope"
//! description = "a 20 degree slope driven across at 0.3 m/s"
//! hazard = "normal"            # normal | risk | slip (what the evaluation counts it as)
//! rover = "asguard"            # asguard | husky | a profile file, relative to this file
//! duration_s = 30.0
//! # settle_s = 1.0, speed_jitter = 0.0, physics_hz = 400, family = "..." are optional
//!
//! [start]
//! at_m = [6.0, -9.0]
//! heading_deg = 90.0
//! # [start.jitter] position_m = 0.1, heading_deg = 2.0 (the defaults)
//!
//! [terrain]                    # only size_m is required
//! size_m = 32.0
//! bumps = [6.0, 0.02, 0.6]     # per 100 m^2, height sd (m), width (m)
//! [[terrain.ramps]]
//! angle_deg = 20.0
//! azimuth_rad = 0.0
//! start_m = 0.0
//! length_m = 12.0
//!
//! [drive]
//! script = [{ duration_s = 30.0, speed_mps = 0.3, yaw_rate_radps = 0.0 }]
//! ```
//!
//! `[imu]` (every key of [`crate::ImuConfig`]) is optional; the IMU's rate is the rover
//! profile's, and a file that states another is refused. Every number must be finite, and the
//! sizes, times and frictions that make no ground or no drive are refused by key, so a file
//! never reaches the physics engine with a value it would panic or hang on.

use std::path::{Path, PathBuf};

use serde::Deserialize;
use thiserror::Error;

use crate::imu::ImuConfig;
use crate::scenario::{Drive, Hazard, Scenario, Start, StartJitter};
use crate::terrain::TerrainSpec;
use tipguard_profile::{ProfileError, RoverProfile};

/// Scenario files are small; anything larger is not one.
const SCENARIO_CAP_BYTES: u64 = tipguard_fileio::MIB;
/// The longest scenario, s: a simulation runs about 20x real time on one core here.
const MAX_DURATION_S: f32 = 3600.0;
/// The most heightfield cells (2048 x 2048, 16 MiB of heights).
const MAX_CELLS: f32 = 2048.0 * 2048.0;

/// A scenario file could not be read or is not a scenario the simulator can run.
#[derive(Debug, Error)]
pub enum ScenarioFileError {
    /// The file could not be read.
    #[error(transparent)]
    Read(#[from] tipguard_fileio::ReadFileError),
    /// The text is not a complete scenario (a key missing, unknown or of the wrong type).
    #[error("{}: not a scenario: {message}", path.display())]
    Parse {
        /// The file (`<catalogue>/name` for a shipped one).
        path: PathBuf,
        /// The TOML parser's reason, with the line.
        message: String,
    },
    /// A value makes no ground, start or drive.
    #[error("{}: `{key}` = {value} {why}", path.display())]
    Range {
        /// The file.
        path: PathBuf,
        /// The key, with its place (`terrain.rocks[2].radius_m`).
        key: String,
        /// Its value.
        value: f64,
        /// What it must be.
        why: &'static str,
    },
    /// The rover the file names cannot be used.
    #[error("{}: rover {rover:?}: {source}", path.display())]
    Rover {
        /// The file.
        path: PathBuf,
        /// What it names.
        rover: String,
        /// Why the profile cannot be used.
        source: ProfileError,
    },
    /// The file's IMU rate is not its rover's.
    #[error(
        "{}: `imu.rate_hz` = {file_hz} contradicts rover {rover:?}, whose IMU runs at \
         {profile_hz} Hz (leave it out: the rate is the profile's)",
        path.display()
    )]
    ImuRate {
        /// The file.
        path: PathBuf,
        /// Its rover.
        rover: String,
        /// The rate the file states.
        file_hz: u32,
        /// The profile's rate.
        profile_hz: u32,
    },
}

/// The file's shape: [`Scenario`] with the rover by name and the start heading in degrees.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ScenarioFile {
    name: String,
    description: String,
    hazard: Hazard,
    #[serde(default)]
    family: Option<String>,
    rover: String,
    duration_s: f32,
    #[serde(default = "default_settle_s")]
    settle_s: f32,
    #[serde(default)]
    speed_jitter: f32,
    #[serde(default = "default_physics_hz")]
    physics_hz: u32,
    start: StartFile,
    terrain: TerrainSpec,
    drive: Drive,
    #[serde(default)]
    imu: Option<ImuConfig>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StartFile {
    at_m: [f32; 2],
    heading_deg: f32,
    #[serde(default)]
    jitter: StartJitter,
}

fn default_settle_s() -> f32 {
    1.0
}

fn default_physics_hz() -> u32 {
    400
}

/// A scenario file read whole: the scenario and the rover profile it names, with the path
/// messages name that profile by (a closed loop obeys the profile's stopping model).
#[derive(Debug, Clone)]
pub struct ScenarioWithRover {
    /// The scenario, its rover's mechanics and IMU rate in it.
    pub scenario: Scenario,
    /// The rover profile the file names.
    pub profile: RoverProfile,
    /// Where that profile is (`profiles/asguard.toml` for a shipped one).
    pub profile_path: PathBuf,
}

impl Scenario {
    /// Reads and checks a scenario file (a regular file of at most 1 MiB); a rover profile it
    /// names by path is found relative to the file's folder.
    ///
    /// # Errors
    /// [`ScenarioFileError`] naming the file and the key.
    pub fn load(path: impl AsRef<Path>) -> Result<Scenario, ScenarioFileError> {
        Scenario::load_with_rover(path).map(|s| s.scenario)
    }

    /// [`Scenario::load`], keeping the rover profile the file names.
    ///
    /// # Errors
    /// As [`Scenario::load`].
    pub fn load_with_rover(path: impl AsRef<Path>) -> Result<ScenarioWithRover, ScenarioFileError> {
        let path = path.as_ref();
        let text = tipguard_fileio::read_to_string(path, SCENARIO_CAP_BYTES)?;
        Scenario::parse_with_rover(&text, path)
    }

    /// Parses and checks scenario text; `path` names it in errors and places a rover profile
    /// named by path.
    ///
    /// # Errors
    /// [`ScenarioFileError::Parse`] for a missing, unknown or mistyped key, `Range` for a
    /// value that makes no scenario, `Rover` and `ImuRate` for a rover that cannot be used.
    pub fn parse(text: &str, path: &Path) -> Result<Scenario, ScenarioFileError> {
        Scenario::parse_with_rover(text, path).map(|s| s.scenario)
    }

    /// [`Scenario::parse`], keeping the rover profile the file names.
    ///
    /// # Errors
    /// As [`Scenario::parse`].
    pub fn parse_with_rover(
        text: &str,
        path: &Path,
    ) -> Result<ScenarioWithRover, ScenarioFileError> {
        let parse_error = |message: String| ScenarioFileError::Parse {
            path: path.to_owned(),
            message,
        };
        let value: toml::Value = toml::from_str(text).map_err(|e| parse_error(e.to_string()))?;
        finite_numbers(&value, "", path)?;
        let file: ScenarioFile = value
            .try_into()
            .map_err(|e: toml::de::Error| parse_error(e.to_string()))?;
        let rover_error = |source| ScenarioFileError::Rover {
            path: path.to_owned(),
            rover: file.rover.clone(),
            source,
        };
        let (profile, profile_path) = match file.rover.as_str() {
            "asguard" => RoverProfile::load_or_shipped(None).map_err(rover_error)?,
            "husky" => (RoverProfile::husky(), PathBuf::from("profiles/husky.toml")),
            other => {
                let at = path.parent().unwrap_or(Path::new(".")).join(other);
                (RoverProfile::load(&at).map_err(rover_error)?, at)
            }
        };
        let mut imu = file.imu.clone().unwrap_or_default();
        if file.imu.is_some() && imu.rate_hz != profile.imu_rate_hz {
            return Err(ScenarioFileError::ImuRate {
                path: path.to_owned(),
                rover: file.rover.clone(),
                file_hz: imu.rate_hz,
                profile_hz: profile.imu_rate_hz,
            });
        }
        imu.rate_hz = profile.imu_rate_hz;
        let scenario = Scenario {
            name: file.name,
            description: file.description,
            hazard: file.hazard,
            family: file.family,
            terrain: file.terrain,
            start: Start {
                at_m: file.start.at_m,
                heading_rad: file.start.heading_deg.to_radians(),
            },
            start_jitter: file.start.jitter,
            speed_jitter: file.speed_jitter,
            drive: file.drive,
            duration_s: file.duration_s,
            settle_s: file.settle_s,
            rover: profile.rover.clone(),
            imu,
            physics_hz: file.physics_hz,
        };
        check_ranges(&scenario, path)?;
        Ok(ScenarioWithRover {
            scenario,
            profile,
            profile_path,
        })
    }
}

/// Every float in the file is finite (TOML writes `nan` and `inf`).
fn finite_numbers(value: &toml::Value, at: &str, path: &Path) -> Result<(), ScenarioFileError> {
    let key = |k: &str| {
        if at.is_empty() {
            k.to_owned()
        } else {
            format!("{at}.{k}")
        }
    };
    match value {
        toml::Value::Float(f) if !f.is_finite() => Err(ScenarioFileError::Range {
            path: path.to_owned(),
            key: at.to_owned(),
            value: *f,
            why: "must be a finite number",
        }),
        toml::Value::Table(t) => t
            .iter()
            .try_for_each(|(k, v)| finite_numbers(v, &key(k), path)),
        toml::Value::Array(a) => a
            .iter()
            .enumerate()
            .try_for_each(|(i, v)| finite_numbers(v, &format!("{at}[{i}]"), path)),
        _ => Ok(()),
    }
}

/// The values that make no ground, start or drive, refused by key.
fn check_ranges(s: &Scenario, path: &Path) -> Result<(), ScenarioFileError> {
    let t = &s.terrain;
    let positive = "must be above 0";
    let non_negative = "must be 0 or more";
    let cells = (t.size_m / t.cell_m).powi(2);
    let half = t.size_m / 2.0;
    let on_ground = |v: f32| v.abs() < half;
    let mut checks: Vec<(String, f32, bool, &'static str)> = vec![
        (
            "duration_s".into(),
            s.duration_s,
            s.duration_s > 0.0 && s.duration_s <= MAX_DURATION_S,
            "must be above 0 and at most an hour",
        ),
        (
            "settle_s".into(),
            s.settle_s,
            s.settle_s >= 0.0,
            non_negative,
        ),
        (
            "speed_jitter".into(),
            s.speed_jitter,
            (0.0..1.0).contains(&s.speed_jitter),
            "must be in [0, 1)",
        ),
        ("terrain.size_m".into(), t.size_m, t.size_m > 0.0, positive),
        (
            "terrain.cell_m".into(),
            t.cell_m,
            t.cell_m > 0.0 && t.cell_m * 4.0 <= t.size_m,
            "must be above 0 and at most a quarter of terrain.size_m",
        ),
        (
            "terrain.size_m".into(),
            t.size_m,
            cells <= MAX_CELLS,
            "over terrain.cell_m makes more than 2048 x 2048 heightfield cells",
        ),
        (
            "start.at_m[0]".into(),
            s.start.at_m[0],
            on_ground(s.start.at_m[0]),
            "must lie on the terrain (within half its size of the centre)",
        ),
        (
            "start.at_m[1]".into(),
            s.start.at_m[1],
            on_ground(s.start.at_m[1]),
            "must lie on the terrain (within half its size of the centre)",
        ),
        (
            "terrain.base_friction".into(),
            t.base_friction,
            t.base_friction >= 0.0,
            non_negative,
        ),
        (
            "terrain.bumps[2]".into(),
            t.bumps.2,
            t.bumps.2 > 0.0,
            "(the bumps' width) must be above 0",
        ),
    ];
    for (name, v) in [
        ("bumps[0]", t.bumps.0),
        ("bumps[1]", t.bumps.1),
        ("random_rocks[0]", t.random_rocks.0),
        ("random_rocks[1]", t.random_rocks.1),
        ("random_patches[0]", t.random_patches.0),
        ("random_patches[1]", t.random_patches.1),
    ] {
        checks.push((format!("terrain.{name}"), v, v >= 0.0, non_negative));
    }
    for (i, r) in t.ramps.iter().enumerate() {
        let a = r.angle_deg.abs();
        checks.push((
            format!("terrain.ramps[{i}].angle_deg"),
            r.angle_deg,
            a < 80.0,
            "must be steeper than -80 and less steep than 80 degrees",
        ));
        checks.push((
            format!("terrain.ramps[{i}].length_m"),
            r.length_m,
            r.length_m > 0.0,
            positive,
        ));
    }
    for (i, c) in t.craters.iter().enumerate() {
        for (k, v) in [("radius_m", c.radius_m), ("rim_width_m", c.rim_width_m)] {
            checks.push((format!("terrain.craters[{i}].{k}"), v, v > 0.0, positive));
        }
        for (k, v) in [("depth_m", c.depth_m), ("rim_height_m", c.rim_height_m)] {
            checks.push((
                format!("terrain.craters[{i}].{k}"),
                v,
                v >= 0.0,
                non_negative,
            ));
        }
    }
    for (i, r) in t.rocks.iter().enumerate() {
        checks.push((
            format!("terrain.rocks[{i}].radius_m"),
            r.radius_m,
            r.radius_m > 0.0,
            positive,
        ));
        checks.push((
            format!("terrain.rocks[{i}].protrusion_m"),
            r.protrusion_m,
            r.protrusion_m >= 0.0 && r.protrusion_m <= 2.0 * r.radius_m,
            "must be from 0 to the rock's diameter",
        ));
    }
    for (i, p) in t.patches.iter().enumerate() {
        checks.push((
            format!("terrain.patches[{i}].radius_m"),
            p.radius_m,
            p.radius_m > 0.0,
            positive,
        ));
        checks.push((
            format!("terrain.patches[{i}].friction"),
            p.friction,
            p.friction >= 0.0,
            non_negative,
        ));
    }
    match &s.drive {
        Drive::Script(segments) => {
            for (i, g) in segments.iter().enumerate() {
                checks.push((
                    format!("drive.script[{i}].duration_s"),
                    g.duration_s,
                    g.duration_s >= 0.0,
                    non_negative,
                ));
            }
        }
        Drive::Waypoints {
            points_m, reach_m, ..
        } => {
            checks.push((
                "drive.waypoints.reach_m".into(),
                *reach_m,
                *reach_m > 0.0,
                positive,
            ));
            checks.push((
                "drive.waypoints.points_m".into(),
                points_m.len() as f32,
                !points_m.is_empty(),
                "(their count) must be above 0",
            ));
        }
    }
    match checks.into_iter().find(|(_, _, ok, _)| !ok) {
        Some((key, value, _, why)) => Err(ScenarioFileError::Range {
            path: path.to_owned(),
            key,
            value: f64::from(value),
            why,
        }),
        None => Ok(()),
    }
}
