//! Every detector over one trial, through the supervisor's own tick.

use tipguard_core::{Tick, run_offline};
use tipguard_evaluate::{
    LEARNED_ALONE, SHIPPED, STABILITY_GUARD_ALONE, ScoringConfig, TILT_GUARD_ALONE,
    policy_variants, run_trial, score_trial,
};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_trials::{Events, Label, Trial, TrialMeta};
use tipguard_wire::Level;

const G: f32 = 9.80665;
const DT_NS: u64 = 10_000_000;

fn model() -> ModelFile {
    tipguard_lstm_kernel::testing::golden_model()
}

/// 10 s level and at rest, then the rover rolls at 5 deg/s onto its side: gravity turns in
/// the body's y-z plane, and the gyro reads the roll rate. Labelled risk from 30 degrees,
/// tipped over from 45 (the default policy's static tip angle). A little deterministic noise
/// on every axis, as a real IMU has (the sample guard flags an axis stuck at one value).
fn rolling_trial() -> Trial {
    let n = 2_000;
    let noise = |i: usize, axis: usize| ((i * 7919 + axis * 104_729) % 997) as f32 / 997.0 - 0.5;
    let (mut stamps, mut samples, mut labels) = (Vec::new(), Vec::new(), Vec::new());
    for i in 0..n {
        let t = i as f32 * 0.01;
        let (roll, rate) = if t < 10.0 {
            (0.0f32, 0.0)
        } else {
            ((t - 10.0) * 5.0, 5f32.to_radians())
        };
        let r = roll.min(89.0).to_radians();
        stamps.push(i as u64 * DT_NS);
        let rate = if roll < 89.0 { rate } else { 0.0 };
        let clean = [0.0, G * r.sin(), G * r.cos(), rate, 0.0, 0.0];
        samples.push(std::array::from_fn(|a| {
            clean[a] + noise(i, a) * if a < 3 { 0.02 } else { 0.002 }
        }));
        labels.push(if roll >= 45.0 {
            Label::TippedOver
        } else if roll >= 30.0 {
            Label::TipOverRisk
        } else {
            Label::Normal
        });
    }
    Trial::new(
        TrialMeta::named("rolling"),
        stamps,
        samples,
        Some(labels),
        None,
    )
    .unwrap()
}

#[test]
fn the_shipped_timeline_is_the_supervisors_offline_run() {
    let (m, config, trial) = (model(), PolicyConfig::default(), rolling_trial());
    let (timelines, trace) = run_trial(&m, &config, &trial).unwrap();
    assert_eq!(timelines[0].detector, SHIPPED);
    let readings = tipguard_evaluate::imu_readings(&trial);
    let offline = run_offline(&mut Tick::new(&m, &config).unwrap(), &readings);
    let levels: Vec<Level> = offline.iter().map(|d| d.level).collect();
    assert_eq!(timelines[0].timeline.levels, levels);
    assert_eq!(trace.residuals.len(), trial.len());
    assert!(trace.residuals.iter().flatten().count() > 1_900);
}

#[test]
fn every_detector_gives_a_full_timeline_and_the_tilt_detectors_stop_before_tipping() {
    let (m, config, trial) = (
        model(),
        tipguard_policies::testing::mechanics_policy(),
        rolling_trial(),
    );
    let (timelines, _) = run_trial(&m, &config, &trial).unwrap();
    let names: Vec<&str> = timelines.iter().map(|t| t.detector.as_str()).collect();
    assert_eq!(&names[..3], [SHIPPED, TILT_GUARD_ALONE, LEARNED_ALONE]);
    assert_eq!(names.len(), 12, "{names:?}");
    let events = Events::from_trial(&trial).unwrap();
    for t in &timelines {
        assert_eq!(t.timeline.levels.len(), trial.len());
        let s = score_trial(
            &t.timeline,
            Some(&events),
            trial.labels(),
            trial.truth(),
            &ScoringConfig::default(),
        )
        .unwrap();
        assert_eq!(s.risks.len(), 1, "{}", t.detector);
        if t.detector == TILT_GUARD_ALONE
            || t.detector.contains("tilt")
            || t.detector.contains("crash")
        {
            // The stop angle is 45 - 8 = 37 degrees, reached at 17.4 s; the point of no return
            // (45 degrees) at 19 s. The gravity filter and the PX4 hold cost a little.
            let lead =
                s.risks[0].lead_s[2].unwrap_or_else(|| panic!("{} did not stop", t.detector));
            assert!(lead > 1.0 && lead < 1.7, "{}: lead {lead}", t.detector);
        }
    }
}

/// A minute of level driving with noise, unlabelled (as a BorealTC run).
fn quiet_trial(name: &str, seed: usize) -> Trial {
    let n = 6_000;
    let noise =
        |i: usize, axis: usize| (((i + seed) * 7919 + axis * 104_729) % 997) as f32 / 997.0 - 0.5;
    let stamps = (0..n as u64).map(|i| i * DT_NS).collect();
    let samples = (0..n)
        .map(|i| {
            let clean = [0.0, 0.0, G, 0.0, 0.0, 0.0];
            std::array::from_fn(|a| clean[a] + noise(i, a) * if a < 3 { 0.2 } else { 0.02 })
        })
        .collect();
    Trial::new(TrialMeta::named(name), stamps, samples, None, None).unwrap()
}

#[test]
fn an_evaluation_is_the_same_on_one_thread_and_on_two() {
    let trials = [
        rolling_trial(),
        quiet_trial("quiet_a", 1),
        quiet_trial("quiet_b", 2),
    ];
    let (m, config) = (model(), PolicyConfig::default());
    let one =
        tipguard_evaluate::evaluate(&m, &config, &trials, &ScoringConfig::default(), 1).unwrap();
    let two =
        tipguard_evaluate::evaluate(&m, &config, &trials, &ScoringConfig::default(), 2).unwrap();
    assert_eq!(one, two);
    assert_eq!(one.trials.len(), 3);
    assert_eq!(one.trials[1].trial, "quiet_a");
    assert!(!one.trials[1].labelled);
    assert_eq!(one.detectors[0].detector, SHIPPED);
    assert_eq!(one.detectors[0].summary.risk_episodes, 1);
    // Two unlabelled minutes plus the rolling trial's normal time before its guard zone.
    let hours = one.detectors[0].summary.normal_hours;
    assert!(hours > 2.0 / 60.0 && hours < 2.3 / 60.0, "{hours}");
}

#[test]
fn the_variants_equal_whole_ticks_built_with_their_configurations() {
    let m = model();
    let config = PolicyConfig::default();
    let variants = policy_variants(&config);
    for trial in [rolling_trial(), quiet_trial("quiet", 5)] {
        let (timelines, _) = run_trial(&m, &config, &trial).unwrap();
        let readings = tipguard_evaluate::imu_readings(&trial);
        for (k, (name, cfg)) in variants.iter().enumerate() {
            assert_eq!(timelines[k].detector, *name);
            let whole: Vec<Level> = run_offline(&mut Tick::new(&m, cfg).unwrap(), &readings)
                .iter()
                .map(|d| d.level)
                .collect();
            assert_eq!(timelines[k].timeline.levels, whole, "{name}");
        }
    }
}

#[test]
fn the_stability_guard_alone_stops_the_rolling_rover_and_is_off_in_the_shipped_policy() {
    let (m, config, trial) = (model(), PolicyConfig::default(), rolling_trial());
    assert!(!config.stability.enabled, "off unless a policy enables it");
    let (timelines, trace) = run_trial(&m, &config, &trial).unwrap();
    let alone = timelines
        .iter()
        .find(|t| t.detector == STABILITY_GUARD_ALONE)
        .unwrap();
    assert!(
        alone.timeline.levels.contains(&Level::EmergencyStop),
        "the force-angle margin of a rover rolling over reaches the stop margin"
    );
    // The trace carries an enabled guard's readings whatever the shipped policy says.
    assert!(
        trace
            .inputs
            .iter()
            .any(|i| i.stability.is_some_and(|r| r.level == Level::EmergencyStop))
    );
}

#[test]
fn the_shipped_simulator_policy_parses_and_has_the_simulated_rovers_tip_angles() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/policy_sim.toml"
    ))
    .unwrap();
    let config = PolicyConfig::from_toml_str(&text).unwrap();
    let tip = tipguard_policies::TipAngles::from_config(&config.tilt);
    assert!((tip.left_rad.to_degrees() - 39.8).abs() < 0.1, "{tip:?}");
    assert!((tip.forward_rad.to_degrees() - 45.0).abs() < 0.1, "{tip:?}");
}

#[test]
fn forecast_r2_from_the_ticks_residuals_equals_r2_of_the_forecasts_themselves() {
    use tipguard_evaluate::R2Stats;
    use tipguard_lstm_kernel::Forecaster;
    let (m, config, trial) = (model(), PolicyConfig::default(), rolling_trial());
    let (_, trace) = run_trial(&m, &config, &trial).unwrap();
    let stats = R2Stats::of_trial(&trace, &trial, &m).score().unwrap();

    // The direct way: every forecast the tick can have issued, against its horizon.
    let (input_len, output_len) = (m.architecture.input_len, m.architecture.output_len);
    let mut f = Forecaster::new(&m).unwrap();
    let norm = |s: &[f32; 6]| -> [f64; 6] {
        std::array::from_fn(|a| {
            (f64::from(s[a]) - m.normalisation.mean[a]) / m.normalisation.std[a]
        })
    };
    let samples = trial.samples();
    let (mut truth, mut pred) = (Vec::new(), Vec::new());
    for (t, s) in samples.iter().enumerate() {
        f.push(s).unwrap();
        if t + 1 >= input_len && t + output_len < samples.len() {
            let forecast = f.forecast().unwrap();
            for k in 0..output_len {
                truth.push(norm(&samples[t + 1 + k]));
                pred.push(std::array::from_fn::<f64, 6, _>(|a| {
                    f64::from(forecast[k * 6 + a])
                }));
            }
        }
    }
    assert_eq!(stats.rows as usize, truth.len());
    for a in 0..6 {
        let mean = truth.iter().map(|y| y[a]).sum::<f64>() / truth.len() as f64;
        let ss_tot: f64 = truth.iter().map(|y| (y[a] - mean).powi(2)).sum();
        let ss_res: f64 = truth
            .iter()
            .zip(&pred)
            .map(|(y, p)| (y[a] - p[a]).powi(2))
            .sum();
        let direct = 1.0 - ss_res / ss_tot;
        assert!(
            (stats.per_axis[a] - direct).abs() < 1e-3 * direct.abs().max(1.0),
            "axis {a}: {} vs {direct}",
            stats.per_axis[a]
        );
    }
}

#[test]
fn a_models_calibrated_thresholds_replace_the_policys_in_every_tick() {
    let mut m = model();
    let mse = vec![0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
    let mae = vec![0.3; 6];
    m.thresholds = Some(tipguard_lstm_kernel::Thresholds {
        mse: mse.clone(),
        mae: mae.clone(),
    });
    let tick = Tick::new(&m, &PolicyConfig::default()).unwrap();
    let (got_mse, got_mae) = tick.thresholds();
    assert_eq!(
        got_mse.map(f64::from),
        <[f64; 6]>::try_from(mse.iter().map(|&x| x as f32 as f64).collect::<Vec<_>>()).unwrap()
    );
    assert_eq!(got_mae.map(f64::from), [0.3f32 as f64; 6]);
    // Without calibrated thresholds the policy's stand.
    let plain = Tick::new(&model(), &PolicyConfig::default()).unwrap();
    assert_eq!(
        plain.thresholds().0.map(f64::from),
        PolicyConfig::default()
            .detector
            .mse_threshold
            .map(|x| x as f32 as f64)
    );
}

#[test]
fn the_stop_curve_stops_earlier_with_a_wider_margin_and_says_which_margin_is_invalid() {
    use tipguard_evaluate::{CURVE_DETECTORS, CurveError, stop_curve};
    let (m, config) = (model(), tipguard_policies::testing::mechanics_policy());
    let trials = [rolling_trial(), quiet_trial("quiet", 3)];
    let margins = [4.0, 8.0, 12.0];
    let points = stop_curve(&m, &config, &trials, &margins, &ScoringConfig::default()).unwrap();
    assert_eq!(points.len(), margins.len() * CURVE_DETECTORS.len());
    let mut by_detector: Vec<Vec<f64>> = Vec::new();
    for (k, detector) in CURVE_DETECTORS.iter().enumerate() {
        let leads: Vec<f64> = points
            .iter()
            .skip(k)
            .step_by(CURVE_DETECTORS.len())
            .map(|p| {
                assert_eq!(p.detector, *detector);
                assert_eq!((p.detected, p.episodes), (1, 1), "{p:?}");
                assert_eq!(p.false_stops_per_hour, 0.0, "{p:?}");
                assert!((p.angle_deg - (45.0 - p.margin_deg)).abs() < 1e-9, "{p:?}");
                p.median_lead_s.unwrap()
            })
            .collect();
        by_detector.push(leads);
    }
    // At 5 deg/s a margin of m degrees before the 45 degree point of no return is m / 5 s,
    // less the gravity filter's lag (and PX4's 0.3 s hold).
    for (leads, detector) in by_detector.iter().zip(CURVE_DETECTORS).skip(1) {
        for (lead, margin) in leads.iter().zip(margins) {
            let ideal = margin / 5.0;
            assert!(
                *lead <= ideal + 0.05 && *lead > ideal - 0.5,
                "{detector}: {leads:?}"
            );
        }
    }
    // The shipped combination stops no later than its tilt guard alone (this fixture model's
    // learned detector, with the default debounce, stops as early as the scoring counts).
    for (shipped, tilt) in by_detector[0].iter().zip(&by_detector[1]) {
        assert!(shipped >= tilt, "{by_detector:?}");
    }
    let err = stop_curve(&m, &config, &trials, &[50.0], &ScoringConfig::default()).unwrap_err();
    assert!(matches!(err, CurveError::Margin { margin_deg, .. } if margin_deg == 50.0));
    assert!(err.to_string().contains("stop margin 50 deg"), "{err}");
}

/// The supervisor tick as it was before it decided first: guard, then push and forecast, then
/// score the completed residual with the new forecast, then the guards and the policy. Kept
/// here, built from the same parts, only to prove the reordered tick decides the same.
struct ForecastFirst {
    guard: tipguard_policies::SampleGuard,
    forecaster: tipguard_lstm_kernel::Forecaster,
    scorer: tipguard_policies::ResidualScorer,
    tilt: tipguard_policies::TiltGuard,
    stability: tipguard_policies::StabilityGuard,
    motion: tipguard_policies::MotionGuard,
    policy: tipguard_policies::Policy,
    normalised: [f32; 6],
}

impl ForecastFirst {
    fn new(model: &ModelFile, config: &PolicyConfig) -> ForecastFirst {
        let config = &tipguard_core::policy_for_model(config, model);
        let forecaster = tipguard_lstm_kernel::Forecaster::new(model).unwrap();
        let shape = tipguard_policies::ForecastShape {
            input_len: forecaster.input_len(),
            output_len: forecaster.output_len(),
        };
        ForecastFirst {
            guard: tipguard_policies::SampleGuard::new(&config.sample_guard),
            scorer: tipguard_policies::ResidualScorer::from_config(
                &config.detector,
                shape.output_len,
            )
            .unwrap(),
            tilt: tipguard_policies::TiltGuard::new(&config.tilt),
            stability: tipguard_policies::StabilityGuard::new(&config.stability, &config.tilt),
            motion: tipguard_policies::MotionGuard::new(&config.stop_check),
            policy: tipguard_policies::Policy::new(config, shape).unwrap(),
            forecaster,
            normalised: [0.0; 6],
        }
    }

    fn step(
        &mut self,
        sample: &tipguard_wire::ImuSample,
    ) -> (
        tipguard_policies::Decision,
        Option<tipguard_policies::Residual>,
    ) {
        let now_ns = sample.stamp_ns;
        let verdict = self.guard.check(sample, now_ns);
        if verdict.reset_window {
            self.forecaster.reset();
            self.scorer.reset();
        }
        let (mut residual, mut tilt, mut stability, mut motion) = (None, None, None, None);
        if verdict.accepted {
            self.forecaster.push(&sample.values).unwrap();
            self.forecaster
                .normalise(&sample.values, &mut self.normalised)
                .unwrap();
            let forecast = self.forecaster.forecast().ok();
            residual = self
                .scorer
                .push(sample.seq, &self.normalised, forecast)
                .unwrap();
            let (stamp, accel, gyro) = (sample.stamp_ns, sample.accel_mps2(), sample.gyro_radps());
            tilt = Some(self.tilt.update(stamp, accel, gyro));
            stability = Some(self.stability.update(stamp, accel, gyro));
            motion = Some(self.motion.update(stamp, accel, gyro));
        }
        let decision = self.policy.step(&tipguard_policies::PolicyInput {
            now_ns,
            seq: sample.seq,
            verdict,
            residual,
            tilt,
            stability,
            motion,
            overruns: 0,
        });
        (decision, residual)
    }
}

/// Issue 15 item 1: deciding before forecasting changes no decision. The shipped model and
/// policy (and the policy with every source on) over held-out trials where the learned
/// detector leads (the dynamic families' slide into a curb and crater-rim drop) and the demo's
/// held-out trial, with a NaN burst and a gap injected so the window resets too.
#[test]
fn the_decisions_are_those_of_forecasting_first_over_held_out_trials() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../..");
    let model = ModelFile::load(format!("{root}/models/paper_sim.json")).unwrap();
    let shipped = PolicyConfig::load(format!("{root}/models/policy_sim.toml"))
        .unwrap()
        .config;
    let mut all_on = shipped.clone();
    all_on.stability.enabled = true;
    let mut trials = vec![
        Trial::load(format!(
            "{root}/models/demo/near_tip_over_descent_s1001.csv"
        ))
        .unwrap(),
    ];
    for name in ["tip_over_slip_cross_slope", "near_tip_over_crater_rim_drop"] {
        let entry = tipguard_rover_sim::dynamic_dataset()
            .into_iter()
            .find(|e| e.scenario.name == name && e.split == tipguard_rover_sim::Split::Test)
            .unwrap();
        trials.push(tipguard_rover_sim::simulate(&entry.scenario, entry.seed).unwrap());
    }
    for trial in &trials {
        let mut readings = tipguard_evaluate::imu_readings(trial);
        // A NaN burst and a lost stretch, so that the window resets and refills.
        let n = readings.len();
        for r in &mut readings[n / 3..n / 3 + 4] {
            r.values[2] = f32::NAN;
        }
        readings.drain(n / 2..n / 2 + 30);
        for config in [&shipped, &all_on] {
            let mut tick = Tick::new(&model, config).unwrap();
            // A caller that never calls forecast_ahead: the next tick makes the forecast.
            let mut lazy = Tick::new(&model, config).unwrap();
            let mut old = ForecastFirst::new(&model, config);
            let mut judged = 0;
            for r in &readings {
                let out = tick.on_sample(r, r.stamp_ns, 0, &mut tipguard_core::NoClock);
                tick.forecast_ahead(&mut tipguard_core::NoClock);
                let late = lazy.on_sample(r, r.stamp_ns, 0, &mut tipguard_core::NoClock);
                let (decision, residual) = old.step(r);
                let at = format!("{} seq {}", trial.meta().name, r.seq);
                assert_eq!(out.decision, decision, "{at}");
                assert_eq!(out.residual, residual, "{at}");
                assert_eq!(late.decision, decision, "{at}");
                judged += usize::from(residual.is_some());
            }
            assert!(judged > readings.len() / 2, "{judged} residuals judged");
        }
    }
}
