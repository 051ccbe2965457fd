//! `tipguard controller` and `tipguard replay` as real processes over real shared memory. This
//! test plays the other side: the supervisor for the controller, the supervisor's IMU
//! subscriber for the replay. Deadlines are generous (this VM stalls for up to 120 ms).

use std::process::Command;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicU8, Ordering};
use std::time::{Duration, Instant};

use tipguard_ipc::{Endpoint, ServiceNames};
use tipguard_tests::{TempDir, bin, prefix, tipguard};
use tipguard_wire::{Cause, Level};
use tipguard_wire::{CommandKind, ImuSample, SafetyCommand};

fn command(seq: u64, level: Level, scale: f32, cause: Cause) -> SafetyCommand {
    let mut c = SafetyCommand::stop(seq, 0, seq, CommandKind::Sample, cause);
    c.run_id = 0x7E57; // one stand-in supervisor run
    c.level = level.as_u8();
    c.requested = level.as_u8();
    c.speed_scale = scale;
    // Stamped now on the clock the controller's gate shares, with a permit as long as its
    // deadline: a stand-in supervisor grants motion as the real one does.
    c.stamp_ns = tipguard_ipc::monotonic_ns();
    c.permit_ns = 1_000_000_000;
    c
}

#[test]
fn the_controller_obeys_commands_and_stops_when_the_supervisor_falls_silent() {
    let prefix = prefix("controller");
    let dir = TempDir::new("controller");
    // The stand-in supervisor: a thread publishing the current level every 10 ms until told
    // to die (it drops its publisher: silence, as from a killed supervisor).
    let level = Arc::new(AtomicU8::new(Level::Nominal.as_u8()));
    let alive = Arc::new(AtomicBool::new(true));
    let supervisor = {
        let (prefix, level, alive) = (prefix.clone(), level.clone(), alive.clone());
        std::thread::spawn(move || {
            let endpoint =
                Endpoint::new("test-supervisor", ServiceNames::with_prefix(&prefix)).unwrap();
            let commands = endpoint.publisher::<SafetyCommand>().unwrap();
            let mut seq = 0;
            while alive.load(Ordering::Relaxed) {
                let level = Level::from_u8(level.load(Ordering::Relaxed)).unwrap();
                let scale = [1.0, 1.0, 0.5, 0.0][level.as_u8() as usize];
                commands
                    .publish(&command(seq, level, scale, Cause::TILT))
                    .unwrap();
                seq += 1;
                std::thread::sleep(Duration::from_millis(10));
            }
        })
    };
    let controller = tipguard(
        &dir,
        &["controller", "--prefix", &prefix, "--deadline-ms", "1000"],
    );
    controller.expect("listening on", Duration::from_secs(30));
    let line = controller.expect("nominal", Duration::from_secs(30));
    assert!(line.contains("speed 0.50"), "{line}");
    level.store(Level::SlowDown.as_u8(), Ordering::Relaxed);
    let line = controller.expect("slow_down", Duration::from_secs(30));
    assert!(line.contains("speed 0.25"), "{line}");
    level.store(Level::EmergencyStop.as_u8(), Ordering::Relaxed);
    let line = controller.expect("emergency_stop", Duration::from_secs(30));
    assert!(
        line.contains("speed 0.00") && line.contains("TILT"),
        "{line}"
    );
    level.store(Level::Nominal.as_u8(), Ordering::Relaxed);
    controller.expect("nominal", Duration::from_secs(30));

    alive.store(false, Ordering::Relaxed);
    supervisor.join().unwrap();
    let silent_at = Instant::now();
    let line = controller.expect("stopped by itself", Duration::from_secs(30));
    assert!(line.contains("speed 0.00"), "{line}");
    assert!(
        silent_at.elapsed() >= Duration::from_millis(900),
        "not before the 1 s deadline"
    );
}

fn write_trial(dir: &std::path::Path, n: usize) -> std::path::PathBuf {
    let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
    for i in 0..n {
        let w = (i % 7) as f32 * 1e-3;
        csv.push_str(&format!(
            "{},{w},{},{},0.001,{w},-0.002\n",
            i as f64 * 0.01,
            -w,
            9.81 + w
        ));
    }
    let path = dir.join("trial.csv");
    std::fs::write(&path, csv).unwrap();
    path
}

#[test]
fn replay_publishes_the_trial_with_its_faults() {
    let prefix = prefix("replay");
    let dir = TempDir::new("replay");
    let trial = write_trial(dir.path(), 50);
    let endpoint = Endpoint::new("test-supervisor", ServiceNames::with_prefix(&prefix)).unwrap();
    let imu = endpoint.subscriber::<ImuSample>().unwrap();
    let args = [
        "replay",
        trial.to_str().unwrap(),
        "--prefix",
        &prefix,
        "--no-wait",
        "--speed",
        "10",
        "--drop-burst",
        "10:3",
        "--nan",
        "20",
        "--stuck",
        "gz:30:5",
        "--spike",
        "ax:40:50",
        "--duplicate",
        "5",
        "--reorder",
        "7",
        "--stop-after",
        "45",
        "--linger-s",
        "1",
    ];
    let replay = tipguard(&dir, &args);
    replay.expect("stopped after 45 samples", Duration::from_secs(60));
    let mut got = Vec::new();
    while let Some(s) = imu.receive().unwrap() {
        got.push(*s);
    }
    let seqs: Vec<u64> = got.iter().map(|s| s.seq).collect();
    let mut expected: Vec<u64> = (0..50).filter(|i| !(10..13).contains(i)).collect();
    expected.insert(6, 5); // the duplicate
    expected.swap(8, 9); // 8 before 7
    expected.truncate(45);
    assert_eq!(seqs, expected);
    let at = |seq: u64| got.iter().find(|s| s.seq == seq).unwrap();
    assert!(at(20).values.iter().all(|v| v.is_nan()));
    assert_eq!(at(33).values[5], at(30).values[5]);
    assert!((at(40).values[0] - 50.0).abs() < 0.1);
    assert_eq!(at(21).stamp_ns, 210_000_000, "the trial's own stamps");
}

#[test]
fn a_dying_replay_aborts_mid_stream() {
    let prefix = prefix("die");
    let dir = TempDir::new("die");
    let trial = write_trial(dir.path(), 30);
    let mut replay = tipguard(
        &dir,
        &[
            "replay",
            trial.to_str().unwrap(),
            "--prefix",
            &prefix,
            "--no-wait",
            "--speed",
            "0",
            "--die-after",
            "10",
        ],
    );
    replay.expect("dying after 10 samples", Duration::from_secs(60));
    let status = replay.child.wait().unwrap();
    assert!(!status.success(), "abort is not a clean exit");
    // Its node is dead: the next start (or this) removes its shared memory.
    tipguard_ipc::cleanup_dead_nodes();
}

#[test]
fn malformed_faults_are_refused_with_the_flag_named() {
    let out = Command::new(bin("tipguard"))
        .args(["replay", "x.csv", "--stuck", "qq:1:2"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--stuck") && err.contains("no axis"), "{err}");
}
