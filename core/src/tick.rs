//! The pure supervisor tick: sample guard -> residual scorer -> tilt guard and dynamic
//! stability guard -> policy, then (after the command is out) the forecaster, with time
//! passed in. The live process, offline evaluation and replay all run it.
//!
//! # Time
//! The tick runs on the host's monotonic clock (CLOCK_MONOTONIC in the supervisor), never on a
//! sample's stamp: every sample comes with the time the host received it (`received_ns`), an
//! input of the tick like the sample itself, so a recorded run replays bit for bit. Holds,
//! the stale deadline and resets are judged on that clock. The stamp is sensor data: the
//! sample guard checks it against the previous stamp and the host time elapsed since
//! (`TIME_ORDER` behind, `STAMP_AHEAD` further ahead than the host time elapsed plus the stale
//! deadline), and the tilt filter integrates over it. Offline, a trial recorded on one host
//! clock is its own receive time ([`run_offline`]).

use thiserror::Error;
use tipguard_lstm_kernel::{
    BuildForecasterError, EncoderSchedule, FixedForecaster, ForecastError, Forecaster, KernelPath,
    ModelFile,
};
use tipguard_policies::{
    ConfigError, Decision, ForecastShape, MotionGuard, MotionReading, Policy, PolicyConfig,
    PolicyInput, Residual, ResidualScorer, SampleGuard, SampleVerdict, ScorerBuildError,
    StabilityGuard, StabilityReading, TiltGuard, TiltReading,
};
use tipguard_wire::{AXES, Cause, ImuSample, Level};

use crate::reset::{ResetRefusal, admit_kind};
use tipguard_wire::ResetKind;

/// The stages of a tick. The index is each stage's slot in the status's stage timings, not
/// when it runs: a tick runs receive, guard, policy, publish, then the forecast (decide
/// first); `STAGE_ORDER` gives the running order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(usize)]
pub enum Stage {
    /// Taking the sample from shared memory (the process's part).
    Receive = 0,
    /// The sample guard.
    Guard = 1,
    /// After the command is published: push the sample, forecast the next horizon
    /// ([`Tick::forecast_ahead`]).
    Forecast = 2,
    /// Normalise, score the completed residual, tilt and stability guards, policy step.
    Policy = 3,
    /// Publishing the command (the process's part).
    Publish = 4,
}

/// Told the end of each stage; the live process reads its monotonic clock there, offline runs
/// pass [`NoClock`]. It observes only: nothing it does can change a decision.
pub trait StageClock {
    /// `stage` has just ended.
    ///
    /// # Real-time
    /// Implementations must not allocate, lock or block.
    fn mark(&mut self, stage: Stage);
}

/// A [`StageClock`] that ignores every mark.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoClock;

impl StageClock for NoClock {
    #[inline]
    fn mark(&mut self, _stage: Stage) {}
}

/// Building a [`Tick`] failed: the model and the policy do not make a working supervisor.
#[derive(Debug, Error)]
pub enum TickBuildError {
    /// The model's feature count is not the IMU's six axes.
    #[error("the model has {found} features per sample, the IMU gives {expected}")]
    FeatureMismatch {
        /// `AXES`.
        expected: usize,
        /// The model's.
        found: usize,
    },
    /// The forecaster rejected the model.
    #[error("cannot build the forecaster: {0}")]
    Forecaster(#[from] BuildForecasterError),
    /// The policy configuration is invalid for this model.
    #[error("invalid policy configuration: {0}")]
    Policy(#[from] ConfigError),
    /// The residual scorer rejected the thresholds or the horizon.
    #[error("cannot build the residual scorer: {0}")]
    Scorer(#[from] ScorerBuildError),
}

/// The policy a model runs under: `config` with the model's calibrated per-axis thresholds in
/// place of the policy's, when the model carries them ([`Tick::new`] applies it, so the live
/// supervisor, evaluation and replay agree). A threshold is in its model's normalised units:
/// the policy's defaults, the paper's table, belong to the paper's model.
pub fn policy_for_model(config: &PolicyConfig, model: &ModelFile) -> PolicyConfig {
    let mut config = config.clone();
    if let Some(t) = &model.thresholds
        && t.mse.len() == AXES
        && t.mae.len() == AXES
    {
        config.detector.mse_threshold.copy_from_slice(&t.mse);
        config.detector.mae_threshold.copy_from_slice(&t.mae);
    }
    config
}

/// Everything one sample tick decided and measured.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TickOutput {
    /// Tick time handed to the policy (ns, the host's monotonic clock: the sample's receive
    /// time, never going back).
    pub now_ns: u64,
    /// The policy's decision.
    pub decision: Decision,
    /// The sample guard's verdict.
    pub verdict: SampleVerdict,
    /// The residual completed on this tick, if any.
    pub residual: Option<Residual<AXES>>,
    /// The tilt guard's reading, if the sample was accepted.
    pub tilt: Option<TiltReading>,
    /// The dynamic stability guard's reading, if the guard is enabled and the sample was
    /// accepted.
    pub stability: Option<StabilityReading>,
    /// The motion guard's reading (stop effectiveness), if the check is enabled and the
    /// sample was accepted.
    pub motion: Option<MotionReading>,
}

impl TickOutput {
    /// The output of a sample fed to no guard or forecaster (a stale drop, a foreign sample).
    fn unjudged(now_ns: u64, decision: Decision, verdict: SampleVerdict) -> TickOutput {
        TickOutput {
            now_ns,
            decision,
            verdict,
            residual: None,
            tilt: None,
            stability: None,
            motion: None,
        }
    }
}

/// What a tick without a sample gives ([`Tick::on_silence`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Silence {
    /// No sample was ever ticked: the caller commands a (non-latched) stop.
    AwaitingInput,
    /// Up to the stale deadline: the last decision stands (the policy is not stepped, so a
    /// live run and an offline run of the same samples step the policy identically).
    Repeat(Decision),
    /// Past the stale deadline: the policy's deadline check ran.
    Deadline(Decision),
}

/// The whole per-sample pipeline, built once from a model and a policy configuration.
///
/// Time: every call passes the host's monotonic time (ns): a sample's receive time, the time
/// of a wake-up without one, the time a reset is handled. The tick never lets it go back (a
/// smaller time is taken as the last one). A sample's own stamp is checked by the sample guard
/// and never becomes the clock, so no stamp (u64::MAX, an underflowed 0 - 1) can stop time.
/// An offline run fed the same samples and receive times gives the same decisions bit for bit.
///
/// Stops: the tick numbers the EmergencyStops it latches ([`Tick::stop_id`]), and
/// [`Tick::reset`] releases only the stop a reset names.
#[derive(Debug, Clone)]
pub struct Tick {
    guard: SampleGuard,
    forecaster: FixedForecaster<AXES>,
    scorer: ResidualScorer<AXES>,
    tilt: TiltGuard,
    /// Built only when the policy enables it: a disabled guard's readings reach no one, so
    /// the tick does not compute them.
    stability: Option<StabilityGuard>,
    /// The stop check's motion guard, built only when the policy enables the check.
    motion: Option<MotionGuard>,
    policy: Policy,
    stale_after_ns: u64,
    mse_threshold: [f32; AXES],
    mae_threshold: [f32; AXES],
    normalised: [f32; AXES],
    /// The accepted sample decided on last, whose forecast [`Tick::forecast_ahead`] has not
    /// made yet.
    to_forecast: Option<ImuSample>,
    /// `detector.forecast_every`: the LSTM runs on every k-th sample pushed.
    forecast_every: u64,
    /// Samples pushed into the forecaster since its window was last reset.
    pushed: u64,
    /// The scorer refused a forecast: the next judged sample resets the window.
    window_broken: bool,
    last_now_ns: Option<u64>,
    last_decision: Option<Decision>,
    stops: u64,
    /// At EmergencyStop now (restored from the latch store, or the last decision's level).
    in_stop: bool,
    policy_hash: u64,
    /// The model's seal the supervisor checked (`content_sha256`), set at init.
    model_sha256: Option<String>,
}

impl Tick {
    /// Builds every stage; all allocation happens here.
    ///
    /// # Errors
    /// [`TickBuildError`] when the model is invalid, is not a six-axis IMU model, or the policy
    /// configuration is invalid.
    pub fn new(model: &ModelFile, config: &PolicyConfig) -> Result<Tick, TickBuildError> {
        let config = &policy_for_model(config, model);
        // Before the forecaster checks the model's shape: a model of another width is named
        // as such, not as weights of the wrong size.
        let found = model.architecture.features;
        if found != AXES {
            return Err(TickBuildError::FeatureMismatch {
                expected: AXES,
                found,
            });
        }
        // Every window in flight runs the whole encoder at each push; with a forecast only
        // every k-th push, the steps run at the forecast instead.
        let schedule = if config.detector.forecast_every > 1 {
            EncoderSchedule::AtForecast
        } else {
            EncoderSchedule::for_hidden(model.architecture.hidden)
        };
        let forecaster = Forecaster::with_schedule(model, KernelPath::detect(), schedule)?;
        let forecaster =
            FixedForecaster::new(forecaster).map_err(|e| TickBuildError::FeatureMismatch {
                expected: AXES,
                found: e.expected,
            })?;
        let shape = ForecastShape {
            input_len: forecaster.forecaster().input_len(),
            output_len: forecaster.forecaster().output_len(),
        };
        let mut tick = Tick {
            guard: SampleGuard::new(&config.sample_guard),
            scorer: ResidualScorer::from_config(&config.detector, shape.output_len)?,
            tilt: TiltGuard::new(&config.tilt),
            stability: config
                .stability
                .enabled
                .then(|| StabilityGuard::new(&config.stability, &config.tilt)),
            motion: config
                .stop_check
                .enabled
                .then(|| MotionGuard::new(&config.stop_check)),
            policy: Policy::new(config, shape)?,
            forecaster,
            stale_after_ns: (config.sample_guard.stale_after_ms * 1.0e6).round() as u64,
            mse_threshold: config.detector.mse_threshold.map(|x| x as f32),
            mae_threshold: config.detector.mae_threshold.map(|x| x as f32),
            normalised: [0.0; AXES],
            to_forecast: None,
            forecast_every: u64::from(config.detector.forecast_every.max(1)),
            pushed: 0,
            window_broken: false,
            last_now_ns: None,
            last_decision: None,
            stops: 0,
            in_stop: false,
            policy_hash: config.effective_hash(),
            model_sha256: None,
        };
        if let Some(rate_hz) = model.imu_rate_hz {
            tick.set_imu_rate_hz(rate_hz)?;
        }
        Ok(tick)
    }

    /// Prepares the calling thread: faer allocates a per-thread scratch on its first product.
    /// Call it on the thread that will tick, before the first tick.
    ///
    /// # Errors
    /// The forecaster's, which a model that built never gives (construction ran one
    /// warm-up already): a caller refuses to start on it.
    pub fn warm_up(&mut self) -> Result<(), ForecastError> {
        self.forecaster.warm_up()
    }

    /// The forecaster's window and horizon.
    pub fn shape(&self) -> ForecastShape {
        self.policy.shape()
    }

    /// The hash of the effective policy (the model's thresholds in place), as
    /// [`PolicyConfig::effective_hash`]: what `SupervisorStatus::policy_hash` reports.
    pub fn policy_hash(&self) -> u64 {
        self.policy_hash
    }

    /// Records the model's seal the supervisor checked (init): its content SHA-256, 64 hex
    /// digits.
    pub fn set_model_sha256(&mut self, sha256: String) {
        self.model_sha256 = Some(sha256);
    }

    /// The model's checked seal, when the supervisor checked one.
    pub fn model_sha256(&self) -> Option<&str> {
        self.model_sha256.as_deref()
    }

    /// The first 16 hex digits of the checked seal as a number (the status's `model_hash`);
    /// 0 when unchecked.
    pub fn model_hash(&self) -> u64 {
        self.model_sha256
            .as_deref()
            .and_then(|h| h.get(..16))
            .and_then(|h| u64::from_str_radix(h, 16).ok())
            .unwrap_or(0)
    }

    /// Checks the IMU's rate against `rate_hz` (init; the model's rate, when it has one, is
    /// checked from construction): the supervisor's `--imu-rate-hz`, which it has already
    /// compared with the model's.
    ///
    /// # Errors
    /// [`TickBuildError::Policy`] when `sample_guard.max_interval_ms` does not follow from
    /// the rate ([`SampleGuard::check_interval_for_rate`]) or the rate is not positive and
    /// finite.
    pub fn expect_imu_rate_hz(&mut self, rate_hz: f64) -> Result<(), TickBuildError> {
        self.guard.check_interval_for_rate(rate_hz)?;
        self.set_imu_rate_hz(rate_hz)
    }

    /// The one place the IMU's rate reaches the tick: the sample guard's rate check and the
    /// policy's clean window after a gap.
    fn set_imu_rate_hz(&mut self, rate_hz: f64) -> Result<(), TickBuildError> {
        self.guard.expect_rate_hz(rate_hz)?;
        self.policy
            .set_imu_period_ns((1.0e9 / rate_hz).round() as u64);
        Ok(())
    }

    /// The stale deadline (ns).
    pub fn stale_after_ns(&self) -> u64 {
        self.stale_after_ns
    }

    /// The per-axis MSE and MAE thresholds in use (normalised units).
    pub fn thresholds(&self) -> ([f32; AXES], [f32; AXES]) {
        (self.mse_threshold, self.mae_threshold)
    }

    /// Samples never judged since start: dropped as older than the stale deadline, plus the
    /// sequence numbers missing at forward gaps (lost to a queue overflow or never sent).
    pub fn samples_unjudged(&self) -> u64 {
        self.guard
            .stale_dropped()
            .saturating_add(self.guard.missing())
    }

    /// Samples dropped since start as older than the stale deadline.
    pub fn samples_stale(&self) -> u64 {
        self.guard.stale_dropped()
    }

    /// The kernel path the forecaster chose (for the start-up log).
    pub fn kernel_path(&self) -> &'static str {
        self.forecaster.forecaster().path().name()
    }

    /// The encoder schedule the forecaster runs: the model's size's, but the steps at the
    /// forecast with `detector.forecast_every` above 1.
    pub fn encoder_schedule(&self) -> EncoderSchedule {
        self.forecaster.forecaster().schedule()
    }

    /// The last decision, `None` before the first sample.
    pub fn last_decision(&self) -> Option<Decision> {
        self.last_decision
    }

    /// The tick time of the last sample (ns, host clock: its receive time), `None` before the
    /// first.
    pub fn last_tick_ns(&self) -> Option<u64> {
        self.last_now_ns
    }

    /// EmergencyStops entered so far (latched or protective), counted on from
    /// [`Tick::restore`]'s number: the id of the current stop while the level is
    /// EmergencyStop, of the last one otherwise; 0 before the first. A reset must name it.
    pub fn stop_id(&self) -> u64 {
        self.stops
    }

    /// Whether an EmergencyStop is latched now (a protective stop is not).
    pub fn is_latched(&self) -> bool {
        self.policy.is_latched()
    }

    /// Starts from the durable latch store's record (init, before the first tick): stop
    /// numbers go on from `stop_id`, and when `latched` the tick starts latched at that stop,
    /// for `cause`, which only an operator's reset of `stop_id` releases.
    pub fn restore(&mut self, stop_id: u64, latched: bool, cause: Cause) {
        self.stops = stop_id;
        if latched {
            self.policy.restore_latch(cause);
            self.in_stop = true;
        }
    }

    /// Starts from the store's record of a run that did not end cleanly (a crash, kill,
    /// watchdog or power cut), or of an interlock the operator had not lifted: the restart
    /// interlock, a state of its own beside the latch. The tick commands EmergencyStop
    /// `RESTART` until the operator's start ([`Tick::start`]); a stored latched stop is
    /// restored as [`Tick::restore`] does and still needs its reset after the start. Without
    /// one the interlock is a new stop after `stop_id` (a stop the lost run may have
    /// commanded but not stored).
    pub fn restore_interlocked(&mut self, stop_id: u64, latched: bool, cause: Cause) {
        self.restore(stop_id, latched, cause);
        if !latched {
            self.stops = stop_id + 1;
            self.in_stop = true;
        }
        self.policy.set_interlock(true);
    }

    /// Whether the restart interlock holds (the status's `interlock`).
    pub fn is_interlocked(&self) -> bool {
        self.policy.is_interlocked()
    }

    /// Tells the policy whether the durable latch store is failing (EmergencyStop
    /// `LATCH_STORE` while it is).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn set_store_fault(&mut self, failed: bool) {
        self.policy.set_store_fault(failed);
    }

    /// Counts a stop when a decision enters EmergencyStop.
    #[inline]
    fn record(&mut self, decision: Decision) {
        let stopped = decision.level == Level::EmergencyStop;
        if stopped && !self.in_stop {
            self.stops += 1;
        }
        self.in_stop = stopped;
        self.last_decision = Some(decision);
    }

    /// An operator's reset of stop `stop_id` at `now_ns` (host clock): the policy's reset. On
    /// success the returned decision (SlowDown) is the last decision, so heartbeats repeat it.
    ///
    /// # Errors
    /// [`ResetRefusal::Interlocked`] while the restart interlock holds (a start comes
    /// first); [`ResetRefusal::AwaitingInput`] before the first sample;
    /// [`ResetRefusal::StaleStop`] when `stop_id` is not [`Tick::stop_id`] (a request for an
    /// earlier stop never clears a later one); [`ResetRefusal::NotLatched`] below
    /// EmergencyStop; [`ResetRefusal::CausePersists`] while any source still requests
    /// EmergencyStop (stale input included: past the stale deadline the reset is refused).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn reset(&mut self, stop_id: u64, now_ns: u64) -> Result<Decision, ResetRefusal> {
        admit_kind(ResetKind::Reset, self.is_interlocked())?;
        let last_now = self.check_request(stop_id)?;
        let decision = self.policy.reset(now_ns.max(last_now))?;
        self.in_stop = false;
        self.last_decision = Some(decision);
        Ok(decision)
    }

    /// The operator's start of stop `stop_id` (the interlock's, the status's `stop_id`), the
    /// deliberate act that lifts the restart interlock. It releases nothing else: the
    /// interlock's stop is protective, so it clears by itself on the next tick when no other
    /// source requests a stop, while a latched stop restored from the store stays latched
    /// until its own reset. Returns the decision standing now (the next tick makes the new
    /// one).
    ///
    /// # Errors
    /// [`ResetRefusal::NotInterlocked`] when no interlock holds (a start is not a reset);
    /// [`ResetRefusal::AwaitingInput`] before the first sample (the operator starts a rover
    /// whose IMU is seen); [`ResetRefusal::StaleStop`] for another stop than the current one.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn start(&mut self, stop_id: u64) -> Result<Decision, ResetRefusal> {
        admit_kind(ResetKind::Start, self.is_interlocked())?;
        self.check_request(stop_id)?;
        self.policy.set_interlock(false);
        self.last_decision.ok_or(ResetRefusal::AwaitingInput)
    }

    /// An operator's request of `kind` for stop `stop_id`: [`Tick::reset`] or
    /// [`Tick::start`].
    ///
    /// # Errors
    /// Those of the one called.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn request(
        &mut self,
        kind: ResetKind,
        stop_id: u64,
        now_ns: u64,
    ) -> Result<Decision, ResetRefusal> {
        match kind {
            ResetKind::Reset => self.reset(stop_id, now_ns),
            ResetKind::Start => self.start(stop_id),
        }
    }

    /// The checks a reset and a start share: samples flow, and the request names the
    /// current stop. Returns the host time of the last tick.
    fn check_request(&self, stop_id: u64) -> Result<u64, ResetRefusal> {
        let Some(last_now) = self.last_now_ns else {
            return Err(ResetRefusal::AwaitingInput);
        };
        if stop_id != self.stops {
            return Err(ResetRefusal::StaleStop {
                asked: stop_id,
                current: self.stops,
            });
        }
        Ok(last_now)
    }

    /// One tick with a sample received at `received_ns` (host clock): the decision on it.
    /// `overruns` is the count of consecutive ticks over budget before this one (0 offline
    /// unless replaying a recorded run).
    ///
    /// A sample older than the stale deadline when received (a backlog drained after a stall;
    /// [`SampleVerdict::stale`](tipguard_policies::SampleVerdict::stale)) is not judged: the
    /// output repeats the standing decision, nothing is stepped, and the caller publishes
    /// nothing for it. The next judged sample carries the gap.
    ///
    /// Decide first, forecast after: the residuals judged at sample `t` complete forecasts
    /// issued at earlier samples, so the decision on `t` needs no forecast from the window
    /// ending at `t`. The tick judges the sample (guard, completed residual, tilt, stability,
    /// policy) and returns; the caller publishes the command and then calls
    /// [`Tick::forecast_ahead`], which pushes the sample into the forecaster and forecasts the
    /// next horizon. A caller that skips it loses nothing: the next sample's tick makes the
    /// missing forecast first, so the decisions are the same either way.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: the policies' constant-time updates (and a forecast
    /// of the LSTM kernel if the last one was not made).
    pub fn on_sample(
        &mut self,
        sample: &ImuSample,
        received_ns: u64,
        overruns: u32,
        clock: &mut impl StageClock,
    ) -> TickOutput {
        let now_ns = self.tick_time(received_ns);
        let mut verdict = self.guard.check(sample, now_ns);
        if verdict.stale
            && let Some(decision) = self.last_decision
        {
            // A backlog older than the stale deadline: the past, not the present. Nothing is
            // stepped and the tick time stays at the last judged sample (so silence and the
            // deadline run from it); the gap resets the window, so the pending forecast is moot.
            self.to_forecast = None;
            clock.mark(Stage::Guard);
            return TickOutput::unjudged(now_ns, decision, verdict);
        }
        self.last_now_ns = Some(now_ns);
        self.forecast_pending();
        // A forecast the scorer refused breaks the detector's window: rebuild it, and the
        // policy counts the detector blind (`WINDOW_REFILLING`, a stop if it lasts).
        verdict.reset_window |= std::mem::take(&mut self.window_broken);
        clock.mark(Stage::Guard);

        if verdict.reset_window {
            self.forecaster.reset();
            self.scorer.reset();
            self.pushed = 0;
        }
        let mut residual = None;
        let (mut tilt, mut stability, mut motion) = (None, None, None);
        if verdict.accepted {
            self.forecaster
                .normalise(&sample.values, &mut self.normalised);
            residual = self.scorer.score(sample.seq, &self.normalised);
            let (stamp, accel, gyro) = (sample.stamp_ns, sample.accel_mps2(), sample.gyro_radps());
            tilt = Some(self.tilt.update(stamp, accel, gyro));
            stability = self
                .stability
                .as_mut()
                .map(|guard| guard.update(stamp, accel, gyro));
            motion = self
                .motion
                .as_mut()
                .map(|guard| guard.update(stamp, accel, gyro));
            self.to_forecast = Some(*sample);
        }
        let decision = self.policy.step(&PolicyInput {
            now_ns,
            seq: sample.seq,
            verdict,
            residual,
            tilt,
            stability,
            motion,
            overruns,
        });
        clock.mark(Stage::Policy);
        self.record(decision);
        TickOutput {
            now_ns,
            decision,
            verdict,
            residual,
            tilt,
            stability,
            motion,
        }
    }

    /// After the decision on the last sample is published: push that sample into the
    /// forecaster and forecast the next horizon from the window ending at it (nothing when the
    /// sample was rejected, or the forecast was made already). Marks [`Stage::Forecast`].
    ///
    /// # Real-time
    /// Does not allocate, lock or block: one forecast of the LSTM kernel.
    pub fn forecast_ahead(&mut self, clock: &mut impl StageClock) {
        self.forecast_pending();
        clock.mark(Stage::Forecast);
    }

    /// The forecast of the accepted sample decided on last, if not made yet: the sample is
    /// pushed, and the LSTM runs when the window is full and, with `detector.forecast_every`
    /// k, on every k-th push from the first full window on.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: one forecast of the LSTM kernel (or none).
    fn forecast_pending(&mut self) {
        let Some(sample) = self.to_forecast.take() else {
            return;
        };
        self.forecaster.push(&sample.values);
        self.pushed += 1;
        let full_at = self.forecaster.forecaster().input_len() as u64;
        if self.pushed < full_at || !(self.pushed - full_at).is_multiple_of(self.forecast_every) {
            return;
        }
        if let Ok(forecast) = self.forecaster.forecast() {
            // The scorer's horizon is the forecaster's (checked at construction) and the
            // sample is the one it scored last, so the scorer takes it; were it refused, the
            // residuals of the next horizon would be lost unseen, so the window is rebuilt.
            self.window_broken |= self.scorer.issue(sample.seq, forecast).is_err();
        }
    }

    /// One tick with a sample from a publisher other than the pinned IMU driver, received at
    /// `received_ns` (host clock): the sample is fed to nothing (not even the sample guard, so
    /// the driver's sequence and stamps stay the reference) and the policy steps with a
    /// `FOREIGN_SOURCE` fault at EmergencyStop, which latches. While such samples keep coming
    /// a reset is refused (the cause persists).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn on_foreign_sample(
        &mut self,
        sample: &ImuSample,
        received_ns: u64,
        overruns: u32,
    ) -> TickOutput {
        let now_ns = self.advance(received_ns);
        let verdict = SampleVerdict {
            accepted: false,
            faults: Cause::FOREIGN_SOURCE,
            level: Level::EmergencyStop,
            ..SampleVerdict::default()
        };
        let decision = self.policy.step(&PolicyInput {
            now_ns,
            seq: sample.seq,
            verdict,
            residual: None,
            tilt: None,
            stability: None,
            motion: None,
            overruns,
        });
        self.record(decision);
        TickOutput::unjudged(now_ns, decision, verdict)
    }

    /// The tick time for an input received at `received_ns`: never before the last one.
    #[inline]
    fn tick_time(&self, received_ns: u64) -> u64 {
        self.last_now_ns
            .map_or(received_ns, |last| received_ns.max(last))
    }

    /// [`Tick::tick_time`], taken as the last tick time.
    #[inline]
    fn advance(&mut self, received_ns: u64) -> u64 {
        let now_ns = self.tick_time(received_ns);
        self.last_now_ns = Some(now_ns);
        now_ns
    }

    /// A tick without a sample at `now_ns` (host clock). Up to the stale deadline after the
    /// last accepted sample (before any, after the first sample) the last decision is
    /// repeated; past it the policy's deadline check runs.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn on_silence(&mut self, now_ns: u64) -> Silence {
        let (Some(last_now), Some(last)) = (self.last_now_ns, self.last_decision) else {
            return Silence::AwaitingInput;
        };
        let now_ns = now_ns.max(last_now);
        // The deadline runs from the last accepted sample (never after the last sample), so
        // after a rejected one its decision repeats only while an accepted one is within it.
        if !self.policy.is_stale(now_ns) {
            return Silence::Repeat(last);
        }
        let decision = self.policy.check_deadline(now_ns);
        self.record(decision);
        Silence::Deadline(decision)
    }
}

/// Runs `samples` through a fresh tick offline (no overruns, no silences), each received at
/// its own stamp, and returns every decision: what the live supervisor commands for the same
/// samples recorded on the host's clock when none is late.
pub fn run_offline(tick: &mut Tick, samples: &[ImuSample]) -> Vec<Decision> {
    samples
        .iter()
        .map(|sample| {
            tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock)
                .decision
        })
        .collect()
}

/// Runs `samples` through a fresh tick offline with the receive times the live supervisor
/// recorded for them (`received_ns[i]` for `samples[i]`; the two have one length): the same
/// decisions bit for bit as the live run when none of its ticks overran.
///
/// # Panics
/// If the two slices differ in length (a caller's bug, not input).
pub fn run_recorded(tick: &mut Tick, samples: &[ImuSample], received_ns: &[u64]) -> Vec<Decision> {
    assert_eq!(
        samples.len(),
        received_ns.len(),
        "one receive time per sample"
    );
    samples
        .iter()
        .zip(received_ns)
        .map(|(sample, &at)| tick.on_sample(sample, at, 0, &mut NoClock).decision)
        .collect()
}

/// An operator reset in an offline run ([`run_offline_with_resets`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OfflineReset {
    /// When, on the host clock (ns; a trial's stamps offline): after every sample received at
    /// or before it was ticked, before the next one.
    pub at_ns: u64,
    /// The stop acknowledged; `None` names the current one, as `tipguard reset` does.
    pub stop_id: Option<u64>,
}

/// What [`run_offline_with_resets`] decided.
#[derive(Debug, Clone, PartialEq)]
pub struct OfflineRun {
    /// One decision per sample.
    pub decisions: Vec<Decision>,
    /// One outcome per reset, in the order given: the decision right after it, or why it was
    /// refused.
    pub resets: Vec<Result<Decision, ResetRefusal>>,
}

/// [`run_offline`] with operator resets at given times: each is applied through
/// [`Tick::reset`] between the samples around its time (a reset before the first sample is
/// refused as [`ResetRefusal::AwaitingInput`]). What the live supervisor decides for the same
/// samples and a reset handled at that moment.
pub fn run_offline_with_resets(
    tick: &mut Tick,
    samples: &[ImuSample],
    resets: &[OfflineReset],
) -> OfflineRun {
    let mut order: Vec<usize> = (0..resets.len()).collect();
    order.sort_by_key(|&i| resets[i].at_ns);
    let mut outcomes = vec![Err(ResetRefusal::AwaitingInput); resets.len()];
    let mut pending = order.into_iter().peekable();
    let mut apply = |tick: &mut Tick, until_ns: Option<u64>| {
        while let Some(&i) = pending.peek() {
            let reset = resets[i];
            if until_ns.is_some_and(|until| reset.at_ns >= until) {
                break;
            }
            pending.next();
            outcomes[i] = tick.reset(reset.stop_id.unwrap_or(tick.stop_id()), reset.at_ns);
        }
    };
    let mut decisions = Vec::with_capacity(samples.len());
    for sample in samples {
        apply(tick, Some(sample.stamp_ns));
        decisions.push(
            tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock)
                .decision,
        );
    }
    apply(tick, None);
    OfflineRun {
        decisions,
        resets: outcomes,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tipguard_wire::Cause;

    fn at_rest(seq: u64) -> ImuSample {
        ImuSample {
            seq,
            stamp_ns: 1_000_000_000 + seq * 10_000_000,
            values: [0.0, 0.0, 9.81, 0.0, 0.0, 0.0],
        }
    }

    /// A forecast the scorer refuses (impossible by construction today) must not leave the
    /// detector silently without its next horizon: the window is rebuilt and the policy is
    /// told the detector is blind.
    #[test]
    fn a_forecast_the_scorer_refused_rebuilds_the_window_and_says_so() {
        let model = tipguard_lstm_kernel::testing::golden_model();
        let mut tick = Tick::new(&model, &PolicyConfig::default()).unwrap();
        let mut seq = 0;
        let mut feed = |tick: &mut Tick| {
            let sample = at_rest(seq);
            seq += 1;
            let out = tick.on_sample(&sample, sample.stamp_ns, 0, &mut NoClock);
            tick.forecast_ahead(&mut NoClock);
            out
        };
        for _ in 0..59 {
            feed(&mut tick);
        }
        let out = feed(&mut tick);
        assert!(!out.decision.active.contains(Cause::WINDOW_REFILLING));
        tick.window_broken = true;
        let out = feed(&mut tick);
        assert!(out.decision.active.contains(Cause::WINDOW_REFILLING));
        assert!(out.decision.reset_window);
        assert!(!tick.window_broken);
    }
}
