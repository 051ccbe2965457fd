//! Issue 32: a trial hyperband promotes to a larger budget goes on from its smaller budget's
//! run (or keeps its result when early stopping ended it) instead of training again; the
//! outcome must be the one a trial trained from the start gives, to the bit, so a study's
//! choices do not depend on the reuse.

mod common;

use tipguard_training::data::SplitConfig;
use tipguard_training::tune::objective::{Objective, Outcome};
use tipguard_training::tune::space::Config;

/// The outcome's bits, without its timing.
fn bits(o: &Outcome) -> (u64, u64, usize, usize, String) {
    (
        o.val_loss.to_bits(),
        o.val_r2.to_bits(),
        o.epochs_run,
        o.best_epoch,
        o.model.to_json_string(),
    )
}

#[test]
fn a_promoted_trial_gives_the_outcome_of_one_trained_from_the_start() {
    let data = common::dataset("tune-reuse", 4, 1, 900);
    let load = |patience| {
        Objective::load(
            std::slice::from_ref(&data),
            &SplitConfig::default(),
            patience,
            5,
        )
        .unwrap()
    };
    // Patience 10 never stops these budgets early: each promotion goes on from a checkpoint.
    // Patience 1 with a large learning rate does: a promotion after it keeps the
    // early-stopped outcome.
    let mut kinds = Vec::new();
    for (patience, learning_rate) in [(10, 2e-3), (1, 5e-2)] {
        let config = Config {
            hidden: 4,
            input_len: 10,
            output_len: 2,
            step: 4,
            dropout: 0.1,
            learning_rate,
        };
        let reused = load(patience);
        let budgets = [1, 3, 5, 12];
        let promoted: Vec<Outcome> = budgets
            .iter()
            .map(|&epochs| reused.run(&config, epochs, 2).unwrap())
            .collect();
        if patience == 1 {
            // Early stopping ended the 5-epoch run (going on from the 3-epoch one): the
            // 12-epoch one keeps its outcome.
            let ran: Vec<usize> = promoted.iter().map(|o| o.epochs_run).collect();
            assert!(ran[2] < 5 && ran[3] == ran[2], "{ran:?}");
        }
        for (&epochs, o) in budgets.iter().zip(&promoted) {
            let fresh = load(patience).run(&config, epochs, 1).unwrap();
            assert_eq!(
                bits(o),
                bits(&fresh),
                "patience {patience}, {epochs} epochs"
            );
            kinds.push(o.epochs_run < epochs);
        }
        // Another configuration on the same objective is its own run, at a budget it could
        // go on to from the first one's.
        let other = Config {
            hidden: 5,
            ..config
        };
        assert_eq!(
            bits(&reused.run(&other, 13, 1).unwrap()),
            bits(&load(patience).run(&other, 13, 1).unwrap()),
            "patience {patience}, another configuration"
        );
    }
    assert!(
        kinds.contains(&true) && kinds.contains(&false),
        "both an early-stopped and a whole-budget run were promoted: {kinds:?}"
    );
}

/// A trial asks before every epoch how many threads it may train on (the last trial of a
/// stage takes the core the others freed); whatever the answers, the outcome is the one a
/// trial on one thread gives.
#[test]
fn a_trial_that_changes_its_thread_count_between_epochs_gives_the_same_outcome() {
    let data = common::dataset("tune-threads", 4, 1, 900);
    let load =
        || Objective::load(std::slice::from_ref(&data), &SplitConfig::default(), 10, 5).unwrap();
    let config = Config {
        hidden: 4,
        input_len: 10,
        output_len: 2,
        step: 4,
        dropout: 0.2,
        learning_rate: 2e-3,
    };
    let asked = std::sync::atomic::AtomicUsize::new(0);
    let alternating = || 1 + asked.fetch_add(1, std::sync::atomic::Ordering::SeqCst) % 2;
    let changing = load().run_with(&config, 6, &alternating).unwrap();
    assert_eq!(asked.into_inner(), 6, "asked once an epoch");
    assert_eq!(bits(&changing), bits(&load().run(&config, 6, 1).unwrap()));
}
