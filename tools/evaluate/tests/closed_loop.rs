//! Closed loop end to end: the shipped model and policy in the loop of a held-out tip-over,
//! with the shipped rover's stopping model. The rover must tip without a supervisor (the
//! scenario is dangerous), and stay upright with tipguard and with the oracle.

use tipguard_evaluate::{
    NO_SUPERVISOR, ORACLE, SHIPPED, TILT_GUARD_ALONE, episode_leads, run_closed_loop, summarise,
};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_profile::RoverProfile;
use tipguard_rover_sim::closed_loop_dataset;

fn shipped() -> (ModelFile, PolicyConfig) {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/../../models/");
    let model = ModelFile::load(format!("{root}paper_sim.json")).unwrap();
    let policy = PolicyConfig::load(format!("{root}policy_sim.toml")).unwrap();
    (model, policy.config)
}

#[test]
fn tipguard_in_the_loop_keeps_a_held_out_cross_slope_tip_over_upright() {
    let (model, config) = shipped();
    let entry = closed_loop_dataset(1)
        .into_iter()
        .find(|e| e.scenario.name == "tip_over_cross_slope")
        .unwrap();
    let stopping = RoverProfile::asguard().stopping;
    let outcomes: Vec<_> = [NO_SUPERVISOR, SHIPPED, ORACLE]
        .into_iter()
        .map(|d| run_closed_loop(&model, &config, &entry, d, &stopping).unwrap())
        .collect();
    let [open, tipguard, oracle] = &outcomes[..] else {
        unreachable!()
    };
    assert!(open.tipped, "{open:?}");
    assert_eq!(open.stops, 0);
    assert!(!oracle.tipped, "{oracle:?}");
    assert!(!tipguard.tipped, "{tipguard:?}");
    // It stopped: one EmergencyStop, at rest within a second.
    assert_eq!(tipguard.stops, 1, "{tipguard:?}");
    assert!(tipguard.stopping_time_s.unwrap() < 1.0, "{tipguard:?}");

    // The stop had more lead than it needed (the rover was saved), measured against the
    // moment the unsupervised rover went beyond its tip-over edge.
    let leads = episode_leads(&outcomes);
    let lead = leads.iter().find(|l| l.detector == SHIPPED).unwrap();
    assert!(lead.required_lead_s > 0.05, "{lead:?}");
    assert!(lead.achieved_lead_s > lead.required_lead_s, "{lead:?}");

    let summaries = summarise(&outcomes);
    let tg = summaries.iter().find(|s| s.detector == SHIPPED).unwrap();
    assert_eq!((tg.preventable, tg.prevented, tg.tipped), (1, 1, 0));
    let none = summaries
        .iter()
        .find(|s| s.detector == NO_SUPERVISOR)
        .unwrap();
    assert_eq!((none.preventable, none.prevented, none.tipped), (1, 0, 1));
}

/// Regression (found in the first closed-loop run with the dynamic families): their
/// normal-driving twins were counted as risk runs, so a false stop on a twin went uncounted
/// and its driving time was missing from the hours of normal driving. Every run of the
/// closed-loop dataset is normal driving or a risk scenario, and a twin is normal driving.
#[test]
fn a_dynamic_familys_twin_is_normal_driving_in_the_closed_loop() {
    let (model, config) = shipped();
    let dataset = closed_loop_dataset(1);
    for family in tipguard_rover_sim::DYNAMIC_FAMILIES {
        assert!(
            dataset.iter().any(|e| e.scenario.name == *family),
            "{family}"
        );
    }
    let mut entry = dataset
        .into_iter()
        .find(|e| e.scenario.name == "ridge_crest")
        .unwrap();
    entry.scenario.duration_s = 3.0;
    let stopping = RoverProfile::asguard().stopping;
    let outcome = run_closed_loop(&model, &config, &entry, NO_SUPERVISOR, &stopping).unwrap();
    assert!(outcome.normal, "{outcome:?}");
    let summary = summarise(&[outcome]);
    assert_eq!(summary[0].risk_runs, 0, "{summary:?}");
    assert!(summary[0].normal_hours > 0.0, "{summary:?}");
}

/// Issue 18 item 1: an IMU turned on its mount (a quarter turn about z: the sensor's x points
/// left). The simulator writes the IMU in the sensor frame. Told the mount by the profile, the
/// tilt guard judges the body frame: with an ideal IMU it stops the rover at the very sample it
/// does with an aligned one, and with the shipped noisy IMU the rover stays upright. A policy
/// that says the IMU is aligned contradicts the profile and is refused; judged without the
/// mount, the cross slope's roll reads as pitch against the larger fore-aft tip angle, and the
/// stop comes late or not at all.
#[test]
fn a_turned_imu_stops_the_rover_as_an_aligned_one_once_the_profile_says_its_mount() {
    let (model, shipped) = shipped();
    let entry = closed_loop_dataset(1)
        .into_iter()
        .find(|e| e.scenario.name == "tip_over_cross_slope")
        .unwrap();
    let aligned = RoverProfile::asguard();
    let mut turned = aligned.clone();
    turned.rover.imu_rotation_rpy_deg = [0.0, 0.0, 90.0];
    let run = |profile: &RoverProfile, config: &PolicyConfig, ideal: bool| {
        let mut e = entry.clone();
        e.scenario = e.scenario.with_rover(profile);
        if ideal {
            let imu = &mut e.scenario.imu;
            imu.accel_noise_density = 0.0;
            imu.gyro_noise_density = 0.0;
            imu.accel_bias_random_walk = 0.0;
            imu.gyro_bias_random_walk = 0.0;
            imu.accel_turn_on_bias = 0.0;
            imu.gyro_turn_on_bias = 0.0;
        }
        run_closed_loop(&model, config, &e, TILT_GUARD_ALONE, &profile.stopping).unwrap()
    };
    let conflict = turned.apply_to(&mut shipped.clone(), &[]).unwrap_err();
    assert_eq!(conflict.key, "tilt.imu_rotation_rpy_deg");
    let mut told = shipped.clone();
    turned
        .apply_to(&mut told, &["tilt.imu_rotation_rpy_deg".to_owned()])
        .unwrap();
    assert_eq!(told.tilt.imu_rotation_rpy_deg, [0.0, 0.0, 90.0]);

    let base = run(&aligned, &shipped, true);
    let with = run(&turned, &told, true);
    let without = run(&turned, &shipped, true);
    assert!(!base.tipped && !with.tipped, "{base:?}\n{with:?}");
    let (b, w) = (base.first_stop_s.unwrap(), with.first_stop_s.unwrap());
    assert!(
        (b - w).abs() < 0.005,
        "aligned {b} s, turned and told {w} s"
    );
    if let Some(late) = without.first_stop_s {
        assert!(late > b + 0.1, "aligned {b} s, mount ignored {late} s");
    }

    let noisy = run(&turned, &told, false);
    assert!(!noisy.tipped && noisy.stops >= 1, "{noisy:?}");
}

/// Issue 31 item 1: the headline counts against no supervisor, run by run. Synthetic outcomes
/// of three detectors' runs: what each count takes and leaves out, and the Wilson interval
/// of README's headline (5 of 13: 18 to 64 %).
#[test]
fn runs_are_counted_against_no_supervisor_with_wilson_intervals() {
    use tipguard_evaluate::{Outcome, Proportion, against_no_supervisor};
    let run =
        |scenario: &str, seed: u64, detector: &str, normal: bool, tipped: bool, stops: u32| {
            Outcome {
                scenario: scenario.to_owned(),
                seed,
                detector: detector.to_owned(),
                normal,
                tipped,
                min_margin_rad: 0.0,
                danger_at_s: 0.0,
                speed_at_stop_mps: None,
                required_lead_s: None,
                duration_s: 60.0,
                stops,
                slow_downs: 0,
                first_stop_s: None,
                stopping_time_s: None,
                stopping_distance_m: None,
                lost_time_s: 0.0,
                stop_ineffective_s: None,
            }
        };
    let outcomes = vec![
        // A tip-over unsupervised, kept upright; another not kept.
        run(
            "tip_over_slip_cross_slope",
            1,
            NO_SUPERVISOR,
            false,
            true,
            0,
        ),
        run("tip_over_slip_cross_slope", 1, SHIPPED, false, false, 1),
        run("tip_over_ridge_crest", 1, NO_SUPERVISOR, false, true, 0),
        run("tip_over_ridge_crest", 1, SHIPPED, false, true, 1),
        // A near miss upright unsupervised, tipped by the stop.
        run(
            "near_tip_over_boulder_cross_slope",
            1,
            NO_SUPERVISOR,
            false,
            false,
            0,
        ),
        run(
            "near_tip_over_boulder_cross_slope",
            1,
            SHIPPED,
            false,
            true,
            1,
        ),
        // A dynamic twin stopped, a plain normal run not.
        run("boulder_cross_slope", 1, NO_SUPERVISOR, true, false, 0),
        run("boulder_cross_slope", 1, SHIPPED, true, false, 2),
        run("normal_flat", 1, NO_SUPERVISOR, true, false, 0),
        run("normal_flat", 1, SHIPPED, true, false, 0),
        // A run without its unsupervised counterpart: not counted.
        run("tip_over_crater_rim_drop", 9, SHIPPED, false, false, 1),
    ];
    // The slide is stoppable, the ridge crest not (synthetic windows).
    let window = |scenario: &str, family: &str, stoppable: bool| tipguard_evaluate::StopWindow {
        scenario: scenario.to_owned(),
        seed: 1,
        family: Some(family.to_owned()),
        tips_unsupervised: true,
        tips_at_s: Some(10.0),
        opens: tipguard_evaluate::WindowOpens::Twin,
        opens_at_s: Some(5.0),
        saving_s: if stoppable {
            vec![[6.0, 8.0]]
        } else {
            Vec::new()
        },
        stoppable,
        grid_stops: 50,
    };
    let windows = vec![
        window("tip_over_slip_cross_slope", "slip_cross_slope", true),
        window("tip_over_ridge_crest", "ridge_crest", false),
    ];
    let counted = against_no_supervisor(&outcomes, &windows);
    assert_eq!(counted.len(), 1, "{counted:?}");
    assert_eq!(
        (
            counted[0].kept_of_stoppable.count,
            counted[0].kept_of_stoppable.of
        ),
        (1, 1)
    );
    let by_family = tipguard_evaluate::kept_of_stoppable(&outcomes, &windows);
    let row = |f: &str| {
        let r = by_family.iter().find(|r| r.family == f).unwrap();
        (
            r.kept.count,
            r.kept.of,
            r.kept_of_stoppable.count,
            r.kept_of_stoppable.of,
        )
    };
    assert_eq!(row("slip_cross_slope"), (1, 1, 1, 1));
    assert_eq!(row("ridge_crest"), (0, 1, 0, 0));
    let a = &counted[0];
    assert_eq!(a.detector, SHIPPED);
    assert_eq!((a.kept.count, a.kept.of), (1, 2));
    assert_eq!((a.made_worse.count, a.made_worse.of), (1, 1));
    assert_eq!((a.twins_stopped.count, a.twins_stopped.of), (1, 1));
    assert_eq!((a.normal_stopped.count, a.normal_stopped.of), (0, 1));
    let headline = Proportion::new(5, 13);
    assert_eq!(headline.to_string(), "5 of 13 (18 to 64 %)");
    let none = Proportion::new(0, 22);
    assert_eq!((none.low, (none.high * 100.0).round()), (0.0, 15.0));
    assert_eq!(Proportion::new(0, 0).to_string(), "0 of 0 (0 to 100 %)");
    assert!(
        against_no_supervisor(&outcomes[1..2], &windows).is_empty(),
        "no unsupervised runs"
    );
}

/// Issue 30 item 6: the stop-effectiveness alarm in the loop. The held-out cross-slope tip-over
/// stopped by tipguard: with the profile's brakes the rover comes to rest and no alarm is
/// raised; with brakes that do not follow the stop (a deceleration of 1 mm/s^2: the rover rolls
/// on) the IMU's motion raises `STOP_INEFFECTIVE` once the stop has held its stopping time
/// and margin, and the stop stays.
#[test]
fn a_stop_the_brakes_do_not_follow_raises_the_alarm_and_one_they_follow_does_not() {
    use tipguard_profile::StoppingModel;
    use tipguard_wire::{Cause, Level};
    let (model, config) = shipped();
    let entry = closed_loop_dataset(1)
        .into_iter()
        .find(|e| e.scenario.name == "tip_over_cross_slope")
        .unwrap();
    let braking = RoverProfile::asguard().stopping;
    let good = run_closed_loop(&model, &config, &entry, SHIPPED, &braking).unwrap();
    assert_eq!(good.stops, 1, "{good:?}");
    assert_eq!(good.stop_ineffective_s, None, "{good:?}");

    let failed = StoppingModel {
        braking_decel_mps2: 1.0e-3,
        ..braking
    };
    let trace =
        tipguard_evaluate::run_closed_loop_traced(&model, &config, &entry, SHIPPED, &failed, None)
            .unwrap();
    let o = &trace.outcome;
    let (stop, alarm) = (o.first_stop_s.unwrap(), o.stop_ineffective_s);
    let judged = (config.stop_check.stopping_time_ms + config.stop_check.margin_ms) * 1e-3;
    let alarm = alarm.unwrap_or_else(|| panic!("no alarm after the stop at {stop} s: {o:?}"));
    assert!(
        alarm >= stop + judged as f32 && alarm < stop + judged as f32 + 0.2,
        "stop at {stop} s, alarm at {alarm} s"
    );
    // From the alarm on, every command is the stop, naming it.
    let k = (alarm * 100.0).round() as usize;
    for (level, cause) in trace.levels[k..].iter().zip(&trace.causes[k..]) {
        assert_eq!(*level, Level::EmergencyStop);
        assert!(cause.contains(Cause::STOP_INEFFECTIVE), "{cause:?}");
    }
}

/// Issue 31 item 2, the frozen stop window on a real run: a training-split boulder tip-over
/// (seed 3) tips without a supervisor; its window opens where its IMU first differs clearly
/// from its twin's; a stop at the first grid time after that still saves it, and the last
/// saving stop is refined between two grid times, before the tip-over. A normal run is not
/// scanned.
#[test]
fn the_stop_window_of_a_boulder_tip_over_opens_at_its_twin_and_saves_it() {
    use tipguard_evaluate::{GRID_S, WindowOpens, stop_window};
    let entries = tipguard_rover_sim::closed_loop_train_dataset();
    let entry = entries
        .iter()
        .find(|e| e.scenario.name == "tip_over_boulder_cross_slope" && e.seed == 3)
        .unwrap();
    let stopping = RoverProfile::asguard().stopping;
    let w = stop_window(entry, &stopping).unwrap();
    assert!(w.tips_unsupervised, "{w:?}");
    assert_eq!(
        (w.opens, w.family.as_deref()),
        (WindowOpens::Twin, Some("boulder_cross_slope"))
    );
    let (opens, tips) = (
        f64::from(w.opens_at_s.unwrap()),
        f64::from(w.tips_at_s.unwrap()),
    );
    assert!(opens < tips, "{w:?}");
    assert!(w.stoppable, "{w:?}");
    let first_grid = (opens / GRID_S - 1e-9).ceil() * GRID_S;
    assert!(
        (f64::from(w.saving_s[0][0]) - first_grid).abs() < 1e-4,
        "a stop at the window's opening saves it: {w:?}"
    );
    let [_, last] = *w.saving_s.last().unwrap();
    let last = f64::from(last);
    assert!(last >= first_grid && last < tips, "{w:?}");
    // Every grid time in the last 4 s was tried (the window is shorter than that).
    assert_eq!(
        w.grid_stops,
        ((tips / GRID_S - 1e-9).ceil() - (opens / GRID_S - 1e-9).ceil()) as usize,
        "{w:?}"
    );

    let normal = entries
        .iter()
        .find(|e| tipguard_rover_sim::is_normal_driving(&e.scenario.name))
        .unwrap();
    let n = stop_window(normal, &stopping).unwrap();
    assert!(!n.tips_unsupervised && n.grid_stops == 0, "{n:?}");
}
