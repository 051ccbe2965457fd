//! Closed loop: the simulated rover driven with a supervisor in the loop, and the outcome
//! (did it stay upright, what did the stops cost) per detector.
//!
//! The shipped supervisor runs as the live process does: `tipguard_core::Engine` (the loop
//! around the tick) publishes a `SafetyCommand` per sample into an in-process outbox, and a
//! controller model admits it through the drive gate (`tipguard_gate::Gate`, a 200 ms
//! deadline on the supervisor's clock) and drives at the speed it grants, as
//! `tipguard controller` does. The rover obeys after the
//! profile's actuation delay, at its braking deceleration ([`tipguard_rover_sim::Governor`]).
//! Every other detector (each source alone, the baselines) reads the same tick's output and
//! commands the ceiling of its level; the oracle stops at the ground-truth risk onset and says
//! whether an episode was preventable at all.

use std::cell::Cell;
use std::rc::Rc;
use tipguard_core::{Engine, Host, NoClock, Outbox, ResetGate, Tick, TickBuildError};
use tipguard_lstm_kernel::ModelFile;

use tipguard_gate::{Gate, GateConfig};
use tipguard_policies::{PolicyConfig, TipAngles};
use tipguard_profile::StoppingModel;
use tipguard_rover_sim::{
    ClosedLoopRun, DatasetEntry, Governor, OpenLoop, RISK_MARGIN_RAD, SimulateError,
    simulate_closed_loop,
};
use tipguard_trials::{GroundTruth, ImuVector, TIPPED_TILT_RAD};
use tipguard_wire::{
    Cause, CommandKind, SLOW_DOWN_CEILING, SafetyCommand, SupervisorStatus, WIRE_VERSION,
};
use tipguard_wire::{ImuSample, Level};

use crate::baselines::{Detector, DetectorInput, ErrorKind, FixedThresholds, TiltLimit};
use crate::run::{
    ALL_THREE, LEARNED_ALONE, SHIPPED, STABILITY_GUARD_ALONE, TILT_GUARD_ALONE, policy_variants,
};
use crate::stop_window::{StopWindow, stop_window};

/// No supervisor: the rover drives the scenario whatever happens.
pub const NO_SUPERVISOR: &str = "no_supervisor";
/// Stops at the ground-truth risk onset (stability margin below the risk limit): whether an
/// episode can be prevented at all with this stopping model.
pub const ORACLE: &str = "oracle";

/// Every closed-loop detector, in report order.
pub const CLOSED_LOOP_DETECTORS: &[&str] = &[
    NO_SUPERVISOR,
    SHIPPED,
    TILT_GUARD_ALONE,
    LEARNED_ALONE,
    STABILITY_GUARD_ALONE,
    ALL_THREE,
    "px4_tilt",
    "ardurover_crash_angle",
    "paper_mse_thresholds",
    ORACLE,
];

/// A ground speed below this (m/s) is standing still.
const STANDSTILL_MPS: f32 = 0.02;

/// The outcome of one scenario, seed and detector in closed loop.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Outcome {
    /// Scenario name.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// The detector in the loop.
    pub detector: String,
    /// Normal driving (`rover_sim::is_normal_driving`: the catalogue's normal driving and the
    /// dynamic families' twins): every stop here is a false stop.
    pub normal: bool,
    /// The rover tipped over (tilt beyond the trials' tipped limit).
    pub tipped: bool,
    /// The smallest ground-truth stability margin reached, rad.
    pub min_margin_rad: f32,
    /// When the rover was in most danger, s: the first moment its margin went below 0 (the
    /// centre of mass beyond a tip-over edge), else the time of its smallest margin.
    pub danger_at_s: f32,
    /// Ground speed at the first EmergencyStop command, m/s.
    pub speed_at_stop_mps: Option<f32>,
    /// The lead that stop needed, s: the profile's actuation delay plus the braking time at
    /// that speed (`StoppingModel::required_lead_s`, supervisor latency taken as 0).
    pub required_lead_s: Option<f32>,
    /// Recorded time, s.
    pub duration_s: f32,
    /// EmergencyStops commanded (entries into the level).
    pub stops: u32,
    /// SlowDowns commanded (entries into the level from below).
    pub slow_downs: u32,
    /// Time of the first EmergencyStop command, s.
    pub first_stop_s: Option<f32>,
    /// From the first EmergencyStop command to standstill, s (`None`: never stood still).
    pub stopping_time_s: Option<f32>,
    /// Distance driven from the first EmergencyStop command to standstill, m.
    pub stopping_distance_m: Option<f32>,
    /// Driving time lost to slowing and stopping: the sum over samples of (1 - applied
    /// speed fraction), s.
    pub lost_time_s: f32,
    /// When the stop-effectiveness alarm first named a stop the rover did not follow
    /// (`STOP_INEFFECTIVE`), s; `None` also where the causes were not recorded (a
    /// hardware-in-the-loop run: its motor bus carries levels only).
    pub stop_ineffective_s: Option<f32>,
}

/// One detector's outcomes over a dataset.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClosedLoopSummary {
    /// The detector.
    pub detector: String,
    /// Runs (risk and normal driving).
    pub runs: usize,
    /// Risk runs (not normal driving).
    pub risk_runs: usize,
    /// Runs that tipped over.
    pub tipped: usize,
    /// Risk runs the oracle kept upright.
    pub preventable: usize,
    /// Preventable runs this detector kept upright.
    pub prevented: usize,
    /// EmergencyStops per hour of normal driving.
    pub false_stops_per_hour: f64,
    /// SlowDowns per hour of normal driving.
    pub false_slow_downs_per_hour: f64,
    /// Fraction of normal-driving time lost to slowing and stopping.
    pub lost_time_fraction: f64,
    /// Hours of normal driving.
    pub normal_hours: f64,
}

/// One risk episode's stop against what it needed: the lead achieved is the time from the
/// detector's first EmergencyStop to the moment of most danger in the run without a
/// supervisor (`Outcome::danger_at_s` of `no_supervisor`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct EpisodeLead {
    /// Scenario.
    pub scenario: String,
    /// Seed.
    pub seed: u64,
    /// Detector.
    pub detector: String,
    /// The lead the stop needed at its speed, s.
    pub required_lead_s: f32,
    /// The lead it had, s (negative: it came after the moment of most danger).
    pub achieved_lead_s: f32,
    /// The rover tipped in this detector's run.
    pub tipped: bool,
}

/// Every risk run's [`EpisodeLead`] with a stop, where the same scenario and seed also ran
/// without a supervisor.
pub fn episode_leads(outcomes: &[Outcome]) -> Vec<EpisodeLead> {
    outcomes
        .iter()
        .filter(|o| !o.normal && o.detector != NO_SUPERVISOR)
        .filter_map(|o| {
            let open = outcomes.iter().find(|p| {
                p.detector == NO_SUPERVISOR && p.scenario == o.scenario && p.seed == o.seed
            })?;
            Some(EpisodeLead {
                scenario: o.scenario.clone(),
                seed: o.seed,
                detector: o.detector.clone(),
                required_lead_s: o.required_lead_s?,
                achieved_lead_s: open.danger_at_s - o.first_stop_s?,
                tipped: o.tipped,
            })
        })
        .collect()
}

/// A count out of a total, with its 95 % Wilson score interval (the interval a small count
/// needs: 5 of 13 is 18 to 64 %, not "38 %").
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Proportion {
    /// How many.
    pub count: usize,
    /// Out of how many.
    pub of: usize,
    /// The interval's lower end, a fraction in [0, 1].
    pub low: f64,
    /// Its upper end.
    pub high: f64,
}

impl Proportion {
    /// `count` of `of`, with its 95 % Wilson interval ([0, 1] when `of` is 0: nothing known).
    pub fn new(count: usize, of: usize) -> Proportion {
        if of == 0 {
            return Proportion {
                count,
                of,
                low: 0.0,
                high: 1.0,
            };
        }
        let z = 1.959_963_984_540_054_f64;
        let n = of as f64;
        let p = count as f64 / n;
        let centre = p + z * z / (2.0 * n);
        let spread = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
        let denominator = 1.0 + z * z / n;
        Proportion {
            count,
            of,
            low: ((centre - spread) / denominator).max(0.0),
            high: ((centre + spread) / denominator).min(1.0),
        }
    }
}

impl std::fmt::Display for Proportion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} of {} ({:.0} to {:.0} %)",
            self.count,
            self.of,
            100.0 * self.low,
            100.0 * self.high
        )
    }
}

/// One detector counted against what happens with no supervisor at all, run by run (the same
/// scenario and seed): the figures a headline may claim (issue 31 item 1).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct AgainstNoSupervisor {
    /// The detector.
    pub detector: String,
    /// Of the risk runs that tip over with no supervisor, those this detector keeps upright.
    pub kept: Proportion,
    /// Of the risk runs that stay upright with no supervisor, those this detector's stops tip
    /// over.
    pub made_worse: Proportion,
    /// Of the dynamic families' normal-driving twins, those it stops at least once.
    pub twins_stopped: Proportion,
    /// Of the other normal-driving runs, those it stops at least once.
    pub normal_stopped: Proportion,
    /// Of the stoppable runs (crate::stop_window), those it keeps upright.
    pub kept_of_stoppable: Proportion,
}

/// One detector on one family's runs that tip without a supervisor (a dynamic family, or
/// `catalogue` for the catalogue's risk scenarios): how many, how many are stoppable, and how
/// many of each it keeps upright.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct StoppableByFamily {
    /// The detector.
    pub detector: String,
    /// The family.
    pub family: String,
    /// Of its runs that tip without a supervisor, those it keeps upright.
    pub kept: Proportion,
    /// Of its stoppable runs, those it keeps upright.
    pub kept_of_stoppable: Proportion,
}

/// Each detector but [`NO_SUPERVISOR`], per family ([`StoppableByFamily`]), from the outcomes
/// and the runs' stop windows (a run without its window is not counted).
pub fn kept_of_stoppable(outcomes: &[Outcome], windows: &[StopWindow]) -> Vec<StoppableByFamily> {
    let family = |w: &StopWindow| w.family.clone().unwrap_or_else(|| "catalogue".to_owned());
    let mut families: Vec<String> = windows
        .iter()
        .filter(|w| w.tips_unsupervised)
        .map(family)
        .collect();
    families.sort();
    families.dedup();
    let mut rows = Vec::new();
    for &detector in CLOSED_LOOP_DETECTORS
        .iter()
        .filter(|&&d| d != NO_SUPERVISOR)
    {
        for f in &families {
            let runs: Vec<(&Outcome, &StopWindow)> = outcomes
                .iter()
                .filter(|o| o.detector == detector)
                .filter_map(|o| {
                    let w = window_of(windows, o)?;
                    (w.tips_unsupervised && family(w) == *f).then_some((o, w))
                })
                .collect();
            if runs.is_empty() {
                continue;
            }
            let kept = |only_stoppable: bool| {
                let of: Vec<_> = runs
                    .iter()
                    .filter(|(_, w)| !only_stoppable || w.stoppable)
                    .collect();
                Proportion::new(of.iter().filter(|(o, _)| !o.tipped).count(), of.len())
            };
            rows.push(StoppableByFamily {
                detector: detector.to_owned(),
                family: f.clone(),
                kept: kept(false),
                kept_of_stoppable: kept(true),
            });
        }
    }
    rows
}

fn window_of<'a>(windows: &'a [StopWindow], o: &Outcome) -> Option<&'a StopWindow> {
    windows
        .iter()
        .find(|w| w.scenario == o.scenario && w.seed == o.seed)
}

/// Each detector but [`NO_SUPERVISOR`] against it, in [`CLOSED_LOOP_DETECTORS`] order; a run
/// without its `no_supervisor` counterpart is not counted, nor a run without its stop window
/// in `kept_of_stoppable`. Empty without `no_supervisor` runs.
pub fn against_no_supervisor(
    outcomes: &[Outcome],
    windows: &[StopWindow],
) -> Vec<AgainstNoSupervisor> {
    let unsupervised = |o: &Outcome| {
        outcomes
            .iter()
            .find(|u| u.detector == NO_SUPERVISOR && u.scenario == o.scenario && u.seed == o.seed)
    };
    CLOSED_LOOP_DETECTORS
        .iter()
        .filter(|&&name| name != NO_SUPERVISOR)
        .filter_map(|&name| {
            let mine: Vec<(&Outcome, &Outcome)> = outcomes
                .iter()
                .filter(|o| o.detector == name)
                .filter_map(|o| unsupervised(o).map(|u| (o, u)))
                .collect();
            if mine.is_empty() {
                return None;
            }
            let risk = || mine.iter().filter(|(o, _)| !o.normal);
            let tips: Vec<_> = risk().filter(|(_, u)| u.tipped).collect();
            let upright: Vec<_> = risk().filter(|(_, u)| !u.tipped).collect();
            let twin = |o: &Outcome| tipguard_rover_sim::is_dynamic_twin(&o.scenario);
            let twins: Vec<_> = mine.iter().filter(|(o, _)| o.normal && twin(o)).collect();
            let plain: Vec<_> = mine.iter().filter(|(o, _)| o.normal && !twin(o)).collect();
            let stopped = |runs: &[&(&Outcome, &Outcome)]| {
                Proportion::new(runs.iter().filter(|(o, _)| o.stops > 0).count(), runs.len())
            };
            Some(AgainstNoSupervisor {
                detector: name.to_owned(),
                kept: Proportion::new(tips.iter().filter(|(o, _)| !o.tipped).count(), tips.len()),
                made_worse: Proportion::new(
                    upright.iter().filter(|(o, _)| o.tipped).count(),
                    upright.len(),
                ),
                twins_stopped: stopped(&twins),
                normal_stopped: stopped(&plain),
                kept_of_stoppable: {
                    let stoppable: Vec<_> = tips
                        .iter()
                        .filter(|(o, _)| window_of(windows, o).is_some_and(|w| w.stoppable))
                        .collect();
                    Proportion::new(
                        stoppable.iter().filter(|(o, _)| !o.tipped).count(),
                        stoppable.len(),
                    )
                },
            })
        })
        .collect()
}

/// The closed-loop evaluation: every outcome and one summary per detector.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ClosedLoopEvaluation {
    /// One summary per detector, in [`CLOSED_LOOP_DETECTORS`] order.
    pub summaries: Vec<ClosedLoopSummary>,
    /// Each detector against no supervisor at all, run by run (what a headline may claim).
    pub against_no_supervisor: Vec<AgainstNoSupervisor>,
    /// Each detector per family, on the runs that tip without a supervisor and the stoppable.
    pub stoppable_by_family: Vec<StoppableByFamily>,
    /// The stop window of every risk run (crate::stop_window; a run that stays upright
    /// without a supervisor is not scanned).
    pub stop_windows: Vec<StopWindow>,
    /// Each risk episode's stop: lead needed against lead had.
    pub leads: Vec<EpisodeLead>,
    /// Every run.
    pub outcomes: Vec<Outcome>,
}

/// A closed-loop run failed.
#[derive(Debug, thiserror::Error)]
pub enum ClosedLoopError {
    /// The model and policy do not make a supervisor tick.
    #[error("cannot build the supervisor tick: {0}")]
    Tick(#[from] TickBuildError),
    /// The simulator failed.
    #[error("cannot simulate {scenario} seed {seed}: {source}")]
    Simulate {
        /// Scenario.
        scenario: String,
        /// Seed.
        seed: u64,
        /// Why.
        source: SimulateError,
    },
    /// Receive times given for another number of samples than the run has.
    #[error("{given} receive times for a run of {samples} samples")]
    ReceiveTimes {
        /// Times given.
        given: usize,
        /// Samples in the run.
        samples: usize,
    },
    /// A detector name that is not in [`CLOSED_LOOP_DETECTORS`].
    #[error("no closed-loop detector {0:?}; known: {CLOSED_LOOP_DETECTORS:?}")]
    UnknownDetector(String),
}

/// The simulator's clock as the supervisor's host clock (the engine's only clock), set by
/// the rover before each sample.
struct SimHost(Rc<Cell<u64>>);

impl Host for SimHost {
    fn now_ns(&mut self) -> u64 {
        self.0.get()
    }
}

/// The in-process transport: the last command sent (statuses and log events are dropped).
#[derive(Default)]
struct LastCommand(Option<SafetyCommand>);

impl Outbox for LastCommand {
    fn send_command(&mut self, command: &SafetyCommand) {
        self.0 = Some(*command);
    }
    fn send_status(&mut self, _: &SupervisorStatus) {}
    fn log(&mut self, _: tipguard_core::LogEvent) {}
    /// No durable latch store in the closed loop: every simulated run starts afresh.
    fn persist_latch(&mut self, _latch: &tipguard_core::LatchRecord) -> bool {
        true
    }
    fn latch_store_failed(&self) -> bool {
        false
    }
}

/// The fraction of full speed a controller may drive at `level` (the ceiling of
/// `SafetyCommand::speed_limit`, so a baseline's level means what the shipped command means).
fn level_limit(level: Level) -> f32 {
    let decision_free = SafetyCommand {
        level: level.as_u8(),
        kind: CommandKind::Sample as u8,
        speed_scale: 1.0,
        version: WIRE_VERSION,
        ..SafetyCommand::stop(0, 0, 0, CommandKind::Sample, Cause::NONE)
    };
    decision_free.speed_limit(SLOW_DOWN_CEILING)
}

/// The supervisor loop in the rover's closed loop: the engine (the shipped policy's or a
/// variant's), its host clock, and the controller's gate.
struct SupervisorLoop {
    engine: Engine<LastCommand, SimHost>,
    clock: Rc<Cell<u64>>,
    gate: Gate,
}

/// The controller model's gate: `tipguard controller`'s defaults (a 200 ms deadline, the
/// default SlowDown ceiling, the supervisor's clock).
fn controller_gate() -> GateConfig {
    GateConfig::new(200_000_000, SLOW_DOWN_CEILING, true).expect("valid gate settings")
}

/// How a detector turns the IMU into a level.
enum Judge {
    /// A supervisor loop, commands through the gate (the shipped policy or one of its
    /// variants, each in an engine of its own: the same tick code, its own configuration).
    Supervisor(Box<SupervisorLoop>),
    /// A baseline on the shipped tick's tilt readings and residuals.
    Baseline {
        detector: Box<dyn Detector>,
        tick: Box<Tick>,
    },
    /// The ground truth: a latched stop once the margin is below the risk limit.
    Oracle { stopped: bool },
}

/// A supervisor (or a baseline, or the oracle) and its controller, as the rover sees them.
struct SupervisedRover<'a> {
    judge: Judge,
    levels: Vec<Level>,
    /// The causes of each command (none for a baseline or the oracle).
    causes: Vec<Cause>,
    /// The host time each sample is received at; `None`: at its stamp ([`EPOCH_NS`] on).
    received_ns: Option<&'a [u64]>,
}

impl<'a> SupervisedRover<'a> {
    fn new(
        model: &ModelFile,
        config: &PolicyConfig,
        detector: &str,
        received_ns: Option<&'a [u64]>,
    ) -> Result<Self, ClosedLoopError> {
        let stop_angle = (TipAngles::from_config(&config.tilt).min_rad()
            - config.tilt.emergency_stop_margin_deg.to_radians()) as f32;
        let baseline = |detector: Box<dyn Detector>| -> Result<Judge, ClosedLoopError> {
            Ok(Judge::Baseline {
                detector,
                tick: Box::new(Tick::new(model, config)?),
            })
        };
        let variant = policy_variants(config)
            .into_iter()
            .find(|(name, _)| *name == detector)
            .map(|(_, c)| c);
        let judge = match (variant, detector) {
            (Some(variant), _) => {
                let clock = Rc::new(Cell::new(0));
                let engine = Engine::new(
                    Tick::new(model, &variant)?,
                    LastCommand::default(),
                    SimHost(Rc::clone(&clock)),
                    ResetGate::new(1, 0),
                    u64::MAX,
                    SupervisorStatus::default(),
                );
                Judge::Supervisor(Box::new(SupervisorLoop {
                    engine,
                    clock,
                    gate: Gate::new(controller_gate()),
                }))
            }
            (None, "px4_tilt") => baseline(Box::new(TiltLimit::px4(stop_angle)))?,
            (None, "ardurover_crash_angle") => {
                baseline(Box::new(TiltLimit::ardurover(stop_angle)))?
            }
            (None, "paper_mse_thresholds") => {
                baseline(Box::new(FixedThresholds::paper(ErrorKind::Mse)))?
            }
            (None, ORACLE) => Judge::Oracle { stopped: false },
            (None, other) => return Err(ClosedLoopError::UnknownDetector(other.to_owned())),
        };
        Ok(SupervisedRover {
            judge,
            levels: Vec::new(),
            causes: Vec::new(),
            received_ns,
        })
    }
}

/// The stamps of a simulated trial start at 0; the supervisor's host clock is offset so that
/// no time is 0 (a host clock never reads 0 on a running machine).
const EPOCH_NS: u64 = 1_000_000_000;

impl Governor for SupervisedRover<'_> {
    fn on_sample(
        &mut self,
        index: usize,
        stamp_ns: u64,
        sample: &ImuVector,
        truth: &GroundTruth,
    ) -> f32 {
        // A sample past the receive times given runs at its stamp; the run is refused after
        // (`ClosedLoopError::ReceiveTimes`).
        let now_ns = self
            .received_ns
            .and_then(|r| r.get(index).copied())
            .unwrap_or(EPOCH_NS + stamp_ns);
        let imu = ImuSample {
            seq: index as u64,
            stamp_ns,
            values: *sample,
        };
        let mut cause = Cause::NONE;
        let (level, limit) = match &mut self.judge {
            Judge::Supervisor(run) => {
                run.clock.set(now_ns);
                run.engine.on_sample(&imu, now_ns, now_ns);
                let command = run
                    .engine
                    .outbox()
                    .0
                    .expect("a sample tick sends a command");
                let limit = run
                    .gate
                    .admit(&command.gate_view(), 1, now_ns)
                    .unwrap_or(0.0);
                cause = Cause::from_bits(command.cause).unwrap_or(Cause::ALL);
                (command.level(), limit)
            }
            Judge::Baseline { detector, tick } => {
                let out = tick.on_sample(&imu, now_ns, 0, &mut NoClock);
                let level = detector.step(&DetectorInput {
                    stamp_ns,
                    residual: out.residual.as_ref(),
                    tilt: out.tilt.as_ref(),
                });
                (level, level_limit(level))
            }
            Judge::Oracle { stopped } => {
                *stopped |= truth.stability_margin_rad < RISK_MARGIN_RAD;
                let level = if *stopped {
                    Level::EmergencyStop
                } else {
                    Level::Nominal
                };
                (level, level_limit(level))
            }
        };
        self.levels.push(level);
        self.causes.push(cause);
        limit
    }
}

/// Runs `entry` in closed loop with `detector` ([`CLOSED_LOOP_DETECTORS`]) and measures the
/// outcome. `model` and `config` are the shipped supervisor's.
///
/// # Errors
/// [`ClosedLoopError`] when the tick cannot be built, the detector is unknown or the
/// simulator fails.
pub fn run_closed_loop(
    model: &ModelFile,
    config: &PolicyConfig,
    entry: &DatasetEntry,
    detector: &str,
    stopping: &StoppingModel,
) -> Result<Outcome, ClosedLoopError> {
    run_closed_loop_traced(model, config, entry, detector, stopping, None).map(|t| t.outcome)
}

/// A closed-loop run whole: the simulated run, the level after each sample, the outcome.
#[derive(Debug, Clone)]
pub struct ClosedLoopTrace {
    /// The run as simulated (trial, commanded and applied limits, speed, distance).
    pub run: ClosedLoopRun,
    /// The detector's level after each sample.
    pub levels: Vec<Level>,
    /// The causes of each command (none for a baseline or the oracle; empty where not
    /// recorded).
    pub causes: Vec<Cause>,
    /// What came of it.
    pub outcome: Outcome,
}

/// [`run_closed_loop`], keeping the run and its levels. With `received_ns`, sample `k` reaches
/// the supervisor at host time `received_ns[k]` (a hardware-in-the-loop run's receive times,
/// so that run's decisions replay here bit for bit); without, at its stamp.
///
/// # Errors
/// As [`run_closed_loop`], and [`ClosedLoopError::ReceiveTimes`] when `received_ns` does not
/// hold one time per sample.
pub fn run_closed_loop_traced(
    model: &ModelFile,
    config: &PolicyConfig,
    entry: &DatasetEntry,
    detector: &str,
    stopping: &StoppingModel,
    received_ns: Option<&[u64]>,
) -> Result<ClosedLoopTrace, ClosedLoopError> {
    let scenario = &entry.scenario;
    let sim_error = |source| ClosedLoopError::Simulate {
        scenario: scenario.name.clone(),
        seed: entry.seed,
        source,
    };
    let (run, levels, causes) = if detector == NO_SUPERVISOR {
        let run = simulate_closed_loop(scenario, entry.seed, &mut OpenLoop, stopping)
            .map_err(sim_error)?;
        let n = run.commanded.len();
        (run, vec![Level::Nominal; n], vec![Cause::NONE; n])
    } else {
        let mut rover = SupervisedRover::new(model, config, detector, received_ns)?;
        let run =
            simulate_closed_loop(scenario, entry.seed, &mut rover, stopping).map_err(sim_error)?;
        (run, rover.levels, rover.causes)
    };
    if let Some(r) = received_ns
        && r.len() != run.commanded.len()
    {
        return Err(ClosedLoopError::ReceiveTimes {
            given: r.len(),
            samples: run.commanded.len(),
        });
    }
    let outcome = closed_loop_outcome(entry, detector, stopping, &run, &levels, &causes);
    Ok(ClosedLoopTrace {
        run,
        levels,
        causes,
        outcome,
    })
}

/// The outcome of a closed-loop `run` of `entry` under `detector`, with its level and causes
/// after each sample: tipped or not, the closest margin, the stops and what they cost, and
/// whether a stop was shown ineffective.
pub fn closed_loop_outcome(
    entry: &DatasetEntry,
    detector: &str,
    stopping: &StoppingModel,
    run: &ClosedLoopRun,
    levels: &[Level],
    causes: &[Cause],
) -> Outcome {
    let scenario = &entry.scenario;
    let truth = run.trial.truth().unwrap_or(&[]);
    let stamps = run.trial.stamps_ns();
    let dt_s = 1.0 / scenario.imu.rate_hz as f32;
    let time_s = |i: usize| stamps[i] as f32 * 1e-9;
    let mut stops = 0;
    let mut slow_downs = 0;
    let mut previous = Level::Nominal;
    for &level in levels {
        if level == Level::EmergencyStop && previous != Level::EmergencyStop {
            stops += 1;
        }
        if level == Level::SlowDown && previous < Level::SlowDown {
            slow_downs += 1;
        }
        previous = level;
    }
    let first_stop = levels.iter().position(|&l| l == Level::EmergencyStop);
    let margins: Vec<f32> = truth.iter().map(|g| g.stability_margin_rad).collect();
    let min_margin_rad = margins.iter().copied().fold(f32::INFINITY, f32::min);
    let danger = margins
        .iter()
        .position(|&m| m < 0.0)
        .or_else(|| margins.iter().position(|&m| m == min_margin_rad))
        .unwrap_or(0);
    let speed_at_stop = first_stop.map(|k| run.speed_mps[k]);
    let standstill = first_stop
        .and_then(|k| (k..run.speed_mps.len()).find(|&i| run.speed_mps[i] < STANDSTILL_MPS));
    Outcome {
        scenario: scenario.name.clone(),
        seed: entry.seed,
        detector: detector.to_owned(),
        normal: scenario.is_normal_driving(),
        tipped: truth.iter().any(|g| g.tilt_rad() >= TIPPED_TILT_RAD),
        min_margin_rad,
        danger_at_s: time_s(danger.min(stamps.len().saturating_sub(1))),
        speed_at_stop_mps: speed_at_stop,
        required_lead_s: speed_at_stop.map(|v| stopping.required_lead_s(v, 0.0)),
        duration_s: stamps.len() as f32 * dt_s,
        stops,
        slow_downs,
        first_stop_s: first_stop.map(time_s),
        stopping_time_s: first_stop
            .zip(standstill)
            .map(|(k, s)| time_s(s) - time_s(k)),
        stopping_distance_m: first_stop
            .zip(standstill)
            .map(|(k, s)| run.distance_m[s] - run.distance_m[k]),
        lost_time_s: run.applied.iter().map(|a| (1.0 - a) * dt_s).sum(),
        stop_ineffective_s: causes
            .iter()
            .position(|c| c.contains(Cause::STOP_INEFFECTIVE))
            .map(time_s),
    }
}

/// Summarises `outcomes` per detector in [`CLOSED_LOOP_DETECTORS`] order (detectors without
/// outcomes are left out). A risk run is preventable when the oracle's run of the same
/// scenario and seed did not tip.
pub fn summarise(outcomes: &[Outcome]) -> Vec<ClosedLoopSummary> {
    let preventable = |o: &Outcome| {
        outcomes.iter().any(|p| {
            p.detector == ORACLE && p.scenario == o.scenario && p.seed == o.seed && !p.tipped
        })
    };
    CLOSED_LOOP_DETECTORS
        .iter()
        .filter_map(|&name| {
            let mine: Vec<&Outcome> = outcomes.iter().filter(|o| o.detector == name).collect();
            if mine.is_empty() {
                return None;
            }
            let normal: Vec<&&Outcome> = mine.iter().filter(|o| o.normal).collect();
            let hours: f64 = normal.iter().map(|o| f64::from(o.duration_s)).sum::<f64>() / 3600.0;
            let per_hour = |n: u32| {
                if hours > 0.0 {
                    f64::from(n) / hours
                } else {
                    0.0
                }
            };
            let risk: Vec<&&Outcome> = mine.iter().filter(|o| !o.normal).collect();
            Some(ClosedLoopSummary {
                detector: name.to_owned(),
                runs: mine.len(),
                risk_runs: risk.len(),
                tipped: mine.iter().filter(|o| o.tipped).count(),
                preventable: risk.iter().filter(|o| preventable(o)).count(),
                prevented: risk.iter().filter(|o| preventable(o) && !o.tipped).count(),
                false_stops_per_hour: per_hour(normal.iter().map(|o| o.stops).sum()),
                false_slow_downs_per_hour: per_hour(normal.iter().map(|o| o.slow_downs).sum()),
                lost_time_fraction: if hours > 0.0 {
                    normal.iter().map(|o| f64::from(o.lost_time_s)).sum::<f64>() / (hours * 3600.0)
                } else {
                    0.0
                },
                normal_hours: hours,
            })
        })
        .collect()
}

/// Runs every entry under every detector of `detectors`, on `threads` threads, and
/// summarises.
///
/// # Errors
/// The first [`ClosedLoopError`].
pub fn evaluate_closed_loop(
    model: &ModelFile,
    config: &PolicyConfig,
    entries: &[DatasetEntry],
    detectors: &[&str],
    stopping: &StoppingModel,
    threads: usize,
) -> Result<ClosedLoopEvaluation, ClosedLoopError> {
    let jobs: Vec<(usize, &str)> = (0..entries.len())
        .flat_map(|e| detectors.iter().map(move |&d| (e, d)))
        .collect();
    let outcomes = parallel_map(&jobs, threads, |&(e, d)| {
        run_closed_loop(model, config, &entries[e], d, stopping)
    })
    .into_iter()
    .collect::<Result<Vec<_>, _>>()?;
    // The stop window of every risk run (one open-loop run each; a scan only where it tips).
    let risk: Vec<&DatasetEntry> = entries
        .iter()
        .filter(|e| !e.scenario.is_normal_driving())
        .collect();
    let stop_windows = parallel_map(&risk, threads, |e| {
        stop_window(e, stopping).map_err(|source| ClosedLoopError::Simulate {
            scenario: e.scenario.name.clone(),
            seed: e.seed,
            source,
        })
    })
    .into_iter()
    .collect::<Result<Vec<_>, _>>()?;
    Ok(ClosedLoopEvaluation {
        summaries: summarise(&outcomes),
        against_no_supervisor: against_no_supervisor(&outcomes, &stop_windows),
        stoppable_by_family: kept_of_stoppable(&outcomes, &stop_windows),
        stop_windows,
        leads: episode_leads(&outcomes),
        outcomes,
    })
}

/// `f` of every item on `threads` threads, each taking the next item as it is free (the runs
/// differ in cost by a hundredfold: a stop window scans), in the items' order.
pub fn parallel_map<T: Sync, R: Send>(
    items: &[T],
    threads: usize,
    f: impl Fn(&T) -> R + Sync,
) -> Vec<R> {
    let next = std::sync::atomic::AtomicUsize::new(0);
    let done = std::sync::Mutex::new(Vec::with_capacity(items.len()));
    std::thread::scope(|scope| {
        for _ in 0..threads.clamp(1, items.len().max(1)) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                    let Some(item) = items.get(k) else { break };
                    let r = f(item);
                    done.lock().expect("no run panics holding it").push((k, r));
                }
            });
        }
    });
    // A panicking run is a bug: the scope has propagated it.
    let mut done = done.into_inner().expect("no run panicked holding it");
    done.sort_by_key(|(k, _)| *k);
    done.into_iter().map(|(_, r)| r).collect()
}
