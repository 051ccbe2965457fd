//! Issue 32: a trial hyperband promotes to a larger budget goes on from its smaller budget's
//! run (or keeps its result when early stopping ended it) instead of training again; the
//! outcome must be the one a trial trained from the start gives, to the bit, so a study's
//! choices do not depend on the reuse.

mod common;

use std::sync::atomic::{AtomicUsize, Ordering};

use tipguard_training::data::{Role, SplitConfig};
use tipguard_training::tune::objective::{Objective, Outcome, VALIDATION_STEP};
use tipguard_training::tune::space::Config;
use tipguard_training::{TrainConfig, train};
use tipguard_trials::WindowSpec;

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
/// stage takes the core the others freed) and goes on from the previous epoch's checkpoint;
/// whatever the answers, the outcome is that of one training run for the whole budget on one
/// thread, with a budget that runs out and with one that early stopping ends.
#[test]
fn a_trial_that_changes_its_thread_count_between_epochs_gives_one_runs_outcome() {
    let data = common::dataset("tune-threads", 4, 1, 900);
    for (patience, learning_rate, epochs) in [(10, 2e-3, 6), (1, 5e-2, 12)] {
        let objective = Objective::load(
            std::slice::from_ref(&data),
            &SplitConfig::default(),
            patience,
            5,
        )
        .unwrap();
        let config = Config {
            hidden: 4,
            input_len: 10,
            output_len: 2,
            step: 4,
            dropout: 0.2,
            learning_rate,
        };
        let asked = AtomicUsize::new(0);
        let alternating = || 1 + asked.fetch_add(1, Ordering::SeqCst) % 2;
        let stepped = objective.run_with(&config, epochs, &alternating).unwrap();
        // One run of the whole budget, as the objective configures it.
        let spec = WindowSpec {
            input_len: config.input_len,
            output_len: config.output_len,
            step: config.step,
        };
        let windows = |role, spec| objective.windows(role, spec).unwrap();
        let validation = windows(
            Role::Validation,
            WindowSpec {
                step: VALIDATION_STEP,
                ..spec
            },
        );
        let cfg = TrainConfig {
            hidden: config.hidden,
            max_epochs: epochs,
            learning_rate,
            dropout: config.dropout,
            patience,
            seed: 5,
            threads: 1,
            ..TrainConfig::default()
        };
        let whole =
            train::<f32>(&cfg, &windows(Role::Train, spec), &validation, None, |_| {}).unwrap();
        let best = &whole.history[whole.best_epoch - 1];
        let case = format!("patience {patience}, {epochs} epochs");
        assert_eq!(
            stepped.val_loss.to_bits(),
            best.val_loss.to_bits(),
            "{case}"
        );
        assert_eq!(stepped.val_r2.to_bits(), best.val_r2.to_bits(), "{case}");
        assert_eq!(stepped.epochs_run, whole.history.len(), "{case}");
        assert_eq!(stepped.best_epoch, whole.best_epoch, "{case}");
        assert_eq!(
            stepped.model.to_json_string(),
            whole
                .params
                .to_model(objective.norm.normalisation.clone())
                .to_json_string(),
            "{case}"
        );
        // Asked once an epoch (and once more where early stopping ends it at a boundary).
        let asked = asked.into_inner();
        assert!(
            (whole.history.len()..=whole.history.len() + 1).contains(&asked),
            "{case}: asked {asked} times"
        );
        assert_eq!(whole.stopped_early, patience == 1, "{case}");
    }
}
