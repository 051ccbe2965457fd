//! The fuzzing harness (issue 12): structure-aware mutation of every file the supervisor reads
//! (model JSON, policy TOML, trial CSV and its sidecar) and of every IPC message's bytes into
//! the tick (`ImuSample`, `SafetyCommand`, `ResetRequest`), on stable Rust inside `cargo test`.
//!
//! Each target is one `#[test]`. It first replays its committed corpus
//! (`tests/fuzz_corpus/<target>/`, `*.accept.*` and `*.refuse.*`; see the README there) and
//! checks each file's stated outcome, then mutates seeds until its share of the time box is
//! spent. Contract, for every target: nothing panics, nothing hangs, nothing is accepted where
//! the contract says it must be refused, and whatever is accepted keeps the invariants its
//! loader documents.
//!
//! - `TIPGUARD_FUZZ_SECS`: the total time box over all targets (default 20 s; each of the six
//!   targets gets a sixth).
//! - `TIPGUARD_FUZZ_SEED`: the seed (decimal or `0x` hex; default fixed, so CI is
//!   deterministic). Case `i` of a target is drawn from its own stream `(seed, target, i)`,
//!   so `TIPGUARD_FUZZ_ITER=i` replays one case alone.
//!
//! A failure names the target, the seed and the iteration, shows the input (first 2 KB) and
//! writes the whole input to the temp folder, ready to be added to the corpus.

use std::panic::{self, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, mpsc};
use std::time::{Duration, Instant};

use serde_json::{Value, json};
use tipguard_core::{
    DEFAULT_RESET_MAX_AGE_NS, NoClock, ResetGate, ResetRefusal, Silence, Tick, TickBuildError,
    command_for,
};
use tipguard_fileio::testing::TempDir;
use tipguard_gate::{Gate, GateConfig};
use tipguard_lstm_kernel::{GATES, ModelFile, limits, ranges};
use tipguard_policies::{Decision, PolicyConfig};
use tipguard_trials::SplitMix64;
use tipguard_trials::{FORMAT_TAG, Trial};
use tipguard_wire::{Cause, Level};
use tipguard_wire::{
    CommandKind, ImuSample, ResetKind, ResetRequest, SLOW_DOWN_CEILING, SafetyCommand, WIRE_VERSION,
};

// ------------------------------------------------------------------------------------------
// The harness: time box, seed, one worker thread per target, failure reports.
// ------------------------------------------------------------------------------------------

/// Fuzz targets sharing the time box (the `#[test]`s below).
const TARGETS: u32 = 6;
/// Total time box over all targets when `TIPGUARD_FUZZ_SECS` is unset (s).
const DEFAULT_TOTAL_SECS: f64 = 20.0;
/// The seed when `TIPGUARD_FUZZ_SEED` is unset: fixed, so a CI run is repeatable.
const DEFAULT_SEED: u64 = 0x0012_F022_5EED;
/// How long past its share a target may take before it counts as hung: one case never takes
/// more than a few milliseconds, so a minute on a loaded 2-core machine is a hang.
const HANG_GRACE: Duration = Duration::from_secs(60);
/// How much of a failing input the panic message shows (the whole one goes to a file).
const SHOWN_INPUT_BYTES: usize = 2048;

/// The run's settings, from the environment.
#[derive(Debug, Clone, Copy)]
struct Settings {
    seed: u64,
    /// This target's share of the time box.
    share: Duration,
    /// Replay only this iteration.
    only: Option<u64>,
}

fn settings() -> Settings {
    let var = |name: &str| std::env::var(name).ok().filter(|v| !v.trim().is_empty());
    let total = var("TIPGUARD_FUZZ_SECS").map_or(DEFAULT_TOTAL_SECS, |v| {
        v.trim()
            .parse::<f64>()
            .ok()
            .filter(|s| s.is_finite() && *s >= 0.0)
            .unwrap_or_else(|| panic!("TIPGUARD_FUZZ_SECS={v:?}: expected seconds, e.g. 20"))
    });
    let seed = var("TIPGUARD_FUZZ_SEED").map_or(DEFAULT_SEED, |v| {
        parse_u64(&v).unwrap_or_else(|| panic!("TIPGUARD_FUZZ_SEED={v:?}: expected a u64"))
    });
    let only = var("TIPGUARD_FUZZ_ITER").map(|v| {
        parse_u64(&v).unwrap_or_else(|| panic!("TIPGUARD_FUZZ_ITER={v:?}: expected a u64"))
    });
    Settings {
        seed,
        share: Duration::from_secs_f64(total / f64::from(TARGETS)),
        only,
    }
}

fn parse_u64(text: &str) -> Option<u64> {
    let text = text.trim();
    match text.strip_prefix("0x") {
        Some(hex) => u64::from_str_radix(&hex.replace('_', ""), 16).ok(),
        None => text.replace('_', "").parse().ok(),
    }
}

/// How a loader (or gate) answered one input.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
enum Outcome {
    Accepted,
    Refused,
}

/// What a mutation guarantees about the answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Expect {
    /// The contract says this input must be refused.
    Refuse,
    /// Either answer may be right; an accepted input must still keep the invariants.
    Either,
}

/// An accepted input the contract refuses is an error.
fn judge(expect: Expect, outcome: Outcome) -> Result<Outcome, String> {
    if expect == Expect::Refuse && outcome == Outcome::Accepted {
        Err("accepted, but the contract says this input must be refused".to_owned())
    } else {
        Ok(outcome)
    }
}

/// One generated input: how it reads in a failure report (and in the corpus).
trait FuzzCase: Send + 'static {
    /// The input as the file (or text rows) it stands for.
    fn render(&self) -> String;
    /// The mutations that made it, for the report.
    fn what(&self) -> String;
}

/// Draws one case from its random stream.
type Generate<T> = dyn Fn(&mut SplitMix64) -> T + Send + Sync;
/// Judges one case: the loader's answer, or what broke the contract.
type Check<T> = dyn Fn(&T) -> Result<Outcome, String> + Send + Sync;

/// A fuzz target: how to draw case `i` and how to judge it.
struct Target<T> {
    name: &'static str,
    /// Separates the targets' random streams.
    stream: u64,
    /// Extension of the file the failing input is written to.
    ext: &'static str,
    generate: Arc<Generate<T>>,
    check: Arc<Check<T>>,
}

/// The generator of case `iteration`: its own stream, so any case replays alone.
fn case_rng(seed: u64, stream: u64, iteration: u64) -> SplitMix64 {
    SplitMix64::stream(seed, stream, iteration)
}

/// Replays the corpus (each with its expected outcome), then fuzzes for the target's share of
/// the time box on a worker thread watched for hangs. Panics with a report on any failure.
fn fuzz<T: FuzzCase>(target: Target<T>, corpus: Vec<(String, T, Outcome)>) {
    for (name, case, expected) in &corpus {
        match panic::catch_unwind(AssertUnwindSafe(|| (target.check)(case))) {
            Ok(Ok(outcome)) if outcome == *expected => {}
            Ok(Ok(outcome)) => panic!(
                "corpus {}/{name}: expected {expected:?}, got {outcome:?} ({})",
                target.name,
                case.what()
            ),
            Ok(Err(why)) => panic!("corpus {}/{name}: {why}", target.name),
            Err(_) => panic!("corpus {}/{name}: panicked (message above)", target.name),
        }
    }

    let settings = settings();
    let current = Arc::new(AtomicU64::new(0));
    let (tx, rx) = mpsc::channel();
    let worker = {
        let (generate, check, current) = (
            Arc::clone(&target.generate),
            Arc::clone(&target.check),
            Arc::clone(&current),
        );
        let (name, stream, ext) = (target.name, target.stream, target.ext);
        move || {
            let _ = tx.send(run_cases(
                name, stream, ext, settings, &*generate, &*check, &current,
            ));
        }
    };
    let handle = std::thread::spawn(worker);
    let answer = rx.recv_timeout(settings.share + HANG_GRACE);
    if answer.is_ok() {
        // The worker holds the target's fixtures (the trial target's temp folder): let it
        // drop them before the process can exit.
        let _ = handle.join();
    }
    match answer {
        Ok(Ok(stats)) => eprintln!(
            "fuzz {}: seed {:#x}, {} corpus files, {} cases in {:.1} s ({:.0}/s), {} accepted, {} refused",
            target.name,
            settings.seed,
            corpus.len(),
            stats.cases,
            stats.elapsed.as_secs_f64(),
            stats.cases as f64 / stats.elapsed.as_secs_f64().max(1e-9),
            stats.accepted,
            stats.cases - stats.accepted,
        ),
        Ok(Err(report)) => panic!("{report}"),
        Err(timeout) => {
            let iteration = current.load(Ordering::SeqCst);
            let why = match timeout {
                mpsc::RecvTimeoutError::Timeout => format!(
                    "hung: no answer {} s past the time box",
                    HANG_GRACE.as_secs()
                ),
                mpsc::RecvTimeoutError::Disconnected => {
                    "the harness's own generator panicked (message above)".to_owned()
                }
            };
            let regenerate =
                || (target.generate)(&mut case_rng(settings.seed, target.stream, iteration));
            match panic::catch_unwind(AssertUnwindSafe(regenerate)) {
                Ok(case) => panic!(
                    "{}",
                    report(
                        target.name,
                        target.ext,
                        settings.seed,
                        iteration,
                        &why,
                        &case
                    )
                ),
                Err(_) => panic!(
                    "fuzz target `{}`: {why}: seed {:#x}, iteration {iteration}",
                    target.name, settings.seed
                ),
            }
        }
    }
}

struct Stats {
    cases: u64,
    accepted: u64,
    elapsed: Duration,
}

fn run_cases<T: FuzzCase>(
    name: &'static str,
    stream: u64,
    ext: &'static str,
    settings: Settings,
    generate: &Generate<T>,
    check: &Check<T>,
    current: &AtomicU64,
) -> Result<Stats, String> {
    let start = Instant::now();
    let mut stats = Stats {
        cases: 0,
        accepted: 0,
        elapsed: Duration::ZERO,
    };
    let mut iteration = settings.only.unwrap_or(0);
    loop {
        current.store(iteration, Ordering::SeqCst);
        let result = panic::catch_unwind(AssertUnwindSafe(|| {
            let case = generate(&mut case_rng(settings.seed, stream, iteration));
            let verdict = check(&case);
            (case, verdict)
        }));
        let (case, why) = match result {
            Ok((_, Ok(outcome))) => {
                stats.cases += 1;
                stats.accepted += u64::from(outcome == Outcome::Accepted);
                iteration += 1;
                if settings.only.is_some() || start.elapsed() >= settings.share {
                    stats.elapsed = start.elapsed();
                    return Ok(stats);
                }
                continue;
            }
            Ok((case, Err(why))) => (case, why),
            Err(payload) => {
                let message = payload
                    .downcast_ref::<String>()
                    .cloned()
                    .or_else(|| payload.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                    .unwrap_or_default();
                let case = generate(&mut case_rng(settings.seed, stream, iteration));
                (case, format!("panicked: {message}"))
            }
        };
        return Err(report(name, ext, settings.seed, iteration, &why, &case));
    }
}

/// The failure message: what broke, how to replay it, and the input (also saved whole).
fn report(
    target: &str,
    ext: &str,
    seed: u64,
    iteration: u64,
    why: &str,
    case: &impl FuzzCase,
) -> String {
    let input = case.render();
    let path = std::env::temp_dir().join(format!(
        "tipguard-fuzz-{target}-{seed:#x}-{iteration}.{ext}"
    ));
    let saved = match std::fs::write(&path, &input) {
        Ok(()) => format!("the whole input is in {}", path.display()),
        Err(e) => format!("(could not save the input to {}: {e})", path.display()),
    };
    let mut end = input.len().min(SHOWN_INPUT_BYTES);
    while !input.is_char_boundary(end) {
        end -= 1;
    }
    format!(
        "fuzz target `{target}` failed: {why}\n\
         mutations: {}\n\
         seed {seed:#x}, iteration {iteration}: replay with TIPGUARD_FUZZ_SEED={seed:#x} \
         TIPGUARD_FUZZ_ITER={iteration}\n\
         {saved}; add it to tests/fuzz_corpus/{target}/ with its expected outcome\n\
         input ({} bytes, the first {end}):\n{}",
        case.what(),
        input.len(),
        &input[..end]
    )
}

/// The corpus of a target: every `*.accept.<ext>` and `*.refuse.<ext>` file in
/// `tests/fuzz_corpus/<target>/`, sorted, with its expected outcome.
fn corpus_files(target: &str, ext: &str) -> Vec<(PathBuf, Outcome)> {
    let dir = corpus_dir(target);
    let mut files: Vec<(PathBuf, Outcome)> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("corpus folder {}: {e}", dir.display()))
        .map(|entry| entry.expect("a corpus folder entry").path())
        .filter_map(|path| {
            let name = path.file_name()?.to_str()?.to_owned();
            let outcome = if name.ends_with(&format!(".accept.{ext}")) {
                Outcome::Accepted
            } else if name.ends_with(&format!(".refuse.{ext}")) {
                Outcome::Refused
            } else {
                return None;
            };
            Some((path, outcome))
        })
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no corpus files in {}", dir.display());
    files
}

fn corpus_dir(target: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fuzz_corpus")
        .join(target)
}

fn file_name(path: &Path) -> String {
    path.file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A file of the workspace (the shipped model, policy, trial).
fn workspace_file(relative: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("tests/ is inside the workspace")
        .join(relative)
}

// ------------------------------------------------------------------------------------------
// Random choices.
// ------------------------------------------------------------------------------------------

fn chance(rng: &mut SplitMix64, p: f64) -> bool {
    rng.next_f64() < p
}

fn pick<'a, T>(rng: &mut SplitMix64, items: &'a [T]) -> &'a T {
    &items[rng.below(items.len())]
}

/// Random bytes.
fn bytes(rng: &mut SplitMix64, n: usize) -> Vec<u8> {
    (0..n).map(|_| rng.next_u64() as u8).collect()
}

/// A raw byte mutation of a text: truncate, flip, insert or delete bytes. The result may be
/// invalid UTF-8 (loaders that take `&str` get it lossily converted).
fn mutate_bytes(rng: &mut SplitMix64, text: &[u8]) -> (Vec<u8>, &'static str) {
    let mut out = text.to_vec();
    let at = |rng: &mut SplitMix64, len: usize| rng.below(len.max(1));
    let what = match rng.below(4) {
        0 => {
            out.truncate(at(rng, text.len()));
            "truncated at a random byte"
        }
        1 => {
            for _ in 0..1 + rng.below(4) {
                if !out.is_empty() {
                    let i = at(rng, out.len());
                    out[i] ^= 1 << rng.below(8);
                }
            }
            "flipped bits"
        }
        2 => {
            let i = at(rng, out.len()).min(out.len());
            let len = 1 + rng.below(8);
            let insert = bytes(rng, len);
            out.splice(i..i, insert);
            "inserted random bytes"
        }
        _ => {
            let i = at(rng, out.len()).min(out.len());
            let end = (i + 1 + rng.below(64)).min(out.len());
            out.drain(i..end);
            "deleted a byte range"
        }
    };
    (out, what)
}

/// Depths of nested arrays: around serde_json's recursion limit (128) and far past any
/// parser's stack (a recursive parser without a limit overflows it and aborts the process).
const NESTING_DEPTHS: [usize; 5] = [64, 128, 129, 10_000, 200_000];

/// `depth` nested empty arrays, as text.
fn nested_arrays(depth: usize) -> String {
    format!("{}{}", "[".repeat(depth), "]".repeat(depth))
}

// ------------------------------------------------------------------------------------------
// Shared fixtures: the shipped files, a real sample stream, the tick's invariants.
// ------------------------------------------------------------------------------------------

/// The model the supervisor ships with (README, `tipguard demo`).
const SHIPPED_MODEL: &str = "models/paper_sim.json";
/// The policy shipped beside it.
const SHIPPED_POLICY: &str = "models/policy_sim.toml";
/// The policy crate's commented defaults.
const DEFAULT_POLICY: &str = "policies/policy.default.toml";
/// The committed trial every tick run draws its IMU values from (the demo trial's first 60
/// rows, in the trial corpus).
const CORPUS_TRIAL: &str = "html_in_name.accept.csv";
/// The host clock's period in the tick runs: 100 Hz (ns).
const PERIOD_NS: u64 = 10_000_000;
/// The host clock at the first sample (ns): anywhere, as long as it is not 0.
const HOST_START_NS: u64 = 7_000_000_000;

fn shipped_model() -> ModelFile {
    ModelFile::load(workspace_file(SHIPPED_MODEL)).expect("the shipped model loads")
}

fn shipped_policy() -> PolicyConfig {
    PolicyConfig::load(workspace_file(SHIPPED_POLICY))
        .expect("the shipped policy loads")
        .config
}

/// The IMU values of the committed trial (60 real rows of a simulated drive).
fn real_values() -> Vec<[f32; 6]> {
    Trial::load(corpus_dir("trial").join(CORPUS_TRIAL))
        .expect("the corpus trial loads")
        .samples()
        .to_vec()
}

/// The real values as an honest stream: seq +1, stamp and receive time 10 ms apart.
fn honest_stream(values: &[[f32; 6]], n: usize) -> Vec<(ImuSample, u64)> {
    (0..n)
        .map(|i| {
            let received_ns = HOST_START_NS + i as u64 * PERIOD_NS;
            let sample = ImuSample {
                seq: i as u64,
                stamp_ns: received_ns - 1_000_000,
                values: values[i % values.len()],
            };
            (sample, received_ns)
        })
        .collect()
}

/// A decision is well formed: the speed scale its level documents, and a command a
/// controller reads as no faster than the level allows.
fn check_decision(d: &Decision, slow_down_speed_scale: f32) -> Result<(), String> {
    let expected = match d.level {
        Level::Nominal | Level::Warning => 1.0,
        Level::SlowDown => slow_down_speed_scale,
        Level::EmergencyStop => 0.0,
    };
    if d.speed_scale.to_bits() != expected.to_bits() {
        return Err(format!(
            "decision at {} has speed scale {}, its level's is {expected}: {d:?}",
            d.level, d.speed_scale
        ));
    }
    let command = command_for(CommandKind::Sample, d);
    let limit = command.speed_limit(SLOW_DOWN_CEILING);
    if command.level() != d.level || !(0.0..=1.0).contains(&limit) {
        return Err(format!(
            "the decision's command reads as level {} and speed {limit}: {d:?}",
            command.level()
        ));
    }
    if d.level == Level::EmergencyStop && limit != 0.0 {
        return Err(format!("an EmergencyStop's command allows speed {limit}"));
    }
    Ok(())
}

/// Issue 12 case 1's property: up to the stale deadline after the last sample the last
/// decision repeats, as long as the last accepted sample (`since_ns`: the first receive time
/// before any) is within the deadline too, and otherwise the tick stops the rover for stale
/// input; one nanosecond past it the tick stops the rover for stale input.
fn check_stale_stop(tick: &mut Tick, last_received_ns: u64, since_ns: u64) -> Result<(), String> {
    let stale = tick.stale_after_ns();
    match tick.on_silence(last_received_ns + stale) {
        Silence::Repeat(d) if Some(d) == tick.last_decision() && since_ns >= last_received_ns => {}
        Silence::Deadline(d)
            if since_ns < last_received_ns
                && d.level == Level::EmergencyStop
                && d.active.contains(Cause::STALE_INPUT) => {}
        other => {
            return Err(format!(
                "at the stale deadline after the last sample (the last accepted at {since_ns}, \
                 the last at {last_received_ns}) the last decision should repeat if it was \
                 accepted and the rover stop otherwise, got {other:?}"
            ));
        }
    }
    match tick.on_silence(last_received_ns + stale + 1) {
        Silence::Deadline(d)
            if d.level == Level::EmergencyStop
                && d.speed_scale == 0.0
                && d.active.contains(Cause::STALE_INPUT) =>
        {
            Ok(())
        }
        other => Err(format!(
            "1 ns past the stale deadline the tick must stop for stale input, got {other:?}"
        )),
    }
}

/// Runs an honest stream of real samples through a fresh tick: every decision well formed,
/// every residual finite, and the stale deadline stops afterwards.
fn check_short_run(
    tick: &mut Tick,
    config: &PolicyConfig,
    values: &[[f32; 6]],
) -> Result<(), String> {
    let slow = config.escalation.slow_down_speed_scale as f32;
    let stream = honest_stream(values, 40);
    for (sample, received_ns) in &stream {
        let out = tick.on_sample(sample, *received_ns, 0, &mut NoClock);
        check_decision(&out.decision, slow)?;
        if let Some(r) = out.residual {
            let all = r
                .mse
                .iter()
                .chain(&r.mae)
                .chain(&r.mse_ratio)
                .chain(&r.mae_ratio);
            if all.clone().any(|x| !x.is_finite() || *x < 0.0) {
                return Err(format!(
                    "sample {}: a residual figure is not finite and non-negative: {r:?}",
                    sample.seq
                ));
            }
        }
    }
    let last = stream.last().map_or(0, |(_, at)| *at);
    check_stale_stop(tick, last, last)
}

// ------------------------------------------------------------------------------------------
// Target 1: model JSON.
// ------------------------------------------------------------------------------------------

/// A mutated model document.
struct ModelCase {
    text: String,
    expect: Expect,
    what: String,
}

impl FuzzCase for ModelCase {
    fn render(&self) -> String {
        self.text.clone()
    }
    fn what(&self) -> String {
        self.what.clone()
    }
}

/// Model files: never a panic; a file is accepted only with every shape matching its
/// architecture and every number finite and inside the range `lstm_kernel::ranges` documents
/// for its key (the 1e300 and 1e-300 stds of issue 12 item 6 are refused); an accepted
/// six-axis model builds a Tick with the default policy whose decisions are well formed,
/// whose residuals are finite, and whose stale deadline stops.
#[test]
fn fuzz_model_json() {
    let values = Arc::new(real_values());
    let shipped: Value =
        serde_json::from_str(&read(&workspace_file(SHIPPED_MODEL))).expect("shipped model JSON");
    let files = corpus_files("model", "json");
    let mut seeds = vec![Arc::new(shipped)];
    let mut corpus = Vec::new();
    for (path, outcome) in files {
        let text = read(&path);
        if outcome == Outcome::Accepted {
            seeds.push(Arc::new(serde_json::from_str(&text).expect("corpus JSON")));
        }
        let expect = if outcome == Outcome::Refused {
            Expect::Refuse
        } else {
            Expect::Either
        };
        let what = format!("corpus file {}", file_name(&path));
        corpus.push((file_name(&path), ModelCase { text, expect, what }, outcome));
    }
    let values_for_check = Arc::clone(&values);
    fuzz(
        Target {
            name: "model",
            stream: 1,
            ext: "json",
            generate: Arc::new(move |rng| generate_model(rng, &seeds)),
            check: Arc::new(move |case: &ModelCase| check_model(case, &values_for_check)),
        },
        corpus,
    );
}

fn check_model(case: &ModelCase, values: &[[f32; 6]]) -> Result<Outcome, String> {
    let Ok(model) = ModelFile::from_json_str(&case.text) else {
        return judge(case.expect, Outcome::Refused);
    };
    judge(case.expect, Outcome::Accepted)?;
    check_model_in_documented_ranges(&model)?;
    let config = PolicyConfig::default();
    match (model.architecture.features, Tick::new(&model, &config)) {
        (6, Ok(mut tick)) => check_short_run(&mut tick, &config, values)?,
        (6, Err(e)) => return Err(format!("an accepted six-axis model builds no Tick: {e}")),
        (_, Err(TickBuildError::FeatureMismatch { .. })) => {}
        (features, other) => {
            return Err(format!(
                "a model of {features} features should be a FeatureMismatch, got {:?}",
                other.map(|_| "a Tick")
            ));
        }
    }
    Ok(Outcome::Accepted)
}

/// The invariants of an accepted model file, as `lstm_kernel::model` documents them
/// (`limits` for sizes, the `ranges` table for numbers, PyTorch shapes for tensors).
fn check_model_in_documented_ranges(m: &ModelFile) -> Result<(), String> {
    let a = m.architecture;
    for (key, value, (lo, hi)) in [
        ("features", a.features, limits::FEATURES),
        ("hidden", a.hidden, limits::HIDDEN),
        ("input_len", a.input_len, limits::INPUT_LEN),
        ("output_len", a.output_len, limits::OUTPUT_LEN),
    ] {
        if !(lo..=hi).contains(&value) {
            return Err(format!(
                "accepted architecture.{key} = {value}, outside {lo}..={hi}"
            ));
        }
    }
    let (f, h) = (a.features, a.hidden);
    let weight = |x: f64| x.is_finite() && x.abs() <= ranges::WEIGHT_MAX_ABS;
    let mean = |x: f64| x.is_finite() && x.abs() <= ranges::MEAN_MAX_ABS;
    let std = |x: f64| x.is_finite() && ranges::STD.0 <= x && x <= ranges::STD.1;
    let threshold = |x: f64| x.is_finite() && ranges::THRESHOLD.0 <= x && x <= ranges::THRESHOLD.1;
    let vector = |key: &str, v: &[f64], len: usize, ok: &dyn Fn(f64) -> bool| {
        if v.len() != len {
            return Err(format!("accepted {key} of length {}, needs {len}", v.len()));
        }
        match v.iter().position(|x| !ok(*x)) {
            Some(i) => Err(format!(
                "accepted {key}[{i}] = {:e}, outside its documented range",
                v[i]
            )),
            None => Ok(()),
        }
    };
    let matrix = |key: &str, rows: &[Vec<f64>], r: usize, c: usize| {
        if rows.len() != r {
            return Err(format!(
                "accepted {key} with {} rows, needs {r}",
                rows.len()
            ));
        }
        rows.iter()
            .enumerate()
            .try_for_each(|(i, row)| vector(&format!("{key}[{i}]"), row, c, &weight))
    };
    vector("normalisation.mean", &m.normalisation.mean, f, &mean)?;
    vector("normalisation.std", &m.normalisation.std, f, &std)?;
    for (name, lstm, input) in [("encoder", &m.encoder, f), ("decoder", &m.decoder, h)] {
        matrix(
            &format!("{name}.weight_ih"),
            &lstm.weight_ih,
            GATES * h,
            input,
        )?;
        matrix(&format!("{name}.weight_hh"), &lstm.weight_hh, GATES * h, h)?;
        vector(
            &format!("{name}.bias_ih"),
            &lstm.bias_ih,
            GATES * h,
            &weight,
        )?;
        vector(
            &format!("{name}.bias_hh"),
            &lstm.bias_hh,
            GATES * h,
            &weight,
        )?;
    }
    matrix("dense.weight", &m.dense.weight, f, h)?;
    vector("dense.bias", &m.dense.bias, f, &weight)?;
    if let Some(rate) = m.imu_rate_hz
        && !(rate.is_finite() && ranges::IMU_RATE_HZ.0 <= rate && rate <= ranges::IMU_RATE_HZ.1)
    {
        return Err(format!("accepted imu_rate_hz = {rate:e}"));
    }
    if let Some(t) = &m.thresholds {
        vector("thresholds.mse", &t.mse, f, &threshold)?;
        vector("thresholds.mae", &t.mae, f, &threshold)?;
    }
    Ok(())
}

/// Draws a model case: a seed (the shipped model or an accepted corpus model) or a freshly
/// built model of random size with extreme in-range numbers, then one structure-aware or raw
/// mutation (whose expected outcome is known), or several stacked (expect either).
fn generate_model(rng: &mut SplitMix64, seeds: &[Arc<Value>]) -> ModelCase {
    let mut doc = if chance(rng, 0.25) {
        random_model(rng)
    } else {
        (**pick(rng, seeds)).clone()
    };
    if chance(rng, 0.02) {
        let depth = *pick(rng, &NESTING_DEPTHS);
        return ModelCase {
            text: format!(
                "{{\"format\": \"tipguard-lstm-autoencoder\", \"version\": 1, \"architecture\": {}}}",
                nested_arrays(depth)
            ),
            expect: Expect::Refuse,
            what: format!("architecture nested {depth} arrays deep"),
        };
    }
    if chance(rng, 0.1) {
        let text = serde_json::to_string(&doc).expect("a Value serialises");
        let (raw, what) = mutate_bytes(rng, text.as_bytes());
        // A strict prefix of a JSON object is never a document.
        let expect = if what.starts_with("truncated") {
            Expect::Refuse
        } else {
            Expect::Either
        };
        return ModelCase {
            text: String::from_utf8_lossy(&raw).into_owned(),
            expect,
            what: what.to_owned(),
        };
    }
    let stacked = if chance(rng, 0.3) {
        2 + rng.below(3)
    } else {
        1
    };
    let mut whats = Vec::new();
    let mut expect = Expect::Either;
    for _ in 0..stacked {
        let (what, e) = mutate_model(rng, &mut doc);
        whats.push(what);
        expect = e;
    }
    if stacked > 1 {
        // A later mutation may undo an earlier one (drop the key it broke).
        expect = Expect::Either;
    }
    ModelCase {
        text: serde_json::to_string(&doc).expect("a Value serialises"),
        expect,
        what: whats.join("; "),
    }
}

/// Numbers that sit on or just outside the documented ranges, or far outside f32.
const EXTREME_NUMBERS: [f64; 18] = [
    0.0, -0.0, 1.0, -1.0, 1e4, -1e4, 1.0001e4, 1e6, 1.000001e6, 1e-6, 9.99e-7, 1e300, -1e300,
    1e-300, 5e-324, 1e308, 3.4e38, 1e-45,
];

/// One structure-aware mutation of a model document, and what it guarantees.
fn mutate_model(rng: &mut SplitMix64, doc: &mut Value) -> (String, Expect) {
    match rng.below(7) {
        0 | 1 => {
            // A number somewhere (most numbers are weights).
            let Some((path, leaf)) = random_leaf(rng, doc) else {
                return ("no leaf".to_owned(), Expect::Either);
            };
            let x = if chance(rng, 0.7) {
                *pick(rng, &EXTREME_NUMBERS)
            } else {
                leaf.as_f64().unwrap_or(1.0) * pick(rng, &[-1.0, 10.0, 1e3, 1e-3, 1e10])
            };
            let expect = expected_for_number(&path, x);
            *leaf = json!(x);
            (format!("{path} = {x:e}"), expect)
        }
        2 => {
            // A value of another type: a string, a NaN-like string, null, a bool, an object.
            let Some((path, node)) = random_node(rng, doc) else {
                return ("no node".to_owned(), Expect::Either);
            };
            let replacement = pick(
                rng,
                &[
                    json!("NaN"),
                    json!("Infinity"),
                    json!("1e300"),
                    Value::Null,
                    json!(true),
                    json!({"x": 1}),
                    json!(u64::MAX),
                    json!(-1),
                    json!(1.5),
                ],
            )
            .clone();
            let same = *node == replacement
                || (node.is_number() && replacement.is_number())
                || (path == "thresholds" && replacement.is_null());
            let expect = if same { Expect::Either } else { Expect::Refuse };
            let what = format!("{path} = {replacement}");
            *node = replacement;
            (what, expect)
        }
        3 => {
            // Drop a key (only `thresholds`, `imu_rate_hz` and `content_sha256` are optional
            // in the file; the supervisor refuses an unsealed model, `runner.rs` tests that).
            let Some((path, node)) = node_or_root(rng, doc) else {
                return ("no node".to_owned(), Expect::Either);
            };
            let Some(object) = node.as_object_mut().filter(|o| !o.is_empty()) else {
                return (format!("{path}: not an object"), Expect::Either);
            };
            let key = object
                .keys()
                .nth(rng.below(object.len()))
                .cloned()
                .unwrap_or_default();
            object.remove(&key);
            let optional = path.is_empty()
                && (key == "thresholds" || key == "imu_rate_hz" || key == "content_sha256");
            (
                format!("dropped {path}.{key}"),
                if optional {
                    Expect::Either
                } else {
                    Expect::Refuse
                },
            )
        }
        4 => {
            // An unknown key: every object denies unknown fields.
            let Some((path, node)) = node_or_root(rng, doc) else {
                return ("no node".to_owned(), Expect::Either);
            };
            let Some(object) = node.as_object_mut() else {
                return (format!("{path}: not an object"), Expect::Either);
            };
            object.insert("fuzz_unknown_key".to_owned(), json!(1));
            (format!("unknown key in {path}"), Expect::Refuse)
        }
        5 => {
            // Resize an array: every array's length is fixed by the architecture.
            let Some((path, node)) = random_node(rng, doc) else {
                return ("no node".to_owned(), Expect::Either);
            };
            let Some(array) = node.as_array_mut().filter(|a| !a.is_empty()) else {
                return (format!("{path}: not an array"), Expect::Either);
            };
            let what = match rng.below(4) {
                0 => {
                    let copy = array[rng.below(array.len())].clone();
                    array.push(copy);
                    "one element more"
                }
                1 => {
                    array.pop();
                    "one element fewer"
                }
                2 => {
                    let copies = array.clone();
                    array.extend(copies);
                    "doubled"
                }
                _ => {
                    array.clear();
                    "emptied"
                }
            };
            (format!("{path} {what}"), Expect::Refuse)
        }
        _ => {
            // An architecture size: out of limits, or a shape the tensors do not have.
            let key = *pick(rng, &["features", "hidden", "input_len", "output_len"]);
            let value = *pick(
                rng,
                &[
                    0u64,
                    1,
                    2,
                    5,
                    6,
                    7,
                    19,
                    25,
                    100,
                    101,
                    256,
                    257,
                    1000,
                    1001,
                    u64::MAX,
                ],
            );
            // An earlier stacked mutation may have made `architecture` something else.
            let Some(arch) = doc.get_mut("architecture").and_then(Value::as_object_mut) else {
                return ("architecture is not an object".to_owned(), Expect::Either);
            };
            let old = arch.get(key).and_then(Value::as_u64);
            arch.insert(key.to_owned(), json!(value));
            let (lo, hi) = match key {
                "features" => limits::FEATURES,
                "hidden" => limits::HIDDEN,
                "input_len" => limits::INPUT_LEN,
                _ => limits::OUTPUT_LEN,
            };
            let in_limits = (lo as u64..=hi as u64).contains(&value);
            // The window and horizon shape no tensor; features and hidden shape all of them.
            let shapes_hold = matches!(key, "input_len" | "output_len") || old == Some(value);
            let expect = if in_limits && shapes_hold {
                Expect::Either
            } else {
                Expect::Refuse
            };
            (format!("architecture.{key} = {value}"), expect)
        }
    }
}

/// Whether a number at `path` is allowed by the documented range of its key.
fn expected_for_number(path: &str, x: f64) -> Expect {
    let allowed = if path.starts_with("normalisation.std") {
        ranges::STD.0 <= x && x <= ranges::STD.1
    } else if path.starts_with("normalisation.mean") {
        x.abs() <= ranges::MEAN_MAX_ABS
    } else if path.starts_with("thresholds") {
        ranges::THRESHOLD.0 <= x && x <= ranges::THRESHOLD.1
    } else if path == "imu_rate_hz" {
        ranges::IMU_RATE_HZ.0 <= x && x <= ranges::IMU_RATE_HZ.1
    } else if path.starts_with("encoder")
        || path.starts_with("decoder")
        || path.starts_with("dense")
    {
        x.abs() <= ranges::WEIGHT_MAX_ABS
    } else {
        // `version` or an architecture size: leave it to the general checks.
        return Expect::Either;
    };
    if allowed {
        Expect::Either
    } else {
        Expect::Refuse
    }
}

/// A node reached by random descent from the root (stopping early now and then), with its
/// dotted path (`encoder.weight_ih[3][2]`).
fn random_node<'a>(rng: &mut SplitMix64, doc: &'a mut Value) -> Option<(String, &'a mut Value)> {
    let mut path = String::new();
    let mut node = doc;
    loop {
        let stop = chance(rng, 0.3);
        let len = match &*node {
            Value::Object(o) => o.len(),
            Value::Array(a) => a.len(),
            _ => 0,
        };
        if len == 0 || (stop && !path.is_empty()) {
            return Some((path, node));
        }
        node = child(node, rng.below(len), &mut path)?;
    }
}

/// The `i`-th child of an object or array, its key or index appended to `path`.
fn child<'a>(node: &'a mut Value, i: usize, path: &mut String) -> Option<&'a mut Value> {
    match node {
        Value::Object(o) => {
            let (key, child) = o.iter_mut().nth(i)?;
            if !path.is_empty() {
                path.push('.');
            }
            path.push_str(key);
            Some(child)
        }
        Value::Array(a) => {
            path.push_str(&format!("[{i}]"));
            a.get_mut(i)
        }
        _ => None,
    }
}

/// The root now and then (to reach the top-level keys), else [`random_node`].
fn node_or_root<'a>(rng: &mut SplitMix64, doc: &'a mut Value) -> Option<(String, &'a mut Value)> {
    if chance(rng, 0.3) {
        Some((String::new(), doc))
    } else {
        random_node(rng, doc)
    }
}

/// A number leaf reached by random descent.
fn random_leaf<'a>(rng: &mut SplitMix64, doc: &'a mut Value) -> Option<(String, &'a mut Value)> {
    let mut path = String::new();
    let mut node = doc;
    loop {
        let len = match &*node {
            Value::Object(o) => o.len(),
            Value::Array(a) => a.len(),
            Value::Number(_) => return Some((path, node)),
            _ => return None,
        };
        if len == 0 {
            return None;
        }
        node = child(node, rng.below(len), &mut path)?;
    }
}

/// A valid model document of random small size, its numbers on the edges of their ranges
/// now and then: the accepted corner of the input space, where the tick must still work.
fn random_model(rng: &mut SplitMix64) -> Value {
    let f = if chance(rng, 0.9) {
        6
    } else {
        1 + rng.below(8)
    };
    let h = 1 + rng.below(5);
    let number = |rng: &mut SplitMix64, edge: &[f64], typical: f64| -> f64 {
        if chance(rng, 0.1) {
            *pick(rng, edge)
        } else {
            rng.uniform(-typical, typical)
        }
    };
    let weight_edges = [
        ranges::WEIGHT_MAX_ABS,
        -ranges::WEIGHT_MAX_ABS,
        0.0,
        -0.0,
        1e-300,
        5e-324,
    ];
    let mut matrix = |rng: &mut SplitMix64, r: usize, c: usize| -> Value {
        (0..r)
            .map(|_| {
                (0..c)
                    .map(|_| number(rng, &weight_edges, 1.0))
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
            .into()
    };
    let positive = |rng: &mut SplitMix64, lo: f64, hi: f64, typical: f64| -> Vec<f64> {
        (0..f)
            .map(|_| {
                if chance(rng, 0.15) {
                    *pick(rng, &[lo, hi])
                } else {
                    rng.uniform(0.01, typical)
                }
            })
            .collect()
    };
    let lstm = |rng: &mut SplitMix64,
                matrix: &mut dyn FnMut(&mut SplitMix64, usize, usize) -> Value,
                input: usize| {
        json!({
            "weight_ih": matrix(rng, GATES * h, input),
            "weight_hh": matrix(rng, GATES * h, h),
            "bias_ih": matrix(rng, 1, GATES * h)[0].clone(),
            "bias_hh": matrix(rng, 1, GATES * h)[0].clone(),
        })
    };
    let encoder = lstm(rng, &mut matrix, f);
    let decoder = lstm(rng, &mut matrix, h);
    let dense_weight = matrix(rng, f, h);
    let dense_bias = matrix(rng, 1, f)[0].clone();
    let mean: Vec<f64> = (0..f)
        .map(|_| {
            if chance(rng, 0.15) {
                *pick(rng, &[ranges::MEAN_MAX_ABS, -ranges::MEAN_MAX_ABS])
            } else {
                rng.uniform(-10.0, 10.0)
            }
        })
        .collect();
    let std = positive(rng, ranges::STD.0, ranges::STD.1, 2.0);
    let mse = positive(rng, ranges::THRESHOLD.0, ranges::THRESHOLD.1, 1.0);
    let mae = positive(rng, ranges::THRESHOLD.0, ranges::THRESHOLD.1, 1.0);
    let mut doc = json!({
        "format": "tipguard-lstm-autoencoder",
        "version": 1,
        "architecture": {"features": f, "hidden": h, "input_len": 1 + rng.below(30), "output_len": 1 + rng.below(10)},
        "normalisation": {"mean": mean, "std": std},
        "encoder": encoder,
        "decoder": decoder,
        "dense": {"weight": dense_weight, "bias": dense_bias},
        "thresholds": {"mse": mse, "mae": mae},
    });
    if chance(rng, 0.3) {
        doc.as_object_mut().map(|o| o.remove("thresholds"));
    }
    doc
}

// ------------------------------------------------------------------------------------------
// Target 2: policy TOML.
// ------------------------------------------------------------------------------------------

/// A mutated policy document.
struct PolicyCase {
    text: String,
    expect: Expect,
    /// For a cut of a complete file: accepted only as the very same policy (a cut that drops
    /// no more than trailing comments or blanks).
    same_as: Option<Arc<PolicyConfig>>,
    what: String,
}

impl FuzzCase for PolicyCase {
    fn render(&self) -> String {
        self.text.clone()
    }
    fn what(&self) -> String {
        self.what.clone()
    }
}

/// A seed policy file and what it parses to.
struct PolicySeed {
    text: String,
    config: Arc<PolicyConfig>,
    extends: bool,
}

/// What a policy check needs besides the case.
struct PolicyFixture {
    model: ModelFile,
    values: Vec<[f32; 6]>,
    /// Every dotted key of a complete policy, sorted.
    keys: Vec<String>,
}

/// Policy files: never a panic; a cut of a complete file (at a line boundary, inside a line,
/// inside a comment), an empty file, a dropped key, an array of another length, a NaN or an
/// infinity, a value of the wrong type, a duplicate or unknown key are refused (issue 12 item
/// 7); a file without `extends = "defaults"` is accepted only with every key present and none
/// defaulted, one with it defaults exactly the keys it leaves out; an accepted policy
/// validates, prints to a policy that loads back equal with the same hash, and builds a Tick
/// with the shipped model whose decisions are well formed and whose stale deadline stops.
#[test]
fn fuzz_policy_toml() {
    let mut seeds = Vec::new();
    for text in [
        read(&workspace_file(SHIPPED_POLICY)),
        read(&workspace_file(DEFAULT_POLICY)),
        PolicyConfig::default().to_toml_string(),
    ] {
        seeds.push(policy_seed(text));
    }
    let mut corpus = Vec::new();
    for (path, outcome) in corpus_files("policy", "toml") {
        let text = read(&path);
        if outcome == Outcome::Accepted {
            seeds.push(policy_seed(text.clone()));
        }
        let expect = if outcome == Outcome::Refused {
            Expect::Refuse
        } else {
            Expect::Either
        };
        let what = format!("corpus file {}", file_name(&path));
        corpus.push((
            file_name(&path),
            PolicyCase {
                text,
                expect,
                same_as: None,
                what,
            },
            outcome,
        ));
    }
    let fixture = Arc::new(PolicyFixture {
        model: shipped_model(),
        values: real_values(),
        keys: dotted_keys(&PolicyConfig::default().to_toml_string()),
    });
    let seeds = Arc::new(seeds);
    fuzz(
        Target {
            name: "policy",
            stream: 2,
            ext: "toml",
            generate: Arc::new(move |rng| generate_policy(rng, &seeds)),
            check: Arc::new(move |case: &PolicyCase| check_policy(case, &fixture)),
        },
        corpus,
    );
}

fn policy_seed(text: String) -> PolicySeed {
    let loaded = PolicyConfig::parse(&text).expect("a policy seed parses");
    let extends = top_level_extends(&text);
    PolicySeed {
        text,
        config: Arc::new(loaded.config),
        extends,
    }
}

/// Whether the text's top level says `extends = "defaults"` (by TOML itself, not the loader).
fn top_level_extends(text: &str) -> bool {
    toml::from_str::<toml::Table>(text)
        .ok()
        .and_then(|t| t.get("extends").cloned())
        == Some(toml::Value::String("defaults".to_owned()))
}

/// The dotted leaf keys of a TOML text that parses (empty if it does not).
fn dotted_keys(text: &str) -> Vec<String> {
    fn walk(table: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (key, value) in table {
            match value {
                toml::Value::Table(inner) => walk(inner, &format!("{prefix}{key}."), out),
                _ => out.push(format!("{prefix}{key}")),
            }
        }
    }
    let mut out = Vec::new();
    if let Ok(table) = toml::from_str::<toml::Table>(text) {
        walk(&table, "", &mut out);
    }
    out.sort();
    out
}

fn check_policy(case: &PolicyCase, fx: &PolicyFixture) -> Result<Outcome, String> {
    let loaded = match PolicyConfig::parse(&case.text) {
        Ok(loaded) => loaded,
        Err(_) => return judge(case.expect, Outcome::Refused),
    };
    judge(case.expect, Outcome::Accepted)?;
    if let Some(whole) = &case.same_as
        && loaded.config != **whole
    {
        return Err("a cut of a complete policy was accepted as a different policy".to_owned());
    }
    // No silent default: only `extends = "defaults"` lets a key be left out.
    let present = dotted_keys(&case.text);
    let absent: Vec<String> = fx
        .keys
        .iter()
        .filter(|k| !present.contains(k))
        .cloned()
        .collect();
    let complete = absent.is_empty() && loaded.defaulted.is_empty();
    if !top_level_extends(&case.text) && !complete {
        return Err(format!(
            "accepted without `extends = \"defaults\"` but keys are missing {absent:?} or defaulted {:?}",
            loaded.defaulted
        ));
    }
    if loaded.defaulted != absent {
        return Err(format!(
            "defaulted {:?}, but the file leaves out {absent:?}",
            loaded.defaulted
        ));
    }
    // Nothing is silently changed: every key the file names takes the value it says.
    if let (Ok(written), Ok(effective)) = (
        toml::from_str::<toml::Table>(&case.text),
        toml::from_str::<toml::Table>(&loaded.config.to_toml_string()),
    ) && let Some(key) = first_changed_key(&written, &effective, "")
    {
        return Err(format!("`{key}` does not take the value the file gives it"));
    }
    loaded
        .config
        .validate()
        .map_err(|e| format!("an accepted policy does not validate: {e}"))?;
    // The printed effective policy (what the supervisor logs and hashes) loads back equal.
    let printed = loaded.config.to_toml_string();
    match PolicyConfig::parse(&printed) {
        Ok(again)
            if again.config == loaded.config
                && again.defaulted.is_empty()
                && again.config.effective_hash() == loaded.config.effective_hash() => {}
        other => {
            return Err(format!(
                "the printed policy does not load back equal: {other:?}\nprinted:\n{printed}"
            ));
        }
    }
    let mut tick = Tick::new(&fx.model, &loaded.config)
        .map_err(|e| format!("an accepted policy builds no Tick with the shipped model: {e}"))?;
    check_short_run(&mut tick, &loaded.config, &fx.values)?;
    Ok(Outcome::Accepted)
}

/// The first key of `written` (a policy file, `extends` aside) whose value differs in
/// `effective` (the loaded policy printed), comparing numbers as f64 (TOML's `3` is `3.0`
/// for a key in ms).
fn first_changed_key(
    written: &toml::Table,
    effective: &toml::Table,
    prefix: &str,
) -> Option<String> {
    fn same(a: &toml::Value, b: &toml::Value) -> bool {
        use toml::Value::{Array, Float, Integer};
        match (a, b) {
            (Integer(x), Float(y)) | (Float(y), Integer(x)) => *x as f64 == *y,
            (Float(x), Float(y)) => x == y || (x.is_nan() && y.is_nan()),
            (Array(x), Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(a, b)| same(a, b)),
            _ => a == b,
        }
    }
    for (key, value) in written {
        if prefix.is_empty() && key == "extends" {
            continue;
        }
        let dotted = format!("{prefix}{key}");
        match (value, effective.get(key)) {
            (toml::Value::Table(w), Some(toml::Value::Table(e))) => {
                if let Some(changed) = first_changed_key(w, e, &format!("{dotted}.")) {
                    return Some(changed);
                }
            }
            (w, Some(e)) if same(w, e) => {}
            _ => return Some(dotted),
        }
    }
    None
}

/// Draws a policy case: one mutation of a seed with a known expected outcome, or several
/// stacked (expect either).
fn generate_policy(rng: &mut SplitMix64, seeds: &[PolicySeed]) -> PolicyCase {
    let seed = pick(rng, seeds);
    let stacked = if chance(rng, 0.25) {
        2 + rng.below(3)
    } else {
        1
    };
    let mut text = seed.text.clone();
    let mut whats = Vec::new();
    let mut last = (Expect::Either, None);
    for _ in 0..stacked {
        let (mutated, what, expect, same_as) = mutate_policy(rng, &text, seed);
        text = mutated;
        whats.push(what);
        last = (expect, same_as);
    }
    let (expect, same_as) = if stacked == 1 {
        last
    } else {
        (Expect::Either, None)
    };
    PolicyCase {
        text,
        expect,
        same_as,
        what: whats.join("; "),
    }
}

/// Values of other types or out of range for a key; NaN and infinities are never allowed.
const POLICY_NON_FINITE: [&str; 6] = ["nan", "+nan", "-nan", "inf", "+inf", "-inf"];
const POLICY_NUMBERS: [&str; 13] = [
    "-1",
    "0",
    "-0.0",
    "1e300",
    "-1e300",
    "1e-300",
    "5e-324",
    "4294967296",
    "3600001.0",
    "1e6",
    "0.001",
    "99999999999999999999",
    "1.7976931348623157e308",
];

/// The TOML type of a value as written: `s`tring, `b`ool, `a`rray, `t`able, or `n`umber.
fn toml_kind(value: &str) -> char {
    match value.trim().chars().next() {
        Some('"') | Some('\'') => 's',
        Some('t') | Some('f') => 'b',
        Some('[') => 'a',
        Some('{') => 't',
        _ => 'n',
    }
}

/// One mutation of a policy text: the new text, what was done, what is guaranteed, and for
/// a cut of a complete file the policy it may only be accepted as.
fn mutate_policy(
    rng: &mut SplitMix64,
    text: &str,
    seed: &PolicySeed,
) -> (String, String, Expect, Option<Arc<PolicyConfig>>) {
    let lines: Vec<&str> = text.lines().collect();
    let key_lines: Vec<usize> = (0..lines.len())
        .filter(|&i| {
            let t = lines[i].trim();
            !t.is_empty() && !t.starts_with('#') && !t.starts_with('[') && t.contains('=')
        })
        .collect();
    let join = |lines: &[&str]| lines.iter().map(|l| format!("{l}\n")).collect::<String>();
    let complete = !seed.extends;
    // A strict cut of a complete file is refused unless it leaves the policy the same.
    let cut = |what: String, prefix: String| {
        let same = complete.then(|| Arc::clone(&seed.config));
        (prefix, what, Expect::Either, same)
    };
    if key_lines.is_empty() {
        let (raw, what) = mutate_bytes(rng, text.as_bytes());
        return (
            String::from_utf8_lossy(&raw).into_owned(),
            what.to_owned(),
            Expect::Either,
            None,
        );
    }
    let key_line = key_lines[rng.below(key_lines.len())];
    let (key, value) = lines[key_line].split_once('=').expect("a key line has `=`");
    let refuse_if_complete = if complete {
        Expect::Refuse
    } else {
        Expect::Either
    };
    match rng.below(11) {
        0 => {
            let at = rng.below(lines.len() + 1);
            cut(format!("cut at line boundary {at}"), join(&lines[..at]))
        }
        1 => {
            // Inside a line: inside a comment, inside a key's line (the last one most often:
            // there a cut can leave a shorter value that still parses), or anywhere.
            let comment_starts: Vec<usize> = text.match_indices('#').map(|(i, _)| i + 1).collect();
            let line_start = |i: usize| lines[..i].iter().map(|l| l.len() + 1).sum::<usize>();
            let mut at = match rng.below(4) {
                0 if !comment_starts.is_empty() => *pick(rng, &comment_starts) + rng.below(4),
                1 => {
                    let last = *key_lines.last().expect("key lines are not empty");
                    line_start(last) + rng.below(lines[last].len() + 1)
                }
                2 => line_start(key_line) + rng.below(lines[key_line].len() + 1),
                _ => rng.below(text.len() + 1),
            };
            at = at.min(text.len());
            while !text.is_char_boundary(at) {
                at -= 1;
            }
            // A cut inside the last key's value can leave a shorter value that parses
            // (`300.0` -> `3`): found here, refused since because a policy ends with a newline
            // (fuzz_corpus/policy/cut_inside_last_value.refuse.toml).
            cut(format!("cut at byte {at}"), text[..at].to_owned())
        }
        2 => {
            let mut out = lines.clone();
            out.remove(key_line);
            (
                join(&out),
                format!("dropped line {key_line} `{}`", lines[key_line]),
                refuse_if_complete,
                None,
            )
        }
        3 => {
            let v = *pick(rng, &POLICY_NON_FINITE);
            let mut out = lines.clone();
            let line = format!("{key}= {v}");
            out[key_line] = &line;
            (join(&out), format!("`{line}`"), Expect::Refuse, None)
        }
        4 => {
            let kind = toml_kind(value);
            let others: Vec<&str> = ["\"fuzz\"", "true", "[1.0]", "{ x = 1 }", "2.5"]
                .into_iter()
                .filter(|v| toml_kind(v) != kind)
                .collect();
            let v = *pick(rng, &others);
            let mut out = lines.clone();
            let line = format!("{key}= {v}");
            out[key_line] = &line;
            (
                join(&out),
                format!("wrong type `{line}`"),
                Expect::Refuse,
                None,
            )
        }
        5 => {
            let v = *pick(rng, &POLICY_NUMBERS);
            let mut out = lines.clone();
            let line = format!("{key}= {v}");
            out[key_line] = &line;
            (
                join(&out),
                format!("out of range? `{line}`"),
                Expect::Either,
                None,
            )
        }
        6 => {
            // An array with elements added or removed (issue 12 item 7: extra ones were cut).
            let arrays: Vec<usize> = key_lines
                .iter()
                .copied()
                .filter(|&i| lines[i].contains('['))
                .collect();
            let Some(&i) = arrays.get(rng.below(arrays.len().max(1))) else {
                return (text.to_owned(), "no array".to_owned(), Expect::Either, None);
            };
            let (k, v) = lines[i].split_once('=').expect("a key line has `=`");
            let inner = v.trim().trim_start_matches('[').trim_end_matches(']');
            let mut items: Vec<String> = inner.split(',').map(|s| s.trim().to_owned()).collect();
            match rng.below(3) {
                0 => items.push("9.0".to_owned()),
                1 => items.truncate(items.len().saturating_sub(1 + rng.below(2))),
                _ => items.extend(["0.5", "0.5", "0.5"].map(str::to_owned)),
            }
            let line = format!("{k}= [{}]", items.join(", "));
            let mut out = lines.clone();
            out[i] = &line;
            (join(&out), format!("array `{line}`"), Expect::Refuse, None)
        }
        7 => {
            let mut out = lines.clone();
            out.insert(key_line + 1, lines[key_line]);
            (
                join(&out),
                format!("duplicated `{}`", lines[key_line]),
                Expect::Refuse,
                None,
            )
        }
        8 => {
            let mut out = lines.clone();
            let line = *pick(
                rng,
                &[
                    "fuzz_unknown = 1",
                    "extends = \"mine\"",
                    "[fuzz_table]\nx = 1",
                ],
            );
            out.insert(rng.below(lines.len() + 1), line);
            (
                join(&out),
                format!("inserted `{line}`"),
                Expect::Refuse,
                None,
            )
        }
        10 if chance(rng, 0.2) => {
            let depth = *pick(rng, &NESTING_DEPTHS);
            let mut out = lines.clone();
            let line = format!("{key}= {}", nested_arrays(depth));
            out[key_line] = &line;
            (
                join(&out),
                format!("{} nested {depth} arrays deep", key.trim()),
                Expect::Refuse,
                None,
            )
        }
        9 => {
            // `extends = "defaults"` on top, then some lines dropped: the dropped keys (and
            // only they) are defaulted.
            let mut out: Vec<&str> = vec!["extends = \"defaults\""];
            out.extend(
                lines
                    .iter()
                    .copied()
                    .filter(|l| !l.trim_start().starts_with("extends")),
            );
            for _ in 0..rng.below(8) {
                if out.len() > 1 {
                    let i = 1 + rng.below(out.len() - 1);
                    out.remove(i);
                }
            }
            (
                join(&out),
                "extends defaults, lines dropped".to_owned(),
                Expect::Either,
                None,
            )
        }
        _ => {
            let (raw, what) = mutate_bytes(rng, text.as_bytes());
            (
                String::from_utf8_lossy(&raw).into_owned(),
                what.to_owned(),
                Expect::Either,
                None,
            )
        }
    }
}

// ------------------------------------------------------------------------------------------
// Target 3: trial CSV and sidecar.
// ------------------------------------------------------------------------------------------

/// A mutated trial: the CSV bytes and the sidecar (absent when `None`).
struct TrialCase {
    csv: Vec<u8>,
    sidecar: Option<Vec<u8>>,
    expect: Expect,
    /// Whether every non-empty line after the header is one sample (false after raw byte
    /// mutations, which may add quotes or line breaks inside a field).
    rows_are_lines: bool,
    what: String,
}

impl FuzzCase for TrialCase {
    fn render(&self) -> String {
        let sidecar = self
            .sidecar
            .as_ref()
            .map_or("(no sidecar)".to_owned(), |s| {
                String::from_utf8_lossy(s).into_owned()
            });
        format!(
            "{}\n----- sidecar (.json) -----\n{sidecar}\n",
            String::from_utf8_lossy(&self.csv)
        )
    }
    fn what(&self) -> String {
        self.what.clone()
    }
}

/// Trial files: never a panic; a NaN, infinite, empty or malformed number, a negative,
/// repeated, backward or out-of-range time, a row with a field more or less, a missing,
/// renamed or repeated column, a partial ground-truth set, fewer than two rows, a sidecar
/// without `format` or `name`, of another format, or cut short are refused; an accepted trial
/// has at least two samples, strictly rising stamps, finite values, one sample per row, and
/// keeps its sidecar's name as data (the `<img src=x onerror=alert(1)>` name of issue 12 item
/// 9 loads as text).
#[test]
fn fuzz_trial_csv_and_sidecar() {
    let mut corpus = Vec::new();
    let mut seeds = Vec::new();
    for (path, outcome) in corpus_files("trial", "csv") {
        let csv = std::fs::read(&path).expect("corpus CSV");
        let sidecar = std::fs::read(path.with_extension("json")).ok();
        let expect = if outcome == Outcome::Refused {
            Expect::Refuse
        } else {
            Expect::Either
        };
        let case = TrialCase {
            csv: csv.clone(),
            sidecar: sidecar.clone(),
            expect,
            rows_are_lines: true,
            what: format!("corpus file {}", file_name(&path)),
        };
        if outcome == Outcome::Accepted {
            seeds.push((csv, sidecar));
        }
        corpus.push((file_name(&path), case, outcome));
    }
    let dir = Arc::new(TempDir::new("fuzz-trial"));
    let seeds = Arc::new(seeds);
    fuzz(
        Target {
            name: "trial",
            stream: 3,
            ext: "txt",
            generate: Arc::new(move |rng| generate_trial(rng, &seeds)),
            check: Arc::new(move |case: &TrialCase| check_trial(case, &dir.0)),
        },
        corpus,
    );
}

fn check_trial(case: &TrialCase, dir: &Path) -> Result<Outcome, String> {
    let csv_path = dir.join("case.csv");
    let sidecar_path = dir.join("case.json");
    std::fs::write(&csv_path, &case.csv).map_err(|e| format!("writing the case: {e}"))?;
    match &case.sidecar {
        Some(s) => {
            std::fs::write(&sidecar_path, s).map_err(|e| format!("writing the case: {e}"))?
        }
        None => {
            let _ = std::fs::remove_file(&sidecar_path);
        }
    }
    let Ok(trial) = Trial::load(&csv_path) else {
        return judge(case.expect, Outcome::Refused);
    };
    judge(case.expect, Outcome::Accepted)?;
    let n = trial.len();
    if n < 2 || trial.stamps_ns().len() != n || trial.samples().len() != n {
        return Err(format!(
            "accepted a trial of {n} samples ({} stamps)",
            trial.stamps_ns().len()
        ));
    }
    if let Some(w) = trial.stamps_ns().windows(2).position(|w| w[1] <= w[0]) {
        return Err(format!(
            "accepted stamps that do not rise at sample {}",
            w + 1
        ));
    }
    if let Some(i) = trial
        .samples()
        .iter()
        .position(|s| s.iter().any(|v| !v.is_finite()))
    {
        return Err(format!(
            "accepted a non-finite sample {i}: {:?}",
            trial.samples()[i]
        ));
    }
    if let Some(truth) = trial.truth() {
        let finite = |g: &tipguard_trials::GroundTruth| {
            [
                g.roll_rad,
                g.pitch_rad,
                g.stability_margin_rad,
                g.slip_ratio,
            ]
            .iter()
            .all(|v| v.is_finite())
        };
        if truth.len() != n || !truth.iter().all(finite) {
            return Err(
                "accepted ground truth that is not finite or not one per sample".to_owned(),
            );
        }
    }
    if trial.labels().is_some_and(|l| l.len() != n) {
        return Err("accepted labels that are not one per sample".to_owned());
    }
    if trial.meta().format != FORMAT_TAG {
        return Err(format!(
            "accepted a sidecar of format {:?}",
            trial.meta().format
        ));
    }
    if let Some(name) = case
        .sidecar
        .as_ref()
        .and_then(|s| serde_json::from_slice::<Value>(s).ok())
        .and_then(|v| v.get("name").and_then(Value::as_str).map(str::to_owned))
        && trial.meta().name != name
    {
        return Err(format!(
            "the sidecar's name {name:?} became {:?}",
            trial.meta().name
        ));
    }
    if case.rows_are_lines {
        let text = String::from_utf8_lossy(&case.csv);
        let rows = text
            .lines()
            .filter(|l| !l.trim().is_empty())
            .count()
            .saturating_sub(1);
        if rows != n {
            return Err(format!("{rows} data rows became {n} samples"));
        }
    }
    Ok(Outcome::Accepted)
}

/// Cells a loader must refuse in a number column.
const BAD_NUMBERS: [&str; 12] = [
    "NaN", "nan", "inf", "-inf", "Infinity", "1e39", "-1e39", "", "abc", "0x10", "1.0.0", "--1",
];
/// Cells that are numbers, some odd.
const ODD_NUMBERS: [&str; 10] = [
    "-0", "0", "1e-50", "1e30", "-1", "+1.5", ".5", "5.", "1E3", "3.4e38",
];

/// Draws a trial case: one mutation of the CSV or of the sidecar with a known expected
/// outcome, or several stacked (expect either).
fn generate_trial(rng: &mut SplitMix64, seeds: &[(Vec<u8>, Option<Vec<u8>>)]) -> TrialCase {
    let (csv, sidecar) = pick(rng, seeds).clone();
    let mut case = TrialCase {
        csv,
        sidecar,
        expect: Expect::Either,
        rows_are_lines: true,
        what: String::new(),
    };
    let stacked = if chance(rng, 0.25) {
        2 + rng.below(3)
    } else {
        1
    };
    let mut whats = Vec::new();
    for _ in 0..stacked {
        let (what, expect) = if chance(rng, 0.3) {
            mutate_sidecar(rng, &mut case)
        } else {
            mutate_csv(rng, &mut case)
        };
        whats.push(what);
        case.expect = expect;
    }
    if stacked > 1 {
        case.expect = Expect::Either;
    }
    case.what = whats.join("; ");
    case
}

fn mutate_csv(rng: &mut SplitMix64, case: &mut TrialCase) -> (String, Expect) {
    let text = String::from_utf8_lossy(&case.csv).into_owned();
    let mut rows: Vec<Vec<String>> = text
        .lines()
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    // Cell mutations need a rectangular table with its time and IMU columns (an earlier
    // stacked mutation may have broken it): otherwise mutate the bytes.
    let rectangular = rows.iter().all(|r| r.len() == rows[0].len());
    let has_columns = ["t", "ax", "ay", "az", "gx", "gy", "gz"]
        .iter()
        .all(|n| rows.first().is_some_and(|h| h.iter().any(|c| c == n)));
    if rows.len() < 3 || !rectangular || !has_columns || chance(rng, 0.1) {
        let (raw, what) = mutate_bytes(rng, &case.csv);
        case.csv = raw;
        case.rows_are_lines = false;
        return (format!("csv {what}"), Expect::Either);
    }
    let header: Vec<String> = rows[0].clone();
    let width = header.len();
    let col_of = |name: &str| header.iter().position(|h| h == name);
    let required = ["t", "ax", "ay", "az", "gx", "gy", "gz"];
    let truth = ["roll", "pitch", "stability_margin", "slip_ratio"];
    let number_cols: Vec<usize> = required
        .iter()
        .chain(&truth)
        .filter_map(|n| col_of(n))
        .collect();
    let row = 1 + rng.below(rows.len() - 1);
    let (what, expect) = match rng.below(9) {
        0 => {
            let col = *pick(rng, &number_cols);
            let v = *pick(rng, &BAD_NUMBERS);
            rows[row][col] = v.to_owned();
            (
                format!("row {row} `{}` = {v:?}", header[col]),
                Expect::Refuse,
            )
        }
        1 => {
            let col = *pick(rng, &number_cols);
            let v = *pick(rng, &ODD_NUMBERS);
            rows[row][col] = v.to_owned();
            // A time cell of these may repeat, go back, or be negative: leave it to the
            // accepted-trial checks.
            (
                format!("row {row} `{}` = {v:?}", header[col]),
                Expect::Either,
            )
        }
        2 => {
            // Time: negative, out of range, repeated or backward.
            let Some(t) = col_of("t") else {
                return ("no time column".to_owned(), Expect::Either);
            };
            let previous: f64 = rows[row - 1][t].parse().unwrap_or(0.0);
            let v = match rng.below(4) {
                0 => format!("{}", -(0.01 + rng.next_f64())),
                1 => pick(rng, &["1.9e10", "1e300", "18446744073.71"]).to_string(),
                2 => rows[row - 1][t].clone(),
                _ => format!("{}", previous - 0.005),
            };
            rows[row][t] = v.clone();
            (format!("row {row} time = {v}"), Expect::Refuse)
        }
        3 => {
            if chance(rng, 0.5) {
                rows[row].push("1.0".to_owned());
                (format!("row {row} has a field more"), Expect::Refuse)
            } else {
                rows[row].pop();
                (format!("row {row} has a field fewer"), Expect::Refuse)
            }
        }
        4 => {
            // Rename or repeat a header name.
            let col = rng.below(width);
            let known: Vec<&str> = required
                .iter()
                .chain(&truth)
                .copied()
                .chain(["label"])
                .collect();
            let new = if chance(rng, 0.5) {
                "fuzz".to_owned()
            } else {
                (*pick(rng, &known)).to_owned()
            };
            let old = header[col].clone();
            rows[0][col] = new.clone();
            let required_lost = required.contains(&old.as_str());
            let truth_partial = truth.contains(&old.as_str());
            let repeated = new != old && known.contains(&new.as_str());
            let expect = if (required_lost || truth_partial || repeated) && new != old {
                Expect::Refuse
            } else {
                Expect::Either
            };
            (format!("header `{old}` renamed `{new}`"), expect)
        }
        5 => {
            // Remove a whole column.
            let col = rng.below(width);
            let old = header[col].clone();
            for r in &mut rows {
                if col < r.len() {
                    r.remove(col);
                }
            }
            let expect = if required.contains(&old.as_str()) || truth.contains(&old.as_str()) {
                Expect::Refuse
            } else {
                Expect::Either
            };
            (format!("column `{old}` removed"), expect)
        }
        6 => {
            let keep = rng.below(4);
            rows.truncate(1 + keep);
            let expect = if keep < 2 {
                Expect::Refuse
            } else {
                Expect::Either
            };
            (format!("kept {keep} data rows"), expect)
        }
        7 => {
            rows.remove(0);
            ("header removed".to_owned(), Expect::Refuse)
        }
        _ => {
            let col = col_of("label").unwrap_or(width - 1);
            let v = *pick(rng, &["tipping", "NORMAL?", "1", "slip ", " tipped_over"]);
            rows[row][col] = v.to_owned();
            // Cells are trimmed: `slip ` is the label `slip`.
            let known = ["normal", "slip", "tip_over_risk", "tipped_over"];
            let expect = if header[col] == "label" && !known.contains(&v.trim()) {
                Expect::Refuse
            } else {
                Expect::Either
            };
            (format!("row {row} label = {v:?}"), expect)
        }
    };
    case.csv = rows
        .iter()
        .map(|r| format!("{}\n", r.join(",")))
        .collect::<String>()
        .into_bytes();
    (what, expect)
}

fn mutate_sidecar(rng: &mut SplitMix64, case: &mut TrialCase) -> (String, Expect) {
    let Some(doc) = case
        .sidecar
        .as_ref()
        .and_then(|s| serde_json::from_slice::<Value>(s).ok())
    else {
        case.sidecar = Some(br#"{"format": "tipguard-trial/1", "name": "restored"}"#.to_vec());
        return ("sidecar restored".to_owned(), Expect::Either);
    };
    let mut doc = doc;
    let set = |doc: &mut Value, key: &str, v: Value| {
        if let Some(o) = doc.as_object_mut() {
            o.insert(key.to_owned(), v);
        }
    };
    let (what, expect) = match rng.below(8) {
        0 => {
            let name = *pick(
                rng,
                &[
                    "<img src=x onerror=alert(1)>",
                    "</script><script>alert(1)</script>",
                    "\u{202e}evil",
                    "a\"b\\c\n",
                    "",
                ],
            );
            set(&mut doc, "name", json!(name));
            (format!("name = {name:?}"), Expect::Either)
        }
        1 => {
            let key = *pick(rng, &["format", "name"]);
            doc.as_object_mut().map(|o| o.remove(key));
            (format!("dropped `{key}`"), Expect::Refuse)
        }
        2 => {
            let (key, v) = pick(
                rng,
                &[
                    ("format", json!("tipguard-trial/2")),
                    ("format", json!(1)),
                    ("name", json!(12)),
                    ("name", Value::Null),
                    ("source", json!("hacked")),
                    ("seed", json!(-1)),
                    ("seed", json!(1.5)),
                    ("seed", json!(1e300)),
                    ("notes", json!(["not", "a", "string"])),
                ],
            )
            .clone();
            set(&mut doc, key, v.clone());
            (format!("`{key}` = {v}"), Expect::Refuse)
        }
        3 => {
            set(&mut doc, "fuzz_unknown", json!({"x": [1, 2]}));
            ("unknown key".to_owned(), Expect::Either)
        }
        4 => {
            let key = *pick(rng, &["rover", "terrain", "notes", "scenario", "generator"]);
            set(&mut doc, key, Value::Null);
            (format!("`{key}` = null"), Expect::Either)
        }
        5 => {
            let text = serde_json::to_vec(&doc).expect("a Value serialises");
            let close = text.iter().rposition(|&b| b == b'}').unwrap_or(0);
            let at = rng.below(close.max(1));
            case.sidecar = Some(text[..at].to_vec());
            return (format!("sidecar cut at byte {at}"), Expect::Refuse);
        }
        6 if chance(rng, 0.3) => {
            // `rover` is free-form JSON: nesting is the parser's to bound.
            let depth = *pick(rng, &NESTING_DEPTHS);
            let text = format!(
                "{{\"format\": \"{FORMAT_TAG}\", \"name\": \"deep\", \"rover\": {}}}",
                nested_arrays(depth)
            );
            case.sidecar = Some(text.into_bytes());
            return (format!("rover nested {depth} arrays deep"), Expect::Either);
        }
        6 => {
            case.sidecar = None;
            return ("no sidecar".to_owned(), Expect::Either);
        }
        _ => {
            let text = serde_json::to_vec(&doc).expect("a Value serialises");
            let (raw, what) = mutate_bytes(rng, &text);
            case.sidecar = Some(raw);
            return (format!("sidecar {what}"), Expect::Either);
        }
    };
    case.sidecar = Some(serde_json::to_vec_pretty(&doc).expect("a Value serialises"));
    (what, expect)
}

// ------------------------------------------------------------------------------------------
// Target 4: ImuSample bytes into the tick.
// ------------------------------------------------------------------------------------------

/// One sample of a case: the message, its receive time on the host clock, and the verdict a
/// corpus row states (`None`: any).
#[derive(Debug, Clone, Copy)]
struct Received {
    sample: ImuSample,
    received_ns: u64,
    accepted: Option<bool>,
}

/// A sequence of IMU messages into one fresh tick.
struct ImuCase {
    samples: Vec<Received>,
    what: String,
}

impl FuzzCase for ImuCase {
    /// The corpus format (`fuzz_corpus/imu/README.md`).
    fn render(&self) -> String {
        let mut out = "seq,stamp_ns,received_ns,ax,ay,az,gx,gy,gz,expect\n".to_owned();
        for r in &self.samples {
            let values: Vec<String> = r.sample.values.iter().map(|v| format!("{v:?}")).collect();
            let expect = match r.accepted {
                Some(true) => "accept",
                Some(false) => "reject",
                None => "any",
            };
            out.push_str(&format!(
                "{},{},{},{},{expect}\n",
                r.sample.seq,
                r.sample.stamp_ns,
                r.received_ns,
                values.join(",")
            ));
        }
        out
    }
    fn what(&self) -> String {
        self.what.clone()
    }
}

/// Reads a corpus file of IMU rows (`#` lines are comments, the first other line the header).
fn parse_imu_rows(text: &str) -> Vec<Received> {
    text.lines()
        .filter(|l| !l.trim().is_empty() && !l.starts_with('#'))
        .skip(1)
        .map(|line| {
            let cells: Vec<&str> = line.split(',').map(str::trim).collect();
            assert_eq!(cells.len(), 10, "an IMU corpus row has 10 cells: {line}");
            let int = |s: &str| s.parse::<u64>().unwrap_or_else(|e| panic!("{s:?}: {e}"));
            let float = |s: &str| s.parse::<f32>().unwrap_or_else(|e| panic!("{s:?}: {e}"));
            let mut values = [0.0; 6];
            for (v, cell) in values.iter_mut().zip(&cells[3..9]) {
                *v = float(cell);
            }
            Received {
                sample: ImuSample {
                    seq: int(cells[0]),
                    stamp_ns: int(cells[1]),
                    values,
                },
                received_ns: int(cells[2]),
                accepted: match cells[9] {
                    "accept" => Some(true),
                    "reject" => Some(false),
                    "any" => None,
                    other => panic!("unknown expectation {other:?}"),
                },
            }
        })
        .collect()
}

/// IMU messages into the tick: never a panic; a non-finite sample is never accepted; an
/// accepted sample is later than the one before and at most the host time elapsed plus the
/// stale deadline ahead of it, unless it is a resynchronisation (flagged); a stream of
/// rejected samples past the stale deadline is an EmergencyStop; every decision is well
/// formed; and after any prefix (u64::MAX stamps, 0 - 1 underflows, stamps going back, a
/// wrapping sequence, NaN, infinities, subnormals, random bytes) the stale deadline still
/// stops the rover 1 ns after it passes (issue 12 case 1).
#[test]
fn fuzz_imu_samples_into_the_tick() {
    let model = shipped_model();
    let config = shipped_policy();
    let proto =
        Arc::new(Tick::new(&model, &config).expect("the shipped model and policy build a Tick"));
    let values = Arc::new(real_values());
    let slow = config.escalation.slow_down_speed_scale as f32;
    let mut corpus = Vec::new();
    for path in corpus_imu_files() {
        let samples = parse_imu_rows(&read(&path));
        // The outcome of a stream: refused when the guard rejects any of its samples.
        let outcome = if samples.iter().any(|r| r.accepted == Some(false)) {
            Outcome::Refused
        } else {
            Outcome::Accepted
        };
        let case = ImuCase {
            samples,
            what: format!("corpus file {}", file_name(&path)),
        };
        corpus.push((file_name(&path), case, outcome));
    }
    let check_proto = Arc::clone(&proto);
    fuzz(
        Target {
            name: "imu",
            stream: 4,
            ext: "csv",
            generate: Arc::new(move |rng| generate_imu(rng, &values)),
            check: Arc::new(move |case: &ImuCase| check_imu(case, &check_proto, slow)),
        },
        corpus,
    );
}

/// The IMU corpus: every `*.csv` (each row states its verdict; every file must end in the
/// stale stop).
fn corpus_imu_files() -> Vec<PathBuf> {
    let dir = corpus_dir("imu");
    let files = tipguard_tests::fixtures::files_with_extension(&dir, "csv");
    assert!(!files.is_empty(), "no IMU corpus in {}", dir.display());
    files
}

fn check_imu(case: &ImuCase, proto: &Tick, slow_down_speed_scale: f32) -> Result<Outcome, String> {
    let mut tick = proto.clone();
    let stale = tick.stale_after_ns();
    // The previous sample when it was accepted: (stamp, receive time).
    let mut previous_accepted: Option<(u64, u64)> = None;
    // The host time since which no sample was accepted (the first receive time before any).
    let mut since_ns: Option<u64> = None;
    let mut last_ns = 0;
    let mut any_rejected = false;
    for (k, r) in case.samples.iter().enumerate() {
        let s = &r.sample;
        let standing = tick.last_decision();
        let out = tick.on_sample(s, r.received_ns, 0, &mut NoClock);
        let at = format!("sample {k} (seq {}, stamp {})", s.seq, s.stamp_ns);
        let now = r.received_ns.max(last_ns);
        if out.now_ns != now {
            return Err(format!(
                "{at}: tick time {} instead of the host's {now}",
                out.now_ns
            ));
        }
        check_decision(&out.decision, slow_down_speed_scale).map_err(|e| format!("{at}: {e}"))?;
        if out.verdict.stale {
            // Older than the stale deadline when received: dropped unjudged. Nothing is
            // stepped, the tick time stays at the last judged sample (the deadline runs from
            // it), and the output is the standing decision.
            if out.verdict.accepted || Some(out.decision) != standing {
                return Err(format!(
                    "{at}: a stale sample changed the decision or was accepted: {out:?}"
                ));
            }
            if tick.last_tick_ns() != Some(last_ns) {
                return Err(format!("{at}: a stale sample moved the tick time"));
            }
            any_rejected = true;
            if r.accepted == Some(true) {
                return Err(format!(
                    "{at}: dropped as stale, the corpus row says accepted"
                ));
            }
            continue;
        }
        last_ns = now;
        let accepted = out.verdict.accepted;
        any_rejected |= !accepted;
        if let Some(expected) = r.accepted
            && expected != accepted
        {
            return Err(format!(
                "{at}: accepted {accepted}, the corpus row says {expected}"
            ));
        }
        if accepted && s.values.iter().any(|v| !v.is_finite()) {
            return Err(format!(
                "{at}: a non-finite sample was accepted: {:?}",
                s.values
            ));
        }
        let resynced = out.verdict.faults.contains(Cause::SEQUENCE_GAP)
            && out
                .verdict
                .faults
                .intersects(Cause::TIME_ORDER | Cause::STAMP_AHEAD);
        if accepted
            && !resynced
            && let Some((stamp, received)) = previous_accepted
        {
            if s.stamp_ns <= stamp {
                return Err(format!(
                    "{at}: accepted a stamp not after the previous {stamp}"
                ));
            }
            let slack = now.saturating_sub(received).saturating_add(stale);
            if s.stamp_ns - stamp > slack {
                return Err(format!(
                    "{at}: accepted a stamp {} ns ahead of the previous, more than the host's {} ns plus the stale deadline",
                    s.stamp_ns - stamp,
                    now - received
                ));
            }
        }
        let since = *since_ns.get_or_insert(now);
        if !accepted && now - since > stale && out.decision.level != Level::EmergencyStop {
            return Err(format!(
                "{at}: no sample accepted for {} ns (stale after {stale}) but the level is {}",
                now - since,
                out.decision.level
            ));
        }
        if accepted {
            since_ns = Some(now);
        }
        previous_accepted = accepted.then_some((s.stamp_ns, now));
    }
    if !case.samples.is_empty() {
        check_stale_stop(&mut tick, last_ns, since_ns.unwrap_or(last_ns))?;
    }
    Ok(if any_rejected {
        Outcome::Refused
    } else {
        Outcome::Accepted
    })
}

/// f32 values the sample guard must survive.
fn odd_f32(rng: &mut SplitMix64) -> f32 {
    let random = f32::from_bits(rng.next_u64() as u32);
    *pick(
        rng,
        &[
            f32::NAN,
            -f32::NAN,
            f32::from_bits(0x7fc0_0001),
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MIN_POSITIVE / 2.0,
            -f32::MIN_POSITIVE / 4.0,
            0.0,
            -0.0,
            f32::MAX,
            -f32::MAX,
            1e30,
            156.9,
            155.4,
            34.9,
            random,
        ],
    )
}

/// An ImuSample from 40 bytes, field by field in the wire's little-endian layout.
fn imu_from_bytes(b: &[u8]) -> ImuSample {
    let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
    let f32_at = |i: usize| f32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"));
    ImuSample {
        seq: u64_at(0),
        stamp_ns: u64_at(8),
        values: [
            f32_at(16),
            f32_at(20),
            f32_at(24),
            f32_at(28),
            f32_at(32),
            f32_at(36),
        ],
    }
}

/// Draws a sequence: a real stream from an honest driver (seq +1, stamps 10 ms apart, the
/// host clock advancing 10 ms per sample), each message mutated with a per-case probability.
fn generate_imu(rng: &mut SplitMix64, values: &[[f32; 6]]) -> ImuCase {
    let n = 1 + rng.below(120);
    let p = *pick(rng, &[0.02, 0.1, 0.3, 1.0]);
    let mut seq = if chance(rng, 0.2) {
        u64::MAX - rng.below(5) as u64
    } else {
        rng.below(1000) as u64
    };
    let mut clock_offset: u64 = 0; // the driver's clock relative to the host (wrapping)
    let mut stuck: Option<[f32; 6]> = None;
    let mut samples: Vec<Received> = Vec::with_capacity(n);
    let mut whats = Vec::new();
    let mut forged_run = 0;
    for i in 0..n {
        let received_ns = HOST_START_NS + i as u64 * PERIOD_NS;
        let mut s = ImuSample {
            seq,
            stamp_ns: (received_ns - 1_000_000).wrapping_add(clock_offset),
            values: stuck.unwrap_or(values[i % values.len()]),
        };
        seq = seq.wrapping_add(1);
        if forged_run > 0 {
            // A consistent run of forged stamps near u64::MAX: the guard may resynchronise.
            forged_run -= 1;
            s.stamp_ns = u64::MAX - 1000 - forged_run;
        } else if chance(rng, p) {
            let previous = samples.last().map(|r| r.sample);
            let what = match rng.below(12) {
                0 => {
                    let axis = rng.below(6);
                    s.values[axis] = odd_f32(rng);
                    "odd value"
                }
                1 => {
                    for v in &mut s.values {
                        *v = odd_f32(rng);
                    }
                    "odd values"
                }
                2 => {
                    s.stamp_ns = u64::MAX;
                    "stamp u64::MAX"
                }
                3 => {
                    s.stamp_ns = 0u64.wrapping_sub(*pick(rng, &[1, PERIOD_NS, 1_000_000_000]));
                    "stamp 0 - x underflow"
                }
                4 => {
                    let back = *pick(rng, &[0, 1, PERIOD_NS, 2 * PERIOD_NS, 1_000_000_000]);
                    s.stamp_ns = previous.map_or(0, |p| p.stamp_ns).wrapping_sub(back);
                    "stamp repeated or back"
                }
                5 => {
                    s.stamp_ns = s
                        .stamp_ns
                        .wrapping_add(*pick(rng, &[30_000_000, 1_000_000_000, 3_600_000_000_000]));
                    "stamp ahead"
                }
                6 => {
                    seq = *pick(
                        rng,
                        &[
                            u64::MAX,
                            0,
                            s.seq,
                            s.seq.wrapping_sub(5),
                            s.seq.wrapping_add(1000),
                        ],
                    );
                    s.seq = seq;
                    seq = seq.wrapping_add(1);
                    "sequence wrapped, repeated or jumped"
                }
                7 => {
                    clock_offset = clock_offset.wrapping_add(*pick(
                        rng,
                        &[0u64.wrapping_sub(HOST_START_NS * 2), 1 << 63, 5_000_000_000],
                    ));
                    s.stamp_ns = (received_ns - 1_000_000).wrapping_add(clock_offset);
                    "driver clock jumped"
                }
                8 => {
                    s = imu_from_bytes(&bytes(rng, 40));
                    "random bytes"
                }
                9 => {
                    stuck = Some(s.values);
                    "axes stuck from here"
                }
                10 => {
                    forged_run = 1 + rng.below(14) as u64;
                    s.stamp_ns = u64::MAX - 1000 - forged_run;
                    "a run of forged stamps"
                }
                _ => {
                    s.stamp_ns = rng.next_u64();
                    "random stamp"
                }
            };
            whats.push(format!("{i}: {what}"));
        }
        samples.push(Received {
            sample: s,
            received_ns,
            accepted: None,
        });
    }
    ImuCase {
        samples,
        what: if whats.is_empty() {
            "honest stream".to_owned()
        } else {
            whats.join(", ")
        },
    }
}

// ------------------------------------------------------------------------------------------
// Target 5: SafetyCommand bytes through the controller's gate and speed limit.
// ------------------------------------------------------------------------------------------

/// A sequence of commands (with their publisher origins) into one fresh gate, read with one
/// speed ceiling.
struct CommandCase {
    commands: Vec<(SafetyCommand, u128)>,
    ceiling: f32,
    what: String,
}

impl FuzzCase for CommandCase {
    fn render(&self) -> String {
        let mut out = format!("slow_down_ceiling {:?}\n", self.ceiling);
        for (c, origin) in &self.commands {
            out.push_str(&format!("origin {origin:#x}: {c:?}\n"));
        }
        out
    }
    fn what(&self) -> String {
        self.what.clone()
    }
}

/// SafetyCommand bytes: never a panic; `speed_limit` is never NaN, always in [0, 1], never
/// above the ceiling of the level (1 for Nominal and Warning, the controller's clamped
/// ceiling for SlowDown, 0 for EmergencyStop) nor above the message's scale, and 0 for
/// another wire version, an unknown level or kind, a NaN scale, or a kind that is always a
/// stop; the drive gate admits only this version with a nonzero run id, within a run only the
/// pinned origin with a rising sequence, a new run only from its fresh start, once it
/// refuses it refuses everything after, and it never grants more than the command's
/// `speed_limit`, nor anything under a zero permit.
#[test]
fn fuzz_safety_commands_through_the_gate() {
    fuzz(
        Target {
            name: "command",
            stream: 5,
            ext: "txt",
            generate: Arc::new(generate_commands),
            check: Arc::new(check_commands),
        },
        Vec::new(),
    );
}

fn check_speed_limit(c: &SafetyCommand, ceiling: f32) -> Result<(), String> {
    let limit = c.speed_limit(ceiling);
    let fail = |why: &str| {
        Err(format!(
            "speed_limit({ceiling:?}) = {limit:?}: {why}; {c:?}"
        ))
    };
    if limit.is_nan() || !(0.0..=1.0).contains(&limit) {
        return fail("outside [0, 1]");
    }
    let level = Level::from_u8(c.level);
    let kind = CommandKind::from_u8(c.kind);
    let must_stop = c.version != WIRE_VERSION
        || level.is_none()
        || kind.is_none()
        || c.speed_scale.is_nan()
        || level == Some(Level::EmergencyStop)
        || matches!(
            kind,
            Some(CommandKind::Deadline | CommandKind::AwaitingInput | CommandKind::Shutdown)
        );
    if must_stop && limit != 0.0 {
        return fail("must be a stop");
    }
    if level == Some(Level::SlowDown) {
        let cap = if ceiling.is_nan() {
            0.0
        } else {
            ceiling.clamp(0.0, 1.0)
        };
        if limit > cap {
            return fail("above the SlowDown ceiling");
        }
    }
    if limit > c.speed_scale.max(0.0) {
        return fail("above the message's own scale");
    }
    Ok(())
}

fn check_commands(case: &CommandCase) -> Result<Outcome, String> {
    let config = GateConfig::new(200_000_000, SLOW_DOWN_CEILING, false).expect("valid gate");
    let mut gate = Gate::new(config);
    let mut admitted: Option<(u64, u128, u64)> = None; // (run, origin, seq) last admitted
    let mut refused = false;
    let mut any_admitted = false;
    for (k, (c, origin)) in case.commands.iter().enumerate() {
        check_speed_limit(c, case.ceiling)?;
        check_speed_limit(c, SLOW_DOWN_CEILING)?;
        let now_ns = k as u64 * 10_000_000;
        let verdict = gate.admit(&c.gate_view(), *origin, now_ns);
        let at = format!(
            "command {k} (seq {}, run {:#x}, origin {origin:#x})",
            c.seq, c.run_id
        );
        if let Ok(granted) = verdict {
            let limit = c.speed_limit(SLOW_DOWN_CEILING);
            if granted > limit || (c.permit_ns == 0 && granted != 0.0) {
                return Err(format!(
                    "{at}: granted {granted} above its limit {limit} or under a zero permit"
                ));
            }
        }
        if refused && verdict.is_ok() {
            return Err(format!("{at}: admitted after the gate refused"));
        }
        if verdict.is_err() {
            refused = true;
            if gate.refused().is_none() {
                return Err(format!("{at}: refused but the gate is not latched"));
            }
            continue;
        }
        any_admitted = true;
        if c.version != WIRE_VERSION || c.run_id == 0 {
            return Err(format!(
                "{at}: admitted version {} run id {}",
                c.version, c.run_id
            ));
        }
        if let Some((run, pinned, seq)) = admitted {
            if c.run_id == run && (*origin != pinned || c.seq <= seq) {
                return Err(format!(
                    "{at}: admitted a foreign origin or a sequence not after {seq}"
                ));
            }
            let fresh = c.seq == 0 && c.kind() == Some(CommandKind::AwaitingInput);
            if c.run_id != run && !fresh {
                return Err(format!("{at}: admitted a new run without its fresh start"));
            }
        }
        admitted = Some((c.run_id, *origin, c.seq));
        if gate.pinned() != Some((c.run_id, *origin)) {
            return Err(format!(
                "{at}: admitted but the gate pins {:?}",
                gate.pinned()
            ));
        }
    }
    Ok(if any_admitted {
        Outcome::Accepted
    } else {
        Outcome::Refused
    })
}

/// A SafetyCommand from 96 bytes, field by field in the wire's little-endian layout.
fn command_from_bytes(b: &[u8]) -> SafetyCommand {
    let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
    let u32_at = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"));
    SafetyCommand {
        seq: u64_at(0),
        stamp_ns: u64_at(8),
        run_id: u64_at(16),
        sample_seq: u64_at(24),
        cause_seq: u64_at(32),
        received_ns: u64_at(40),
        cause: u32_at(48),
        active: u32_at(52),
        speed_scale: f32::from_bits(u32_at(56)),
        permit_ns: u32_at(60),
        source_id: u32_at(64),
        key_epoch: u32_at(68),
        level: b[72],
        requested: b[73],
        kind: b[74],
        version: b[75],
        stop_profile: b[76],
        reserved: b[77..80].try_into().expect("3 bytes"),
        mac: b[80..96].try_into().expect("16 bytes"),
    }
}

/// Draws a supervisor's honest command stream (fresh start or joined late), each command
/// mutated with a per-case probability: fields from random bytes, out-of-range levels,
/// kinds and versions, odd scales, sequences going back, other runs and origins.
fn generate_commands(rng: &mut SplitMix64) -> CommandCase {
    let n = 1 + rng.below(40);
    let p = *pick(rng, &[0.05, 0.2, 1.0]);
    let mut run = 1 + rng.next_u64() % u64::MAX;
    let mut origin = u128::from(rng.next_u64()) << 64 | u128::from(rng.next_u64());
    let mut seq = if chance(rng, 0.5) {
        0
    } else {
        rng.next_u64() >> 8
    };
    let mut commands = Vec::with_capacity(n);
    let mut whats = Vec::new();
    for i in 0..n {
        let level = *pick(rng, &Level::ALL);
        let kind = if seq == 0 {
            CommandKind::AwaitingInput
        } else {
            *pick(
                rng,
                &[
                    CommandKind::Sample,
                    CommandKind::Heartbeat,
                    CommandKind::Reset,
                ],
            )
        };
        let mut c = SafetyCommand::stop(seq, seq.wrapping_mul(PERIOD_NS), seq, kind, Cause::NONE);
        c.run_id = run;
        c.permit_ns = *pick(rng, &[50_000_000, 50_000_000, 0, u32::MAX]);
        if kind != CommandKind::AwaitingInput {
            c.level = level.as_u8();
            c.speed_scale = match level {
                Level::Nominal | Level::Warning => 1.0,
                Level::SlowDown => 0.5,
                Level::EmergencyStop => 0.0,
            };
        }
        seq += 1;
        let mut from = origin;
        if chance(rng, p) {
            let what = match rng.below(10) {
                0 => {
                    c = command_from_bytes(&bytes(rng, 96));
                    "random bytes"
                }
                1 => {
                    c.level = 4 + rng.below(252) as u8;
                    "unknown level"
                }
                2 => {
                    c.kind = 6 + rng.below(250) as u8;
                    "unknown kind"
                }
                3 => {
                    c.version = *pick(rng, &[0, 1, 2, 4, 255]);
                    "another version"
                }
                4 => {
                    c.speed_scale = odd_f32(rng);
                    "odd scale"
                }
                5 => {
                    c.seq = c.seq.saturating_sub(*pick(rng, &[0, 1, 2, 100]));
                    "sequence repeated or back"
                }
                6 => {
                    // A restarted supervisor: its fresh start, then its stream.
                    run = 1 + rng.next_u64() % u64::MAX;
                    origin = origin.wrapping_add(1);
                    from = origin;
                    c = SafetyCommand::stop(0, 0, 0, CommandKind::AwaitingInput, Cause::NONE);
                    c.run_id = run;
                    seq = 1;
                    "a new run from its fresh start"
                }
                7 => {
                    c.run_id = *pick(rng, &[0, run.wrapping_add(1), u64::MAX]);
                    "another run id"
                }
                8 => {
                    from = origin ^ 1;
                    "another origin"
                }
                _ => {
                    c.level = Level::SlowDown.as_u8();
                    c.speed_scale = *pick(rng, &[1.0, 2.0, f32::INFINITY, 0.75]);
                    "a SlowDown asking for speed"
                }
            };
            whats.push(format!("{i}: {what}"));
        }
        commands.push((c, from));
    }
    let ceiling = if chance(rng, 0.5) {
        SLOW_DOWN_CEILING
    } else {
        odd_f32(rng)
    };
    CommandCase {
        commands,
        ceiling,
        what: if whats.is_empty() {
            "honest stream".to_owned()
        } else {
            whats.join(", ")
        },
    }
}

// ------------------------------------------------------------------------------------------
// Target 6: ResetRequest bytes through the reset gate and the tick.
// ------------------------------------------------------------------------------------------

/// The supervisor run the reset target's gate belongs to.
const RUN_ID: u64 = 0x5EED_0012;

/// Requests (with the host time they are handled at) into a tick latched in EmergencyStop,
/// honest samples flowing every 10 ms between them.
struct ResetCase {
    /// Per step: a request handled after that step's sample, if any.
    steps: Vec<Option<ResetRequest>>,
    what: String,
}

impl FuzzCase for ResetCase {
    fn render(&self) -> String {
        let mut out =
            format!("run id {RUN_ID:#x}; step k: sample k at host time start + 10 ms k\n");
        for (k, r) in self.steps.iter().enumerate() {
            if let Some(r) = r {
                out.push_str(&format!("step {k}: {r:?} at host {}\n", reset_host_ns(k)));
            }
        }
        out
    }
    fn what(&self) -> String {
        self.what.clone()
    }
}

/// A tick latched in EmergencyStop by stale input, with samples flowing again: a fresh reset
/// for its stop is accepted.
struct LatchedTick {
    tick: Tick,
    /// Where its honest stream continues.
    next: usize,
}

/// The host time of step `k` of a reset case (ns).
fn reset_host_ns(k: usize) -> u64 {
    HOST_START_NS + (100 + k as u64) * PERIOD_NS
}

/// Operator resets: never a panic; the gate admits only this wire version, a nonzero request
/// id that is not the one handled last, this run's id (a reset for a wrong run id is
/// refused), and a stamp no later than the host clock and at most the maximum age old, and it
/// admits every request that passes them; the tick then releases only the stop the request
/// names, only from a latched EmergencyStop, to SlowDown; and afterwards the stale deadline
/// still stops the rover.
#[test]
fn fuzz_reset_requests_through_the_gate_and_the_tick() {
    let model = shipped_model();
    // A latching stale stop (the default is protective: it clears by itself, nothing to
    // reset), so the resets below have a latched stop to release.
    let mut config = shipped_policy();
    config.sample_guard.stale_latches = true;
    let values = real_values();
    let mut tick = Tick::new(&model, &config).expect("the shipped model and policy build a Tick");
    let stream = honest_stream(&values, 200);
    for (sample, at) in &stream[..40] {
        tick.on_sample(sample, *at, 0, &mut NoClock);
    }
    let stop = tick.on_silence(stream[39].1 + tick.stale_after_ns() + 1);
    assert!(
        matches!(stop, Silence::Deadline(d) if d.level == Level::EmergencyStop),
        "{stop:?}"
    );
    // Samples resume (renumbered after the gap the driver would show) and the stop stays latched.
    for (sample, at) in &stream[60..100] {
        let out = tick.on_sample(sample, *at, 0, &mut NoClock);
        assert_eq!(
            out.decision.level,
            Level::EmergencyStop,
            "the stop is latched"
        );
    }
    let latched = Arc::new(LatchedTick { tick, next: 100 });
    {
        let mut probe = latched.tick.clone();
        let released = probe.reset(probe.stop_id(), reset_host_ns(0));
        assert!(
            matches!(released, Ok(d) if d.level == Level::SlowDown),
            "the fixture must be resettable: {released:?}"
        );
    }
    let stream = Arc::new(stream);
    let slow = config.escalation.slow_down_speed_scale as f32;
    fuzz(
        Target {
            name: "reset",
            stream: 6,
            ext: "txt",
            generate: Arc::new(generate_resets),
            check: Arc::new(move |case: &ResetCase| check_resets(case, &latched, &stream, slow)),
        },
        Vec::new(),
    );
}

fn check_resets(
    case: &ResetCase,
    latched: &LatchedTick,
    stream: &[(ImuSample, u64)],
    slow_down_speed_scale: f32,
) -> Result<Outcome, String> {
    let mut tick = latched.tick.clone();
    let mut gate = ResetGate::new(RUN_ID, DEFAULT_RESET_MAX_AGE_NS);
    let mut last_handled = 0;
    let mut last_admitted_stamp: Option<u64> = None;
    let mut future_refused: Option<u64> = None;
    let mut last_ns = 0;
    let mut last_accepted_ns = 0;
    let mut any_released = false;
    for (k, request) in case.steps.iter().enumerate() {
        let now = reset_host_ns(k);
        let (mut sample, _) = stream[(latched.next + k) % stream.len()];
        sample.seq = (latched.next + k) as u64;
        sample.stamp_ns = now - 1_000_000;
        let out = tick.on_sample(&sample, now, 0, &mut NoClock);
        check_decision(&out.decision, slow_down_speed_scale)?;
        last_ns = now;
        if out.verdict.accepted {
            last_accepted_ns = now;
        }
        let Some(r) = request else { continue };
        let at = format!("step {k}: {r:?} at {now}");
        let admitted = gate.admit(r, now);
        let fresh = r.stamp_ns <= now && now - r.stamp_ns <= DEFAULT_RESET_MAX_AGE_NS;
        // Issue 34 item 5: an admitted request's stamp is a sequence (a replay of an earlier
        // one is refused whatever its id).
        // And an id once refused as stamped in the future is never admitted later.
        let known = r.version == WIRE_VERSION
            && r.request_id != 0
            && r.request_id != last_handled
            && future_refused != Some(r.request_id);
        let valid = known
            && r.kind().is_some()
            && r.run_id == RUN_ID
            && fresh
            && last_admitted_stamp.is_none_or(|last| r.stamp_ns > last);
        if known && r.kind().is_some() && r.run_id == RUN_ID && r.stamp_ns > now {
            future_refused = Some(r.request_id);
        }
        if r.version == WIRE_VERSION && r.request_id != 0 {
            last_handled = r.request_id;
        }
        if valid {
            last_admitted_stamp = Some(r.stamp_ns);
        }
        let kind = match (admitted, valid) {
            (Ok(_), false) => return Err(format!("{at}: admitted, but it must be refused")),
            (Err(e), true) => return Err(format!("{at}: refused a valid request: {e}")),
            (Err(_), false) => continue,
            (Ok(kind), true) => kind,
        };
        if kind == ResetKind::Start {
            // No restart interlock here: a start is never a reset.
            let stop_before = tick.stop_id();
            match tick.request(kind, r.stop_id, now) {
                Err(ResetRefusal::NotInterlocked) if tick.stop_id() == stop_before => continue,
                other => return Err(format!("{at}: a start without an interlock gave {other:?}")),
            }
        }
        let level_before = tick.last_decision().map(|d| d.level);
        let stop_before = tick.stop_id();
        match tick.reset(r.stop_id, now) {
            Ok(d) => {
                any_released = true;
                if r.stop_id != stop_before
                    || level_before != Some(Level::EmergencyStop)
                    || d.level != Level::SlowDown
                    || tick.last_decision() != Some(d)
                {
                    return Err(format!(
                        "{at}: released stop {} (current {stop_before}) from {level_before:?} to {d:?}",
                        r.stop_id
                    ));
                }
            }
            Err(ResetRefusal::StaleStop { .. }) if r.stop_id != stop_before => {}
            Err(e) if r.stop_id == stop_before => {
                if level_before == Some(Level::EmergencyStop)
                    && !matches!(e, ResetRefusal::CausePersists { .. })
                {
                    return Err(format!("{at}: the current stop's reset refused as {e:?}"));
                }
            }
            Err(e) => {
                return Err(format!(
                    "{at}: a reset of another stop refused as {e:?}, not StaleStop"
                ));
            }
        }
    }
    check_stale_stop(&mut tick, last_ns, last_accepted_ns)?;
    Ok(if any_released {
        Outcome::Accepted
    } else {
        Outcome::Refused
    })
}

/// A ResetRequest from 64 bytes, field by field in the wire's little-endian layout.
fn reset_from_bytes(b: &[u8]) -> ResetRequest {
    let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().expect("8 bytes"));
    let u32_at = |i: usize| u32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"));
    ResetRequest {
        request_id: u64_at(0),
        run_id: u64_at(8),
        stop_id: u64_at(16),
        stamp_ns: u64_at(24),
        source_id: u32_at(32),
        key_epoch: u32_at(36),
        version: b[40],
        kind: b[41],
        reserved: b[42..48].try_into().expect("6 bytes"),
        mac: b[48..64].try_into().expect("16 bytes"),
    }
}

/// Draws steps with operator requests: mostly valid (this run, the latched stop 1, a fresh
/// stamp), mutated with a per-case probability: random bytes, request id 0 or repeated,
/// another run, another stop, stamps from the future, too old, u64::MAX or 0, other versions.
fn generate_resets(rng: &mut SplitMix64) -> ResetCase {
    let n = 1 + rng.below(30);
    let p = *pick(rng, &[0.1, 0.5, 1.0]);
    let mut next_id = 1 + rng.below(1000) as u64;
    let mut steps = Vec::with_capacity(n);
    let mut whats = Vec::new();
    for k in 0..n {
        if !chance(rng, 0.4) {
            steps.push(None);
            continue;
        }
        let now = reset_host_ns(k);
        let mut r = ResetRequest::new(next_id, RUN_ID, 1, now - rng.below(1_000_000_000) as u64);
        next_id += 1;
        if chance(rng, p) {
            let what = match rng.below(10) {
                0 => {
                    r = reset_from_bytes(&bytes(rng, 64));
                    "random bytes"
                }
                1 => {
                    r.request_id = if chance(rng, 0.5) { 0 } else { next_id - 2 };
                    "request id 0 or repeated"
                }
                2 => {
                    r.run_id = *pick(rng, &[0, RUN_ID + 1, RUN_ID ^ (1 << 63), u64::MAX]);
                    "another run"
                }
                3 => {
                    r.stop_id = *pick(rng, &[0, 2, u64::MAX]);
                    "another stop"
                }
                4 => {
                    r.stamp_ns = now + *pick(rng, &[1, PERIOD_NS, u64::MAX - now]);
                    "stamped in the future"
                }
                5 => {
                    r.stamp_ns = now.saturating_sub(*pick(
                        rng,
                        &[
                            DEFAULT_RESET_MAX_AGE_NS,
                            DEFAULT_RESET_MAX_AGE_NS + 1,
                            u64::MAX,
                        ],
                    ));
                    "at or past the maximum age"
                }
                6 => {
                    r.version = *pick(rng, &[0, 1, 2, 4, 255]);
                    "another version"
                }
                7 => {
                    r.reserved = [0xff; 6];
                    "reserved bytes set"
                }
                8 => {
                    r.kind = *pick(rng, &[0, 2, 3, 255]);
                    "a start, or an unknown kind"
                }
                _ => {
                    r.stamp_ns = *pick(rng, &[0, u64::MAX, now]);
                    "stamp 0, u64::MAX or now"
                }
            };
            whats.push(format!("{k}: {what}"));
        }
        steps.push(Some(r));
    }
    ResetCase {
        steps,
        what: if whats.is_empty() {
            "valid requests".to_owned()
        } else {
            whats.join(", ")
        },
    }
}

/// The harness itself: a check that fails is reported with the seed, the iteration and the
/// input, and a refused-by-contract input that is accepted is a failure (so no target can
/// pass by checking nothing).
#[test]
fn the_harness_reports_a_contract_violation_with_seed_iteration_and_input() {
    assert!(judge(Expect::Refuse, Outcome::Accepted).is_err());
    assert!(judge(Expect::Refuse, Outcome::Refused).is_ok());
    assert!(judge(Expect::Either, Outcome::Accepted).is_ok());
    let case = ModelCase {
        text: "{\"format\": 1}".repeat(400),
        expect: Expect::Refuse,
        what: "a test".to_owned(),
    };
    let message = report("model", "json", 0xABC, 7, "accepted", &case);
    assert!(message.contains("seed 0xabc, iteration 7"), "{message}");
    assert!(
        message.contains("TIPGUARD_FUZZ_SEED=0xabc TIPGUARD_FUZZ_ITER=7"),
        "{message}"
    );
    assert!(message.contains("{\"format\": 1}"), "{message}");
    assert!(
        message.len() < SHOWN_INPUT_BYTES + 1000,
        "the input is truncated"
    );
    let _ = std::fs::remove_file(std::env::temp_dir().join("tipguard-fuzz-model-0xabc-7.json"));
}

/// The checks fail on what they guard: an unvalidated model with issue 12's std of 1e300 is
/// outside the documented ranges, a valid model marked "must be refused" is a failure, a
/// u64::MAX stamp that a corpus row says is accepted is a failure, and a policy key whose
/// loaded value differs from the file's is found.
#[test]
fn the_checks_fail_on_what_they_guard() {
    let blind: ModelFile =
        serde_json::from_str(&read(&corpus_dir("model").join("std_1e300.refuse.json")))
            .expect("the corpus model deserialises without validation");
    let error = check_model_in_documented_ranges(&blind).unwrap_err();
    assert!(error.contains("normalisation.std[4]"), "{error}");

    let tiny = read(&corpus_dir("model").join("tiny_2_units.accept.json"));
    let case = ModelCase {
        text: tiny,
        expect: Expect::Refuse,
        what: "a valid model marked refuse".to_owned(),
    };
    assert!(check_model(&case, &real_values()).is_err());

    let config = shipped_policy();
    let tick = Tick::new(&shipped_model(), &config).expect("the shipped Tick");
    let mut samples: Vec<Received> = honest_stream(&real_values(), 30)
        .into_iter()
        .map(|(sample, received_ns)| Received {
            sample,
            received_ns,
            accepted: None,
        })
        .collect();
    samples[29].sample.stamp_ns = u64::MAX;
    samples[29].accepted = Some(true);
    let case = ImuCase {
        samples,
        what: "a forged stamp marked accept".to_owned(),
    };
    let error =
        check_imu(&case, &tick, config.escalation.slow_down_speed_scale as f32).unwrap_err();
    assert!(error.contains("the corpus row says true"), "{error}");

    let table = |text: &str| toml::from_str::<toml::Table>(text).expect("TOML");
    let changed = first_changed_key(&table("[t]\na = 300\n"), &table("[t]\na = 3.0\n"), "");
    assert_eq!(changed.as_deref(), Some("t.a"));
    let same = first_changed_key(&table("[t]\na = 3\n"), &table("[t]\na = 3.0\n"), "");
    assert_eq!(same, None, "an integer is the same as its float");
}
