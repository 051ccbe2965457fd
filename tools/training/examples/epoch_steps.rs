//! Issue 32: what training a tuning trial one epoch at a time costs (`Objective::run_with`,
//! which goes on from a checkpoint after every epoch so that the trial can take a freed
//! core), against one training run for the whole budget, and what a trial gains on two
//! threads. The paper's configuration on the data given, rounds alternating in one process:
//! one `train` call on one thread, `run_with` on one thread, `run_with` on two. The outcomes
//! must agree to the bit (the example stops if they do not).
//!
//! `cargo run --release -p tipguard-training --example epoch_steps -- DATA [EPOCHS] [ROUNDS]`

use std::path::PathBuf;
use std::time::Instant;

use tipguard_training::data::{Role, SplitConfig};
use tipguard_training::tune::objective::{Objective, VALIDATION_STEP};
use tipguard_training::tune::space::Config;
use tipguard_training::{TrainConfig, train};
use tipguard_trials::WindowSpec;

fn main() {
    let mut args = std::env::args().skip(1);
    let data = PathBuf::from(args.next().expect("DATA: a dataset folder"));
    let epochs: usize = args.next().map_or(20, |e| e.parse().expect("EPOCHS"));
    let rounds: usize = args.next().map_or(3, |r| r.parse().expect("ROUNDS"));
    let config = Config::paper();
    let spec = WindowSpec {
        input_len: config.input_len,
        output_len: config.output_len,
        step: config.step,
    };
    // Patience above the budget: every round trains all its epochs.
    let objective = || {
        Objective::load(
            std::slice::from_ref(&data),
            &SplitConfig::default(),
            epochs + 1,
            1,
        )
    };
    // An objective's training and validation windows, cut (and cached in it) as a trial's.
    let windows = |o: &Objective| {
        let validation = WindowSpec {
            step: VALIDATION_STEP,
            ..spec
        };
        (
            o.windows(Role::Train, spec).expect("training windows"),
            o.windows(Role::Validation, validation)
                .expect("validation windows"),
        )
    };
    let o = objective().expect("the dataset loads");
    let (train_set, val_set) = windows(&o);
    let cfg = TrainConfig {
        hidden: config.hidden,
        max_epochs: epochs,
        learning_rate: config.learning_rate,
        dropout: config.dropout,
        patience: epochs + 1,
        seed: 1,
        threads: 1,
        ..TrainConfig::default()
    };
    println!(
        "paper configuration, {} training windows, {epochs} epochs, {rounds} rounds",
        train_set.len()
    );
    let mut times = [Vec::new(), Vec::new(), Vec::new()];
    for round in 0..rounds {
        let t = Instant::now();
        let whole = train::<f32>(&cfg, &train_set, &val_set, None, |_| {}).expect("trains");
        times[0].push(t.elapsed().as_secs_f64());
        let best = whole.history[whole.best_epoch - 1].val_loss;
        for (k, threads) in [(1, 1), (2, 2)] {
            // A fresh objective (no kept run to go on from), its windows cut before the clock
            // starts, as `o`'s were.
            let fresh = objective().expect("the dataset loads");
            windows(&fresh);
            let t = Instant::now();
            let stepped = fresh
                .run_with(&config, epochs, &|| threads, None)
                .expect("trains");
            times[k].push(t.elapsed().as_secs_f64());
            assert_eq!(
                stepped.val_loss.to_bits(),
                best.to_bits(),
                "round {round}, {threads} threads: not the whole run's outcome"
            );
        }
        println!(
            "round {round}: one run {:.3} s, an epoch at a time {:.3} s, on two threads {:.3} s",
            times[0][round], times[1][round], times[2][round]
        );
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let [mut a, mut b, mut c] = times;
    let (a, b, c) = (median(&mut a), median(&mut b), median(&mut c));
    println!(
        "medians: one run {a:.3} s; an epoch at a time {b:.3} s ({:+.1} %); on two threads \
         {c:.3} s ({:.2}x the one-thread epoch at a time)",
        100.0 * (b / a - 1.0),
        b / c
    );
}
