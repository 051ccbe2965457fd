//! IMU synthesis: specific force and body rates at the mount, averaged over each output
//! interval, with white noise, bias random walk and saturation.

use rapier3d::prelude::*;
use serde::{Deserialize, Serialize};
use tipguard_policies::ImuMount;
use tipguard_trials::ImuVector;

use crate::rng::Rng;
use tipguard_profile::RoverConfig;

/// Error model of the IMU. Defaults are of a tactical-grade MEMS IMU (the class of an
/// ADIS16495 or an STIM300), with the continuous-time densities turned into per-sample
/// standard deviations as sigma_d = density * sqrt(rate) and sigma_bias_step =
/// random_walk * sqrt(1 / rate).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuConfig {
    /// Output rate, in Hz (100, as in the paper).
    pub rate_hz: u32,
    /// Cut-off of the IMU mount, in Hz (8): the vibration isolator and the sensor's own
    /// low-pass filter together, modelled as one second-order Butterworth low-pass on the
    /// specific force and rates at the physics rate. Rigid spokes hitting the ground give
    /// impacts of several g over one physics step; a real IMU on a rimless-wheel rover shows
    /// the undulation at spokes x wheel revolutions per second instead.
    pub mount_cutoff_hz: f32,
    /// Accelerometer white-noise density, in m/s^2/sqrt(Hz) (6e-4, about 60 ug/sqrt(Hz)).
    pub accel_noise_density: f32,
    /// Gyro white-noise density, in rad/s/sqrt(Hz) (5e-5, about 0.17 deg/sqrt(h)).
    pub gyro_noise_density: f32,
    /// Accelerometer bias random walk, in m/s^2/sqrt(s) (1e-4).
    pub accel_bias_random_walk: f32,
    /// Gyro bias random walk, in rad/s/sqrt(s) (2e-6).
    pub gyro_bias_random_walk: f32,
    /// Standard deviation of the accelerometer turn-on bias, in m/s^2 (0.02).
    pub accel_turn_on_bias: f32,
    /// Standard deviation of the gyro turn-on bias, in rad/s (5e-4, about 0.03 deg/s).
    pub gyro_turn_on_bias: f32,
    /// Accelerometer range, +-, in m/s^2 (78.5 = 8 g).
    pub accel_range: f32,
    /// Gyro range, +-, in rad/s (8.73 = 500 deg/s).
    pub gyro_range: f32,
}

impl Default for ImuConfig {
    fn default() -> Self {
        ImuConfig {
            rate_hz: 100,
            mount_cutoff_hz: 8.0,
            accel_noise_density: 6e-4,
            gyro_noise_density: 5e-5,
            accel_bias_random_walk: 1e-4,
            gyro_bias_random_walk: 2e-6,
            accel_turn_on_bias: 0.02,
            gyro_turn_on_bias: 5e-4,
            accel_range: 8.0 * crate::sim::GRAVITY_MPS2,
            gyro_range: 500f32.to_radians(),
        }
    }
}

/// The IMU mount: a second-order Butterworth low-pass per axis (bilinear transform),
/// run at the physics rate on the six ideal signals.
#[derive(Debug, Clone)]
pub struct MountFilter {
    b: [f64; 3],
    a: [f64; 2],
    x1: [f64; 6],
    x2: [f64; 6],
    y1: [f64; 6],
    y2: [f64; 6],
}

impl MountFilter {
    /// A filter with cut-off `cutoff_hz` at sample rate `rate_hz`, in steady state at
    /// `initial` (so a rover at rest starts without a transient).
    pub fn new(cutoff_hz: f32, rate_hz: f32, initial: [f64; 6]) -> MountFilter {
        let k = (std::f64::consts::PI * f64::from(cutoff_hz) / f64::from(rate_hz)).tan();
        let q = std::f64::consts::FRAC_1_SQRT_2;
        let norm = 1.0 / (1.0 + k / q + k * k);
        let b0 = k * k * norm;
        MountFilter {
            b: [b0, 2.0 * b0, b0],
            a: [2.0 * (k * k - 1.0) * norm, (1.0 - k / q + k * k) * norm],
            x1: initial,
            x2: initial,
            y1: initial,
            y2: initial,
        }
    }

    /// Filters one step of the six signals.
    pub fn apply(&mut self, x: [f64; 6]) -> [f64; 6] {
        let mut y = [0.0; 6];
        for k in 0..6 {
            y[k] = self.b[0] * x[k] + self.b[1] * self.x1[k] + self.b[2] * self.x2[k]
                - self.a[0] * self.y1[k]
                - self.a[1] * self.y2[k];
            self.x2[k] = self.x1[k];
            self.x1[k] = x[k];
            self.y2[k] = self.y1[k];
            self.y1[k] = y[k];
        }
        y
    }
}

/// Turns ideal averaged samples into measured ones: bias, noise, saturation.
#[derive(Debug, Clone)]
pub struct ImuErrors {
    cfg: ImuConfig,
    rng: Rng,
    bias: [f64; 6],
}

impl ImuErrors {
    /// Draws the turn-on biases from `seed`.
    pub fn new(cfg: &ImuConfig, seed: u64) -> ImuErrors {
        let mut rng = Rng::new(seed, "imu");
        let mut bias = [0.0; 6];
        for (k, b) in bias.iter_mut().enumerate() {
            let s = if k < 3 {
                cfg.accel_turn_on_bias
            } else {
                cfg.gyro_turn_on_bias
            };
            *b = f64::from(s) * rng.normal();
        }
        ImuErrors {
            cfg: cfg.clone(),
            rng,
            bias,
        }
    }

    /// One measured sample from the ideal one (`[fx, fy, fz, wx, wy, wz]`, body frame).
    pub fn measure(&mut self, ideal: [f64; 6]) -> ImuVector {
        let rate = f64::from(self.cfg.rate_hz);
        let mut out = [0.0f32; 6];
        for k in 0..6 {
            let (density, walk, range) = if k < 3 {
                (
                    self.cfg.accel_noise_density,
                    self.cfg.accel_bias_random_walk,
                    self.cfg.accel_range,
                )
            } else {
                (
                    self.cfg.gyro_noise_density,
                    self.cfg.gyro_bias_random_walk,
                    self.cfg.gyro_range,
                )
            };
            self.bias[k] += f64::from(walk) / rate.sqrt() * self.rng.normal();
            let noise = f64::from(density) * rate.sqrt() * self.rng.normal();
            let v = (ideal[k] + self.bias[k] + noise) as f32;
            out[k] = v.clamp(-range, range);
        }
        out
    }
}

/// The IMU on the chassis, step by step: the specific force and body rates at its mount after
/// every physics step, through the mount's low-pass, averaged over each output interval, then
/// turned into the sensor's frame and given its errors. The one IMU model of every simulation
/// (a drive, the tilt table).
#[derive(Debug, Clone)]
pub(crate) struct ImuSynth {
    chassis: RigidBodyHandle,
    mount: Vector,
    sensor: ImuMount,
    filter: MountFilter,
    errors: ImuErrors,
    v_prev: Vector,
    acc: [f64; 6],
    steps: usize,
}

impl ImuSynth {
    /// An IMU on `chassis` as `cfg` mounts it, its filter in steady state at the current
    /// state of `world`, its errors drawn from `seed`.
    pub(crate) fn new(
        world: &PhysicsWorld,
        chassis: RigidBodyHandle,
        cfg: &RoverConfig,
        imu: &ImuConfig,
        physics_hz: u32,
        seed: u64,
    ) -> ImuSynth {
        let mount = Vector::from(cfg.imu_mount_m);
        let body = &world.bodies[chassis];
        let inv = body.rotation().inverse();
        let f0 = inv * -world.gravity;
        let w0 = inv * body.angvel();
        ImuSynth {
            chassis,
            mount,
            sensor: ImuMount::from_rpy_deg(cfg.imu_rotation_rpy_deg.map(f64::from)),
            filter: MountFilter::new(
                imu.mount_cutoff_hz,
                physics_hz as f32,
                [f0.x, f0.y, f0.z, w0.x, w0.y, w0.z].map(f64::from),
            ),
            errors: ImuErrors::new(imu, seed),
            v_prev: Self::velocity(world, chassis, mount),
            acc: [0.0; 6],
            steps: 0,
        }
    }

    fn velocity(world: &PhysicsWorld, chassis: RigidBodyHandle, mount: Vector) -> Vector {
        let b = &world.bodies[chassis];
        b.velocity_at_point(b.position().transform_point(mount))
    }

    /// Takes in the physics step of length `dt` that `world` has just made.
    pub(crate) fn after_step(&mut self, world: &PhysicsWorld, dt: f32) {
        let chassis = &world.bodies[self.chassis];
        let inv = chassis.rotation().inverse();
        let v = Self::velocity(world, self.chassis, self.mount);
        let a = (v - self.v_prev) / dt;
        self.v_prev = v;
        let f_body = inv * (a - world.gravity);
        let w_body = inv * chassis.angvel();
        let mounted = self
            .filter
            .apply([f_body.x, f_body.y, f_body.z, w_body.x, w_body.y, w_body.z].map(f64::from));
        for (a, m) in self.acc.iter_mut().zip(mounted) {
            *a += m;
        }
        self.steps += 1;
    }

    /// The ideal sample of the steps taken in since the last one (`[fx, fy, fz, wx, wy, wz]`,
    /// body frame, their mean), and starts the next.
    pub(crate) fn take_ideal(&mut self) -> [f64; 6] {
        let n = self.steps as f64;
        let ideal = self.acc.map(|x| x / n);
        self.acc = [0.0; 6];
        self.steps = 0;
        ideal
    }

    /// What the sensor reports for `ideal`: in its own frame, turned on its mount, with its
    /// errors on its own axes.
    pub(crate) fn measure(&mut self, ideal: [f64; 6]) -> ImuVector {
        let [fx, fy, fz] = self.sensor.to_sensor([ideal[0], ideal[1], ideal[2]]);
        let [wx, wy, wz] = self.sensor.to_sensor([ideal[3], ideal[4], ideal[5]]);
        self.errors.measure([fx, fy, fz, wx, wy, wz])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mount_filter_passes_dc_and_damps_fast_impacts() {
        let mut f = MountFilter::new(15.0, 400.0, [9.81; 6]);
        let y = f.apply([9.81; 6]);
        assert!((y[0] - 9.81).abs() < 1e-9);
        // A one-step impulse of 40 m/s^2 comes out much smaller.
        let peak = (0..40)
            .map(|i| f.apply([if i == 0 { 49.81 } else { 9.81 }; 6])[2])
            .fold(0.0, f64::max);
        assert!(peak < 9.81 + 0.3 * 40.0, "{peak}");
        // 1 Hz undulation passes almost untouched.
        let mut f = MountFilter::new(15.0, 400.0, [0.0; 6]);
        let out: Vec<f64> = (0..4000)
            .map(|i| f.apply([(std::f64::consts::TAU * i as f64 / 400.0).sin(); 6])[0])
            .collect();
        let amp = out[2000..].iter().fold(0.0f64, |a, &b| a.max(b.abs()));
        assert!((amp - 1.0).abs() < 0.02, "{amp}");
    }

    #[test]
    fn saturation_clamps_to_the_range() {
        let cfg = ImuConfig::default();
        let mut e = ImuErrors::new(&cfg, 1);
        let s = e.measure([1000.0, -1000.0, 9.81, 100.0, -100.0, 0.0]);
        assert_eq!(s[0], cfg.accel_range);
        assert_eq!(s[1], -cfg.accel_range);
        assert_eq!(s[3], cfg.gyro_range);
        assert_eq!(s[4], -cfg.gyro_range);
        assert!((s[2] - 9.81).abs() < 0.2);
    }

    #[test]
    fn noise_has_the_documented_size() {
        let cfg = ImuConfig {
            accel_turn_on_bias: 0.0,
            accel_bias_random_walk: 0.0,
            ..ImuConfig::default()
        };
        let mut e = ImuErrors::new(&cfg, 2);
        let xs: Vec<f64> = (0..10_000)
            .map(|_| f64::from(e.measure([0.0; 6])[0]))
            .collect();
        let sd = (xs.iter().map(|x| x * x).sum::<f64>() / xs.len() as f64).sqrt();
        let expected = f64::from(cfg.accel_noise_density) * 10.0;
        assert!((sd / expected - 1.0).abs() < 0.05, "{sd} vs {expected}");
    }
}
