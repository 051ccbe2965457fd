//! Discovery, splits by trial, normalisation on the training split, windows of normal
//! driving, and the errors for unusable data.

mod common;

use std::collections::HashSet;

use tipguard_training::DataError;
use tipguard_training::data::{Normaliser, SplitConfig, WindowSet, imu_rate_hz, load, split};
use tipguard_trials::{AxisStats, Label, WindowSpec};

const SPEC: WindowSpec = WindowSpec {
    input_len: 10,
    output_len: 2,
    step: 3,
};

#[test]
fn a_dataset_folder_keeps_its_test_split_and_validation_comes_from_train() {
    let d = common::dataset("folders", 7, 2, 60);
    let s = split(load(&[d]).unwrap(), &SplitConfig::default()).unwrap();
    assert_eq!(s.test.len(), 2);
    assert!(
        s.test
            .iter()
            .all(|f| f.path.to_string_lossy().contains("/test/"))
    );
    assert_eq!(s.validation.len(), 1); // round(0.15 * 7)
    assert_eq!(s.train.len(), 6);
    assert!(
        s.validation
            .iter()
            .chain(&s.train)
            .all(|f| f.path.to_string_lossy().contains("/train/"))
    );
}

#[test]
fn a_flat_folder_is_split_by_whole_trials_disjointly_and_by_seed() {
    let d = common::temp_dir("flat");
    for i in 0..12 {
        common::write(
            &d.join(format!("run{}", i % 3)),
            &common::trial(&format!("t{i}"), 40, i, None),
        );
    }
    let files = load(std::slice::from_ref(&d)).unwrap();
    assert_eq!(files.len(), 12, "searched recursively");
    let s = split(files, &SplitConfig::default()).unwrap();
    let names = |fs: &[tipguard_training::data::TrialFile]| -> HashSet<_> {
        fs.iter().map(|f| f.path.clone()).collect()
    };
    let (a, b, c) = (names(&s.train), names(&s.validation), names(&s.test));
    assert_eq!(a.len() + b.len() + c.len(), 12);
    assert!(a.is_disjoint(&b) && a.is_disjoint(&c) && b.is_disjoint(&c));
    assert_eq!(c.len(), 2); // round(0.15 * 12)

    let again = split(
        load(std::slice::from_ref(&d)).unwrap(),
        &SplitConfig::default(),
    )
    .unwrap();
    assert_eq!(names(&again.test), c, "same seed, same split");
    let other = SplitConfig {
        seed: 7,
        ..SplitConfig::default()
    };
    let mut differs = false;
    for seed in 2..10 {
        let s2 = split(
            load(std::slice::from_ref(&d)).unwrap(),
            &SplitConfig { seed, ..other },
        )
        .unwrap();
        differs |= names(&s2.test) != c;
    }
    assert!(differs, "the seed moves trials between splits");
}

#[test]
fn normalisation_is_fitted_on_the_training_split_only() {
    let d = common::dataset("norm", 4, 2, 80);
    let s = split(load(&[d]).unwrap(), &SplitConfig::default()).unwrap();
    let n = Normaliser::fit(&s.train).unwrap();
    let expected = AxisStats::of_normal(s.train.iter().map(|f| &f.trial)).unwrap();
    assert_eq!(n.normalisation.mean, expected.mean.to_vec());
    assert_eq!(n.normalisation.std, expected.std.to_vec());
    let everything = AxisStats::of_normal(
        s.train
            .iter()
            .chain(&s.validation)
            .chain(&s.test)
            .map(|f| &f.trial),
    )
    .unwrap();
    assert_ne!(n.normalisation.mean, everything.mean.to_vec());
}

#[test]
fn windows_touching_slip_or_tip_over_labels_are_left_out() {
    let d = common::temp_dir("labels");
    let mut labels = vec![Label::Normal; 100];
    labels[40..50].fill(Label::Slip);
    labels[90] = Label::TipOverRisk;
    common::write(&d, &common::trial("labelled", 100, 1, Some(labels.clone())));
    let files = load(&[d]).unwrap();
    let norm = Normaliser::fit(&files).unwrap();
    let all = WindowSet::build(&files, SPEC, &norm, false).unwrap();
    let normal = WindowSet::build(&files, SPEC, &norm, true).unwrap();
    assert_eq!(all.len(), SPEC.count(100));
    for o in &normal.origins {
        let span = &labels[o.start..o.start + SPEC.span()];
        assert!(
            span.iter().all(|&l| l == Label::Normal),
            "window at {}",
            o.start
        );
    }
    let expected = SPEC
        .starts(100)
        .filter(|&s| {
            labels[s..s + SPEC.span()]
                .iter()
                .all(|&l| l == Label::Normal)
        })
        .count();
    assert_eq!(normal.len(), expected);
    assert!(normal.len() < all.len());
    // Normalised with the kernel's formula: the first input value of the first window.
    let raw = files[0].trial.samples()[0][0];
    let m = norm.normalisation.mean[0] as f32;
    let k = (1.0 / norm.normalisation.std[0]) as f32;
    assert_eq!(normal.input(0)[0], (raw - m) * k);
}

#[test]
fn a_trial_shorter_than_one_window_is_an_error_naming_it() {
    let d = common::temp_dir("short");
    let p = common::write(&d, &common::trial("short_one", 11, 1, None));
    let files = load(&[d]).unwrap();
    let norm = Normaliser::fit(&files).unwrap();
    let e = WindowSet::build(&files, SPEC, &norm, true).unwrap_err();
    assert!(
        matches!(&e, DataError::TooShort { path, samples: 11, needed: 12 } if *path == p),
        "{e}"
    );
    assert!(e.to_string().contains("short_one.csv"), "{e}");
}

#[test]
fn a_training_split_without_normal_driving_is_an_error_naming_its_files() {
    let d = common::temp_dir("all_slip");
    common::write(
        &d,
        &common::trial("slipping", 50, 1, Some(vec![Label::Slip; 50])),
    );
    let files = load(&[d]).unwrap();
    let e = Normaliser::fit(&files).unwrap_err();
    assert!(
        matches!(&e, DataError::NoNormalWindows { split: "train", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("slipping.csv"), "{e}");
}

#[test]
fn a_constant_axis_cannot_be_normalised() {
    let d = common::temp_dir("constant");
    let t = common::trial("c", 30, 1, None);
    let (meta, stamps, mut samples, _, _) = t.into_parts();
    samples.iter_mut().for_each(|s| s[4] = 0.25);
    let t = tipguard_trials::Trial::new(meta, stamps, samples, None, None).unwrap();
    common::write(&d, &t);
    let e = Normaliser::fit(&load(&[d]).unwrap()).unwrap_err();
    assert!(matches!(e, DataError::ZeroSpread { axis: "gy", .. }), "{e}");
}

#[test]
fn too_few_trials_or_none_are_errors() {
    let d = common::temp_dir("two");
    common::write(&d, &common::trial("a", 30, 1, None));
    common::write(&d, &common::trial("b", 30, 2, None));
    let e = split(
        load(std::slice::from_ref(&d)).unwrap(),
        &SplitConfig::default(),
    )
    .unwrap_err();
    assert!(
        matches!(
            e,
            DataError::TooFewTrials {
                found: 2,
                needed: 3
            }
        ),
        "{e}"
    );
    let empty = common::temp_dir("empty");
    assert!(matches!(
        load(&[empty]).unwrap_err(),
        DataError::NoTrials { .. }
    ));
    let missing = d.join("no_such_folder");
    assert!(matches!(
        load(&[missing]).unwrap_err(),
        DataError::ReadDir { .. }
    ));
}

#[test]
fn the_imu_rate_is_the_trials_and_a_trial_at_another_rate_is_named() {
    let d = common::temp_dir("rates");
    common::write(&d, &common::trial("a", 50, 1, None));
    common::write(&d, &common::trial("b", 50, 2, None));
    let files = load(std::slice::from_ref(&d)).unwrap();
    let rate = imu_rate_hz(&files).unwrap();
    assert!((rate - 100.0).abs() < 1e-9, "{rate}");

    // The same samples at 50 Hz beside them.
    let slow = common::trial("slow", 50, 3, None);
    let stamps = (0..50u64).map(|i| i * 20_000_000).collect();
    let slow = tipguard_trials::Trial::new(
        tipguard_trials::TrialMeta::named("slow"),
        stamps,
        slow.samples().to_vec(),
        None,
        None,
    )
    .unwrap();
    let p = common::write(&d, &slow);
    let files = load(&[d]).unwrap();
    let e = imu_rate_hz(&files).unwrap_err();
    assert!(
        matches!(&e, DataError::MixedRates { path, rate_hz, others_hz }
            if *path == p && (*rate_hz - 50.0).abs() < 1e-9 && (*others_hz - 100.0).abs() < 1e-9),
        "{e}"
    );
    assert!(e.to_string().contains("slow.csv"), "{e}");
}

#[test]
fn mcap_recordings_are_training_data_beside_csv_trials() {
    // A black box is read as the convert command reads it: here a trial written to MCAP (the
    // reader is the same for a supervisor's black box and a ROS 2 bag's Imu topic, whose own
    // tests are blackbox's).
    let d = common::temp_dir("mcap");
    let csv = common::trial("csv", 40, 1, None);
    common::write(&d, &csv);
    let recorded = common::trial("recorded", 50, 2, None);
    let mcap = d.join("drive").join("recorded.mcap");
    std::fs::create_dir_all(mcap.parent().unwrap()).unwrap();
    tipguard_blackbox::write_trial(&recorded, &mcap).unwrap();
    let files = load(std::slice::from_ref(&d)).unwrap();
    assert_eq!(files.len(), 2);
    let from_mcap = files.iter().find(|f| f.path == mcap).unwrap();
    assert_eq!(from_mcap.trial.samples(), recorded.samples());
    assert_eq!(from_mcap.trial.stamps_ns(), recorded.stamps_ns());
    assert_eq!(from_mcap.left_out, None);
    // A damaged MCAP file is refused naming it.
    std::fs::write(d.join("broken.mcap"), b"not an mcap file").unwrap();
    let e = load(std::slice::from_ref(&d)).unwrap_err();
    assert!(e.to_string().contains("broken.mcap"), "{e}");
}
