//! The whole system as real processes over real shared memory: `tipguard supervise` (the
//! runner of `tipguard-supervisor`, with the shipped model and policy), `tipguard replay` and
//! `tipguard controller`, with this test recording the commands. Deadlines are generous (this
//! VM stalls for up to 120 ms); time semantics are tested with time passed in elsewhere.

use std::path::Path;
use std::time::{Duration, Instant};

use tipguard_lstm_kernel::ModelFile;
use tipguard_policies::PolicyConfig;
use tipguard_tests::fixtures;
use tipguard_tests::{Commands, TempDir, supervise, supervise_model, tipguard};
use tipguard_trials::{Events, Trial};
use tipguard_wire::Level;
use tipguard_wire::{CommandKind, SafetyCommand};

const WITHIN: Duration = Duration::from_secs(120);
/// The stale deadline of these supervisors (ms): a rover keeps 50, this VM stalls for 120.
const STALE_AFTER_MS: f64 = 2000.0;

/// Simulates `scenario` with `seed` into `dir`; the trial and its CSV.
fn simulate(dir: &TempDir, scenario: &str, seed: u64) -> (Trial, std::path::PathBuf) {
    let s = tipguard_rover_sim::scenario(scenario).expect("a catalogue scenario");
    let trial = tipguard_rover_sim::simulate(&s, seed).unwrap();
    let csv = tipguard_rover_sim::write_trial_files(&trial, dir.path(), false).unwrap();
    (trial, csv)
}

/// `tipguard supervise` at a 1 kHz IMU rate recording its black box into `record`, and a
/// command subscriber that has seen its first command.
fn recording(
    dir: &TempDir,
    prefix: &str,
    policy: &Path,
    record: &Path,
) -> (Commands, tipguard_tests::Proc) {
    let commands = Commands::new(prefix);
    let supervisor = supervise_model(
        dir,
        &dir.shipped_model_at(1000.0),
        prefix,
        policy,
        &[
            "--imu-rate-hz",
            "1000",
            "--record",
            record.to_str().unwrap(),
        ],
    );
    commands.until(WITHIN, |_| true);
    (commands, supervisor)
}

/// The supervisor's sample commands for every sample of `csv` (`samples` of them), replayed
/// at ten times real time through a live supervisor with `policy`.
fn live_commands(
    dir: &TempDir,
    prefix: &str,
    csv: &Path,
    samples: usize,
    policy: &PolicyConfig,
) -> Vec<SafetyCommand> {
    // Ten times real time puts 1 kHz on the wire while the trial's stamps stay 100 Hz: to the
    // rate check that is an IMU whose stamps and rate disagree (IMU_RATE). These tests are
    // about the trial's decisions, so the fault is reported (in `active`) at Nominal.
    let mut policy = policy.clone();
    policy.sample_guard.rate_level = Level::Nominal;
    let policy = dir.policy("policy.toml", &policy);
    let recorder = Commands::new(prefix);
    // A 4 s budget: this VM's stalls must not add overrun causes to what the trial does.
    // Replayed at ten times real time: 1 kHz on the wire.
    let supervisor = supervise_model(
        dir,
        &dir.shipped_model_at(1000.0),
        prefix,
        &policy,
        &["--budget-us", "4000000", "--imu-rate-hz", "1000"],
    );
    recorder.until(WITHIN, |_| true);
    let replay = tipguard(
        dir,
        &[
            "replay",
            csv.to_str().unwrap(),
            "--prefix",
            prefix,
            "--speed",
            "10",
        ],
    );
    let last = samples as u64 - 1;
    let commands = recorder.until(WITHIN, |c| {
        c.kind() == Some(CommandKind::Sample) && c.sample_seq == last
    });
    replay.expect("replay: done", WITHIN);
    supervisor.signal(libc::SIGTERM);
    let (ok, out, err) = supervisor.finish(WITHIN);
    assert!(ok, "{out}\n{err}");
    let ticked: Vec<SafetyCommand> = commands
        .into_iter()
        .filter(|c| c.kind() == Some(CommandKind::Sample))
        .collect();
    let mut per_level = [0usize; 4];
    for c in &ticked {
        per_level[c.level() as usize] += 1;
    }
    println!(
        "{}: {} sample commands; nominal, warning, slow_down, emergency_stop: {per_level:?}",
        csv.display(),
        ticked.len()
    );
    // The recorder drains a 256-deep queue at 1000 commands a second; a long stall of this
    // test process may cost a few, never many.
    assert!(
        ticked.len() * 100 >= samples * 95,
        "commands for {} of {samples} samples",
        ticked.len()
    );
    ticked
}

#[test]
fn a_slip_trial_gives_no_emergency_stop() {
    let dir = TempDir::new("slip");
    let prefix = tipguard_tests::prefix("slip");
    // The default dataset's held-out slip trial (seed 1001): the wheels spin in loose soil on
    // a 22 degree slope and the rover slides back.
    let (trial, csv) = simulate(&dir, "slip_loose_slope", 1001);
    let events = Events::from_trial(&trial).expect("a simulated trial has labels");
    assert!(!events.slip_intervals.is_empty(), "the trial slips");
    let policy = fixtures::shipped_policy(STALE_AFTER_MS);
    let commands = live_commands(&dir, &prefix, &csv, trial.len(), &policy);
    let stop = commands.iter().find(|c| c.level() == Level::EmergencyStop);
    assert!(stop.is_none(), "slip is not a tip-over: {stop:?}");
}

/// Regression guard for false alarms: a gentle normal drive must stay Nominal once the
/// forecaster's window has filled (the detector requests Warning while it refills, by design)
/// and the Warning hold has run out.
#[test]
fn a_gentle_normal_trial_stays_nominal() {
    let dir = TempDir::new("normal");
    let prefix = tipguard_tests::prefix("normal");
    // Straight and gently turning on firm, lightly bumpy ground, a held-out seed.
    let (trial, csv) = simulate(&dir, "flat", 1001);
    let policy = fixtures::shipped_policy(STALE_AFTER_MS);
    let model = ModelFile::load(Path::new(&fixtures::shipped_model())).unwrap();
    let refill = (model.architecture.input_len + model.architecture.output_len) as u64;
    // Holds run on the supervisor's clock (the samples' receive times, recorded in every
    // command), not on the stamps: the replay is faster than real time.
    let hold_ns = (policy.escalation.warning_hold_ms * 1e6).ceil() as u64;
    let commands = live_commands(&dir, &prefix, &csv, trial.len(), &policy);
    let refilled_ns = commands
        .iter()
        .find(|c| c.sample_seq >= refill)
        .expect("commands after the refill")
        .received_ns;
    let wrong: Vec<String> = commands
        .iter()
        .filter(|c| {
            (c.sample_seq >= refill && c.requested != Level::Nominal.as_u8())
                || (c.received_ns > refilled_ns + hold_ns && c.level() != Level::Nominal)
        })
        .map(|c| {
            format!(
                "sample {} ({:.2} s): level {}, requested {}, cause bits {:#x}, active {:#x}",
                c.sample_seq,
                c.sample_seq as f64 * 0.01,
                c.level().name(),
                Level::from_u8(c.requested).map_or("?", Level::name),
                c.cause,
                c.active
            )
        })
        .collect();
    assert!(
        wrong.is_empty(),
        "{} of {} sample commands after the {refill}-sample refill are not nominal; first: {:#?}",
        wrong.len(),
        commands.len(),
        &wrong[..wrong.len().min(10)]
    );
}

#[test]
fn a_killed_supervisor_leaves_the_controller_stopped_within_its_deadline() {
    const DEADLINE_MS: u64 = 1000;
    let dir = TempDir::new("killed");
    let prefix = tipguard_tests::prefix("killed");
    let policy = dir.policy(
        "policy.toml",
        &fixtures::warning_only_policy(STALE_AFTER_MS),
    );
    let supervisor = supervise(&dir, &prefix, &policy, &["--budget-us", "4000000"]);
    let controller = tipguard(
        &dir,
        &[
            "controller",
            "--prefix",
            &prefix,
            "--deadline-ms",
            &DEADLINE_MS.to_string(),
        ],
    );
    controller.expect("listening on", WITHIN);
    // A rover at rest for longer than the test, at real time.
    let trial = fixtures::write_rest_trial(&dir, 600.0);
    let _replay = tipguard(
        &dir,
        &["replay", trial.to_str().unwrap(), "--prefix", &prefix],
    );
    // Driving: nominal or warning, full speed (0.5 m/s at scale 1.0).
    let driving = controller.expect("-> speed 0.50", WITHIN);
    assert!(
        driving.contains("nominal") || driving.contains("warning"),
        "{driving}"
    );

    supervisor.signal(libc::SIGKILL);
    let killed_at = Instant::now();
    let stopped = controller.expect("stopped by itself", WITHIN);
    let waited = killed_at.elapsed();
    assert!(stopped.contains("-> speed 0.00"), "{stopped}");
    // The controller's own clock: it stopped once the last command's drive permit ended, and
    // not much later (one drive period, plus this VM's stalls). It prints the silence since
    // the command's receipt, in whole milliseconds rounded down; the permit runs from the
    // command's stamp too (the gate shares the supervisor's clock), so it ends up to the
    // command's delivery time before the receipt's deadline (3 ms in the run that showed it):
    // 150 ms of slack below for a delivery this VM stalled.
    let silent_ms: u64 = stopped
        .split("(last command ")
        .nth(1)
        .and_then(|rest| rest.split(" ms ago)").next())
        .and_then(|ms| ms.parse().ok())
        .unwrap_or_else(|| panic!("no silence time in {stopped:?}"));
    assert!(
        (DEADLINE_MS - 150..DEADLINE_MS + 1000).contains(&silent_ms),
        "stopped after {silent_ms} ms of silence: {stopped}"
    );
    assert!(waited < Duration::from_secs(30), "{waited:?}");
    // No goodbye from a killed supervisor: the stop is the controller's own.
    assert!(
        !controller
            .transcript()
            .iter()
            .any(|l| l.contains("supervisor shutdown")),
        "{:#?}",
        controller.transcript()
    );
}

/// Issue 17 items 3 and 5, as a person would use them: a fault-injected replay of a
/// near-tip-over trial (NaN, a lost burst, a pause past the stale deadline) through
/// `tipguard supervise --record`, the supervisor killed with SIGKILL; `tipguard blackbox
/// --check` reproduces every recorded command and status from the black box bit for bit (the
/// same loop, fed the recorded receive times, silences and tick times), `tipguard convert`
/// turns the recording into a trial, and `tipguard replay` re-sends it.
#[test]
fn a_killed_supervisors_black_box_reproduces_its_decisions_offline_and_converts_to_a_trial() {
    let dir = TempDir::new("blackbox-check");
    let prefix = tipguard_tests::prefix("blackbox-check");
    let (trial, csv) = simulate(&dir, "near_tip_over_rock_descent", 1001);
    let policy = dir.policy("policy.toml", &fixtures::shipped_policy(STALE_AFTER_MS));
    let record = dir.path().join("black-box");
    // A rover that has stopped three times before: its stop numbers go on from 3, and the
    // offline check must start from the same stored latch (it started from 0).
    tipguard_supervisor::latch::LatchFile::new(dir.latch_store())
        .write(&tipguard_supervisor::latch::StoredLatch {
            record: tipguard_core::LatchRecord {
                stop_id: 3,
                latched: false,
                cause: tipguard_wire::Cause::NONE,
                run_id: 1,
                stamp_ns: 1,
            },
            boot_id: "test".to_owned(),
            ended: true,
        })
        .unwrap();
    let (recorder, supervisor) = recording(&dir, &prefix, &policy, &record);
    let replay = tipguard(
        &dir,
        &[
            "replay",
            csv.to_str().unwrap(),
            "--prefix",
            &prefix,
            "--speed",
            "10",
            "--nan",
            "300:3",
            "--drop-burst",
            "500:20",
            "--delay",
            &format!("800:{}", STALE_AFTER_MS as u64 + 500),
        ],
    );
    let last = trial.len() as u64 - 1;
    let commands = recorder.until(WITHIN, |c| {
        c.kind() == Some(CommandKind::Sample) && c.sample_seq == last
    });
    replay.expect("replay: done", WITHIN);
    assert!(
        commands
            .iter()
            .any(|c| c.kind() == Some(CommandKind::Deadline)),
        "the pause passed the stale deadline"
    );
    // Past a few of the recorder's 80 ms syncs, then no shutdown, no footer.
    std::thread::sleep(Duration::from_millis(600));
    supervisor.signal(libc::SIGKILL);
    let (ok, _, _) = supervisor.finish(WITHIN);
    assert!(!ok, "killed");
    let files: Vec<String> = std::fs::read_dir(&record)
        .unwrap()
        .map(|e| e.unwrap().path().to_str().unwrap().to_owned())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}");

    let mut args = vec!["blackbox", "--check"];
    args.extend(files.iter().map(String::as_str));
    let check = tipguard(&dir, &args);
    let line = check.expect("reproduced bit for bit", WITHIN);
    println!("{line}");
    let (ok, _, err) = check.finish(WITHIN);
    assert!(ok, "{line}\n{err}");
    let sent = trial.len() - 20;
    assert!(
        line.contains(&format!("from {sent} samples")),
        "every sample sent was recorded and replayed: {line}"
    );
    assert!(line.contains("without the shutdown"), "{line}");

    // Another policy is not the run's: refused, saying so.
    let other = dir.policy("other.toml", &fixtures::warning_only_policy(STALE_AFTER_MS));
    let mut args = vec!["blackbox", "--check", "--policy", other.to_str().unwrap()];
    args.extend(files.iter().map(String::as_str));
    let (ok, _, err) = tipguard(&dir, &args).finish(WITHIN);
    assert!(!ok);
    assert!(err.contains("not the recorded run's"), "{err}");

    // The recording as a trial: what the driver sent, less what a trial cannot hold.
    let out = dir.path().join("from-black-box.csv");
    let convert = tipguard(&dir, &["convert", &files[0], out.to_str().unwrap()]);
    let line = convert.expect("samples", WITHIN);
    assert!(convert.finish(WITHIN).0, "{line}");
    let back = Trial::load(&out).unwrap();
    assert_eq!(back.len(), sent - 3, "{line}");
    assert!(line.contains("3 left out (non-finite)"), "{line}");

    // And re-sent from the black box itself (no supervisor listening: --no-wait).
    let replay = tipguard(
        &dir,
        &[
            "replay",
            &files[0],
            "--prefix",
            &tipguard_tests::prefix("blackbox-resend"),
            "--speed",
            "0",
            "--no-wait",
        ],
    );
    let done = replay.expect("replay: done", WITHIN);
    assert!(done.contains(&format!("{sent} samples sent")), "{done}");
}

/// The kill -9 bound of the black box: a supervisor recording a 1 kHz stream is killed with
/// SIGKILL at moments spread over a recorder cycle, and what reads back from its file ends
/// close to the kill. What a kill loses is what the process alone held: the log queue (one
/// drain interval) and the open chunk (closed every drain). The bound under test is 100 ms;
/// the median is asserted well inside it (this VM stalls a vCPU for up to 120 ms, so a kill
/// that lands in a stall loses the stall too: every loss is printed).
#[test]
fn a_killed_supervisors_black_box_loses_at_most_the_last_100_ms() {
    const KILLS: u64 = 7;
    let dir = TempDir::new("blackbox-kill");
    let rest = fixtures::write_rest_trial(&dir, 60.0);
    let policy = dir.policy("policy.toml", &fixtures::shipped_policy(STALE_AFTER_MS));
    let mut losses_ms = Vec::new();
    for kill in 0..KILLS {
        let prefix = tipguard_tests::prefix(&format!("blackbox-kill-{kill}"));
        let record = dir.path().join(format!("black-box-{kill}"));
        let (recorder, supervisor) = recording(&dir, &prefix, &policy, &record);
        let replay = tipguard(
            &dir,
            &[
                "replay",
                rest.to_str().unwrap(),
                "--prefix",
                &prefix,
                "--speed",
                "10",
            ],
        );
        recorder.until(WITHIN, |c| {
            c.kind() == Some(CommandKind::Sample) && c.sample_seq >= 200
        });
        // Spread over more than one 20 ms drain and one 80 ms sync: 300 to 411 ms in.
        std::thread::sleep(Duration::from_millis(300 + kill * 37 % 111));
        // The black box's log times are wall-clock time (issue 35): the kill's too.
        let killed_ns = tipguard_supervisor::rt::clock_anchor().realtime_ns;
        supervisor.signal(libc::SIGKILL);
        let (ok, _, _) = supervisor.finish(WITHIN);
        assert!(!ok, "killed");
        drop(replay);
        let files: Vec<_> = std::fs::read_dir(&record)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        assert_eq!(files.len(), 1, "{files:?}");
        let recovered = tipguard_blackbox::recover(&files[0]).unwrap();
        assert!(!recovered.complete, "no footer after a kill");
        assert!(
            recovered
                .messages
                .get("/tipguard/imu")
                .copied()
                .unwrap_or(0)
                > 200,
            "{}",
            recovered.describe()
        );
        let lost_ms = killed_ns.saturating_sub(recovered.last_log_time) as f64 / 1e6;
        println!(
            "kill {kill}: {lost_ms:.1} ms lost; {}",
            recovered.describe()
        );
        losses_ms.push(lost_ms);
    }
    losses_ms.sort_by(f64::total_cmp);
    let median = losses_ms[losses_ms.len() / 2];
    println!("lost at a kill (ms), sorted: {losses_ms:.1?}");
    assert!(
        median <= 50.0,
        "the median kill lost {median:.1} ms (the bound is 100 ms): {losses_ms:.1?}"
    );
}

/// `tipguard monitor` beside a running supervisor: it prints the port it serves, a Foxglove
/// viewer subscribes and receives the supervisor's statuses and commands, and the monitor's
/// threads run under SCHED_IDLE (the policy field of /proc's stat, 5), so the view never takes
/// CPU from the command path.
#[test]
fn the_live_view_serves_a_running_supervisors_status_to_a_viewer_at_idle_priority() {
    let dir = TempDir::new("monitor");
    let prefix = tipguard_tests::prefix("monitor");
    let policy = dir.policy("policy.toml", &fixtures::shipped_policy(STALE_AFTER_MS));
    let recorder = Commands::new(&prefix);
    let _supervisor = supervise(&dir, &prefix, &policy, &[]);
    recorder.until(WITHIN, |_| true);
    let monitor = tipguard(&dir, &["monitor", "--prefix", &prefix, "--port", "0"]);
    let line = monitor.expect("monitor: serving ws://127.0.0.1:", WITHIN);
    let port: u16 = line
        .split("ws://127.0.0.1:")
        .nth(1)
        .and_then(|rest| rest.split_whitespace().next())
        .and_then(|p| p.parse().ok())
        .unwrap_or_else(|| panic!("a port in {line:?}"));

    let tasks = std::fs::read_dir(format!("/proc/{}/task", monitor.child.id())).unwrap();
    for task in tasks {
        let stat = std::fs::read_to_string(task.unwrap().path().join("stat")).unwrap();
        // Fields after the command's closing parenthesis; policy is field 41 of the line.
        let fields: Vec<&str> = stat
            .rsplit_once(')')
            .unwrap()
            .1
            .split_whitespace()
            .collect();
        assert_eq!(fields[41 - 3], "5", "SCHED_IDLE: {stat}");
    }

    let mut viewer =
        tipguard_monitor::viewer::Viewer::connect("127.0.0.1", port, Duration::from_millis(200))
            .unwrap();
    let (_, channels) = viewer.subscribe_all(2, WITHIN).unwrap();
    let mut seen = std::collections::BTreeSet::new();
    let start = Instant::now();
    while seen.len() < 2 && start.elapsed() < WITHIN {
        if let Some(data) = viewer.next_data().unwrap() {
            let topic = &channels[&u64::from(data.subscription)].topic;
            let payload: serde_json::Value = serde_json::from_slice(&data.payload).unwrap();
            // No IMU yet: the supervisor is awaiting input, and says so by EmergencyStop.
            assert_eq!(payload["level"], Level::EmergencyStop.as_u8(), "{payload}");
            seen.insert(topic.clone());
        }
    }
    assert_eq!(
        seen,
        ["/tipguard/command", "/tipguard/status"]
            .map(String::from)
            .into(),
        "the statuses and commands of the live supervisor"
    );
    drop(viewer);
    monitor.signal(libc::SIGTERM);
    let (ok, out, _) = monitor.finish(WITHIN);
    assert!(ok, "{out}");
    assert!(out.contains("monitor: forwarded"), "{out}");
}

/// Hardware in the loop on one host: the simulated rover is its own process (`tipguard
/// simulate --closed-loop --hil`), publishing its IMU to the real supervisor over iceoryx2 and
/// driven by the real `tipguard controller` through its motor bus. A tip-over scenario (the
/// training seed, cut at 8 s: the stop comes at about 4 s) stays upright, the harness finds
/// every level and applied speed equal to the in-process closed loop fed the supervisor's
/// receive times, and the outcome equals the plain in-process closed loop's.
#[test]
fn the_rover_in_the_loop_with_the_real_supervisor_and_controller_stays_upright_as_in_process() {
    let dir = TempDir::new("hil");
    let prefix = tipguard_tests::prefix("hil");
    let policy = dir.policy("policy.toml", &fixtures::shipped_policy(STALE_AFTER_MS));
    let model = fixtures::shipped_model();
    // A free loopback port for the motor bus (taken and given back).
    let port = std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .unwrap()
        .port()
        .to_string();
    let _supervisor = supervise(&dir, &prefix, &policy, &["--budget-us", "1000000"]);
    let controller = tipguard(
        &dir,
        &[
            "controller",
            "--prefix",
            &prefix,
            "--motor-bus",
            &port,
            "--deadline-ms",
            "1000",
        ],
    );
    controller.expect("listening on", WITHIN);
    // `simulate --closed-loop` of the first `seconds` of the scenario with `policy`, in the
    // loop (`hil`) or in process: (succeeded, stdout, stderr).
    let simulate = |out: &std::path::Path, hil: bool, policy: &std::path::Path, seconds: &str| {
        let mut args = vec![
            "simulate",
            "--scenario",
            "tip_over_cross_slope",
            "--seed",
            "1",
            "--max-seconds",
            seconds,
            "--closed-loop",
            "--model",
            &model,
            "--policy",
            policy.to_str().unwrap(),
            "--no-picture",
            "--out",
            out.to_str().unwrap(),
        ];
        if hil {
            args.extend(["--hil", &prefix, "--motor-bus", &port]);
        }
        tipguard(&dir, &args).finish(WITHIN)
    };
    let closed_loop = |out: &str, hil: bool| {
        let out = dir.path().join(out);
        let (ok, stdout, stderr) = simulate(&out, hil, &policy, "8");
        assert!(ok, "simulate --closed-loop (hil {hil}): {stdout}\n{stderr}");
        let json = std::fs::read_to_string(out.join("closed_loop.json")).unwrap();
        let json: serde_json::Value = serde_json::from_str(&json).unwrap();
        (stdout, json)
    };
    let (hil_out, hil) = closed_loop("hil", true);
    assert!(hil_out.contains("stayed upright"), "{hil_out}");
    assert!(
        hil_out.contains(
            "in-process closed loop at the supervisor's receive times: identical (800 samples"
        ),
        "{hil_out}"
    );
    assert_eq!(hil["hardware_in_the_loop"], true);
    assert_eq!(hil["outcome"]["tipped"], false);
    assert!(hil["outcome"]["stops"].as_u64() >= Some(1), "{hil}");
    let (_, local) = closed_loop("in-process", false);
    assert_eq!(local["hardware_in_the_loop"], false);
    assert_eq!(hil["outcome"], local["outcome"]);

    // The check can tell another policy from the supervisor's before it compares a level: a
    // loop against a supervisor that runs another policy (here one hysteresis apart) fails,
    // naming both hashes.
    let mut other = fixtures::shipped_policy(STALE_AFTER_MS);
    other.tilt.hysteresis_deg = 2.5;
    let other = dir.policy("other.toml", &other);
    let (ok, stdout, stderr) = simulate(&dir.path().join("other"), true, &other, "2");
    assert!(!ok, "{stdout}");
    assert!(
        stderr.contains("policy hash") && stderr.contains("--policy"),
        "{stdout}\n{stderr}"
    );
}
