//! The metrics on small hand-made trials, with every expected figure worked out by hand.
//! Samples are 100 ms apart (stamps i * 0.1 s), so index and time convert by eye.

use tipguard_evaluate::{ReferenceKind, ScoringConfig, Summary, Timeline, TrialScore, score_trial};
use tipguard_trials::{Events, GroundTruth, Label, TIPPED_TILT_RAD};
use tipguard_wire::Level;

use Label::{Normal as N, Slip as S, TipOverRisk as R, TippedOver as T};
use Level::{EmergencyStop as E, Nominal as O, SlowDown as D, Warning as W};

const DT_NS: u64 = 100_000_000;

fn stamps(n: usize) -> Vec<u64> {
    (0..n as u64).map(|i| i * DT_NS).collect()
}

fn truth_with_margins(margins: &[f32], tipped_from: Option<usize>) -> Vec<GroundTruth> {
    margins
        .iter()
        .enumerate()
        .map(|(i, &m)| GroundTruth {
            roll_rad: if tipped_from.is_some_and(|t| i >= t) {
                1.5
            } else {
                0.1
            },
            pitch_rad: 0.0,
            stability_margin_rad: m,
            slip_ratio: 0.0,
        })
        .collect()
}

fn score(
    labels: &[Label],
    levels: &[Level],
    truth: Option<&[GroundTruth]>,
    config: ScoringConfig,
) -> TrialScore {
    let st = stamps(labels.len());
    let events = Events::derive(&st, labels, truth, TIPPED_TILT_RAD);
    let timeline = Timeline {
        stamps_ns: st,
        levels: levels.to_vec(),
    };
    score_trial(&timeline, Some(&events), Some(labels), truth, &config).unwrap()
}

/// No guard zones around onsets or after episodes, to make the arithmetic plain.
const TIGHT: ScoringConfig = ScoringConfig {
    pre_onset_s: 0.0,
    post_episode_s: 0.0,
    settle_s: 0.0,
};

#[test]
fn lead_time_is_measured_to_the_point_of_no_return() {
    //            0  1  2  3  4  5  6  7  8  9
    let labels = [N, N, N, R, R, R, T, T, T, T];
    let levels = [O, O, O, O, W, D, E, E, E, E];
    let margins = [0.8, 0.8, 0.8, 0.15, 0.1, 0.05, 0.0, -0.1, -0.3, -0.5];
    let truth = truth_with_margins(&margins, Some(8));
    let s = score(&labels, &levels, Some(&truth), TIGHT);
    assert_eq!(s.risks.len(), 1);
    let r = &s.risks[0];
    assert_eq!(r.reference.kind, ReferenceKind::PointOfNoReturn);
    assert_eq!(r.reference.index, 6);
    // Warning at 0.4 s, SlowDown at 0.5 s, stop at 0.6 s: 0.2, 0.1 and 0.0 s before 0.6 s.
    let lead = r.lead_s.map(|l| (l.unwrap() * 1e6).round() / 1e6);
    assert_eq!(lead, [0.2, 0.1, 0.0]);
    // Tipped at sample 8 (0.8 s).
    assert_eq!(r.tipped_ns, Some(8 * DT_NS));
    let before_tipped = r
        .lead_before_tipped_s
        .map(|l| (l.unwrap() * 1e6).round() / 1e6);
    assert_eq!(before_tipped, [0.4, 0.3, 0.2]);
}

#[test]
fn a_recovered_near_tip_over_is_measured_to_its_closest_approach() {
    let labels = [N, N, R, R, R, R, N, N];
    let levels = [O, W, W, E, E, E, E, E];
    let margins = [0.8, 0.5, 0.17, 0.12, 0.09, 0.14, 0.3, 0.5];
    let truth = truth_with_margins(&margins, None);
    let s = score(&labels, &levels, Some(&truth), TIGHT);
    let r = &s.risks[0];
    assert_eq!(r.reference.kind, ReferenceKind::ClosestApproach);
    assert_eq!(r.reference.index, 4);
    // With no pre-onset allowance, the Warning of sample 1 is before the episode: the
    // detection is sample 2 (onset). Stop at sample 3: 0.1 s before the closest approach.
    assert_eq!(
        r.detected_ns,
        [Some(2 * DT_NS), Some(3 * DT_NS), Some(3 * DT_NS)]
    );
    assert!((r.lead_s[2].unwrap() - 0.1).abs() < 1e-9);
    assert_eq!(r.tipped_ns, None);
    assert_eq!(r.lead_before_tipped_s, [None; 3]);
}

#[test]
fn an_alarm_shortly_before_the_onset_counts_with_the_pre_onset_allowance() {
    let labels = [N, N, R, R, R, R, N, N];
    let levels = [O, W, W, E, E, E, E, E];
    let truth = truth_with_margins(&[0.8, 0.5, 0.17, 0.12, 0.09, 0.14, 0.3, 0.5], None);
    let config = ScoringConfig {
        pre_onset_s: 0.15,
        post_episode_s: 0.0,
        settle_s: 0.0,
    };
    let s = score(&labels, &levels, Some(&truth), config);
    // The Warning at 0.1 s is within 0.15 s of the onset at 0.2 s: lead 0.3 s before 0.4 s.
    assert!((s.risks[0].lead_s[0].unwrap() - 0.3).abs() < 1e-9);
    // And it is not a false alarm.
    assert_eq!(s.false_alarms, [0, 0, 0]);
}

#[test]
fn a_stop_after_the_reference_moment_is_a_miss() {
    let labels = [N, R, R, T, T];
    let levels = [O, O, O, O, E];
    let s = score(&labels, &levels, None, TIGHT);
    assert_eq!(s.risks[0].reference.index, 3);
    assert_eq!(s.risks[0].detected_ns, [None, None, None]);
    let summary = Summary::new([&s]);
    assert_eq!(summary.levels[2].detected, 0);
    assert_eq!(summary.levels[2].median_lead_s, None);
}

#[test]
fn without_ground_truth_a_recovery_is_measured_to_the_episode_end() {
    let labels = [N, R, R, R, N];
    let levels = [O, E, E, E, E];
    let s = score(&labels, &levels, None, TIGHT);
    assert_eq!(s.risks[0].reference.kind, ReferenceKind::EpisodeEnd);
    assert_eq!(s.risks[0].reference.index, 3);
    assert!((s.risks[0].lead_s[2].unwrap() - 0.2).abs() < 1e-9);
}

#[test]
fn false_alarms_are_episodes_that_start_in_normal_time() {
    //            0  1  2  3  4  5  6  7  8  9  10 11
    let labels = [N, N, N, N, N, N, N, N, N, N, N, N];
    let levels = [O, W, W, O, W, D, W, O, O, E, E, O];
    let s = score(&labels, &levels, None, TIGHT);
    // Warning episodes: 1-2, 4-6, 9-10 (E counts as >= Warning): 3. SlowDown: 5, 9-10: 2.
    // EmergencyStop: 9-10: 1.
    assert_eq!(s.false_alarms, [3, 2, 1]);
    // Normal time: 11 intervals of 0.1 s.
    assert!((s.normal_s - 1.1).abs() < 1e-9);
}

#[test]
fn an_unlabelled_trial_is_all_normal_time() {
    let st = stamps(36_001); // one hour at 10 Hz
    let mut levels = vec![O; st.len()];
    levels[100] = W;
    levels[20_000] = D;
    let timeline = Timeline {
        stamps_ns: st,
        levels,
    };
    let s = score_trial(&timeline, None, None, None, &ScoringConfig::default()).unwrap();
    // The first second settles (the first window fills): the samples at 0.0 to 1.0 s
    // inclusive, 11 intervals of 0.1 s; the rest is normal time.
    assert!((s.normal_s - 3598.9).abs() < 1e-6, "{}", s.normal_s);
    assert_eq!(s.false_alarms, [2, 1, 0]);
    let summary = Summary::new([&s]);
    assert!((summary.levels[0].false_alarms_per_hour - 2.0 * 3600.0 / 3598.9).abs() < 1e-9);
    assert!((summary.levels[1].false_alarms_per_hour - 3600.0 / 3598.9).abs() < 1e-9);
    assert_eq!(summary.max_level_in_slip, None);
}

#[test]
fn slip_reports_its_highest_level_and_its_alarms_are_not_false() {
    let labels = [N, N, S, S, S, N, N, N];
    let levels = [O, O, W, D, W, W, O, O];
    let config = ScoringConfig {
        pre_onset_s: 0.0,
        post_episode_s: 0.1,
        settle_s: 0.0,
    };
    let s = score(&labels, &levels, None, config);
    assert_eq!(s.max_level_in_slip, Some(D));
    // The Warning episode (2-5) starts in slip; the post allowance covers sample 5.
    assert_eq!(s.false_alarms, [0, 0, 0]);
    // Normal time: samples 0, 1, 6 start intervals outside the zone 0.2 .. 0.5 s.
    assert!((s.normal_s - 0.3).abs() < 1e-9);
}

#[test]
fn the_summary_takes_medians_and_minima_over_trials() {
    let make = |stop_at: usize| {
        let labels = [N, N, N, R, R, R, T, T];
        let mut levels = [O; 8];
        for l in levels.iter_mut().skip(stop_at) {
            *l = E;
        }
        score(&labels, &levels, None, TIGHT)
    };
    // Stops 0.3, 0.2 and 0.0 s before the point of no return at 0.6 s.
    let scores = [make(3), make(4), make(6)];
    let summary = Summary::new(&scores);
    assert_eq!(summary.risk_episodes, 3);
    let stop = &summary.levels[2];
    assert_eq!(stop.detected, 3);
    assert_eq!(stop.detected_early, 2);
    assert!((stop.median_lead_s.unwrap() - 0.2).abs() < 1e-9);
    assert!((stop.min_lead_s.unwrap() - 0.0).abs() < 1e-9);
}

#[test]
fn a_timeline_of_the_wrong_length_is_an_error() {
    let timeline = Timeline {
        stamps_ns: stamps(3),
        levels: vec![O; 2],
    };
    assert!(score_trial(&timeline, None, None, None, &ScoringConfig::default()).is_err());
}

#[test]
fn the_settling_time_at_the_start_is_neither_normal_time_nor_a_false_alarm() {
    // 100 ms samples: settle 0.25 s covers samples 0 to 2.
    let labels = [N, N, N, N, N, N, N, N];
    let levels = [W, W, W, O, O, W, O, O];
    let config = ScoringConfig {
        pre_onset_s: 0.0,
        post_episode_s: 0.0,
        settle_s: 0.25,
    };
    let s = score(&labels, &levels, None, config);
    assert_eq!(s.false_alarms, [1, 0, 0]);
    assert!((s.normal_s - 0.4).abs() < 1e-9, "{}", s.normal_s);
}
