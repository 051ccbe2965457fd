//! `tipguard-supervisor`: the lean real-time supervisor process. See `--help`; the flags are
//! [`SupervisorArgs`], shared with `tipguard supervise`.

use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use clap::Parser;
use tipguard_supervisor::alloc::TickAllocator;
use tipguard_supervisor::args::SupervisorArgs;
use tipguard_supervisor::runner;

#[global_allocator]
static ALLOCATOR: TickAllocator = TickAllocator;

/// Set by SIGINT and SIGTERM.
static SHUTDOWN: AtomicBool = AtomicBool::new(false);

/// `tipguard-supervisor`: watches the IMU, commands the motion controllers. Stops on SIGINT or
/// SIGTERM, publishing a final EmergencyStop. Exit code 2: a usage error, or refused to start.
#[derive(Debug, Parser)]
#[command(name = "tipguard-supervisor", version)]
struct Cli {
    #[command(flatten)]
    args: SupervisorArgs,
}

fn main() -> ExitCode {
    let options = Cli::parse().args.options();
    tipguard_supervisor::log::to_stderr(tracing_subscriber::filter::LevelFilter::INFO);
    tipguard_supervisor::rt::stop_on_signals(&SHUTDOWN);
    if std::env::var_os("TIPGUARD_TRACE_HEAP").is_some_and(|v| v == "1") {
        tipguard_supervisor::alloc::trace_heap(true);
    }
    match runner::run(&options, &SHUTDOWN) {
        Ok(summary) => {
            println!("tipguard-supervisor: {summary}");
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("tipguard-supervisor: refusing to start: {error}");
            ExitCode::from(2)
        }
    }
}
