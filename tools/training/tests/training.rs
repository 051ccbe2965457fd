//! The training loop and the whole job: determinism for a seed whatever the thread count,
//! learning, early stopping, dropout, calibration written into the model file, and the
//! trained model's agreement with the deployed kernel and the f64 reference.

mod common;

use tipguard_lstm_kernel::{ModelFile, reference};
use tipguard_training::calibrate::{PAPER_MAE, PAPER_MSE, ThresholdRule, quantile};
use tipguard_training::data::{Normaliser, WindowSet, load};
use tipguard_training::pipeline::{Job, kernel_predict, run};
use tipguard_training::train::{evaluate_r2, predict};
use tipguard_training::{Pass, TrainConfig, TrainError, Trained, train, train_on};
use tipguard_trials::WindowSpec;

const SPEC: WindowSpec = WindowSpec {
    input_len: 10,
    output_len: 2,
    step: 4,
};

fn windows(name: &str) -> (WindowSet, WindowSet) {
    let d = common::temp_dir(name);
    for i in 0..4 {
        common::write(&d, &common::trial(&format!("t{i}"), 300, i, None));
    }
    let files = load(&[d]).unwrap();
    let norm = Normaliser::fit(&files[..3]).unwrap();
    (
        WindowSet::build(&files[..3], SPEC, &norm, true).unwrap(),
        WindowSet::build(&files[3..], SPEC, &norm, true).unwrap(),
    )
}

fn tiny(seed: u64, threads: usize) -> TrainConfig {
    TrainConfig {
        hidden: 5,
        max_epochs: 4,
        patience: 10,
        seed,
        threads,
        ..TrainConfig::default()
    }
}

fn fit(cfg: &TrainConfig, t: &WindowSet, v: &WindowSet) -> Trained<f32> {
    train::<f32>(cfg, t, v, None, |_| {}).unwrap()
}

#[test]
fn same_seed_same_model_bit_for_bit_with_one_thread_or_two() {
    let (t, v) = windows("loop1");
    let a = fit(&tiny(3, 1), &t, &v);
    let b = fit(&tiny(3, 2), &t, &v);
    let c = fit(&tiny(3, 2), &t, &v);
    assert_eq!(a.params.values, b.params.values);
    assert_eq!(b.params.values, c.params.values);
    assert_eq!(a.history.len(), b.history.len());
    for (x, y) in a.history.iter().zip(&b.history) {
        assert_eq!(x.train_loss, y.train_loss);
        assert_eq!(x.val_loss, y.val_loss);
    }
    let d = fit(&tiny(4, 2), &t, &v);
    assert_ne!(
        a.params.values, d.params.values,
        "another seed, another model"
    );
}

#[test]
fn dropout_is_deterministic_for_a_seed_too() {
    let (t, v) = windows("loop2");
    let cfg = |threads| TrainConfig {
        dropout: 0.2,
        ..tiny(5, threads)
    };
    let a = fit(&cfg(1), &t, &v);
    let b = fit(&cfg(2), &t, &v);
    assert_eq!(a.params.values, b.params.values);
    let plain = fit(&tiny(5, 2), &t, &v);
    assert_ne!(
        a.params.values, plain.params.values,
        "dropout changes the run"
    );
}

#[test]
fn training_lowers_the_loss_and_keeps_the_best_epoch() {
    let (t, v) = windows("loop3");
    let cfg = TrainConfig {
        max_epochs: 12,
        learning_rate: 0.01,
        ..tiny(1, 2)
    };
    let r = fit(&cfg, &t, &v);
    let h = &r.history;
    assert!(
        h.last().unwrap().train_loss < 0.5 * h[0].train_loss,
        "{h:?}"
    );
    let best = h
        .iter()
        .min_by(|a, b| a.val_loss.total_cmp(&b.val_loss))
        .unwrap();
    assert_eq!(r.best_epoch, best.epoch);
    // The kept parameters are the best epoch's: their validation loss is the best one.
    let pred = predict(&r.params, &v, 1);
    let loss = tipguard_training::train::mse(&v.targets, &pred);
    assert_eq!(loss, best.val_loss);
    assert!(evaluate_r2(&r.params, &v, 2).overall > 0.5);
}

#[test]
fn early_stopping_ends_a_run_that_stops_improving() {
    let (t, v) = windows("loop4");
    let cfg = TrainConfig {
        max_epochs: 50,
        patience: 1,
        min_rel_improvement: 0.5, // nothing after the first epoch counts as better
        ..tiny(1, 2)
    };
    let r = fit(&cfg, &t, &v);
    assert!(r.stopped_early);
    assert_eq!(r.history.len(), 2);
    assert_eq!(r.best_epoch, 1);
}

#[test]
fn bad_configs_and_empty_sets_are_refused() {
    let (t, v) = windows("loop5");
    let bad = TrainConfig {
        dropout: 1.0,
        ..tiny(1, 1)
    };
    let e = train::<f32>(&bad, &t, &v, None, |_| {}).unwrap_err();
    assert!(
        matches!(
            e,
            TrainError::Config {
                field: "dropout",
                ..
            }
        ),
        "{e}"
    );
    let three = TrainConfig {
        threads: 3,
        ..tiny(1, 1)
    };
    assert!(train::<f32>(&three, &t, &v, None, |_| {}).is_err());
    let mut empty = v.clone();
    empty.inputs.clear();
    empty.targets.clear();
    empty.origins.clear();
    let e = train::<f32>(&tiny(1, 1), &t, &empty, None, |_| {}).unwrap_err();
    assert_eq!(
        e,
        TrainError::NoWindows {
            split: "validation"
        }
    );
}

fn job(data: std::path::PathBuf, thresholds: ThresholdRule) -> Job {
    Job {
        data: vec![data],
        window: SPEC,
        train: TrainConfig {
            max_epochs: 3,
            ..tiny(2, 2)
        },
        split: Default::default(),
        thresholds,
        calibration_step: 1,
    }
}

#[test]
fn the_job_writes_quantile_thresholds_and_the_model_agrees_with_the_kernel() {
    let d = common::dataset("job", 6, 2, 200);
    let o = run(&job(d, ThresholdRule::Quantile(0.95)), |_| {}).unwrap();
    let th = o.model.thresholds.clone().expect("calibrated");
    for k in 0..6 {
        assert_eq!(th.mse[k], quantile(&o.calibration.mse[k], 0.95));
        assert_eq!(th.mae[k], quantile(&o.calibration.mae[k], 0.95));
    }
    // Calibration scores every training window (step 1), normal ones.
    let expected: usize = o
        .splits
        .train
        .iter()
        .map(|f| f.trial.len() - SPEC.span() + 1)
        .sum();
    assert_eq!(o.calibration.len(), expected);

    // The file round-trips and loads; training forward, kernel and reference agree.
    // serde_json (without its `float_roundtrip` feature) may read a weight back an ulp off.
    let model = ModelFile::from_json_str(&o.model.to_json_string()).unwrap();
    assert_eq!(model.architecture, o.model.architecture);
    let back = tipguard_training::Params::<f64>::from_model(&model);
    let here = tipguard_training::Params::<f64>::from_model(&o.model);
    for (a, b) in back.values.iter().zip(&here.values) {
        assert!((a - b).abs() <= 1e-15 * b.abs().max(1e-30), "{a} vs {b}");
    }
    let test = &o.windows[2];
    let ours = predict(&o.trained.params, test, 1);
    let kernel = kernel_predict(&model, test);
    let worst = ours
        .iter()
        .zip(&kernel)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f32::max);
    assert!(worst < 1e-4, "training forward vs kernel: {worst}");
    let f = &o.splits.test[0].trial;
    let raw: Vec<f64> = f.samples()[..SPEC.input_len]
        .iter()
        .flatten()
        .map(|&x| f64::from(x))
        .collect();
    let r = reference::forecast(&model, &raw).unwrap();
    let k = &kernel[..r.len()];
    assert!(
        r.iter()
            .zip(k)
            .all(|(a, b)| (a - f64::from(*b)).abs() < 1e-4)
    );
    assert!(o.test.r2.overall.is_finite() && o.test.r2.overall <= 1.0);
}

#[test]
fn the_papers_threshold_table_is_an_option() {
    let d = common::dataset("paper_th", 4, 1, 120);
    let o = run(&job(d, ThresholdRule::Paper), |_| {}).unwrap();
    let th = o.model.thresholds.unwrap();
    assert_eq!(th.mse, PAPER_MSE.to_vec());
    assert_eq!(th.mae, PAPER_MAE.to_vec());
}

/// Training with the batched passes must give the model the window-at-a-time passes give,
/// bit for bit, with and without dropout, on one thread and two: the batched trainer is a
/// faster way to the same parameters, and a study resumed across the change sees the same
/// trials. Batches of 19 split into parts of 10 and 9 windows, so each part runs a full
/// pass of 8 and a partial one.
#[test]
fn batched_and_window_at_a_time_training_give_the_same_model() {
    let (t, v) = windows("batched");
    for (dropout, threads) in [(0.0, 2), (0.2, 1), (0.2, 2)] {
        let cfg = |pass| TrainConfig {
            batch_size: 19,
            dropout,
            pass,
            ..tiny(7, threads)
        };
        let a = fit(&cfg(Pass::Batched), &t, &v);
        let b = fit(&cfg(Pass::WindowAtATime), &t, &v);
        let differ = a
            .params
            .values
            .iter()
            .zip(&b.params.values)
            .filter(|(x, y)| x.to_bits() != y.to_bits())
            .count();
        assert_eq!(
            differ, 0,
            "dropout {dropout}, {threads} threads: {differ} parameters differ"
        );
        let losses = |t: &Trained<f32>| {
            t.history
                .iter()
                .map(|e| [e.train_loss, e.val_loss, e.val_r2].map(f64::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(
            losses(&a),
            losses(&b),
            "dropout {dropout}, {threads} threads"
        );
    }
}

/// The bits of a run: every parameter kept, and every epoch's losses.
fn run_bits(t: &Trained<f32>) -> (Vec<u32>, Vec<[u64; 3]>, usize, bool) {
    (
        t.params.values.iter().map(|x| x.to_bits()).collect(),
        t.history
            .iter()
            .map(|e| [e.train_loss, e.val_loss, e.val_r2].map(f64::to_bits))
            .collect(),
        t.best_epoch,
        t.stopped_early,
    )
}

/// Issue 32: hyperband promotes a configuration to a larger budget; going on from where its
/// smaller budget stopped must give the bits of the larger budget run from the start, so a
/// study that reuses the work chooses exactly what one that trains again chooses. With and
/// without dropout, one thread and two, and with a patience that ends the longer run right
/// after the checkpoint's last epoch (the run of the smaller budget cannot stop early at its
/// own last epoch; the longer one can).
#[test]
fn going_on_from_a_checkpoint_gives_the_bits_of_the_longer_run() {
    let (t, v) = windows("checkpoint");
    // The last case counts no improvement under 90 %: its best stays epoch 1, so the short
    // run ends at epoch 3 with patience 2 used up, and the long run stops right there.
    let cases = [
        (0.0, 2, 10, 0.0),
        (0.2, 1, 10, 0.0),
        (0.2, 2, 1, 0.0),
        (0.0, 1, 2, 0.9),
    ];
    let mut at_the_edge = 0;
    for (dropout, threads, patience, min_rel_improvement) in cases {
        let cfg = |max_epochs| TrainConfig {
            max_epochs,
            dropout,
            patience,
            min_rel_improvement,
            ..tiny(11, threads)
        };
        let whole = fit(&cfg(7), &t, &v);
        let short = fit(&cfg(3), &t, &v);
        let case = format!("dropout {dropout}, {threads} threads, patience {patience}");
        let Some(checkpoint) = short.checkpoint.clone() else {
            // Early stopping ended the short run: the long one stops at the same epoch.
            assert!(short.stopped_early, "{case}");
            assert_eq!(run_bits(&short), run_bits(&whole), "{case}");
            continue;
        };
        assert_eq!(checkpoint.epochs(), 3, "{case}");
        let mut longer = cfg(7);
        longer.threads = 3 - threads;
        let went_on = train_on::<f32>(&longer, &t, &v, checkpoint, |_| {}).unwrap();
        assert_eq!(run_bits(&went_on), run_bits(&whole), "{case}");
        at_the_edge += usize::from(whole.stopped_early && whole.history.len() == 3);
    }
    assert_eq!(at_the_edge, 1, "one case stops right after the checkpoint");
    // Another configuration, or fewer epochs than it ran, cannot go on from it.
    let short = fit(&tiny(11, 1), &t, &v);
    let other = TrainConfig {
        learning_rate: 2e-3,
        ..tiny(11, 1)
    };
    let fewer = TrainConfig {
        max_epochs: 2,
        ..tiny(11, 1)
    };
    for asked in [other, fewer] {
        let cp = short
            .checkpoint
            .clone()
            .expect("4 epochs, patience 10: not stopped early");
        assert!(matches!(
            train_on::<f32>(&asked, &t, &v, cp, |_| {}),
            Err(TrainError::Checkpoint { .. })
        ));
    }
}
