//! `tipguard monitor`: the live view. Subscribes to the supervisor's status and commands (and
//! with `--imu` the IMU) over iceoryx2 and serves them with the Foxglove WebSocket protocol
//! ([`tipguard_monitor`]): in Foxglove, "Open connection", `ws://HOST:PORT`, then the layout
//! `tools/monitor/foxglove_layout.json`. A separate process with subscribers only: it cannot delay
//! the supervisor, and a viewer cannot reach the command path. It runs under SCHED_IDLE (every
//! thread, the WebSocket server's too), so on a busy computer it gets only the CPU time the
//! supervisor, the controllers and everything else leave: the view may lag, the rover not.

use std::sync::atomic::AtomicBool;

use tipguard_ipc::ServiceNames;
use tipguard_monitor::{MonitorError, MonitorOptions};

/// Set by SIGINT and SIGTERM.
static SHUTDOWN: AtomicBool = AtomicBool::new(false);

/// Arguments of `tipguard monitor`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Service prefix (the supervisor's `--prefix`).
    #[arg(long, default_value = "tipguard")]
    prefix: String,
    /// Address to listen on: 127.0.0.1 for this machine, 0.0.0.0 for a ground station on the
    /// network.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Port (Foxglove's default 8765; 0 for any free one).
    #[arg(long, default_value_t = 8765)]
    port: u16,
    /// Also serve every IMU sample (at the IMU rate).
    #[arg(long)]
    imu: bool,
    /// Messages queued per viewer before a slow viewer loses the oldest.
    #[arg(long, default_value_t = 1024, value_parser = clap::value_parser!(u64).range(1..=1_000_000))]
    backlog: u64,
    /// The black channel (issue 34): a directory with status.key; a status whose MAC fails
    /// is not served (counted). Commands are served as received: the monitor holds no command
    /// key (a key verifies and forges alike).
    #[arg(long, value_name = "DIR")]
    keys: Option<std::path::PathBuf>,
}

/// Serves until SIGINT or SIGTERM; prints what it forwarded.
///
/// # Errors
/// [`MonitorError`]: the port or a subscriber could not be had.
pub fn run(args: Args) -> Result<(), MonitorError> {
    crate::log_to_stderr(tracing_subscriber::filter::LevelFilter::INFO);
    tipguard_supervisor::rt::stop_on_signals(&SHUTDOWN);
    // Before the server's threads start: they inherit it.
    if let Err(error) = tipguard_supervisor::rt::set_idle() {
        eprintln!(
            "monitor: WARNING: could not lower the live view to SCHED_IDLE ({error}): it competes \
             with the command path for CPU"
        );
    }
    let options = MonitorOptions {
        host: args.host.clone(),
        port: args.port,
        imu: args.imu,
        backlog: args.backlog as usize,
        keys: args.keys.clone(),
        ..MonitorOptions::new(ServiceNames::with_prefix(&args.prefix))
    };
    let forwarded = tipguard_monitor::run(&options, &SHUTDOWN, |port| {
        println!(
            "monitor: serving ws://{}:{port} (Foxglove: Open connection; layout \
             tools/monitor/foxglove_layout.json)",
            args.host
        );
    })?;
    println!(
        "monitor: forwarded {} statuses, {} commands, {} IMU samples; {} statuses not served \
         (their MAC failed)",
        forwarded.statuses, forwarded.commands, forwarded.imu, forwarded.unauthenticated
    );
    Ok(())
}
