//! The scenario catalogue: every named scenario, each a scenario file in `scenarios/`
//! (`<name>.toml`, the format of [`Scenario::parse`]), built into the binary.
//!
//! World frame: x east, y north, z up; slopes rise along +x from x = 0 unless said otherwise.

use std::path::Path;

use crate::scenario::Scenario;

/// The catalogue: its names in order, and each name's file text, from one list.
macro_rules! catalogue {
    ($(#[$doc:meta])* $($name:literal),* $(,)?) => {
        $(#[$doc])*
        pub const SCENARIOS: &[&str] = &[$($name),*];

        /// The shipped file of a catalogue name.
        fn catalogue_text(name: &str) -> Option<&'static str> {
            match name {
                $($name => Some(include_str!(concat!("../../../scenarios/", $name, ".toml"))),)*
                _ => None,
            }
        }
    };
}

catalogue! {
    /// Every scenario name in the catalogue, in a stable order: the quasi-static scenarios,
    /// then the dynamic families ([`crate::DYNAMIC_FAMILIES`]: per family its twin, near miss
    /// and tip-over). Each is `scenarios/<name>.toml`.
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
}

/// The scenarios of normal driving whose speed varies with the seed (their files'
/// `speed_jitter`; every scenario of the catalogue that is neither slip, near tip-over nor
/// tip-over, except `flat_speed_sweep`, which sweeps its own speeds, and the families' twins).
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

/// Whether the scenario of that name is normal driving, where every stop is a false one: a
/// catalogue scenario whose file says `hazard = "normal"` ([`NORMAL_DRIVING`],
/// `flat_speed_sweep`, and the dynamic families' twins).
pub fn is_normal_driving(name: &str) -> bool {
    scenario(name).is_some_and(|s| s.is_normal_driving())
}

/// The scenario of that name (see [`SCENARIOS`]), or `None`.
pub fn scenario(name: &str) -> Option<Scenario> {
    let text = catalogue_text(name)?;
    let path = Path::new("scenarios").join(format!("{name}.toml"));
    // The shipped files are read and checked by `tests/scenario_files.rs`.
    Some(Scenario::parse(text, &path).expect("the shipped scenario files are valid"))
}
