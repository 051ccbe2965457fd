//! Operator reset end to end, real processes over real shared memory: the supervisor
//! (`tipguard supervise`, the runner of `tipguard-supervisor`) latches an EmergencyStop on a
//! tilt, `tipguard reset` is refused while the rover is still tilted and accepted once it is
//! level again, and the level leaves EmergencyStop. This test is the IMU driver: it decides when
//! the rover tilts and when it is level again, so nothing depends on timing.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use tipguard_ipc::{Endpoint, ServiceNames};
use tipguard_tests::fixtures;
use tipguard_tests::{Commands, TempDir, supervise, tipguard};
use tipguard_wire::{Cause, Level};
use tipguard_wire::{CommandKind, ImuSample, SafetyCommand};

const WITHIN: Duration = Duration::from_secs(60);

/// A 100 Hz IMU at rest with sensor noise; `tilted` rolls it over to 50 degrees (beyond any
/// tip angle) at 33 deg/s, and back to level when cleared.
struct Feeder {
    tilted: Arc<AtomicBool>,
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<()>>,
}

impl Feeder {
    fn start(prefix: &str) -> Feeder {
        let tilted = Arc::new(AtomicBool::new(false));
        let stop = Arc::new(AtomicBool::new(false));
        let thread = {
            let (tilted, stop, prefix) = (tilted.clone(), stop.clone(), prefix.to_owned());
            std::thread::spawn(move || {
                let endpoint =
                    Endpoint::new("test-imu", ServiceNames::with_prefix(&prefix)).unwrap();
                let imu = endpoint.publisher::<ImuSample>().unwrap();
                let mut accel = tipguard_policies::testing::noise(0x2545_F491_4F6C_DD1D, 0.02);
                let mut gyro = tipguard_policies::testing::noise(0x9E37_79B9_7F4A_7C15, 0.002);
                let step_deg = 50.0f32 / 150.0;
                let mut roll_deg = 0.0f32;
                for seq in 0u64.. {
                    if stop.load(Ordering::Relaxed) {
                        return;
                    }
                    let target = if tilted.load(Ordering::Relaxed) {
                        50.0
                    } else {
                        0.0
                    };
                    let before = roll_deg;
                    roll_deg += (target - roll_deg).clamp(-step_deg, step_deg);
                    let rate_radps = ((roll_deg - before) / 0.01).to_radians();
                    let roll = roll_deg.to_radians();
                    let sample = ImuSample::new(
                        seq,
                        seq * 10_000_000,
                        [
                            accel(),
                            accel() + 9.81 * roll.sin(),
                            accel() + 9.81 * roll.cos(),
                        ],
                        [gyro() + rate_radps, gyro(), gyro()],
                    );
                    imu.publish(&sample).unwrap();
                    std::thread::sleep(Duration::from_millis(10));
                }
            })
        };
        Feeder {
            tilted,
            stop,
            thread: Some(thread),
        }
    }

    fn tilt(&self, on: bool) {
        self.tilted.store(on, Ordering::Relaxed);
    }
}

impl Drop for Feeder {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// Runs `tipguard reset` to its end: (success, stdout, stderr).
fn reset(dir: &TempDir, prefix: &str, extra: &[&str]) -> (bool, String, String) {
    let mut args = vec!["reset", "--prefix", prefix, "--timeout-s", "30"];
    args.extend_from_slice(extra);
    tipguard(dir, &args).finish(WITHIN)
}

fn sample(c: &SafetyCommand) -> bool {
    c.kind() == Some(CommandKind::Sample)
}

#[test]
fn an_operator_reset_is_refused_while_the_tilt_persists_and_releases_the_stop_once_it_clears() {
    let dir = TempDir::new("reset");
    let prefix = tipguard_tests::prefix("reset");
    let policy = dir.policy("policy.toml", &fixtures::warning_only_policy(2000.0));
    let recorder = Commands::new(&prefix);
    // A 4 s budget: this VM's stalls must not add overrun causes to the tilt's.
    let supervisor = supervise(&dir, &prefix, &policy, &["--budget-us", "4000000"]);
    recorder.until(WITHIN, |_| true);

    // Before any sample the start-up stop is not latched: nothing to reset.
    let (ok, out, err) = reset(&dir, &prefix, &[]);
    assert!(!ok, "{out}");
    assert!(err.contains("no IMU sample yet"), "{err}");

    let feeder = Feeder::start(&prefix);
    recorder.until(WITHIN, |c| sample(c) && c.level() < Level::SlowDown);
    feeder.tilt(true);
    let stopping = recorder.until(WITHIN, |c| sample(c) && c.level() == Level::EmergencyStop);
    let stop = stopping.last().unwrap();
    assert!(
        Cause::from_bits(stop.cause).unwrap().contains(Cause::TILT),
        "{stop:?}"
    );

    // Still tilted: refused, naming the cause.
    let (ok, out, err) = reset(&dir, &prefix, &[]);
    assert!(!ok, "{out}");
    assert!(out.contains("stop #1, cause TILT"), "{out}");
    assert!(
        err.contains("reset of stop #1 refused: the emergency stop's cause persists (TILT)"),
        "{err}"
    );
    // A request for another stop than the current one is refused whatever the cause.
    let (ok, _, err) = reset(&dir, &prefix, &["--stop-id", "7"]);
    assert!(!ok);
    assert!(err.contains("another stop than the current one"), "{err}");

    // Level again: the tilt guard stops asking for a stop, the stop stays latched.
    feeder.tilt(false);
    let latched = recorder.until(WITHIN, |c| {
        sample(c) && c.requested < Level::EmergencyStop.as_u8()
    });
    assert!(
        latched.iter().all(|c| c.level() == Level::EmergencyStop),
        "latched until the reset"
    );

    let (ok, out, err) = reset(&dir, &prefix, &[]);
    assert!(ok, "{out}\n{err}");
    assert!(
        out.contains("reset of stop #1 accepted") && out.contains("level now slow_down"),
        "{out}"
    );
    let released = recorder.until(WITHIN, |c| c.kind() == Some(CommandKind::Reset));
    let release = released.last().unwrap();
    assert_eq!(release.level(), Level::SlowDown);
    assert_eq!(release.speed_scale, 0.5);
    // The level has left EmergencyStop and stays below it.
    let mut n = 0;
    let after = recorder.until(WITHIN, |c| {
        n += usize::from(sample(c));
        n >= 100
    });
    assert!(
        after.iter().all(|c| c.level() < Level::EmergencyStop),
        "{:?}",
        after.iter().find(|c| c.level() == Level::EmergencyStop)
    );

    // Nothing left to release.
    let (ok, _, err) = reset(&dir, &prefix, &[]);
    assert!(!ok);
    assert!(err.contains("there is no latched emergency stop"), "{err}");

    drop(feeder);
    supervisor.signal(libc::SIGTERM);
    let (ok, out, err) = supervisor.finish(WITHIN);
    assert!(ok, "clean exit on SIGTERM: {out}\n{err}");
}

#[test]
fn a_reset_without_a_supervisor_times_out_and_fails() {
    let dir = TempDir::new("reset-none");
    let prefix = tipguard_tests::prefix("reset-none");
    let (ok, _, err) =
        tipguard(&dir, &["reset", "--prefix", &prefix, "--timeout-s", "1"]).finish(WITHIN);
    assert!(!ok);
    assert!(err.contains("no supervisor status"), "{err}");
}

/// Issue 34's black channel end to end: a supervisor with `--keys` signs every command and
/// status and refuses a request whose MAC fails. A keyless `tipguard reset` (any process of
/// the user), and one with a key directory of its own, are refused `unauthenticated` and leave
/// the stop latched; the operator's, with the deployment's keys, releases it. Every command
/// the test hears verifies under the command key.
#[test]
fn with_keys_a_forged_reset_is_refused_and_the_operators_is_accepted() {
    use tipguard_wire::auth::{COMMAND_KEY_FILE, MacKey, source, verify};
    let dir = TempDir::new("reset-keys");
    let prefix = tipguard_tests::prefix("reset-keys");
    let keys = dir.path().join("keys");
    let rogue_keys = dir.path().join("rogue-keys");
    for d in [&keys, &rogue_keys] {
        let (ok, out, err) = tipguard(&dir, &["keys", d.to_str().unwrap()]).finish(WITHIN);
        assert!(ok, "{out}\n{err}");
    }
    let command_key = MacKey::load(&keys.join(COMMAND_KEY_FILE)).unwrap();
    let policy = dir.policy("policy.toml", &fixtures::warning_only_policy(2000.0));
    let recorder = Commands::new(&prefix);
    let keys_arg = keys.to_str().unwrap();
    let record = dir.path().join("black-box");
    let supervisor = supervise(
        &dir,
        &prefix,
        &policy,
        &[
            "--budget-us",
            "4000000",
            "--keys",
            keys_arg,
            "--record",
            record.to_str().unwrap(),
        ],
    );
    recorder.until(WITHIN, |_| true);
    let feeder = Feeder::start(&prefix);
    feeder.tilt(true);
    recorder.until(WITHIN, |c| sample(c) && c.level() == Level::EmergencyStop);
    feeder.tilt(false);
    let latched = recorder.until(WITHIN, |c| {
        sample(c) && c.requested < Level::EmergencyStop.as_u8()
    });
    assert!(latched.iter().all(|c| c.level() == Level::EmergencyStop));
    assert!(
        latched
            .iter()
            .all(|c| verify(c, &command_key, source::SUPERVISOR).is_ok()),
        "every command is signed under the command key"
    );

    // Unsigned: refused. With another key directory: its status check ignores every status
    // (their MAC fails), so it never even sends.
    let (ok, out, err) = reset(&dir, &prefix, &[]);
    assert!(!ok, "{out}");
    assert!(
        err.contains("refused: the request's MAC failed"),
        "unsigned: {err}"
    );
    let (ok, out, err) = reset(&dir, &prefix, &["--keys", rogue_keys.to_str().unwrap()]);
    assert!(!ok, "{out}");
    assert!(err.contains("no authenticated supervisor status"), "{err}");
    let still = recorder.until(WITHIN, sample);
    assert_eq!(still.last().unwrap().level(), Level::EmergencyStop);

    // A request made by hand, naming the current run and stop, signed under another key:
    // the supervisor's own check refuses it (`unauthenticated`), and the stop stays.
    {
        use tipguard_wire::auth::{RESET_KEY_FILE, sign};
        use tipguard_wire::{ResetKind, ResetRequest, ResetResult, SupervisorStatus};
        let endpoint = Endpoint::new("test-rogue", ServiceNames::with_prefix(&prefix)).unwrap();
        let statuses = endpoint.subscriber::<SupervisorStatus>().unwrap();
        let requests = endpoint.publisher::<ResetRequest>().unwrap();
        let rogue_key = MacKey::load(&rogue_keys.join(RESET_KEY_FILE)).unwrap();
        let deadline = std::time::Instant::now() + WITHIN;
        let status = loop {
            if let Some(s) = statuses.receive().unwrap() {
                break *s;
            }
            assert!(std::time::Instant::now() < deadline, "no status");
            std::thread::sleep(Duration::from_millis(5));
        };
        let mut forged = ResetRequest::of_kind(
            ResetKind::Reset,
            0x0bad_f00d,
            status.run_id,
            status.stop_id,
            tipguard_ipc::monotonic_ns(),
        );
        sign(&mut forged, &rogue_key, source::OPERATOR);
        requests.publish(&forged).unwrap();
        let answer = loop {
            if let Some(s) = statuses.receive().unwrap()
                && s.reset_request_id == forged.request_id
            {
                break *s;
            }
            assert!(std::time::Instant::now() < deadline, "no answer");
            std::thread::sleep(Duration::from_millis(1));
        };
        assert_eq!(
            answer.reset_result(),
            Some(ResetResult::Unauthenticated),
            "{answer:?}"
        );
        assert_eq!(answer.level, Level::EmergencyStop.as_u8());
    }

    let (ok, out, err) = reset(&dir, &prefix, &["--keys", keys_arg]);
    assert!(ok, "{out}\n{err}");
    assert!(out.contains("reset of stop #1 accepted"), "{out}");
    let released = recorder.until(WITHIN, |c| c.kind() == Some(CommandKind::Reset));
    assert_eq!(released.last().unwrap().level(), Level::SlowDown);

    drop(feeder);
    supervisor.signal(libc::SIGTERM);
    let (ok, out, err) = supervisor.finish(WITHIN);
    assert!(ok, "clean exit on SIGTERM: {out}\n{err}");

    // The black box of a keyed run, forged request included, replays bit for bit offline
    // (without the keys: the black channel is the transport's, and a forged request is
    // recorded as such).
    let files: Vec<String> = std::fs::read_dir(&record)
        .unwrap()
        .map(|e| e.unwrap().path().to_str().unwrap().to_owned())
        .collect();
    let mut args = vec!["blackbox", "--check"];
    args.extend(files.iter().map(String::as_str));
    let (ok, out, err) = tipguard(&dir, &args).finish(WITHIN);
    assert!(ok && out.contains("reproduced bit for bit"), "{out}\n{err}");
}
