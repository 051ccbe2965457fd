//! One configuration end to end: the processes started in order and pinned, the run, the
//! stop, and the stamps and receipts joined.

use std::path::Path;
use std::time::Duration;

use super::process::Proc;
use super::status::StatusMonitor;
use super::view::LiveView;
use super::{Case, CaseResult, Recorded, RunError, Setup, key_values};
use crate::stats::Latencies;
use crate::{Transport, Wake, files, udp};

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".to_owned())
}

/// How long a process may take to start (load a model, create its ports) on a loaded machine.
const START_TIMEOUT: Duration = Duration::from_secs(30);
/// How long a process may take to stop.
const STOP_TIMEOUT: Duration = Duration::from_secs(15);

/// Reads back every black-box file in `dir`, streaming (a 10-minute run is millions of
/// messages).
fn read_recording(dir: &Path) -> Result<Recorded, RunError> {
    let io = |source| RunError::File {
        path: dir.to_owned(),
        source,
    };
    let mut out = Recorded::default();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let path = entry.map_err(io)?.path();
        out.files += 1;
        out.bytes += std::fs::metadata(&path).map_err(io)?.len();
        let mut messages = tipguard_blackbox::Messages::open(&path)
            .map_err(|e| RunError::Recording(e.to_string()))?;
        for message in messages.by_ref() {
            out.messages += 1;
            if let Some(n) = message.records_dropped() {
                out.dropped = out.dropped.max(n);
            }
        }
        out.damaged += usize::from(messages.stopped().is_some());
    }
    Ok(out)
}

/// Runs `case` (the `index`-th of the benchmark: names its services and files).
///
/// # Errors
/// [`RunError`] naming the process that failed and its log.
pub fn run_case(setup: &Setup, case: &Case, index: usize) -> Result<CaseResult, RunError> {
    let dir = setup.out.join(format!("{index:02}-{}", case.label()));
    fresh_dir(&dir)?;
    // A tool of the benchmark, started with its stderr in `ROLE.err` in the case's folder.
    let start = |tool: &str, role: &str, args: &[String]| {
        Proc::spawn(
            tool,
            &setup.bin_dir.join(tool),
            args,
            dir.join(format!("{role}.err")),
        )
    };
    let stamps = dir.join("stamps.u64");
    let receipts = dir.join("receipts.u64");
    let samples = case.samples();
    let other = setup.other_cpu.to_string();
    let event_fifo = setup.fifo.filter(|_| case.wake == Wake::Event);
    let fifo_args = |fifo: Option<i32>| -> Vec<String> {
        fifo.map(|p| vec!["--fifo".to_owned(), p.to_string()])
            .unwrap_or_default()
    };
    let prefix = format!("tipguard-latency-{}-{index}", std::process::id());

    let mut controller_args = vec![
        "--transport".to_owned(),
        case.transport.name().to_owned(),
        "--wake".to_owned(),
        case.wake.name().to_owned(),
        "--samples".to_owned(),
        samples.to_string(),
        "--receipts".to_owned(),
        receipts.display().to_string(),
        "--cpu".to_owned(),
        other.clone(),
    ];
    controller_args.extend(fifo_args(event_fifo));
    let mut publisher_args = vec![
        "--transport".to_owned(),
        case.transport.name().to_owned(),
        "--rate".to_owned(),
        case.rate_hz.to_string(),
        "--samples".to_owned(),
        samples.to_string(),
        "--stamps".to_owned(),
        stamps.display().to_string(),
        "--cpu".to_owned(),
        other.clone(),
    ];
    publisher_args.extend(fifo_args(setup.fifo));
    // The supervisor refuses a model trained at another IMU rate than its `--imu-rate-hz`,
    // which sizes its IMU queue; the benchmark measures latency at rates the 100 Hz model was
    // not trained at, so the iceoryx2 supervisor gets a copy that says the case's rate (the
    // UDP baseline runs at the model's own: it has no queue to size).
    let model = match case.transport {
        Transport::Iceoryx2 => model_at_rate(
            &setup.model,
            f64::from(case.rate_hz),
            &dir.join("model.json"),
        )?,
        Transport::Udp => setup.model.clone(),
    };
    let mut supervisor_args = vec![
        "--model".to_owned(),
        model.display().to_string(),
        "--policy".to_owned(),
        setup.policy.display().to_string(),
        "--cpu".to_owned(),
        setup.supervisor_cpu.to_string(),
        "--mlockall".to_owned(),
    ];
    supervisor_args.extend(fifo_args(event_fifo));

    // The live view (iceoryx2 only) is up before the supervisor, as the status monitor is.
    let view = match (case.view, case.transport) {
        (true, Transport::Iceoryx2) => Some(LiveView::start(&prefix)?),
        _ => None,
    };
    // One set of keys per case, read by the supervisor and the probe alike.
    let keys = case
        .keys
        .then(|| {
            let keys = dir.join("keys");
            tipguard_wire::auth::write_new_keys(&keys, 1)
                .map(|_| keys)
                .map_err(|e| RunError::Status(format!("keys: {e}")))
        })
        .transpose()?;
    let transport = case.transport;
    let (statuses, mut controller, mut supervisor, mut publisher, supervisor_what) = match transport
    {
        Transport::Iceoryx2 => {
            let statuses = StatusMonitor::iceoryx2(&prefix)?;
            controller_args.extend(["--prefix".to_owned(), prefix.clone()]);
            if let Some(keys) = &keys {
                controller_args.extend(["--keys".to_owned(), keys.display().to_string()]);
            }
            let mut controller = start("latency-controller", "controller", &controller_args)?;
            controller.expect_line("ready", START_TIMEOUT)?;
            publisher_args.extend(["--prefix".to_owned(), prefix.clone()]);
            let mut publisher = start("latency-publisher", "publisher", &publisher_args)?;
            publisher.expect_line("ready", START_TIMEOUT)?;
            supervisor_args.extend([
                "--prefix".to_owned(),
                prefix.clone(),
                "--imu-rate-hz".to_owned(),
                case.rate_hz.to_string(),
                "--wake".to_owned(),
                match case.wake {
                    Wake::Event => "waitset",
                    Wake::BusyPoll => "busy-poll",
                }
                .to_owned(),
            ]);
            // A fresh store per case: each case is a new rover at rest, not the last one's
            // stop.
            let store = dir.join("latch");
            tipguard_supervisor::latch::LatchFile::new(&store)
                .create_fresh()
                .map_err(|e| RunError::Status(format!("latch store: {e}")))?;
            supervisor_args.extend(["--latch-store".to_owned(), store.display().to_string()]);
            if let Some(keys) = &keys {
                supervisor_args.extend(["--keys".to_owned(), keys.display().to_string()]);
            }
            if case.record {
                supervisor_args.extend([
                    "--record".to_owned(),
                    dir.join("blackbox").display().to_string(),
                ]);
            }
            let supervisor = start("tipguard-supervisor", "supervisor", &supervisor_args)?;
            (
                statuses,
                controller,
                supervisor,
                publisher,
                "tipguard-supervisor:",
            )
        }
        Transport::Udp => {
            let socket =
                udp::bind_loopback(0).map_err(|e| RunError::Status(format!("UDP bind: {e}")))?;
            let status_port = udp::port_of(&socket).map_err(|e| RunError::Status(e.to_string()))?;
            let statuses = StatusMonitor::udp(socket);
            let mut controller = start("latency-controller", "controller", &controller_args)?;
            let line = controller.expect_line("ready port=", START_TIMEOUT)?;
            let command_port = line.trim_start_matches("ready port=").to_owned();
            supervisor_args.extend([
                "--command-port".to_owned(),
                command_port,
                "--status-port".to_owned(),
                status_port.to_string(),
                "--wake".to_owned(),
                case.wake.name().to_owned(),
            ]);
            let mut supervisor = start("latency-udp-supervisor", "supervisor", &supervisor_args)?;
            let line = supervisor.expect_line("ready port=", START_TIMEOUT)?;
            publisher_args.extend([
                "--port".to_owned(),
                line.trim_start_matches("ready port=").to_owned(),
            ]);
            let mut publisher = start("latency-publisher", "publisher", &publisher_args)?;
            publisher.expect_line("ready", START_TIMEOUT)?;
            (
                statuses,
                controller,
                supervisor,
                publisher,
                "latency-udp-supervisor:",
            )
        }
    };
    statuses.wait_seen(&mut supervisor, START_TIMEOUT)?;

    let mut hog = if case.hog {
        let seconds = case.seconds + 30.0;
        let hog = start(
            "latency-hog",
            "hog",
            &[
                "--seconds".to_owned(),
                format!("{seconds}"),
                "--cpu".to_owned(),
                other.clone(),
            ],
        )?;
        // Let it take its share of the CPU before the first sample.
        std::thread::sleep(Duration::from_millis(200));
        Some(hog)
    } else {
        None
    };

    let load_before = load_average();
    publisher.send_line("go")?;
    let run_timeout = Duration::from_secs_f64(case.seconds * 2.0 + 30.0);
    let status = publisher.wait_exit(run_timeout)?;
    publisher.succeed(status)?;
    let publisher_line = publisher.summary("publisher:")?;
    std::thread::sleep(setup.drain);

    let status = supervisor.terminate(STOP_TIMEOUT)?;
    supervisor.succeed(status)?;
    let supervisor_line = supervisor.summary(supervisor_what)?;
    let stages = statuses.finish()?;
    let viewed = view.map(LiveView::finish).transpose()?;
    let status = controller.terminate(STOP_TIMEOUT)?;
    controller.succeed(status)?;
    let controller_line = controller.summary("controller:")?;
    if let Some(hog) = hog.as_mut() {
        let _ = hog.terminate(STOP_TIMEOUT);
    }
    if case.transport == Transport::Iceoryx2 {
        tipguard_ipc::cleanup_dead_nodes();
    }

    let read = |path: &Path| {
        files::read_u64s(path).map_err(|source| RunError::File {
            path: path.to_owned(),
            source,
        })
    };
    let latencies = Latencies::from_stamps(&read(&stamps)?, &read(&receipts)?, case.period_ns());
    let recorded = case
        .record
        .then(|| read_recording(&dir.join("blackbox")))
        .transpose()?;
    Ok(CaseResult {
        case: *case,
        latencies,
        stages,
        publisher: key_values(&publisher_line),
        controller: key_values(&controller_line),
        supervisor: supervisor_line,
        load_before,
        recorded,
        viewed,
    })
}

/// Empties (or makes) a case's own folder: a case starts from nothing of an earlier run (its
/// latch store above all: the supervisor's store is never made over another, so a second run
/// of the benchmark failed every iceoryx2 case).
fn fresh_dir(dir: &std::path::Path) -> Result<(), RunError> {
    let error = |source| RunError::File {
        path: dir.to_owned(),
        source,
    };
    if dir.exists() {
        std::fs::remove_dir_all(dir).map_err(error)?;
    }
    std::fs::create_dir_all(dir).map_err(error)
}

/// Writes the model file at `model` to `out` with its `imu_rate_hz` set to `rate_hz`, sealed
/// anew (`ModelFile::to_json_string`): the supervisor refuses a model whose seal does not
/// match its content, and the rate is content.
fn model_at_rate(
    model: &std::path::Path,
    rate_hz: f64,
    out: &std::path::Path,
) -> Result<std::path::PathBuf, RunError> {
    let invalid = |path: &std::path::Path, e: String| RunError::File {
        path: path.to_owned(),
        source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
    };
    let mut file =
        tipguard_lstm_kernel::ModelFile::load(model).map_err(|e| invalid(model, e.to_string()))?;
    file.check_seal()
        .map_err(|e| invalid(model, e.to_string()))?;
    file.imu_rate_hz = Some(rate_hz);
    std::fs::write(out, file.to_json_string()).map_err(|source| RunError::File {
        path: out.to_owned(),
        source,
    })?;
    Ok(out.to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Found re-running the benchmark after issue 30's model seal: the copy of the model at
    /// the case's rate kept the shipped model's seal, so every iceoryx2 case at 1 and 10 kHz
    /// was refused by the supervisor ("its content does not match its seal"). The copy must be
    /// a sealed model that says the case's rate.
    /// Found re-running the benchmark: the second run found the first run's latch store in
    /// each case's folder and refused to make one over it, failing every iceoryx2 case.
    #[test]
    fn a_case_starts_from_an_empty_folder() {
        let dir =
            std::env::temp_dir().join(format!("tipguard-latency-case-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("latch"), "an earlier run's store").unwrap();
        fresh_dir(&dir).unwrap();
        assert!(dir.is_dir());
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn the_model_at_the_cases_rate_is_sealed_and_says_that_rate() {
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        let out = std::env::temp_dir().join(format!(
            "tipguard-latency-model-{}.json",
            std::process::id()
        ));
        model_at_rate(&root.join("models/paper_sim.json"), 1000.0, &out).unwrap();
        let model = tipguard_lstm_kernel::ModelFile::load(&out).unwrap();
        let _ = std::fs::remove_file(&out);
        assert_eq!(model.imu_rate_hz, Some(1000.0));
        model.check_seal().unwrap();
    }
}
