//! Python peers through iceoryx2's Python bindings: the ctypes layout in `../wire/python/tipguard.py`
//! equals the Rust one, a Python IMU publisher reaches a Rust subscriber, and the Python
//! controller obeys Rust commands, stops on silence, and refuses as the drive gate
//! (`tipguard_gate::Gate`) does: for good, even with a valid command in the same batch, and on
//! run id 0; it refuses to start on a command service another process created with other
//! settings, as the Rust side does.
//!
//! They need `python3` with `pip install iceoryx2==0.10.0` (CI installs it). Without it they
//! are compiled `#[ignore]` (`ipc/build.rs` looks), so a newcomer's `cargo test --workspace`
//! needs no Python and reports them as ignored, with the reason; with
//! `TIPGUARD_REQUIRE_PYTHON=1` (set by `.ci/run`) they always run, and a missing module is a
//! failure.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::mem::{align_of, offset_of, size_of};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use tipguard_ipc::*;
use tipguard_wire::{
    Cause, CommandKind, ImuSample, Level, ResetRequest, SafetyCommand, SupervisorStatus,
};

mod common;

const NEEDS: &str = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)";

/// Fails the test with the reason when `python3` does not import iceoryx2 (the module went
/// away after the build script looked, or `TIPGUARD_REQUIRE_PYTHON=1` demands it).
fn require_python(test: &str) {
    let ok = Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .output()
        .is_ok_and(|o| o.status.success());
    assert!(ok, "{test}: {NEEDS}");
}

fn python_dir() -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../wire/python")
}

struct Proc {
    child: Child,
    lines: mpsc::Receiver<String>,
}

impl Proc {
    fn python(args: &[&str]) -> Proc {
        let mut child = Command::new("python3")
            .args(args)
            .current_dir(python_dir())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("python3");
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Proc { child, lines }
    }

    fn expect(&self, text: &str, within: Duration) -> String {
        let start = Instant::now();
        let mut seen = Vec::new();
        while let Some(left) = within.checked_sub(start.elapsed()) {
            match self.lines.recv_timeout(left) {
                Ok(line) if line.contains(text) => return line,
                Ok(line) => seen.push(line),
                Err(_) => break,
            }
        }
        panic!("no line with {text:?} within {within:?}; saw {seen:#?}");
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        // A killed peer cannot clean up after itself.
        cleanup_dead_nodes();
    }
}

/// Issue 30 finding 4, the Python mirror of `tipguard controller`'s rules: a deadline above
/// 2000 ms (or NaN, which would never stop on silence) and a wake period above the deadline
/// are usage errors (exit 2, naming the flag), before any service is opened.
#[test]
#[cfg_attr(
    tipguard_no_python,
    ignore = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)"
)]
fn the_python_controller_refuses_timing_that_defeats_its_deadline() {
    require_python("the_python_controller_refuses_timing_that_defeats_its_deadline");
    let prefix = format!("tipguard-py-{}-timing", std::process::id());
    for (flags, named) in [
        (
            ["--deadline-ms", "200", "--period-ms", "300"],
            "--period-ms",
        ),
        (
            ["--deadline-ms", "3600000", "--period-ms", "10"],
            "--deadline-ms",
        ),
        (
            ["--deadline-ms", "nan", "--period-ms", "10"],
            "--deadline-ms",
        ),
        (
            ["--deadline-ms", "200", "--period-ms", "nan"],
            "--period-ms",
        ),
    ] {
        let out = Command::new("python3")
            .args(["controller.py", "--prefix", &prefix, "--max-seconds", "0"])
            .args(flags)
            .current_dir(python_dir())
            .output()
            .expect(NEEDS);
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{flags:?}: {stderr}");
        assert!(stderr.contains(named), "{flags:?} names {named}: {stderr}");
        assert!(
            !String::from_utf8_lossy(&out.stdout).contains("listening on"),
            "{flags:?}: it started"
        );
    }
}

#[test]
#[cfg_attr(
    tipguard_no_python,
    ignore = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)"
)]
fn the_python_layout_equals_the_rust_layout() {
    require_python("the_python_layout_equals_the_rust_layout");
    let out = Command::new("python3")
        .arg("tipguard.py")
        .current_dir(python_dir())
        .output()
        .expect(NEEDS);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    let map: HashMap<&str, Vec<usize>> = text
        .lines()
        .map(|l| {
            let mut words = l.split_whitespace();
            let key = words.next().unwrap();
            (key, words.map(|w| w.parse().unwrap()).collect())
        })
        .collect();
    macro_rules! check {
        ($ty:ty, $name:literal, [$($field:ident),*]) => {{
            assert_eq!(map[$name], vec![size_of::<$ty>(), align_of::<$ty>()], $name);
            $(assert_eq!(
                map[concat!($name, ".", stringify!($field))],
                vec![offset_of!($ty, $field)],
                concat!($name, ".", stringify!($field))
            );)*
        }};
    }
    check!(ImuSample, "TipguardImuSample", [seq, stamp_ns, values]);
    check!(
        SafetyCommand,
        "TipguardSafetyCommandV3",
        [
            seq,
            stamp_ns,
            run_id,
            sample_seq,
            cause_seq,
            received_ns,
            cause,
            active,
            speed_scale,
            permit_ns,
            source_id,
            key_epoch,
            level,
            requested,
            kind,
            version,
            stop_profile,
            reserved,
            mac
        ]
    );
    check!(
        SupervisorStatus,
        "TipguardSupervisorStatusV3",
        [
            seq,
            stamp_ns,
            sample_seq,
            ticks,
            samples_rejected,
            overruns_total,
            heap_allocs,
            pool_allocs,
            residual_seq,
            mse,
            mae,
            mse_threshold,
            mae_threshold,
            roll_rad,
            pitch_rad,
            tilt_margin_rad,
            tick_ns,
            tick_max_ns,
            budget_ns,
            stage_ns,
            stage_max_ns,
            consecutive_overruns,
            active,
            faults,
            samples_until_judged,
            level,
            wake_mode,
            reset_result,
            version,
            interlock,
            latch_store,
            reserved,
            run_id,
            stop_id,
            reset_request_id,
            reset_cause,
            resets_accepted,
            policy_hash,
            received_ns,
            samples_dropped,
            model_hash,
            profile_hash,
            source_id,
            key_epoch,
            mac
        ]
    );
    check!(
        ResetRequest,
        "TipguardResetRequestV3",
        [
            request_id, run_id, stop_id, stamp_ns, source_id, key_epoch, version, kind, reserved,
            mac
        ]
    );
    // The service settings too: a Python peer that opened a service with other limits would
    // be refused by the Rust side (OpenServiceError::Settings), or refuse it.
    for (topic, s) in [
        ("imu", IMU_SETTINGS),
        ("command", COMMAND_SETTINGS),
        ("status", STATUS_SETTINGS),
        ("reset", RESET_SETTINGS),
    ] {
        let want = vec![
            s.max_publishers,
            s.max_subscribers,
            s.buffer_size,
            s.history_size,
        ];
        assert_eq!(map[format!("settings.{topic}").as_str()], want, "{topic}");
    }
    assert_eq!(map.len(), 4 + 3 + 19 + 45 + 10 + 4);
}

#[test]
#[cfg_attr(
    tipguard_no_python,
    ignore = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)"
)]
fn a_python_imu_publisher_reaches_a_rust_subscriber() {
    require_python("a_python_imu_publisher_reaches_a_rust_subscriber");
    let prefix = format!("tipguard-py-{}-imu", std::process::id());
    let endpoint = Endpoint::new("rust-subscriber", ServiceNames::with_prefix(&prefix)).unwrap();
    let imu = endpoint.subscriber::<ImuSample>().unwrap();
    let script = format!(
        "import iceoryx2 as iox2, tipguard\n\
         iox2.set_log_level(iox2.LogLevel.Error)\n\
         node = iox2.NodeBuilder.new().create(iox2.ServiceType.Ipc)\n\
         pubsub, event = tipguard.open_service(node, '{prefix}', 'imu')\n\
         publisher = pubsub.publisher_builder().create()\n\
         notifier = event.notifier_builder().create()\n\
         for i in range(3):\n\
         \x20   s = tipguard.ImuSample(seq=i, stamp_ns=10_000_000 * i)\n\
         \x20   s.values[:] = [0.5, -0.25, 9.81, 0.01, -0.02, 0.03 * i]\n\
         \x20   publisher.send_copy(s)\n\
         \x20   notifier.notify()\n\
         print('sent', flush=True)\n\
         import time; time.sleep(60)\n"
    );
    // The publisher stays alive until the samples were read: a publisher that leaves takes
    // its undelivered samples with it.
    let publisher = Proc::python(&["-c", &script]);
    publisher.expect("sent", Duration::from_secs(30));
    let mut got = Vec::new();
    while let Some(s) = imu.receive().unwrap() {
        got.push(*s);
    }
    assert_eq!(got.len(), 3);
    for (i, s) in got.iter().enumerate() {
        assert_eq!(s.seq, i as u64);
        assert_eq!(s.stamp_ns, 10_000_000 * i as u64);
        assert_eq!(s.values[..5], [0.5, -0.25, 9.81, 0.01, -0.02]);
        assert_eq!(s.values[5], 0.03 * i as f32);
    }
}

#[test]
#[cfg_attr(
    tipguard_no_python,
    ignore = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)"
)]
fn the_python_controller_obeys_and_stops_on_silence() {
    let (_endpoint, commands, controller) = python_controller(
        "the_python_controller_obeys_and_stops_on_silence",
        "controller",
        "1000",
    );
    let command = |seq: u64, level: Level, scale: f32| {
        let mut c = SafetyCommand::stop(seq, 0, seq, CommandKind::Sample, Cause::TILT);
        c.run_id = 0x7E57;
        c.level = level.as_u8();
        c.speed_scale = scale;
        granting_a_second(c)
    };
    let mut seq = 0;
    // Heartbeats until the controller reports each level (it may join after the first ones).
    for (level, scale, text, speed) in [
        (Level::Nominal, 1.0, "nominal", "speed 0.50"),
        // A SlowDown that says full speed is capped at the level's ceiling (red team, case 4).
        (Level::SlowDown, 1.0, "slow_down", "speed 0.25"),
        (Level::EmergencyStop, 0.0, "emergency_stop", "speed 0.00"),
        (Level::Nominal, 1.0, "nominal", "speed 0.50"),
    ] {
        let start = Instant::now();
        let line = loop {
            commands.publish(&command(seq, level, scale)).unwrap();
            seq += 1;
            if let Ok(line) = controller.lines.recv_timeout(Duration::from_millis(10))
                && line.contains(text)
            {
                break line;
            }
            assert!(start.elapsed() < Duration::from_secs(30), "no {text}");
        };
        assert!(line.contains(speed), "{line}");
    }
    drop(commands);
    let silent = Instant::now();
    controller.expect("stopped by itself", Duration::from_secs(30));
    assert!(silent.elapsed() >= Duration::from_millis(900));
}

/// Issue 34's black channel in the Python controller: with `--keys DIR` a command signed
/// under another key, or unsigned, is never heard (it never drives on the rogue's fresh
/// start and go), and the supervisor's signed commands drive.
#[test]
#[cfg_attr(
    tipguard_no_python,
    ignore = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)"
)]
fn the_python_controller_with_keys_never_hears_a_forged_command() {
    use std::os::unix::fs::PermissionsExt;
    use tipguard_wire::auth::{COMMAND_KEY_FILE, KEY_LEN, MacKey, sign, source, this_boot_id};
    let test = "the_python_controller_with_keys_never_hears_a_forged_command";
    let dir = std::env::temp_dir().join(format!("tipguard-py-keys-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let key_bytes = [0x3c; KEY_LEN];
    let path = dir.join(COMMAND_KEY_FILE);
    std::fs::write(&path, MacKey::to_text(&key_bytes, 1)).unwrap();
    std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
    // The controller verifies under this boot's key; the role key itself is a forgery too.
    let boot = this_boot_id().unwrap();
    let key = MacKey::new(&key_bytes, 1).unwrap().for_boot(&boot);
    let role_key = MacKey::new(&key_bytes, 1).unwrap();
    let rogue = MacKey::new(&[0x3d; KEY_LEN], 1).unwrap().for_boot(&boot);

    let (_endpoint, commands, controller) =
        python_controller_with(test, "keys", "300", &["--keys", dir.to_str().unwrap()]);
    let run = 0x7E57;
    let start = Instant::now();
    let mut seq = 0;
    let mut unheard = 0;
    // The rogue's fresh start and go, signed under its own key, and unsigned: never heard.
    while start.elapsed() < Duration::from_millis(500) || unheard == 0 {
        let mut forged = nominal(seq, run);
        match seq % 3 {
            0 => sign(&mut forged, &rogue, source::SUPERVISOR),
            // Signed under the role key, not this boot's: as a command of another boot.
            1 => sign(&mut forged, &role_key, source::SUPERVISOR),
            _ => {}
        }
        commands.publish(&forged).unwrap();
        seq += 1;
        if let Ok(line) = controller.lines.recv_timeout(Duration::from_millis(10)) {
            assert!(!line.contains("speed 0.50"), "drove on a forgery: {line}");
            unheard += usize::from(line.contains("refused by the black channel"));
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "no refusal printed"
        );
    }
    // The supervisor's own commands drive.
    let start = Instant::now();
    loop {
        let mut genuine = nominal(seq, run);
        sign(&mut genuine, &key, source::SUPERVISOR);
        commands.publish(&genuine).unwrap();
        seq += 1;
        if let Ok(line) = controller.lines.recv_timeout(Duration::from_millis(10))
            && line.contains("speed 0.50")
        {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "never drove");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A Python controller without `--keys` in a deployment that signs cannot tell the supervisor
/// from a forger: a signed command stops it for good (red team of issue 34).
#[test]
#[cfg_attr(
    tipguard_no_python,
    ignore = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)"
)]
fn the_python_controller_without_keys_refuses_a_signed_command() {
    use tipguard_wire::auth::{KEY_LEN, MacKey, sign, source};
    let (_endpoint, commands, controller) = python_controller(
        "the_python_controller_without_keys_refuses_a_signed_command",
        "nokeys",
        "300",
    );
    let key = MacKey::new(&[0x44; KEY_LEN], 1).unwrap();
    let start = Instant::now();
    let mut seq = 0;
    let line = loop {
        let mut c = nominal(seq, 0x7E57);
        sign(&mut c, &key, source::SUPERVISOR);
        commands.publish(&c).unwrap();
        seq += 1;
        if let Ok(line) = controller.lines.recv_timeout(Duration::from_millis(10)) {
            assert!(
                !line.contains("speed 0.50"),
                "drove on a signed command: {line}"
            );
            if line.contains("REFUSED") {
                break line;
            }
        }
        assert!(start.elapsed() < Duration::from_secs(30), "never refused");
    };
    assert!(line.contains("no --keys"), "{line}");
    assert_never_drives(&controller, &commands, seq, 0x7E57, 500);
}

/// For a test of the Python controller (it fails saying so without Python): a Rust command
/// publisher on a prefix of its own, `tipguard-py-PID-NAME`, and the controller listening on
/// it with `deadline_ms`. Bind the endpoint first, so it outlives the other two.
fn python_controller(
    test: &str,
    name: &str,
    deadline_ms: &str,
) -> (Endpoint, Publisher<SafetyCommand>, Proc) {
    python_controller_with(test, name, deadline_ms, &[])
}

/// [`python_controller`] with `extra` flags.
fn python_controller_with(
    test: &str,
    name: &str,
    deadline_ms: &str,
    extra: &[&str],
) -> (Endpoint, Publisher<SafetyCommand>, Proc) {
    require_python(test);
    let prefix = format!("tipguard-py-{}-{name}", std::process::id());
    let endpoint = Endpoint::new("rust-supervisor", ServiceNames::with_prefix(&prefix)).unwrap();
    let commands = endpoint.publisher::<SafetyCommand>().unwrap();
    let mut args = vec![
        "controller.py",
        "--prefix",
        &prefix,
        "--deadline-ms",
        deadline_ms,
        "--max-seconds",
        "60",
    ];
    args.extend_from_slice(extra);
    let controller = Proc::python(&args);
    controller.expect("listening on", Duration::from_secs(30));
    (endpoint, commands, controller)
}

/// A Nominal command at full speed, number `seq` of supervisor run `run_id`.
fn nominal(seq: u64, run_id: u64) -> SafetyCommand {
    let mut c = SafetyCommand::stop(seq, 0, seq, CommandKind::Sample, Cause::TILT);
    c.run_id = run_id;
    c.level = Level::Nominal.as_u8();
    c.speed_scale = 1.0;
    granting_a_second(c)
}

/// `c` stamped now on CLOCK_MONOTONIC (the clock the controller's gate shares) with a drive
/// permit of a second, as long as these tests' deadline.
fn granting_a_second(mut c: SafetyCommand) -> SafetyCommand {
    c.stamp_ns = tipguard_ipc::monotonic_ns();
    c.permit_ns = 1_000_000_000;
    c
}

/// Publishes Nominal commands from `from` on for `for_ms`, and fails on any line of the
/// controller's that drives.
fn assert_never_drives(
    controller: &Proc,
    commands: &Publisher<SafetyCommand>,
    from: u64,
    run_id: u64,
    for_ms: u64,
) {
    let start = Instant::now();
    let mut seq = from;
    while start.elapsed() < Duration::from_millis(for_ms) {
        commands.publish(&nominal(seq, run_id)).unwrap();
        seq += 1;
        if let Ok(line) = controller.lines.recv_timeout(Duration::from_millis(10)) {
            assert!(
                !line.contains("speed") || line.contains("speed 0.00"),
                "drove after a refusal: {line}"
            );
        }
    }
}

/// A refusal stops the Python controller for good, even when the refused command came in the
/// same batch as a valid one before it (red team: it drove on at the valid command's speed,
/// and a refused controller never stopped on silence either). The controller is paused with
/// SIGSTOP while both are published, so it reads them in one batch.
#[test]
#[cfg_attr(
    tipguard_no_python,
    ignore = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)"
)]
fn the_python_controller_stays_stopped_after_a_refusal_in_a_batch() {
    let (_endpoint, commands, controller) = python_controller(
        "the_python_controller_stays_stopped_after_a_refusal_in_a_batch",
        "refusal",
        "300",
    );
    let run = 0x7E57;
    let mut seq = 10;
    let start = Instant::now();
    loop {
        commands.publish(&nominal(seq, run)).unwrap();
        seq += 1;
        if let Ok(line) = controller.lines.recv_timeout(Duration::from_millis(10))
            && line.contains("speed 0.50")
        {
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(30), "never nominal");
    }
    let signal = |sig: &str| {
        let pid = controller.child.id().to_string();
        let ok = Command::new("kill").args([sig, &pid]).status().unwrap();
        assert!(ok.success(), "kill {sig}");
    };
    signal("-STOP");
    // Let the lines of the heartbeats before the pause arrive, then forget them.
    std::thread::sleep(Duration::from_millis(100));
    while controller.lines.try_recv().is_ok() {}
    commands.publish(&nominal(seq + 5, run)).unwrap();
    commands.publish(&nominal(seq, run)).unwrap();
    signal("-CONT");
    controller.expect("REFUSED", Duration::from_secs(30));
    // Nothing may drive after the refusal: not the valid command of the same batch, not
    // later ones; silence must not be needed to stop it.
    assert_never_drives(&controller, &commands, seq + 6, run, 800);
}

/// Run id 0 is refused, as the drive gate refuses it: no supervisor sends it.
#[test]
#[cfg_attr(
    tipguard_no_python,
    ignore = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)"
)]
fn the_python_controller_refuses_run_id_0() {
    let (_endpoint, commands, controller) =
        python_controller("the_python_controller_refuses_run_id_0", "run0", "300");
    let start = Instant::now();
    let line = loop {
        commands.publish(&nominal(1, 0)).unwrap();
        if let Ok(line) = controller.lines.recv_timeout(Duration::from_millis(10)) {
            assert!(!line.contains("speed 0.50"), "obeyed run id 0: {line}");
            if line.contains("REFUSED") {
                break line;
            }
        }
        assert!(start.elapsed() < Duration::from_secs(30), "never refused");
    };
    assert!(line.contains("run id 0"), "{line}");
    assert_never_drives(&controller, &commands, 2, 0x7E57, 500);
}

/// Issue 30 finding 5: iceoryx2 opens a service another process created with more room than
/// asked for, so the Python controller followed a command service a rogue had created with 8
/// publisher slots (room for a second command source beside the supervisor), where the Rust
/// side refuses it (`OpenServiceError::Settings`). It must refuse to start, naming the
/// setting, and never drive on the rogue's commands.
#[test]
#[cfg_attr(
    tipguard_no_python,
    ignore = "needs python3 with iceoryx2==0.10.0 (pip install iceoryx2==0.10.0)"
)]
fn the_python_controller_refuses_a_command_service_created_with_other_settings() {
    use iceoryx2::prelude::*;
    require_python("the_python_controller_refuses_a_command_service_created_with_other_settings");
    let prefix = format!("tipguard-py-{}-takeover", std::process::id());
    let names = ServiceNames::with_prefix(&prefix);
    // The rogue, as in ipc/tests/services.rs: tipguard's settings but 8 publisher slots, and
    // a Nominal full-speed command the controller gets on subscribing (history 1).
    let node = common::raw_node();
    let rogue = common::rogue_command_service(&node, &names);
    let name: ServiceName = names.command.as_str().try_into().unwrap();
    let commands = rogue.publisher_builder().create().unwrap();
    let event = node
        .service_builder(&name)
        .event()
        .open_or_create()
        .unwrap();
    let notifier = event.notifier_builder().create().unwrap();
    let run = 0x7E57;
    commands.send_copy(nominal(0, run)).unwrap();
    notifier.notify().unwrap();
    let mut controller = Proc::python(&[
        "controller.py",
        "--prefix",
        &prefix,
        "--deadline-ms",
        "1000",
        "--max-seconds",
        "60",
    ]);
    // Commands keep coming until it exits; none may drive it.
    let mut seen = Vec::new();
    let mut seq = 1;
    let start = Instant::now();
    let status = loop {
        while let Ok(line) = controller.lines.try_recv() {
            assert!(
                !line.contains("speed") || line.contains("speed 0.00"),
                "drove on the rogue's service: {line}"
            );
            seen.push(line);
        }
        if let Some(status) = controller.child.try_wait().unwrap() {
            break status;
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "still running on the rogue's service; saw {seen:#?}"
        );
        commands.send_copy(nominal(seq, run)).unwrap();
        notifier.notify().unwrap();
        seq += 1;
        std::thread::sleep(Duration::from_millis(10));
    };
    // It exited: the rest of its output up to the end.
    for line in controller.lines.iter() {
        assert!(
            !line.contains("speed") || line.contains("speed 0.00"),
            "drove on the rogue's service: {line}"
        );
        seen.push(line);
    }
    assert!(!status.success(), "{status}; saw {seen:#?}");
    let refusal = seen
        .iter()
        .find(|l| l.contains("REFUSED"))
        .unwrap_or_else(|| panic!("no refusal; saw {seen:#?}"));
    assert!(
        refusal.contains("max_publishers = 8") && refusal.contains("requires 1"),
        "{refusal}"
    );
}
