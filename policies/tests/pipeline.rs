//! The whole tick as the supervisor runs it (sample guard -> forecaster -> residual scorer ->
//! tilt guard -> policy), on synthetic drives with a stand-in forecaster that knows the future:
//! its residual is zero unless a test corrupts it. Checks the stages agree with each other and
//! that record A == record B == replay(A).

use tipguard_policies::*;
use tipguard_wire::{AXES, Cause, ImuSample, Level};

const PERIOD_NS: u64 = 10_000_000;
const G: f32 = 9.81;
const SHAPE: ForecastShape = ForecastShape::PAPER;

/// Normalisation the model file would carry: (v - mean) / std.
const MEAN: [f32; AXES] = [0.0, 0.0, G, 0.0, 0.0, 0.0];
const STD: [f32; AXES] = [1.0, 1.0, 1.0, 0.5, 0.5, 0.5];

fn normalise(values: &[f32; AXES]) -> [f32; AXES] {
    let mut out = [0.0; AXES];
    for axis in 0..AXES {
        out[axis] = (values[axis] - MEAN[axis]) / STD[axis];
    }
    out
}

/// Deterministic noise (xorshift), uniform in [-1, 1).
struct Noise(u64);

impl Noise {
    fn next(&mut self) -> f32 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        ((self.0 >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// A drive on flat ground: spoke undulation in pitch (+-2 deg at 1 Hz, with the matching pitch
/// rate) and sensor noise, `n` samples at 100 Hz.
fn drive(n: usize) -> Vec<ImuSample> {
    let mut noise = Noise(0x9E37_79B9_7F4A_7C15);
    (0..n)
        .map(|i| {
            let t = i as f32 * 0.01;
            let w = std::f32::consts::TAU;
            let pitch = 2f32.to_radians() * (w * t).sin();
            let pitch_rate = 2f32.to_radians() * w * (w * t).cos();
            let n = |scale: f32, noise: &mut Noise| scale * noise.next();
            ImuSample {
                seq: i as u64,
                stamp_ns: 1_000_000_000 + i as u64 * PERIOD_NS,
                values: [
                    -G * pitch.sin() + n(0.05, &mut noise),
                    n(0.05, &mut noise),
                    G * pitch.cos() + n(0.05, &mut noise),
                    n(0.005, &mut noise),
                    pitch_rate + n(0.005, &mut noise),
                    n(0.005, &mut noise),
                ],
            }
        })
        .collect()
}

/// The supervisor's tick with a stand-in forecaster.
struct Pipeline {
    guard: SampleGuard,
    scorer: ResidualScorer,
    tilt: TiltGuard,
    policy: Policy,
    window_fill: usize,
    forecast: Vec<f32>,
}

impl Pipeline {
    fn new(config: &PolicyConfig) -> Pipeline {
        Pipeline {
            guard: SampleGuard::new(&config.sample_guard),
            scorer: ResidualScorer::from_config(&config.detector, SHAPE.output_len).unwrap(),
            tilt: TiltGuard::new(&config.tilt),
            policy: Policy::new(config, SHAPE).unwrap(),
            window_fill: 0,
            forecast: vec![0.0; SHAPE.output_len * AXES],
        }
    }

    /// One tick on `stream[index]`: the forecaster predicts the true next samples plus `bias`.
    fn tick(&mut self, stream: &[ImuSample], index: usize, bias: [f32; AXES]) -> PolicyInput {
        let raw = stream[index];
        let verdict = self.guard.check(&raw, raw.stamp_ns);
        if verdict.reset_window {
            self.window_fill = 0;
            self.scorer.reset();
        }
        let (mut residual, mut tilt) = (None, None);
        if verdict.accepted {
            let x = normalise(&raw.values);
            self.window_fill += 1;
            let issued = if self.window_fill >= SHAPE.input_len {
                for (j, row) in self.forecast.chunks_exact_mut(AXES).enumerate() {
                    let future = stream[(index + 1 + j).min(stream.len() - 1)];
                    let truth = normalise(&future.values);
                    for axis in 0..AXES {
                        row[axis] = truth[axis] + bias[axis];
                    }
                }
                Some(&self.forecast[..])
            } else {
                None
            };
            residual = self.scorer.push(raw.seq, &x, issued).unwrap();
            tilt = Some(
                self.tilt
                    .update(raw.stamp_ns, raw.accel_mps2(), raw.gyro_radps()),
            );
        }
        PolicyInput {
            now_ns: raw.stamp_ns,
            seq: raw.seq,
            verdict,
            residual,
            tilt,
            stability: None,
            motion: None,
            overruns: 0,
        }
    }

    /// Run the whole stream, returning every input and decision.
    fn run(
        &mut self,
        stream: &[ImuSample],
        bias: impl Fn(usize) -> [f32; AXES],
    ) -> Vec<(PolicyInput, Decision)> {
        (0..stream.len())
            .map(|i| {
                let input = self.tick(stream, i, bias(i));
                (input, self.policy.step(&input))
            })
            .collect()
    }
}

fn no_bias(_: usize) -> [f32; AXES] {
    [0.0; AXES]
}

#[test]
fn quiet_drive_is_nominal_after_startup() {
    let stream = drive(3000);
    let record =
        Pipeline::new(&tipguard_policies::testing::mechanics_policy()).run(&stream, no_bias);
    // Blind for 30 samples, then the refill Warning holds 1 s.
    assert_eq!(record[0].1.level, Level::Warning);
    assert_eq!(record[29].1.samples_until_judged, 0);
    for (input, decision) in &record[130..] {
        assert_eq!(
            decision.level,
            Level::Nominal,
            "seq {}: {decision:?}",
            input.seq
        );
        assert!(input.residual.is_some());
        let tilt = input.tilt.unwrap();
        assert!(tilt.pitch_rad.abs() < 3f32.to_radians(), "{tilt:?}");
    }
}

#[test]
fn record_a_equals_record_b_equals_replay_of_a() {
    let stream = drive(1500);
    let bias = |i: usize| {
        // A forecast failure on three axes for a while, to exercise the escalation.
        if (700..720).contains(&i) {
            [0.5, 0.5, 0.0, 0.5, 0.0, 0.0]
        } else {
            [0.0; AXES]
        }
    };
    let a = Pipeline::new(&tipguard_policies::testing::mechanics_policy()).run(&stream, bias);
    let b = Pipeline::new(&tipguard_policies::testing::mechanics_policy()).run(&stream, bias);
    assert_eq!(a, b);
    let mut replay = Policy::new(&tipguard_policies::testing::mechanics_policy(), SHAPE).unwrap();
    for (input, decision) in &a {
        assert_eq!(&replay.step(input), decision);
    }
    assert!(a.iter().any(|(_, d)| d.level == Level::EmergencyStop));
}

#[test]
fn a_forecast_failure_on_three_axes_stops_within_its_debounce() {
    let stream = drive(1000);
    let onset = 500;
    let record = Pipeline::new(&tipguard_policies::testing::mechanics_policy()).run(&stream, |i| {
        // Forecasts issued from `onset` on are wrong by 0.5 (MAE ratio 2) on three axes.
        if i >= onset {
            [0.0, 0.5, 0.5, 0.0, 0.0, 0.5]
        } else {
            [0.0; AXES]
        }
    });
    let stop = record
        .iter()
        .position(|(_, d)| d.level == Level::EmergencyStop)
        .unwrap();
    // The first wrong forecast completes at onset + 5; three counted forecasts later: + 2.
    assert_eq!(stop, onset + SHAPE.output_len + 2);
    let decision = record[stop].1;
    assert_eq!(decision.cause_seq, stop as u64);
    assert_eq!(
        decision.cause & Cause::AXES_MASK,
        Cause::ACCEL_Y | Cause::ACCEL_Z | Cause::GYRO_Z
    );
    assert!(decision.cause.contains(Cause::MAE | Cause::MSE));
    assert!(
        record[stop..]
            .iter()
            .all(|(_, d)| d.level == Level::EmergencyStop)
    );
}

#[test]
fn a_gap_refills_the_window_before_the_detector_judges_again() {
    let mut stream = drive(800);
    stream.drain(300..303); // seq 300, 301, 302 lost
    let record =
        Pipeline::new(&tipguard_policies::testing::mechanics_policy()).run(&stream, no_bias);
    let gap = record.iter().position(|(i, _)| i.seq == 303).unwrap();
    let (input, decision) = record[gap];
    assert!(input.verdict.reset_window);
    assert!(decision.reset_window);
    assert_eq!(decision.level, Level::Warning);
    assert_eq!(
        decision.cause,
        Cause::SEQUENCE_GAP | Cause::WINDOW_REFILLING
    );
    for k in 0..30 {
        let (input, decision) = record[gap + k];
        assert_eq!(
            decision.samples_until_judged as usize,
            (29 - k).max(if k < 29 { 1 } else { 0 }),
            "seq {}",
            input.seq
        );
        if k < 29 {
            assert!(decision.active.contains(Cause::WINDOW_REFILLING));
        }
    }
    assert!(!record[gap + 29].1.active.contains(Cause::WINDOW_REFILLING));
    // Back to Nominal one hold after the refill.
    assert_eq!(record[gap + 29 + 100].1.level, Level::Nominal);
}

#[test]
fn a_nan_burst_stops_and_a_reset_recovers_through_the_holds() {
    let mut stream = drive(1200);
    for sample in &mut stream[400..403] {
        sample.values[4] = f32::NAN;
    }
    let mut pipeline = Pipeline::new(&tipguard_policies::testing::mechanics_policy());
    let mut decisions = Vec::new();
    for i in 0..stream.len() {
        let input = pipeline.tick(&stream, i, [0.0; AXES]);
        decisions.push(pipeline.policy.step(&input));
        if i == 402 {
            assert_eq!(
                pipeline.policy.reset(stream[i].stamp_ns),
                Err(ResetError::CausePersists {
                    cause: Cause::NON_FINITE
                })
            );
        }
        if i == 450 {
            let d = pipeline.policy.reset(stream[i].stamp_ns).unwrap();
            assert_eq!(d.level, Level::SlowDown);
        }
    }
    assert_eq!(
        decisions[401].level,
        Level::Warning,
        "two NaNs: rejected, refill"
    );
    assert_eq!(decisions[402].level, Level::EmergencyStop);
    assert_eq!(decisions[402].cause, Cause::NON_FINITE);
    assert_eq!(decisions[402].cause_seq, 402);
    assert_eq!(decisions[449].level, Level::EmergencyStop, "latched");
    // SlowDown 2 s from 450, Warning 1 s, then Nominal.
    assert_eq!(decisions[649].level, Level::SlowDown);
    assert_eq!(decisions[650].level, Level::Warning);
    assert_eq!(decisions[749].level, Level::Warning);
    assert_eq!(decisions[750].level, Level::Nominal);
}

#[test]
fn rolling_toward_the_tip_angle_escalates_in_order() {
    // Roll right at 10 deg/s from 0 to 40 deg (the default tip angle sideways is 45 deg).
    let rate = 10f32.to_radians();
    let stream: Vec<ImuSample> = drive(800)
        .into_iter()
        .enumerate()
        .map(|(i, mut sample)| {
            let t = (i as f32 * 0.01 - 2.0).clamp(0.0, 4.0);
            let roll = rate * t;
            let rolling = (0.0..4.0).contains(&(i as f32 * 0.01 - 2.0));
            sample.values[0] = 0.0;
            sample.values[1] = G * roll.sin() + sample.values[1] * 0.1;
            sample.values[2] = G * roll.cos();
            sample.values[3] = if rolling { rate } else { 0.0 } + sample.values[3] * 0.1;
            sample.values[4] = sample.values[3] * 0.5;
            sample
        })
        .collect();
    let mut config = tipguard_policies::testing::mechanics_policy();
    // Only the tilt guard is under test: the stand-in forecaster cannot follow this roll.
    config.detector.warning.enabled = false;
    config.detector.slow_down.enabled = false;
    config.detector.emergency_stop.enabled = false;
    let record = Pipeline::new(&config).run(&stream, no_bias);
    let first = |level: Level| {
        record
            .iter()
            .position(|(i, d)| d.level >= level && i.tilt.is_some_and(|t| t.level >= level))
            .unwrap()
    };
    let (warning, slow_down, stop) = (
        first(Level::Warning),
        first(Level::SlowDown),
        first(Level::EmergencyStop),
    );
    assert!(warning < slow_down && slow_down < stop);
    let roll_deg = |index: usize| record[index].0.tilt.unwrap().roll_rad.to_degrees();
    // Entry margins 20, 14, 8 deg from 45: roll 25, 31, 37 deg.
    assert!(
        (roll_deg(warning) - 25.0).abs() < 0.3,
        "{}",
        roll_deg(warning)
    );
    assert!((roll_deg(slow_down) - 31.0).abs() < 0.3);
    assert!((roll_deg(stop) - 37.0).abs() < 0.3);
    assert!(record[stop].1.cause.contains(Cause::TILT));
    // The gyro keeps the estimate close behind the true roll: lag under 2 deg.
    let true_roll_deg = |index: usize| (index as f32 * 0.01 - 2.0) * 10.0;
    assert!(true_roll_deg(warning) - roll_deg(warning) < 2.0);
}

#[test]
fn a_stuck_axis_stops() {
    let mut stream = drive(600);
    for sample in &mut stream[200..] {
        sample.values[5] = 0.0123;
    }
    let record =
        Pipeline::new(&tipguard_policies::testing::mechanics_policy()).run(&stream, no_bias);
    let stop = record
        .iter()
        .position(|(_, d)| d.level == Level::EmergencyStop)
        .unwrap();
    assert_eq!(stop, 299, "100 identical values");
    assert_eq!(record[stop].1.cause, Cause::STUCK_AXIS);
    assert_eq!(record[stop].0.verdict.stuck_axes, 1 << 5);
}

#[test]
fn silence_is_a_stop() {
    let stream = drive(300);
    let mut pipeline = Pipeline::new(&tipguard_policies::testing::mechanics_policy());
    pipeline.run(&stream, no_bias);
    let last_ns = stream.last().unwrap().stamp_ns;
    let d = pipeline.policy.check_deadline(last_ns + 20_000_000);
    assert!(d.level < Level::EmergencyStop);
    let d = pipeline.policy.check_deadline(last_ns + 60_000_000);
    assert_eq!(d.level, Level::EmergencyStop);
    assert_eq!(d.cause, Cause::STALE_INPUT);
    assert_eq!(d.cause_seq, 299);
}

#[test]
fn a_recorded_run_replays_from_its_serialised_inputs() {
    let stream = drive(400);
    let record = Pipeline::new(&tipguard_policies::testing::mechanics_policy()).run(&stream, |i| {
        if (200..210).contains(&i) {
            [0.4, 0.0, 0.4, 0.0, 0.4, 0.0]
        } else {
            [0.0; AXES]
        }
    });
    let lines: Vec<String> = record
        .iter()
        .map(|(input, _)| serde_json::to_string(input).unwrap())
        .collect();
    let mut replay = Policy::new(&tipguard_policies::testing::mechanics_policy(), SHAPE).unwrap();
    for (line, (_, decision)) in lines.iter().zip(&record) {
        let input: PolicyInput = serde_json::from_str(line).unwrap();
        assert_eq!(&replay.step(&input), decision);
    }
    let decision = serde_json::to_string(&record[205].1).unwrap();
    assert_eq!(
        serde_json::from_str::<Decision>(&decision).unwrap(),
        record[205].1
    );
    // The cause travels as its stable u32 bits; reserved bits are refused.
    assert_eq!(serde_json::to_string(&Cause::TILT).unwrap(), "4096");
    assert!(serde_json::from_str::<Cause>("64").is_err());
}
