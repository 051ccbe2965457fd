//! The top-level policy: every source's request fused into one escalated decision per tick.

use serde::{Deserialize, Serialize};

use crate::escalation::Request;
use crate::units::ms_to_ns;
use crate::{
    AXES, Cause, ConfigError, Detector, Escalation, FusionConfig, Level, MotionReading,
    OverrunConfig, PolicyConfig, ResetError, Residual, SampleVerdict, StabilityReading,
    TiltReading,
};

/// The forecaster's window and horizon, taken from the model file (the one source of truth for
/// them); the policy needs them to know when a refilled window is judged again.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ForecastShape {
    /// Samples in the forecaster's input window.
    pub input_len: usize,
    /// Samples each forecast predicts.
    pub output_len: usize,
}

impl ForecastShape {
    /// The paper's best model: input 25 samples (250 ms at 100 Hz), output 5 (50 ms).
    pub const PAPER: ForecastShape = ForecastShape {
        input_len: 25,
        output_len: 5,
    };

    /// Accepted samples from an empty window to the first judged forecast:
    /// `input_len` to fill it, then `output_len` for the first forecast's horizon.
    pub const fn samples_to_judge(&self) -> usize {
        self.input_len + self.output_len
    }
}

/// Everything the policy learns on a tick with a sample. The supervisor fills it from the other
/// stages of the tick, in this order:
///
/// 1. `verdict` = [`crate::SampleGuard::check`] of the raw sample;
/// 2. if `verdict.reset_window`: clear the forecaster window and [`crate::ResidualScorer::reset`];
/// 3. if `verdict.accepted`: normalise; `residual` = [`crate::ResidualScorer::score`] of the
///    normalised sample; `tilt` = [`crate::TiltGuard::update`] and `stability` =
///    [`crate::StabilityGuard::update`] of the raw sample;
/// 4. [`Policy::step`], and publish the decision;
/// 5. if `verdict.accepted`: push the sample to the forecaster, forecast, and
///    [`crate::ResidualScorer::issue`] the forecast (the decision on a sample needs no
///    forecast from the window ending at it; [`crate::ResidualScorer::push`] is 3 and 5 in
///    one call for a caller that forecasts first).
///
/// Offline evaluation and replay fill it the same way, with `now_ns` = the sample stamp. It is
/// serde-serialisable so a run can be recorded and replayed (a format without NaN, such as
/// JSON, cannot carry the NaN ratios of a diverged forecast: prefer a binary or TOML record).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PolicyInput {
    /// Tick time (ns, the supervisor's monotonic clock; the sample stamp offline).
    pub now_ns: u64,
    /// Sequence number of this tick's sample.
    pub seq: u64,
    /// The sample guard's verdict on it.
    pub verdict: SampleVerdict,
    /// The residual completed at this tick, if any.
    pub residual: Option<Residual<AXES>>,
    /// The tilt guard's reading, if the sample was accepted.
    pub tilt: Option<TiltReading>,
    /// The dynamic stability guard's reading, if the sample was accepted.
    pub stability: Option<StabilityReading>,
    /// The motion guard's reading (stop effectiveness), if the sample was accepted.
    pub motion: Option<MotionReading>,
    /// Consecutive tick overruns as counted by the supervisor's budget accounting (0 when the
    /// last tick met its budget).
    pub overruns: u32,
}

/// The policy's output, every tick: what to command and why.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Decision {
    /// The commanded level.
    pub level: Level,
    /// Speed scale for the motion controllers: 1.0 at Nominal and Warning,
    /// `escalation.slow_down_speed_scale` at SlowDown, 0.0 at EmergencyStop.
    pub speed_scale: f32,
    /// Why the current level holds: the causes that raised it (and joined it at that level).
    /// Empty at Nominal.
    pub cause: Cause,
    /// Sequence number of the sample at which the current level was raised (at Nominal, the
    /// last one seen).
    pub cause_seq: u64,
    /// Every flag raised on this tick, whatever level it maps to (for status and logs).
    pub active: Cause,
    /// The level requested on this tick before holds and the latch.
    pub requested: Level,
    /// The forecaster window was invalidated on this tick.
    pub reset_window: bool,
    /// Accepted samples until the detector judges again: 0 while it judges, at least 1 while
    /// its window refills (a lower bound when the forecaster does not forecast every tick).
    pub samples_until_judged: u32,
}

/// The whole decision: sample-guard verdicts, the detector's debounce, the tilt guard's request,
/// overruns and stale input, fused and escalated. Built once from a validated configuration
/// (all allocation happens in [`Policy::new`]); every tick after that is [`Policy::step`] or
/// [`Policy::check_deadline`], and the output is a function of the input sequence alone.
#[derive(Debug, Clone)]
pub struct Policy {
    shape: ForecastShape,
    stale_after_ns: u64,
    slow_down_speed_scale: f32,
    refill_level: Level,
    max_blind_ns: u64,
    overrun: OverrunConfig,
    fusion: FusionConfig,
    detector: Detector,
    escalation: Escalation,

    guard_level: Level,
    guard_faults: Cause,
    tilt_level: Level,
    stability_level: Level,
    overruns: u32,

    refilling: bool,
    /// When the detector went blind (the first tick of the current refill).
    blind_since_ns: Option<u64>,
    window_start_seq: Option<u64>,
    accepted_since_reset: usize,

    epoch_ns: Option<u64>,
    last_accepted_ns: Option<u64>,
    /// The IMU's nominal period (ns), when known.
    imu_period_ns: Option<u64>,
    /// Host time of the sample that ended the last gap.
    gap_end_ns: u64,
    /// The durable latch store failed (a write; set by the supervisor): EmergencyStop
    /// `LATCH_STORE` while set.
    store_fault: bool,
    /// The restart interlock holds (set by the supervisor after a run that did not end
    /// cleanly, lifted by the operator's start): EmergencyStop `RESTART` while set.
    interlock: bool,
    /// Accepted samples since the last gap in accepted samples longer than the stale deadline,
    /// while fewer than a clean window ([`ForecastShape::samples_to_judge`]); `None` when no
    /// gap is being recovered from.
    since_gap: Option<usize>,
    last_seq: u64,
    /// The stop check is on (`stop_check.enabled`).
    stop_check: bool,
    /// How long a published EmergencyStop holds before motion is judged.
    judge_motion_after_ns: u64,
    /// Since when the published level has been EmergencyStop.
    stopped_since_ns: Option<u64>,
    /// The motion guard's last reading showed motion.
    moving: bool,
    /// When that reading was taken (tick time): a stop is judged only on a reading taken
    /// once it is due, never on one from before it (a dropout while driving).
    motion_at_ns: Option<u64>,
}

impl Policy {
    /// A policy from a configuration and the forecaster's shape.
    ///
    /// # Errors
    /// [`ConfigError::OutOfRange`] for an invalid configuration or a zero `input_len` or
    /// `output_len`.
    pub fn new(config: &PolicyConfig, shape: ForecastShape) -> Result<Policy, ConfigError> {
        config.validate()?;
        for (key, value) in [
            ("shape.input_len", shape.input_len),
            ("shape.output_len", shape.output_len),
        ] {
            if value == 0 || value > 1_000_000 {
                return Err(ConfigError::OutOfRange {
                    key: key.to_owned(),
                    value: value as f64,
                    allowed: "1 to 1000000 samples".to_owned(),
                });
            }
        }
        Ok(Policy {
            shape,
            stale_after_ns: ms_to_ns(config.sample_guard.stale_after_ms),
            slow_down_speed_scale: config.escalation.slow_down_speed_scale as f32,
            refill_level: config.detector.refill_level,
            max_blind_ns: ms_to_ns(config.detector.max_blind_ms),
            overrun: config.overrun.clone(),
            fusion: config.fusion.clone(),
            detector: Detector::new(&config.detector),
            // The restart interlock never latches: its flag holds it, and the operator's
            // start lifts it; a stale stop latches only when the policy says so.
            escalation: Escalation::new(
                &config.escalation,
                if config.sample_guard.stale_latches {
                    Cause::RESTART
                } else {
                    Cause::STALE_INPUT | Cause::RESTART
                },
            ),
            guard_level: Level::Nominal,
            guard_faults: Cause::NONE,
            tilt_level: Level::Nominal,
            stability_level: Level::Nominal,
            overruns: 0,
            refilling: true,
            blind_since_ns: None,
            window_start_seq: None,
            accepted_since_reset: 0,
            epoch_ns: None,
            last_accepted_ns: None,
            imu_period_ns: None,
            gap_end_ns: 0,
            store_fault: false,
            interlock: false,
            since_gap: None,
            last_seq: 0,
            stop_check: config.stop_check.enabled,
            judge_motion_after_ns: config.stop_check.judge_after_ns(),
            stopped_since_ns: None,
            moving: false,
            motion_at_ns: None,
        })
    }

    /// The forecaster shape the policy was built for.
    pub fn shape(&self) -> ForecastShape {
        self.shape
    }

    /// The current level.
    pub fn level(&self) -> Level {
        self.escalation.level()
    }

    /// The detector's state (debounce counts, votes), for status.
    pub fn detector(&self) -> &Detector {
        &self.detector
    }

    /// Whether an EmergencyStop is latched (a protective stop is not).
    pub fn is_latched(&self) -> bool {
        self.escalation.is_latched()
    }

    /// Starts latched at EmergencyStop for `cause`: a stop the durable latch store held when
    /// the supervisor started (init, before the first tick). Only [`Policy::reset`] releases
    /// it, as any latched stop.
    pub fn restore_latch(&mut self, cause: Cause) {
        self.escalation.restore_latch(cause);
    }

    /// The IMU's nominal period (init, when the rate is known): the clean window after a gap
    /// then also lasts its length in host time.
    pub fn set_imu_period_ns(&mut self, period_ns: u64) {
        self.imu_period_ns = Some(period_ns);
    }

    /// Whether the durable latch store is failing (the supervisor's writer reports it): while
    /// set, EmergencyStop `LATCH_STORE`, and a reset is refused.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn set_store_fault(&mut self, failed: bool) {
        self.store_fault = failed;
    }

    /// Whether the restart interlock holds (the supervisor sets it at start after a run that
    /// did not end cleanly, the operator's start clears it): while set, EmergencyStop
    /// `RESTART`, a protective stop that is not latched (so lifting the interlock does not
    /// release a latched stop, and needs no reset of its own), and a reset is refused (the
    /// cause persists).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn set_interlock(&mut self, on: bool) {
        self.interlock = on;
    }

    /// Whether the restart interlock holds.
    pub fn is_interlocked(&self) -> bool {
        self.interlock
    }

    /// Whether the detector is blind while its window refills.
    pub fn is_refilling(&self) -> bool {
        self.refilling
    }

    /// One tick with a sample.
    ///
    /// A residual is only judged if its forecast was issued from a window that lies wholly
    /// after the last window reset (`issued_seq >= first sample + input_len - 1`); an older one,
    /// from a scorer that was not reset, is ignored.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn step(&mut self, input: &PolicyInput) -> Decision {
        self.epoch_ns.get_or_insert(input.now_ns);
        self.last_seq = input.seq;
        let verdict = &input.verdict;

        if verdict.reset_window {
            self.refilling = true;
            self.window_start_seq = None;
            self.accepted_since_reset = 0;
            self.detector.reset();
        }
        if verdict.accepted {
            // A gap longer than the stale deadline is stale input whoever stalled: judged here
            // before the refresh when a sample ends it (the supervisor stalled and wakes on
            // queued samples), as `check_deadline` judges it when none comes (the driver did).
            if self.stale(input.now_ns) {
                self.since_gap = Some(0);
                self.gap_end_ns = input.now_ns;
            }
            if let Some(clean) = &mut self.since_gap {
                *clean += 1;
                let window = self.shape.samples_to_judge();
                // With the period known the window also lasts its length in host time: a
                // burst of freshly stamped samples after a stall does not end it at once.
                let lasted = self.imu_period_ns.is_none_or(|period| {
                    input.now_ns.saturating_sub(self.gap_end_ns)
                        >= period.saturating_mul(window as u64)
                });
                if *clean > window && lasted {
                    self.since_gap = None;
                }
            }
            self.last_accepted_ns = Some(input.now_ns);
            self.window_start_seq.get_or_insert(input.seq);
            self.accepted_since_reset = self.accepted_since_reset.saturating_add(1);
            if let Some(tilt) = &input.tilt {
                self.tilt_level = tilt.level;
            }
            if let Some(stability) = &input.stability {
                self.stability_level = stability.level;
            }
            if let Some(motion) = &input.motion {
                self.moving = motion.moving();
                self.motion_at_ns = Some(input.now_ns);
            }
            if let (Some(residual), Some(start)) = (&input.residual, self.window_start_seq) {
                let first_valid = start.saturating_add(self.shape.input_len as u64 - 1);
                if residual.issued_seq >= first_valid && residual.issued_seq <= input.seq {
                    self.refilling = false;
                    self.detector.judge(residual);
                }
            }
        }
        if self.refilling {
            self.blind_since_ns.get_or_insert(input.now_ns);
        } else {
            self.blind_since_ns = None;
        }
        self.guard_level = verdict.level;
        self.guard_faults = verdict.faults;
        self.overruns = input.overruns;

        self.decide(input.now_ns, input.seq, verdict.reset_window)
    }

    /// A tick without a sample (the supervisor's wait timed out): checks the stale deadline and
    /// lets holds run out, with every source as it was on the last sample.
    ///
    /// The deadline runs from the last accepted sample or, before any, from the first call to
    /// this policy (so a supervisor whose IMU never starts stops).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn check_deadline(&mut self, now_ns: u64) -> Decision {
        self.epoch_ns.get_or_insert(now_ns);
        self.decide(now_ns, self.last_seq, false)
    }

    /// Release a latched EmergencyStop (an operator's explicit reset) at `now_ns`. The policy
    /// goes to SlowDown and steps down from there through the holds.
    ///
    /// # Errors
    /// [`ResetError::NotLatched`] below EmergencyStop; [`ResetError::CausePersists`] naming the
    /// causes while any source still requests EmergencyStop (stale input included, judged at
    /// `now_ns`).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn reset(&mut self, now_ns: u64) -> Result<Decision, ResetError> {
        self.epoch_ns.get_or_insert(now_ns);
        let (request, active) = self.request(now_ns);
        self.escalation.reset(now_ns, request)?;
        Ok(self.decision(request.level, active, false))
    }

    /// Whether the input is stale at `now_ns`: no accepted sample for the stale deadline
    /// (from the first call before any sample). A caller that would repeat a decision without
    /// stepping the policy must step it instead when this holds.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn is_stale(&self, now_ns: u64) -> bool {
        self.stale(now_ns)
    }

    fn stale(&self, now_ns: u64) -> bool {
        let since = self.last_accepted_ns.or(self.epoch_ns).unwrap_or(now_ns);
        now_ns.saturating_sub(since) > self.stale_after_ns
    }

    /// The fused request of every source at `now_ns`, and every flag raised.
    fn request(&self, now_ns: u64) -> (Request, Cause) {
        let mut request = Request::default();
        let mut active = Cause::NONE;
        let mut offer = |level: Level, cause: Cause| {
            active |= cause;
            if level > request.level {
                request = Request { level, cause };
            } else if level == request.level && level > Level::Nominal {
                request.cause |= cause;
            }
        };

        offer(self.guard_level, self.guard_faults);
        if self.refilling {
            // Blind too long: the input keeps breaking the window; stop, as for any input
            // that cannot be trusted.
            let too_long = self
                .blind_since_ns
                .is_some_and(|since| now_ns.saturating_sub(since) > self.max_blind_ns);
            let level = if too_long {
                Level::EmergencyStop
            } else {
                self.refill_level
            };
            offer(level, Cause::WINDOW_REFILLING);
        }
        // The physical guards: the tilt guard and the dynamic stability guard. The learned
        // detector's fusion rules ask for either.
        let physical = self.tilt_level.max(self.stability_level);
        let learned = self.detector.requested();
        let demoted =
            learned == Level::EmergencyStop && physical < self.fusion.learned_stop_needs_tilt;
        offer(
            if demoted { Level::SlowDown } else { learned },
            self.detector.cause(),
        );
        offer(Level::Nominal, self.detector.over_threshold());
        let guard_cause = |level: Level, cause: Cause| {
            if level > Level::Nominal {
                cause
            } else {
                Cause::NONE
            }
        };
        offer(self.tilt_level, guard_cause(self.tilt_level, Cause::TILT));
        offer(
            self.stability_level,
            guard_cause(self.stability_level, Cause::STABILITY),
        );
        let agreement = self.fusion.agreement_stop_level;
        if agreement > Level::Nominal && learned >= agreement && physical >= agreement {
            let at = |level: Level, cause: Cause| {
                if level >= agreement {
                    cause
                } else {
                    Cause::NONE
                }
            };
            offer(
                Level::EmergencyStop,
                self.detector.cause()
                    | at(self.tilt_level, Cause::TILT)
                    | at(self.stability_level, Cause::STABILITY),
            );
        }
        let overrun_cause = if self.overruns > 0 {
            Cause::OVERRUN
        } else {
            Cause::NONE
        };
        offer(self.overrun.level(self.overruns), overrun_cause);
        if self.store_fault {
            offer(Level::EmergencyStop, Cause::LATCH_STORE);
        }
        if self.interlock {
            offer(Level::EmergencyStop, Cause::RESTART);
        }
        // Stop effectiveness: a stop that has held for the stopping time and its margin, and
        // a reading taken since then shows the rover still moving.
        let judged = self.stopped_since_ns.is_some_and(|since| {
            let due = since.saturating_add(self.judge_motion_after_ns);
            now_ns >= due && self.motion_at_ns.is_some_and(|at| at >= due)
        });
        if self.stop_check && judged && self.moving {
            offer(Level::EmergencyStop, Cause::STOP_INEFFECTIVE);
        }
        // Stale now, or a gap not yet followed by a clean window.
        if self.stale(now_ns) || self.since_gap.is_some() {
            offer(Level::EmergencyStop, Cause::STALE_INPUT);
        }
        (request, active)
    }

    fn decide(&mut self, now_ns: u64, seq: u64, reset_window: bool) -> Decision {
        // The level published on the last tick is the stop in force.
        if self.escalation.level() == Level::EmergencyStop {
            self.stopped_since_ns.get_or_insert(now_ns);
        } else {
            self.stopped_since_ns = None;
        }
        let (request, active) = self.request(now_ns);
        self.escalation.update(now_ns, request, seq);
        self.decision(request.level, active, reset_window)
    }

    fn decision(&self, requested: Level, active: Cause, reset_window: bool) -> Decision {
        let level = self.escalation.level();
        let samples_until_judged = if self.refilling {
            self.shape
                .samples_to_judge()
                .saturating_sub(self.accepted_since_reset)
                .max(1)
        } else {
            0
        };
        Decision {
            level,
            speed_scale: match level {
                Level::Nominal | Level::Warning => 1.0,
                Level::SlowDown => self.slow_down_speed_scale,
                Level::EmergencyStop => 0.0,
            },
            cause: self.escalation.cause(),
            cause_seq: if level == Level::Nominal {
                self.last_seq
            } else {
                self.escalation.cause_seq()
            },
            active,
            requested,
            reset_window,
            samples_until_judged: u32::try_from(samples_until_judged).unwrap_or(u32::MAX),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{DetectorConfig, SampleGuardConfig};

    const PERIOD_NS: u64 = 10_000_000;
    const MS: u64 = 1_000_000;
    const SHAPE: ForecastShape = ForecastShape::PAPER;
    const H: u64 = SHAPE.output_len as u64;
    const WINDOW: u64 = SHAPE.input_len as u64;

    fn policy() -> Policy {
        Policy::new(&crate::testing::mechanics_policy(), SHAPE).unwrap()
    }

    fn accepted() -> SampleVerdict {
        SampleVerdict {
            accepted: true,
            ..SampleVerdict::default()
        }
    }

    fn residual(issued_seq: u64, ratios: [f32; AXES]) -> Residual {
        Residual {
            issued_seq,
            completed_seq: issued_seq + H,
            mse: [0.0; AXES],
            mae: [0.0; AXES],
            mse_ratio: ratios,
            mae_ratio: [0.0; AXES],
        }
    }

    fn tilt(level: Level) -> TiltReading {
        TiltReading {
            roll_rad: 0.0,
            pitch_rad: 0.0,
            margin_rad: 0.5,
            margin_rate_radps: 0.0,
            level,
        }
    }

    /// A clean tick `seq` of a stream that started at seq 0: accepted, tilt nominal, and once
    /// the window is full a residual with `ratios`.
    fn tick(seq: u64, ratios: [f32; AXES]) -> PolicyInput {
        PolicyInput {
            now_ns: seq * PERIOD_NS,
            seq,
            verdict: SampleVerdict {
                reset_window: seq == 0,
                ..accepted()
            },
            residual: (seq + 1 >= WINDOW + H).then(|| residual(seq - H, ratios)),
            tilt: Some(tilt(Level::Nominal)),
            stability: None,
            motion: None,
            overruns: 0,
        }
    }

    /// Run clean quiet ticks `from..to`, returning the last decision.
    fn run_quiet(p: &mut Policy, from: u64, to: u64) -> Decision {
        let mut last = None;
        for seq in from..to {
            last = Some(p.step(&tick(seq, [0.1; AXES])));
        }
        last.unwrap()
    }

    fn over(axes: &[usize], ratio: f32) -> [f32; AXES] {
        let mut r = [0.1; AXES];
        for &axis in axes {
            r[axis] = ratio;
        }
        r
    }

    #[test]
    fn starts_blind_at_the_refill_level_and_counts_down() {
        let mut p = policy();
        let d = p.step(&tick(0, [0.1; AXES]));
        assert_eq!(d.level, Level::Warning);
        assert_eq!(d.cause, Cause::WINDOW_REFILLING);
        assert!(d.reset_window);
        assert_eq!(d.samples_until_judged, 29);
        let d = run_quiet(&mut p, 1, WINDOW + H - 1);
        assert_eq!(d.samples_until_judged, 1);
        assert!(d.active.contains(Cause::WINDOW_REFILLING));
        // Sample 29 completes the forecast issued at sample 24, the first full window.
        let d = p.step(&tick(WINDOW + H - 1, [0.1; AXES]));
        assert_eq!(d.samples_until_judged, 0);
        assert!(!d.active.contains(Cause::WINDOW_REFILLING));
        assert_eq!(d.requested, Level::Nominal);
        assert!(!p.is_refilling());
    }

    /// Red team: input that breaks the window again before it refills (a lost sample or a
    /// NaN every 20 samples) kept the learned detector blind for ever at the refill level,
    /// Warning at full speed. Blind for longer than `detector.max_blind_ms` is a stop.
    #[test]
    fn a_detector_kept_blind_stops_the_rover() {
        let mut p = policy();
        let stop = (0..600u64).find_map(|seq| {
            let mut input = tick(seq, [0.1; AXES]);
            input.verdict.reset_window = seq % 20 == 0;
            let d = p.step(&input);
            (d.level == Level::EmergencyStop).then_some((seq, d))
        });
        let (seq, d) = stop.expect("never stopped while blind");
        assert!(d.cause.contains(Cause::WINDOW_REFILLING), "{:?}", d.cause);
        // Blind from sample 0 (0 ms); 2000 ms is the default limit, at 10 ms a sample.
        assert_eq!(seq, 201);
        // One refill, however often, is not blind too long: judged again, the clock restarts.
        let mut p = policy();
        for start in [0, 1000, 2000] {
            let mut input = tick(start, [0.1; AXES]);
            input.verdict.reset_window = true;
            let mut d = p.step(&input);
            for seq in start + 1..start + 1000 {
                let mut input = tick(seq, [0.1; AXES]);
                if seq < start + WINDOW + H {
                    input.residual = None;
                } else {
                    input.residual = Some(residual(seq - H, [0.1; AXES]));
                }
                d = p.step(&input);
            }
            assert!(d.level < Level::EmergencyStop, "refill at {start}");
        }
    }

    #[test]
    fn warning_clears_after_its_hold() {
        let mut p = policy();
        run_quiet(&mut p, 0, 30); // judged from sample 29 = 290 ms
        let d = run_quiet(&mut p, 30, 129);
        assert_eq!(d.level, Level::Warning, "hold of 1000 ms runs from 290 ms");
        let d = p.step(&tick(129, [0.1; AXES]));
        assert_eq!(d.level, Level::Nominal);
        assert_eq!(d.cause, Cause::NONE);
        assert_eq!(d.speed_scale, 1.0);
    }

    #[test]
    fn detector_ladder_and_speed_scales() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        // Three axes at twice the threshold: EmergencyStop after three forecasts, on the way
        // through Warning (after 2, one axis suffices) ... all at once here since 3 >= 2.
        let d = p.step(&tick(200, over(&[0, 1, 3], 2.0)));
        assert_eq!((d.level, d.speed_scale), (Level::Nominal, 1.0));
        let d = p.step(&tick(201, over(&[0, 1, 3], 2.0)));
        assert_eq!((d.level, d.speed_scale), (Level::Warning, 1.0));
        let d = p.step(&tick(202, over(&[0, 1, 3], 2.0)));
        assert_eq!((d.level, d.speed_scale), (Level::EmergencyStop, 0.0));
        assert_eq!(
            d.cause,
            Cause::ACCEL_X | Cause::ACCEL_Y | Cause::GYRO_X | Cause::MSE
        );
        assert_eq!(d.cause_seq, 202);
    }

    fn fused(fusion: FusionConfig) -> Policy {
        Policy::new(
            &PolicyConfig {
                fusion,
                ..crate::testing::mechanics_policy()
            },
            SHAPE,
        )
        .unwrap()
    }

    /// Ticks `from..to` with `ratios` and the tilt guard at `tilt_level`; the last decision.
    fn run_with_tilt(
        p: &mut Policy,
        from: u64,
        to: u64,
        ratios: [f32; AXES],
        tilt_level: Level,
    ) -> Decision {
        let mut last = None;
        for seq in from..to {
            let mut input = tick(seq, ratios);
            input.tilt = Some(tilt(tilt_level));
            last = Some(p.step(&input));
        }
        last.unwrap()
    }

    #[test]
    fn a_learned_stop_on_level_ground_is_a_slow_down_when_it_needs_tilt() {
        let fusion = FusionConfig {
            learned_stop_needs_tilt: Level::Warning,
            ..FusionConfig::default()
        };
        let loud = over(&[0, 1, 3], 2.0);
        // Level ground: the detector's stop request counts as SlowDown.
        let mut p = fused(fusion.clone());
        run_quiet(&mut p, 0, 200);
        let d = run_with_tilt(&mut p, 200, 210, loud, Level::Nominal);
        assert_eq!((d.requested, d.level), (Level::SlowDown, Level::SlowDown));
        assert!(d.cause.contains(Cause::MSE));
        // Tilted to the tilt guard's Warning: the same anomaly stops.
        let d = run_with_tilt(&mut p, 210, 211, loud, Level::Warning);
        assert_eq!(d.level, Level::EmergencyStop);
        // Without the rule (fusion off) it stops on level ground too.
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let d = run_with_tilt(&mut p, 200, 210, loud, Level::Nominal);
        assert_eq!(d.level, Level::EmergencyStop);
    }

    /// What the shipped defaults (the measured policy) guarantee of the learned detector: two
    /// axes at 5 times their thresholds for 12 of 20 forecasts stop the rover on a slope where
    /// the tilt guard warns, and slow it on level ground; fewer forecasts do neither.
    #[test]
    fn the_measured_defaults_stop_a_learned_anomaly_on_a_slope_and_slow_it_on_level_ground() {
        let loud = over(&[1, 5], 6.0);
        let defaults = || Policy::new(&PolicyConfig::default(), SHAPE).unwrap();
        for (tilt, expected) in [
            (Level::Warning, Level::EmergencyStop),
            (Level::Nominal, Level::SlowDown),
        ] {
            let mut p = defaults();
            run_with_tilt(&mut p, 0, 200, [0.1; AXES], tilt);
            let early = run_with_tilt(&mut p, 200, 211, loud, tilt);
            assert!(early.level < expected, "after 11 forecasts: {early:?}");
            let d = run_with_tilt(&mut p, 211, 212, loud, tilt);
            assert_eq!(d.level, expected, "tilt at {tilt:?}: {d:?}");
            assert!(d.cause.contains(Cause::ACCEL_Y | Cause::GYRO_Z), "{d:?}");
        }
    }

    #[test]
    fn learned_detector_and_tilt_guard_agreeing_stop() {
        let fusion = FusionConfig {
            agreement_stop_level: Level::Warning,
            ..FusionConfig::default()
        };
        // One axis over: the detector warns (not more) on its own.
        let warn = over(&[1], 1.5);
        let mut p = fused(fusion.clone());
        run_quiet(&mut p, 0, 200);
        let d = run_with_tilt(&mut p, 200, 210, warn, Level::Nominal);
        assert_eq!(d.level, Level::Warning);
        // The tilt guard warns alone: Warning.
        let mut p = fused(fusion.clone());
        run_quiet(&mut p, 0, 200);
        let d = run_with_tilt(&mut p, 200, 210, [0.1; AXES], Level::Warning);
        assert_eq!(d.level, Level::Warning);
        // Both at Warning: EmergencyStop, caused by both.
        let d = run_with_tilt(&mut p, 210, 220, warn, Level::Warning);
        assert_eq!(d.level, Level::EmergencyStop);
        assert!(
            d.cause.contains(Cause::TILT | Cause::ACCEL_Y),
            "{:?}",
            d.cause
        );
        // Off by default: both at Warning stay Warning.
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let d = run_with_tilt(&mut p, 200, 220, warn, Level::Warning);
        assert_eq!(d.level, Level::Warning);
    }

    #[test]
    fn slow_down_scales_speed() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        for seq in 200..203 {
            p.step(&tick(seq, over(&[2, 4], 1.1)));
        }
        let d = p.step(&tick(203, over(&[2, 4], 1.1)));
        assert_eq!(d.level, Level::SlowDown);
        assert_eq!(d.speed_scale, 0.5);
    }

    #[test]
    fn residual_from_before_a_reset_is_ignored() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        // A gap at 200: the window restarts there; a residual issued at 195 (a scorer that was
        // not reset) must not be judged, however loud.
        let mut input = tick(200, over(&[0, 1, 2, 3, 4, 5], 100.0));
        input.verdict.reset_window = true;
        input.verdict.faults = Cause::SEQUENCE_GAP;
        let d = p.step(&input);
        assert!(d.reset_window);
        assert_eq!(d.requested, Level::Warning);
        assert_eq!(d.samples_until_judged, 29);
        for seq in 201..229 {
            let d = p.step(&tick(seq, over(&[0, 1, 2, 3, 4, 5], 100.0)));
            assert!(d.level < Level::EmergencyStop, "seq {seq}");
            assert!(d.active.contains(Cause::WINDOW_REFILLING));
        }
        // Sample 229 completes the forecast issued at 224 = 200 + 25 - 1: judged again.
        let d = p.step(&tick(229, [0.1; AXES]));
        assert_eq!(d.samples_until_judged, 0);
    }

    #[test]
    fn stale_input_is_an_emergency_stop() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let last_ns = 199 * PERIOD_NS;
        assert_eq!(p.check_deadline(last_ns + 50 * MS).level, Level::Nominal);
        let d = p.check_deadline(last_ns + 50 * MS + 1);
        assert_eq!(d.level, Level::EmergencyStop);
        assert_eq!(d.cause, Cause::STALE_INPUT);
        assert_eq!(d.cause_seq, 199, "the last sample seen");
    }

    /// Red team (issue 30, finding 2): a stalled supervisor (SIGSTOP, a VM stall, preemption)
    /// resumed on queued samples at full speed, since `step` refreshed the last-accepted time
    /// before the stale check; the same gap from a stalled driver was an EmergencyStop. A gap
    /// between accepted samples longer than the stale deadline is stale input on the tick that
    /// ends it, whoever stalled.
    #[test]
    fn a_gap_ended_by_a_sample_is_stale_input_whoever_stalled() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let last_ns = 199 * PERIOD_NS;
        // The supervisor wakes 500 ms late on a queued, contiguous, accepted sample.
        let mut input = tick(200, [0.1; AXES]);
        input.now_ns = last_ns + 500 * MS;
        let d = p.step(&input);
        assert_eq!(d.level, Level::EmergencyStop, "{d:?}");
        assert!(d.cause.contains(Cause::STALE_INPUT), "{:?}", d.cause);
        assert_eq!(d.cause_seq, 200, "the sample that ended the gap");
        // A gap of exactly the deadline is not stale, as for a tick without a sample.
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let mut input = tick(200, [0.1; AXES]);
        input.now_ns = last_ns + 50 * MS;
        assert_eq!(p.step(&input).level, Level::Nominal);
    }

    #[test]
    fn without_any_sample_the_deadline_runs_from_the_first_call() {
        let mut p = policy();
        let t0 = 5_000 * MS;
        let d = p.check_deadline(t0);
        assert_eq!(d.level, Level::Warning, "blind, refilling");
        assert_eq!(d.samples_until_judged, 30);
        assert_eq!(p.check_deadline(t0 + 50 * MS).level, Level::Warning);
        assert_eq!(p.check_deadline(t0 + 51 * MS).cause, Cause::STALE_INPUT);
    }

    #[test]
    fn rejected_samples_do_not_refresh_the_deadline() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let mut d = None;
        for i in 0..6u64 {
            let seq = 200 + i;
            d = Some(p.step(&PolicyInput {
                now_ns: seq * PERIOD_NS,
                seq,
                verdict: SampleVerdict {
                    faults: Cause::TIME_ORDER,
                    level: Level::Warning,
                    ..SampleVerdict::default()
                },
                residual: None,
                tilt: None,
                stability: None,
                motion: None,
                overruns: 0,
            }));
        }
        let d = d.unwrap();
        assert_eq!(d.level, Level::EmergencyStop);
        assert!(d.cause.contains(Cause::STALE_INPUT));
        assert!(d.active.contains(Cause::TIME_ORDER));
    }

    fn latching_stale_policy() -> Policy {
        let mut config = crate::testing::mechanics_policy();
        config.sample_guard.stale_latches = true;
        Policy::new(&config, SHAPE).unwrap()
    }

    #[test]
    fn a_protective_stale_stop_clears_by_itself_after_a_clean_window() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let last_ns = 199 * PERIOD_NS;
        let d = p.check_deadline(last_ns + 100 * MS);
        assert_eq!(
            (d.level, d.cause),
            (Level::EmergencyStop, Cause::STALE_INPUT)
        );
        // Nothing to reset: it is not latched.
        assert_eq!(
            p.reset(last_ns + 100 * MS),
            Err(ResetError::NotLatched {
                level: Level::EmergencyStop
            })
        );
        // Samples come back after the gap: held for a clean window (30 samples) after the
        // sample that ended the gap, then SlowDown.
        let resumed = 210;
        let clean = SHAPE.samples_to_judge() as u64;
        for seq in resumed..=resumed + clean - 1 {
            let mut input = tick(seq, [0.1; AXES]);
            input.verdict.reset_window = seq == resumed;
            assert_eq!(p.step(&input).level, Level::EmergencyStop, "sample {seq}");
        }
        let d = p.step(&tick(resumed + clean, [0.1; AXES]));
        assert_eq!((d.level, d.speed_scale), (Level::SlowDown, 0.5));
        // A second gap inside the clean window restarts it.
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let mut input = tick(200, [0.1; AXES]);
        input.now_ns = last_ns + 100 * MS;
        assert_eq!(p.step(&input).level, Level::EmergencyStop);
        let mut input = tick(205, [0.1; AXES]);
        input.now_ns = last_ns + 300 * MS;
        p.step(&input);
        for seq in 206..206 + clean - 1 {
            let mut input = tick(seq, [0.1; AXES]);
            input.now_ns = last_ns + 300 * MS + (seq - 205) * PERIOD_NS;
            assert_eq!(p.step(&input).level, Level::EmergencyStop, "sample {seq}");
        }
    }

    /// Red team (review of issue 30's fix): the clean window counted samples only, so a
    /// driver that dumps its FIFO after a stall, stamping each sample as it reads it, ended
    /// the protective stop in about a millisecond. With the IMU's period known, the clean
    /// window also takes its length in host time (30 samples at 10 ms: 300 ms).
    #[test]
    fn a_burst_after_a_gap_does_not_end_the_protective_stop_before_its_time() {
        let mut p = policy();
        p.set_imu_period_ns(PERIOD_NS);
        run_quiet(&mut p, 0, 200);
        let gap_end_ns = 199 * PERIOD_NS + 500 * MS;
        let clean = SHAPE.samples_to_judge() as u64;
        // The gap's sample and 2 x 30 more, all within 2 ms of host time.
        for (k, seq) in (200..=200 + 2 * clean).enumerate() {
            let mut input = tick(seq, [0.1; AXES]);
            input.now_ns = gap_end_ns + k as u64 * 30_000;
            assert_eq!(p.step(&input).level, Level::EmergencyStop, "sample {seq}");
        }
        // Then samples at the rate: the stop ends once 300 ms of host time have passed.
        let mut ended = None;
        for seq in 200 + 2 * clean + 1..200 + 2 * clean + 60 {
            let mut input = tick(seq, [0.1; AXES]);
            input.now_ns = gap_end_ns + 2 * MS + (seq - 200 - 2 * clean) * PERIOD_NS;
            if p.step(&input).level < Level::EmergencyStop {
                ended = Some(input.now_ns - gap_end_ns);
                break;
            }
        }
        let ended = ended.expect("the stop ends");
        assert!(
            (clean * PERIOD_NS..clean * PERIOD_NS + 2 * PERIOD_NS).contains(&ended),
            "ended {} ms after the gap",
            ended / MS
        );
    }

    #[test]
    fn reset_is_refused_while_stale_and_accepted_once_samples_flow() {
        let mut p = latching_stale_policy();
        run_quiet(&mut p, 0, 200);
        let stale_ns = 199 * PERIOD_NS + 100 * MS;
        p.check_deadline(stale_ns);
        assert_eq!(
            p.reset(stale_ns),
            Err(ResetError::CausePersists {
                cause: Cause::STALE_INPUT
            })
        );
        // Samples come back (seq 210 after a gap): still latched, whatever they say.
        let mut input = tick(210, [0.1; AXES]);
        input.verdict.reset_window = true;
        input.verdict.faults = Cause::SEQUENCE_GAP;
        input.verdict.level = Level::Warning;
        assert_eq!(p.step(&input).level, Level::EmergencyStop);
        // Until a clean window has followed the gap, the stale cause persists.
        assert_eq!(
            p.reset(210 * PERIOD_NS + MS),
            Err(ResetError::CausePersists {
                cause: Cause::STALE_INPUT
            })
        );
        let clean = SHAPE.samples_to_judge() as u64;
        for seq in 211..=210 + clean {
            assert_eq!(p.step(&tick(seq, [0.1; AXES])).level, Level::EmergencyStop);
        }
        let after_ns = (210 + clean) * PERIOD_NS + MS;
        let d = p.reset(after_ns).unwrap();
        assert_eq!(d.level, Level::SlowDown);
        assert_eq!(d.speed_scale, 0.5);
        assert_eq!(
            p.reset(after_ns),
            Err(ResetError::NotLatched {
                level: Level::SlowDown
            })
        );
    }

    /// Tick `seq` of [`tick`] with the tilt guard at `level` and a motion score.
    fn moving_tick(seq: u64, level: Level, score: f32) -> PolicyInput {
        PolicyInput {
            tilt: Some(tilt(level)),
            motion: Some(MotionReading { score }),
            ..tick(seq, [0.1; AXES])
        }
    }

    /// Ticks from the first after a tilt stop raised at tick 200 until `judged_ms` after it,
    /// with the rover moving (score 2) or at rest (0.2): the judging tick's decision.
    fn stop_then(p: &mut Policy, score: f32) -> Decision {
        run_quiet(p, 0, 200);
        assert_eq!(
            p.step(&moving_tick(200, Level::EmergencyStop, score)).level,
            Level::EmergencyStop
        );
        let judge = crate::StopCheckConfig::default().judge_after_ns() / PERIOD_NS;
        // The stop is in force from the tick after it was published (201).
        for seq in 201..201 + judge {
            let d = p.step(&moving_tick(seq, Level::EmergencyStop, score));
            assert!(
                !d.active.contains(Cause::STOP_INEFFECTIVE),
                "judged early at tick {seq}"
            );
        }
        p.step(&moving_tick(201 + judge, Level::EmergencyStop, score))
    }

    #[test]
    fn a_stop_the_rover_does_not_follow_is_stop_ineffective_until_a_reset_after_the_motion() {
        let mut p = policy();
        let d = stop_then(&mut p, 2.0);
        assert_eq!(d.level, Level::EmergencyStop);
        assert!(d.cause.contains(Cause::STOP_INEFFECTIVE), "{:?}", d.cause);
        // The tilt clears; the rover still moves: the reset is refused, naming the alarm.
        let mut seq = 202 + crate::StopCheckConfig::default().judge_after_ns() / PERIOD_NS;
        p.step(&moving_tick(seq, Level::Nominal, 2.0));
        assert_eq!(
            p.reset(seq * PERIOD_NS),
            Err(ResetError::CausePersists {
                cause: Cause::STOP_INEFFECTIVE
            })
        );
        // The motion ends: the stop holds (latched) until the operator's reset.
        for _ in 0..300 {
            seq += 1;
            let d = p.step(&moving_tick(seq, Level::Nominal, 0.2));
            assert_eq!(d.level, Level::EmergencyStop);
            assert!(d.cause.contains(Cause::STOP_INEFFECTIVE));
        }
        assert_eq!(p.reset(seq * PERIOD_NS).unwrap().level, Level::SlowDown);
    }

    /// Review, red first: the rover drives (its motion score 2), then the IMU goes silent.
    /// The stale stop (protective, not latched) was judged on the last reading from before
    /// the silence, so every dropout while driving became a latched STOP_INEFFECTIVE with no
    /// evidence. Only a reading taken once the stop is due to be judged counts.
    #[test]
    fn motion_seen_before_a_dropout_is_not_judged_against_the_stale_stop() {
        let mut p = policy();
        for seq in 0..200 {
            p.step(&moving_tick(seq, Level::Nominal, 2.0));
        }
        let judge = crate::StopCheckConfig::default().judge_after_ns();
        let stale = ms_to_ns(crate::SampleGuardConfig::default().stale_after_ms);
        let mut now = 199 * PERIOD_NS;
        let mut stopped = false;
        while now < 199 * PERIOD_NS + stale + judge + 500 * MS {
            now += PERIOD_NS;
            let d = p.check_deadline(now);
            stopped |= d.level == Level::EmergencyStop;
            assert!(
                !d.active.contains(Cause::STOP_INEFFECTIVE),
                "judged on a reading from before the stop, at {now} ns"
            );
        }
        assert!(stopped, "the silence stops the rover");
        assert!(!p.is_latched(), "the stale stop stays protective");
    }

    #[test]
    fn a_stop_the_rover_follows_raises_no_alarm() {
        let mut p = policy();
        let d = stop_then(&mut p, 0.2);
        assert_eq!(d.level, Level::EmergencyStop);
        assert!(
            !d.active.contains(Cause::STOP_INEFFECTIVE),
            "{:?}",
            d.active
        );
    }

    #[test]
    fn the_alarm_turns_a_stop_that_would_end_by_itself_into_a_latched_one() {
        // The restart interlock's stop is lifted by the operator's start, not a reset; a rover
        // that moves under it is latched by the alarm.
        let mut p = policy();
        p.set_interlock(true);
        let judge = crate::StopCheckConfig::default().judge_after_ns() / PERIOD_NS;
        let mut last = None;
        for seq in 0..200 + judge {
            last = Some(p.step(&moving_tick(seq, Level::Nominal, 2.0)));
        }
        assert!(last.unwrap().cause.contains(Cause::STOP_INEFFECTIVE));
        p.set_interlock(false);
        let mut seq = 200 + judge;
        for _ in 0..400 {
            seq += 1;
            let d = p.step(&moving_tick(seq, Level::Nominal, 0.2));
            assert_eq!(d.level, Level::EmergencyStop, "released at {seq}");
        }
        assert!(p.is_latched());
    }

    #[test]
    fn with_the_check_off_motion_under_a_stop_raises_nothing() {
        let config = PolicyConfig {
            stop_check: crate::StopCheckConfig {
                enabled: false,
                ..crate::StopCheckConfig::default()
            },
            ..crate::testing::mechanics_policy()
        };
        let mut p = Policy::new(&config, SHAPE).unwrap();
        let d = stop_then(&mut p, 2.0);
        assert!(!d.active.contains(Cause::STOP_INEFFECTIVE));
    }

    #[test]
    fn reset_is_refused_while_the_detector_still_requests_a_stop() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let loud = over(&[0, 1, 2], 3.0);
        for seq in 200..203 {
            p.step(&tick(seq, loud));
        }
        assert_eq!(p.level(), Level::EmergencyStop);
        let error = p.reset(203 * PERIOD_NS).unwrap_err();
        assert_eq!(
            error,
            ResetError::CausePersists {
                cause: Cause::ACCEL_X | Cause::ACCEL_Y | Cause::ACCEL_Z | Cause::MSE
            }
        );
        // Quiet forecasts clear the stop request after the window of 5 has few enough votes.
        run_quiet(&mut p, 203, 206);
        assert_eq!(p.level(), Level::EmergencyStop, "latched while quiet");
        p.reset(206 * PERIOD_NS).unwrap();
        assert_eq!(p.level(), Level::SlowDown);
    }

    #[test]
    fn sample_guard_levels_and_causes_pass_through() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let mut input = tick(200, [0.1; AXES]);
        input.verdict.faults = Cause::SATURATED;
        input.verdict.level = Level::SlowDown;
        let d = p.step(&input);
        assert_eq!(d.level, Level::SlowDown);
        assert_eq!(d.cause, Cause::SATURATED);
        assert_eq!(d.cause_seq, 200);
        // A flag mapped to Nominal shows in `active` only.
        let mut input = tick(201, [0.1; AXES]);
        input.verdict.faults = Cause::TIME_ORDER;
        let d = p.step(&input);
        assert!(d.active.contains(Cause::TIME_ORDER));
        assert_eq!(d.cause, Cause::SATURATED);
    }

    #[test]
    fn tilt_requests_pass_through() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let mut input = tick(200, [0.1; AXES]);
        input.tilt = Some(tilt(Level::EmergencyStop));
        let d = p.step(&input);
        assert_eq!(d.level, Level::EmergencyStop);
        assert_eq!(d.cause, Cause::TILT);
        assert_eq!(
            p.reset(200 * PERIOD_NS),
            Err(ResetError::CausePersists { cause: Cause::TILT })
        );
    }

    #[test]
    fn overruns_escalate_per_config() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        for (i, (overruns, expected)) in [
            (1, Level::Warning),
            (2, Level::Warning),
            (3, Level::SlowDown),
            (4, Level::SlowDown),
            (5, Level::EmergencyStop),
        ]
        .into_iter()
        .enumerate()
        {
            let mut input = tick(200 + i as u64, [0.1; AXES]);
            input.overruns = overruns;
            let d = p.step(&input);
            assert_eq!(d.level, expected, "{overruns} overruns");
            assert!(d.cause.contains(Cause::OVERRUN));
        }
    }

    #[test]
    fn one_noisy_axis_reaches_warning_at_most() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        for seq in 200..400 {
            let d = p.step(&tick(seq, over(&[5], f32::INFINITY)));
            assert!(d.level <= Level::Warning, "seq {seq}");
        }
    }

    #[test]
    fn several_causes_at_the_top_level_are_all_named() {
        let mut p = policy();
        run_quiet(&mut p, 0, 200);
        let mut input = tick(200, [0.1; AXES]);
        input.tilt = Some(tilt(Level::SlowDown));
        input.verdict.faults = Cause::SATURATED;
        input.verdict.level = Level::SlowDown;
        input.overruns = 1;
        let d = p.step(&input);
        assert_eq!(d.level, Level::SlowDown);
        assert_eq!(d.cause, Cause::TILT | Cause::SATURATED);
        assert!(d.active.contains(Cause::OVERRUN));
    }

    #[test]
    fn construction_validates() {
        let bad = PolicyConfig {
            detector: DetectorConfig {
                release_ratio: 0.0,
                ..DetectorConfig::default()
            },
            ..crate::testing::mechanics_policy()
        };
        assert!(matches!(
            Policy::new(&bad, SHAPE),
            Err(ConfigError::OutOfRange { ref key, .. }) if key == "detector.release_ratio"
        ));
        let zero = ForecastShape {
            input_len: 0,
            output_len: 5,
        };
        assert!(matches!(
            Policy::new(&crate::testing::mechanics_policy(), zero),
            Err(ConfigError::OutOfRange { ref key, .. }) if key == "shape.input_len"
        ));
        let config = PolicyConfig {
            sample_guard: SampleGuardConfig {
                stale_after_ms: 200.0,
                ..SampleGuardConfig::default()
            },
            ..crate::testing::mechanics_policy()
        };
        let mut p = Policy::new(&config, SHAPE).unwrap();
        run_quiet(&mut p, 0, 200);
        assert!(p.check_deadline(199 * PERIOD_NS + 150 * MS).level < Level::EmergencyStop);
    }
}
