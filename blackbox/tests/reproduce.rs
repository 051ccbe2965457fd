//! The offline check on a recording made the way the supervisor makes one: the core's loop
//! (`Engine`) with a black-box outbox, fed on a host clock the test scripts, through everything
//! that moves a decision besides the samples: a wait for the first sample, a NaN, a lost
//! sample, a tilt stop, an overrun, a silence past the deadline, a stall's stale backlog, an
//! operator reset and the shutdown. The recording read back reproduces bit for bit; any
//! change to it, a lost record or another policy is found and named.

use std::cell::Cell;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;

use tipguard_blackbox::{
    Messages, RawMessage, Record, Recorder, RecorderConfig, ReproduceError, reproduce,
};
use tipguard_core::{Engine, Host, LogEvent, Outbox, ResetGate, Tick};
use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_wire::{ImuSample, ResetRequest, SafetyCommand, SupervisorStatus};

const MS: u64 = 1_000_000;
const RUN: u64 = 0x5eed;
const T0: u64 = 5_000 * MS;
const BUDGET_NS: u64 = 200_000;
const RESET_MAX_AGE_NS: u64 = 2_000 * MS;

use super::{TempDir, test_clock};

fn model() -> ModelFile {
    tipguard_lstm_kernel::testing::golden_model()
}

/// The supervisor's outbox, recording as its logger thread does (here in line); it keeps the
/// standing stop's id, which an operator reads from the status to reset it.
struct BlackBox(Recorder, u64);

impl Outbox for BlackBox {
    fn send_command(&mut self, command: &SafetyCommand) {
        self.0.write(&Record::Command(*command)).unwrap();
    }
    fn send_status(&mut self, status: &SupervisorStatus) {
        self.1 = status.stop_id;
        self.0.write(&Record::Status(*status)).unwrap();
    }
    fn log(&mut self, _event: LogEvent) {}
    /// No durable latch store in a test run starts afresh.
    fn persist_latch(&mut self, _latch: &tipguard_core::LatchRecord) -> bool {
        true
    }
    fn latch_store_failed(&self) -> bool {
        false
    }
}

/// A host clock the test sets before each call; every read moves it 1 us on, and by `jump`
/// once when one is armed (an overrun).
struct Clock {
    now: Rc<Cell<u64>>,
    jump: Rc<Cell<u64>>,
}

impl Host for Clock {
    fn now_ns(&mut self) -> u64 {
        let now = self.now.get() + 1_000 + self.jump.replace(0);
        self.now.set(now);
        now
    }
}

/// A level rover at rest with a small wobble, rolled by `roll_deg`.
fn sample(seq: u64, stamp_ns: u64, roll_deg: f32) -> ImuSample {
    let w = ((seq * 7919) % 13) as f32 * 1e-3;
    let (s, c) = roll_deg.to_radians().sin_cos();
    ImuSample::new(
        seq,
        stamp_ns,
        [w, 9.81 * s + w, 9.81 * c - w],
        [w, -w, 0.5 * w],
    )
}

/// Records one run in `dir` and returns its file.
fn record_run(dir: &Path) -> PathBuf {
    let recorder = Recorder::create(
        RecorderConfig::new(dir.to_path_buf()),
        RUN,
        BTreeMap::new(),
        test_clock,
    )
    .unwrap();
    let now = Rc::new(Cell::new(T0 - 200 * MS));
    let jump = Rc::new(Cell::new(0));
    let status = SupervisorStatus {
        budget_ns: BUDGET_NS as u32,
        policy_hash: tick().policy_hash(),
        mse_threshold: tick().thresholds().0,
        mae_threshold: tick().thresholds().1,
        ..SupervisorStatus::default()
    };
    let mut e = Engine::new(
        tick(),
        BlackBox(recorder, 0),
        Clock {
            now: Rc::clone(&now),
            jump: Rc::clone(&jump),
        },
        ResetGate::new(RUN, RESET_MAX_AGE_NS),
        BUDGET_NS,
        status,
    );
    // Nothing yet: awaiting input.
    e.on_silence(T0 - 100 * MS);
    let mut seq = 0;
    let mut feed = |e: &mut Engine<BlackBox, Clock>, i: u64, received_ns: u64, roll: f32| {
        let mut s = sample(seq, T0 + i * 10 * MS, roll);
        if i == 50 {
            s.values[2] = f32::NAN;
        }
        seq += if i == 100 { 2 } else { 1 }; // one sample lost after 100
        now.set(received_ns);
        if i == 120 {
            jump.set(BUDGET_NS * 3);
        }
        e.outbox()
            .0
            .write(&Record::Imu {
                sample: s,
                received_ns,
                foreign: false,
            })
            .unwrap();
        e.on_sample(&s, received_ns, received_ns);
    };
    for i in 0..260 {
        let roll = if (150..200).contains(&i) {
            (i - 150) as f32
        } else {
            0.0
        };
        feed(&mut e, i, T0 + i * 10 * MS + 300_000, roll);
    }
    // Silence: heartbeats, then past the deadline.
    let last = T0 + 259 * 10 * MS;
    for k in 1..=8 {
        now.set(last + k * 50 * MS);
        e.on_silence(last + k * 50 * MS);
    }
    // The stall's backlog arrives at once: the oldest are stale, the newest judged.
    let back = last + 420 * MS;
    for i in 260..302 {
        feed(&mut e, i, back + (i - 260) * 1_000, 0.0);
    }
    for i in 302..420 {
        feed(&mut e, i, T0 + i * 10 * MS + 300_000, 0.0);
    }
    // The operator's reset of the standing stop, then more driving.
    let at = T0 + 4_200 * MS;
    let request = ResetRequest::new(1, RUN, e.outbox().1, at - MS);
    now.set(at);
    e.outbox()
        .0
        .write(&Record::Reset {
            request,
            received_ns: at,
            forged: false,
        })
        .unwrap();
    e.on_reset(&request, at);
    for i in 421..500 {
        feed(&mut e, i, T0 + i * 10 * MS + 300_000, 0.0);
    }
    now.set(T0 + 5_100 * MS);
    let (_, outbox) = e.finish();
    outbox.0.finish().unwrap().remove(0)
}

/// The default policy without the learned detector's levels (its residuals are still
/// computed and recorded): this synthetic rover at rest is no driving the model has seen, and
/// the stop to reset is the tilt guard's.
fn policy() -> PolicyConfig {
    let mut config = PolicyConfig::default();
    for level in [
        &mut config.detector.warning,
        &mut config.detector.slow_down,
        &mut config.detector.emergency_stop,
    ] {
        level.enabled = false;
    }
    config
}

fn tick() -> Tick {
    Tick::new(&model(), &policy()).unwrap()
}

fn messages(file: &Path) -> Vec<RawMessage> {
    let mut m = Messages::open(file).unwrap();
    let all: Vec<RawMessage> = m.by_ref().collect();
    assert!(m.stopped().is_none(), "{:?}", m.stopped());
    all
}

#[test]
fn a_recorded_run_reproduces_bit_for_bit_stale_drops_overruns_silence_and_reset_included() {
    let dir = TempDir::new("rp-whole");
    let file = record_run(&dir.0);
    let done = reproduce(messages(&file), tick(), RESET_MAX_AGE_NS).unwrap();
    println!("{done}");
    assert_eq!(done.samples, 499);
    assert!(
        done.dropped_stale > 0,
        "the stall's oldest samples: {done:?}"
    );
    assert!(
        done.silences >= 9,
        "awaiting input, heartbeats, deadline: {done:?}"
    );
    assert_eq!(done.overruns, 1, "{done:?}");
    assert_eq!(done.resets, 1);
    assert_eq!(done.resets_accepted, 1, "{done:?}");
    assert!(done.stops > 0, "the tilt stop: {done:?}");
    assert!(done.shut_down);
    assert_eq!(
        done.commands,
        done.samples - done.dropped_stale + done.silences + 2,
        "one per judged sample and silence, the reset's release and the shutdown: {done:?}"
    );
}

#[test]
fn a_killed_runs_recording_reproduces_up_to_where_it_ends() {
    let dir = TempDir::new("rp-cut");
    let file = record_run(&dir.0);
    let all = messages(&file);
    // Cut inside a sample's step (its command kept, its status lost).
    let cut = all
        .iter()
        .rposition(|m| m.topic == "/tipguard/command")
        .unwrap()
        - 5;
    let done = reproduce(all[..cut].to_vec(), tick(), RESET_MAX_AGE_NS).unwrap();
    assert!(!done.shut_down);
    assert!(done.samples > 400, "{done:?}");
}

#[test]
fn a_changed_value_is_found_and_named() {
    let dir = TempDir::new("rp-changed");
    let file = record_run(&dir.0);
    let mut all = messages(&file);
    let at = all
        .iter()
        .enumerate()
        .filter(|(_, m)| m.topic == "/tipguard/status")
        .nth(170)
        .unwrap()
        .0;
    let mut status: serde_json::Value = serde_json::from_slice(&all[at].data).unwrap();
    let margin = status["tilt_margin_rad"].as_f64().unwrap();
    status["tilt_margin_rad"] = (margin + 1e-3).into();
    all[at].data = serde_json::to_vec(&status).unwrap();
    let error = reproduce(all, tick(), RESET_MAX_AGE_NS).unwrap_err();
    assert!(
        matches!(&error, ReproduceError::Differs { field, .. } if field == "tilt_margin_rad"),
        "{error}"
    );
    assert!(error.to_string().contains("tilt_margin_rad"), "{error}");
}

#[test]
fn a_lost_record_or_a_recorder_drop_is_no_reproduction() {
    let dir = TempDir::new("rp-lost");
    let file = record_run(&dir.0);
    let all = messages(&file);
    let imu = all
        .iter()
        .enumerate()
        .filter(|(_, m)| m.topic == "/tipguard/imu")
        .nth(80)
        .unwrap()
        .0;
    let mut lost = all.clone();
    lost.remove(imu);
    let error = reproduce(lost, tick(), RESET_MAX_AGE_NS).unwrap_err();
    assert!(
        matches!(error, ReproduceError::Unexpected { .. }),
        "{error}"
    );

    let mut noted = all;
    noted.insert(
        300,
        RawMessage {
            topic: "/tipguard/blackbox".to_owned(),
            schema: "tipguard.BlackBox".to_owned(),
            encoding: "json".to_owned(),
            log_time: T0,
            data: br#"{"records_dropped":2}"#.to_vec(),
        },
    );
    let error = reproduce(noted, tick(), RESET_MAX_AGE_NS).unwrap_err();
    assert_eq!(error, ReproduceError::Dropped { count: 2 });
}

#[test]
fn another_policy_or_reset_age_is_refused_or_differs() {
    let dir = TempDir::new("rp-policy");
    let file = record_run(&dir.0);
    let mut other = policy();
    other.tilt.warning_margin_deg += 1.0;
    let error = reproduce(
        messages(&file),
        Tick::new(&model(), &other).unwrap(),
        RESET_MAX_AGE_NS,
    )
    .unwrap_err();
    assert!(
        matches!(
            error,
            ReproduceError::NotTheRunsConfig {
                what: "policy hash",
                ..
            }
        ),
        "{error}"
    );
    // The reset gate's age is not in the status: a wrong one refuses the recorded reset.
    let error = reproduce(messages(&file), tick(), 1).unwrap_err();
    assert!(matches!(error, ReproduceError::Differs { .. }), "{error}");
}
