//! The closed loop's controller model: a commanded limit acts after the actuation delay, a
//! stop brakes at the profile's deceleration and holds, on a descent too.

use tipguard_profile::{RoverProfile, StoppingModel};

use tipguard_rover_sim::{OpenLoop, StepAt, scenario, simulate, simulate_closed_loop};

fn index_at(t_s: f32) -> usize {
    (t_s * 100.0).round() as usize
}

#[test]
fn open_loop_is_the_plain_simulation_bit_for_bit() {
    let s = scenario("flat").unwrap();
    let stopping = RoverProfile::asguard().stopping;
    let run = simulate_closed_loop(&s, 3, &mut OpenLoop, &stopping).unwrap();
    let plain = simulate(&s, 3).unwrap();
    assert_eq!(run.trial.samples(), plain.samples());
    assert!(run.applied.iter().all(|&a| a == 1.0));
}

#[test]
fn a_stop_on_a_descent_brakes_within_the_stopping_model_and_holds() {
    let s = scenario("descent_25").unwrap();
    let stopping = StoppingModel {
        actuation_delay_s: 0.1,
        braking_decel_mps2: 1.0,
        top_speed_mps: 0.5,
        crawl: None,
    };
    let at_s = 8.0;
    let run =
        simulate_closed_loop(&s, 1, &mut StepAt::at_seconds(at_s.into(), 0.0), &stopping).unwrap();
    let k = index_at(at_s);
    let v0 = run.speed_mps[k];
    assert!(v0 > 0.1, "driving before the stop: {v0}");
    // Acting after the delay, at rest after the braking time (plus the chassis settling on
    // its spokes: 0.5 s of slack).
    assert_eq!(run.applied[k], 1.0, "not before the actuation delay");
    let rest = k + index_at(stopping.required_lead_s(v0, 0.0) + 0.5);
    assert_eq!(run.applied[rest], 0.0);
    assert!(run.speed_mps[rest] < 0.05, "{} m/s", run.speed_mps[rest]);
    // Held on the 25 degree slope: it creeps no more than 5 cm over the next 10 s.
    let later = rest + index_at(10.0);
    let creep = run.distance_m[later] - run.distance_m[rest];
    assert!(creep < 0.05, "crept {creep} m");
}

/// Issue 31 item 3: a crawl stop keeps the crawl's ceiling for its time from the stop's
/// first command, then brakes to rest and holds, as brake and hold does.
#[test]
fn a_crawl_stop_crawls_for_its_time_then_brakes_and_holds() {
    let s = scenario("flat").unwrap();
    let braking = RoverProfile::asguard().stopping;
    let crawl = StoppingModel {
        crawl: Some(tipguard_profile::Crawl {
            scale: 0.25,
            for_s: 3.0,
        }),
        ..braking
    };
    let at_s = 5.0;
    let run =
        simulate_closed_loop(&s, 1, &mut StepAt::at_seconds(at_s.into(), 0.0), &crawl).unwrap();
    let k = index_at(at_s);
    let (delay, ramp) = (index_at(braking.actuation_delay_s), index_at(0.5));
    assert_eq!(run.applied[k], 1.0, "not before the actuation delay");
    // Crawling from the delay (and the ramp down to the ceiling) to the crawl's end.
    for i in k + delay + ramp..k + delay + index_at(3.0) {
        assert_eq!(run.applied[i], 0.25, "sample {i}");
    }
    // Then braked to rest, held: the same as brake and hold, only later.
    let rest = k + delay + index_at(3.0) + ramp;
    assert!(run.applied[rest..].iter().all(|&a| a == 0.0));
    let later = rest + index_at(2.0);
    assert!(run.speed_mps[later] < 0.02, "{} m/s", run.speed_mps[later]);
    let held =
        simulate_closed_loop(&s, 1, &mut StepAt::at_seconds(at_s.into(), 0.0), &braking).unwrap();
    assert!(held.applied[k + delay + ramp] == 0.0);
    assert!(run.distance_m[later] > held.distance_m[later] + 0.1);
}

#[test]
fn a_slow_down_halves_the_speed() {
    let s = scenario("flat").unwrap();
    let stopping = RoverProfile::asguard().stopping;
    let full = simulate_closed_loop(&s, 1, &mut OpenLoop, &stopping).unwrap();
    let half = simulate_closed_loop(&s, 1, &mut StepAt::at_seconds(5.0, 0.5), &stopping).unwrap();
    // Mean ground speed over 8 to 16 s (straight driving), well after the change.
    let mean = |v: &[f32]| v[index_at(8.0)..index_at(16.0)].iter().sum::<f32>() / 800.0;
    let ratio = mean(&half.speed_mps) / mean(&full.speed_mps);
    assert!((0.4..0.6).contains(&ratio), "speed ratio {ratio}");
}

/// The closed loop's training twin shares no seed or terrain with the held-out closed-loop
/// set: every entry is a training trial (seed below the held-out base), and it holds both
/// risk runs and normal driving, no slip.
#[test]
fn the_closed_loop_training_set_is_training_trials_only() {
    use tipguard_rover_sim::{
        HELD_OUT_SEED_BASE, Split, closed_loop_dataset, closed_loop_train_dataset,
        is_normal_driving,
    };
    let train = closed_loop_train_dataset();
    assert!(
        train
            .iter()
            .all(|e| e.split == Split::Train && e.seed < HELD_OUT_SEED_BASE)
    );
    let normal = train
        .iter()
        .filter(|e| is_normal_driving(&e.scenario.name))
        .count();
    assert!(
        normal > 10 && train.len() - normal > 10,
        "{normal} of {}",
        train.len()
    );
    assert!(
        train
            .iter()
            .all(|e| !e.scenario.name.contains("slip_loose"))
    );
    let held = closed_loop_dataset(1);
    assert!(train.iter().all(|t| {
        held.iter()
            .all(|h| h.scenario != t.scenario || h.seed != t.seed)
    }));
}
