//! The per-sample annotation of a trial.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// What the rover was doing at one sample, as annotated (the paper's classes plus `TippedOver`).
///
/// The labels are ordered by severity: `Normal < Slip < TipOverRisk < TippedOver`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Label {
    /// Ordinary driving, including rough terrain and the undulating gait of spoked wheels.
    Normal,
    /// The wheels turn but the rover does not follow (slip ratio above the annotator's limit).
    Slip,
    /// The stability margin is below the risk limit; the rover may still recover.
    TipOverRisk,
    /// Past the point of no return: the stability margin reached zero and did not recover.
    /// Covers the fall itself and the rover lying on its side or roof afterwards.
    TippedOver,
}

impl Label {
    /// Every label, in severity order.
    pub const ALL: [Label; 4] = [
        Label::Normal,
        Label::Slip,
        Label::TipOverRisk,
        Label::TippedOver,
    ];

    /// The spelling used in trial files: `normal`, `slip`, `tip_over_risk`, `tipped_over`.
    pub const fn as_str(self) -> &'static str {
        match self {
            Label::Normal => "normal",
            Label::Slip => "slip",
            Label::TipOverRisk => "tip_over_risk",
            Label::TippedOver => "tipped_over",
        }
    }
}

impl fmt::Display for Label {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A label spelling that is none of the four in [`Label::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown label {found:?}; expected one of normal, slip, tip_over_risk, tipped_over")]
pub struct UnknownLabel {
    /// The text that was found.
    pub found: String,
}

impl FromStr for Label {
    type Err = UnknownLabel;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Label::ALL
            .into_iter()
            .find(|l| l.as_str() == s)
            .ok_or_else(|| UnknownLabel {
                found: s.to_owned(),
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_label_round_trips_through_its_spelling() {
        for l in Label::ALL {
            assert_eq!(l.as_str().parse::<Label>(), Ok(l));
            assert_eq!(l.to_string(), l.as_str());
        }
    }

    #[test]
    fn spellings_are_case_sensitive_and_exact() {
        assert!("Normal".parse::<Label>().is_err());
        assert!("tip-over-risk".parse::<Label>().is_err());
        assert!("".parse::<Label>().is_err());
    }

    #[test]
    fn serde_uses_the_file_spelling() {
        let s = serde_json::to_string(&Label::TipOverRisk).unwrap();
        assert_eq!(s, "\"tip_over_risk\"");
    }
}
