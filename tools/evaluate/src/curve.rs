//! The stop curve: each tilt-based stopping rule swept over its one setting, so detectors are
//! compared at equal false-stop rates instead of at one operating point each.
//!
//! For every EmergencyStop margin `m` (degrees short of the rover's smallest static tip
//! angle) four detectors run over the same trials and the same tick trace: the tilt guard
//! alone and the shipped combination (learned detector and fusion as configured) with
//! `tilt.emergency_stop_margin_deg = m`, and the PX4- and ArduRover-style tilt limits at the
//! angle `smallest tip angle - m`. Each point is that detector's EmergencyStop detections,
//! median and minimum lead time, and false stops per hour of normal driving.

use serde::Serialize;
use thiserror::Error;
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::{
    ConfigError, FusionConfig, PolicyConfig, PolicyInput, TiltConfig, TiltGuard, TipAngles,
};
use tipguard_trials::{Events, Trial};
use tipguard_wire::Level;

use crate::baselines::{Detector, DetectorInput, TiltLimit};
use crate::metrics::{EvaluateError, ScoringConfig, Summary, Timeline, score_trial};
use crate::run::{RunError, imu_readings, replay_policy, run_trial};

/// The detectors of the stop curve, in report order.
pub const CURVE_DETECTORS: [&str; 4] = [
    "tipguard",
    "tilt_guard_alone",
    "px4_style",
    "ardurover_style",
];

/// One detector at one setting.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CurvePoint {
    /// One of [`CURVE_DETECTORS`].
    pub detector: &'static str,
    /// The EmergencyStop margin (deg short of the smallest static tip angle).
    pub margin_deg: f64,
    /// The tilt limits' angle at this margin (deg): `smallest tip angle - margin`.
    pub angle_deg: f64,
    /// Risk episodes stopped before their reference moment.
    pub detected: usize,
    /// Risk episodes.
    pub episodes: usize,
    /// Median EmergencyStop lead time over the detected episodes (s).
    pub median_lead_s: Option<f64>,
    /// Minimum EmergencyStop lead time (s).
    pub min_lead_s: Option<f64>,
    /// False EmergencyStops per hour of normal driving.
    pub false_stops_per_hour: f64,
}

/// The stop curve could not be computed.
#[derive(Debug, Error)]
pub enum CurveError {
    /// The supervisor tick could not be built or run.
    #[error(transparent)]
    Run(#[from] RunError),
    /// A swept margin makes an invalid policy (beyond the tip angle, say).
    #[error("stop margin {margin_deg} deg: {source}")]
    Margin {
        /// The margin.
        margin_deg: f64,
        /// Why the policy refused it.
        source: ConfigError,
    },
    /// A timeline did not fit its trial (a bug, reported rather than hidden).
    #[error(transparent)]
    Score(#[from] EvaluateError),
}

/// The recorded tick inputs with the tilt readings a tilt guard built from `tilt` gives on the
/// same accepted samples (a rejected sample has no tilt reading, as in the tick).
pub fn retilt(tilt: &TiltConfig, trial: &Trial, inputs: &[PolicyInput]) -> Vec<PolicyInput> {
    let mut guard = TiltGuard::new(tilt);
    imu_readings(trial)
        .iter()
        .zip(inputs)
        .map(|(r, input)| PolicyInput {
            tilt: input.tilt.map(|_| {
                let [ax, ay, az, gx, gy, gz] = r.values;
                guard.update(r.stamp_ns, [ax, ay, az], [gx, gy, gz])
            }),
            ..*input
        })
        .collect()
}

/// `config` with its tilt guard stopping at `margin_deg`; SlowDown and Warning margins are
/// raised to it where they were below (they may not be smaller than the stop margin).
fn with_stop_margin(config: &PolicyConfig, margin_deg: f64) -> PolicyConfig {
    let mut c = config.clone();
    let t = &mut c.tilt;
    t.emergency_stop_margin_deg = margin_deg;
    t.slow_down_margin_deg = t.slow_down_margin_deg.max(margin_deg);
    t.warning_margin_deg = t.warning_margin_deg.max(t.slow_down_margin_deg);
    c
}

/// The stop curve of `trials` at each of `margins_deg` (see the module docs).
///
/// # Errors
/// [`CurveError`] when the tick cannot be built or a margin makes an invalid policy.
pub fn stop_curve(
    model: &ModelFile,
    config: &PolicyConfig,
    trials: &[Trial],
    margins_deg: &[f64],
    scoring: &ScoringConfig,
) -> Result<Vec<CurvePoint>, CurveError> {
    let traces = trials
        .iter()
        .map(|t| run_trial(model, config, t).map(|(_, trace)| trace))
        .collect::<Result<Vec<_>, _>>()?;
    let events: Vec<Option<Events>> = trials.iter().map(Events::from_trial).collect();
    let tip_min_deg = TipAngles::from_config(&config.tilt).min_rad().to_degrees();
    let mut points = Vec::new();
    for &margin_deg in margins_deg {
        let shipped = with_stop_margin(config, margin_deg);
        shipped
            .validate()
            .map_err(|source| CurveError::Margin { margin_deg, source })?;
        let mut tilt_alone = shipped.clone();
        for level in [
            &mut tilt_alone.detector.warning,
            &mut tilt_alone.detector.slow_down,
            &mut tilt_alone.detector.emergency_stop,
        ] {
            level.enabled = false;
        }
        tilt_alone.fusion = FusionConfig::default();
        let angle_deg = tip_min_deg - margin_deg;
        let angle_rad = angle_deg.to_radians() as f32;

        let mut scores: [Vec<_>; 4] = Default::default();
        for ((trial, trace), ev) in trials.iter().zip(&traces).zip(&events) {
            let inputs = retilt(&shipped.tilt, trial, &trace.inputs);
            let replayed = |cfg: &PolicyConfig| {
                replay_policy(cfg, trace.shape, &inputs)
                    .map_err(|source| CurveError::Margin { margin_deg, source })
            };
            let limit = |mut d: TiltLimit| -> Vec<Level> {
                (0..trial.len())
                    .map(|i| {
                        d.step(&DetectorInput {
                            stamp_ns: trial.stamps_ns()[i],
                            residual: None,
                            tilt: trace.tilts[i].as_ref(),
                        })
                    })
                    .collect()
            };
            let timelines = [
                replayed(&shipped)?,
                replayed(&tilt_alone)?,
                limit(TiltLimit::px4(angle_rad)),
                limit(TiltLimit::ardurover(angle_rad)),
            ];
            for (k, levels) in timelines.into_iter().enumerate() {
                let timeline = Timeline {
                    stamps_ns: trial.stamps_ns().to_vec(),
                    levels,
                };
                scores[k].push(score_trial(
                    &timeline,
                    ev.as_ref(),
                    trial.labels(),
                    trial.truth(),
                    scoring,
                )?);
            }
        }
        for (detector, s) in CURVE_DETECTORS.into_iter().zip(&scores) {
            let summary = Summary::new(s);
            let stop = &summary.levels[2];
            points.push(CurvePoint {
                detector,
                margin_deg,
                angle_deg,
                detected: stop.detected,
                episodes: summary.risk_episodes,
                median_lead_s: stop.median_lead_s,
                min_lead_s: stop.min_lead_s,
                false_stops_per_hour: stop.false_alarms_per_hour,
            });
        }
    }
    Ok(points)
}
