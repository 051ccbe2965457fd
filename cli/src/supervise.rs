//! `tipguard supervise`: the supervisor loop in this process, the very runner of the lean
//! `tipguard-supervisor` binary (the `tipguard` binary installs the same tick-thread
//! allocator), so `tipguard demo` needs no second binary built. Its flags are the lean
//! binary's ([`SupervisorArgs`]): one parser for both.

use std::sync::atomic::AtomicBool;

use tipguard_supervisor::args::SupervisorArgs;
use tipguard_supervisor::runner::{self, InitError};

/// Set by SIGINT and SIGTERM.
static SHUTDOWN: AtomicBool = AtomicBool::new(false);

/// Arguments of `tipguard supervise`: those of `tipguard-supervisor`.
#[derive(Debug, clap::Args)]
pub struct Args {
    #[command(flatten)]
    supervisor: SupervisorArgs,
}

/// Why `tipguard supervise` failed.
#[derive(Debug, thiserror::Error)]
pub enum SuperviseError {
    /// The supervisor refused to start.
    #[error("refusing to start: {0}")]
    Init(#[from] InitError),
}

/// Runs the supervisor until SIGINT or SIGTERM; prints its summary.
pub fn run(args: Args) -> Result<(), SuperviseError> {
    let options = args.supervisor.options();
    // The runner's log events (level changes, reset answers, refusals) to stderr, as the lean
    // binary prints them; the logger thread keeps them off the tick thread.
    crate::log_to_stderr(tracing_subscriber::filter::LevelFilter::INFO);
    tipguard_supervisor::rt::stop_on_signals(&SHUTDOWN);
    let summary = runner::run(&options, &SHUTDOWN)?;
    println!("supervisor: {summary}");
    Ok(())
}
