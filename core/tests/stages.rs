//! The tick's stages judged through [`Tick`] itself, as the supervisor runs it (decide first,
//! forecast after), with a forecaster whose forecast is known: a model of zero weights
//! forecasts its normalisation mean (`h` stays 0, so the output is the dense layer's bias, 0),
//! so every residual is the normalised sample itself and a test sets it by moving the sample.
//! The stages agree with each other (sample guard, residual scorer, tilt guard, policy), and
//! the policy replays the tick from its recorded inputs.

use tipguard_core::{NoClock, Tick, TickOutput, policy_for_model};
use tipguard_lstm_kernel::ModelFile;
use tipguard_lstm_kernel::testing::golden_model_json;
use tipguard_policies::testing::{event_stream, mechanics_policy};
use tipguard_policies::{Policy, PolicyConfig, PolicyInput};
use tipguard_wire::{AXES, Cause, ImuSample, Level};

const G: f32 = 9.81;
/// The normalisation the constant model carries: (v - mean) / std.
const MEAN: [f32; AXES] = [0.0, 0.0, G, 0.0, 0.0, 0.0];
const STD: [f32; AXES] = [1.0, 1.0, 1.0, 0.5, 0.5, 0.5];
/// Window (25) plus horizon (5): the first residual completes at the 30th accepted sample.
const FIRST_JUDGED: usize = 29;

/// The paper's shape (19 units, 25 in, 5 out) with every weight and bias zero.
fn constant_model() -> ModelFile {
    fn zero(value: &mut serde_json::Value) {
        match value {
            serde_json::Value::Number(_) => *value = 0.0.into(),
            serde_json::Value::Array(items) => items.iter_mut().for_each(zero),
            serde_json::Value::Object(fields) => fields.values_mut().for_each(zero),
            _ => {}
        }
    }
    let mut doc: serde_json::Value = serde_json::from_str(&golden_model_json()).unwrap();
    for part in ["encoder", "decoder", "dense"] {
        zero(&mut doc[part]);
    }
    doc["normalisation"]["mean"] = serde_json::json!(MEAN);
    doc["normalisation"]["std"] = serde_json::json!(STD);
    ModelFile::from_json_str(&doc.to_string()).unwrap()
}

/// The mechanics policy (a fast detector ladder, the 45 deg tip angle, margins 20, 14 and
/// 8 deg), its thresholds MAE 0.1 and MSE 0.01 on every axis: at rest (noise of 0.01) every
/// ratio is below 0.1, and a forecast that misses one sample of five by 1.0 is at 2x and 20x.
fn config() -> PolicyConfig {
    let mut config = mechanics_policy();
    config.detector.mae_threshold = [0.1; AXES];
    config.detector.mse_threshold = [0.01; AXES];
    config
}

/// Every sample through the tick, the forecast made after each decision.
fn run(config: &PolicyConfig, samples: &[ImuSample]) -> Vec<TickOutput> {
    let mut tick = Tick::new(&constant_model(), config).unwrap();
    samples
        .iter()
        .map(|sample| {
            let out = tick.on_sample(sample, sample.stamp_ns, 0, &mut NoClock);
            tick.forecast_ahead(&mut NoClock);
            out
        })
        .collect()
}

#[test]
fn rest_is_nominal_once_the_window_fills_and_its_refill_warning_holds() {
    let record = run(&config(), &event_stream(3000, false));
    assert_eq!(record[0].decision.level, Level::Warning, "blind at first");
    assert!(record[FIRST_JUDGED - 1].residual.is_none());
    assert!(record[FIRST_JUDGED].residual.is_some());
    assert_eq!(record[FIRST_JUDGED].decision.samples_until_judged, 0);
    // The refill Warning holds 1 s (100 samples) after the first residual.
    for (seq, out) in record.iter().enumerate().skip(FIRST_JUDGED + 101) {
        assert_eq!(out.decision.level, Level::Nominal, "seq {seq}: {out:?}");
        let residual = out.residual.expect("a residual on every sample");
        assert!(residual.largest_ratio() < 0.2, "seq {seq}: {residual:?}");
        assert!(out.tilt.unwrap().roll_rad.abs() < 1f32.to_radians());
    }
}

#[test]
fn a_forecast_failure_on_three_axes_stops_within_its_debounce() {
    let onset = 500;
    let mut samples = event_stream(1000, false);
    // From `onset` on the rover's samples leave the forecast by 1.0 (normalised) on three
    // axes: accel y and z by 1 m/s^2 (a 5 deg lean, far inside the tilt margins), yaw rate by
    // 0.5 rad/s (which the tilt guard does not judge).
    for sample in &mut samples[onset..] {
        sample.values[1] += 1.0;
        sample.values[2] += 1.0;
        sample.values[5] += 0.5;
    }
    let record = run(&config(), &samples);
    let stop = record
        .iter()
        .position(|out| out.decision.level == Level::EmergencyStop)
        .unwrap();
    // The forecast issued at onset - 5 is the first with a moved sample in its horizon; it
    // completes at `onset`, on the tick that judges it (decide first). The stop needs three
    // such forecasts at 1.5x (3 of 5): those completing at onset, onset + 1 and onset + 2.
    assert_eq!(stop, onset + 2);
    let decision = record[stop].decision;
    assert_eq!(decision.cause_seq, stop as u64);
    assert_eq!(
        decision.cause & Cause::AXES_MASK,
        Cause::ACCEL_Y | Cause::ACCEL_Z | Cause::GYRO_Z
    );
    assert!(decision.cause.contains(Cause::MAE | Cause::MSE));
    assert!(
        !decision.cause.contains(Cause::TILT),
        "{:?}",
        decision.cause
    );
    assert!(
        record[stop..]
            .iter()
            .all(|out| out.decision.level == Level::EmergencyStop),
        "the stop latches"
    );
}

#[test]
fn a_gap_refills_the_window_before_the_detector_judges_again() {
    let mut samples = event_stream(800, false);
    samples.drain(300..303); // seq 300, 301, 302 lost
    let record = run(&config(), &samples);
    let gap = samples.iter().position(|s| s.seq == 303).unwrap();
    let out = record[gap];
    assert!(out.verdict.reset_window);
    assert!(out.decision.reset_window);
    assert_eq!(out.decision.level, Level::Warning);
    assert_eq!(
        out.decision.cause,
        Cause::SEQUENCE_GAP | Cause::WINDOW_REFILLING
    );
    for k in 0..=FIRST_JUDGED {
        let decision = record[gap + k].decision;
        assert_eq!(
            decision.samples_until_judged as usize,
            (FIRST_JUDGED - k).max(usize::from(k < FIRST_JUDGED)),
            "seq {}",
            samples[gap + k].seq
        );
        assert_eq!(record[gap + k].residual.is_some(), k == FIRST_JUDGED);
        assert_eq!(
            decision.active.contains(Cause::WINDOW_REFILLING),
            k < FIRST_JUDGED
        );
    }
    // Back to Nominal one hold after the refill.
    assert_eq!(
        record[gap + FIRST_JUDGED + 100].decision.level,
        Level::Nominal
    );
}

#[test]
fn a_stuck_axis_stops() {
    let mut samples = event_stream(600, false);
    for sample in &mut samples[200..] {
        sample.values[5] = 0.0123;
    }
    let record = run(&config(), &samples);
    let stop = record
        .iter()
        .position(|out| out.decision.level == Level::EmergencyStop)
        .unwrap();
    assert_eq!(stop, 299, "100 identical values");
    assert_eq!(record[stop].decision.cause, Cause::STUCK_AXIS);
    assert_eq!(record[stop].verdict.stuck_axes, 1 << 5);
}

#[test]
fn rolling_toward_the_tip_angle_escalates_in_order() {
    // Roll right at 10 deg/s from 0 to 40 deg (the mechanics policy's tip angle sideways is
    // 45 deg), from 2 s on.
    let rate = 10f32.to_radians();
    let rolling = |i: usize| (0.0..4.0).contains(&(i as f32 * 0.01 - 2.0));
    let samples: Vec<ImuSample> = event_stream(800, false)
        .into_iter()
        .enumerate()
        .map(|(i, mut sample)| {
            let roll = rate * (i as f32 * 0.01 - 2.0).clamp(0.0, 4.0);
            sample.values[1] += G * roll.sin();
            sample.values[2] += G * roll.cos() - G;
            sample.values[3] += if rolling(i) { rate } else { 0.0 };
            sample
        })
        .collect();
    let mut config = config();
    // Only the tilt guard is under test: the constant forecaster cannot follow this roll, and
    // the stability guard reads the same lean.
    config.detector.warning.enabled = false;
    config.detector.slow_down.enabled = false;
    config.detector.emergency_stop.enabled = false;
    config.stability.enabled = false;
    let record = run(&config, &samples);
    let first = |level: Level| {
        record
            .iter()
            .position(|out| {
                out.decision.level >= level && out.tilt.is_some_and(|t| t.level >= level)
            })
            .unwrap()
    };
    let (warning, slow_down, stop) = (
        first(Level::Warning),
        first(Level::SlowDown),
        first(Level::EmergencyStop),
    );
    assert!(warning < slow_down && slow_down < stop);
    let roll_deg = |index: usize| record[index].tilt.unwrap().roll_rad.to_degrees();
    // Entry margins 20, 14, 8 deg from 45: roll 25, 31, 37 deg.
    for (index, entry_deg) in [(warning, 25.0), (slow_down, 31.0), (stop, 37.0)] {
        assert!(
            (roll_deg(index) - entry_deg).abs() < 0.3,
            "sample {index}: roll {} deg, entry at {entry_deg}",
            roll_deg(index)
        );
    }
    assert!(record[stop].decision.cause.contains(Cause::TILT));
    // The gyro keeps the estimate close behind the true roll: lag under 2 deg.
    let true_roll_deg = |index: usize| (index as f32 * 0.01 - 2.0) * 10.0;
    assert!(true_roll_deg(warning) - roll_deg(warning) < 2.0);
}

/// The policy is a function of its inputs alone: the tick's every input, written as JSON and
/// read back, steps a fresh policy (built as the tick builds its own) to the same decisions,
/// bit for bit, through a detector stop.
#[test]
fn the_policy_replays_the_tick_from_its_recorded_inputs() {
    let mut samples = event_stream(400, false);
    for sample in &mut samples[200..210] {
        sample.values[0] += 1.0;
        sample.values[2] += 1.0;
        sample.values[4] += 0.5;
    }
    let config = config();
    let record = run(&config, &samples);
    assert!(
        record
            .iter()
            .any(|out| out.decision.level == Level::EmergencyStop)
    );
    let model = constant_model();
    let shape = Tick::new(&model, &config).unwrap().shape();
    let mut replay = Policy::new(&policy_for_model(&config, &model), shape).unwrap();
    for (sample, out) in samples.iter().zip(&record) {
        let input = PolicyInput {
            now_ns: out.now_ns,
            seq: sample.seq,
            verdict: out.verdict,
            residual: out.residual,
            tilt: out.tilt,
            stability: out.stability,
            motion: out.motion,
            overruns: 0,
        };
        let line = serde_json::to_string(&input).unwrap();
        let read: PolicyInput = serde_json::from_str(&line).unwrap();
        let decision = replay.step(&read);
        assert_eq!(decision, out.decision, "seq {}", sample.seq);
        assert_eq!(
            decision.speed_scale.to_bits(),
            out.decision.speed_scale.to_bits()
        );
    }
}
