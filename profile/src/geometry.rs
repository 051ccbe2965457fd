//! The guards' geometry from the profile: the policy keys that describe the rover itself are
//! filled from it where a policy leaves them to their defaults, and checked against it where a
//! policy sets them, so one rover is described once and a policy written for another is refused.

use thiserror::Error;
use tipguard_policies::{GEOMETRY_KEYS, PolicyConfig, TipAngles};

use crate::RoverProfile;

/// The policy keys a rover profile determines, dotted as the policy file spells them: the tilt
/// guard's geometry ([`tipguard_policies::GEOMETRY_KEYS`]) and the uncertainty of its tip
/// angles, the stability guard's masses and the stop check's stopping time.
pub const PROFILE_KEYS: [&str; 10] = {
    let g = GEOMETRY_KEYS;
    [
        g[0],
        g[1],
        g[2],
        g[3],
        g[4],
        g[5],
        "tilt.tip_angle_uncertainty_deg",
        "stability.mass_kg",
        "stability.inertia_kgm2",
        "stop_check.stopping_time_ms",
    ]
};

/// How much larger than the profile's a tip angle of the policy's geometry may be, in degrees.
pub const TIP_ANGLE_TOLERANCE_DEG: f64 = 0.5;
/// The same for a profile with a measured geometry, whose uncertainty is already taken off
/// each angle: only rounding (a policy file's lengths beside the profile's f32 ones).
pub const MEASURED_TIP_ANGLE_TOLERANCE_DEG: f64 = 1e-4;

/// A policy sets a rover key that its profile contradicts.
#[derive(Debug, Clone, PartialEq, Error)]
#[error(
    "the policy's `{key}` = {policy:?} contradicts the rover profile `{profile_name}`, which \
     gives {profile:?} (accepted within {tolerance} {unit}): the policy describes another rover; \
     set the key to the profile's value, or leave it out (`extends = \"defaults\"`) to take it \
     from the profile"
)]
pub struct ProfileConflict {
    /// The dotted policy key.
    pub key: &'static str,
    /// The policy's value (one element per array entry).
    pub policy: Vec<f64>,
    /// What the profile gives.
    pub profile: Vec<f64>,
    /// The largest difference accepted, per element.
    pub tolerance: f64,
    /// The tolerance's unit.
    pub unit: &'static str,
    /// The profile's name.
    pub profile_name: String,
}

/// How far a policy's figure may be from the profile's and still describe the same rover: a
/// policy file rounds (0.34 kg m^2 for 0.344), and a tape measure is good to a centimetre.
/// Lengths: 1 cm or 2 %, whichever is larger; mass 2 %; the moments of inertia 5 % (the
/// profile's are a formula's estimate, [`crate::RoverConfig::inertia_kgm2`]); the mount
/// 0.5 deg; the stopping time 2 % or 10 ms.
fn tolerance(key: &str, profile: f64) -> (f64, &'static str) {
    match key {
        "stop_check.stopping_time_ms" => ((0.02 * profile.abs()).max(10.0), "ms"),
        "stability.mass_kg" => (0.02 * profile.abs(), "kg"),
        "stability.inertia_kgm2" => (0.05 * profile.abs(), "kg m^2"),
        "tilt.imu_rotation_rpy_deg" => (0.5, "deg"),
        "tilt.tip_angle_uncertainty_deg" => (0.01, "deg"),
        _ => ((0.02 * profile.abs()).max(0.01), "m"),
    }
}

impl RoverProfile {
    /// The profile's value of each of [`PROFILE_KEYS`], in that order.
    pub fn policy_values(&self) -> [(&'static str, Vec<f64>); 10] {
        let r = &self.rover;
        let scalar = |x: f32| vec![f64::from(x)];
        let [height, forward, left] = self.guard_com_m();
        let values = [
            scalar(r.track_m),
            scalar(r.wheelbase_m),
            vec![height],
            vec![forward],
            vec![left],
            r.imu_rotation_rpy_deg.map(f64::from).to_vec(),
            vec![self.tip_angle_uncertainty_deg()],
            scalar(r.total_mass_kg()),
            r.inertia_kgm2().map(f64::from).to_vec(),
            // f32 seconds to ms, rounded to the microsecond (0.55 s is 550.000011920929 ms).
            vec![(f64::from(self.stopping.stopping_time_s()) * 1.0e6).round() / 1.0e3],
        ];
        let mut keys = PROFILE_KEYS.into_iter();
        values.map(|v| (keys.next().unwrap_or_default(), v))
    }

    /// Gives `config` this rover's geometry: each of [`PROFILE_KEYS`] named in `defaulted`
    /// (the keys the policy left to their defaults, [`tipguard_policies::LoadedPolicy`]) takes
    /// the profile's value; every other one must agree with it within its tolerance and keeps
    /// the policy's own figure (the one it was tuned with). Init-time.
    ///
    /// # Errors
    /// [`ProfileConflict`] for the first key the policy sets against the profile.
    pub fn apply_to(
        &self,
        config: &mut PolicyConfig,
        defaulted: &[String],
    ) -> Result<(), ProfileConflict> {
        for (key, profile) in self.policy_values() {
            let slot = slot(config, key);
            if defaulted.iter().any(|d| d == key) {
                slot.copy_from_slice(&profile);
                continue;
            }
            let off = slot.iter().zip(&profile).find(|&(&p, &q)| {
                let (tol, _) = tolerance(key, q);
                // A policy more cautious than the measurement (a larger uncertainty) still
                // describes this rover.
                let d = if key == "tilt.tip_angle_uncertainty_deg" {
                    q - p
                } else {
                    (p - q).abs()
                };
                d.is_nan() || d > tol
            });
            if let Some((_, &q)) = off {
                let (tolerance, unit) = tolerance(key, q);
                return Err(ProfileConflict {
                    key,
                    policy: slot.to_vec(),
                    profile,
                    tolerance,
                    unit,
                    profile_name: self.name.clone(),
                });
            }
        }
        self.check_tip_angles(config)
    }

    /// Each key within its tolerance is not enough: a track a little wide, a centre of mass a
    /// little low and a little off centre, each accepted alone, add up to a tip angle degrees
    /// larger than the rover's, and the guard would stop that much too late. So the four tip
    /// angles the tilt guard will judge by must not exceed the profile's by more than
    /// [`TIP_ANGLE_TOLERANCE_DEG`], or [`MEASURED_TIP_ANGLE_TOLERANCE_DEG`] for a measured
    /// geometry (a smaller one, more cautious, is the policy's to choose).
    fn check_tip_angles(&self, config: &PolicyConfig) -> Result<(), ProfileConflict> {
        let degrees = |t: TipAngles| {
            [t.left_rad, t.right_rad, t.forward_rad, t.backward_rad].map(f64::to_degrees)
        };
        let policy = degrees(TipAngles::from_config(&config.tilt));
        let profile = degrees(self.guard_tip_angles());
        // A typed-in geometry is a tape measure's, good to a centimetre: half a degree of
        // slack. A measured one already gives its uncertainty, taken off every angle: none.
        let slack = if self.measured_geometry.is_some() {
            MEASURED_TIP_ANGLE_TOLERANCE_DEG
        } else {
            TIP_ANGLE_TOLERANCE_DEG
        };
        let optimistic = policy
            .iter()
            .zip(&profile)
            .any(|(p, q)| p.is_nan() || p - q > slack);
        if optimistic {
            return Err(ProfileConflict {
                key: "tilt.track_m, tilt.wheelbase_m and tilt.com_* (the tip angles left, right, forward, backward)",
                policy: policy.to_vec(),
                profile: profile.to_vec(),
                tolerance: slack,
                unit: "deg of tip angle above the rover's",
                profile_name: self.name.clone(),
            });
        }
        Ok(())
    }
}

/// The field of `config` a profile key names.
fn slot<'a>(config: &'a mut PolicyConfig, key: &str) -> &'a mut [f64] {
    let (tilt, stability, stop) = (
        &mut config.tilt,
        &mut config.stability,
        &mut config.stop_check,
    );
    match key {
        "tilt.track_m" => std::slice::from_mut(&mut tilt.track_m),
        "tilt.wheelbase_m" => std::slice::from_mut(&mut tilt.wheelbase_m),
        "tilt.com_height_m" => std::slice::from_mut(&mut tilt.com_height_m),
        "tilt.com_forward_m" => std::slice::from_mut(&mut tilt.com_forward_m),
        "tilt.com_left_m" => std::slice::from_mut(&mut tilt.com_left_m),
        "tilt.imu_rotation_rpy_deg" => &mut tilt.imu_rotation_rpy_deg,
        "tilt.tip_angle_uncertainty_deg" => {
            std::slice::from_mut(&mut tilt.tip_angle_uncertainty_deg)
        }
        "stability.mass_kg" => std::slice::from_mut(&mut stability.mass_kg),
        "stability.inertia_kgm2" => &mut stability.inertia_kgm2,
        "stop_check.stopping_time_ms" => std::slice::from_mut(&mut stop.stopping_time_ms),
        _ => unreachable!("PROFILE_KEYS names only the fields above"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shipped_policy() -> tipguard_policies::LoadedPolicy {
        PolicyConfig::parse(include_str!("../../models/policy_sim.toml")).unwrap()
    }

    #[test]
    fn the_profile_keys_are_policy_keys_and_cover_the_geometry() {
        for key in GEOMETRY_KEYS {
            assert!(PROFILE_KEYS.contains(&key), "{key}");
        }
        let mut config = PolicyConfig::default();
        let all: Vec<String> = PROFILE_KEYS.map(String::from).to_vec();
        RoverProfile::husky().apply_to(&mut config, &all).unwrap();
        let text = config.to_toml_string();
        let table: toml::Table = text.parse().unwrap();
        for key in PROFILE_KEYS {
            let (section, name) = key.split_once('.').unwrap();
            assert!(table[section].get(name).is_some(), "{key}");
        }
    }

    #[test]
    fn the_shipped_policy_agrees_with_the_asguard_profile_and_keeps_its_figures() {
        let loaded = shipped_policy();
        let mut config = loaded.config.clone();
        RoverProfile::asguard()
            .apply_to(&mut config, &loaded.defaulted)
            .unwrap();
        assert_eq!(config, loaded.config);
        let inertia = RoverProfile::asguard().rover.inertia_kgm2();
        for (got, want) in inertia.iter().zip([0.344, 0.697, 0.922]) {
            assert!((got - want).abs() < 1e-3, "{inertia:?}");
        }
    }

    #[test]
    fn a_policy_for_another_rover_is_refused_naming_the_key_and_both_values() {
        let loaded = shipped_policy();
        let mut config = loaded.config.clone();
        let e = RoverProfile::husky()
            .apply_to(&mut config, &loaded.defaulted)
            .unwrap_err();
        assert_eq!(e.key, "tilt.track_m");
        let text = e.to_string();
        assert!(
            text.contains("[0.5]") && text.contains("[0.555") && text.contains("husky"),
            "{text}"
        );
        // One key off is enough, whichever it is.
        for (key, set) in [
            (
                "tilt.com_height_m",
                (|c: &mut PolicyConfig| c.tilt.com_height_m = 0.33) as fn(&mut PolicyConfig),
            ),
            ("tilt.imu_rotation_rpy_deg", |c| {
                c.tilt.imu_rotation_rpy_deg[2] = 90.0
            }),
            ("stability.inertia_kgm2", |c| {
                c.stability.inertia_kgm2[1] = 0.9
            }),
            ("stability.mass_kg", |c| c.stability.mass_kg = f64::NAN),
        ] {
            let mut config = loaded.config.clone();
            set(&mut config);
            let e = RoverProfile::asguard()
                .apply_to(&mut config, &loaded.defaulted)
                .unwrap_err();
            assert_eq!(e.key, key);
        }
    }

    #[test]
    fn small_errors_that_add_up_to_an_optimistic_tip_angle_are_refused() {
        // Each within its own tolerance (track +9 mm, height -6 mm, centre 9 mm left): the
        // right-hand tip angle would be 41.9 deg against the rover's 39.8.
        let loaded = shipped_policy();
        let mut config = loaded.config.clone();
        config.tilt.track_m = 0.509;
        config.tilt.com_height_m = 0.294;
        config.tilt.com_left_m = 0.009;
        let e = RoverProfile::asguard()
            .apply_to(&mut config, &loaded.defaulted)
            .unwrap_err();
        assert!(e.key.contains("tip angles"), "{e}");
        // A more cautious geometry (a narrower track: smaller tip angles) is the policy's to
        // choose.
        let mut config = loaded.config.clone();
        config.tilt.track_m = 0.495;
        RoverProfile::asguard()
            .apply_to(&mut config, &loaded.defaulted)
            .unwrap();
    }

    #[test]
    fn the_message_gives_the_tolerance_of_the_element_that_is_off() {
        let loaded = shipped_policy();
        let mut config = loaded.config.clone();
        config.stability.inertia_kgm2[2] = 2.0;
        let e = RoverProfile::asguard()
            .apply_to(&mut config, &loaded.defaulted)
            .unwrap_err();
        assert_eq!(e.key, "stability.inertia_kgm2");
        // 5 % of the third moment (0.922), not of the first (0.344).
        assert!((e.tolerance - 0.05 * 0.922).abs() < 1e-3, "{e}");
    }

    #[test]
    fn keys_the_policy_leaves_out_take_the_profile_values() {
        let loaded =
            PolicyConfig::parse("extends = \"defaults\"\n[tilt]\ntrack_m = 0.56\n").unwrap();
        let mut config = loaded.config.clone();
        RoverProfile::husky()
            .apply_to(&mut config, &loaded.defaulted)
            .unwrap();
        let husky = RoverProfile::husky().rover;
        // The policy's own track (within 1 cm of 0.555) stays; the rest is the Husky's.
        assert_eq!(config.tilt.track_m, 0.56);
        assert_eq!(config.tilt.wheelbase_m, f64::from(husky.wheelbase_m));
        assert_eq!(config.tilt.com_height_m, f64::from(husky.com_height_m()));
        assert_eq!(config.stability.mass_kg, 50.0);
        assert_eq!(
            config.stability.inertia_kgm2,
            husky.inertia_kgm2().map(f64::from)
        );
        // The stop check waits for the Husky's stopping time: 0.1 s + 1.0 m/s / 2 m/s^2.
        assert_eq!(config.stop_check.stopping_time_ms, 600.0);
        config.validate().unwrap();
    }

    /// The shipped AsguardIV-like profile's text with a tilt-table measurement.
    fn measured_text() -> String {
        format!(
            "{}\n[measured_geometry]\ncom_height_m = 0.29\ncom_forward_m = 0.01\n\
             com_left_m = -0.02\ntip_angle_uncertainty_deg = 0.6\nsource = \"test\"\n\
             track_m = 0.5\nwheelbase_m = 0.6\nimu_rotation_rpy_deg = [0.0, 0.0, 0.0]\n",
            crate::ASGUARD_TOML
        )
    }

    /// The profile of [`measured_text`].
    fn measured_asguard() -> RoverProfile {
        RoverProfile::parse(&measured_text(), std::path::Path::new("measured.toml")).unwrap()
    }

    #[test]
    fn a_measured_geometry_is_what_the_guard_judges_by_less_its_uncertainty() {
        let profile = measured_asguard();
        let loaded = PolicyConfig::parse("extends = \"defaults\"\n").unwrap();
        let mut config = loaded.config.clone();
        profile.apply_to(&mut config, &loaded.defaulted).unwrap();
        assert_eq!(config.tilt.com_height_m, 0.29);
        assert_eq!(config.tilt.com_forward_m, 0.01);
        assert_eq!(config.tilt.com_left_m, -0.02);
        assert_eq!(config.tilt.tip_angle_uncertainty_deg, 0.6);
        let judged = TipAngles::from_config(&config.tilt);
        let measured = TipAngles::new(0.5, 0.6, 0.29, 0.01, -0.02);
        let less = 0.6f64.to_radians();
        // (The profile's lengths are f32: 0.6 m is 0.6000000238 m.)
        assert!((judged.left_rad - (measured.left_rad - less)).abs() < 1e-6);
        assert!((judged.backward_rad - (measured.backward_rad - less)).abs() < 1e-6);
        assert_eq!(judged, profile.guard_tip_angles());
        // The rover section's masses (0.30 m high, centred) no longer decide the guard's angles.
        assert_ne!(profile.guard_tip_angles(), profile.rover.tip_angles());
    }

    #[test]
    fn a_policy_less_cautious_than_the_measurement_is_refused_and_a_more_cautious_one_kept() {
        let profile = measured_asguard();
        let geometry = "extends = \"defaults\"\n[tilt]\ncom_height_m = 0.29\n\
                        com_forward_m = 0.01\ncom_left_m = -0.02\n";
        for (uncertainty, accepted) in [(0.0, false), (0.5, false), (0.6, true), (1.5, true)] {
            let text = format!("{geometry}tip_angle_uncertainty_deg = {uncertainty}\n");
            let loaded = PolicyConfig::parse(&text).unwrap();
            let mut config = loaded.config.clone();
            let result = profile.apply_to(&mut config, &loaded.defaulted);
            assert_eq!(result.is_ok(), accepted, "{uncertainty}: {result:?}");
            if let Err(e) = result {
                assert_eq!(e.key, "tilt.tip_angle_uncertainty_deg");
            }
        }
    }

    #[test]
    fn with_a_measured_geometry_no_policy_judges_by_larger_angles_than_measured() {
        // Each key within its tolerance (1 cm of height) used to be accepted when the tip
        // angles rose by less than 0.5 deg: enough to spend the measurement's uncertainty.
        let profile = measured_asguard();
        let text = "extends = \"defaults\"\n[tilt]\ncom_height_m = 0.285\n\
                    com_forward_m = 0.01\ncom_left_m = -0.02\ntip_angle_uncertainty_deg = 0.6\n";
        let loaded = PolicyConfig::parse(text).unwrap();
        let mut config = loaded.config.clone();
        let e = profile
            .apply_to(&mut config, &loaded.defaulted)
            .unwrap_err();
        assert!(e.key.contains("tip angles"), "{e}");
        // A more cautious one (a higher centre of mass) is still the policy's to choose.
        let text = text.replace("0.285", "0.295");
        let loaded = PolicyConfig::parse(&text).unwrap();
        let mut config = loaded.config.clone();
        profile.apply_to(&mut config, &loaded.defaulted).unwrap();
    }

    #[test]
    fn a_measured_geometry_is_refused_once_the_rover_it_was_measured_on_changes() {
        // Re-taping the track after the measurement moves every sideways angle the measured
        // centre of mass gives (0.50 to 0.52 m: about 1 deg): measure again.
        for (from, to) in [
            ("track_m = 0.50", "track_m = 0.52"),
            ("wheelbase_m = 0.60", "wheelbase_m = 0.62"),
            (
                "imu_rotation_rpy_deg = [0.0, 0.0, 0.0]",
                "imu_rotation_rpy_deg = [0.0, 0.0, 10.0]",
            ),
        ] {
            let base = measured_text();
            let changed = base.replacen(from, to, 1);
            assert_ne!(changed, base, "{from}");
            let result = RoverProfile::parse(&changed, std::path::Path::new("m.toml"));
            assert!(
                matches!(result, Err(crate::ProfileError::MeasuredOnAnother { .. })),
                "{from}: {result:?}"
            );
        }
    }

    #[test]
    fn a_measured_geometry_outside_the_rover_is_refused_by_name() {
        for (from, to, key) in [
            (
                "com_left_m = -0.02",
                "com_left_m = -0.3",
                "measured_geometry.com_left_m",
            ),
            (
                "tip_angle_uncertainty_deg = 0.6",
                "tip_angle_uncertainty_deg = -1.0",
                "measured_geometry.tip_angle_uncertainty_deg",
            ),
            (
                "com_height_m = 0.29",
                "com_height_m = nan",
                "measured_geometry.com_height_m",
            ),
        ] {
            let text = measured_text().replace(from, to);
            let e = RoverProfile::parse(&text, std::path::Path::new("m.toml")).unwrap_err();
            assert!(
                matches!(e, crate::ProfileError::Range { key: k, .. } if k == key),
                "{e}"
            );
        }
    }

    #[test]
    fn a_policy_with_another_rovers_stopping_time_is_refused() {
        let loaded =
            PolicyConfig::parse("extends = \"defaults\"\n[stop_check]\nstopping_time_ms = 550.0\n")
                .unwrap();
        let mut config = loaded.config.clone();
        let err = RoverProfile::husky()
            .apply_to(&mut config, &loaded.defaulted)
            .unwrap_err();
        assert_eq!(err.key, "stop_check.stopping_time_ms");
        assert!(err.to_string().contains("600"), "{err}");
    }
}
