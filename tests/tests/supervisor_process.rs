//! The supervisor as a real process over real shared memory. Deadlines here are generous (this
//! VM stalls for up to 120 ms); time semantics are tested with time passed in (core/tests/tick.rs).

use std::os::unix::net::UnixDatagram;
use std::process::Command;
use std::time::{Duration, Instant};

use tipguard_ipc::{Endpoint, Publisher, ServiceNames};
use tipguard_policies::testing::{
    event_stream as stream, warning_detector_policy, warning_detector_policy_toml as policy_toml,
};
use tipguard_supervisor::latch::LatchFile;
use tipguard_tests::{CommandBits, Commands, Proc, TempDir, bin, offline_bits};
use tipguard_wire::{Cause, Level};
use tipguard_wire::{
    CommandKind, ImuSample, Interlock, ResetKind, ResetRequest, ResetResult, SLOW_DOWN_CEILING,
    SafetyCommand, SupervisorStatus,
};

const CHILD_ENV: &str = "TIPGUARD_TEST_CHILD_PREFIX";

fn prefix(test: &str) -> String {
    tipguard_tests::prefix(&format!("proc-{test}"))
}

/// `tipguard-supervisor --model <golden> --prefix PREFIX ARGS` as a child process. The golden
/// model carries no calibrated thresholds: the tests' policies give them
/// (`--policy-thresholds`).
fn spawn_supervisor(dir: &TempDir, prefix: &str, args: &[&str]) -> Proc {
    Proc::spawn_with(&mut supervisor_command(dir, prefix, args), dir)
}

/// The command [`spawn_supervisor`] runs, for a test that adds to its environment.
fn supervisor_command(dir: &TempDir, prefix: &str, args: &[&str]) -> Command {
    let model = dir.golden_model();
    let store = dir.latch_store();
    let mut command = Command::new(bin("tipguard-supervisor"));
    command
        .args(["--policy-thresholds", "--model"])
        .arg(&model)
        .args(["--prefix", prefix, "--latch-store"])
        .arg(&store)
        .args(args);
    command
}

fn imu_publisher(prefix: &str) -> (Endpoint, Publisher<ImuSample>) {
    let endpoint = Endpoint::new("test-imu", ServiceNames::with_prefix(prefix)).unwrap();
    let imu = endpoint.publisher::<ImuSample>().unwrap();
    (endpoint, imu)
}

/// A supervisor with `args`, and the IMU publisher connected once its first command arrived.
fn start(
    dir: &TempDir,
    prefix: &str,
    controller: &Commands,
    args: &[&str],
) -> (Proc, (Endpoint, Publisher<ImuSample>)) {
    let supervisor = spawn_supervisor(dir, prefix, args);
    let imu = imu_publisher(prefix);
    controller.until(Duration::from_secs(30), |_| true);
    (supervisor, imu)
}

/// A supervisor that stops after `ticks` sample ticks (stale deadline 2 s, so a slow test
/// feed is never stale), and the IMU publisher connected once its first command arrived.
fn start_for_ticks(
    dir: &TempDir,
    prefix: &str,
    controller: &Commands,
    ticks: u64,
) -> (Proc, (Endpoint, Publisher<ImuSample>)) {
    let policy = dir.write("policy.toml", &policy_toml(2000.0));
    let ticks = ticks.to_string();
    let args = ["--policy", policy.to_str().unwrap(), "--max-ticks", &ticks];
    start(dir, prefix, controller, &args)
}

/// The latest status once the loop has idled (heartbeats publish status too).
fn settled(statuses: &tipguard_ipc::Subscriber<SupervisorStatus>) -> SupervisorStatus {
    std::thread::sleep(Duration::from_millis(200));
    statuses.receive_latest().unwrap().expect("a status")
}

/// Publishes `samples` with at most `WINDOW` ahead of the commands received, and returns every
/// command received until the command for the last sample. The supervisor must be up (its
/// IMU subscriber exists once it has sent a command).
fn feed(
    imu: &Publisher<ImuSample>,
    controller: &Commands,
    samples: &[ImuSample],
) -> Vec<SafetyCommand> {
    const WINDOW: usize = 64;
    let waiter = controller.waiter();
    let (mut sent, mut ticked) = (0usize, 0usize);
    let mut all = Vec::new();
    let start = Instant::now();
    while ticked < samples.len() {
        while sent < samples.len() && sent - ticked < WINDOW {
            imu.publish(&samples[sent]).unwrap();
            sent += 1;
        }
        let _ = waiter.wait(Duration::from_millis(10)).unwrap();
        while let Some(c) = controller.subscriber.receive().unwrap() {
            if c.kind() == Some(CommandKind::Sample) {
                ticked += 1;
            }
            all.push(*c);
        }
        assert!(
            start.elapsed() < Duration::from_secs(300),
            "feeding stalled at {ticked}"
        );
    }
    all
}

/// The commands after `seen` up to the one answering sample `seq`; none when `seen` (what a
/// feed drained meanwhile) already holds it: on a fast host the answer can come before the
/// feed's last drain.
fn until_sample_answered(
    controller: &Commands,
    seen: &[SafetyCommand],
    seq: u64,
) -> Vec<SafetyCommand> {
    let answers = |c: &SafetyCommand| c.kind() == Some(CommandKind::Sample) && c.sample_seq == seq;
    if seen.iter().any(answers) {
        return Vec::new();
    }
    controller.until(Duration::from_secs(30), answers)
}

/// Publishes `samples` at 100 Hz in real time, each stamped with the host clock at publish
/// (a local driver), calling `before(i)` ahead of sample `i` (to stop or resume the
/// supervisor mid-feed); returns the stamps and every command received meanwhile.
fn feed_real_time(
    imu: &Publisher<ImuSample>,
    controller: &Commands,
    samples: &[ImuSample],
    before: impl FnMut(usize),
) -> (Vec<u64>, Vec<SafetyCommand>) {
    feed_real_time_every(imu, controller, samples, Duration::from_millis(10), before)
}

/// [`feed_real_time`] with a sample every `period` (a driver at another rate).
fn feed_real_time_every(
    imu: &Publisher<ImuSample>,
    controller: &Commands,
    samples: &[ImuSample],
    period: Duration,
    mut before: impl FnMut(usize),
) -> (Vec<u64>, Vec<SafetyCommand>) {
    let (mut stamps, mut commands) = (Vec::new(), Vec::new());
    let start = Instant::now();
    for (i, sample) in samples.iter().enumerate() {
        before(i);
        let stamp_ns = tipguard_supervisor::rt::monotonic_ns();
        imu.publish(&ImuSample {
            stamp_ns,
            ..*sample
        })
        .unwrap();
        stamps.push(stamp_ns);
        while let Some(c) = controller.subscriber.receive().unwrap() {
            commands.push(*c);
        }
        // Real time from the start, so this process's own stalls do not pile up.
        let next = start + period * (i as u32 + 1);
        std::thread::sleep(next.saturating_duration_since(Instant::now()));
    }
    (stamps, commands)
}

#[test]
fn a_live_run_commands_what_an_offline_run_decides_bit_for_bit() {
    let dir = TempDir::new("live-offline");
    let prefix = prefix("live");
    let policy = dir.write("policy.toml", &policy_toml(2000.0));
    let controller = Commands::new(&prefix);
    // A 4 s budget: an overrun (this VM stalls) would rightly change the decisions.
    let supervisor = spawn_supervisor(
        &dir,
        &prefix,
        &[
            "--policy",
            policy.to_str().unwrap(),
            "--budget-us",
            "4000000",
        ],
    );
    let (_imu_endpoint, imu) = imu_publisher(&prefix);
    let mut commands = controller.until(Duration::from_secs(30), |_| true);
    let samples = stream(1500, true);
    commands.extend(feed(&imu, &controller, &samples));

    let ticked: Vec<&SafetyCommand> = commands
        .iter()
        .filter(|c| c.kind() == Some(CommandKind::Sample))
        .collect();
    let live: Vec<_> = ticked.iter().map(|c| CommandBits::of_command(c)).collect();
    // The tick's time input is the host's receive time, recorded in every command: fed the
    // same samples and receive times, the offline tick decides the same, bit for bit.
    let received_ns: Vec<u64> = ticked.iter().map(|c| c.received_ns).collect();
    assert!(
        received_ns.windows(2).all(|w| w[0] <= w[1]),
        "the host clock never goes back"
    );
    let offline = offline_bits(&samples, &received_ns, &warning_detector_policy(2000.0));
    assert_eq!(live.len(), offline.len());
    for (i, (l, o)) in live.iter().zip(&offline).enumerate() {
        assert_eq!(l, o, "tick {i}");
    }
    assert!(live.iter().any(|c| c.level == Level::EmergencyStop.as_u8()));
    // Nothing was lost: command sequence numbers are contiguous.
    for pair in commands.windows(2) {
        assert_eq!(pair[1].seq, pair[0].seq + 1);
    }

    supervisor.signal(libc::SIGTERM);
    let last = controller.until(Duration::from_secs(10), |c| {
        c.kind() == Some(CommandKind::Shutdown)
    });
    assert_eq!(last.last().unwrap().level(), Level::EmergencyStop);
    let (ok, out, err) = supervisor.finish(Duration::from_secs(10));
    assert!(ok, "clean exit on SIGTERM; stderr: {err}");
    assert!(out.contains("1500 ticks"), "{out}");
}

#[test]
fn the_supervisor_loop_makes_no_heap_allocation_in_100k_ticks() {
    const SETTLE: u64 = 1000;
    const TICKS: u64 = 100_000;
    let dir = TempDir::new("no-alloc");
    let prefix = prefix("alloc");
    let controller = Commands::new(&prefix);
    let status_endpoint =
        Endpoint::new("test-monitor", ServiceNames::with_prefix(&prefix)).unwrap();
    let statuses = status_endpoint.subscriber::<SupervisorStatus>().unwrap();
    let (supervisor, (_imu_endpoint, imu)) =
        start_for_ticks(&dir, &prefix, &controller, SETTLE + TICKS);
    let samples = stream(SETTLE + TICKS, true);
    let settled = || settled(&statuses);

    // Every peer is connected once the first samples went through: iceoryx2 sets connections
    // up on the first send and receive (that allocates); the steady state must not.
    feed(&imu, &controller, &samples[..SETTLE as usize]);
    let before = settled();
    feed(&imu, &controller, &samples[SETTLE as usize..]);
    let after = settled();
    assert_eq!(after.ticks - before.ticks, TICKS - 1 + 1);
    assert_eq!(
        after.heap_allocs, before.heap_allocs,
        "heap allocations on the tick thread over {TICKS} steady-state ticks"
    );
    assert!(
        after.pool_allocs - before.pool_allocs >= 2 * TICKS,
        "two publishes per tick"
    );

    let (ok, out, err) = supervisor.finish(Duration::from_secs(30));
    assert!(ok, "stderr: {err}");
    println!(
        "{out}steady state: {TICKS} ticks, {} heap allocations, {} pool allocations; \
         connection setup before: {} heap, {} pool",
        after.heap_allocs - before.heap_allocs,
        after.pool_allocs - before.pool_allocs,
        before.heap_allocs,
        before.pool_allocs
    );
    assert!(out.contains(&format!("{} ticks", SETTLE + TICKS)), "{out}");
}

#[test]
fn reset_requests_are_answered_in_the_status_and_logged_without_heap_allocation() {
    const SETTLE: u64 = 1000;
    const TICKS: u64 = 20_000;
    const CHUNKS: u64 = 10;
    let dir = TempDir::new("reset-alloc");
    let prefix = prefix("reset");
    let controller = Commands::new(&prefix);
    let operator = Endpoint::new("test-operator", ServiceNames::with_prefix(&prefix)).unwrap();
    let statuses = operator.subscriber::<SupervisorStatus>().unwrap();
    let resets = operator.publisher::<ResetRequest>().unwrap();
    let (supervisor, (_imu_endpoint, imu)) =
        start_for_ticks(&dir, &prefix, &controller, SETTLE + TICKS);
    let samples = stream(SETTLE + TICKS, true);
    let settled = || settled(&statuses);
    let mut next_id = 0u64;
    let mut send = |status: &SupervisorStatus| {
        next_id += 1;
        let request = ResetRequest::new(
            next_id,
            status.run_id,
            status.stop_id,
            tipguard_supervisor::rt::monotonic_ns(),
        );
        resets.publish(&request).unwrap();
        next_id
    };

    // Settle: every connection is set up, the reset service's too (a first request: no stop
    // to release yet).
    feed(&imu, &controller, &samples[..SETTLE as usize / 2]);
    let first = send(&settled());
    feed(
        &imu,
        &controller,
        &samples[SETTLE as usize / 2..SETTLE as usize],
    );
    let before = settled();
    assert_ne!(before.run_id, 0);
    assert_eq!(before.reset_request_id, first);
    assert_eq!(before.reset_result(), Some(ResetResult::NotLatched));

    // Steady state: the roll from sample 1000 latches stop #1 and holds the rover over; every
    // request for that stop is refused while it does, and answering allocates nothing.
    let chunk = (TICKS / CHUNKS) as usize;
    let mut last = first;
    for k in 0..CHUNKS as usize {
        let from = SETTLE as usize + k * chunk;
        feed(&imu, &controller, &samples[from..from + chunk]);
        if k + 1 < CHUNKS as usize {
            last = send(&statuses.receive_latest().unwrap().expect("a status"));
        }
    }
    let after = settled();
    assert_eq!(after.ticks - before.ticks, TICKS);
    assert_eq!(after.stop_id, 1);
    assert_eq!(after.reset_request_id, last);
    assert_eq!(after.reset_result(), Some(ResetResult::CausePersists));
    assert!(
        Cause::from_bits(after.reset_cause)
            .unwrap()
            .contains(Cause::TILT)
    );
    assert_eq!(after.resets_accepted, 0);
    assert_eq!(
        after.heap_allocs,
        before.heap_allocs,
        "heap allocations on the tick thread over {TICKS} ticks and {} reset requests",
        CHUNKS - 1
    );

    let (ok, _, err) = supervisor.finish(Duration::from_secs(30));
    assert!(ok, "stderr: {err}");
    assert!(
        err.contains("operator reset refused") && err.contains("cause_persists"),
        "{err}"
    );
}

#[test]
fn a_second_supervisor_is_refused_the_command_service() {
    let dir = TempDir::new("second");
    let prefix = prefix("second");
    let controller = Commands::new(&prefix);
    let first = spawn_supervisor(&dir, &prefix, &[]);
    let first_commands = controller.until(Duration::from_secs(30), |_| true);
    assert_eq!(first_commands[0].kind(), Some(CommandKind::AwaitingInput));
    assert_eq!(first_commands[0].level(), Level::EmergencyStop);

    let second = spawn_supervisor(&dir, &prefix, &[]);
    let (ok, _, err) = second.finish(Duration::from_secs(30));
    assert!(!ok);
    assert!(err.contains("refusing to start"), "{err}");
    assert!(err.contains("already has its 1 publisher"), "{err}");

    first.signal(libc::SIGINT);
    controller.until(Duration::from_secs(10), |c| {
        c.kind() == Some(CommandKind::Shutdown)
    });
    let (ok, _, err) = first.finish(Duration::from_secs(10));
    assert!(ok, "{err}");
}

#[test]
fn a_killed_imu_publisher_makes_the_supervisor_stop_the_rover() {
    let dir = TempDir::new("killed");
    let prefix = prefix("killed");
    let policy = dir.write("policy.toml", &policy_toml(1000.0));
    let controller = Commands::new(&prefix);
    let supervisor = spawn_supervisor(&dir, &prefix, &["--policy", policy.to_str().unwrap()]);
    controller.until(Duration::from_secs(30), |_| true);

    let feeder = Proc::spawn_with(
        Command::new(std::env::current_exe().unwrap())
            .args(["--ignored", "--exact", "child_imu_feed", "--nocapture"])
            .env(CHILD_ENV, &prefix),
        &dir,
    );
    let mut sample_ticks = 0;
    controller.until(Duration::from_secs(60), |c| {
        sample_ticks += usize::from(c.kind() == Some(CommandKind::Sample));
        sample_ticks >= 50
    });
    feeder.signal(libc::SIGKILL);
    drop(feeder); // reaps it and removes its dead node's shared memory

    let after = controller.until(Duration::from_secs(30), |c| {
        c.kind() == Some(CommandKind::Deadline)
    });
    let stop = after.last().unwrap();
    assert_eq!(stop.level(), Level::EmergencyStop);
    assert!(
        Cause::from_bits(stop.cause)
            .unwrap()
            .contains(Cause::STALE_INPUT)
    );
    assert_eq!(stop.speed_scale, 0.0);
    // It stays stopped (latched) on every further heartbeat.
    let more = controller.until(Duration::from_secs(10), {
        let mut n = 0;
        move |_| {
            n += 1;
            n >= 5
        }
    });
    assert!(more.iter().all(|c| c.level() == Level::EmergencyStop));

    supervisor.signal(libc::SIGTERM);
    let (ok, _, err) = supervisor.finish(Duration::from_secs(10));
    assert!(ok, "{err}");
}

/// Issue 12 case 3: the IMU driver is pinned at the first sample. When it goes and another
/// process takes its publisher slot, that process's samples (however plausible: the sequence
/// and stamps go on) are rejected and the rover stops, `FOREIGN_SOURCE`, latched.
#[test]
fn samples_from_a_publisher_that_replaced_the_driver_stop_the_rover() {
    let dir = TempDir::new("foreign");
    let prefix = prefix("foreign");
    let policy = dir.write("policy.toml", &policy_toml(1000.0));
    let controller = Commands::new(&prefix);
    let supervisor = spawn_supervisor(&dir, &prefix, &["--policy", policy.to_str().unwrap()]);
    controller.until(Duration::from_secs(30), |_| true);

    let samples = stream(80, false);
    let (driver_endpoint, driver) = imu_publisher(&prefix);
    let before = feed(&driver, &controller, &samples[..40]);
    assert_ne!(before.last().unwrap().level(), Level::EmergencyStop);
    drop(driver);
    drop(driver_endpoint);

    let (_endpoint, impostor) = imu_publisher(&prefix);
    let after = feed(&impostor, &controller, &samples[40..]);
    let first = after
        .iter()
        .position(|c| c.kind() == Some(CommandKind::Sample))
        .unwrap();
    let stop = &after[first];
    assert_eq!(stop.level(), Level::EmergencyStop, "{stop:?}");
    assert!(
        Cause::from_bits(stop.cause)
            .unwrap()
            .contains(Cause::FOREIGN_SOURCE),
        "{stop:?}"
    );
    assert!(after[first..].iter().all(|c| c.speed_limit(1.0) == 0.0));

    supervisor.signal(libc::SIGTERM);
    let (ok, _, err) = supervisor.finish(Duration::from_secs(10));
    assert!(ok, "{err}");
    assert!(err.contains("another publisher than the driver"), "{err}");
}

/// Not a test of its own: the IMU feed that `a_killed_imu_publisher_...` runs as a child
/// process (this test binary, re-executed with `--ignored --exact child_imu_feed`) and kills.
/// Ignored, so a test run shows it as such instead of as a pass.
#[test]
#[ignore = "the IMU feed a_killed_imu_publisher_makes_the_supervisor_stop_the_rover runs as its child"]
fn child_imu_feed() {
    let prefix = std::env::var(CHILD_ENV)
        .unwrap_or_else(|_| panic!("{CHILD_ENV} names the services to feed (a child of a test)"));
    let endpoint = Endpoint::new("test-feeder", ServiceNames::with_prefix(&prefix)).unwrap();
    let imu = endpoint.publisher::<ImuSample>().unwrap();
    // Varied values (no stuck axis), contiguous sequence numbers and stamps, until killed.
    let chunk = stream(1000, false);
    for round in 0u64.. {
        for sample in &chunk {
            let seq = round * 1000 + sample.seq;
            let sample = ImuSample {
                seq,
                stamp_ns: seq * 10_000_000,
                values: sample.values,
            };
            imu.publish(&sample).unwrap();
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// Issue 15 item 2 end to end: the supervisor stalls (SIGSTOP) for 1 s while the driver feeds
/// 100 Hz stamped with the host clock. Its IMU queue holds one stale deadline (200 ms here, so
/// 21 samples at 100 Hz): after SIGCONT no judged sample is older than the deadline, the
/// overflow is a sequence gap, the first sample after the stall is judged stale (a stop), and
/// every sample never judged is counted in the status.
#[test]
fn after_a_stall_no_sample_older_than_the_stale_deadline_is_judged_and_the_loss_is_counted() {
    const STALE_MS: u64 = 200;
    let dir = TempDir::new("stall");
    let prefix = prefix("stall");
    let policy = dir.write("policy.toml", &policy_toml(STALE_MS as f64));
    let controller = Commands::new(&prefix);
    let monitor = Endpoint::new("test-monitor", ServiceNames::with_prefix(&prefix)).unwrap();
    let statuses = monitor.subscriber::<SupervisorStatus>().unwrap();
    let args = ["--policy", policy.to_str().unwrap(), "--imu-rate-hz", "100"];
    let (supervisor, (_imu_endpoint, imu)) = start(&dir, &prefix, &controller, &args);

    let samples = stream(300, false);
    let (stamps, mut commands) = feed_real_time(&imu, &controller, &samples, |i| match i {
        100 => supervisor.signal(libc::SIGSTOP),
        200 => supervisor.signal(libc::SIGCONT),
        _ => {}
    });
    commands.extend(until_sample_answered(
        &controller,
        &commands,
        samples[299].seq,
    ));
    std::thread::sleep(Duration::from_millis(200));
    let status = statuses.receive_latest().unwrap().expect("a status");
    supervisor.signal(libc::SIGTERM);
    let (ok, out, err) = supervisor.finish(Duration::from_secs(30));
    assert!(ok, "stderr: {err}");

    let judged: Vec<&SafetyCommand> = commands
        .iter()
        .filter(|c| c.kind() == Some(CommandKind::Sample))
        .collect();
    let stamp_of = |seq: u64| stamps[samples.iter().position(|s| s.seq == seq).unwrap()];
    // Every judged sample was at most one deadline old when taken (plus the 1000 ppm the
    // delay floor may leak over the run, and a millisecond of slack for the first samples'
    // own transport delay, which sets the floor).
    for c in &judged {
        let age_ns = c.received_ns - stamp_of(c.sample_seq);
        assert!(
            age_ns <= (STALE_MS + 5) * 1_000_000,
            "sample {} judged {} ms after its stamp",
            c.sample_seq,
            age_ns / 1_000_000
        );
    }
    // The stall is a gap: the first judged sample after it says so.
    let resumed = judged
        .iter()
        .find(|c| c.sample_seq >= 100 && c.received_ns > stamps[199])
        .expect("samples judged after the stall");
    assert!(
        Cause::from_bits_truncate(resumed.active).contains(Cause::SEQUENCE_GAP),
        "{resumed:?}"
    );
    // Issue 30 finding 2: the supervisor's own stall is judged as the driver's would be, a
    // stop with STALE_INPUT on the first tick after it (it resumed at Warning, full speed).
    assert_eq!(resumed.level, Level::EmergencyStop.as_u8(), "{resumed:?}");
    assert!(
        Cause::from_bits_truncate(resumed.cause).contains(Cause::STALE_INPUT),
        "{resumed:?}"
    );
    assert_eq!(resumed.speed_limit(SLOW_DOWN_CEILING), 0.0, "{resumed:?}");
    // 100 samples came in the stall; a queue of 21 kept at most 21 of them.
    let unjudged = status.samples_dropped;
    assert!(unjudged >= 79, "samples never judged: {unjudged}");
    assert_eq!(
        judged.len() as u64 + unjudged,
        300,
        "every sample is judged or counted"
    );
    assert!(
        err.contains("imu_queue=21"),
        "the queue is in the start-up log: {err}"
    );
    println!("{out}stall: {unjudged} never judged");
}

/// Red team (issue 30, finding 3): a driver at 50 Hz (or 200 Hz) with honest stamps against
/// `--imu-rate-hz 100` passed, and delayed the learned stop on the slip trial by 3.5 s. The
/// rate measured from the sensor's stamps over about a second, more than 10 % off, stops the
/// rover.
#[test]
fn an_imu_at_the_wrong_rate_stops_the_rover() {
    for (rate_hz, samples) in [(50u32, 150), (200, 400)] {
        let dir = TempDir::new("rate");
        let prefix = prefix(&format!("rate{rate_hz}"));
        let policy = dir.write("policy.toml", &policy_toml(1000.0));
        let controller = Commands::new(&prefix);
        let args = ["--policy", policy.to_str().unwrap(), "--imu-rate-hz", "100"];
        let (supervisor, (_imu_endpoint, imu)) = start(&dir, &prefix, &controller, &args);
        let period = Duration::from_secs(1) / rate_hz;
        let (_, commands) =
            feed_real_time_every(&imu, &controller, &stream(samples, false), period, |_| {});
        supervisor.signal(libc::SIGTERM);
        let (ok, _, err) = supervisor.finish(Duration::from_secs(30));
        assert!(ok, "stderr: {err}");
        let stop = commands
            .iter()
            .find(|c| {
                c.level == Level::EmergencyStop.as_u8() && c.kind() == Some(CommandKind::Sample)
            })
            .unwrap_or_else(|| panic!("{rate_hz} Hz against 100 Hz: never stopped"));
        assert_eq!(
            Cause::from_bits_truncate(stop.cause),
            Cause::IMU_RATE,
            "{rate_hz} Hz: {stop:?}"
        );
        // After a second of stamps.
        assert_eq!(
            stop.sample_seq,
            u64::from(rate_hz),
            "{rate_hz} Hz: {stop:?}"
        );
        println!(
            "{rate_hz} Hz: stopped at sample {} ({:?})",
            stop.sample_seq, stop
        );
    }
}

/// Issue 17 items 1 and 2: with `--record DIR` the supervisor writes its black box as MCAP
/// off the tick thread. Killed with SIGKILL (no shutdown, no footer), it leaves a file that
/// reads back every sample it took, every command and every status up to its last flush (each
/// 20 ms drain): here all 300, taken at least 500 ms before the kill. The recorded statuses show
/// no heap allocation on the tick thread while recording.
#[test]
fn a_killed_supervisor_leaves_a_black_box_readable_up_to_its_last_flush() {
    let dir = TempDir::new("blackbox");
    let prefix = prefix("blackbox");
    let policy = dir.write("policy.toml", &policy_toml(2000.0));
    let record_dir = dir.path().join("black-box");
    let controller = Commands::new(&prefix);
    let supervisor = spawn_supervisor(
        &dir,
        &prefix,
        &[
            "--policy",
            policy.to_str().unwrap(),
            "--record",
            record_dir.to_str().unwrap(),
        ],
    );
    let (_imu_endpoint, imu) = imu_publisher(&prefix);
    controller.until(Duration::from_secs(30), |_| true);
    let samples = stream(300, false);
    let (_, fed) = feed_real_time(&imu, &controller, &samples, |_| {});
    until_sample_answered(&controller, &fed, samples[299].seq);
    // Five sync intervals: the last tick's records are written out before the kill.
    std::thread::sleep(Duration::from_millis(500));
    supervisor.signal(libc::SIGKILL);
    let (ok, _, err) = supervisor.finish(Duration::from_secs(30));
    assert!(!ok, "killed");

    let files: Vec<std::path::PathBuf> = std::fs::read_dir(&record_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(files.len(), 1, "{files:?}; stderr: {err}");
    let got = tipguard_blackbox::recover(&files[0]).unwrap();
    println!("{}", got.describe());
    assert!(!got.complete, "no footer after SIGKILL: {}", got.describe());
    assert_eq!(got.messages["/tipguard/imu"], 300, "{}", got.describe());
    let seqs: Vec<u64> = got.payloads["/tipguard/imu"]
        .iter()
        .map(|p| {
            serde_json::from_str::<serde_json::Value>(p).unwrap()["seq"]
                .as_u64()
                .unwrap()
        })
        .collect();
    let expected: Vec<u64> = samples.iter().map(|s| s.seq).collect();
    assert_eq!(seqs, expected, "every sample, in order");
    assert!(got.messages["/tipguard/command"] >= 300);
    assert!(got.messages["/tipguard/status"] >= 300);
    let statuses: Vec<serde_json::Value> = got.payloads["/tipguard/status"]
        .iter()
        .map(|p| serde_json::from_str(p).unwrap())
        .collect();
    let last_status = statuses.last().unwrap();
    assert_eq!(last_status["ticks"], 300);
    // iceoryx2 sets its connections up on the first sends and receives (that allocates, as
    // in the allocation test); from the 100th tick on, recording included, nothing does.
    let settled = statuses.iter().find(|s| s["ticks"] == 100).unwrap();
    assert_eq!(
        last_status["heap_allocs"], settled["heap_allocs"],
        "no heap allocation on the tick thread while recording, ticks 100 to 300"
    );
}

/// Waits until the latch store at `store` reads `latched` (the writer thread writes it just
/// after the command); the record.
fn stored_latch(store: &std::path::Path, latched: bool) -> tipguard_core::LatchRecord {
    let file = LatchFile::new(store);
    let start = Instant::now();
    loop {
        if let Ok(stored) = file.load()
            && stored.record.latched == latched
        {
            return stored.record;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the store never read latched = {latched}: {:?}",
            file.load()
        );
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Sends an operator reset of `stop_id` to run `run_id` and returns the status answering it.
fn reset_stop(prefix: &str, run_id: u64, stop_id: u64) -> SupervisorStatus {
    operator_request(prefix, ResetKind::Reset, 0x7e57_0001, run_id, stop_id)
}

/// Sends an operator request of `kind` (id `request_id`) for `stop_id` to run `run_id` and
/// returns the status answering it.
fn operator_request(
    prefix: &str,
    kind: ResetKind,
    request_id: u64,
    run_id: u64,
    stop_id: u64,
) -> SupervisorStatus {
    let operator = Endpoint::new("test-operator", ServiceNames::with_prefix(prefix)).unwrap();
    let statuses = operator.subscriber::<SupervisorStatus>().unwrap();
    let resets = operator.publisher::<ResetRequest>().unwrap();
    let start = Instant::now();
    loop {
        // Again until answered: the first request can come before the reset service is
        // connected (iceoryx2 connects on the next receive).
        let request = ResetRequest::of_kind(
            kind,
            request_id,
            run_id,
            stop_id,
            tipguard_supervisor::rt::monotonic_ns(),
        );
        resets.publish(&request).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        while let Some(status) = statuses.receive().unwrap() {
            if status.reset_request_id == request_id {
                return *status;
            }
        }
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "reset never answered"
        );
    }
}

/// Red team (issue 30, finding 1): a latched NON_FINITE stop, kill -9 of the supervisor and a
/// new one: the new run started afresh, and the controller followed it at full speed (3.37 m
/// against 1.51 m). With the durable latch store the new run, on any prefix (the store is the
/// rover's, not the prefix's), starts latched for the stored stop with its number, and only
/// the operator's reset of that stop, naming the new run, releases it; the release is stored.
#[test]
fn a_latched_stop_survives_a_kill_and_a_restart() {
    let dir = TempDir::new("latch-restart");
    let policy = dir.write("policy.toml", &policy_toml(2000.0));
    let policy = policy.to_str().unwrap();
    let store = dir.latch_store();

    let first = prefix("latch-first");
    let controller = Commands::new(&first);
    let (supervisor, (_imu_endpoint, imu)) =
        start(&dir, &first, &controller, &["--policy", policy]);
    let mut samples = stream(200, false);
    for sample in &mut samples[100..105] {
        sample.values = [f32::NAN; 6];
    }
    let commands = feed(&imu, &controller, &samples);
    let stop = *commands
        .iter()
        .find(|c| c.level == Level::EmergencyStop.as_u8() && c.kind() == Some(CommandKind::Sample))
        .expect("the NaN run latches a stop");
    assert!(Cause::from_bits_truncate(stop.cause).contains(Cause::NON_FINITE));
    let stored = stored_latch(&store, true);
    assert_eq!(stored.cause, Cause::NON_FINITE, "{stored:?}");
    assert_eq!(stored.run_id, stop.run_id);
    supervisor.signal(libc::SIGKILL);
    let _ = supervisor.finish(Duration::from_secs(30));

    // Restarted on another prefix with the rover's store.
    let run = StoreRun::start(&dir, "latch-second", policy);
    let commands = run.feed(100);
    let judged = judged(&commands);
    assert_eq!(judged.len(), 100);
    for c in &judged {
        assert_eq!(c.level, Level::EmergencyStop.as_u8(), "{c:?}");
        assert_eq!(c.speed_limit(SLOW_DOWN_CEILING), 0.0, "{c:?}");
        // The stored cause, and RESTART beside it: the run was killed, not shut down.
        assert_eq!(
            Cause::from_bits_truncate(c.cause),
            Cause::NON_FINITE | Cause::RESTART,
            "{c:?}"
        );
    }
    let run_id = judged[0].run_id;
    assert_ne!(run_id, stop.run_id, "a new run");
    let status = settled(&run.statuses);
    assert_eq!(status.stop_id, stored.stop_id, "the stop keeps its number");

    // The operator's start of that stop, naming the new run (a reset is refused while the
    // interlock holds), then the stop's reset releases it, and the store says so.
    let answer = reset_stop(&run.prefix, run_id, stored.stop_id);
    assert_eq!(
        answer.reset_result(),
        Some(ResetResult::Interlocked),
        "{answer:?}"
    );
    let answer = operator_request(
        &run.prefix,
        ResetKind::Start,
        0x7e57_0002,
        run_id,
        stored.stop_id,
    );
    assert_eq!(
        answer.reset_result(),
        Some(ResetResult::Started),
        "{answer:?}"
    );
    // Two acts, as machinery standards keep them: the start lifted the restart interlock,
    // and the stop stays latched until its own reset.
    assert_eq!(answer.level, Level::EmergencyStop.as_u8(), "still latched");
    let after_start = run.feed(20);
    assert!(
        after_start
            .iter()
            .all(|c| c.speed_limit(SLOW_DOWN_CEILING) == 0.0),
        "the start released no latched stop"
    );
    let answer = operator_request(
        &run.prefix,
        ResetKind::Reset,
        0x7e57_0003,
        run_id,
        stored.stop_id,
    );
    assert_eq!(
        answer.reset_result(),
        Some(ResetResult::Accepted),
        "{answer:?}"
    );
    let released = stored_latch(&store, false);
    assert_eq!(released.stop_id, stored.stop_id);
    let err = run.shut_down();
    assert!(err.contains("restart interlock"), "the log says why: {err}");
}

/// Issue 30 item 1, the restart interlock (red first): a supervisor killed (kill -9, a
/// crash, a power cut) while the rover drove normally, restarted on the rover's store,
/// resumed at full speed: nothing told it the last run had not ended cleanly, and a stop the
/// lost run had commanded but not yet stored was gone with it. Now the store says whether
/// the run that wrote it ended cleanly; after an unclean end the new run holds the rover
/// stopped (RESTART, status `interlock` 1) at a new stop; a reset is refused, the operator's
/// start of that stop releases it; and after a clean shutdown the next start drives.
#[test]
fn a_supervisor_killed_while_driving_restarts_stopped_until_the_operators_start() {
    let dir = TempDir::new("interlock");
    let policy = dir.write("policy.toml", &policy_toml(2000.0));
    let policy = policy.to_str().unwrap();
    let _store = dir.latch_store();
    let driving = |commands: &[SafetyCommand]| {
        commands
            .iter()
            .rfind(|c| c.kind() == Some(CommandKind::Sample))
            .is_some_and(|c| c.speed_limit(SLOW_DOWN_CEILING) > 0.0)
    };

    let run = StoreRun::start(&dir, "interlock-first", policy);
    assert!(driving(&run.feed(200)), "drives");
    run.kill();

    let run = StoreRun::start(&dir, "interlock-second", policy);
    let commands = run.feed(100);
    let judged = judged(&commands);
    for c in &judged {
        assert_eq!(
            c.speed_limit(SLOW_DOWN_CEILING),
            0.0,
            "drove after a kill: {c:?}"
        );
        assert!(
            Cause::from_bits_truncate(c.cause).contains(Cause::RESTART),
            "{c:?}"
        );
    }
    let status = settled(&run.statuses);
    assert_eq!(
        status.interlock,
        Interlock::AwaitingStart as u8,
        "{status:?}"
    );
    let answer = reset_stop(&run.prefix, judged[0].run_id, status.stop_id);
    assert_eq!(
        answer.reset_result(),
        Some(ResetResult::Interlocked),
        "{answer:?}"
    );
    // A clean shutdown before the operator's start does not lift it either.
    let err = run.shut_down();
    assert!(err.contains("restart interlock"), "the log says why: {err}");

    let run = StoreRun::start(&dir, "interlock-second-again", policy);
    let commands = run.feed(100);
    assert!(
        commands
            .iter()
            .all(|c| c.speed_limit(SLOW_DOWN_CEILING) == 0.0),
        "an interlock not lifted outlives a clean shutdown"
    );
    let status = settled(&run.statuses);
    assert_eq!(status.interlock, Interlock::AwaitingStart as u8);
    let answer = operator_request(
        &run.prefix,
        ResetKind::Start,
        0x7e57_0002,
        commands[0].run_id,
        status.stop_id,
    );
    assert_eq!(
        answer.reset_result(),
        Some(ResetResult::Started),
        "{answer:?}"
    );
    assert_eq!(answer.interlock, Interlock::None as u8);
    assert!(driving(&run.feed(150)), "drives after the start");
    run.shut_down();

    // A clean shutdown: the next start is no restart after a fault.
    let run = StoreRun::start(&dir, "interlock-third", policy);
    assert!(driving(&run.feed(200)), "drives after a clean shutdown");
    run.shut_down();
}

/// A supervisor on a prefix of its own over the rover's latch store in `dir`, with the
/// controller's view of its commands, a monitor of its status and its IMU feed.
struct StoreRun {
    supervisor: Proc,
    prefix: String,
    controller: Commands,
    statuses: tipguard_ipc::Subscriber<SupervisorStatus>,
    imu: Publisher<ImuSample>,
    _endpoints: (Endpoint, Endpoint),
}

impl StoreRun {
    fn start(dir: &TempDir, name: &str, policy: &str) -> StoreRun {
        let prefix = prefix(name);
        let controller = Commands::new(&prefix);
        let monitor = Endpoint::new("test-monitor", ServiceNames::with_prefix(&prefix)).unwrap();
        let statuses = monitor.subscriber::<SupervisorStatus>().unwrap();
        let (supervisor, (imu_endpoint, imu)) =
            start(dir, &prefix, &controller, &["--policy", policy]);
        StoreRun {
            supervisor,
            prefix,
            controller,
            statuses,
            imu,
            _endpoints: (imu_endpoint, monitor),
        }
    }

    /// Feeds `n` samples of normal driving; every command received.
    fn feed(&self, n: u64) -> Vec<SafetyCommand> {
        feed(&self.imu, &self.controller, &stream(n, false))
    }

    fn kill(self) {
        self.supervisor.signal(libc::SIGKILL);
        let _ = self.supervisor.finish(Duration::from_secs(30));
    }

    /// SIGTERM, a clean exit; its stderr.
    fn shut_down(self) -> String {
        self.supervisor.signal(libc::SIGTERM);
        let (ok, _, err) = self.supervisor.finish(Duration::from_secs(30));
        assert!(ok, "stderr: {err}");
        err
    }
}

/// The commands of sample ticks.
fn judged(commands: &[SafetyCommand]) -> Vec<&SafetyCommand> {
    commands
        .iter()
        .filter(|c| c.kind() == Some(CommandKind::Sample))
        .collect()
}

/// Issue 30 item 1, the store's polarity: a store that is missing or corrupt starts the
/// supervisor stopped with LATCH_STORE, saying which file and what is wrong; the operator's
/// reset of that stop rewrites the store, and the next start reads it (no file is deleted).
#[test]
fn a_missing_or_corrupt_latch_store_starts_the_supervisor_stopped() {
    let dir = TempDir::new("latch-missing");
    let policy = dir.write("policy.toml", &policy_toml(2000.0));
    let store = dir.path().join("rover.latch");
    let store_s = store.to_str().unwrap().to_owned();
    for damage in ["missing", "corrupt"] {
        if damage == "corrupt" {
            std::fs::write(&store, "tipguard latch store 1\nstop_id 7\n").unwrap();
        }
        let prefix = prefix(&format!("latch-{damage}"));
        let controller = Commands::new(&prefix);
        let model = dir.golden_model();
        let supervisor = Proc::spawn(
            &bin("tipguard-supervisor"),
            &dir,
            &[
                "--policy-thresholds",
                "--model",
                model.to_str().unwrap(),
                "--prefix",
                &prefix,
                "--policy",
                policy.to_str().unwrap(),
                "--latch-store",
                &store_s,
            ],
        );
        let (_imu_endpoint, imu) = imu_publisher(&prefix);
        controller.until(Duration::from_secs(30), |_| true);
        let commands = feed(&imu, &controller, &stream(50, false));
        let last = commands.last().unwrap();
        assert_eq!(
            last.level,
            Level::EmergencyStop.as_u8(),
            "{damage}: {last:?}"
        );
        assert_eq!(
            Cause::from_bits_truncate(last.cause),
            Cause::LATCH_STORE,
            "{damage}"
        );
        let answer = reset_stop(&prefix, last.run_id, 1);
        assert_eq!(
            answer.reset_result(),
            Some(ResetResult::Accepted),
            "{damage}: {answer:?}"
        );
        assert_eq!(
            stored_latch(&store, false).stop_id,
            1,
            "{damage}: rewritten"
        );
        supervisor.signal(libc::SIGTERM);
        let (ok, _, err) = supervisor.finish(Duration::from_secs(30));
        assert!(ok, "stderr: {err}");
        assert!(
            err.contains(&store_s) && err.contains("LATCH_STORE"),
            "{damage}: {err}"
        );
    }
}

/// Red team (issue 30, finding 2): with `--heartbeat-ms 3600000` the supervisor slept through
/// a driver's gap (it checks the stale deadline only when it wakes), and a 1 s gap was never
/// caught. A heartbeat above half the stale deadline is refused at start, naming both.
#[test]
fn a_heartbeat_at_or_above_the_stale_deadline_is_refused() {
    let dir = TempDir::new("heartbeat-refused");
    let prefix = prefix("heartbeat-refused");
    let policy = dir.write("policy.toml", &policy_toml(1000.0));
    for heartbeat_ms in ["1000", "3600000"] {
        let supervisor = spawn_supervisor(
            &dir,
            &prefix,
            &[
                "--policy",
                policy.to_str().unwrap(),
                "--heartbeat-ms",
                heartbeat_ms,
            ],
        );
        let (ok, _, err) = supervisor.finish(Duration::from_secs(10));
        assert!(!ok, "--heartbeat-ms {heartbeat_ms} ran: {err}");
        assert!(
            err.contains("heartbeat") && err.contains("stale_after_ms"),
            "--heartbeat-ms {heartbeat_ms}: {err}"
        );
    }
}

#[test]
fn a_black_box_directory_that_cannot_be_made_refuses_the_start_naming_it() {
    let dir = TempDir::new("blackbox-refused");
    let prefix = prefix("blackbox-refused");
    let blocker = dir.path().join("a-file");
    std::fs::write(&blocker, b"not a directory").unwrap();
    let target = blocker.join("black-box");
    let supervisor = spawn_supervisor(&dir, &prefix, &["--record", target.to_str().unwrap()]);
    let (ok, _, err) = supervisor.finish(Duration::from_secs(30));
    assert!(!ok);
    assert!(err.contains("refusing to start"), "{err}");
    assert!(err.contains(target.to_str().unwrap()), "{err}");
}

/// The service manager's datagrams as they arrive on `socket`, for `within`.
fn notifications(socket: &UnixDatagram, within: Duration) -> Vec<(Instant, String)> {
    let start = Instant::now();
    let mut got = Vec::new();
    let mut buf = [0u8; 512];
    while start.elapsed() < within {
        if let Ok(n) = socket.recv(&mut buf) {
            got.push((
                Instant::now(),
                String::from_utf8_lossy(&buf[..n]).into_owned(),
            ));
        }
    }
    got
}

fn pings(got: &[(Instant, String)]) -> Vec<Instant> {
    got.iter()
        .filter(|(_, m)| m.lines().any(|l| l == "WATCHDOG=1"))
        .map(|(at, _)| *at)
        .collect()
}

/// Issue 34 item 2: under a service manager's watchdog (`NOTIFY_SOCKET`, `WATCHDOG_USEC`; here
/// a socket the test owns) the supervisor says READY=1 once it runs and pings WATCHDOG=1 from
/// its loop at least every quarter of WATCHDOG_USEC (100 ms here), without a heap allocation;
/// stopped (SIGSTOP) for 1.5 s it sends nothing, so the service manager would kill and restart
/// it; continued, it pings again; a clean shutdown says STOPPING=1.
#[test]
fn a_stalled_supervisor_stops_its_watchdog_pings() {
    let dir = TempDir::new("watchdog");
    let prefix = prefix("watchdog");
    let socket_path = dir.path().join("notify");
    let socket = UnixDatagram::bind(&socket_path).unwrap();
    socket
        .set_read_timeout(Some(Duration::from_millis(20)))
        .unwrap();
    let status_endpoint =
        Endpoint::new("test-monitor", ServiceNames::with_prefix(&prefix)).unwrap();
    let statuses = status_endpoint.subscriber::<SupervisorStatus>().unwrap();
    let policy = dir.write("policy.toml", &policy_toml(1000.0));
    let mut command = supervisor_command(&dir, &prefix, &["--policy", policy.to_str().unwrap()]);
    command
        .env("NOTIFY_SOCKET", &socket_path)
        .env("WATCHDOG_USEC", "400000");
    let supervisor = Proc::spawn_with(&mut command, &dir);

    let running = notifications(&socket, Duration::from_secs(3));
    assert!(
        running
            .iter()
            .any(|(_, m)| m.lines().any(|l| l == "READY=1")),
        "no READY=1: {running:?}\nstderr: {}",
        supervisor.stderr_text()
    );
    let before = settled(&statuses);
    let running = notifications(&socket, Duration::from_secs(1));
    let after = settled(&statuses);
    let beats = pings(&running);
    // At least every 100 ms, so 10 in the second; this VM stalls up to 120 ms at times.
    assert!(
        beats.len() >= 5,
        "{} pings in 1 s: {running:?}",
        beats.len()
    );
    assert_eq!(
        after.heap_allocs, before.heap_allocs,
        "the pings allocated on the tick thread"
    );

    supervisor.signal(libc::SIGSTOP);
    // A ping already in flight may still arrive.
    notifications(&socket, Duration::from_millis(100));
    let stalled = notifications(&socket, Duration::from_millis(1500));
    assert!(
        pings(&stalled).is_empty(),
        "a stopped supervisor pinged: {stalled:?}"
    );
    supervisor.signal(libc::SIGCONT);
    let resumed = notifications(&socket, Duration::from_secs(1));
    assert!(
        pings(&resumed).len() >= 5,
        "the pings did not resume: {resumed:?}"
    );

    supervisor.signal(libc::SIGTERM);
    let (ok, _, err) = supervisor.finish(Duration::from_secs(30));
    assert!(ok, "stderr: {err}");
    let ending = notifications(&socket, Duration::from_millis(200));
    assert!(
        ending
            .iter()
            .any(|(_, m)| m.lines().any(|l| l == "STOPPING=1")),
        "no STOPPING=1: {ending:?}"
    );
}

/// A unit that asked for a watchdog never runs without one: a NOTIFY_SOCKET that cannot be
/// reached, a WATCHDOG_USEC that is not a positive number of microseconds, or one shorter than
/// four heartbeats, refuses the start naming the variable.
#[test]
fn an_unusable_notify_socket_refuses_the_start() {
    let dir = TempDir::new("notify-refused");
    let prefix = prefix("notify-refused");
    let socket_path = dir.path().join("notify");
    let _socket = UnixDatagram::bind(&socket_path).unwrap();
    let missing = dir.path().join("no-such-socket");
    let cases: [(&std::path::Path, &str, &str); 5] = [
        (&missing, "400000", "NOTIFY_SOCKET"),
        (&socket_path, "abc", "WATCHDOG_USEC"),
        (&socket_path, "0", "WATCHDOG_USEC"),
        (&socket_path, "-5", "WATCHDOG_USEC"),
        // Shorter than four 10 ms heartbeats: a healthy loop could not keep it.
        (&socket_path, "30000", "shorter than four heartbeats"),
    ];
    for (socket, usec, named) in cases {
        let mut command = supervisor_command(&dir, &prefix, &[]);
        command
            .env("NOTIFY_SOCKET", socket)
            .env("WATCHDOG_USEC", usec);
        let supervisor = Proc::spawn_with(&mut command, &dir);
        let (ok, _, err) = supervisor.finish(Duration::from_secs(30));
        assert!(!ok, "{socket:?} {usec} ran: {err}");
        assert!(
            err.contains(named) && err.contains("refusing to start"),
            "{socket:?} {usec}: {err}"
        );
    }
}
