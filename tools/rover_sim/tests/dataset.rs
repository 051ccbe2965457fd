//! The default dataset's shape, and writing a dataset.

use std::collections::HashSet;

use tipguard_rover_sim::{
    DYNAMIC_FAMILIES, DatasetEntry, HELD_OUT_SEED_BASE, SCENARIOS, Split, Variant, default_dataset,
    dynamic_dataset, dynamic_scenario_names, dynamic_variant, scenario, write_dataset,
};

fn is_dynamic(name: &str) -> bool {
    dynamic_variant(name).is_some()
}

#[test]
fn default_dataset_is_paper_like_and_held_out_by_construction() {
    let d = default_dataset();
    assert!(d.len() >= 10);
    let planned_s: f32 = d.iter().map(|e| e.scenario.duration_s).sum();
    assert!(planned_s >= 2500.0, "{planned_s} s planned");
    let stems: HashSet<_> = d.iter().map(|e| (e.split, e.file_stem())).collect();
    assert_eq!(stems.len(), d.len(), "file names are unique");
    let train: Vec<&DatasetEntry> = d.iter().filter(|e| e.split == Split::Train).collect();
    let test: Vec<&DatasetEntry> = d.iter().filter(|e| e.split == Split::Test).collect();
    assert!(train.iter().all(|e| e.seed < HELD_OUT_SEED_BASE));
    assert!(test.iter().all(|e| e.seed >= HELD_OUT_SEED_BASE));
    // Held-out terrains differ from every training terrain of the same scenario.
    for t in &test {
        for r in train.iter().filter(|r| r.scenario.name == t.scenario.name) {
            assert_ne!(
                t.scenario.terrain, r.scenario.terrain,
                "{}",
                t.scenario.name
            );
        }
    }
    // The paper's three test trials are held out: two near tip-overs and a slip.
    for name in [
        "near_tip_over_descent",
        "near_tip_over_rock_descent",
        "slip_loose_slope",
    ] {
        assert!(test.iter().any(|e| e.scenario.name == name), "{name}");
    }
}

#[test]
fn write_dataset_writes_trials_and_a_manifest_independent_of_threads() {
    let mut short = scenario("flat").unwrap();
    short.duration_s = 1.5;
    let entries: Vec<DatasetEntry> = [(1, Split::Train), (2, Split::Train), (1001, Split::Test)]
        .into_iter()
        .map(|(seed, split)| DatasetEntry {
            scenario: short.clone(),
            seed,
            split,
        })
        .collect();
    let base = std::env::temp_dir().join(format!("tipguard-dataset-{}", std::process::id()));
    let (one, two) = (base.join("one"), base.join("two"));
    let mut seen = Vec::new();
    let m1 = write_dataset(&entries, &one, 1, |p| seen.push(p.done)).unwrap();
    let m2 = write_dataset(&entries, &two, 2, |_| {}).unwrap();
    assert_eq!(seen, vec![1, 2, 3]);
    assert_eq!(m1, m2);
    assert_eq!(m1.len(), 3);
    for e in &entries {
        let a = std::fs::read(e.csv_path(&one)).unwrap();
        let b = std::fs::read(e.csv_path(&two)).unwrap();
        assert!(a == b, "{}", e.file_stem());
    }
    assert!(one.join("test/flat_s1001.csv").exists());
    assert!(one.join("manifest.json").exists());
    let _ = std::fs::remove_dir_all(&base);
}

/// The held-out trials show what their scenarios name (their seeds were chosen for it, as
/// some outcomes are chaotic): this pins the dataset's description.
#[test]
fn held_out_trials_show_their_events() {
    let test: Vec<DatasetEntry> = default_dataset()
        .into_iter()
        .filter(|e| e.split == Split::Test && e.scenario.name != "waypoints_rough")
        // The dynamic families' held-out outcomes are not chosen (see the next test).
        .filter(|e| !is_dynamic(&e.scenario.name))
        .collect();
    let results: Vec<(String, tipguard_trials::Events)> = std::thread::scope(|s| {
        let handles: Vec<_> = test
            .iter()
            .map(|e| {
                s.spawn(move || {
                    let t = tipguard_rover_sim::simulate(&e.scenario, e.seed).unwrap();
                    (e.file_stem(), tipguard_rover_sim::events(&t))
                })
            })
            .collect();
        handles.into_iter().map(|h| h.join().unwrap()).collect()
    });
    for (stem, e) in results {
        if stem.starts_with("tip_over") {
            assert!(
                e.point_of_no_return.is_some(),
                "{stem}: no point of no return"
            );
        } else if stem.starts_with("slip") {
            assert!(!e.slip_intervals.is_empty(), "{stem}: no slip");
            assert!(e.risk_onsets.is_empty(), "{stem}: risk");
        } else {
            assert!(!e.risk_onsets.is_empty(), "{stem}: no risk onset");
            assert!(e.point_of_no_return.is_none(), "{stem}: tipped");
        }
    }
}

/// Each dynamic family shows, on every training seed, what its variants name: the tip-over
/// tips (with a point of no return after a risk onset), the near miss dips below the risk
/// margin and recovers, the twin stays normal (the slip twin slips, with no risk). The
/// held-out seeds are simulated by the evaluation, as they fall.
#[test]
fn dynamic_families_show_their_outcomes_on_the_training_seeds() {
    let train: Vec<DatasetEntry> = dynamic_dataset()
        .into_iter()
        .filter(|e| e.split == Split::Train)
        .collect();
    assert_eq!(train.len(), DYNAMIC_FAMILIES.len() * 3 * 3);
    // The catalogue's list names every dynamic scenario.
    for name in dynamic_scenario_names() {
        assert!(SCENARIOS.contains(&name.as_str()), "{name}");
    }
    let next = std::sync::atomic::AtomicUsize::new(0);
    let results = std::sync::Mutex::new(Vec::new());
    std::thread::scope(|s| {
        for _ in 0..2 {
            s.spawn(|| {
                while let Some(e) =
                    train.get(next.fetch_add(1, std::sync::atomic::Ordering::Relaxed))
                {
                    let t = tipguard_rover_sim::simulate(&e.scenario, e.seed).unwrap();
                    let events = tipguard_rover_sim::events(&t);
                    results.lock().unwrap().push((e.clone(), events));
                }
            });
        }
    });
    let mut wrong = Vec::new();
    for (e, ev) in results.into_inner().unwrap() {
        let (family, variant) = dynamic_variant(&e.scenario.name).unwrap();
        let ok = match variant {
            Variant::TipOver => {
                ev.point_of_no_return.is_some()
                    && ev.risk_onsets.first().map(|o| o.index)
                        <= ev.point_of_no_return.map(|p| p.index)
            }
            Variant::NearMiss => !ev.risk_onsets.is_empty() && ev.point_of_no_return.is_none(),
            Variant::Twin if family == "slip_cross_slope" => {
                ev.risk_onsets.is_empty() && !ev.slip_intervals.is_empty()
            }
            Variant::Twin => ev.risk_onsets.is_empty() && ev.point_of_no_return.is_none(),
        };
        if !ok {
            wrong.push(format!(
                "{}: onsets {:?}, pnr {:?}, slips {}",
                e.file_stem(),
                ev.risk_onsets.iter().map(|o| o.index).collect::<Vec<_>>(),
                ev.point_of_no_return.map(|p| p.index),
                ev.slip_intervals.len()
            ));
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
}
