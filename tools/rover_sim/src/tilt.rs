//! A tilt table: the classic test of a vehicle's static rollover angle, in simulation.

use rapier3d::prelude::*;
use tipguard_profile::TipDirection;
use tipguard_trials::{Trial, TrialMeta, TrialSource};

use crate::ImuConfig;
use crate::imu::ImuSynth;
use crate::rover::{GROUND_GROUP, ROVER_GROUP, Rover};
use crate::sim::{GRAVITY_MPS2, SimulateError};
use tipguard_profile::RoverConfig;

/// Which way the table tilts under the rover.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TiltDirection {
    /// About the rover's x axis: the rover tips over its right wheels.
    Sideways,
    /// About the rover's y axis: the rover tips over its rear wheels.
    ForeAft,
}

/// Physics rate of the tilt table, in Hz.
const TABLE_HZ: f32 = 400.0;
/// The table tilts quickly to this angle, in degrees, then slowly.
const FAST_UNTIL_DEG: f32 = 25.0;
/// Fast and slow tilt rates, in degrees per second.
const FAST_RATE_DEG_S: f32 = 5.0;
const SLOW_RATE_DEG_S: f32 = 0.5;
/// Holding torque of each wheel's brake on the table, in N m.
const BRAKE_TORQUE_NM: f32 = 1000.0;
/// Stiffness and damping of the brakes' hold, in N m/rad and N m s/rad.
const BRAKE_STIFFNESS: f32 = 1.0e4;
const BRAKE_DAMPING: f32 = 50.0;
/// The rover counts as tipping once its tilt exceeds the table's by this, in degrees.
const LIFT_DEG: f32 = 5.0;

/// Puts the rover on a high-friction table that steepens slowly (0.5 deg/s past 25 deg),
/// wheels braked, and returns the table angle at which the rover starts to tip over, in rad
/// (its tilt exceeds the table's by 5 deg), or `None` if it has not tipped by 80 deg.
///
/// Quasi-static, so it measures the static tip angle that [`RoverConfig`] documents:
/// atan((T/2)/h) sideways, atan(l/h) fore and aft.
pub fn tilt_table_tip_angle(cfg: &RoverConfig, direction: TiltDirection) -> Option<f32> {
    let toward = match direction {
        TiltDirection::Sideways => TipDirection::Right,
        TiltDirection::ForeAft => TipDirection::Backward,
    };
    let mut lifted = None;
    run_table(cfg, toward, |_, _, table_rad, excess_rad| {
        if excess_rad > LIFT_DEG.to_radians() {
            lifted = Some(table_rad);
            return false;
        }
        true
    });
    lifted
}

/// A simulated tilt-table test, as a rover team records one for `tipguard geometry`: the
/// IMU's recording (a trial at the IMU's rate, from the rover at rest on the level table
/// through the slow tilt to the fall a strap would catch), and the table angle at which the
/// rover truly started to tip, from the physics.
#[derive(Debug, Clone)]
pub struct TiltTest {
    /// The IMU's recording.
    pub trial: Trial,
    /// The chassis's tilt, from the physics, at the last moment it sat less than 0.2 deg
    /// further past the table than when the slow tilt began, in rad: where the wheels on the
    /// high side left the table for good, as an ideal IMU reads it.
    pub true_tip_rad: f32,
    /// The chassis's tilt toward that side at each sample, from the physics, in rad.
    pub true_tilt_rad: Vec<f32>,
}

/// The chassis has lifted off the table once it has turned past it by this, in degrees.
const TRUE_LIFT_DEG: f32 = 0.2;
/// The strap catches the rover once it has turned past the table by this, in degrees.
const CAUGHT_DEG: f32 = 20.0;

/// Tilts the rover of `cfg` on the table until it tips `toward` one side, with the IMU of
/// `imu` (its errors drawn from `seed`) recording, and stops once the strap catches it.
///
/// # Errors
/// [`SimulateError::BadRates`] for an IMU rate that does not divide the table's physics rate;
/// [`SimulateError::TooShort`] if the rover did not tip by 80 deg.
pub fn tilt_test(
    cfg: &RoverConfig,
    imu: &ImuConfig,
    toward: TipDirection,
    seed: u64,
) -> Result<TiltTest, SimulateError> {
    let physics_hz = TABLE_HZ as u32;
    if imu.rate_hz == 0 || !physics_hz.is_multiple_of(imu.rate_hz) {
        return Err(SimulateError::BadRates {
            physics_hz,
            imu_hz: imu.rate_hz,
        });
    }
    let substeps = (physics_hz / imu.rate_hz) as usize;
    let sample_ns = 1_000_000_000 / u64::from(imu.rate_hz);
    let (mut stamps, mut samples, mut true_tilt) = (Vec::new(), Vec::new(), Vec::new());
    let mut synth: Option<ImuSynth> = None;
    let mut steps = 0usize;
    let mut caught = false;
    // The slow tilt's (table angle, excess): the contact solver jitters by a few hundredths of
    // a degree, so the lift is the last moment the excess was still near its start.
    let mut slow: Vec<(f32, f32)> = Vec::new();
    run_table(cfg, toward, |world, chassis, table_rad, excess_rad| {
        let imu_now =
            synth.get_or_insert_with(|| ImuSynth::new(world, chassis, cfg, imu, physics_hz, seed));
        imu_now.after_step(world, 1.0 / TABLE_HZ);
        steps += 1;
        if steps.is_multiple_of(substeps) {
            let ideal = imu_now.take_ideal();
            stamps.push(stamps.len() as u64 * sample_ns);
            samples.push(imu_now.measure(ideal));
            let up = world.bodies[chassis].rotation().inverse() * Vector::Z;
            let (roll, pitch) = (up.y.atan2(up.z), (-up.x).atan2(up.z));
            true_tilt.push(match toward {
                TipDirection::Right => roll,
                TipDirection::Left => -roll,
                TipDirection::Forward => pitch,
                TipDirection::Backward => -pitch,
            });
        }
        if table_rad >= FAST_UNTIL_DEG.to_radians() {
            slow.push((table_rad, excess_rad));
        }
        caught = excess_rad > CAUGHT_DEG.to_radians();
        !caught
    });
    let seat = slow.first().map_or(0.0, |s| s.1);
    let true_tip = slow
        .iter()
        .rposition(|&(_, e)| e - seat <= TRUE_LIFT_DEG.to_radians())
        .map(|k| slow[k].0 + slow[k].1);
    let (Some(true_tip_rad), true) = (true_tip, caught) else {
        return Err(SimulateError::TooShort {
            duration_s: samples.len() as f32 / imu.rate_hz as f32,
        });
    };
    let mut meta = TrialMeta::named(format!("tilt_test_{}_s{seed}", toward.name()));
    meta.source = TrialSource::Simulated;
    meta.seed = Some(seed);
    meta.generator = Some(format!("tipguard-rover-sim {}", env!("CARGO_PKG_VERSION")));
    meta.notes = Some(format!(
        "tilt-table test: the rover at rest on a level table, braked, tilted to tip {} \
         ({FAST_RATE_DEG_S} deg/s to {FAST_UNTIL_DEG} deg, then {SLOW_RATE_DEG_S} deg/s) \
         until a strap catches it; true tip angle {:.2} deg",
        toward.name(),
        true_tip_rad.to_degrees()
    ));
    let trial = Trial::new(meta, stamps, samples, None, None)?;
    Ok(TiltTest {
        trial,
        true_tip_rad,
        true_tilt_rad: true_tilt,
    })
}

/// Runs the tilt table: the rover of `cfg` settles braked on the level table for 1 s, then the
/// table tilts so that the rover tips `toward` that side (5 deg/s to 25 deg, then 0.5 deg/s),
/// to 80 deg at most. After every physics step `step` is given the world, the chassis, the
/// table angle and how far the chassis has turned past the table (rad); it returns whether
/// to go on.
fn run_table(
    cfg: &RoverConfig,
    toward: TipDirection,
    mut step: impl FnMut(&PhysicsWorld, RigidBodyHandle, f32, f32) -> bool,
) {
    let dt = 1.0 / TABLE_HZ;
    let mut world = PhysicsWorld::new();
    world.gravity = Vector::new(0.0, 0.0, -GRAVITY_MPS2);
    world.integration_parameters.dt = dt;
    let groups = InteractionGroups::new(GROUND_GROUP, ROVER_GROUP, InteractionTestMode::And);
    const HALF_THICKNESS_M: f32 = 0.05;
    // The table's top face passes through the world origin; it turns about that point.
    let table = world.insert_body(RigidBodyBuilder::kinematic_position_based());
    world.insert_collider(
        ColliderBuilder::cuboid(2.0, 2.0, HALF_THICKNESS_M)
            .translation(Vector::new(0.0, 0.0, -HALF_THICKNESS_M))
            .friction(2.0)
            .friction_combine_rule(CoefficientCombineRule::Max)
            .collision_groups(groups),
        Some(table),
    );
    let hub = Vector::new(0.0, 0.0, cfg.wheel_radius_m + 0.005);
    // Brakes on: the drive motors' torque limit would let the wheels creep under the load of
    // a steep table and tilt the chassis before the rover tips.
    let braked = RoverConfig {
        motor_max_torque_nm: BRAKE_TORQUE_NM,
        ..cfg.clone()
    };
    let rover = Rover::insert(&mut world, &braked, Pose::from_translation(hub));
    for h in rover.joints {
        if let Some(j) = world.impulse_joints.get_mut(h, true) {
            // Hold each wheel at its mounting angle (a spoke straight down), like a brake.
            j.data
                .set_motor_position(JointAxis::AngX, 0.0, BRAKE_STIFFNESS, BRAKE_DAMPING);
        }
    }
    // Settle for 1 s.
    for _ in 0..(TABLE_HZ as usize) {
        world.step();
        if !step(&world, rover.chassis, 0.0, 0.0) {
            return;
        }
    }
    // The table's turn that tips the rover toward that side: right side down is a positive
    // roll (about +x), nose down a positive pitch (about +y).
    let (axis, sign) = match toward {
        TipDirection::Right => (Vector::X, 1.0),
        TipDirection::Left => (Vector::X, -1.0),
        TipDirection::Forward => (Vector::Y, 1.0),
        TipDirection::Backward => (Vector::Y, -1.0),
    };
    let mut angle_deg = 0.0f32;
    while angle_deg < 80.0 {
        let rate = if angle_deg < FAST_UNTIL_DEG {
            FAST_RATE_DEG_S
        } else {
            SLOW_RATE_DEG_S
        };
        angle_deg += rate * dt;
        let a = angle_deg.to_radians();
        let rot = Rotation::from_axis_angle(axis, sign * a);
        world.bodies[table].set_next_kinematic_position(Pose::from_rotation(rot));
        world.step();
        let up_body = world.bodies[rover.chassis].rotation().inverse() * Vector::Z;
        let tilt = up_body.z.clamp(-1.0, 1.0).acos();
        if !step(&world, rover.chassis, a, tilt - a) {
            return;
        }
    }
}
