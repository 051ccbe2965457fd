//! Running every detector over one trial: the shipped supervisor tick, its two halves alone,
//! and the baselines, all from one pass of the same tick code.

use thiserror::Error;
use tipguard_core::{NoClock, Tick, TickBuildError};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::{
    AXES, ConfigError, ForecastShape, FusionConfig, ImuSample, Level, Policy, PolicyConfig,
    PolicyInput, Residual, TiltReading, TipAngles,
};
use tipguard_trials::Trial;

use crate::baselines::{Detector, DetectorInput, ErrorKind, FixedThresholds, Telemanom, TiltLimit};
use crate::metrics::Timeline;

/// The shipped combination: learned detector and tilt guard through the policy.
pub const SHIPPED: &str = "tipguard";
/// The shipped policy with the learned detector's levels disabled.
pub const TILT_GUARD_ALONE: &str = "tilt_guard_alone";
/// The shipped policy with the tilt guard disabled.
pub const LEARNED_ALONE: &str = "learned_detector_alone";

/// Building the ticks failed.
#[derive(Debug, Error)]
pub enum RunError {
    /// The model and policy do not make a supervisor tick (or a variant's policy).
    #[error("cannot build the supervisor tick for {variant}: {source}")]
    Tick {
        /// Which detector variant.
        variant: &'static str,
        /// Why.
        source: TickBuildError,
    },
}

/// One detector's timeline on one trial.
#[derive(Debug, Clone, PartialEq)]
pub struct DetectorTimeline {
    /// The detector's name.
    pub detector: String,
    /// Its level after each sample.
    pub timeline: Timeline,
}

/// What the shipped tick produced per sample, beside its levels: the inputs of the
/// baselines, the residuals for the report, and its policy's inputs (to replay other
/// policies on, [`replay_policy`]).
#[derive(Debug, Clone)]
pub struct TickTrace {
    /// The forecaster's window and horizon.
    pub shape: ForecastShape,
    /// The input the tick gave its policy at each sample.
    pub inputs: Vec<PolicyInput>,
    /// The residual completed at each sample, if any.
    pub residuals: Vec<Option<Residual<AXES>>>,
    /// The tilt reading at each sample, if the sample was accepted.
    pub tilts: Vec<Option<TiltReading>>,
}

/// The trial's samples as the supervisor receives them: `seq` is the sample's index in the
/// trial (as `tipguard replay` numbers them), `stamp_ns` its stamp.
pub fn imu_readings(trial: &Trial) -> Vec<ImuSample> {
    trial
        .stamps_ns()
        .iter()
        .zip(trial.samples())
        .enumerate()
        .map(|(seq, (&stamp_ns, &values))| ImuSample {
            seq: seq as u64,
            stamp_ns,
            values,
        })
        .collect()
}

/// Steps a fresh policy of `config` through recorded tick inputs; with `blind_tilt` the tilt
/// readings' levels are taken as Nominal (a disabled tilt guard). Policy-only experiments
/// (debounce settings, say) replay one tick trace instead of running the forecaster again.
pub fn replay_policy(
    config: &PolicyConfig,
    shape: ForecastShape,
    inputs: &[PolicyInput],
    blind_tilt: bool,
) -> Result<Vec<Level>, ConfigError> {
    let mut policy = Policy::new(config, shape)?;
    Ok(inputs
        .iter()
        .map(|input| {
            let tilt = input.tilt.map(|t| TiltReading {
                level: if blind_tilt { Level::Nominal } else { t.level },
                ..t
            });
            policy.step(&PolicyInput { tilt, ..*input }).level
        })
        .collect())
}

/// The shipped policy's two halves alone: (tilt guard alone: the learned detector's levels
/// disabled; learned detector alone: the tilt guard disabled). Each half is judged on its own
/// requests: no fusion rule ties it to the other.
pub(crate) fn halves(config: &PolicyConfig) -> (PolicyConfig, PolicyConfig) {
    let mut tilt_only = config.clone();
    for level in [
        &mut tilt_only.detector.warning,
        &mut tilt_only.detector.slow_down,
        &mut tilt_only.detector.emergency_stop,
    ] {
        level.enabled = false;
    }
    let mut learned_only = config.clone();
    learned_only.tilt.enabled = false;
    tilt_only.fusion = FusionConfig::default();
    learned_only.fusion = FusionConfig::default();
    (tilt_only, learned_only)
}

/// Runs every detector over `trial`; the first timeline is the shipped one.
///
/// The tilt baselines trip at the angle where the shipped tilt guard stops: the rover's
/// smallest static tip angle less `tilt.emergency_stop_margin_deg` (PX4's and ArduRover's own
/// defaults, 60 degrees and disabled, would never trip before this rover tips).
pub fn run_trial(
    model: &ModelFile,
    config: &PolicyConfig,
    trial: &Trial,
) -> Result<(Vec<DetectorTimeline>, TickTrace), RunError> {
    let readings = imu_readings(trial);
    let stamps: Vec<u64> = trial.stamps_ns().to_vec();

    let (tilt_only, learned_only) = halves(config);

    // One tick of the shipped configuration runs the sample guard, the forecaster, the
    // scorer and the tilt guard once; the two variants differ only in the policy, so each
    // replays the very inputs the tick gave its own policy (a disabled tilt guard reads as a
    // tilt guard that never leaves Nominal). A test checks that this equals a whole tick
    // built with the variant's configuration.
    let mut tick = Tick::new(model, config).map_err(|source| RunError::Tick {
        variant: SHIPPED,
        source,
    })?;
    let shape = tick.shape();
    let n = readings.len();
    let mut trace = TickTrace {
        shape,
        residuals: Vec::with_capacity(n),
        tilts: Vec::with_capacity(n),
        inputs: Vec::with_capacity(n),
    };
    let mut shipped = Vec::with_capacity(n);
    for r in &readings {
        // A trial is recorded on one host clock: each sample is received at its stamp.
        let out = tick.on_sample(r, r.stamp_ns, 0, &mut NoClock);
        shipped.push(out.decision.level);
        trace.residuals.push(out.residual);
        trace.tilts.push(out.tilt);
        trace.inputs.push(PolicyInput {
            now_ns: out.now_ns,
            seq: r.seq,
            verdict: out.verdict,
            residual: out.residual,
            tilt: out.tilt,
            overruns: 0,
        });
    }
    let replay = |variant: &'static str, cfg: &PolicyConfig, blind_tilt: bool| {
        replay_policy(cfg, shape, &trace.inputs, blind_tilt).map_err(|e| RunError::Tick {
            variant,
            source: TickBuildError::Policy(e),
        })
    };
    let tilt_levels = replay(TILT_GUARD_ALONE, &tilt_only, false)?;
    let learned_levels = replay(LEARNED_ALONE, &learned_only, true)?;
    let mut timelines: Vec<DetectorTimeline> = [SHIPPED, TILT_GUARD_ALONE, LEARNED_ALONE]
        .into_iter()
        .zip([shipped, tilt_levels, learned_levels])
        .map(|(name, levels)| DetectorTimeline {
            detector: name.to_owned(),
            timeline: Timeline {
                stamps_ns: stamps.clone(),
                levels,
            },
        })
        .collect();

    let stop_angle = (TipAngles::from_config(&config.tilt).min_rad()
        - config.tilt.emergency_stop_margin_deg.to_radians()) as f32;
    let mut baselines: Vec<Box<dyn Detector>> = vec![
        Box::new(TiltLimit::px4(stop_angle)),
        Box::new(TiltLimit::ardurover(stop_angle)),
        Box::new(FixedThresholds::paper(ErrorKind::Mse)),
        Box::new(FixedThresholds::paper(ErrorKind::Mae)),
        Box::new(Telemanom::new()),
    ];
    for d in &mut baselines {
        let levels: Vec<Level> = (0..readings.len())
            .map(|i| {
                d.step(&DetectorInput {
                    stamp_ns: stamps[i],
                    residual: trace.residuals[i].as_ref(),
                    tilt: trace.tilts[i].as_ref(),
                })
            })
            .collect();
        timelines.push(DetectorTimeline {
            detector: d.name(),
            timeline: Timeline {
                stamps_ns: stamps.clone(),
                levels,
            },
        });
    }
    Ok((timelines, trace))
}
