//! The scenario catalogue: every named scenario of issue 3, and the default dataset.
//!
//! World frame: x east, y north, z up; slopes rise along +x from x = 0 unless said otherwise.

use crate::scenario::{Drive, Scenario, Segment, Start};
use crate::terrain::{Crater, FrictionPatch, Ramp, Rock, TerrainSpec};

pub(crate) fn seg(duration_s: f32, speed_mps: f32, yaw_rate_radps: f32) -> Segment {
    Segment {
        duration_s,
        speed_mps,
        yaw_rate_radps,
    }
}

pub(crate) fn start(x: f32, y: f32, heading_deg: f32) -> Start {
    Start {
        at_m: [x, y],
        heading_rad: heading_deg.to_radians(),
    }
}

/// Firm ground with gentle bumps, as on the floor of a crater.
pub(crate) fn rough_flat(size_m: f32) -> TerrainSpec {
    let mut t = TerrainSpec::flat(size_m);
    t.bumps = (6.0, 0.02, 0.6);
    t
}

/// Lightly bumpy ground with a slope of `angle_deg` rising along +x from x = 0 to 12 m.
fn ramp_terrain(angle_deg: f32) -> TerrainSpec {
    short_ramp_terrain(angle_deg, 12.0)
}

/// Lightly bumpy ground with a slope of `angle_deg` rising along +x from x = 0 to `length_m`.
fn short_ramp_terrain(angle_deg: f32, length_m: f32) -> TerrainSpec {
    let mut t = rough_flat(32.0);
    t.ramps.push(Ramp {
        angle_deg,
        azimuth_rad: 0.0,
        start_m: 0.0,
        length_m,
    });
    t
}

pub(crate) fn boulder(x: f32, y: f32, radius_m: f32, protrusion_m: f32) -> Rock {
    Rock {
        at_m: [x, y],
        radius_m,
        protrusion_m,
    }
}

/// Every scenario name in the catalogue, in a stable order: the quasi-static scenarios, then
/// the dynamic families ([`crate::DYNAMIC_FAMILIES`]: per family its twin, near miss and
/// tip-over).
pub const SCENARIOS: &[&str] = &[
    "flat",
    "flat_speed_sweep",
    "ascent_15",
    "ascent_25",
    "ascent_35",
    "descent_15",
    "descent_25",
    "descent_35",
    "cross_slope_25",
    "turn_on_slope_20",
    "boulder_climb",
    "crater_rim",
    "waypoints_rough",
    "slip_loose_slope",
    "near_tip_over_descent",
    "near_tip_over_rock_descent",
    "tip_over_cross_slope",
    "tip_over_rock_descent",
    "boulder_cross_slope",
    "near_tip_over_boulder_cross_slope",
    "tip_over_boulder_cross_slope",
    "crater_rim_drop",
    "near_tip_over_crater_rim_drop",
    "tip_over_crater_rim_drop",
    "ridge_crest",
    "near_tip_over_ridge_crest",
    "tip_over_ridge_crest",
    "rock_strike_descent",
    "near_tip_over_rock_strike_descent",
    "tip_over_rock_strike_descent",
    "slip_cross_slope",
    "near_tip_over_slip_cross_slope",
    "tip_over_slip_cross_slope",
];

/// The scenarios of normal driving whose speed varies with the seed (every scenario of the
/// catalogue that is neither slip, near tip-over nor tip-over, except `flat_speed_sweep`, which
/// sweeps its own speeds).
pub const NORMAL_DRIVING: &[&str] = &[
    "flat",
    "ascent_15",
    "ascent_25",
    "descent_15",
    "descent_25",
    "cross_slope_25",
    "turn_on_slope_20",
    "boulder_climb",
    "crater_rim",
    "waypoints_rough",
];

/// Whether the scenario of that name is normal driving, where every stop is a false one: the
/// scenarios of [`NORMAL_DRIVING`], `flat_speed_sweep`, and the dynamic families' twins.
pub fn is_normal_driving(name: &str) -> bool {
    NORMAL_DRIVING.contains(&name)
        || name == "flat_speed_sweep"
        || crate::dynamic::is_dynamic_twin(name)
}

/// The scenario of that name (see [`SCENARIOS`]), or `None`.
pub fn scenario(name: &str) -> Option<Scenario> {
    let angle_suffix = |prefix: &str| -> Option<f32> { name.strip_prefix(prefix)?.parse().ok() };
    let mut s = match name {
        "flat" => Scenario::new(
            name,
            "straight drive and gentle turns on firm, lightly bumpy ground at 0.3 m/s",
            rough_flat(30.0),
            start(-8.0, 0.0, 0.0),
            Drive::Script(vec![
                seg(20.0, 0.3, 0.0),
                seg(10.0, 0.3, 0.15),
                seg(10.0, 0.3, -0.15),
            ]),
            40.0,
        ),
        "flat_speed_sweep" => Scenario::new(
            name,
            "straight drive on firm, lightly bumpy ground at 0.1, 0.2, 0.3, 0.4 and 0.5 m/s, \
             12 s each: the paper's speed range, so the gait frequency spans 0.4 to 2.1 Hz",
            rough_flat(40.0),
            start(-15.0, 0.0, 0.0),
            Drive::Script(vec![
                seg(12.0, 0.1, 0.0),
                seg(12.0, 0.2, 0.0),
                seg(12.0, 0.3, 0.0),
                seg(12.0, 0.4, 0.0),
                seg(12.0, 0.5, 0.0),
            ]),
            60.0,
        ),
        "ascent_15" | "ascent_25" | "ascent_35" => Scenario::new(
            name,
            "forward ascent of a slope at 0.25 m/s, a stop, then backward descent \
             (the paper's trials 2 and 3)",
            ramp_terrain(angle_suffix("ascent_")?),
            start(-2.0, 0.0, 0.0),
            Drive::Script(vec![
                seg(25.0, 0.25, 0.0),
                seg(2.0, 0.0, 0.0),
                seg(25.0, -0.25, 0.0),
            ]),
            52.0,
        ),
        "descent_15" | "descent_25" | "descent_35" => Scenario::new(
            name,
            "forward descent of a slope from its top at 0.2 m/s",
            ramp_terrain(angle_suffix("descent_")?),
            start(13.5, 0.0, 180.0),
            Drive::Script(vec![seg(35.0, 0.2, 0.0)]),
            36.0,
        ),
        "cross_slope_25" => Scenario::new(
            name,
            "traverse across a 25 degree slope at 0.3 m/s, right side uphill",
            ramp_terrain(25.0),
            start(6.0, -9.0, 90.0),
            Drive::Script(vec![seg(50.0, 0.3, 0.0)]),
            50.0,
        ),
        "turn_on_slope_20" => Scenario::new(
            name,
            "drive up a 20 degree slope, turn a full circle on it, drive on",
            ramp_terrain(20.0),
            start(2.0, 0.0, 0.0),
            Drive::Script(vec![
                seg(8.0, 0.25, 0.0),
                seg(25.0, 0.2, 0.25),
                seg(10.0, 0.25, 0.0),
            ]),
            45.0,
        ),
        "boulder_climb" => {
            let mut t = rough_flat(30.0);
            t.rocks = vec![
                boulder(-4.0, 0.3, 0.2, 0.10),
                boulder(0.0, -0.3, 0.22, 0.12),
                boulder(4.0, 0.3, 0.2, 0.09),
            ];
            Scenario::new(
                name,
                "straight drive at 0.2 m/s over three boulders, each under one side's wheels",
                t,
                start(-8.0, 0.0, 0.0),
                Drive::Script(vec![seg(70.0, 0.2, 0.0)]),
                70.0,
            )
        }
        "crater_rim" => {
            let mut t = rough_flat(36.0);
            t.craters.push(Crater {
                centre_m: [8.0, 0.0],
                radius_m: 7.0,
                depth_m: 1.2,
                rim_height_m: 0.5,
                rim_width_m: 2.0,
            });
            t.random_rocks = (3.0, 0.08);
            t.random_patches = (1.0, 2.0);
            Scenario::new(
                name,
                "waypoints over a crater rim, down to its floor, along the floor and out again",
                t,
                start(-8.0, 0.0, 0.0),
                Drive::Waypoints {
                    points_m: vec![[6.0, 0.0], [8.0, 3.0], [5.0, 5.0], [-6.0, 6.0]],
                    speed_mps: 0.3,
                    reach_m: 0.5,
                },
                90.0,
            )
        }
        "waypoints_rough" => {
            let mut t = rough_flat(36.0);
            t.bumps = (8.0, 0.04, 0.8);
            t.random_rocks = (6.0, 0.1);
            t.random_patches = (1.0, 2.5);
            Scenario::new(
                name,
                "autonomous waypoint following at 0.35 m/s on bumpy, rocky ground with loose patches",
                t,
                start(-12.0, -12.0, 45.0),
                Drive::Waypoints {
                    points_m: vec![[0.0, -10.0], [10.0, 0.0], [0.0, 10.0], [-10.0, 0.0]],
                    speed_mps: 0.35,
                    reach_m: 0.6,
                },
                120.0,
            )
        }
        "slip_loose_slope" => {
            let mut t = ramp_terrain(22.0);
            t.patches.push(FrictionPatch {
                centre_m: [6.0, 0.0],
                radius_m: 3.5,
                friction: 0.35,
            });
            Scenario::new(
                name,
                "forward ascent of a 22 degree slope into loose soil (friction 0.35): the wheels \
                 spin and the rover slides back; then backward descent (the paper's trial 2)",
                t,
                start(-1.0, 0.0, 0.0),
                Drive::Script(vec![
                    seg(30.0, 0.25, 0.0),
                    seg(2.0, 0.0, 0.0),
                    seg(20.0, -0.25, 0.0),
                ]),
                52.0,
            )
        }
        "near_tip_over_descent" => Scenario::new(
            name,
            "forward descent of a 5 m long 38 degree slope at 0.2 m/s, stopped past its foot: \
             the fore-aft margin drops below the risk limit and recovers (the paper's trial 1)",
            short_ramp_terrain(38.0, 5.0),
            start(6.5, 0.0, 180.0),
            Drive::Script(vec![seg(40.0, 0.2, 0.0), seg(5.0, 0.0, 0.0)]),
            45.0,
        ),
        "near_tip_over_rock_descent" => {
            let mut t = ramp_terrain(28.0);
            t.rocks.push(boulder(9.0, -0.25, 0.3, 0.12));
            Scenario::new(
                name,
                "forward descent of a 28 degree slope where the front-left wheel climbs a rock: \
                 roll and pitch add up, the margin dips and recovers (the paper's trial 3)",
                t,
                start(13.0, 0.0, 180.0),
                Drive::Script(vec![seg(40.0, 0.15, 0.0)]),
                40.0,
            )
        }
        "tip_over_cross_slope" => {
            let mut t = ramp_terrain(30.0);
            t.ramps.push(Ramp {
                angle_deg: 20.0,
                azimuth_rad: 0.0,
                start_m: 5.0,
                length_m: 7.0,
            });
            Scenario::new(
                name,
                "diagonal climb from a 30 degree slope into a steeper section: the rover rolls \
                 over its downhill wheels",
                t,
                start(3.0, -6.0, 60.0),
                Drive::Waypoints {
                    points_m: vec![[3.0 + 16.0 * 0.5, -6.0 + 16.0 * 0.866]],
                    speed_mps: 0.25,
                    reach_m: 0.5,
                },
                40.0,
            )
        }
        "tip_over_rock_descent" => {
            let mut t = ramp_terrain(30.0);
            t.rocks.push(boulder(9.0, -0.25, 0.5, 0.3));
            Scenario::new(
                name,
                "forward descent of a 30 degree slope where the front-left wheel climbs a \
                 boulder 0.3 m high: the rover pitches and rolls over its front-right wheel",
                t,
                start(13.0, 0.0, 180.0),
                Drive::Script(vec![seg(40.0, 0.15, 0.0)]),
                40.0,
            )
        }
        _ => return crate::dynamic::dynamic_scenario(name),
    };
    // Normal driving varies its speed with the seed; the risk, slip and tip-over scenarios
    // keep theirs, as their outcomes were tuned at those speeds.
    if NORMAL_DRIVING.contains(&name) {
        s.speed_jitter = 0.25;
    }
    Some(s)
}
