//! Measures the stop-effectiveness alarm (issue 30 item 6) on the closed loop's training set
//! only (`closed_loop_train_dataset`): every run under the shipped supervisor, once with the
//! profile's brakes and once with brakes that do not follow a stop (1 mm/s^2). With working
//! brakes an alarm on a run that stayed upright is a false alarm; with failed brakes every
//! stopped run should raise it, and the delay after the judging time is the alarm's latency.
//!
//! `cargo run --release -p tipguard-evaluate --example stop_check -- [THREADS] [--held-out]`
//! (`--held-out`: the closed-loop evaluation's held-out set at 2 seeds, for reporting once), or
//! `-- --trace SCENARIO SEED` for one training run's speed, motion score and causes after its
//! first stop, every 50 ms, or `-- --borealtc FILE...` for the motion score on real driving
//! (BorealTC's `time,wx,wy,wz,ax,ay,az` files: a Husky driving, never at rest for long).

use tipguard_evaluate::SHIPPED;
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_profile::{RoverProfile, StoppingModel};
use tipguard_rover_sim::closed_loop_train_dataset;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if args.first().map(String::as_str) == Some("--borealtc") {
        borealtc(&args[1..]);
        return;
    }
    if args.first().map(String::as_str) == Some("--trace") {
        trace(&args[1], args[2].parse().expect("SEED"));
        return;
    }
    let threads: usize = args
        .iter()
        .find(|a| !a.starts_with("--"))
        .map_or(2, |t| t.parse().expect("THREADS is a number"));
    let model = ModelFile::load("models/paper_sim.json").expect("run from the repository root");
    let config = PolicyConfig::load("models/policy_sim.toml").unwrap().config;
    let braking = RoverProfile::asguard().stopping;
    let failed = StoppingModel {
        braking_decel_mps2: 1.0e-3,
        ..braking
    };
    let judged_s =
        ((config.stop_check.stopping_time_ms + config.stop_check.margin_ms) * 1e-3) as f32;
    // The training set only, unless `--held-out` (once, for the figures that are reported).
    let held_out = args.iter().any(|a| a == "--held-out");
    let entries = if held_out {
        tipguard_rover_sim::closed_loop_dataset(2)
    } else {
        closed_loop_train_dataset()
    };
    println!(
        "{} {} runs, judged {judged_s} s after a stop, {threads} threads",
        entries.len(),
        if held_out { "held-out" } else { "training" }
    );
    for (name, stopping) in [("profile brakes", braking), ("failed brakes", failed)] {
        let outcomes = tipguard_evaluate::parallel_map(&entries, threads, |entry| {
            let t = tipguard_evaluate::run_closed_loop_traced(
                &model, &config, entry, SHIPPED, &stopping, None,
            )
            .expect("closed loop");
            // The ground truth: the stop did not hold, the rover moved after the judging time
            // of its first stop (5 cm or more along the ground, or its tilt changed by 2
            // degrees or more: a slide, a creep, a tip). A rover that tipped over did not come
            // to a safe rest either.
            let truth = t.run.trial.truth().unwrap_or(&[]);
            let moved = t.outcome.tipped
                || t.outcome.first_stop_s.is_some_and(|stop| {
                    let from = ((stop + judged_s) * 100.0).round() as usize;
                    let d = &t.run.distance_m;
                    let tilt = |k: usize| truth[k].tilt_rad().to_degrees();
                    from < d.len()
                        && ((from..d.len()).any(|k| (d[k] - d[from]).abs() >= 0.05)
                            || (from..truth.len()).any(|k| (tilt(k) - tilt(from)).abs() >= 2.0))
                });
            (t.outcome, moved)
        });
        let stopped: Vec<_> = outcomes.iter().filter(|(o, _)| o.stops > 0).collect();
        let count = |alarm: bool, moved: bool| {
            stopped
                .iter()
                .filter(|(o, m)| o.stop_ineffective_s.is_some() == alarm && *m == moved)
                .count()
        };
        let mut delays: Vec<f32> = stopped
            .iter()
            .filter_map(|(o, _)| Some(o.stop_ineffective_s? - o.first_stop_s? - judged_s))
            .collect();
        delays.sort_by(f32::total_cmp);
        println!(
            "{name}: {} runs stopped ({} tipped); the rover moved after the judging time in {}: \
             alarm on {} of them; at rest in {}: alarm on {}; alarm after the judging time: \
             min {:?} median {:?} max {:?} s",
            stopped.len(),
            stopped.iter().filter(|(o, _)| o.tipped).count(),
            count(true, true) + count(false, true),
            count(true, true),
            count(true, false) + count(false, false),
            count(true, false),
            delays.first(),
            delays.get(delays.len() / 2),
            delays.last()
        );
        for (o, moved) in &stopped {
            if o.stop_ineffective_s.is_some() != *moved {
                println!(
                    "  {}: {} seed {} tipped {} stop {:?} s alarm {:?} s standstill after {:?} s",
                    if *moved { "missed" } else { "false alarm" },
                    o.scenario,
                    o.seed,
                    o.tipped,
                    o.first_stop_s,
                    o.stop_ineffective_s,
                    o.stopping_time_s
                );
            }
        }
    }
}

fn trace(scenario: &str, seed: u64) {
    let model = ModelFile::load("models/paper_sim.json").expect("run from the repository root");
    let config = PolicyConfig::load("models/policy_sim.toml").unwrap().config;
    let entry = closed_loop_train_dataset()
        .into_iter()
        .find(|e| e.scenario.name == scenario && e.seed == seed)
        .expect("a training run");
    let t = tipguard_evaluate::run_closed_loop_traced(
        &model,
        &config,
        &entry,
        SHIPPED,
        &RoverProfile::asguard().stopping,
        None,
    )
    .unwrap();
    let mut guard = tipguard_policies::MotionGuard::new(&config.stop_check);
    let stop = t.outcome.first_stop_s.unwrap_or(0.0);
    let truth = t.run.trial.truth().unwrap_or(&[]);
    for (k, r) in tipguard_evaluate::imu_readings(&t.run.trial)
        .iter()
        .enumerate()
    {
        let [ax, ay, az, gx, gy, gz] = r.values;
        let m = guard.update(r.stamp_ns, [ax, ay, az], [gx, gy, gz]);
        let ts = r.stamp_ns as f32 * 1e-9;
        if ts >= stop - 0.2 && k % 5 == 0 {
            println!(
                "{ts:7.2} speed {:5.3} gyro {:6.3} score {:6.2} tilt {:5.1} {:?} {:?}",
                t.run.speed_mps[k],
                (gx * gx + gy * gy + gz * gz).sqrt(),
                m.score,
                truth.get(k).map_or(0.0, |g| g.tilt_rad().to_degrees()),
                t.levels[k],
                t.causes[k]
            );
        }
    }
}

/// The share of samples the motion guard calls moving on real driving, per file.
fn borealtc(files: &[String]) {
    let config = PolicyConfig::load("models/policy_sim.toml").unwrap().config;
    let mut all = Vec::new();
    for file in files {
        let text = std::fs::read_to_string(file).expect("a BorealTC file");
        let mut guard = tipguard_policies::MotionGuard::new(&config.stop_check);
        let mut scores = Vec::new();
        for line in text.lines().skip(1) {
            let v: Vec<f64> = line.split(',').map(|x| x.trim().parse().unwrap()).collect();
            let stamp_ns = (v[0] * 1e9).round() as u64;
            let f = |k: usize| v[k] as f32;
            scores.push(
                guard
                    .update(stamp_ns, [f(4), f(5), f(6)], [f(1), f(2), f(3)])
                    .score,
            );
        }
        // The first half second warms the mean up.
        let judged = &scores[scores.len().min(50)..];
        let moving = judged.iter().filter(|&&x| x >= 1.0).count();
        // The quietest second (likely the Husky standing): its largest score.
        let quietest = judged
            .windows(100)
            .step_by(10)
            .map(|w| w.iter().copied().fold(0.0f32, f32::max))
            .fold(f32::INFINITY, f32::min);
        println!(
            "{file}: {} samples, moving {:.1} %, the quietest second's largest score {quietest:.2}",
            judged.len(),
            100.0 * moving as f64 / judged.len().max(1) as f64
        );
        all.extend_from_slice(judged);
    }
    all.sort_by(f32::total_cmp);
    let q = |p: f64| all[((all.len() - 1) as f64 * p) as usize];
    println!(
        "all: {} samples, moving {:.1} %, score p1 {:.2} p5 {:.2} p50 {:.2}",
        all.len(),
        100.0 * all.iter().filter(|&&x| x >= 1.0).count() as f64 / all.len() as f64,
        q(0.01),
        q(0.05),
        q(0.5)
    );
}
