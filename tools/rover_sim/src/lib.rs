//! tipguard-rover-sim: physics-based trials of an AsguardIV-class rover on rapier3d 0.36,
//! with ground truth the paper's real logs never had.
//!
//! # Overview
//! - [`RoverConfig`](tipguard_profile::RoverConfig) (crate `tipguard-profile`): geometry, masses and drive limits (defaults: AsguardIV / Coyote III
//!   class, 12 kg, 1.0 x 0.6 m footprint, four rimless 5-spoke wheels of 0.2 m, skid
//!   steering). Its docs tabulate the centre-of-mass height, track, wheelbase and the static
//!   tip angles they give; [`tilt_table_tip_angle`] measures them in simulation.
//! - [`TerrainSpec`] / [`Terrain`]: crater-analog heightfield (ramps, craters with rims,
//!   random bumps), rocks and boulders as sphere colliders, and friction patches applied per
//!   contact through a rapier contact-modification hook.
//! - [`Scenario`]: terrain, start, [`Drive`] (scripted [`Segment`]s or waypoint following),
//!   duration, [`Hazard`], rover and [`ImuConfig`]; a TOML file ([`Scenario::load`]), so a
//!   rover team describes its own ground. [`scenario`] looks one up by name in the catalogue
//!   ([`SCENARIOS`]), whose files are `scenarios/<name>.toml`.
//! - The dynamic families ([`DYNAMIC_FAMILIES`], [`Variant`]): tip-overs that inertia drives
//!   (a boulder under the uphill wheels on a cross slope, a crater rim under the downhill
//!   wheels, a ridge crest at speed, a rock strike at speed on a descent, a slide on loose soil
//!   into a curb), each a normal-driving twin, a near miss and a tip-over; their point of no
//!   return comes from the [`energy_margin`] (the motion toward an edge) as well as the static
//!   one. The `sweep` example explores a family at other severities.
//! - [`default_dataset`] and [`write_dataset`]: a paper-like dataset (60 trials, 301,533
//!   samples, the dynamic families' first held-out seeds included; [`dynamic_dataset`] is the
//!   families alone, 75 trials), train and held-out split, a `manifest.json` with every trial's events, on
//!   worker threads with a progress callback (the CLI's progress bar hangs on it).
//! - [`plot_trial`]: a PNG per trial like the paper's Figure 2; [`write_trial_files`]: CSV,
//!   sidecar and PNG of one trial into a folder (the `simulate --scenario` command's body).
//! - [`simulate`]`(&Scenario, seed) -> Trial`: physics at 400 Hz, IMU at 100 Hz, ground
//!   truth and labels per sample; a `tipguard_trials::Trial` ready to write.
//!
//! ```no_run
//! let s = tipguard_rover_sim::scenario("slip_loose_slope").unwrap();
//! let trial = tipguard_rover_sim::simulate(&s, 7).unwrap();
//! trial.write("slip_loose_slope_s7.csv").unwrap(); // and slip_loose_slope_s7.json
//! ```
//!
//! # Physics
//! World frame x east, y north, z up, gravity 9.80665 m/s^2 along -z. The heightfield is
//! parry's (y up) turned +90 degrees about x. The rover is a dynamic chassis (box collider,
//! mass and centre of mass set explicitly) and four wheels, each a compound of capsule spokes
//! on a revolute joint with a force-based velocity motor (gain 100, 25 N m), because the
//! default acceleration-based motor stalls spoked wheels. Chassis and wheels never collide
//! with each other (collision groups). Contact softness is rapier's default; a softer
//! contact made the rover sink without taming the spoke impacts.
//!
//! # IMU synthesis
//! At every physics step the velocity of the IMU mount point is differenced, gravity removed
//! (specific force a - g) and rotated into the body frame, together with the body rates.
//! Both go through the mount model ([`MountFilter`]: an 8 Hz second-order low-pass standing
//! for the isolator and the sensor's own filter; rigid spokes give several-g one-step
//! impacts otherwise) and are averaged over each 10 ms output interval. Then the error model
//! ([`ImuErrors`], defaults of a tactical MEMS IMU, documented on [`ImuConfig`]) adds
//! turn-on bias, bias random walk and white noise, and saturates. Everything random comes
//! from [`Rng`] streams of the seed, so a seed fixes the trial bit for bit.
//!
//! On flat ground at 0.3 m/s the accelerometer and gyro spectra peak at spokes x wheel
//! revolutions per second (1.28 Hz), with az between about 6.7 and 16 m/s^2 (sd 1.1): a
//! pivot over each spoke, then the next spoke landing. At 0.15 m/s the landings stand out
//! more as spikes between flat stretches; wheels of real rovers are less rigid.
//!
//! # Ground truth and labels
//! Per sample (state at the end of the interval): roll and pitch (ZYX) of the chassis; the
//! stability margin ([`stability_margin`]: the smallest angle, over the four edges of the
//! support polygon, by which gravity through the centre of mass must turn about the edge to
//! bring the centre of mass over it, gravity only, capped by 90 deg - tilt); the slip ratio
//! (wheel travel at the rolling radius against body travel along the body x axis, over the
//! trailing window of one spoke stride of wheel travel, at most 5 s; positive = spin,
//! negative = skid). Labels ([`label`]): `tipped_over` from the point of no return (start of
//! the last run of margin <= 0 before the tilt reaches 80 deg), `tip_over_risk` while the
//! margin is below [`RISK_MARGIN_RAD`] (10 deg; clears above 12 deg), `slip` while |slip
//! ratio| is above [`SLIP_RATIO_LIMIT`] (0.3; clears below 0.2), `normal` otherwise; gaps
//! shorter than [`MERGE_GAP_S`] inside a risk or slip episode are filled.
//!
//! # Catalogue
//! `flat`, `flat_speed_sweep` (0.1 to 0.5 m/s), `ascent_15/25/35` (forward ascent then backward descent), `descent_15/25/35`,
//! `cross_slope_25`, `turn_on_slope_20`, `boulder_climb`, `crater_rim` and
//! `waypoints_rough` (autonomous), `slip_loose_slope` (paper's trial 2),
//! `near_tip_over_descent` (trial 1) and `near_tip_over_rock_descent` (trial 3), which
//! recover, and `tip_over_cross_slope` and `tip_over_rock_descent`, which tip. At the
//! tested seed: near tip-overs give a risk onset and end normal; tip-overs give risk onset,
//! point of no return and tipped, in that order; `ascent_35` and `descent_35` touch the risk
//! limit too. Seeds move the start by up to 0.1 m and 2 deg ([`StartJitter`]) besides the
//! bumps and rocks (and, for the normal-driving scenarios, scale the speed by up to 25 %:
//! [`Scenario::speed_jitter`]), and some outcomes are chaotic: over the seeds tried,
//! `tip_over_rock_descent` tipped for 10 of 11 on training terrain and 5 of 8 on held-out
//! terrain; `ascent_35`, at the edge of the fore-aft tip angle, tips over backwards for 4 of
//! 6 seeds on training terrain (not seed 1) and none of 8 on held-out terrain;
//! `boulder_climb` gets a wheel stuck on its middle boulder for some seeds (labelled slip).
//!
//! # Figures (2-core VM, release build)
//! - Simulation speed: 30 to 57 times real time for one trial on one core (`summary` example).
//! - `cargo run --release -p tipguard-rover-sim --example dataset -- OUT 2`: the default
//!   dataset as it was then (45 trials and 268,655 samples, before the dynamic families), in
//!   53.0 s on 2 threads (34 MB of CSV), with the other engineers' builds running beside it.
//! - Tilt table (`--example tilt`): sideways 42.2 deg (formula 39.8, +6 %: the spoke capsules'
//!   radius widens the track by 2 x 0.02 m), fore and aft 46.0 deg (formula 45.0).
//!
//! # Not done yet
//! - Determinism is per build and platform (rapier without `enhanced-determinism`).
//! - The recorded margin (`stability_margin`) ignores inertial forces; the [`energy_margin`]
//!   counts the body's rotation toward an edge but only decides the point of no return (it
//!   also dips at bounces that are no pivot); both use the four wheels' polygon even when a
//!   wheel is in the air. The force-angle measure with the true accelerations is not
//!   recorded beside them yet.
//! - Spokes are rigid; the IMU mount filter, not the wheel, softens their landings.
//! - Held-out terrains differ from training ones by seed and by 25 % higher bumps and 50 %
//!   denser rocks; slopes, craters and patches are the same shapes.
//! - The picture needs a TrueType font on the machine (DejaVu Sans or `$TIPGUARD_FONT`).

#![forbid(unsafe_code)]
mod catalogue;
mod dataset;
mod dynamic;
mod imu;
mod plot;
mod rng;
mod rover;
mod scenario;
mod scenario_file;
mod sim;
mod terrain;
mod tilt;

pub use catalogue::{NORMAL_DRIVING, SCENARIOS, is_normal_driving, scenario};
pub use dataset::{
    DATASETS, DatasetEntry, DatasetError, HELD_OUT_SEED_BASE, ManifestEntry, NORMAL_SEED_BASE,
    Progress, RISK_SCENARIOS, Split, TrialFilesError, closed_loop_dataset,
    closed_loop_train_dataset, dataset, default_dataset, dynamic_dataset, dynamic_train_seeds,
    normal_dataset, write_dataset, write_trial_files,
};
pub use dynamic::{
    DYNAMIC_FAMILIES, Variant, dynamic_scenario_names, dynamic_variant, is_dynamic_twin,
};
pub use imu::{ImuConfig, ImuErrors, MountFilter};
pub use plot::{label_shade, plot_trial};
pub use rng::Rng;
pub use scenario::{Drive, Hazard, Scenario, Segment, Start, StartJitter};
pub use scenario_file::{ScenarioFileError, ScenarioWithRover};
pub use sim::{
    AFTER_TIP_S, ClosedLoopRun, GRAVITY_MPS2, Governor, MERGE_GAP_S, OpenLoop,
    RISK_CLEAR_MARGIN_RAD, RISK_MARGIN_RAD, SLIP_CLEAR_RATIO, SLIP_MAX_WINDOW_S, SLIP_RATIO_LIMIT,
    SimulateError, StepAt, energy_margin, events, label, simulate, simulate_closed_loop,
    stability_margin,
};
pub use terrain::{Crater, FrictionPatch, Ramp, Rock, Terrain, TerrainSpec};
pub use tilt::{TiltDirection, TiltTest, tilt_table_tip_angle, tilt_test};
