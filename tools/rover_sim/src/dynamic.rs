//! The dynamic tip-over families: tip-overs that inertia drives, where a limit on the tilt
//! alone comes late (issue 13). Each family is one terrain feature met at speed, in three
//! variants: the normal-driving twin (the same kind of ground driven safely), a near miss
//! (the margin dips and recovers) and a full tip-over.
//!
//! The families and their severities were fixed by simulating the training seeds before any
//! detector was tuned on them, and are not to be changed to suit a detector: they are re-run
//! on seeds no one here has seen. A family's severity is the size of its feature (a boulder's
//! or rock's protrusion, a pit's depth, a descent's angle, the firm ground's friction), chosen
//! so that the variant shows its outcome on the training seeds; `tests/dataset.rs` checks them.

use crate::catalogue::{boulder, rough_flat, seg, start};
use crate::scenario::{Drive, Scenario};
use crate::terrain::{Crater, FrictionPatch, Ramp, TerrainSpec};

/// Which of a family's three scenarios.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Variant {
    /// The normal-driving twin: the same kind of ground, driven safely.
    Twin,
    /// The margin dips below the risk limit and recovers.
    NearMiss,
    /// The rover tips over.
    TipOver,
}

impl Variant {
    /// Every variant, twin first.
    pub const ALL: [Variant; 3] = [Variant::Twin, Variant::NearMiss, Variant::TipOver];

    /// The catalogue name of `family`'s scenario of this variant: the family name for the
    /// twin, `near_tip_over_<family>`, `tip_over_<family>`.
    pub fn scenario_name(self, family: &str) -> String {
        match self {
            Variant::Twin => family.to_owned(),
            Variant::NearMiss => format!("near_tip_over_{family}"),
            Variant::TipOver => format!("tip_over_{family}"),
        }
    }
}

/// The dynamic families, in a stable order.
pub const DYNAMIC_FAMILIES: &[&str] = &[
    "boulder_cross_slope",
    "crater_rim_drop",
    "ridge_crest",
    "rock_strike_descent",
    "slip_cross_slope",
];

/// Every scenario name of the dynamic families: per family its twin, near miss and tip-over.
pub fn dynamic_scenario_names() -> Vec<String> {
    DYNAMIC_FAMILIES
        .iter()
        .flat_map(|f| Variant::ALL.map(|v| v.scenario_name(f)))
        .collect()
}

/// The family and variant of a dynamic scenario's catalogue name (the inverse of
/// [`Variant::scenario_name`]), or `None` for any other name.
pub fn dynamic_variant(name: &str) -> Option<(&'static str, Variant)> {
    let (family, variant) = if let Some(f) = name.strip_prefix("near_tip_over_") {
        (f, Variant::NearMiss)
    } else if let Some(f) = name.strip_prefix("tip_over_") {
        (f, Variant::TipOver)
    } else {
        (name, Variant::Twin)
    };
    let family = DYNAMIC_FAMILIES.iter().find(|&&f| f == family)?;
    Some((family, variant))
}

/// Whether `name` is a dynamic family's normal-driving twin.
pub fn is_dynamic_twin(name: &str) -> bool {
    matches!(dynamic_variant(name), Some((_, Variant::Twin)))
}

/// (severity, speed in m/s) of each variant of a family: the fixed catalogue values.
fn catalogue_values(family: &str, variant: Variant) -> Option<(f32, f32)> {
    use Variant::*;
    Some(match (family, variant) {
        // Protrusion of the boulder under the uphill wheels, m.
        ("boulder_cross_slope", Twin) => (0.04, 0.35),
        ("boulder_cross_slope", NearMiss) => (0.12, 0.35),
        ("boulder_cross_slope", TipOver) => (0.26, 0.35),
        // Depth of the pit the downhill wheels drop into, m.
        ("crater_rim_drop", Twin) => (0.05, 0.4),
        ("crater_rim_drop", NearMiss) => (0.45, 0.4),
        ("crater_rim_drop", TipOver) => (0.8, 0.4),
        // Angle of the descent past the crest, degrees.
        ("ridge_crest", Twin) => (12.0, 0.45),
        ("ridge_crest", NearMiss) => (25.0, 0.45),
        ("ridge_crest", TipOver) => (30.0, 0.45),
        // Protrusion of the rock the front-left wheel strikes, m.
        ("rock_strike_descent", Twin) => (0.03, 0.4),
        ("rock_strike_descent", NearMiss) => (0.15, 0.4),
        ("rock_strike_descent", TipOver) => (0.36, 0.4),
        // Height of the curb of rocks below the loose patch that trips the sliding rover, m.
        ("slip_cross_slope", Twin) => (0.0, 0.3),
        ("slip_cross_slope", NearMiss) => (0.1, 0.3),
        ("slip_cross_slope", TipOver) => (0.3, 0.3),
        _ => return None,
    })
}

/// The scenario of a dynamic family's catalogue name (see [`dynamic_scenario_names`]), or
/// `None`.
pub fn dynamic_scenario(name: &str) -> Option<Scenario> {
    let (family, variant) = dynamic_variant(name)?;
    let (severity, speed) = catalogue_values(family, variant)?;
    let mut s = build(family, severity, speed)?;
    s.name = name.to_owned();
    Some(s)
}

/// A family's scenario at any severity and speed (for exploring a family; the catalogue's
/// variants are [`dynamic_scenario`]). Named after the family. `None` for an unknown family.
pub fn build(family: &str, severity: f32, speed_mps: f32) -> Option<Scenario> {
    let s = match family {
        "boulder_cross_slope" => {
            // A 20 degree slope rising along +x; the rover traverses it heading +y, right side
            // uphill, and its right wheels climb a boulder: the uphill side rises at speed.
            let mut t = slope(20.0);
            t.rocks.push(boulder(6.25, 0.0, 0.4, severity));
            Scenario::new(
                family,
                &format!(
                    "traverse of a 20 degree cross slope at {speed_mps} m/s where the uphill \
                     wheels climb a boulder {severity} m high: the rover rolls toward the \
                     downhill side (the paper's trial 3, at speed)"
                ),
                t,
                start(6.0, -2.5, 90.0),
                Drive::Script(vec![seg(28.0, speed_mps, 0.0)]),
                28.0,
            )
        }
        "crater_rim_drop" => {
            // A 24 degree cross slope; a small crater lies under the downhill wheels' path.
            let mut t = slope(24.0);
            t.craters.push(Crater {
                centre_m: [5.6, 0.0],
                radius_m: 0.9,
                depth_m: severity,
                rim_height_m: 0.05,
                rim_width_m: 0.3,
            });
            Scenario::new(
                family,
                &format!(
                    "traverse of a 24 degree cross slope at {speed_mps} m/s across the rim of a \
                     small crater {severity} m deep: the downhill wheels drop over the rim"
                ),
                t,
                start(6.0, -2.5, 90.0),
                Drive::Script(vec![seg(28.0, speed_mps, 0.0)]),
                28.0,
            )
        }
        "ridge_crest" => {
            // Up 15 degrees for 4 m, then down at `severity` degrees for 4 m.
            let mut t = rough_flat(32.0);
            t.ramps.push(Ramp {
                angle_deg: 15.0,
                azimuth_rad: 0.0,
                start_m: 0.0,
                length_m: 4.0,
            });
            // Ramps add their gradients: this one turns the 15 degree rise into a fall of
            // `severity` degrees.
            let fall = -(15f32.to_radians().tan() + severity.to_radians().tan()).atan();
            t.ramps.push(Ramp {
                angle_deg: fall.to_degrees(),
                azimuth_rad: 0.0,
                start_m: 4.0,
                length_m: 4.0,
            });
            Scenario::new(
                family,
                &format!(
                    "climb of a 15 degree slope at {speed_mps} m/s over its crest into a \
                     {severity} degree descent: the nose drops at speed"
                ),
                t,
                start(-2.0, 0.0, 0.0),
                Drive::Script(vec![seg(25.0, speed_mps, 0.0)]),
                25.0,
            )
        }
        "rock_strike_descent" => {
            // A 25 degree slope descended from the top; the front-left wheel strikes a rock.
            let mut t = slope(25.0);
            t.rocks.push(boulder(8.0, -0.25, 0.3, severity));
            Scenario::new(
                family,
                &format!(
                    "descent of a 25 degree slope at {speed_mps} m/s where the front-left wheel \
                     strikes a rock {severity} m high"
                ),
                t,
                start(13.0, 0.0, 180.0),
                Drive::Script(vec![seg(30.0, speed_mps, 0.0)]),
                30.0,
            )
        }
        "slip_cross_slope" => {
            // A 26 degree cross slope; the path crosses loose soil (friction 0.25, below the
            // slope's tan 26 = 0.49) on which the rover slides downhill, into a curb of rocks
            // `severity` m high below the patch that trips it (none at 0: slip alone).
            let mut t = slope(26.0);
            t.patches.push(FrictionPatch {
                centre_m: [6.0, 1.0],
                radius_m: 2.0,
                friction: 0.25,
            });
            if severity > 0.0 {
                for k in 0..16 {
                    t.rocks
                        .push(boulder(4.5, -1.5 + 0.35 * k as f32, 0.25, severity));
                }
            }
            Scenario::new(
                family,
                &format!(
                    "traverse of a 26 degree cross slope at {speed_mps} m/s into loose soil: \
                     the rover slides downhill into a curb of rocks {severity} m high"
                ),
                t,
                start(6.0, -2.5, 90.0),
                Drive::Script(vec![seg(30.0, speed_mps, 0.0)]),
                30.0,
            )
        }
        _ => return None,
    };
    Some(s)
}

/// Lightly bumpy ground with a slope of `angle_deg` rising along +x from x = 0 to 12 m.
fn slope(angle_deg: f32) -> TerrainSpec {
    let mut t = rough_flat(32.0);
    t.ramps.push(Ramp {
        angle_deg,
        azimuth_rad: 0.0,
        start_m: 0.0,
        length_m: 12.0,
    });
    t
}
