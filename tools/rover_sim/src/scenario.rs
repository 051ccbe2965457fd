//! Scenarios: terrain, start, driving, duration; each named, run with a seed.

use serde::{Deserialize, Serialize};

use crate::imu::ImuConfig;
use crate::terrain::TerrainSpec;
use tipguard_profile::RoverConfig;

/// One leg of a scripted (manual) manoeuvre: hold a speed and a yaw rate for a while.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Segment {
    /// How long, in s.
    pub duration_s: f32,
    /// Forward speed command, in m/s (negative drives backward; 0.1 to 0.5 in the paper).
    pub speed_mps: f32,
    /// Yaw-rate command, in rad/s (positive turns left), realised by skid steering.
    pub yaw_rate_radps: f32,
}

/// How the rover is driven (in a scenario file, `[drive]` with `script` or `waypoints`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum Drive {
    /// Scripted manual manoeuvre; after the last segment the rover stands still.
    Script(Vec<Segment>),
    /// Autonomous waypoint following (proportional heading control, slowing in turns);
    /// after the last waypoint the rover stands still.
    Waypoints {
        /// Waypoints in the world x-y plane, in m.
        points_m: Vec<[f32; 2]>,
        /// Cruise speed, in m/s.
        speed_mps: f32,
        /// A waypoint counts as reached within this distance, in m.
        reach_m: f32,
    },
}

/// Where the rover starts: hub centre over this point, body x along the heading.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Start {
    /// Position in the world x-y plane, in m.
    pub at_m: [f32; 2],
    /// Heading of the body x axis, in rad from world +x (counter-clockwise).
    pub heading_rad: f32,
}

/// Seeded variation of the start, so that trials of one scenario differ by more than their
/// bumps: the start moves by up to `position_m` in x and y and turns by up to `heading_deg`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartJitter {
    /// Largest offset along each of x and y, in m (0.1).
    pub position_m: f32,
    /// Largest heading change, in degrees (2).
    pub heading_deg: f32,
}

impl Default for StartJitter {
    fn default() -> Self {
        StartJitter {
            position_m: 0.1,
            heading_deg: 2.0,
        }
    }
}

/// What a scenario is to the evaluation (a scenario file's `hazard`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Hazard {
    /// Normal driving: every stop is a false one (a dynamic family's twin too).
    Normal,
    /// A run that may come close to tipping or tip: a near miss, a tip-over, a steep slope.
    /// Whether it tips is measured (its run without a supervisor), never taken from the file.
    Risk,
    /// Wheel slip and sliding without a tip-over risk: neither normal driving nor a risk run.
    Slip,
}

/// A complete description of one simulated trial; with a seed it fixes the trial exactly.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scenario {
    /// Catalogue name (`ascent_25`).
    pub name: String,
    /// One line for people.
    pub description: String,
    /// What the run is to the evaluation.
    pub hazard: Hazard,
    /// The dynamic family the scenario belongs to (`ridge_crest`), if any: per-family tables
    /// group its runs.
    pub family: Option<String>,
    /// The ground.
    pub terrain: TerrainSpec,
    /// Start pose.
    pub start: Start,
    /// Seeded variation of the start pose.
    pub start_jitter: StartJitter,
    /// Seeded variation of the driving speed: every speed and yaw-rate command is scaled by
    /// one factor drawn from [1 - j, 1 + j] per seed (0: off; 0.25 for the normal-driving
    /// scenarios of the catalogue, so training sees a range of gait frequencies).
    pub speed_jitter: f32,
    /// Driving.
    pub drive: Drive,
    /// Recorded duration, in s (a tipped rover ends the trial 3 s after it tipped).
    pub duration_s: f32,
    /// Unrecorded settling time at the start, wheels held, in s.
    pub settle_s: f32,
    /// Rover parameters.
    pub rover: RoverConfig,
    /// IMU error model.
    pub imu: ImuConfig,
    /// Physics rate, in Hz; a multiple of the IMU rate, at least 400.
    pub physics_hz: u32,
}

impl Scenario {
    /// The same scenario driven by another rover: the profile's mechanics and IMU rate (the
    /// physics rate must stay a multiple of it, which the simulation checks).
    pub fn with_rover(mut self, profile: &tipguard_profile::RoverProfile) -> Scenario {
        self.rover = profile.rover.clone();
        self.imu.rate_hz = profile.imu_rate_hz;
        self
    }

    /// Whether every stop in this scenario is a false one.
    pub fn is_normal_driving(&self) -> bool {
        self.hazard == Hazard::Normal
    }

    /// Normal driving with the default rover, IMU and physics rate, 1 s settling, in no
    /// family (the catalogue's scenarios are files: [`crate::scenario`]).
    pub fn new(
        name: &str,
        description: &str,
        terrain: TerrainSpec,
        start: Start,
        drive: Drive,
        duration_s: f32,
    ) -> Scenario {
        Scenario {
            name: name.to_owned(),
            description: description.to_owned(),
            hazard: Hazard::Normal,
            family: None,
            terrain,
            start,
            start_jitter: StartJitter::default(),
            speed_jitter: 0.0,
            drive,
            duration_s,
            settle_s: 1.0,
            rover: RoverConfig::default(),
            imu: ImuConfig::default(),
            physics_hz: 400,
        }
    }
}
