//! The dynamic tip-over families: tip-overs that inertia drives, where a limit on the tilt
//! alone comes late (issue 13). Each family is one terrain feature met at speed, in three
//! variants: the normal-driving twin (the same kind of ground driven safely), a near miss
//! (the margin dips and recovers) and a full tip-over.
//!
//! Each scenario is a file (`scenarios/<name>.toml`, `family = "<family>"`): the twin is
//! `hazard = "normal"`, the near miss and the tip-over `hazard = "risk"`. The families and
//! their severities were fixed by simulating the training seeds before any detector was tuned
//! on them, and are not to be changed to suit a detector: they are re-run on seeds no one here
//! has seen. A family's severity is the size of its feature (a boulder's or rock's protrusion,
//! a pit's depth, a descent's angle, a curb's height), chosen so that the variant shows its
//! outcome on the training seeds; `tests/dataset.rs` checks them, and the `sweep` example
//! explores a family at other severities.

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
