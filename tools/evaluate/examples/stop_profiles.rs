//! Issue 31 item 3, a first measurement of the stop itself: the shipped supervisor in the
//! closed loop of the training runs (`closed_loop_train_dataset`, the split a choice may be
//! made on), each run once with no supervisor and once with tipguard, under the profile's
//! brake-and-hold stop (1 m/s^2) and under controlled stops at lower decelerations (IEC
//! 60204-1 category 1: the drive brakes more gently to rest, then holds) and under crawls (the
//! drive keeps a low ceiling of the commanded speed for a while, then brakes and holds:
//! `SafetyCommand.stop_profile` CRAWL in the simulator's controller model, `Crawl`). Detection
//! is the same in each; what changes is what a stop does to the rover. Counted against no
//! supervisor run by run (`against_no_supervisor`, Wilson intervals).
//!
//! `cargo run --release -p tipguard-evaluate --example stop_profiles -- [THREADS] [--only K,..] [--held-out]`

use tipguard_evaluate::{NO_SUPERVISOR, Outcome, SHIPPED, against_no_supervisor, run_closed_loop};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_profile::{Crawl, RoverProfile, StoppingModel};
use tipguard_rover_sim::{closed_loop_dataset, closed_loop_train_dataset};

fn main() {
    let threads: usize = std::env::args()
        .nth(1)
        .map_or(2, |t| t.parse().expect("THREADS is a number"));
    let model = ModelFile::load("models/paper_sim.json").expect("run from the repository root");
    let config = PolicyConfig::load("models/policy_sim.toml").unwrap().config;
    // The training runs, unless `--held-out` (the closed loop's held-out set with 2 seeds,
    // once, for a choice made on the training runs).
    let held_out = std::env::args().any(|a| a == "--held-out");
    let entries = if held_out {
        closed_loop_dataset(2)
    } else {
        closed_loop_train_dataset()
    };
    let profile = RoverProfile::asguard().stopping;
    println!(
        "{} {} runs, once without a supervisor, then with tipguard per stop; {threads} threads",
        entries.len(),
        if held_out { "held-out" } else { "training" }
    );
    let entry_ids: Vec<usize> = (0..entries.len()).collect();
    // Without a supervisor no stop is commanded: one run per entry serves every manoeuvre.
    let unsupervised: Vec<Outcome> = tipguard_evaluate::parallel_map(&entry_ids, threads, |&e| {
        run_closed_loop(&model, &config, &entries[e], NO_SUPERVISOR, &profile).expect("closed loop")
    });
    let brake = |decel: f32| StoppingModel {
        braking_decel_mps2: decel,
        ..profile
    };
    let crawl = |scale: f32, for_s: f32| StoppingModel {
        crawl: Some(Crawl { scale, for_s }),
        ..profile
    };
    let manoeuvres = [
        (
            format!("brake {} m/s^2 then hold", profile.braking_decel_mps2),
            profile,
        ),
        ("brake 0.5 m/s^2 then hold".to_owned(), brake(0.5)),
        ("brake 0.25 m/s^2 then hold".to_owned(), brake(0.25)),
        ("crawl at 0.5 for 2 s".to_owned(), crawl(0.5, 2.0)),
        ("crawl at 0.25 for 2 s".to_owned(), crawl(0.25, 2.0)),
        ("crawl at 0.25 for 5 s".to_owned(), crawl(0.25, 5.0)),
        ("crawl at 0.1 for 5 s".to_owned(), crawl(0.1, 5.0)),
        ("crawl at 0.5 for 1 s".to_owned(), crawl(0.5, 1.0)),
        ("crawl at 0.5 for 3 s".to_owned(), crawl(0.5, 3.0)),
        ("crawl at 0.5 for 5 s".to_owned(), crawl(0.5, 5.0)),
        ("crawl at 0.75 for 2 s".to_owned(), crawl(0.75, 2.0)),
    ];
    // `--only K,..`: the manoeuvres of those indices (all without it).
    let only: Option<Vec<usize>> = std::env::args()
        .skip_while(|a| a != "--only")
        .nth(1)
        .map(|l| {
            l.split(',')
                .map(|k| k.parse().expect("--only K,.."))
                .collect()
        });
    let manoeuvres: Vec<_> = manoeuvres
        .into_iter()
        .enumerate()
        .filter(|(k, _)| only.as_ref().is_none_or(|o| o.contains(k)))
        .map(|(_, m)| m)
        .collect();
    for (name, stopping) in &manoeuvres {
        let start = std::time::Instant::now();
        let mut outcomes: Vec<Outcome> =
            tipguard_evaluate::parallel_map(&entry_ids, threads, |&e| {
                run_closed_loop(&model, &config, &entries[e], SHIPPED, stopping)
                    .expect("closed loop")
            });
        outcomes.extend(unsupervised.iter().cloned());
        let a = against_no_supervisor(&outcomes, &[]);
        let t = a
            .iter()
            .find(|a| a.detector == SHIPPED)
            .expect("tipguard's counts");
        let tipped_unsupervised = outcomes
            .iter()
            .filter(|o| o.detector == NO_SUPERVISOR && o.tipped)
            .count();
        println!(
            "{name}: {tipped_unsupervised} tip unsupervised; kept {}; \
             made worse {}; twins stopped {}; plain normal stopped {} ({:.0} s)",
            t.kept,
            t.made_worse,
            t.twins_stopped,
            t.normal_stopped,
            start.elapsed().as_secs_f64()
        );
        for o in outcomes
            .iter()
            .filter(|o| o.detector == SHIPPED && !o.normal)
        {
            let u = outcomes
                .iter()
                .find(|u| {
                    u.detector == NO_SUPERVISOR && u.scenario == o.scenario && u.seed == o.seed
                })
                .expect("its unsupervised run");
            if u.tipped || o.tipped {
                println!(
                    "  {} s{}: unsupervised {}, tipguard {} (stop at {:?} s)",
                    o.scenario,
                    o.seed,
                    if u.tipped { "tips" } else { "upright" },
                    if o.tipped { "tips" } else { "upright" },
                    o.first_stop_s
                );
            }
        }
    }
}
