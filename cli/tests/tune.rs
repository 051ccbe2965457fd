//! `tipguard tune` end to end on a small synthetic dataset: a study killed with SIGKILL in
//! the middle and resumed ends with the same trials, the same chosen configuration and the
//! same model file as one never interrupted; BOHB's model proposes once a budget has enough
//! results; a study is never overwritten, nor resumed with other settings or by another
//! format's trainer.

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use tipguard_training::tune::FORMAT;
use tipguard_training::tune::db::{Db, Origin, Slot, Status, TrialRow};

use tipguard_tests::{TempDir, fixtures::write_trial};

const TIPGUARD: &str = env!("CARGO_BIN_EXE_tipguard");

/// Two parameters, budgets of 1, 2 and 4 epochs: 6 iterations are 18 configurations and 26
/// runs, and from the fifth iteration BOHB has enough results at one budget to model.
const SPACE: &str = "\
[budget]
min_epochs = 1
max_epochs = 4
eta = 2
[parameters]
hidden = { int = [2, 8] }
input_len = { choices = [8, 12] }
";
const ITERATIONS: &str = "6";
/// Runs committed before the kill: the first four iterations are 20 runs, so the kill
/// lands in the fifth, the first the model proposes in.
const KILL_AFTER: usize = 21;

fn dataset(dir: &Path) -> PathBuf {
    let data = dir.join("data");
    for i in 0..6 {
        write_trial(&data.join("train"), &format!("tr{i}"), 12_000, i);
    }
    write_trial(&data.join("test"), "te0", 600, 9);
    std::fs::write(dir.join("space.toml"), SPACE).unwrap();
    data
}

fn args<'a>(dir: &'a Path, data: &'a Path, out: &'a Path) -> Vec<String> {
    [
        "tune",
        "--data",
        data.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--space",
        dir.join("space.toml").to_str().unwrap(),
        "--iterations",
        ITERATIONS,
        "--seed",
        "3",
        "--quiet",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect()
}

fn tipguard(args: &[String]) -> std::process::Output {
    Command::new(TIPGUARD).args(args).output().unwrap()
}

fn trials(out: &Path) -> Vec<TrialRow> {
    Db::open_existing(&out.join("study.sqlite"))
        .unwrap()
        .trials()
        .unwrap()
}

/// What a trial decided, without its timings.
fn decided(rows: &[TrialRow]) -> Vec<String> {
    let mut v: Vec<String> = rows
        .iter()
        .map(|r| {
            format!(
                "{:?} {} {:?} {:?} {:?} {:?} {:?} {:?} {:?} {:?}",
                r.slot,
                r.epochs,
                r.config,
                r.origin,
                r.status,
                r.val_loss,
                r.val_r2,
                r.epochs_run,
                r.best_epoch,
                r.vector
            )
        })
        .collect();
    v.sort();
    v
}

#[test]
fn a_study_killed_with_sigkill_resumes_to_the_same_trials_and_model_as_an_uninterrupted_one() {
    let dir = TempDir::new("tune-kill");
    let data = dataset(dir.path());
    let whole = dir.path().join("whole");
    let o = tipguard(&args(dir.path(), &data, &whole));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains("18 configurations, 26 training runs"),
        "{stdout}"
    );
    let reference = trials(&whole);
    assert_eq!(reference.len(), 26);
    assert!(reference.iter().all(|r| r.status == Status::Done));
    // BOHB's density model proposed some of the later configurations, never the first ones.
    let from_model: Vec<&TrialRow> = reference
        .iter()
        .filter(|r| r.origin == Origin::Model)
        .collect();
    assert!(
        !from_model.is_empty(),
        "no configuration came from the model"
    );
    assert!(from_model.iter().all(|r| r.slot.iteration >= 4));

    // The same study, killed in its fifth iteration, where the model proposes: the resumed
    // run must refit the model from the stored results to propose the same.
    let cut = dir.path().join("cut");
    let mut child = Command::new(TIPGUARD)
        .args(args(dir.path(), &data, &cut))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let db = cut.join("study.sqlite");
    let t0 = Instant::now();
    loop {
        let done = db
            .is_file()
            .then(|| {
                Db::open_existing(&db)
                    .ok()
                    .and_then(|d| d.trials().ok())
                    .map(|rows| rows.iter().filter(|r| r.status == Status::Done).count())
            })
            .flatten()
            .unwrap_or(0);
        if done >= KILL_AFTER {
            break;
        }
        assert!(
            child.try_wait().unwrap().is_none(),
            "the study ended before it was killed"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(300),
            "the study made no progress"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    child.kill().unwrap(); // SIGKILL
    child.wait().unwrap();
    let killed = trials(&cut);
    let finished = killed
        .iter()
        .filter(|r| r.status != Status::Running)
        .count();
    assert!(
        (KILL_AFTER..26).contains(&finished),
        "{finished} trials finished before the kill"
    );
    assert!(!cut.join("model.json").exists());
    // Each trial of the killed iteration that finished left its end in the store (saved
    // before the trial's row is finished), for its next stage to go on from after the
    // resume; earlier iterations' saved runs are gone (no later stage needs them).
    let last = killed.iter().map(|r| r.slot.iteration).max().unwrap();
    let store = Db::open_existing(&db).unwrap();
    for r in killed.iter().filter(|r| r.status == Status::Done) {
        let saved = store.saved_run(r.slot.iteration, r.slot.config_id).unwrap();
        assert_eq!(
            saved.is_some_and(|b| !b.is_empty()),
            r.slot.iteration == last,
            "the saved run of {:?} (the last iteration is {last})",
            r.slot
        );
    }
    drop(store);

    // Not without --resume, and not with other settings.
    let o = tipguard(&args(dir.path(), &data, &cut));
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("already holds a study") && err.contains("--resume"),
        "{err}"
    );
    let mut other_seed = args(dir.path(), &data, &cut);
    other_seed.push("--resume".into());
    let at = other_seed.iter().position(|a| a == "--seed").unwrap();
    other_seed[at + 1] = "4".into();
    let o = tipguard(&other_seed);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("its seed is 3, this run asks 4"), "{err}");
    let mut other_search = args(dir.path(), &data, &cut);
    other_search.extend(["--resume".into(), "--search-seed".into(), "5".into()]);
    let o = tipguard(&other_search);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("its search_seed is 3, this run asks 5"),
        "{err}"
    );
    // Nor one stored by an older trainer (format 2 trained with the CPU's own kernel path):
    // its runs are not the ones this trainer would run.
    let store = Db::open(&cut.join("study.sqlite")).unwrap();
    store.set_meta("format", "tipguard-tune 2").unwrap();
    let mut resume = args(dir.path(), &data, &cut);
    resume.push("--resume".into());
    let o = tipguard(&resume);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains(&format!(
            "its format is tipguard-tune 2, this run asks {FORMAT}"
        )),
        "{err}"
    );
    store.set_meta("format", FORMAT).unwrap();
    drop(store);

    // Resumed, saying what it does (no --quiet).
    let mut resume = args(dir.path(), &data, &cut);
    resume.retain(|a| a != "--quiet");
    resume.push("--resume".into());
    let o = tipguard(&resume);
    let said = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{said}");
    let resumed = trials(&cut);
    assert_eq!(decided(&resumed), decided(&reference));
    // Each promotion of the killed iteration whose earlier stage had finished before the
    // kill (and that had not run itself) went on from that stage's saved run: training it
    // again from the start would give the same bits, so only the resume's words show it.
    let done = |slot: Slot| {
        killed
            .iter()
            .any(|r| r.slot == slot && r.status == Status::Done)
    };
    let promoted: Vec<Slot> = reference
        .iter()
        .filter(|r| r.slot.iteration == last && r.origin == Origin::Promoted)
        .map(|r| r.slot)
        .filter(|&s| {
            !done(s)
                && done(Slot {
                    stage: s.stage - 1,
                    ..s
                })
        })
        .collect();
    if promoted.is_empty() {
        // The kill's moment decides it (about one run in three here); the objective's own
        // tests (tools/training/tests/tune_reuse.rs) check the restore every time.
        eprintln!(
            "note: no promotion of iteration {last} had its earlier stage finished before the \
             kill; the resume's saved-run lines were not checked this run"
        );
    }
    for s in &promoted {
        let line = format!(
            "iteration {} stage {} config {:3}  goes on from its saved run",
            s.iteration, s.stage, s.config_id
        );
        assert!(said.contains(&line), "{line} missing from:\n{said}");
    }
    assert!(!said.contains("trains from the start"), "{said}");
    assert_eq!(
        std::fs::read_to_string(cut.join("model.json")).unwrap(),
        std::fs::read_to_string(whole.join("model.json")).unwrap(),
        "the chosen model differs"
    );
    for f in [
        "report.md",
        "trials.csv",
        "loss_by_budget.png",
        "best_so_far.png",
    ] {
        assert!(cut.join("report").join(f).is_file(), "{f} missing");
    }
}

#[test]
fn random_search_runs_full_budgets_and_hyperband_never_models() {
    let dir = TempDir::new("tune-methods");
    let data = dataset(dir.path());
    for (method, check) in [
        (
            "random",
            (|rows: &[TrialRow]| {
                assert!(
                    rows.iter()
                        .all(|r| r.epochs == 4 && r.origin == Origin::Random)
                );
                // 6 iterations of about Hyperband's epochs (64), at 4 epochs a run.
                assert_eq!(rows.len(), 16);
            }) as fn(&[TrialRow]),
        ),
        ("hyperband", |rows: &[TrialRow]| {
            assert_eq!(rows.len(), 26);
            assert!(rows.iter().all(|r| r.origin != Origin::Model));
        }),
    ] {
        let out = dir.path().join(method);
        let mut a = args(dir.path(), &data, &out);
        a.extend(["--method".to_string(), method.to_string()]);
        let o = tipguard(&a);
        assert!(
            o.status.success(),
            "{method}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        check(&trials(&out));
    }
}

#[test]
fn a_bad_search_space_is_refused_naming_the_key() {
    let dir = TempDir::new("tune-space");
    let data = dataset(dir.path());
    std::fs::write(
        dir.path().join("space.toml"),
        SPACE.replace("hidden = { int = [2, 8] }", "hidden = { int = [2, 999] }"),
    )
    .unwrap();
    let out = dir.path().join("s");
    let o = tipguard(&args(dir.path(), &data, &out));
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("parameters.hidden") && err.contains("1 to 256"),
        "{err}"
    );
}
