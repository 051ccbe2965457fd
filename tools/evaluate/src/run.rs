//! Running every detector over one trial: the shipped supervisor tick, the ablation of its
//! sources (each alone, each pair, all three), and the baselines, all from one pass of the
//! same tick code.

use thiserror::Error;
use tipguard_core::{NoClock, Tick, TickBuildError};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::{
    ConfigError, ForecastShape, FusionConfig, Policy, PolicyConfig, PolicyInput, Residual,
    StabilityConfig, StabilityGuard, StabilityReading, TiltReading, TipAngles,
};
use tipguard_trials::Trial;
use tipguard_wire::{AXES, ImuSample, Level};

use crate::baselines::{Detector, DetectorInput, ErrorKind, FixedThresholds, Telemanom, TiltLimit};
use crate::metrics::Timeline;

/// The shipped combination: learned detector and tilt guard through the policy.
pub const SHIPPED: &str = "tipguard";
/// The shipped policy with the learned detector's levels disabled.
pub const TILT_GUARD_ALONE: &str = "tilt_guard_alone";
/// The shipped policy with the tilt guard disabled.
pub const LEARNED_ALONE: &str = "learned_detector_alone";
/// The dynamic stability guard alone (tilt guard and learned detector disabled).
pub const STABILITY_GUARD_ALONE: &str = "stability_guard_alone";
/// The tilt and stability guards, the learned detector disabled.
pub const TILT_AND_STABILITY: &str = "tilt_and_stability";
/// The learned detector and the stability guard, the tilt guard disabled.
pub const LEARNED_AND_STABILITY: &str = "learned_and_stability";
/// The shipped policy with the stability guard enabled: all three sources.
pub const ALL_THREE: &str = "tipguard_with_stability";

/// The shipped policy's variants, in report order: the policy itself, then each source alone,
/// each pair and all three (the ablation). Variants differ only in which sources may request a
/// level; a source alone is judged on its own requests (no fusion rule ties it to another).
/// The stability guard of a variant that has it is enabled with the shipped `[stability]`
/// settings, whether or not the shipped policy enables it.
pub fn policy_variants(config: &PolicyConfig) -> [(&'static str, PolicyConfig); 7] {
    let with = |enable_learned: bool, tilt: bool, stability: bool, fused: bool| {
        let mut c = config.clone();
        if !enable_learned {
            for level in [
                &mut c.detector.warning,
                &mut c.detector.slow_down,
                &mut c.detector.emergency_stop,
            ] {
                level.enabled = false;
            }
        }
        c.tilt.enabled = tilt;
        c.stability.enabled = stability;
        if !fused {
            c.fusion = FusionConfig::default();
        }
        c
    };
    [
        (SHIPPED, config.clone()),
        (TILT_GUARD_ALONE, with(false, true, false, false)),
        (LEARNED_ALONE, with(true, false, false, false)),
        (STABILITY_GUARD_ALONE, with(false, false, true, false)),
        (TILT_AND_STABILITY, with(false, true, true, false)),
        (LEARNED_AND_STABILITY, with(true, false, true, true)),
        (ALL_THREE, with(true, true, true, true)),
    ]
}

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

/// Steps a fresh policy of `config` through recorded tick inputs; the tilt and stability
/// readings' levels are taken as Nominal where `config` disables that guard (the readings
/// themselves are those of enabled guards). Policy-only experiments (debounce settings, say)
/// replay one tick trace instead of running the forecaster again.
pub fn replay_policy(
    config: &PolicyConfig,
    shape: ForecastShape,
    inputs: &[PolicyInput],
) -> Result<Vec<Level>, ConfigError> {
    let mut policy = Policy::new(config, shape)?;
    let (tilt_on, stability_on) = (config.tilt.enabled, config.stability.enabled);
    Ok(inputs
        .iter()
        .map(|input| {
            let tilt = input.tilt.map(|t| TiltReading {
                level: if tilt_on { t.level } else { Level::Nominal },
                ..t
            });
            let stability = input.stability.map(|r| StabilityReading {
                level: if stability_on {
                    r.level
                } else {
                    Level::Nominal
                },
                ..r
            });
            policy
                .step(&PolicyInput {
                    tilt,
                    stability,
                    ..*input
                })
                .level
        })
        .collect())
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

    // One tick of the shipped configuration runs the sample guard, the forecaster, the
    // scorer and the tilt guard once; the variants differ only in the policy, so each replays
    // the very inputs the tick gave its own policy (a disabled guard reads as one that never
    // leaves Nominal). The stability readings come from an enabled stability guard fed the
    // same accepted samples, so a variant with it sees what its own tick would. A test checks
    // that this equals a whole tick built with the variant's configuration.
    let mut tick = Tick::new(model, config).map_err(|source| RunError::Tick {
        variant: SHIPPED,
        source,
    })?;
    let mut stability_guard = StabilityGuard::new(
        &StabilityConfig {
            enabled: true,
            ..config.stability.clone()
        },
        &config.tilt,
    );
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
        let stability = out
            .verdict
            .accepted
            .then(|| stability_guard.update(r.stamp_ns, r.accel_mps2(), r.gyro_radps()));
        shipped.push(out.decision.level);
        trace.residuals.push(out.residual);
        trace.tilts.push(out.tilt);
        trace.inputs.push(PolicyInput {
            now_ns: out.now_ns,
            seq: r.seq,
            verdict: out.verdict,
            residual: out.residual,
            tilt: out.tilt,
            stability,
            motion: out.motion,
            overruns: 0,
        });
    }
    let mut timelines = Vec::new();
    for (name, variant) in policy_variants(config) {
        let levels = if name == SHIPPED {
            std::mem::take(&mut shipped)
        } else {
            replay_policy(&variant, shape, &trace.inputs).map_err(|e| RunError::Tick {
                variant: name,
                source: TickBuildError::Policy(e),
            })?
        };
        timelines.push(DetectorTimeline {
            detector: name.to_owned(),
            timeline: Timeline {
                stamps_ns: stamps.clone(),
                levels,
            },
        });
    }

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
