//! The tilt guard: gravity direction against the rover's static tip-over angles.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::checks::{ConfigError, MIN_DURATION_MS, MIN_POSITIVE, check_closed, out_of_range};
use crate::mount::ImuMount;
use crate::units::ms_to_ns;
use crate::{Cause, Level};

/// Standard gravity (m/s^2).
pub const STANDARD_GRAVITY_MPS2: f64 = 9.806_65;

/// The accelerometer corrects the gravity estimate only while `|f|` is within this band around
/// 1 g: outside it the specific force is dominated by motion (impacts, free fall), not gravity,
/// and the estimate is carried by the gyro (or held, without the gyro).
const ACCEL_GATE_G: (f64, f64) = (0.5, 1.5);

/// A stamp interval longer than this many filter time constants re-initialises the estimate
/// from the accelerometer instead of integrating the gyro across the hole.
const REINIT_AFTER_TIME_CONSTANTS: f64 = 5.0;

/// `[tilt]`: the rover's static stability and the margins at which the tilt guard escalates.
///
/// The geometry defaults are placeholders for a rover of AsguardIV's size class (the paper gives
/// no dimensions): set them for the real rover.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltConfig {
    /// Whether the tilt guard may request levels at all.
    pub enabled: bool,
    /// Distance between the left and right wheel contact lines (m).
    pub track_m: f64,
    /// Distance between the front and rear axles (m).
    pub wheelbase_m: f64,
    /// Centre-of-mass height above the wheel contact plane (m).
    pub com_height_m: f64,
    /// Centre of mass ahead of the mid-point between the axles (m, + forward).
    pub com_forward_m: f64,
    /// Centre of mass left of the centre line (m, + left).
    pub com_left_m: f64,
    /// The IMU's mounting rotation: the sensor frame's orientation in the body frame as roll,
    /// pitch, yaw (degrees; body = Rz Ry Rx sensor, [`ImuMount`]). The tilt and the stability
    /// guard judge every sample in the body frame.
    pub imu_rotation_rpy_deg: [f64; 3],
    /// How uncertain the tip angles are (degrees, at least 0): each tip angle the guard judges
    /// by is the geometry's less this much. A geometry measured on a tilt table (`tipguard
    /// geometry`) gives its two-standard-deviation uncertainty here; 0 judges by the geometry
    /// as written.
    pub tip_angle_uncertainty_deg: f64,
    /// Time constant of the gravity-direction filter (ms).
    pub filter_time_constant_ms: f64,
    /// Propagate the gravity direction with the gyro between accelerometer corrections
    /// (a complementary filter); `false` is a plain low-pass of the specific force.
    pub use_gyro: bool,
    /// Warning when the margin to the nearest static tip angle is at most this (degrees).
    pub warning_margin_deg: f64,
    /// SlowDown at this margin (degrees).
    pub slow_down_margin_deg: f64,
    /// EmergencyStop at this margin (degrees).
    pub emergency_stop_margin_deg: f64,
    /// A level clears only once the margin exceeds its entry margin by this much (degrees).
    pub hysteresis_deg: f64,
    /// How far ahead the margin is extrapolated along its shrinking rate (ms); 0 judges the
    /// margin as it is. The levels are judged on the smaller of the margin now and the margin
    /// `lookahead_ms` ahead, so a fast approach to the tip angle escalates earlier and a slow
    /// one (or a margin that is growing) is judged as before.
    pub lookahead_ms: f64,
    /// Time constant of the low-pass on the margin's rate (ms): the gait's undulation (about
    /// 1.3 Hz for the simulated rover's rimless wheels) must not read as an approach.
    pub rate_time_constant_ms: f64,
}

impl Default for TiltConfig {
    fn default() -> TiltConfig {
        TiltConfig {
            enabled: true,
            track_m: 0.50,
            wheelbase_m: 0.60,
            com_height_m: 0.30,
            com_forward_m: 0.0,
            com_left_m: 0.0,
            imu_rotation_rpy_deg: [0.0; 3],
            tip_angle_uncertainty_deg: 0.0,
            filter_time_constant_ms: 200.0,
            use_gyro: true,
            warning_margin_deg: 20.0,
            slow_down_margin_deg: 11.0,
            emergency_stop_margin_deg: 10.0,
            hysteresis_deg: 2.0,
            lookahead_ms: 0.0,
            rate_time_constant_ms: 300.0,
        }
    }
}

impl TiltConfig {
    pub(crate) fn validate(&self) -> Result<(), ConfigError> {
        check_closed("tilt.track_m", self.track_m, MIN_POSITIVE, 100.0)?;
        check_closed("tilt.wheelbase_m", self.wheelbase_m, MIN_POSITIVE, 100.0)?;
        check_closed("tilt.com_height_m", self.com_height_m, MIN_POSITIVE, 100.0)?;
        let half_track = self.track_m / 2.0;
        if !(self.com_left_m.is_finite() && self.com_left_m.abs() < half_track) {
            return Err(out_of_range(
                "tilt.com_left_m",
                self.com_left_m,
                format!("|x| < tilt.track_m / 2 = {half_track}"),
            ));
        }
        let half_base = self.wheelbase_m / 2.0;
        if !(self.com_forward_m.is_finite() && self.com_forward_m.abs() < half_base) {
            return Err(out_of_range(
                "tilt.com_forward_m",
                self.com_forward_m,
                format!("|x| < tilt.wheelbase_m / 2 = {half_base}"),
            ));
        }
        for angle in self.imu_rotation_rpy_deg {
            check_closed("tilt.imu_rotation_rpy_deg", angle, -360.0, 360.0)?;
        }
        check_closed(
            "tilt.tip_angle_uncertainty_deg",
            self.tip_angle_uncertainty_deg,
            0.0,
            20.0,
        )?;
        check_closed(
            "tilt.filter_time_constant_ms",
            self.filter_time_constant_ms,
            MIN_DURATION_MS,
            60_000.0,
        )?;
        let min_tip_deg = TipAngles::from_config(self).min_rad().to_degrees();
        MarginBands::validate(
            "tilt",
            min_tip_deg,
            [
                self.warning_margin_deg,
                self.slow_down_margin_deg,
                self.emergency_stop_margin_deg,
            ],
        )?;
        check_closed("tilt.hysteresis_deg", self.hysteresis_deg, 0.0, 45.0)?;
        check_closed("tilt.lookahead_ms", self.lookahead_ms, 0.0, 10_000.0)?;
        check_closed(
            "tilt.rate_time_constant_ms",
            self.rate_time_constant_ms,
            MIN_DURATION_MS,
            60_000.0,
        )?;
        Ok(())
    }
}

/// The static tip-over angle in each direction (rad), from the rover's geometry: the tilt at
/// which the gravity line through the centre of mass leaves the wheel contact rectangle.
///
/// Sideways `atan((track/2 -+ com_left) / com_height)`, fore/aft
/// `atan((wheelbase/2 -+ com_forward) / com_height)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TipAngles {
    /// Rolling over the left wheels (rad).
    pub left_rad: f64,
    /// Rolling over the right wheels (rad).
    pub right_rad: f64,
    /// Pitching over the front axle, nose down (rad).
    pub forward_rad: f64,
    /// Pitching over the rear axle, nose up (rad).
    pub backward_rad: f64,
}

impl TipAngles {
    /// Tip angles of a rover with the given track, wheelbase and centre of mass (all m; CoM
    /// offsets + forward and + left of the wheel rectangle's centre).
    pub fn new(
        track_m: f64,
        wheelbase_m: f64,
        com_height_m: f64,
        com_forward_m: f64,
        com_left_m: f64,
    ) -> TipAngles {
        let angle = |lever_m: f64| (lever_m / com_height_m).atan();
        TipAngles {
            left_rad: angle(track_m / 2.0 - com_left_m),
            right_rad: angle(track_m / 2.0 + com_left_m),
            forward_rad: angle(wheelbase_m / 2.0 - com_forward_m),
            backward_rad: angle(wheelbase_m / 2.0 + com_forward_m),
        }
    }

    /// Tip angles of the `[tilt]` geometry, each less `tip_angle_uncertainty_deg`: the angles
    /// the guard judges by.
    pub fn from_config(config: &TiltConfig) -> TipAngles {
        TipAngles::new(
            config.track_m,
            config.wheelbase_m,
            config.com_height_m,
            config.com_forward_m,
            config.com_left_m,
        )
        .less(config.tip_angle_uncertainty_deg.to_radians())
    }

    /// Each angle less `rad`: the lower bound of angles known to within `rad`.
    pub fn less(self, rad: f64) -> TipAngles {
        TipAngles {
            left_rad: self.left_rad - rad,
            right_rad: self.right_rad - rad,
            forward_rad: self.forward_rad - rad,
            backward_rad: self.backward_rad - rad,
        }
    }

    /// The smallest of the four (rad).
    pub fn min_rad(&self) -> f64 {
        self.left_rad
            .min(self.right_rad)
            .min(self.forward_rad)
            .min(self.backward_rad)
    }

    /// Margin to the nearest tip angle (rad, negative past it) at `roll_rad` (+ right side down)
    /// and `pitch_rad` (+ nose down).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    #[inline]
    pub fn margin_rad(&self, roll_rad: f64, pitch_rad: f64) -> f64 {
        (self.right_rad - roll_rad)
            .min(self.left_rad + roll_rad)
            .min(self.forward_rad - pitch_rad)
            .min(self.backward_rad + pitch_rad)
    }
}

/// Entry margins of Warning, SlowDown and EmergencyStop with a hysteresis: the level ladder of
/// a guard that watches a margin (the tilt guard's, the stability guard's).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct MarginBands {
    /// Entry margins (rad) of Warning, SlowDown, EmergencyStop.
    entry_rad: [f64; 3],
    hysteresis_rad: f64,
}

impl MarginBands {
    /// Bands from entry margins in degrees (Warning, SlowDown, EmergencyStop) and a hysteresis
    /// in degrees.
    pub(crate) fn new(entry_deg: [f64; 3], hysteresis_deg: f64) -> MarginBands {
        MarginBands {
            entry_rad: entry_deg.map(f64::to_radians),
            hysteresis_rad: hysteresis_deg.to_radians(),
        }
    }

    /// Checks `[section]`'s `warning_margin_deg`, `slow_down_margin_deg` and
    /// `emergency_stop_margin_deg`: `0 < warning < min_tip_deg`, `0 < slow_down <= warning`,
    /// `0 <= emergency_stop <= slow_down`.
    pub(crate) fn validate(
        section: &str,
        min_tip_deg: f64,
        [warning, slow_down, stop]: [f64; 3],
    ) -> Result<(), ConfigError> {
        // Strictly below the tip angle: at equality a level rover would already warn.
        if !(warning.is_finite() && warning > 0.0 && warning < min_tip_deg) {
            return Err(out_of_range(
                format!("{section}.warning_margin_deg"),
                warning,
                format!("0 < x < the smallest static tip angle ({min_tip_deg:.2} deg)"),
            ));
        }
        if !(slow_down.is_finite() && slow_down > 0.0 && slow_down <= warning) {
            return Err(out_of_range(
                format!("{section}.slow_down_margin_deg"),
                slow_down,
                format!("0 < x <= {section}.warning_margin_deg ({warning})"),
            ));
        }
        if !(stop.is_finite() && stop >= 0.0 && stop <= slow_down) {
            return Err(out_of_range(
                format!("{section}.emergency_stop_margin_deg"),
                stop,
                format!("0 <= x <= {section}.slow_down_margin_deg ({slow_down})"),
            ));
        }
        Ok(())
    }

    fn entered(&self, margin_rad: f64, extra_rad: f64) -> Level {
        let [warning, slow_down, stop] = self.entry_rad;
        if margin_rad <= stop + extra_rad {
            Level::EmergencyStop
        } else if margin_rad <= slow_down + extra_rad {
            Level::SlowDown
        } else if margin_rad <= warning + extra_rad {
            Level::Warning
        } else {
            Level::Nominal
        }
    }

    /// The level at `margin_rad` for a guard now at `current`: a level is entered at its
    /// margin and kept until the margin exceeds it by the hysteresis.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    #[inline]
    pub(crate) fn level(&self, margin_rad: f64, current: Level) -> Level {
        let entered = self.entered(margin_rad, 0.0);
        let held = self.entered(margin_rad, self.hysteresis_rad).min(current);
        entered.max(held)
    }
}

/// One tilt guard update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TiltReading {
    /// Tilt about x (rad, + right side down), `atan2(u_y, u_z)` of the filtered specific-force
    /// direction `u`: the tilt in the body's y-z plane, which the left and right edges test.
    pub roll_rad: f32,
    /// Tilt about y (rad, + nose down), `atan2(-u_x, u_z)`: the tilt in the x-z plane.
    pub pitch_rad: f32,
    /// Margin to the nearest static tip angle (rad; negative once past it).
    pub margin_rad: f32,
    /// The margin's low-passed rate of change (rad/s; negative while it shrinks).
    pub margin_rate_radps: f32,
    /// The level the tilt guard requests (with hysteresis).
    pub level: Level,
}

impl TiltReading {
    /// `TILT` when the guard requests a level, else nothing.
    #[inline]
    pub fn cause(&self) -> Cause {
        if self.level > Level::Nominal {
            Cause::TILT
        } else {
            Cause::NONE
        }
    }
}

/// Estimates the gravity direction in the body frame and compares it with the static tip angles;
/// independent of the learned detector (defense in depth).
///
/// The estimate `u` is the unit direction of the specific force at rest (body up when level).
/// With `use_gyro`, each sample first propagates `u` by the body rates (`du/dt = -w x u`, the
/// motion of a world-fixed vector seen from the body) and then pulls it toward the measured
/// direction with weight `dt / (tau + dt)`: a complementary filter, quick under rotation and
/// immune to short accelerations. Without the gyro it is the same first-order low-pass on the
/// accelerometer direction alone.
///
/// Levels: EmergencyStop at margin `<= emergency_stop_margin_deg`, SlowDown at
/// `<= slow_down_margin_deg`, Warning at `<= warning_margin_deg`; a level is kept until the
/// margin exceeds its entry margin by `hysteresis_deg`.
///
/// With `lookahead_ms > 0` the margin judged is `m + T * min(0, dm/dt)`: the margin `T`
/// ahead if it keeps shrinking at its current rate (never more than the margin now). The
/// rate is the finite difference of the margin, low-passed with `rate_time_constant_ms`.
#[derive(Debug, Clone)]
pub struct TiltGuard {
    enabled: bool,
    tip: TipAngles,
    mount: ImuMount,
    time_constant_s: f64,
    reinit_after_ns: u64,
    use_gyro: bool,
    bands: MarginBands,
    lookahead_s: f64,
    rate_time_constant_s: f64,
    up: Option<Vector3<f64>>,
    last_stamp_ns: u64,
    /// The margin of the previous update and its low-passed rate (rad/s).
    last_margin_rad: Option<f64>,
    margin_rate_radps: f64,
    level: Level,
}

impl TiltGuard {
    /// A tilt guard from a validated configuration.
    pub fn new(config: &TiltConfig) -> TiltGuard {
        let time_constant_s = config.filter_time_constant_ms * 1.0e-3;
        TiltGuard {
            enabled: config.enabled,
            tip: TipAngles::from_config(config),
            mount: ImuMount::from_rpy_deg(config.imu_rotation_rpy_deg),
            time_constant_s,
            reinit_after_ns: ms_to_ns(config.filter_time_constant_ms * REINIT_AFTER_TIME_CONSTANTS),
            use_gyro: config.use_gyro,
            bands: MarginBands::new(
                [
                    config.warning_margin_deg,
                    config.slow_down_margin_deg,
                    config.emergency_stop_margin_deg,
                ],
                config.hysteresis_deg,
            ),
            lookahead_s: config.lookahead_ms * 1.0e-3,
            rate_time_constant_s: config.rate_time_constant_ms * 1.0e-3,
            up: None,
            last_stamp_ns: 0,
            last_margin_rad: None,
            margin_rate_radps: 0.0,
            level: Level::Nominal,
        }
    }

    /// The static tip angles in use.
    pub fn tip_angles(&self) -> &TipAngles {
        &self.tip
    }

    /// The level requested by the latest update.
    pub fn level(&self) -> Level {
        self.level
    }

    /// Forget the gravity estimate; the next sample initialises it from the accelerometer.
    /// The requested level is kept (the next update re-evaluates it with hysteresis).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn reset(&mut self) {
        self.up = None;
        self.last_margin_rad = None;
        self.margin_rate_radps = 0.0;
    }

    /// Update with one accepted sample: specific force (m/s^2) and body rates (rad/s) at the
    /// sensor stamp (ns). A non-finite input is ignored (the sample guard rejects those anyway)
    /// and the previous reading's level is kept.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn update(
        &mut self,
        stamp_ns: u64,
        accel_mps2: [f32; 3],
        gyro_radps: [f32; 3],
    ) -> TiltReading {
        let f = self.mount.to_body(accel_mps2);
        let w = self.mount.to_body(gyro_radps);
        let f_norm = f.norm();
        let finite = f.iter().chain(w.iter()).all(|x| x.is_finite());
        let measured = (finite && f_norm > 1.0e-6).then(|| f * (1.0 / f_norm));
        let gated = (ACCEL_GATE_G.0 * STANDARD_GRAVITY_MPS2
            ..=ACCEL_GATE_G.1 * STANDARD_GRAVITY_MPS2)
            .contains(&f_norm);

        let dt_ns = stamp_ns.saturating_sub(self.last_stamp_ns);
        let fresh = self.up.is_none() || dt_ns > self.reinit_after_ns;
        if finite && fresh {
            self.last_margin_rad = None;
            self.margin_rate_radps = 0.0;
        }
        if finite {
            self.up = match (self.up, measured) {
                (Some(up), _) if !fresh => {
                    let dt_s = dt_ns as f64 * 1.0e-9;
                    let mut u = up;
                    if self.use_gyro {
                        // u <- u - dt (w x u)
                        u -= w.cross(&u) * dt_s;
                    }
                    if let (Some(m), true) = (measured, gated) {
                        let alpha = dt_s / (self.time_constant_s + dt_s);
                        u = u * (1.0 - alpha) + m * alpha;
                    }
                    let n = u.norm();
                    if n > 1.0e-9 {
                        Some(u * (1.0 / n))
                    } else {
                        measured
                    }
                }
                (previous, measured) => measured.or(previous),
            };
            self.last_stamp_ns = stamp_ns;
        }

        let Some(u) = self.up else {
            return TiltReading {
                roll_rad: 0.0,
                pitch_rad: 0.0,
                margin_rad: self.tip.min_rad() as f32,
                margin_rate_radps: 0.0,
                level: self.level,
            };
        };
        let roll = u[1].atan2(u[2]);
        let pitch = (-u[0]).atan2(u[2]);
        let margin = self.tip.margin_rad(roll, pitch);
        if finite {
            if let Some(last) = self.last_margin_rad
                && dt_ns > 0
            {
                let dt_s = dt_ns as f64 * 1.0e-9;
                let beta = dt_s / (self.rate_time_constant_s + dt_s);
                self.margin_rate_radps += beta * ((margin - last) / dt_s - self.margin_rate_radps);
            }
            self.last_margin_rad = Some(margin);
        }
        let judged = margin + self.lookahead_s * self.margin_rate_radps.min(0.0);
        if self.enabled {
            self.level = self.bands.level(judged, self.level);
        }
        TiltReading {
            roll_rad: roll as f32,
            pitch_rad: pitch as f32,
            margin_rad: margin as f32,
            margin_rate_radps: self.margin_rate_radps as f32,
            level: self.level,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f32 = 9.81;
    const PERIOD_NS: u64 = 10_000_000;

    /// Specific force at rest for a rover rolled by `roll` (+ right down) and pitched by
    /// `pitch` (+ nose down), rad: world up seen from the body, times g.
    fn at_rest(roll: f64, pitch: f64) -> [f32; 3] {
        // Body = Rz(0) Ry(pitch) Rx(roll); world up in body = R^T e_z.
        let (sr, cr) = roll.sin_cos();
        let (sp, cp) = pitch.sin_cos();
        [
            (-sp * f64::from(G)) as f32,
            (cp * sr * f64::from(G)) as f32,
            (cp * cr * f64::from(G)) as f32,
        ]
    }

    fn settle(guard: &mut TiltGuard, accel: [f32; 3], samples: u64, start: u64) -> TiltReading {
        let mut reading = None;
        for i in 0..samples {
            reading = Some(guard.update((start + i) * PERIOD_NS, accel, [0.0; 3]));
        }
        reading.unwrap()
    }

    #[test]
    fn static_tip_angles_from_geometry() {
        let tip = TipAngles::new(0.5, 0.6, 0.25, 0.0, 0.0);
        assert!((tip.left_rad - 45f64.to_radians()).abs() < 1e-12);
        assert_eq!(tip.left_rad, tip.right_rad);
        assert!((tip.forward_rad - (0.3f64 / 0.25).atan()).abs() < 1e-12);
        assert_eq!(tip.forward_rad, tip.backward_rad);
        // CoM left and forward: easier to tip left and forward.
        let off = TipAngles::new(0.5, 0.6, 0.25, 0.1, 0.05);
        assert!((off.left_rad - (0.2f64 / 0.25).atan()).abs() < 1e-12);
        assert!((off.right_rad - (0.3f64 / 0.25).atan()).abs() < 1e-12);
        assert!((off.forward_rad - (0.2f64 / 0.25).atan()).abs() < 1e-12);
        assert!((off.backward_rad - (0.4f64 / 0.25).atan()).abs() < 1e-12);
    }

    #[test]
    fn level_at_rest_is_nominal_with_full_margin() {
        let mut g = TiltGuard::new(&crate::testing::round_tilt());
        let r = g.update(0, [0.0, 0.0, G], [0.0; 3]);
        assert_eq!(r.level, Level::Nominal);
        assert_eq!(r.roll_rad, 0.0);
        assert_eq!(r.pitch_rad, 0.0);
        assert!((f64::from(r.margin_rad) - 45f64.to_radians()).abs() < 1e-6);
    }

    #[test]
    fn roll_and_pitch_signs_follow_rep103() {
        let mut g = TiltGuard::new(&crate::testing::round_tilt());
        let r = g.update(0, at_rest(0.3, 0.0), [0.0; 3]);
        assert!((r.roll_rad - 0.3).abs() < 1e-6, "{r:?}");
        let mut g = TiltGuard::new(&crate::testing::round_tilt());
        let r = g.update(0, at_rest(0.0, 0.2), [0.0; 3]);
        assert!((r.pitch_rad - 0.2).abs() < 1e-6, "{r:?}");
        // Nose down: gravity pulls toward +x, the accelerometer reads -x.
        assert!(at_rest(0.0, 0.2)[0] < 0.0);
    }

    /// A vector of the body frame as a sensor turned by `rpy_deg` on its mount reads it.
    fn in_sensor_frame(rpy_deg: [f64; 3], body: [f32; 3]) -> [f32; 3] {
        let [r, p, y] = rpy_deg.map(f64::to_radians);
        let sensor = nalgebra::Rotation3::from_euler_angles(r, p, y).inverse()
            * Vector3::from(body.map(f64::from));
        [sensor.x as f32, sensor.y as f32, sensor.z as f32]
    }

    #[test]
    fn a_turned_imu_is_judged_in_the_body_frame_once_its_mount_is_said() {
        // A 30 deg roll seen by an IMU mounted a quarter turn about z and upside down: without
        // the mount the guard would judge the tilt about the wrong axis (the fore-aft limit
        // instead of the sideways one) or read the rover as upside down.
        let mount = [180.0, 0.0, 90.0];
        let turned = TiltConfig {
            imu_rotation_rpy_deg: mount,
            ..crate::testing::round_tilt()
        };
        for (roll, pitch) in [(0.0, 0.0), (0.52, 0.0), (0.0, 0.6), (-0.3, 0.25)] {
            let body = at_rest(roll, pitch);
            let gyro_body = [0.02f32, -0.01, 0.03];
            let mut aligned = TiltGuard::new(&crate::testing::round_tilt());
            let mut mounted = TiltGuard::new(&turned);
            let mut blind = TiltGuard::new(&crate::testing::round_tilt());
            for i in 0..300 {
                let stamp = i * PERIOD_NS;
                let a = aligned.update(stamp, body, gyro_body);
                let m = mounted.update(
                    stamp,
                    in_sensor_frame(mount, body),
                    in_sensor_frame(mount, gyro_body),
                );
                let b = blind.update(stamp, in_sensor_frame(mount, body), [0.0; 3]);
                assert_eq!(a.level, m.level, "roll {roll} pitch {pitch} sample {i}");
                assert!((a.margin_rad - m.margin_rad).abs() < 1e-4, "{a:?} {m:?}");
                assert!((a.roll_rad - m.roll_rad).abs() < 1e-4, "{a:?} {m:?}");
                if i == 299 {
                    // The mount matters: unturned, the sample reads as upside down.
                    assert_eq!(b.level, Level::EmergencyStop, "{b:?}");
                }
            }
        }
    }

    #[test]
    fn margins_escalate_with_tilt_in_every_direction() {
        // Default tip angle sideways 45 deg: Warning at 25, SlowDown at 31, stop at 37.
        for (roll_deg, pitch_deg, expected) in [
            (24.0, 0.0, Level::Nominal),
            (26.0, 0.0, Level::Warning),
            (-32.0, 0.0, Level::SlowDown),
            (38.0, 0.0, Level::EmergencyStop),
            (0.0, 20.0, Level::Nominal),
            (0.0, -36.0, Level::Warning),
            (0.0, 45.0, Level::EmergencyStop),
            (-120.0, 0.0, Level::EmergencyStop),
        ] {
            let mut g = TiltGuard::new(&crate::testing::round_tilt());
            let r = g.update(
                0,
                at_rest(f64::to_radians(roll_deg), f64::to_radians(pitch_deg)),
                [0.0; 3],
            );
            assert_eq!(
                r.level, expected,
                "roll {roll_deg} pitch {pitch_deg}: {r:?}"
            );
        }
    }

    #[test]
    fn hysteresis_keeps_the_level_until_the_margin_clears() {
        let mut g = TiltGuard::new(&TiltConfig {
            filter_time_constant_ms: 1.0, // follow the input almost at once
            ..crate::testing::round_tilt()
        });
        let deg = f64::to_radians;
        assert_eq!(
            settle(&mut g, at_rest(deg(32.0), 0.0), 5, 0).level,
            Level::SlowDown
        );
        // Back to 30 deg: margin 15, above 14 but within 14 + 2: still SlowDown.
        assert_eq!(
            settle(&mut g, at_rest(deg(30.0), 0.0), 5, 5).level,
            Level::SlowDown
        );
        // 28 deg: margin 17 clears SlowDown, still within the Warning band.
        assert_eq!(
            settle(&mut g, at_rest(deg(28.0), 0.0), 5, 10).level,
            Level::Warning
        );
        // 24 deg: margin 21 is within 20 + 2: Warning holds.
        assert_eq!(
            settle(&mut g, at_rest(deg(24.0), 0.0), 5, 15).level,
            Level::Warning
        );
        assert_eq!(
            settle(&mut g, at_rest(deg(22.0), 0.0), 5, 20).level,
            Level::Nominal
        );
    }

    #[test]
    fn low_pass_rejects_a_short_lateral_jolt() {
        let mut g = TiltGuard::new(&crate::testing::round_tilt());
        settle(&mut g, [0.0, 0.0, G], 50, 0);
        // 30 ms of 0.9 g sideways (a rock strike): the raw direction reads 42 deg of roll.
        let r = settle(&mut g, [0.0, 0.9 * G, G], 3, 50);
        assert_eq!(r.level, Level::Nominal, "{r:?}");
        // Sustained, it is a real tilt.
        let r = settle(&mut g, [0.0, 0.9 * G, G], 300, 53);
        assert!(r.level >= Level::SlowDown, "{r:?}");
    }

    #[test]
    fn gyro_carries_the_estimate_through_an_impact() {
        // Rolling right at 1 rad/s for 0.3 s while the accelerometer is saturated by an impact
        // (outside the 1 g gate): only the gyro can follow the roll.
        let config = TiltConfig {
            filter_time_constant_ms: 500.0,
            ..crate::testing::round_tilt()
        };
        let mut with_gyro = TiltGuard::new(&config);
        let mut without = TiltGuard::new(&TiltConfig {
            use_gyro: false,
            ..config
        });
        for guard in [&mut with_gyro, &mut without] {
            settle(guard, [0.0, 0.0, G], 10, 0);
        }
        let mut r_gyro = None;
        let mut r_plain = None;
        for i in 0..30u64 {
            let t = (10 + i) * PERIOD_NS;
            let impact = [0.0, 0.0, 3.0 * G];
            r_gyro = Some(with_gyro.update(t, impact, [1.0, 0.0, 0.0]));
            r_plain = Some(without.update(t, impact, [1.0, 0.0, 0.0]));
        }
        let (r_gyro, r_plain) = (r_gyro.unwrap(), r_plain.unwrap());
        assert!((r_gyro.roll_rad - 0.3).abs() < 0.01, "{r_gyro:?}");
        assert_eq!(r_plain.roll_rad, 0.0, "held without the gyro");
    }

    #[test]
    fn a_long_hole_reinitialises_from_the_accelerometer() {
        let mut g = TiltGuard::new(&crate::testing::round_tilt());
        settle(&mut g, [0.0, 0.0, G], 10, 0);
        let tilted = at_rest(0.5, 0.0);
        let r = g.update(10 * PERIOD_NS + 2_000_000_000, tilted, [0.0; 3]);
        assert!((r.roll_rad - 0.5).abs() < 1e-6, "{r:?}");
    }

    #[test]
    fn disabled_guard_reports_angles_but_requests_nothing() {
        let mut g = TiltGuard::new(&TiltConfig {
            enabled: false,
            ..crate::testing::round_tilt()
        });
        let r = g.update(0, at_rest(1.2, 0.0), [0.0; 3]);
        assert_eq!(r.level, Level::Nominal);
        assert!(r.margin_rad < 0.0);
        assert_eq!(r.cause(), Cause::NONE);
    }

    #[test]
    fn non_finite_input_is_ignored() {
        let mut g = TiltGuard::new(&crate::testing::round_tilt());
        g.update(0, at_rest(0.7, 0.0), [0.0; 3]);
        let r = g.update(PERIOD_NS, [f32::NAN, 0.0, G], [0.0; 3]);
        assert_eq!(r.level, Level::EmergencyStop);
        assert!(r.roll_rad.is_finite());
    }

    /// Rolls at `rate_deg_s` from `from_deg` (gyro and accelerometer consistent) and returns
    /// the roll (deg) at which the guard first requests EmergencyStop, if it does by 60 deg.
    fn stop_roll(config: &TiltConfig, from_deg: f64, rate_deg_s: f64) -> Option<f64> {
        let mut g = TiltGuard::new(config);
        let dt = PERIOD_NS as f64 * 1e-9;
        (0..)
            .map(|i| from_deg + rate_deg_s * dt * i as f64)
            .take_while(|roll| *roll <= 60.0)
            .enumerate()
            .find(|&(i, roll)| {
                let gyro = [rate_deg_s.to_radians() as f32, 0.0, 0.0];
                let r = g.update(i as u64 * PERIOD_NS, at_rest(roll.to_radians(), 0.0), gyro);
                r.level == Level::EmergencyStop
            })
            .map(|(_, roll)| roll)
    }

    #[test]
    fn lookahead_stops_a_fast_roll_earlier_and_a_still_rover_alike() {
        let base = crate::testing::round_tilt(); // tip 45 deg sideways, stop at a margin of 8
        let ahead = TiltConfig {
            lookahead_ms: 500.0,
            ..base.clone()
        };
        let plain = stop_roll(&base, 20.0, 10.0).unwrap();
        let early = stop_roll(&ahead, 20.0, 10.0).unwrap();
        assert!((36.5..=37.5).contains(&plain), "{plain}");
        // 10 deg/s for 0.5 s: the margin 5 deg ahead; the rate's low-pass has settled.
        assert!((31.5..=33.0).contains(&early), "{early}");
        // Standing still at 34 deg (margin 11): no stop with or without the look-ahead.
        for config in [&base, &ahead] {
            let mut g = TiltGuard::new(config);
            let r = settle(&mut g, at_rest(34f64.to_radians(), 0.0), 300, 0);
            assert_eq!(r.level, Level::SlowDown);
            assert!(r.margin_rate_radps.abs() < 1e-6, "{r:?}");
        }
        // Rolling back toward level (margin growing): judged on the margin as it is.
        let back = TiltConfig {
            lookahead_ms: 5000.0,
            ..base.clone()
        };
        let mut g = TiltGuard::new(&back);
        let mut last = None;
        for i in 0..100u64 {
            let roll = 35.0 - 0.1 * i as f64;
            let gyro = [(-10f64).to_radians() as f32, 0.0, 0.0];
            last = Some(g.update(i * PERIOD_NS, at_rest(roll.to_radians(), 0.0), gyro));
        }
        let r = last.unwrap();
        assert!(r.margin_rate_radps > 0.0, "{r:?}");
        assert_eq!(r.level, Level::Warning, "{r:?}");
    }
}
