//! The rover: an AsguardIV / Coyote III-class chassis on four rimless spoked wheels.

use rapier3d::prelude::*;
use tipguard_profile::RoverConfig;

/// Collision group of the rover's own colliders (chassis and wheels never touch each other).
pub(crate) const ROVER_GROUP: Group = Group::GROUP_1;
/// Collision group of the ground: terrain, rocks, boulders, tilt tables.
pub(crate) const GROUND_GROUP: Group = Group::GROUP_2;

/// Hub positions in the body frame, in the order front-left, front-right, rear-left,
/// rear-right.
pub(crate) fn hub_positions(cfg: &RoverConfig) -> [Vector; 4] {
    let (l, t) = (0.5 * cfg.wheelbase_m, 0.5 * cfg.track_m);
    [
        Vector::new(l, t, 0.0),
        Vector::new(l, -t, 0.0),
        Vector::new(-l, t, 0.0),
        Vector::new(-l, -t, 0.0),
    ]
}

/// Handles of a rover inserted into a physics world.
#[derive(Debug, Clone)]
pub(crate) struct Rover {
    pub chassis: RigidBodyHandle,
    pub wheels: [RigidBodyHandle; 4],
    pub joints: [ImpulseJointHandle; 4],
}

/// Index of the left wheels in [`hub_positions`] order.
pub(crate) const LEFT_WHEELS: [usize; 2] = [0, 2];
/// Index of the right wheels in [`hub_positions`] order.
pub(crate) const RIGHT_WHEELS: [usize; 2] = [1, 3];

impl Rover {
    /// Inserts the rover with its body frame at `pose` (hub centre), wheels at rest.
    pub fn insert(world: &mut PhysicsWorld, cfg: &RoverConfig, pose: Pose) -> Rover {
        let own = InteractionGroups::new(ROVER_GROUP, GROUND_GROUP, InteractionTestMode::And);
        let [cl, cw, ch] = cfg.chassis_size_m;
        let c = cfg.chassis_com_over_hubs_m;
        let [ox, oy] = cfg.chassis_com_offset_m;
        // Inertia of a solid box of the chassis's size and mass about its own centre.
        let m = cfg.chassis_mass_kg;
        let inertia = Vector::new(
            m / 12.0 * (cw * cw + ch * ch),
            m / 12.0 * (cl * cl + ch * ch),
            m / 12.0 * (cl * cl + cw * cw),
        );
        let chassis_body = RigidBodyBuilder::dynamic()
            .pose(pose)
            .additional_mass_properties(MassProperties::new(Vector::new(ox, oy, c), m, inertia))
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
        for (k, hub) in hub_positions(cfg).into_iter().enumerate() {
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
