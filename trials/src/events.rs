//! Events derived from labels: risk onsets, point of no return, tipped, slip intervals.

use crate::label::Label;
use crate::trial::{GroundTruth, Trial};

/// Default tilt from which a rover counts as tipped, in rad (80 degrees).
///
/// A rover lying on its side rests a few degrees short of 90 degrees when a wheel or spoke
/// props it up, so "passes 90 degrees or rests on its side" is tested as tilt >= 80 degrees.
pub const TIPPED_TILT_RAD: f32 = 80.0 * std::f32::consts::PI / 180.0;

/// One moment of a trial.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Event {
    /// Sample index.
    pub index: usize,
    /// Stamp of that sample, in ns.
    pub stamp_ns: u64,
}

/// A maximal run of samples with one label.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Interval {
    /// The label of every sample in the run.
    pub label: Label,
    /// Index of the first sample.
    pub start: usize,
    /// Index one past the last sample.
    pub end: usize,
    /// Stamp of the first sample, in ns.
    pub start_ns: u64,
    /// Stamp of the last sample, in ns (so a one-sample run lasts 0 ns).
    pub last_ns: u64,
}

impl Interval {
    /// `last_ns - start_ns`, in ns.
    pub fn duration_ns(&self) -> u64 {
        self.last_ns - self.start_ns
    }
}

/// What happened in a labelled trial.
///
/// - `risk_onsets`: the first sample of every `tip_over_risk` run entered from `normal` or
///   `slip` (or at the start of the trial), and of a `tipped_over` run entered so (a tip-over
///   with no risk before its point of no return). A trial with a recovered near tip-over has
///   one and no point of no return.
/// - `point_of_no_return`: the first `tipped_over` sample (by the label's definition, the
///   moment the stability margin, static or with the motion, reached zero for good).
/// - `tipped`: the first sample whose ground-truth tilt reaches the tipped angle
///   ([`TIPPED_TILT_RAD`] by default); `None` without ground truth.
/// - `slip_intervals`: every run of `slip`.
/// - `intervals`: every run of every label, in order (for shading plots).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Events {
    /// Every maximal label run, in time order.
    pub intervals: Vec<Interval>,
    /// Starts of tip-over-risk episodes.
    pub risk_onsets: Vec<Event>,
    /// First sample past the point of no return.
    pub point_of_no_return: Option<Event>,
    /// First sample on the side or beyond (needs ground truth).
    pub tipped: Option<Event>,
    /// Runs of slip.
    pub slip_intervals: Vec<Interval>,
}

impl Events {
    /// Events of a trial with the default tipped angle; `None` if the trial has no labels.
    pub fn from_trial(trial: &Trial) -> Option<Events> {
        let labels = trial.labels()?;
        Some(Events::derive(
            trial.stamps_ns(),
            labels,
            trial.truth(),
            TIPPED_TILT_RAD,
        ))
    }

    /// Derives events from parallel slices (as a simulator has them before building a
    /// [`Trial`]). `truth`, when given, must be as long as `labels`; so must `stamps_ns`.
    ///
    /// # Panics
    /// If the slices differ in length (a programming error, not bad input).
    pub fn derive(
        stamps_ns: &[u64],
        labels: &[Label],
        truth: Option<&[GroundTruth]>,
        tipped_tilt_rad: f32,
    ) -> Events {
        assert_eq!(stamps_ns.len(), labels.len(), "one label per stamp");
        if let Some(t) = truth {
            assert_eq!(t.len(), labels.len(), "one ground truth per stamp");
        }
        let at = |index: usize| Event {
            index,
            stamp_ns: stamps_ns[index],
        };
        let mut intervals: Vec<Interval> = Vec::new();
        for (i, &l) in labels.iter().enumerate() {
            match intervals.last_mut() {
                Some(run) if run.label == l => {
                    run.end = i + 1;
                    run.last_ns = stamps_ns[i];
                }
                _ => intervals.push(Interval {
                    label: l,
                    start: i,
                    end: i + 1,
                    start_ns: stamps_ns[i],
                    last_ns: stamps_ns[i],
                }),
            }
        }
        let mut risk_onsets = Vec::new();
        let mut previous: Option<Label> = None;
        for run in &intervals {
            let entered_from_motion = matches!(previous, None | Some(Label::Normal | Label::Slip));
            // A tip-over so sudden that its first labelled sample is already past the point
            // of no return (a rock strike at speed) is a risk episode too, whose onset is that
            // point: without it the episode would go unscored.
            let risk = matches!(run.label, Label::TipOverRisk | Label::TippedOver);
            if risk && entered_from_motion {
                risk_onsets.push(at(run.start));
            }
            previous = Some(run.label);
        }
        let point_of_no_return = labels.iter().position(|&l| l == Label::TippedOver).map(at);
        let tipped = truth
            .and_then(|t| t.iter().position(|g| g.tilt_rad() >= tipped_tilt_rad))
            .map(at);
        let slip_intervals = intervals
            .iter()
            .filter(|r| r.label == Label::Slip)
            .copied()
            .collect();
        Events {
            intervals,
            risk_onsets,
            point_of_no_return,
            tipped,
            slip_intervals,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Label::*;

    fn stamps(n: usize) -> Vec<u64> {
        (0..n as u64).map(|i| i * 10).collect()
    }

    #[test]
    fn a_recovered_near_tip_over_has_a_risk_onset_and_no_point_of_no_return() {
        let l = [Normal, Normal, TipOverRisk, TipOverRisk, Normal];
        let e = Events::derive(&stamps(5), &l, None, TIPPED_TILT_RAD);
        assert_eq!(
            e.risk_onsets,
            vec![Event {
                index: 2,
                stamp_ns: 20
            }]
        );
        assert_eq!(e.point_of_no_return, None);
        assert_eq!(e.tipped, None);
        assert_eq!(e.intervals.len(), 3);
    }

    #[test]
    fn a_tip_over_has_onset_then_point_of_no_return_then_tipped() {
        let l = [Normal, TipOverRisk, TippedOver, TippedOver, TippedOver];
        let mut g = GroundTruth {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            stability_margin_rad: 0.5,
            slip_ratio: 0.0,
        };
        let mut truth = vec![g; 5];
        g.roll_rad = 1.5;
        truth[3] = g;
        truth[4] = g;
        let e = Events::derive(&stamps(5), &l, Some(&truth), TIPPED_TILT_RAD);
        assert_eq!(e.risk_onsets.len(), 1);
        assert_eq!(e.risk_onsets[0].index, 1);
        assert_eq!(e.point_of_no_return.unwrap().index, 2);
        assert_eq!(e.tipped.unwrap().index, 3);
    }

    #[test]
    fn risk_entered_from_tipped_over_is_not_a_new_onset() {
        let l = [
            Normal,
            TipOverRisk,
            TippedOver,
            TipOverRisk,
            Slip,
            TipOverRisk,
        ];
        let e = Events::derive(&stamps(6), &l, None, TIPPED_TILT_RAD);
        let onsets: Vec<usize> = e.risk_onsets.iter().map(|o| o.index).collect();
        assert_eq!(onsets, vec![1, 5]);
    }

    #[test]
    fn a_tip_over_with_no_risk_before_its_point_of_no_return_is_a_risk_onset() {
        // A rock strike at speed: the first labelled sample is already past the point of no
        // return; the episode must still be scored.
        let l = [Normal, Normal, TippedOver, TippedOver];
        let e = Events::derive(&stamps(4), &l, None, TIPPED_TILT_RAD);
        let onsets: Vec<usize> = e.risk_onsets.iter().map(|o| o.index).collect();
        assert_eq!(onsets, vec![2]);
        assert_eq!(e.point_of_no_return.unwrap().index, 2);
    }

    #[test]
    fn slip_intervals_are_the_runs_of_slip() {
        let l = [Slip, Slip, Normal, Slip, Slip, Slip, Normal];
        let e = Events::derive(&stamps(7), &l, None, TIPPED_TILT_RAD);
        assert_eq!(e.slip_intervals.len(), 2);
        assert_eq!((e.slip_intervals[0].start, e.slip_intervals[0].end), (0, 2));
        assert_eq!((e.slip_intervals[1].start, e.slip_intervals[1].end), (3, 6));
        assert_eq!(e.slip_intervals[1].duration_ns(), 20);
    }

    #[test]
    fn a_trial_that_starts_at_risk_has_an_onset_at_zero() {
        let e = Events::derive(&stamps(2), &[TipOverRisk, Normal], None, TIPPED_TILT_RAD);
        assert_eq!(e.risk_onsets[0].index, 0);
    }
}
