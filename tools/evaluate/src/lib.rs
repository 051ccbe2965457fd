//! Detection metrics for tipguard, and the baseline detectors they compare against.
//!
//! A detector run over a trial gives a [`Timeline`]: the commanded [`Level`](tipguard_wire::Level) after each
//! sample. [`score_trial`] sets it against the trial's ground-truth [`Events`](tipguard_trials::Events):
//!
//! - **Risk episodes.** Each risk onset starts an episode that lasts while the labels stay
//!   `tip_over_risk` or `tipped_over`. Its *reference moment* is the point of no return when
//!   the rover went past it, otherwise the closest approach (the sample of the smallest
//!   stability margin in the episode, from the ground truth), otherwise the episode's end.
//!   For each alarm level (Warning, SlowDown, EmergencyStop) the first sample at or above it
//!   from `pre_onset_s` before the onset to the reference moment counts as the detection,
//!   and the **lead time** is the reference moment minus that sample's stamp (positive:
//!   early). The lead time before *tipped* is reported beside it when the rover tipped.
//! - **False alarms.** An *alarm episode* of a level is a maximal run of samples at or above
//!   it. One that starts in *normal time* is a false alarm. Normal time is every sample
//!   outside the guarded zones: each risk episode from `pre_onset_s` before its onset to
//!   `post_episode_s` after its end, and each slip interval to `post_episode_s` after its end.
//!   Rates are episodes per hour of normal time. The first `settle_s` of a trial (the first
//!   window filling) is neither. An unlabelled trial (such as a BorealTC run)
//!   is all normal time.
//! - **Slip.** The highest level commanded during slip intervals (plus `post_episode_s`).
//!
//! [`Summary`] adds trials up: detections per level, median and minimum lead time, false
//! alarms per hour per level, and the highest level seen in slip.
//!
//! The baselines ([`TiltLimit`], [`FixedThresholds`], [`Telemanom`]) implement [`Detector`]
//! over the same per-tick inputs the supervisor's tick produces.
//!
//! [`stop_curve`] sweeps the stop margin of the tilt-based rules (the tilt guard, the shipped
//! combination, the PX4- and ArduRover-style limits), so they can be compared at equal
//! false-stop rates rather than each at one setting.

#![forbid(unsafe_code)]
mod baselines;
mod closed_loop;
mod curve;
mod evaluation;
mod metrics;
mod r2;
mod run;
mod stop_window;

pub use baselines::{
    Detector, DetectorInput, ErrorKind, FixedThresholds, Telemanom, TiltLimit, dynamic_threshold,
};

pub use closed_loop::{
    AgainstNoSupervisor, CLOSED_LOOP_DETECTORS, ClosedLoopError, ClosedLoopEvaluation,
    ClosedLoopSummary, ClosedLoopTrace, EpisodeLead, NO_SUPERVISOR, ORACLE, Outcome, Proportion,
    StoppableByFamily, against_no_supervisor, closed_loop_outcome, episode_leads,
    evaluate_closed_loop, kept_of_stoppable, parallel_map, run_closed_loop, run_closed_loop_traced,
    summarise,
};
pub use curve::{CURVE_DETECTORS, CurveError, CurvePoint, retilt, stop_curve};
pub use evaluation::{
    DetectorScore, DetectorSummary, Evaluation, EvaluationError, TrialResult, evaluate,
};
pub use metrics::{
    ALARM_LEVELS, EvaluateError, LevelStats, Reference, ReferenceKind, RiskScore, ScoringConfig,
    Summary, Timeline, TrialScore, score_trial,
};
pub use r2::{R2Score, R2Stats};
pub use run::{
    ALL_THREE, DetectorTimeline, LEARNED_ALONE, LEARNED_AND_STABILITY, RunError, SHIPPED,
    STABILITY_GUARD_ALONE, TILT_AND_STABILITY, TILT_GUARD_ALONE, TickTrace, imu_readings,
    policy_variants, replay_policy, run_trial,
};
pub use stop_window::{
    CLEAR_DIFFERENCE, COARSE_S, FINE_SPAN_S, GRID_S, REFINE_S, StopWindow, WindowOpens,
    first_clear_difference, stop_window, upright_from,
};
