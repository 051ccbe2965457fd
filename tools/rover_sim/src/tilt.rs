//! A tilt table: the classic test of a vehicle's static rollover angle, in simulation.

use rapier3d::prelude::*;

use crate::RoverConfig;
use crate::rover::{GROUND_GROUP, ROVER_GROUP, Rover};
use crate::sim::GRAVITY_MPS2;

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
    let mut angle_deg = 0.0f32;
    // Settle for 1 s.
    for _ in 0..(TABLE_HZ as usize) {
        world.step();
    }
    while angle_deg < 80.0 {
        let rate = if angle_deg < FAST_UNTIL_DEG {
            FAST_RATE_DEG_S
        } else {
            SLOW_RATE_DEG_S
        };
        angle_deg += rate * dt;
        let a = angle_deg.to_radians();
        let rot = match direction {
            TiltDirection::Sideways => Rotation::from_rotation_x(a),
            TiltDirection::ForeAft => Rotation::from_rotation_y(-a),
        };
        world.bodies[table].set_next_kinematic_position(Pose::from_rotation(rot));
        world.step();
        let up_body = world.bodies[rover.chassis].rotation().inverse() * Vector::Z;
        let tilt_deg = up_body.z.clamp(-1.0, 1.0).acos().to_degrees();
        if tilt_deg - angle_deg > LIFT_DEG {
            return Some(a);
        }
    }
    None
}
