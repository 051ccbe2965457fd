//! Issue 34 item 4, the half this build can run: a rogue process of the supervisor's own Unix
//! user, without the deployment's keys, tries the measured attacks on the command slot, and
//! the rover does not move. The rogue publishes full-speed commands of a fresh run every
//! 10 ms, alternately unsigned and signed under a key directory of its own. The supervisor and
//! the controller run with the deployment's keys (`--keys`), as real processes; the controller
//! reports how far it drove. The other half (each role under its own uid) needs iceoryx2 built
//! for several users, and the IMU slot needs the IMU's black channel: both open
//! (deploy/README.md section 3, supervisor/README.md's hazard table).

use std::path::Path;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;
use std::time::Duration;

use tipguard_ipc::{Endpoint, ServiceNames};
use tipguard_tests::fixtures;
use tipguard_tests::{Proc, TempDir, supervise, tipguard};
use tipguard_wire::auth::{COMMAND_KEY_FILE, MacKey, sign, source};
use tipguard_wire::{Cause, CommandKind, Level, SafetyCommand};

const WITHIN: Duration = Duration::from_secs(60);

/// The rogue: full-speed commands of its own run every 10 ms, alternately unsigned and signed
/// under `key`, until dropped.
struct Rogue {
    stop: Arc<AtomicBool>,
    thread: Option<JoinHandle<u64>>,
}

impl Rogue {
    fn start(prefix: &str, key: MacKey) -> Rogue {
        let stop = Arc::new(AtomicBool::new(false));
        let (flag, prefix) = (stop.clone(), prefix.to_owned());
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let thread = std::thread::spawn(move || {
            // A killed supervisor leaves its node behind: the rogue clears it, as anyone may.
            tipguard_ipc::cleanup_dead_nodes();
            let endpoint = Endpoint::new("rogue", ServiceNames::with_prefix(&prefix)).unwrap();
            let commands = endpoint.publisher::<SafetyCommand>().unwrap();
            ready_tx.send(()).unwrap();
            let mut seq = 0u64;
            while !flag.load(Ordering::Relaxed) {
                let mut c = SafetyCommand::stop(seq, 0, seq, CommandKind::Sample, Cause::NONE);
                c.run_id = 0x0BAD_0BAD;
                c.level = Level::Nominal.as_u8();
                c.requested = Level::Nominal.as_u8();
                c.speed_scale = 1.0;
                c.stamp_ns = tipguard_ipc::monotonic_ns();
                c.permit_ns = 1_000_000_000;
                if seq % 2 == 1 {
                    sign(&mut c, &key, source::SUPERVISOR);
                }
                commands.publish(&c).unwrap();
                seq += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
            seq
        });
        ready_rx
            .recv_timeout(WITHIN)
            .expect("the rogue has its publisher");
        Rogue {
            stop,
            thread: Some(thread),
        }
    }

    /// Stops it; how many commands it sent.
    fn finish(mut self) -> u64 {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.take().unwrap().join().unwrap()
    }
}

impl Drop for Rogue {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

/// The deployment's keys and the rogue's own, written by `tipguard keys`.
fn keys(dir: &TempDir) -> (std::path::PathBuf, MacKey) {
    let deployment = dir.path().join("keys");
    let rogue = dir.path().join("rogue-keys");
    for d in [&deployment, &rogue] {
        let (ok, out, err) = tipguard(dir, &["keys", d.to_str().unwrap()]).finish(WITHIN);
        assert!(ok, "{out}\n{err}");
    }
    let key = MacKey::load(&rogue.join(COMMAND_KEY_FILE)).unwrap();
    (deployment, key)
}

fn controller(dir: &TempDir, prefix: &str, keys: &Path, seconds: &str) -> Proc {
    tipguard(
        dir,
        &[
            "controller",
            "--prefix",
            prefix,
            "--keys",
            keys.to_str().unwrap(),
            "--deadline-ms",
            "200",
            "--max-seconds",
            seconds,
        ],
    )
}

/// The metres the controller says it drove when it exited.
fn driven_m(stdout: &str) -> f64 {
    let line = stdout
        .lines()
        .find(|l| l.starts_with("controller: exit after "))
        .unwrap_or_else(|| panic!("no exit line: {stdout}"));
    line["controller: exit after ".len()..]
        .split(' ')
        .next()
        .unwrap()
        .parse()
        .unwrap()
}

#[test]
fn a_rogue_that_takes_the_command_slot_first_never_drives_the_rover() {
    let dir = TempDir::new("rogue-first");
    let prefix = tipguard_tests::prefix("rogue-first");
    let (keys, rogue_key) = keys(&dir);
    let rogue = Rogue::start(&prefix, rogue_key);
    let drive = controller(&dir, &prefix, &keys, "3");
    // The supervisor cannot take the slot: it refuses to start, naming it (an alarm, not a
    // silent run).
    let policy = dir.policy("policy.toml", &fixtures::warning_only_policy(2000.0));
    let supervisor = supervise(&dir, &prefix, &policy, &["--keys", keys.to_str().unwrap()]);
    let (started, sup_out, refusal) = supervisor.finish(WITHIN);
    assert!(
        !started,
        "the supervisor ran beside the rogue's publisher: {sup_out}\n{refusal}"
    );
    assert!(
        refusal.contains("/command\" already has its 1 publisher"),
        "the refusal names the command service: {refusal}"
    );
    let (ok, out, err) = drive.finish(WITHIN);
    assert!(ok, "{out}\n{err}");
    let sent = rogue.finish();
    assert!(sent > 100, "the rogue sent {sent}");
    assert_eq!(driven_m(&out), 0.0, "{out}");
    assert!(out.contains("refused by the black channel"), "{out}");
}

#[test]
fn after_the_supervisor_is_killed_a_rogue_cannot_drive_the_rover() {
    let dir = TempDir::new("rogue-crash");
    let prefix = tipguard_tests::prefix("rogue-crash");
    let (keys, rogue_key) = keys(&dir);
    let policy = dir.policy("policy.toml", &fixtures::warning_only_policy(2000.0));
    let supervisor = supervise(
        &dir,
        &prefix,
        &policy,
        &["--budget-us", "4000000", "--keys", keys.to_str().unwrap()],
    );
    let drive = controller(&dir, &prefix, &keys, "12");
    drive.expect("listening on", WITHIN);
    // The rover's IMU at rest: the supervisor lets it drive.
    let rest = fixtures::write_rest_trial(&dir, 30.0);
    let imu = tipguard(
        &dir,
        &[
            "replay",
            rest.to_str().unwrap(),
            "--prefix",
            &prefix,
            "--speed",
            "1",
        ],
    );
    let moving = drive.expect("-> speed 0.50", WITHIN);
    assert!(moving.contains("command #"), "{moving}");
    // The supervisor dies without a word; its permit runs out and the controller stops.
    supervisor.signal(libc::SIGKILL);
    let _ = supervisor.finish(WITHIN);
    drive.expect("stopped by itself", WITHIN);
    // The rogue takes the free slot and commands a fresh start at full speed.
    let rogue = Rogue::start(&prefix, rogue_key);
    let (ok, out, err) = drive.finish(WITHIN);
    assert!(ok, "{out}\n{err}");
    let sent = rogue.finish();
    drop(imu);
    assert!(sent > 100, "the rogue sent {sent}");
    let after: Vec<&str> = out
        .lines()
        .skip_while(|l| !l.contains("stopped by itself"))
        .collect();
    assert!(
        after
            .iter()
            .any(|l| l.contains("refused by the black channel")),
        "{out}"
    );
    let moved = after
        .iter()
        .find(|l| l.contains("-> speed") && !l.contains("-> speed 0.00"));
    assert!(
        moved.is_none(),
        "the rogue moved the rover: {moved:?}\n{out}"
    );
}
