//! The dynamic stability guard: the force-angle stability measure (Papadopoulos and Rey, 1996)
//! over the support polygon's tip-over axes, from the measured specific force and the gyro.
//!
//! The tilt guard asks where gravity points; this guard asks where the net force on the centre
//! of mass points, inertial loads included: a rover sliding sideways into firm ground, braking
//! hard on a descent, or cresting a ridge at speed tips over with its tilt still well inside
//! the static tip angle.
//!
//! With the centre of mass at the origin of the body frame and the wheel contacts `p_i` around
//! the polygon, each tip-over axis is `a_i = unit(p_(i+1) - p_i)` and `l_i` is the normal from
//! the centre of mass to it. The net force on the body apart from the supports is
//! `f_r = -m f`, with `f` the specific force the accelerometer measures (at rest `f = +g` up,
//! so `f_r` is the weight), and the net moment `n_r = -(I w' + w x I w)` from the gyro (the
//! angular term). About axis `i` the force that tips is `f_i = (1 - a a^T) f_r` plus the couple
//! of the moment about the axis, `(l_i x (a a^T) n_r) / |l_i|`; the angle `theta_i` between it
//! and `l_i` is positive while the force line passes inside the polygon. The margin reported is
//! `min_i theta_i`, weighted by `|f_i| / (m g)` capped at 1 (the paper weights by `|f_i|`): a
//! rover losing its load (airborne over a crest) loses margin, a heavier load buys none. At rest
//! on level ground it equals the static tip angle of the tilt guard, so the same margins apply.
//!
//! The specific force and the angular acceleration are low-passed (`filter_time_constant_ms`):
//! a spoke's impact lasts a few ms and must not read as a load that tips. The accelerometer is
//! taken to sit at the centre of mass (its lever arm's centripetal term is not corrected).

use nalgebra::{Matrix3, Vector3};
use serde::{Deserialize, Serialize};

use crate::checks::{ConfigError, MIN_DURATION_MS, check_closed};
use crate::mount::ImuMount;
use crate::tilt::TiltConfig;
use crate::tilt::{MarginBands, STANDARD_GRAVITY_MPS2, TipAngles};
use crate::{Cause, Level};

/// A stamp interval longer than this many filter time constants restarts the filters from the
/// next sample instead of averaging across the hole.
const RESTART_AFTER_TIME_CONSTANTS: f64 = 5.0;

/// `[stability]`: the dynamic stability guard. Its geometry (track, wheelbase, centre of mass)
/// is the tilt guard's (`[tilt]`): one rover, one geometry.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StabilityConfig {
    /// Whether the guard may request levels at all.
    pub enabled: bool,
    /// Time constant of the low-pass on the specific force and the angular acceleration (ms).
    pub filter_time_constant_ms: f64,
    /// Include the angular term (the moment of the body's angular acceleration and rates).
    pub use_gyro: bool,
    /// The rover's mass (kg); only the angular term's scale against the force needs it.
    pub mass_kg: f64,
    /// Principal moments of inertia about the centre of mass, body x, y, z (kg m^2).
    pub inertia_kgm2: [f64; 3],
    /// Warning when the force-angle margin is at most this (degrees).
    pub warning_margin_deg: f64,
    /// SlowDown at this margin (degrees).
    pub slow_down_margin_deg: f64,
    /// EmergencyStop at this margin (degrees).
    pub emergency_stop_margin_deg: f64,
    /// A level clears only once the margin exceeds its entry margin by this much (degrees).
    pub hysteresis_deg: f64,
}

impl Default for StabilityConfig {
    /// Off, so that a policy which does not ask for it decides as before; the figures are
    /// the AsguardIV-like rover's (`profiles/asguard.toml`: 12 kg; the inertia of its chassis
    /// box and four wheels about the centre of mass), the margins the tilt guard's.
    fn default() -> StabilityConfig {
        StabilityConfig {
            enabled: false,
            filter_time_constant_ms: 200.0,
            use_gyro: true,
            mass_kg: 12.0,
            inertia_kgm2: [0.34, 0.70, 0.92],
            warning_margin_deg: 20.0,
            slow_down_margin_deg: 11.0,
            emergency_stop_margin_deg: 8.0,
            hysteresis_deg: 2.0,
        }
    }
}

impl StabilityConfig {
    /// Checks every key, with the tilt guard's geometry (for the static tip angle the margins
    /// must stay below).
    pub(crate) fn validate(&self, tilt: &TiltConfig) -> Result<(), ConfigError> {
        check_closed(
            "stability.filter_time_constant_ms",
            self.filter_time_constant_ms,
            MIN_DURATION_MS,
            60_000.0,
        )?;
        check_closed("stability.mass_kg", self.mass_kg, 1.0e-3, 1.0e6)?;
        for (axis, value) in ["x", "y", "z"].iter().zip(self.inertia_kgm2) {
            check_closed(
                &format!("stability.inertia_kgm2.{axis}"),
                value,
                1.0e-6,
                1.0e6,
            )?;
        }
        let min_tip_deg = TipAngles::from_config(tilt).min_rad().to_degrees();
        MarginBands::validate(
            "stability",
            min_tip_deg,
            [
                self.warning_margin_deg,
                self.slow_down_margin_deg,
                self.emergency_stop_margin_deg,
            ],
        )?;
        check_closed("stability.hysteresis_deg", self.hysteresis_deg, 0.0, 45.0)
    }
}

/// One stability guard update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StabilityReading {
    /// The force-angle margin (rad; negative once the net force points outside the polygon).
    pub margin_rad: f32,
    /// The magnitude of the filtered specific force, in g.
    pub load_g: f32,
    /// The level the guard requests (with hysteresis).
    pub level: Level,
}

impl StabilityReading {
    /// `STABILITY` when the guard requests a level, else nothing.
    #[inline]
    pub fn cause(&self) -> Cause {
        if self.level > Level::Nominal {
            Cause::STABILITY
        } else {
            Cause::NONE
        }
    }
}

/// One tip-over axis of the support polygon, in the body frame with the centre of mass at
/// the origin.
#[derive(Debug, Clone, Copy)]
struct TipAxis {
    /// Unit vector along the axis.
    axis: Vector3<f64>,
    /// The normal from the centre of mass to the axis.
    normal: Vector3<f64>,
    /// Its length (m).
    length: f64,
}

/// The force-angle guard. Built once from a validated configuration; [`StabilityGuard::update`]
/// per accepted sample allocates nothing.
#[derive(Debug, Clone)]
pub struct StabilityGuard {
    enabled: bool,
    axes: [TipAxis; 4],
    /// The tip angles' uncertainty (rad, `tilt.tip_angle_uncertainty_deg`): every axis's
    /// angle is judged less it, as the tilt guard judges each tip angle.
    uncertainty_rad: f64,
    mount: ImuMount,
    mass_kg: f64,
    inertia: Matrix3<f64>,
    use_gyro: bool,
    time_constant_s: f64,
    restart_after_ns: u64,
    bands: MarginBands,
    /// Filtered specific force (m/s^2), angular acceleration (rad/s^2), the last rates (rad/s).
    force: Option<Vector3<f64>>,
    angular_accel: Vector3<f64>,
    last_gyro: Vector3<f64>,
    last_stamp_ns: u64,
    level: Level,
}

impl StabilityGuard {
    /// A guard from a validated configuration and the tilt guard's geometry.
    pub fn new(config: &StabilityConfig, tilt: &TiltConfig) -> StabilityGuard {
        let (l, t, h) = (
            tilt.wheelbase_m / 2.0,
            tilt.track_m / 2.0,
            tilt.com_height_m,
        );
        let (fwd, left) = (tilt.com_forward_m, tilt.com_left_m);
        // Contacts around the polygon: front-left, front-right, rear-right, rear-left.
        let contacts = [
            Vector3::new(l - fwd, t - left, -h),
            Vector3::new(l - fwd, -t - left, -h),
            Vector3::new(-l - fwd, -t - left, -h),
            Vector3::new(-l - fwd, t - left, -h),
        ];
        let axes = std::array::from_fn(|i| {
            let (p, q) = (contacts[i], contacts[(i + 1) % 4]);
            let axis = (q - p).normalize();
            let normal = q - axis * q.dot(&axis);
            TipAxis {
                axis,
                normal,
                length: normal.norm(),
            }
        });
        let time_constant_s = config.filter_time_constant_ms * 1.0e-3;
        StabilityGuard {
            enabled: config.enabled,
            axes,
            uncertainty_rad: tilt.tip_angle_uncertainty_deg.to_radians(),
            mount: ImuMount::from_rpy_deg(tilt.imu_rotation_rpy_deg),
            mass_kg: config.mass_kg,
            inertia: Matrix3::from_diagonal(&Vector3::from(config.inertia_kgm2)),
            use_gyro: config.use_gyro,
            time_constant_s,
            restart_after_ns: crate::units::ms_to_ns(
                config.filter_time_constant_ms * RESTART_AFTER_TIME_CONSTANTS,
            ),
            bands: MarginBands::new(
                [
                    config.warning_margin_deg,
                    config.slow_down_margin_deg,
                    config.emergency_stop_margin_deg,
                ],
                config.hysteresis_deg,
            ),
            force: None,
            angular_accel: Vector3::zeros(),
            last_gyro: Vector3::zeros(),
            last_stamp_ns: 0,
            level: Level::Nominal,
        }
    }

    /// The force-angle margin (rad) of a net force `f_r` and moment `n_r` on the centre of
    /// mass (body frame), weighted by the force's magnitude against `m g`, capped at 1.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    fn margin(&self, f_r: &Vector3<f64>, n_r: &Vector3<f64>) -> f64 {
        let weight = self.mass_kg * STANDARD_GRAVITY_MPS2;
        let mut margin = f64::INFINITY;
        for a in &self.axes {
            let f_i = f_r - a.axis * f_r.dot(&a.axis);
            let n_i = a.axis * n_r.dot(&a.axis);
            let f_star = f_i + a.normal.cross(&n_i) / a.length;
            let magnitude = f_star.norm();
            if magnitude < 1.0e-9 {
                // No load across this axis at all (free fall): nothing holds the rover.
                margin = margin.min(0.0);
                continue;
            }
            // Signed angle from the normal to the force about the axis: positive while the
            // force line passes inside the polygon.
            let cross = a.normal.cross(&f_star).dot(&a.axis);
            let theta = (-cross).atan2(a.normal.dot(&f_star)) - self.uncertainty_rad;
            margin = margin.min(theta * (magnitude / weight).min(1.0));
        }
        margin
    }

    /// Update with one accepted sample: specific force (m/s^2) and body rates (rad/s) at the
    /// sensor stamp (ns). A non-finite input is ignored and the previous level is kept.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn update(
        &mut self,
        stamp_ns: u64,
        accel_mps2: [f32; 3],
        gyro_radps: [f32; 3],
    ) -> StabilityReading {
        let f = self.mount.to_body(accel_mps2);
        let w = self.mount.to_body(gyro_radps);
        let finite = f.iter().chain(w.iter()).all(|x| x.is_finite());
        if finite {
            let dt_ns = stamp_ns.saturating_sub(self.last_stamp_ns);
            match self.force {
                Some(filtered) if dt_ns > 0 && dt_ns <= self.restart_after_ns => {
                    let dt_s = dt_ns as f64 * 1.0e-9;
                    let alpha = dt_s / (self.time_constant_s + dt_s);
                    self.force = Some(filtered + (f - filtered) * alpha);
                    let raw = (w - self.last_gyro) / dt_s;
                    self.angular_accel += (raw - self.angular_accel) * alpha;
                }
                Some(_) if dt_ns == 0 => {}
                _ => {
                    self.force = Some(f);
                    self.angular_accel = Vector3::zeros();
                }
            }
            self.last_gyro = w;
            self.last_stamp_ns = stamp_ns;
        }
        let Some(force) = self.force else {
            return StabilityReading {
                margin_rad: f32::INFINITY,
                load_g: 0.0,
                level: self.level,
            };
        };
        let f_r = -force * self.mass_kg;
        let n_r = if self.use_gyro {
            let w = self.last_gyro;
            -(self.inertia * self.angular_accel + w.cross(&(self.inertia * w)))
        } else {
            Vector3::zeros()
        };
        let margin = self.margin(&f_r, &n_r);
        if self.enabled && finite {
            self.level = self.bands.level(margin, self.level);
        }
        StabilityReading {
            margin_rad: margin as f32,
            load_g: (force.norm() / STANDARD_GRAVITY_MPS2) as f32,
            level: self.level,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const G: f32 = 9.806_65;
    const PERIOD_NS: u64 = 10_000_000;

    fn guard() -> StabilityGuard {
        let config = StabilityConfig {
            enabled: true,
            use_gyro: false,
            ..crate::testing::quick_stability()
        };
        StabilityGuard::new(&config, &crate::testing::round_tilt())
    }

    fn settle(g: &mut StabilityGuard, f: [f32; 3], w: [f32; 3], n: u64) -> StabilityReading {
        let start = g.last_stamp_ns / PERIOD_NS + 1;
        let mut r = None;
        for i in 0..n {
            r = Some(g.update((start + i) * PERIOD_NS, f, w));
        }
        r.unwrap()
    }

    #[test]
    fn at_rest_on_level_ground_the_margin_is_the_static_tip_angle() {
        let mut g = guard();
        let r = settle(&mut g, [0.0, 0.0, G], [0.0; 3], 10);
        let tip = TipAngles::from_config(&crate::testing::round_tilt()).min_rad();
        assert!((f64::from(r.margin_rad) - tip).abs() < 1e-6, "{r:?}");
        assert_eq!(r.level, Level::Nominal);
        assert!((r.load_g - 1.0).abs() < 1e-6);
    }

    #[test]
    fn the_tip_angles_uncertainty_shrinks_the_margin_as_it_does_the_tilt_guards() {
        // A measured geometry's uncertainty: both physical guards judge by the tip angles less
        // it, at rest on a slope alike.
        let tilt = TiltConfig {
            tip_angle_uncertainty_deg: 1.5,
            ..crate::testing::round_tilt()
        };
        let config = StabilityConfig {
            enabled: true,
            use_gyro: false,
            ..crate::testing::quick_stability()
        };
        let mut g = StabilityGuard::new(&config, &tilt);
        let roll = 30f64.to_radians();
        let f = [
            0.0,
            (roll.sin() * f64::from(G)) as f32,
            (roll.cos() * f64::from(G)) as f32,
        ];
        let r = settle(&mut g, f, [0.0; 3], 50);
        let expected = TipAngles::from_config(&tilt).margin_rad(roll, 0.0);
        assert!(
            (f64::from(r.margin_rad) - expected).abs() < 1e-6,
            "{r:?} vs {expected}"
        );
    }

    #[test]
    fn at_rest_on_a_slope_it_agrees_with_the_tilt_guard() {
        // Rolled 30 deg right side down: gravity's direction alone decides, as for the tilt.
        let roll = 30f64.to_radians();
        let f = [
            0.0,
            (roll.sin() * f64::from(G)) as f32,
            (roll.cos() * f64::from(G)) as f32,
        ];
        let mut g = guard();
        let r = settle(&mut g, f, [0.0; 3], 50);
        let tip = TipAngles::from_config(&crate::testing::round_tilt());
        let expected = tip.margin_rad(roll, 0.0);
        assert!(
            (f64::from(r.margin_rad) - expected).abs() < 1e-6,
            "{r:?} vs {expected}"
        );
    }

    #[test]
    fn a_sustained_sideways_load_on_level_ground_shrinks_the_margin_the_tilt_cannot_see() {
        // Sliding right into firm ground: the ground decelerates the rover toward the left
        // (the specific force points left, +y) by 0.8 g while the body stays level.
        let mut g = guard();
        let r = settle(&mut g, [0.0, 0.8 * G, G], [0.0; 3], 100);
        // The net force leans atan(0.8) = 38.7 deg toward the right edge: 45 - 38.7 = 6.3.
        assert!((r.margin_rad.to_degrees() - 6.34).abs() < 0.05, "{r:?}");
        assert_eq!(r.level, Level::EmergencyStop);
    }

    #[test]
    fn a_spoke_impact_is_filtered_out() {
        let mut g = guard();
        settle(&mut g, [0.0, 0.0, G], [0.0; 3], 50);
        // 20 ms of 2 g sideways and 2 g up: a wheel striking a rock.
        let r = settle(&mut g, [0.0, 2.0 * G, 3.0 * G], [0.0; 3], 2);
        assert_eq!(r.level, Level::Nominal, "{r:?}");
    }

    #[test]
    fn losing_the_load_over_a_crest_loses_margin() {
        let mut g = guard();
        let full = settle(&mut g, [0.0, 0.0, G], [0.0; 3], 50);
        let light = settle(&mut g, [0.0, 0.0, 0.3 * G], [0.0; 3], 200);
        assert!(
            light.margin_rad < 0.35 * full.margin_rad,
            "{light:?} vs {full:?}"
        );
        assert!(light.level >= Level::SlowDown, "{light:?}");
        // A heavier load than 1 g buys no margin.
        let heavy = settle(&mut g, [0.0, 0.0, 1.5 * G], [0.0; 3], 200);
        assert!(
            (heavy.margin_rad - full.margin_rad).abs() < 1e-6,
            "{heavy:?}"
        );
    }

    #[test]
    fn the_angular_term_reads_the_load_an_angular_acceleration_takes_off_the_wheels() {
        // A roll accelerating at 50 rad/s^2 about +x (right side going down) on level ground:
        // the supports drive it by pushing the left wheels up harder, so the right wheels carry
        // less and the rover is closer to tipping over its left edge (the right wheels lifting)
        // than its posture says.
        let config = StabilityConfig {
            enabled: true,
            ..crate::testing::quick_stability()
        };
        let mut with = StabilityGuard::new(&config, &crate::testing::round_tilt());
        let mut without = StabilityGuard::new(
            &StabilityConfig {
                use_gyro: false,
                ..config
            },
            &crate::testing::round_tilt(),
        );
        let mut last = (None, None);
        for i in 1..=30u64 {
            let w = [0.5 * i as f32, 0.0, 0.0];
            last = (
                Some(with.update(i * PERIOD_NS, [0.0, 0.0, G], w)),
                Some(without.update(i * PERIOD_NS, [0.0, 0.0, G], w)),
            );
        }
        let (with, without) = (last.0.unwrap(), last.1.unwrap());
        assert!(
            with.margin_rad < without.margin_rad - 0.05,
            "{with:?} vs {without:?}"
        );
    }

    #[test]
    fn non_finite_input_is_ignored_and_a_disabled_guard_requests_nothing() {
        let mut g = guard();
        settle(&mut g, [0.0, 0.8 * G, G], [0.0; 3], 100);
        let r = g.update(200 * PERIOD_NS, [f32::NAN, 0.0, G], [0.0; 3]);
        assert_eq!(r.level, Level::EmergencyStop);
        assert!(r.margin_rad.is_finite());
        let mut off = StabilityGuard::new(
            &crate::testing::quick_stability(),
            &crate::testing::round_tilt(),
        );
        let r = settle(&mut off, [0.0, 0.8 * G, G], [0.0; 3], 100);
        assert_eq!(r.level, Level::Nominal);
        assert!(r.margin_rad < 0.2);
        assert_eq!(r.cause(), Cause::NONE);
    }
}
