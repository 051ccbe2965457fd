//! The rover: an AsguardIV / Coyote III-class chassis on four rimless spoked wheels.

use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};

/// Collision group of the rover's own colliders (chassis and wheels never touch each other).
pub(crate) const ROVER_GROUP: Group = Group::GROUP_1;
/// Collision group of the ground: terrain, rocks, boulders, tilt tables.
pub(crate) const GROUND_GROUP: Group = Group::GROUP_2;

/// Geometry, masses and drive limits of the rover. Body frame: x forward, y left, z up, origin
/// at the centre of the four wheel hubs.
///
/// The defaults are of the AsguardIV class: about 1.0 x 0.6 m footprint, 12 kg, four driven
/// rimless wheels of five spokes with radius 0.2 m, skid steering. With them:
///
/// | quantity | formula | default |
/// |---|---|---|
/// | centre-of-mass height over flat ground `h` | [`RoverConfig::com_height_m`] | 0.300 m |
/// | track `T` (between left and right wheel planes) | `track_m` | 0.50 m |
/// | wheelbase `2 l` (between axles) | `wheelbase_m` | 0.60 m |
/// | static tip angle sideways | atan((T/2)/h) | 39.8 deg |
/// | static tip angle fore and aft | atan(l/h), l = half wheelbase | 45.0 deg |
///
/// `h` is measured with a spoke pointing straight down; a rimless wheel standing on two
/// spokes lowers the hubs by up to r (1 - cos(36 deg)) = 38 mm and raises the tip angles.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoverConfig {
    /// Distance between front and rear axles, in m (0.60).
    pub wheelbase_m: f32,
    /// Distance between the left and right wheel planes, in m (0.50).
    pub track_m: f32,
    /// Wheel radius to the spoke tips, in m (0.20).
    pub wheel_radius_m: f32,
    /// Spokes per wheel (5).
    pub spokes: u32,
    /// Radius of a spoke capsule, in m (0.02).
    pub spoke_radius_m: f32,
    /// Mass of one wheel, in kg (0.75).
    pub wheel_mass_kg: f32,
    /// Mass of the chassis with its payload, in kg (9.0).
    pub chassis_mass_kg: f32,
    /// Height of the chassis centre of mass over the hub plane, in m (0.1333, which puts the
    /// whole rover's centre of mass 0.30 m over flat ground).
    pub chassis_com_over_hubs_m: f32,
    /// Chassis box: length, width, height, in m (0.70, 0.36, 0.16); it sits centred on the
    /// hub plane, so its belly clears flat ground by r - height / 2 = 0.12 m.
    pub chassis_size_m: [f32; 3],
    /// IMU position in the body frame, in m (0.0, 0.0, 0.08: on the chassis top).
    pub imu_mount_m: [f32; 3],
    /// Largest wheel torque of each motor, in N m (25).
    pub motor_max_torque_nm: f32,
    /// Gain of the force-based velocity motor (100; the acceleration-based default stalls
    /// spoked wheels).
    pub motor_gain: f32,
    /// Friction coefficient of the spoke tips (1.0; the ground's friction map is combined with
    /// it by taking the ground's value, see `terrain`).
    pub wheel_friction: f32,
}

impl Default for RoverConfig {
    /// The rover of the shipped AsguardIV-like profile (`profiles/asguard.toml`): the one
    /// place its figures are written.
    fn default() -> Self {
        crate::profile::RoverProfile::asguard().rover
    }
}

impl RoverConfig {
    /// Total mass, in kg.
    pub fn total_mass_kg(&self) -> f32 {
        self.chassis_mass_kg + 4.0 * self.wheel_mass_kg
    }

    /// Height of the whole rover's centre of mass over flat ground (a spoke straight down), m.
    pub fn com_height_m(&self) -> f32 {
        let r = self.wheel_radius_m;
        (self.chassis_mass_kg * (r + self.chassis_com_over_hubs_m) + 4.0 * self.wheel_mass_kg * r)
            / self.total_mass_kg()
    }

    /// Height of the whole rover's centre of mass over the hub plane, in m.
    pub fn com_over_hubs_m(&self) -> f32 {
        self.com_height_m() - self.wheel_radius_m
    }

    /// The static tip-over angles of this rover's geometry (its centre of mass on the centre
    /// line), by the tilt guard's own formula ([`tipguard_policies::TipAngles`]): the tilt
    /// table (`tilt_table_tip_angle`) checks that formula against the physics.
    fn tip_angles(&self) -> tipguard_policies::TipAngles {
        tipguard_policies::TipAngles::new(
            f64::from(self.track_m),
            f64::from(self.wheelbase_m),
            f64::from(self.com_height_m()),
            0.0,
            0.0,
        )
    }

    /// Static tip-over angle sideways, atan((T/2)/h), in rad (0.695 = 39.8 deg by default).
    pub fn static_tip_angle_side_rad(&self) -> f32 {
        self.tip_angles().left_rad as f32
    }

    /// Static tip-over angle fore and aft, atan(l/h) with l the half wheelbase, in rad
    /// (0.785 = 45 deg by default).
    pub fn static_tip_angle_fore_aft_rad(&self) -> f32 {
        self.tip_angles().forward_rad as f32
    }

    /// Effective rolling radius of a rimless wheel: the mean hub height over a spoke's
    /// stride, r sin(pi/n) / (pi/n), in m (0.187 for r = 0.2 m, 5 spokes).
    pub fn rolling_radius_m(&self) -> f32 {
        let half = std::f32::consts::PI / self.spokes as f32;
        self.wheel_radius_m * half.sin() / half
    }

    /// Hub positions in the body frame, in the order front-left, front-right, rear-left,
    /// rear-right.
    pub fn hub_positions(&self) -> [Vector; 4] {
        let (l, t) = (0.5 * self.wheelbase_m, 0.5 * self.track_m);
        [
            Vector::new(l, t, 0.0),
            Vector::new(l, -t, 0.0),
            Vector::new(-l, t, 0.0),
            Vector::new(-l, -t, 0.0),
        ]
    }
}

/// Handles of a rover inserted into a physics world.
#[derive(Debug, Clone)]
pub(crate) struct Rover {
    pub chassis: RigidBodyHandle,
    pub wheels: [RigidBodyHandle; 4],
    pub joints: [ImpulseJointHandle; 4],
}

/// Index of the left wheels in [`RoverConfig::hub_positions`] order.
pub(crate) const LEFT_WHEELS: [usize; 2] = [0, 2];
/// Index of the right wheels in [`RoverConfig::hub_positions`] order.
pub(crate) const RIGHT_WHEELS: [usize; 2] = [1, 3];

impl Rover {
    /// Inserts the rover with its body frame at `pose` (hub centre), wheels at rest.
    pub fn insert(world: &mut PhysicsWorld, cfg: &RoverConfig, pose: Pose) -> Rover {
        let own = InteractionGroups::new(ROVER_GROUP, GROUND_GROUP, InteractionTestMode::And);
        let [cl, cw, ch] = cfg.chassis_size_m;
        let c = cfg.chassis_com_over_hubs_m;
        // Inertia of a solid box of the chassis's size and mass about its own centre.
        let m = cfg.chassis_mass_kg;
        let inertia = Vector::new(
            m / 12.0 * (cw * cw + ch * ch),
            m / 12.0 * (cl * cl + ch * ch),
            m / 12.0 * (cl * cl + cw * cw),
        );
        let chassis_body = RigidBodyBuilder::dynamic()
            .pose(pose)
            .additional_mass_properties(MassProperties::new(Vector::new(0.0, 0.0, c), m, inertia))
            .can_sleep(false);
        let chassis_collider = ColliderBuilder::cuboid(0.5 * cl, 0.5 * cw, 0.5 * ch)
            .density(0.0)
            .friction(0.6)
            .collision_groups(own);
        let (chassis, _) = world.insert(chassis_body, chassis_collider);

        let r = cfg.wheel_radius_m;
        let rs = cfg.spoke_radius_m;
        let spokes: Vec<(Pose, SharedShape)> = (0..cfg.spokes)
            .map(|k| {
                let a = std::f32::consts::TAU * k as f32 / cfg.spokes as f32;
                // Spoke k points along (sin a, 0, -cos a) in the wheel frame: spoke 0 down.
                let dir = Vector::new(a.sin(), 0.0, -a.cos());
                (
                    Pose::IDENTITY,
                    SharedShape::capsule(Vector::ZERO, dir * (r - rs), rs),
                )
            })
            .collect();
        let mut wheels = [chassis; 4];
        let mut joints = [ImpulseJointHandle::invalid(); 4];
        for (k, hub) in cfg.hub_positions().into_iter().enumerate() {
            let wheel_pose = pose * Pose::from_translation(hub);
            let body = RigidBodyBuilder::dynamic()
                .pose(wheel_pose)
                .can_sleep(false);
            let collider = ColliderBuilder::compound(spokes.clone())
                .mass(cfg.wheel_mass_kg)
                .friction(cfg.wheel_friction)
                .collision_groups(own);
            let (wheel, _) = world.insert(body, collider);
            let joint = RevoluteJointBuilder::new(Vector::Y)
                .local_anchor1(hub)
                .local_anchor2(Vector::ZERO)
                .motor_model(MotorModel::ForceBased)
                .motor_velocity(0.0, cfg.motor_gain)
                .motor_max_force(cfg.motor_max_torque_nm);
            joints[k] = world.impulse_joints.insert(chassis, wheel, joint, true);
            wheels[k] = wheel;
        }
        Rover {
            chassis,
            wheels,
            joints,
        }
    }

    /// Sets the target spin of each wheel, in rad/s about its axle (positive rolls forward).
    pub fn set_wheel_speeds(&self, world: &mut PhysicsWorld, cfg: &RoverConfig, w: [f32; 4]) {
        for (h, speed) in self.joints.iter().zip(w) {
            if let Some(j) = world.impulse_joints.get_mut(*h, true) {
                j.data
                    .set_motor_velocity(JointAxis::AngX, speed, cfg.motor_gain);
            }
        }
    }
}
