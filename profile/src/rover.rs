//! The rover's mechanics: what the simulator builds and the guards' geometry derives from.

use serde::{Deserialize, Serialize};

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
    /// Chassis centre of mass off the hub centre, forward and left, in m (0, 0: on the centre
    /// line). The whole rover's offset is the chassis mass's share of it
    /// ([`RoverConfig::com_forward_m`], [`RoverConfig::com_left_m`]).
    pub chassis_com_offset_m: [f32; 2],
    /// IMU position in the body frame, in m (0.0, 0.0, 0.08: on the chassis top).
    pub imu_mount_m: [f32; 3],
    /// How the IMU is turned on its mount: the sensor frame's orientation in the body frame as
    /// roll, pitch, yaw in degrees (extrinsic x, then y, then z: body = Rz Ry Rx sensor).
    /// (0, 0, 0): the sensor's axes are the body's. The simulator writes its IMU in the sensor
    /// frame; the tilt and stability guards turn each sample back into the body frame
    /// (`tilt.imu_rotation_rpy_deg`), while the learned detector learns the sensor frame as it
    /// is recorded.
    pub imu_rotation_rpy_deg: [f32; 3],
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
        crate::RoverProfile::asguard().rover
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

    /// The whole rover's centre of mass ahead of the hub centre, in m.
    pub fn com_forward_m(&self) -> f32 {
        self.chassis_mass_kg * self.chassis_com_offset_m[0] / self.total_mass_kg()
    }

    /// The whole rover's centre of mass left of the centre line, in m.
    pub fn com_left_m(&self) -> f32 {
        self.chassis_mass_kg * self.chassis_com_offset_m[1] / self.total_mass_kg()
    }

    /// Principal moments of inertia about the whole rover's centre of mass, body x, y, z, in
    /// kg m^2: the chassis as a solid box of its size and mass (as the simulator builds it),
    /// each wheel as a point mass at its hub, both moved to the centre of mass (parallel axes;
    /// the small products of inertia of an offset centre of mass are left out). For the
    /// AsguardIV-like rover 0.344, 0.697, 0.922: what the stability guard's `inertia_kgm2`
    /// must say.
    pub fn inertia_kgm2(&self) -> [f32; 3] {
        let [cl, cw, ch] = self.chassis_size_m;
        let m = self.chassis_mass_kg;
        let com = [
            self.com_forward_m(),
            self.com_left_m(),
            self.com_over_hubs_m(),
        ];
        // The chassis's centre and the four hubs, in the body frame, with their masses.
        let [ox, oy] = self.chassis_com_offset_m;
        let chassis = ([ox, oy, self.chassis_com_over_hubs_m], m);
        let (l, t) = (0.5 * self.wheelbase_m, 0.5 * self.track_m);
        let hubs =
            [[l, t], [l, -t], [-l, t], [-l, -t]].map(|[x, y]| ([x, y, 0.0], self.wheel_mass_kg));
        let mut inertia = [
            m / 12.0 * (cw * cw + ch * ch),
            m / 12.0 * (cl * cl + ch * ch),
            m / 12.0 * (cl * cl + cw * cw),
        ];
        for (p, mass) in std::iter::once(chassis).chain(hubs) {
            let d = [p[0] - com[0], p[1] - com[1], p[2] - com[2]];
            inertia[0] += mass * (d[1] * d[1] + d[2] * d[2]);
            inertia[1] += mass * (d[0] * d[0] + d[2] * d[2]);
            inertia[2] += mass * (d[0] * d[0] + d[1] * d[1]);
        }
        inertia
    }

    /// Height of the whole rover's centre of mass over the hub plane, in m.
    pub fn com_over_hubs_m(&self) -> f32 {
        self.com_height_m() - self.wheel_radius_m
    }

    /// The static tip-over angles of this rover's geometry, by the tilt guard's own formula ([`tipguard_policies::TipAngles`]): the tilt
    /// table (`tilt_table_tip_angle`) checks that formula against the physics.
    pub fn tip_angles(&self) -> tipguard_policies::TipAngles {
        tipguard_policies::TipAngles::new(
            f64::from(self.track_m),
            f64::from(self.wheelbase_m),
            f64::from(self.com_height_m()),
            f64::from(self.com_forward_m()),
            f64::from(self.com_left_m()),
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
}
