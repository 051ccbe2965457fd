//! Issue 32: a trial hyperband promotes to a larger budget goes on from its smaller budget's
//! run (or keeps its result when early stopping ended it) instead of training again; the
//! outcome must be the one a trial trained from the start gives, to the bit, so a study's
//! choices do not depend on the reuse.

mod common;

use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::time::Duration;

use tipguard_training::data::{Role, SplitConfig};
use tipguard_training::tune::objective::{Objective, Outcome, Saving, VALIDATION_STEP};
use tipguard_training::tune::space::Config;
use tipguard_training::{TrainConfig, train};
use tipguard_trials::WindowSpec;

/// The outcome's bits, without its timing (the model file as a hash, so that a failure
/// prints two numbers rather than two model files).
fn bits(o: &Outcome) -> (u64, u64, usize, usize, u64) {
    use std::hash::{Hash, Hasher};
    let mut model = std::hash::DefaultHasher::new();
    o.model.to_json_string().hash(&mut model);
    (
        o.val_loss.to_bits(),
        o.val_r2.to_bits(),
        o.epochs_run,
        o.best_epoch,
        model.finish(),
    )
}

/// The objective every test here trains on: `data`'s default split, with `patience` and
/// `seed`.
fn objective(data: &std::path::Path, patience: usize, seed: u64) -> Objective {
    Objective::load(
        &[data.to_path_buf()],
        &SplitConfig::default(),
        patience,
        seed,
    )
    .unwrap()
}

/// The small configuration every test here trains.
fn small(dropout: f64, learning_rate: f64) -> Config {
    Config {
        hidden: 4,
        input_len: 10,
        output_len: 2,
        step: 4,
        dropout,
        learning_rate,
    }
}

#[test]
fn a_promoted_trial_gives_the_outcome_of_one_trained_from_the_start() {
    let data = common::dataset("tune-reuse", 4, 1, 900);
    let load = |patience| objective(&data, patience, 5);
    // Patience 10 never stops these budgets early: each promotion goes on from a checkpoint.
    // Patience 1 with a large learning rate does: a promotion after it keeps the
    // early-stopped outcome.
    let mut kinds = Vec::new();
    for (patience, learning_rate) in [(10, 2e-3), (1, 5e-2)] {
        let config = small(0.1, learning_rate);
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
        let objective = objective(&data, patience, 5);
        let config = small(0.2, learning_rate);
        let asked = AtomicUsize::new(0);
        let alternating = || 1 + asked.fetch_add(1, Ordering::SeqCst) % 2;
        let stepped = objective
            .run_with(&config, epochs, &alternating, None)
            .unwrap();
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

/// A trial saves where it is while it trains and where it ends ([`Saving`]); a search killed
/// in the middle of the trial, or before the next stage promotes it, puts the saved bytes back
/// in a new objective ([`Objective::restore`]) and goes on: every saved point gives the outcome
/// of one uninterrupted run, to the bit, with a budget that runs out and one that early
/// stopping ends, and at a larger budget after the end.
#[test]
fn a_trial_restored_from_its_saved_bytes_gives_the_outcome_of_one_uninterrupted_run() {
    let data = common::dataset("tune-saved", 4, 1, 900);
    let load = |patience| objective(&data, patience, 5);
    let mut kinds = Vec::new();
    for (patience, learning_rate, epochs, larger) in [(10, 2e-3, 6, 9), (1, 5e-2, 12, 20)] {
        let config = small(0.2, learning_rate);
        let saved = Mutex::new(Vec::new());
        let save = |epochs, bytes| saved.lock().unwrap().push((epochs, bytes));
        let saving = Saving {
            every: Duration::ZERO,
            save: &save,
        };
        let whole = load(patience)
            .run_with(&config, epochs, &|| 1, Some(&saving))
            .unwrap();
        let saved = saved.into_inner().unwrap();
        let case = format!("patience {patience}, {epochs} epochs");
        // Saved after every epoch (every: zero), and the end: the last epoch's checkpoint,
        // or, where early stopping ends the run, the early-stopped outcome after it.
        let mut trained: Vec<usize> = saved.iter().map(|s| s.0).collect();
        trained.dedup();
        assert_eq!(
            trained,
            (1..=whole.epochs_run).collect::<Vec<_>>(),
            "{case}"
        );
        for (k, (trained, bytes)) in saved.iter().enumerate() {
            let resumed = load(patience);
            assert_eq!(
                resumed.restore(&config, epochs, bytes).unwrap(),
                *trained,
                "{case}"
            );
            assert!(resumed.holds(&config));
            // The trial asks for its threads once an epoch: it trains only the epochs after
            // the save (training from the start would give the same bits, at full cost).
            let asked = AtomicUsize::new(0);
            let counted = || {
                asked.fetch_add(1, Ordering::SeqCst);
                2
            };
            let o = resumed.run_with(&config, epochs, &counted, None).unwrap();
            assert_eq!(bits(&o), bits(&whole), "{case}, from save {k}");
            let asked = asked.into_inner();
            assert!(
                asked <= whole.epochs_run - trained + 1,
                "{case}, from save {k} after {trained} epochs: {asked} epochs asked"
            );
        }
        // Killed after its end was saved and before its result was stored, the resumed
        // trial trains nothing more and reports the whole run's training time, not the
        // seconds since its resume.
        let (_, end) = saved.last().unwrap();
        let resumed = load(patience);
        resumed.restore(&config, epochs, end).unwrap();
        let again = resumed.run_with(&config, epochs, &|| 1, None).unwrap();
        assert!(
            again.train_seconds >= whole.train_seconds,
            "{case}: {} s reported after the resume, {} s trained",
            again.train_seconds,
            whole.train_seconds
        );
        // The end, promoted to a larger budget after a resume.
        let resumed = load(patience);
        resumed.restore(&config, larger, end).unwrap();
        assert_eq!(
            bits(&resumed.run(&config, larger, 1).unwrap()),
            bits(&load(patience).run(&config, larger, 1).unwrap()),
            "{case}, promoted to {larger}"
        );
        kinds.push(whole.epochs_run < epochs);
    }
    assert_eq!(kinds, [false, true], "a whole budget, then an early stop");
}

/// A refusal case: what it is, the configuration, patience, seed and budget asked, the
/// bytes, and words the reason must hold.
type Refusal<'a> = (&'a str, Config, usize, u64, usize, &'a [u8], &'a str);

/// Saved bytes that are not a run of this configuration on this objective, or not a saved
/// run at all (cut short, a byte changed, another format), are refused with the reason,
/// never put back and never a panic: the trial then trains from the start, to the same bits.
/// Both kinds of saved run: a checkpoint (its budget ran out) and an early-stopped outcome.
#[test]
fn a_saved_run_that_does_not_fit_is_refused_and_the_trial_trains_from_the_start() {
    let data = common::dataset("tune-refused", 4, 1, 900);
    // The same trials, each 20 samples shorter: other data, the same configurations.
    let other = common::dataset("tune-refused-other", 4, 1, 880);
    // (patience, learning rate, budget): a budget that runs out, and one early stopping ends.
    for (patience, learning_rate, budget) in [(10, 2e-3, 2), (1, 5e-2, 12)] {
        let load = |patience, seed| objective(&data, patience, seed);
        let config = small(0.1, learning_rate);
        let saved = Mutex::new(Vec::new());
        let save = |epochs, bytes| saved.lock().unwrap().push((epochs, bytes));
        let saving = Saving {
            every: Duration::from_secs(3600),
            save: &save,
        };
        let o = load(patience, 5)
            .run_with(&config, budget, &|| 1, Some(&saving))
            .unwrap();
        let stopped = o.epochs_run < budget;
        assert_eq!(stopped, patience == 1, "the kinds of saved run");
        let (trained, bytes) = saved.into_inner().unwrap().pop().unwrap();
        let kind = if stopped {
            "early-stopped"
        } else {
            "checkpoint"
        };
        let fresh = bits(&load(patience, 5).run(&config, budget + 1, 1).unwrap());
        let mut cut = bytes.clone();
        cut.truncate(bytes.len() / 2);
        let mut changed = bytes.clone();
        let at = changed.len() - 9;
        changed[at] ^= 1;
        let mut tagged = bytes.clone();
        tagged[7] ^= 1;
        let cases: [Refusal; 11] = [
            (
                "more units",
                Config {
                    hidden: 5,
                    ..config
                },
                patience,
                5,
                budget,
                &bytes,
                "cannot go on",
            ),
            (
                "a longer input",
                Config {
                    input_len: 12,
                    ..config
                },
                patience,
                5,
                budget,
                &bytes,
                "cannot go on",
            ),
            (
                "another step",
                Config { step: 5, ..config },
                patience,
                5,
                budget,
                &bytes,
                "cannot go on",
            ),
            (
                "another rate",
                Config {
                    learning_rate: 1e-3,
                    ..config
                },
                patience,
                5,
                budget,
                &bytes,
                "cannot go on",
            ),
            (
                "another seed",
                config,
                patience,
                6,
                budget,
                &bytes,
                "cannot go on",
            ),
            (
                "another patience",
                config,
                patience + 1,
                5,
                budget,
                &bytes,
                "cannot go on",
            ),
            (
                "a smaller budget",
                config,
                patience,
                5,
                trained - 1,
                &bytes,
                "cannot go on",
            ),
            (
                "cut short",
                config,
                patience,
                5,
                budget,
                &cut,
                "does not match its hash",
            ),
            (
                "a byte changed",
                config,
                patience,
                5,
                budget,
                &changed,
                "does not match its hash",
            ),
            (
                "another format",
                config,
                patience,
                5,
                budget,
                &tagged,
                "format tag",
            ),
            ("nothing", config, patience, 5, budget, &[], "format tag"),
        ];
        for (what, c, patience, seed, budget, b, says) in cases {
            let objective = load(patience, seed);
            let e = objective.restore(&c, budget, b).unwrap_err().to_string();
            assert!(e.contains(says), "{kind}, {what}: {e}");
            assert!(!objective.holds(&c), "{kind}, {what}: nothing put back");
        }
        // A run of the same configuration on other data (the study's data fingerprint
        // guards this too; the objective does not lean on it).
        let elsewhere = objective(&other, patience, 5);
        let e = elsewhere
            .restore(&config, budget, &bytes)
            .unwrap_err()
            .to_string();
        assert!(e.contains("other data"), "{kind}, other data: {e}");
        assert!(
            !elsewhere.holds(&config),
            "{kind}, other data: nothing put back"
        );
        // Every shorter prefix is refused too, without a panic.
        for len in (0..bytes.len()).step_by(37) {
            let refused = load(patience, 5).restore(&config, budget, &bytes[..len]);
            assert!(refused.is_err(), "{kind}: {len} bytes");
        }
        // After a refusal the trial trains from the start.
        let objective = load(patience, 5);
        assert!(objective.restore(&config, budget, &changed).is_err());
        assert_eq!(
            bits(&objective.run(&config, budget + 1, 1).unwrap()),
            fresh,
            "{kind}"
        );
        // The bytes themselves are sound: put back, the trial goes on from them.
        let objective = load(patience, 5);
        assert_eq!(objective.restore(&config, budget, &bytes).unwrap(), trained);
        assert_eq!(
            bits(&objective.run(&config, budget + 1, 1).unwrap()),
            fresh,
            "{kind}"
        );
    }
}
