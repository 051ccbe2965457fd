//! The JSON sidecar of a trial: what produced it and with which parameters.

use serde::{Deserialize, Serialize};

/// Format tag written into every sidecar; a loader refuses other major versions.
pub const FORMAT_TAG: &str = "tipguard-trial/1";

/// Where a trial's samples came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialSource {
    /// Recorded on a real rover.
    Recorded,
    /// Produced by a simulator (rover_sim); ground truth is then exact.
    Simulated,
    /// Unknown (a CSV without a sidecar).
    Unknown,
}

/// The sidecar `<stem>.json` written beside `<stem>.csv`.
///
/// Everything but `format` and `name` is optional, so that hand-made and recorded trials
/// can have a minimal sidecar. `rover` and `terrain` are free-form JSON objects owned by
/// the producer (rover_sim writes its `RoverConfig` and terrain parameters there), so this
/// crate does not depend on the simulator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialMeta {
    /// Always [`FORMAT_TAG`].
    pub format: String,
    /// Short name of the trial, usually the file stem (`slip_loose_slope_s7`).
    pub name: String,
    /// Where the samples came from.
    #[serde(default = "unknown_source")]
    pub source: TrialSource,
    /// Scenario name in the simulator's catalogue, if simulated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scenario: Option<String>,
    /// Seed of the simulation (terrain, noise), if simulated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Rover parameters (geometry, mass, IMU mount), free-form.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rover: Option<serde_json::Value>,
    /// Terrain parameters, free-form.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub terrain: Option<serde_json::Value>,
    /// Program and version that wrote the trial (`tipguard-rover-sim 0.1.0`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub generator: Option<String>,
    /// Anything a person should know about this trial.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub notes: Option<String>,
}

fn unknown_source() -> TrialSource {
    TrialSource::Unknown
}

impl TrialMeta {
    /// Minimal metadata: the format tag, a name, source unknown, nothing else.
    pub fn named(name: impl Into<String>) -> Self {
        TrialMeta {
            format: FORMAT_TAG.to_owned(),
            name: name.into(),
            source: TrialSource::Unknown,
            scenario: None,
            seed: None,
            rover: None,
            terrain: None,
            generator: None,
            notes: None,
        }
    }
}
