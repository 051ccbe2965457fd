//! Lead times, false alarms and slip levels of one detector's timeline on one trial.

use serde::Serialize;
use thiserror::Error;
use tipguard_trials::{Events, GroundTruth, Label};
use tipguard_wire::Level;

/// The levels that count as alarms, in order; arrays indexed by "alarm level" follow it.
pub const ALARM_LEVELS: [Level; 3] = [Level::Warning, Level::SlowDown, Level::EmergencyStop];

const NS_PER_S: f64 = 1e9;

/// How alarms are attributed to events (see the crate docs).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ScoringConfig {
    /// How long before a risk onset an alarm still detects it, in s (default 2.0: the
    /// learned detector may see abnormal motion before the margin crosses its limit).
    pub pre_onset_s: f64,
    /// How long after a risk or slip episode ends its alarms still belong to it, in s
    /// (default 3.0: the policy's hold times, 1 s and 2 s, let levels decay one step at a
    /// time).
    pub post_episode_s: f64,
    /// The first seconds of a trial, while the supervisor fills its first window and warns
    /// that it cannot judge yet, are neither normal time nor a false alarm (default 1.0; the
    /// paper's model needs 0.3 s).
    pub settle_s: f64,
}

impl Default for ScoringConfig {
    fn default() -> Self {
        ScoringConfig {
            pre_onset_s: 2.0,
            post_episode_s: 3.0,
            settle_s: 1.0,
        }
    }
}

/// The level a detector commanded after each sample of a trial.
#[derive(Debug, Clone, PartialEq)]
pub struct Timeline {
    /// Sample stamps, ns (the trial's).
    pub stamps_ns: Vec<u64>,
    /// The level after each sample.
    pub levels: Vec<Level>,
}

/// A timeline does not fit its trial.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum EvaluateError {
    /// The timeline has another length than the trial.
    #[error("timeline has {found} levels for a trial of {expected} samples")]
    Length {
        /// Samples in the trial.
        expected: usize,
        /// Levels in the timeline.
        found: usize,
    },
}

/// What a risk episode's lead times are measured against.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum ReferenceKind {
    /// The rover went past the point of no return.
    PointOfNoReturn,
    /// It recovered; the sample of the smallest stability margin.
    ClosestApproach,
    /// It recovered and the trial has no ground truth: the episode's last sample.
    EpisodeEnd,
}

/// The reference moment of a risk episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct Reference {
    /// Which moment it is.
    pub kind: ReferenceKind,
    /// Its sample index.
    pub index: usize,
    /// Its stamp, ns.
    pub stamp_ns: u64,
}

/// One risk episode, scored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct RiskScore {
    /// Sample index of the onset.
    pub onset_index: usize,
    /// One past the episode's last sample.
    pub end_index: usize,
    /// What lead times are measured against.
    pub reference: Reference,
    /// Stamp of the first sample on the side, when the rover tipped, ns.
    pub tipped_ns: Option<u64>,
    /// Per alarm level ([`ALARM_LEVELS`]): the stamp of its detection, ns.
    pub detected_ns: [Option<u64>; 3],
    /// Per alarm level: reference moment minus detection, in s (positive: before).
    pub lead_s: [Option<f64>; 3],
    /// Per alarm level: tipped minus detection, in s, when the rover tipped.
    pub lead_before_tipped_s: [Option<f64>; 3],
}

/// One trial, scored.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialScore {
    /// Every risk episode.
    pub risks: Vec<RiskScore>,
    /// Normal time, in s.
    pub normal_s: f64,
    /// Per alarm level: alarm episodes that started in normal time.
    pub false_alarms: [usize; 3],
    /// Highest level during slip (and `post_episode_s` after), when the trial has slip.
    pub max_level_in_slip: Option<Level>,
}

fn ns(s: f64) -> u64 {
    (s * NS_PER_S).round().max(0.0) as u64
}

/// Scores one detector's timeline on one trial; `events` and `truth` are the trial's
/// (`None` for an unlabelled trial: all normal time).
pub fn score_trial(
    timeline: &Timeline,
    events: Option<&Events>,
    labels: Option<&[Label]>,
    truth: Option<&[GroundTruth]>,
    config: &ScoringConfig,
) -> Result<TrialScore, EvaluateError> {
    let n = timeline.stamps_ns.len();
    if timeline.levels.len() != n {
        return Err(EvaluateError::Length {
            expected: n,
            found: timeline.levels.len(),
        });
    }
    let stamps = &timeline.stamps_ns;
    let levels = &timeline.levels;
    let (pre, post) = (ns(config.pre_onset_s), ns(config.post_episode_s));

    // Guarded zones, as stamp ranges [from, to]: the settling time first.
    let mut guarded: Vec<(u64, u64)> = Vec::new();
    if let Some(&first) = stamps.first()
        && config.settle_s > 0.0
    {
        guarded.push((first, first + ns(config.settle_s)));
    }
    let mut risks = Vec::new();
    let mut slip_zones = Vec::new();
    if let (Some(events), Some(labels)) = (events, labels) {
        for onset in &events.risk_onsets {
            let end = (onset.index..n)
                .find(|&i| !matches!(labels[i], Label::TipOverRisk | Label::TippedOver))
                .unwrap_or(n);
            let reference = reference(events, truth, onset.index, end, stamps);
            let from_ns = onset.stamp_ns.saturating_sub(pre);
            let mut detected_ns = [None; 3];
            for (k, alarm) in ALARM_LEVELS.iter().enumerate() {
                detected_ns[k] = (0..=reference.index)
                    .find(|&i| stamps[i] >= from_ns && levels[i] >= *alarm)
                    .map(|i| stamps[i]);
            }
            let tipped_ns = events
                .tipped
                .filter(|t| t.index >= onset.index && t.index <= end)
                .map(|t| t.stamp_ns);
            let lead = |to: u64, d: Option<u64>| d.map(|d| (to as f64 - d as f64) / NS_PER_S);
            risks.push(RiskScore {
                onset_index: onset.index,
                end_index: end,
                reference,
                tipped_ns,
                detected_ns,
                lead_s: detected_ns.map(|d| lead(reference.stamp_ns, d)),
                lead_before_tipped_s: detected_ns.map(|d| tipped_ns.and_then(|t| lead(t, d))),
            });
            let last = stamps[end.saturating_sub(1).max(onset.index)];
            guarded.push((from_ns, last.saturating_add(post)));
        }
        for slip in &events.slip_intervals {
            let zone = (slip.start_ns, slip.last_ns.saturating_add(post));
            guarded.push(zone);
            slip_zones.push(zone);
        }
    }
    let in_any = |zones: &[(u64, u64)], t: u64| zones.iter().any(|&(a, b)| t >= a && t <= b);

    // Normal time: samples outside every guarded zone, each worth the interval to the next.
    let mut normal_ns = 0u64;
    for i in 0..n.saturating_sub(1) {
        if !in_any(&guarded, stamps[i]) {
            normal_ns += stamps[i + 1] - stamps[i];
        }
    }

    let mut false_alarms = [0usize; 3];
    for (k, alarm) in ALARM_LEVELS.iter().enumerate() {
        for i in 0..n {
            let starts = levels[i] >= *alarm && (i == 0 || levels[i - 1] < *alarm);
            if starts && !in_any(&guarded, stamps[i]) {
                false_alarms[k] += 1;
            }
        }
    }

    let max_level_in_slip = (!slip_zones.is_empty()).then(|| {
        (0..n)
            .filter(|&i| in_any(&slip_zones, stamps[i]))
            .map(|i| levels[i])
            .max()
            .unwrap_or(Level::Nominal)
    });

    Ok(TrialScore {
        risks,
        normal_s: normal_ns as f64 / NS_PER_S,
        false_alarms,
        max_level_in_slip,
    })
}

/// The reference moment of the risk episode `onset .. end`.
fn reference(
    events: &Events,
    truth: Option<&[GroundTruth]>,
    onset: usize,
    end: usize,
    stamps: &[u64],
) -> Reference {
    if let Some(p) = events
        .point_of_no_return
        .filter(|p| p.index >= onset && p.index <= end)
    {
        return Reference {
            kind: ReferenceKind::PointOfNoReturn,
            index: p.index,
            stamp_ns: p.stamp_ns,
        };
    }
    let last = end.saturating_sub(1).max(onset);
    if let Some(truth) = truth {
        let index = (onset..=last)
            .min_by(|&a, &b| {
                truth[a]
                    .stability_margin_rad
                    .total_cmp(&truth[b].stability_margin_rad)
            })
            .unwrap_or(onset);
        return Reference {
            kind: ReferenceKind::ClosestApproach,
            index,
            stamp_ns: stamps[index],
        };
    }
    Reference {
        kind: ReferenceKind::EpisodeEnd,
        index: last,
        stamp_ns: stamps[last],
    }
}

/// One alarm level over many trials.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LevelStats {
    /// The level.
    pub level: Level,
    /// Risk episodes in which it fired by the reference moment.
    pub detected: usize,
    /// Risk episodes in which it fired early (lead time > 0).
    pub detected_early: usize,
    /// Median lead time over detected episodes, s.
    pub median_lead_s: Option<f64>,
    /// Smallest lead time over detected episodes, s.
    pub min_lead_s: Option<f64>,
    /// False alarm episodes in normal time.
    pub false_alarms: usize,
    /// `false_alarms` per hour of normal time.
    pub false_alarms_per_hour: f64,
}

/// Many trials' scores added up.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Risk episodes in all trials.
    pub risk_episodes: usize,
    /// Normal time in all trials, h.
    pub normal_hours: f64,
    /// Per alarm level ([`ALARM_LEVELS`]).
    pub levels: [LevelStats; 3],
    /// Highest level during slip over all trials with slip.
    pub max_level_in_slip: Option<Level>,
}

impl Summary {
    /// Adds up trial scores.
    pub fn new<'a>(scores: impl IntoIterator<Item = &'a TrialScore>) -> Summary {
        let scores: Vec<&TrialScore> = scores.into_iter().collect();
        let risk_episodes = scores.iter().map(|s| s.risks.len()).sum();
        let normal_hours = scores.iter().map(|s| s.normal_s).sum::<f64>() / 3600.0;
        let levels = std::array::from_fn(|k| {
            let mut leads: Vec<f64> = scores
                .iter()
                .flat_map(|s| &s.risks)
                .filter_map(|r| r.lead_s[k])
                .collect();
            leads.sort_by(f64::total_cmp);
            let false_alarms = scores.iter().map(|s| s.false_alarms[k]).sum();
            LevelStats {
                level: ALARM_LEVELS[k],
                detected: leads.len(),
                detected_early: leads.iter().filter(|&&l| l > 0.0).count(),
                median_lead_s: median(&leads),
                min_lead_s: leads.first().copied(),
                false_alarms,
                false_alarms_per_hour: if normal_hours > 0.0 {
                    false_alarms as f64 / normal_hours
                } else {
                    0.0
                },
            }
        });
        Summary {
            risk_episodes,
            normal_hours,
            levels,
            max_level_in_slip: scores.iter().filter_map(|s| s.max_level_in_slip).max(),
        }
    }
}

/// The median of sorted values (the mean of the middle two for an even count).
fn median(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some((sorted[n / 2 - 1] + sorted[n / 2]) / 2.0),
    }
}
