//! tipguard's rules, pure and deterministic: they turn IMU samples and forecast residuals into
//! a commanded [`Level`], a speed scale and a [`Cause`].
//!
//! No IPC, no clock, no files (but the init-time loader [`PolicyConfig::load`]): time is passed
//! in as `u64` nanoseconds, and the output is a function of the input sequence alone, so the
//! supervisor, offline evaluation and replay run the very same code and agree bit for bit. Everything is allocated at construction; every
//! per-tick function says so in a `# Real-time` section (does not allocate, lock or block).
//!
//! # The parts and how they fit
//!
//! - [`SampleGuard`] judges each raw [`ImuSample`] (non-finite, time order, gaps, saturation,
//!   stuck axes) into a [`SampleVerdict`]: accept or reject, reset the window or not.
//! - [`ResidualScorer`] keeps the forecasts still waiting for their horizon and yields a
//!   [`Residual`] (per-axis MSE, MAE and their ratios to thresholds) when one completes.
//! - [`TiltGuard`] estimates the gravity direction and compares roll and pitch with the static
//!   [`TipAngles`] of the rover, independently of the learned model.
//! - [`StabilityGuard`] (when enabled) judges the net force's angle to the wheels' support
//!   polygon, so it sees sideways loads and lost contact; [`MotionGuard`] (the stop check)
//!   sees a rover that moves while it should be held.
//! - [`Policy`] fuses them: [`Detector`] (one [`Debouncer`] per level) for the residuals, the
//!   guards' requests, overruns and stale input, escalated by [`Escalation`] into a
//!   [`Decision`].
//!
//! The tick that runs these in their order on every sample (decide first: the sample guard,
//! the residual of a forecast made earlier, the guards, the policy; the next forecast after
//! the command is out) is `tipguard_core::Tick`, with its example. The rules alone, on a rover
//! rolled past its tip margin with no forecast yet:
//!
//! ```
//! use tipguard_policies::*;
//! use tipguard_wire::{Cause, ImuSample, Level};
//!
//! let config = PolicyConfig::default();
//! let mut guard = SampleGuard::new(&config.sample_guard);
//! let mut tilt = TiltGuard::new(&config.tilt);
//! let mut policy = Policy::new(&config, ForecastShape::PAPER).unwrap();
//! let roll = 60f32.to_radians(); // beyond every tip angle of the defaults
//! let mut decision = None;
//! for seq in 0..50u64 {
//!     let now_ns = seq * 10_000_000;
//!     let wobble = (seq % 5) as f32 * 1e-3; // a live sensor: no axis stuck
//!     let accel = [wobble, 9.81 * roll.sin(), 9.81 * roll.cos()];
//!     let raw = ImuSample::new(seq, now_ns, accel, [wobble, -wobble, 0.5 * wobble]);
//!     let verdict = guard.check(&raw, now_ns);
//!     let reading = verdict
//!         .accepted
//!         .then(|| tilt.update(raw.stamp_ns, raw.accel_mps2(), raw.gyro_radps()));
//!     decision = Some(policy.step(&PolicyInput {
//!         now_ns,
//!         seq,
//!         verdict,
//!         residual: None, // the learned detector's window is still filling
//!         tilt: reading,
//!         stability: None,
//!         motion: None,
//!         overruns: 0,
//!     }));
//! }
//! let decision = decision.unwrap();
//! assert_eq!(decision.level, Level::EmergencyStop);
//! assert!(decision.cause.contains(Cause::TILT));
//! assert_eq!(decision.speed_scale, 0.0);
//! // The stop latches: a reset is refused while the tilt guard still asks for it.
//! assert!(matches!(
//!     policy.reset(50 * 10_000_000),
//!     Err(ResetError::CausePersists { .. })
//! ));
//! ```
//!
//! # Behaviour
//!
//! 1. **Levels.** `Nominal < Warning < SlowDown < EmergencyStop`, speed scale 1.0, 1.0,
//!    `escalation.slow_down_speed_scale`, 0.0. Each tick every source requests a level; the
//!    most severe request wins and its sources' flags are the cause.
//! 2. **Escalation** is immediate and may skip levels. **De-escalation** goes one level at a
//!    time, each step after the request has stayed below the level for its hold
//!    (`escalation.warning_hold_ms`, `escalation.slow_down_hold_ms`); the sources themselves
//!    have value hysteresis (detector `release_ratio`, tilt `hysteresis_deg`).
//! 3. **EmergencyStop latches** until [`Policy::reset`]; the reset is refused with
//!    [`ResetError::CausePersists`] while any source (stale input included) still requests
//!    EmergencyStop, and releases to SlowDown, from where the holds apply.
//! 4. **Residuals.** A forecast issued at tick `t` (window ending at sample `t`) is scored
//!    against samples `t+1 ..= t+output_len` when the last of them arrives: per-axis MSE and MAE
//!    in normalised units, divided by the per-axis thresholds (paper: MSE 0.04 0.04 0.04 0.02
//!    0.05 0.04, MAE 0.25). `detector.mode` combines the two ratios per axis. A non-finite
//!    ratio (a diverged model) counts as over every threshold.
//! 5. **Debounce across axes.** An axis votes for a level when its ratio is at least the level's
//!    `severity`; a judged forecast counts when at least `k_axes` axes vote; the level is
//!    requested while `n_ticks` of the last `m_ticks` judged forecasts counted. With the
//!    defaults one axis alone reaches Warning at most.
//! 6. **Window refill.** The first sample, a gap and a rejected non-finite sample invalidate the
//!    forecaster window ([`SampleVerdict::reset_window`]); the detector forgets its votes and is
//!    blind until a forecast from a wholly new window completes
//!    ([`ForecastShape::samples_to_judge`] accepted samples), requesting
//!    `detector.refill_level` with `WINDOW_REFILLING` meanwhile.
//!    [`Decision::samples_until_judged`] counts down. Blind for longer than
//!    `detector.max_blind_ms` from the refill's start (input that breaks the window again
//!    before it refills), `WINDOW_REFILLING` requests EmergencyStop.
//! 7. **Tilt guard.** The gravity direction from low-pass filtered specific force (with
//!    `use_gyro`, a complementary filter with the body rates) gives roll and pitch; their margin
//!    to the static tip angles `atan((track/2 -+ com_left)/com_height)` sideways and
//!    `atan((wheelbase/2 -+ com_forward)/com_height)` fore/aft requests Warning, SlowDown and
//!    EmergencyStop at the configured margins.
//! 8. **Sample guard.** NaN or Inf rejects the sample, `non_finite_fault_count` in a row is a
//!    fault; an axis with one value for `stuck_fault_count` samples is stuck; values at
//!    `saturation_fraction` of full scale are saturated; a sequence or time gap (or a sequence
//!    restart) resets the window; time going backwards or a duplicate is rejected (until
//!    `resync_after` self-consistent samples in a row re-synchronise the guard). Each has its
//!    own cause bit and configured level. **Rate:** given the IMU's configured rate
//!    ([`SampleGuard::expect_rate_hz`]; the supervisor's `--imu-rate-hz`), the guard measures
//!    the period from the sensor's stamps and sequence numbers over windows of
//!    `rate_window_ms` without a gap (bursts from a FIFO do not bias it; a gap starts a new
//!    window); a window more than `rate_tolerance` off is `IMU_RATE` at `rate_level` until a
//!    window within it.
//! 9. **Stale input.** No accepted sample for `sample_guard.stale_after_ms` is an
//!    EmergencyStop with `STALE_INPUT`, whoever stalled: [`Policy::check_deadline`] judges it
//!    when no sample arrives (the driver stalled), and [`Policy::step`] judges the gap a sample
//!    ends (the supervisor itself stalled and wakes on queued samples). The stop is held until
//!    a clean window ([`ForecastShape::samples_to_judge`] accepted samples with no new gap,
//!    and, with the IMU's period known ([`Policy::set_imu_period_ns`]), as long in host time)
//!    has followed the gap. With `sample_guard.stale_latches` it latches (a reset is refused
//!    until then); otherwise (the default) it is a protective stop that steps down to SlowDown
//!    by itself when the clean window has passed. Another stop cause joining it latches it. Before any sample the deadline runs from the first
//!    call. A sample that is
//!    itself older than the deadline when received (a backlog after a stall: its delay beyond
//!    the stream's least delay, which rises by at most 1000 ppm of host time) is dropped
//!    unjudged ([`SampleVerdict::stale`]), counted, and the next judged sample is a gap.
//! 10. **Overruns.** The supervisor passes its count of consecutive tick overruns; the
//!     `[overrun]` thresholds map it to a level with `OVERRUN`.
//! 11. **Determinism.** No clock, randomness or allocation in a tick: the same inputs give the
//!     same decisions (tested by property).
//!
//! # Cause bits
//!
//! A stable wire format (the ipc crate stores `Cause::bits()` as `u32`, serde writes the same
//! `u32`); reserved bits are zero, and [`Cause::from_bits`] and deserialisation refuse them.
//!
//! | bit | value         | flag               | meaning                                                |
//! |-----|---------------|--------------------|--------------------------------------------------------|
//! | 0   | `0x0000_0001` | `ACCEL_X`          | accel x residual voted                                 |
//! | 1   | `0x0000_0002` | `ACCEL_Y`          | accel y residual voted                                 |
//! | 2   | `0x0000_0004` | `ACCEL_Z`          | accel z residual voted                                 |
//! | 3   | `0x0000_0008` | `GYRO_X`           | gyro x residual voted                                  |
//! | 4   | `0x0000_0010` | `GYRO_Y`           | gyro y residual voted                                  |
//! | 5   | `0x0000_0020` | `GYRO_Z`           | gyro z residual voted                                  |
//! | 8   | `0x0000_0100` | `MSE`              | a voting axis was over its MSE threshold               |
//! | 9   | `0x0000_0200` | `MAE`              | a voting axis was over its MAE threshold               |
//! | 12  | `0x0000_1000` | `TILT`             | tilt margin within a configured margin                 |
//! | 13  | `0x0000_2000` | `STABILITY`        | force-angle margin (inertial loads) within a margin    |
//! | 16  | `0x0001_0000` | `NON_FINITE`       | NaN/Inf sample rejected                                |
//! | 17  | `0x0002_0000` | `STUCK_AXIS`       | an axis repeated one value too long                    |
//! | 18  | `0x0004_0000` | `SATURATED`        | a value at the sensor's range                          |
//! | 19  | `0x0008_0000` | `SEQUENCE_GAP`     | samples lost (sequence/time gap, restart)              |
//! | 20  | `0x0010_0000` | `TIME_ORDER`       | time went back or duplicate sample (rejected)          |
//! | 21  | `0x0020_0000` | `STALE_INPUT`      | no accepted sample within the stale deadline           |
//! | 22  | `0x0040_0000` | `STAMP_AHEAD`      | a stamp ran ahead of the host clock's elapsed time (rejected) |
//! | 23  | `0x0080_0000` | `FOREIGN_SOURCE`   | a sample from another publisher than the pinned IMU driver (set by the tick) |
//! | 24  | `0x0100_0000` | `OVERRUN`          | consecutive tick overruns                              |
//! | 25  | `0x0200_0000` | `WINDOW_REFILLING` | forecaster window refilling, detector blind (EmergencyStop after `detector.max_blind_ms`) |
//! | 26  | `0x0400_0000` | `IMU_RATE`         | the rate measured from the stamps is off the configured rate |
//! | 27  | `0x0800_0000` | `LATCH_STORE`      | the durable latch store cannot be trusted (set by the supervisor) |
//! | 28  | `0x1000_0000` | `RESTART`          | the restart interlock: the last run did not end cleanly (set by the supervisor) |
//! | 29  | `0x2000_0000` | `STOP_INEFFECTIVE` | a stop that did not bring the rover to rest: the IMU still shows motion after the stopping time plus a margin |
//!
//! [`Decision::cause`] holds the flags that raised (or joined) the current level;
//! [`Decision::active`] every flag raised on the tick, including those mapped to Nominal and
//! the axes over their plain threshold.
//!
//! # Configuration keys
//!
//! TOML via [`PolicyConfig::load`] (a regular file of at most [`POLICY_MAX_BYTES`]) or
//! [`PolicyConfig::parse`] (or [`PolicyConfig::from_toml_str`], which drops the report). A safety policy is complete: a file names every key below, or starts with
//! `extends = "defaults"` and then the keys it leaves out take their defaults and are listed
//! in [`LoadedPolicy::defaulted`] (a truncated file is refused with
//! [`ConfigError::MissingKeys`], never silently completed). Unknown keys are refused
//! ([`ConfigError::UnknownKey`]), arrays must have their length ([`ConfigError::ArrayLength`]),
//! out-of-range values give [`ConfigError::OutOfRange`] naming the key, the value and the
//! allowed range. A policy under which no tip-over source can stop
//! ([`PolicyConfig::can_stop_for_tip_over`]) is refused ([`ConfigError::NoTipOverStop`])
//! unless `allow_no_stop = true`, and then loads with [`PolicyWarning::NoTipOverStop`] for the
//! caller to log. [`PolicyConfig::to_toml_string`] is the effective policy as a complete file
//! and [`PolicyConfig::effective_hash`] its FNV-1a 64 hash, to print when it takes effect.
//! `policy.default.toml` beside this crate's `Cargo.toml` is the commented
//! defaults. They are the measured policy (`models/policy_sim.toml`, chosen on the simulated
//! training splits; a test keeps the two equal); *re-tune* marks a default not yet measured;
//! *rover* marks a property of the rover, which a rover profile gives (`tipguard-profile`;
//! the defaults are the AsguardIV-like simulated rover's).
//!
//! | key | unit | default | allowed | reason |
//! |-----|------|---------|---------|--------|
//! | `allow_no_stop` | bool | false | | accept a policy that cannot stop for a tip-over (it then warns) |
//! | `sample_guard.stale_after_ms` | ms | 50 | [1e-3, 3.6e6] | 5 periods at 100 Hz. A loaded 2-core VM may need 200 for end-to-end tests; keep 50 on the rover |
//! | `sample_guard.stale_latches` | bool | false | | a stall is a protective stop held until a clean window follows it; a latch would make every transient stall an operator reset |
//! | `sample_guard.max_interval_ms` | ms | 25 | [1e-3, 3.6e6] | 2.5 periods at 100 Hz: one sample lost inside the driver |
//! | `sample_guard.rate_tolerance` | 1 | 0.1 | [0.01, 1] | 10 % off the configured rate: a driver at 50 or 200 Hz for 100 Hz, not clock drift (ppm) |
//! | `sample_guard.rate_window_ms` | ms | 1000 | [100, 6e4] | about a second: long enough for a FIFO's bursts to average out |
//! | `sample_guard.rate_level` | level | `emergency_stop` | any | the detector, the stale deadline and the gap check all assume the configured rate |
//! | `sample_guard.accel_range_mps2` | m/s^2 | 156.9 | [1e-3, 1e5] | +-16 g full scale (*rover*: the IMU's setting) |
//! | `sample_guard.gyro_range_radps` | rad/s | 34.9 | [1e-3, 1e4] | +-2000 deg/s full scale (*rover*) |
//! | `sample_guard.saturation_fraction` | 1 | 0.99 | [1e-3, 1] | clipped values sit at full scale |
//! | `sample_guard.non_finite_fault_count` | samples | 3 | 1 to 1e6 | 30 ms of NaN/Inf is a dead sensor, not a glitch |
//! | `sample_guard.non_finite_level` | level | `emergency_stop` | any | blind sensor |
//! | `sample_guard.stuck_fault_count` | samples | 100 | 2 to 1e6 | 1 s: a live MEMS axis shows LSB noise even at rest (*re-tune* from logs) |
//! | `sample_guard.stuck_level` | level | `emergency_stop` | any | a dead axis blinds detector and tilt guard |
//! | `sample_guard.saturated_level` | level | `slow_down` | any | an impact beyond the sensor's range |
//! | `sample_guard.sequence_gap_level` | level | `warning` | any | lost samples; the refill level applies too |
//! | `sample_guard.time_order_level` | level | `warning` | any | the sample is only dropped |
//! | `sample_guard.resync_after` | samples | 10 | 2 to 1e6 | a clock jump or one corrupted stamp must not reject the stream forever; by 100 ms the stale deadline has stopped the rover |
//! | `detector.mode` | - | `either` | `mse`, `mae`, `either`, `both` | conservative union of the paper's detectors (*re-tune*) |
//! | `detector.mse_threshold` | (norm. units)^2, 6 axes | 0.04 0.04 0.04 0.02 0.05 0.04 | each [1e-6, 1e6] | the paper's (*re-tune* with the trained model) |
//! | `detector.mae_threshold` | norm. units, 6 axes | 0.25 x6 | each [1e-6, 1e6] | the paper's (*re-tune*) |
//! | `detector.release_ratio` | 1 | 0.8 | [1e-3, 1] | hysteresis against chatter at threshold |
//! | `detector.refill_level` | level | `warning` | any | blind for 300 ms; the tilt guard still guards (*re-tune*) |
//! | `detector.max_blind_ms` | ms | 2000 | 100 to 3.6e6 | red team: a NaN or lost sample every few samples kept the detector blind for ever; about 7 refills of the paper's model at 100 Hz, then EmergencyStop (`WINDOW_REFILLING`) |
//! | `detector.forecast_every` | samples | 1 | 1 to 100 | forecast at every sample; k > 1 runs the LSTM on every k-th (a slow computer's budget; BENCHMARKS.md has its cost in lead time) |
//! | `detector.warning.enabled` | bool | true | | |
//! | `detector.warning.k_axes` | axes | 1 | 1 to 6 | any axis may warn |
//! | `detector.warning.n_ticks` | forecasts | 12 | 1 to `m_ticks` | measured on the simulated training split (`models/policy_sim.toml`): the 2-of-3 ladder gave 417 false Warnings/h |
//! | `detector.warning.m_ticks` | forecasts | 20 | 1 to 64 | 200 ms at 100 Hz |
//! | `detector.warning.severity` | 1 | 3.0 | [1e-3, 1e6] | measured (as above) |
//! | `detector.slow_down.enabled` | bool | true | | |
//! | `detector.slow_down.k_axes` | axes | 2 | 1 to 6 | two axes agree |
//! | `detector.slow_down.n_ticks` | forecasts | 12 | 1 to `m_ticks` | measured (as above) |
//! | `detector.slow_down.m_ticks` | forecasts | 20 | 1 to 64 | |
//! | `detector.slow_down.severity` | 1 | 5.0 | [1e-3, 1e6] | measured: 0 false SlowDowns/h on the training split |
//! | `detector.emergency_stop.enabled` | bool | true | | |
//! | `detector.emergency_stop.k_axes` | axes | 2 | 1 to 6 | a tip-over moves rates and forces together; one noisy axis never stops |
//! | `detector.emergency_stop.n_ticks` | forecasts | 12 | 1 to `m_ticks` | measured (as above) |
//! | `detector.emergency_stop.m_ticks` | forecasts | 20 | 1 to 64 | |
//! | `detector.emergency_stop.severity` | 1 | 5.0 | [1e-3, 1e6] | clearly beyond the training tail; the crate's earlier 3 axes at 1.5 gave 10 false stops/h |
//! | `tilt.enabled` | bool | true | | |
//! | `tilt.track_m` | m | 0.50 | [1e-3, 100] | placeholder (*rover*) |
//! | `tilt.wheelbase_m` | m | 0.60 | [1e-3, 100] | placeholder (*rover*) |
//! | `tilt.com_height_m` | m | 0.30 | [1e-3, 100] | placeholder (*rover*, the AsguardIV-like profile's): tip angles 39.8 deg sideways, 45 deg fore/aft |
//! | `tilt.com_forward_m` | m | 0.0 | abs < wheelbase/2 | centred (*rover*) |
//! | `tilt.com_left_m` | m | 0.0 | abs < track/2 | centred (*rover*) |
//! | `tilt.imu_rotation_rpy_deg` | deg | 0, 0, 0 | each [-360, 360] | the IMU's mount: sensor frame in the body frame, body = Rz Ry Rx sensor; both physical guards turn each sample by it (*rover*) |
//! | `tilt.tip_angle_uncertainty_deg` | deg | 0 | [0, 20] | each tip angle is judged less this: a tilt-table measurement's two-sigma uncertainty (`tipguard geometry`; *rover*) |
//! | `tilt.filter_time_constant_ms` | ms | 200 | [1e-3, 60000] | rejects jolts shorter than ~100 ms |
//! | `tilt.use_gyro` | bool | true | | follows real rotation without the low-pass lag |
//! | `tilt.warning_margin_deg` | deg | 20 | (0, smallest tip angle] | |
//! | `tilt.slow_down_margin_deg` | deg | 11 | (0, warning] | measured (`tune_tilt`, training split): 14 gave 10.4 false SlowDowns/h, 11 gives 5.2 |
//! | `tilt.emergency_stop_margin_deg` | deg | 10 | [0, slow_down] | measured: the simulator's own risk limit; 8 stopped 0.9 s later at the same 0 false stops/h |
//! | `tilt.hysteresis_deg` | deg | 2 | [0, 45] | above the undulation's noise after filtering |
//! | `tilt.lookahead_ms` | ms | 0 (off) | [0, 10000] | judge `min(m, m + T dm/dt)`; measured on the simulated rover it bought lead only at many more false alarms |
//! | `tilt.rate_time_constant_ms` | ms | 300 | [1e-3, 60000] | low-pass of `dm/dt` against the gait's undulation |
//! | `stability.enabled` | bool | false | | off until the rover's geometry is set (*rover*) |
//! | `stability.filter_time_constant_ms` | ms | 200 | [1e-3, 60000] | measured: at 100 ms it stops for spoke and rock impacts |
//! | `stability.use_gyro` | bool | true | | the angular term (moment of the angular acceleration) |
//! | `stability.mass_kg` | kg | 12 | [1e-3, 1e6] | the AsguardIV-like rover (*rover*) |
//! | `stability.inertia_kgm2` | kg m^2 | 0.34, 0.70, 0.92 | each [1e-6, 1e6] | its chassis box and wheels (*rover*) |
//! | `stability.warning_margin_deg` | deg | 20 | (0, smallest tip angle) | as the tilt guard's |
//! | `stability.slow_down_margin_deg` | deg | 11 | (0, warning] | as the tilt guard's |
//! | `stability.emergency_stop_margin_deg` | deg | 8 | [0, slow_down] | |
//! | `stability.hysteresis_deg` | deg | 2 | [0, 45] | |
//! | `stop_check.enabled` | bool | true | | a stop the IMU shows not followed is EmergencyStop `STOP_INEFFECTIVE`, latched |
//! | `stop_check.stopping_time_ms` | ms | 550 | [0, 3.6e6] | the rover's stopping model: actuation delay + top speed / braking deceleration; the AsguardIV-like profile's (*rover*) |
//! | `stop_check.margin_ms` | ms | 1000 | [0, 3.6e6] | measured (`stop_check` example, training split): added before motion is judged, for the settling and the score's decay; 500 ms named most stops that held (*re-tune*) |
//! | `stop_check.gyro_rest_radps` | rad/s | 0.05 | [1e-3, 100] | 2.9 deg/s, above a MEMS gyro's bias (*re-tune*) |
//! | `stop_check.accel_rest_mps2` | m/s^2 | 0.3 | [1e-3, 1000] | the specific force's departure from its slow mean: rolling over ground shakes more (*re-tune*) |
//! | `stop_check.mean_time_constant_ms` | ms | 150 | [1e-3, 60000] | the slow mean: a tilt the stop left behind fades within the margin |
//! | `stop_check.filter_time_constant_ms` | ms | 100 | [1e-3, 60000] | the motion score's low-pass: one knock is not motion |
//! | `fusion.learned_stop_needs_tilt` | level | `warning` | any | the learned detector's stop counts as SlowDown while the physical guards (tilt, stability) request less: measured, its only false stops on held-out normal driving were on level ground |
//! | `fusion.agreement_stop_level` | level | `nominal` (off) | any | learned detector and a physical guard both at this level or above: EmergencyStop |
//! | `escalation.slow_down_speed_scale` | 1 | 0.5 | [0, 1] | a quarter of the kinetic energy |
//! | `escalation.warning_hold_ms` | ms | 1000 | [0, 3.6e6] | no chatter between speeds (*re-tune*) |
//! | `escalation.slow_down_hold_ms` | ms | 2000 | [0, 3.6e6] | (*re-tune*) |
//! | `overrun.warning_after` | ticks | 1 | 0 (off) or more | |
//! | `overrun.slow_down_after` | ticks | 3 | 0 or >= warning | |
//! | `overrun.emergency_stop_after` | ticks | 5 | 0 or >= slow_down | 5 late ticks at 100 Hz are as old as the stale deadline |
//!
//! A key that must be positive has a smallest value (1e-3, 1e-6 for thresholds) rather than
//! `> 0`: 1e-300 is positive but 0 in f32 or in nanoseconds, so a severity or threshold of
//! 1e-300 made every axis vote on every tick and a deadline of 1e-300 ms was always stale.
//!
//! Stale input is always an EmergencyStop; that is not configurable.

#![forbid(unsafe_code)]
mod checks;
mod config;
mod debounce;
mod detector;
mod escalation;
mod mount;
mod policy;
mod residual;
mod sample_guard;
mod stability;
mod stop_check;
#[cfg(any(test, feature = "testing"))]
pub mod testing;
mod tilt;
mod units;

pub use checks::ConfigError;
pub use config::{
    EXTENDS_DEFAULTS, EXTENDS_KEY, FusionConfig, GEOMETRY_KEYS, LoadPolicyError, LoadedPolicy,
    OverrunConfig, POLICY_MAX_BYTES, PolicyConfig, PolicyWarning,
};
pub use debounce::{DebounceConfig, Debouncer, MAX_WINDOW_TICKS};
pub use detector::{
    Detector, DetectorConfig, DetectorMode, PAPER_MAE_THRESHOLD, PAPER_MSE_THRESHOLD,
};
pub use escalation::{Escalation, EscalationConfig, Request, ResetError};
pub use mount::ImuMount;
pub use policy::{Decision, ForecastShape, Policy, PolicyInput};
pub use residual::{Residual, ResidualScorer, ScoreError, ScorerBuildError};
pub use sample_guard::{MIN_INTERVAL_PERIODS, SampleGuard, SampleGuardConfig, SampleVerdict};
pub use stability::{StabilityConfig, StabilityGuard, StabilityReading};
pub use stop_check::{MotionGuard, MotionReading, StopCheckConfig};
pub use tilt::{STANDARD_GRAVITY_MPS2, TiltConfig, TiltGuard, TiltReading, TipAngles};
// The policies decide in the wire contract's terms (`tipguard-wire`): its axis order, level
// ladder and cause table, imported from there by every user (one import path per type).
use tipguard_wire::{AXES, Cause, ImuSample, Level};
