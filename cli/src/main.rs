//! `tipguard`: the project's command line.
//!
//! One module per subcommand, each owning its arguments (`Args`, a clap derive struct),
//! its error enum and its `run`. To add a subcommand: a module beside `train`, one variant
//! in [`Command`] and one arm in `main`.

use std::process::ExitCode;

use clap::{Parser, Subcommand};
use tipguard_supervisor::alloc::TickAllocator;

/// `tipguard supervise` runs the supervisor's loop in this binary: the same tick-thread
/// allocator as `tipguard-supervisor` (other threads and subcommands pass straight to the
/// system allocator).
#[global_allocator]
static ALLOCATOR: TickAllocator = TickAllocator;

mod blackbox;
mod controller;
mod convert;
mod demo;
mod evaluate;
mod flags;
mod geometry;
mod hil;
mod keys;
mod model_hash;
mod monitor;
mod motor_bus;
mod replay;
mod reset;
mod simulate;
mod supervise;
mod train;
mod tune;

/// tipguard: a real-time tip-over safety supervisor for rovers.
#[derive(Debug, Parser)]
#[command(name = "tipguard", version, about, long_about = None)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// The whole system on the shipped model and a near-tip-over trial: supervisor,
    /// controller and replay as separate processes over shared memory.
    Demo(demo::Args),
    /// Evaluate every detector over trials: lead times, false alarms, slip levels.
    Evaluate(evaluate::Args),
    /// What black-box files (`supervise --record`) hold, and what a crash cost them; with
    /// --check, reproduce the run's decisions offline, bit for bit.
    Blackbox(blackbox::Args),
    /// Convert a trial between the CSV format and MCAP (a black box reads as a trial).
    Convert(convert::Args),
    /// An example motion controller: obeys the supervisor's commands, stops on silence.
    Controller(controller::Args),
    /// Serve the supervisor's status, commands (and IMU) live to Foxglove over its WebSocket
    /// protocol.
    Monitor(monitor::Args),
    /// Publish a trial's (or a black box's) IMU samples, real time or faster, with fault
    /// injection.
    Replay(replay::Args),
    /// Ask the supervisor to release its latched emergency stop (or, with --start, to lift
    /// the restart interlock); prints its answer.
    Reset(reset::Args),
    /// A model file's seal (content SHA-256): print it and whether it holds, or write it.
    ModelHash(model_hash::Args),
    /// Write a deployment's black-channel keys (command, status, reset) into a directory.
    Keys(keys::Args),
    /// The rover's tip angles and centre of mass from tilt-table tests recorded by its IMU,
    /// and the profile that makes the tilt guard judge by them.
    Geometry(geometry::Args),
    /// Run the supervisor in this process (as the `tipguard-supervisor` binary does).
    Supervise(supervise::Args),
    /// Simulate a scenario of the rover catalogue, or the default dataset.
    Simulate(simulate::Args),
    /// Train the LSTM autoencoder on trial files and calibrate its thresholds.
    Train(train::Args),
    /// Search for the forecaster's configuration with BOHB (or Hyperband, or random
    /// search), the study in SQLite; writes the chosen model, calibrated.
    Tune(tune::Args),
}

/// Log events up to `level` to stderr: the supervisor's one set-up
/// ([`tipguard_supervisor::log::to_stderr`]).
pub fn log_to_stderr(level: tracing_subscriber::filter::LevelFilter) {
    tipguard_supervisor::log::to_stderr(level);
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Command::Controller(args) = &cli.command
        && let Err(message) = args.check()
    {
        <Cli as clap::CommandFactory>::command()
            .error(clap::error::ErrorKind::ArgumentConflict, message)
            .exit();
    }
    // iceoryx2 logs through `tracing`: every command but the two long-running services (which
    // install their own, at INFO) shows its warnings and errors on stderr.
    if !matches!(cli.command, Command::Supervise(_) | Command::Monitor(_)) {
        log_to_stderr(tracing_subscriber::filter::LevelFilter::WARN);
    }
    let result = match cli.command {
        Command::Demo(args) => demo::run(args).map_err(|e| e.to_string()),
        Command::Supervise(args) => supervise::run(args).map_err(|e| e.to_string()),
        Command::Evaluate(args) => evaluate::run(args).map_err(|e| e.to_string()),
        Command::Blackbox(args) => blackbox::run(args).map_err(|e| e.to_string()),
        Command::Controller(args) => controller::run(args).map_err(|e| e.to_string()),
        Command::Convert(args) => convert::run(args).map_err(|e| e.to_string()),
        Command::Monitor(args) => monitor::run(args).map_err(|e| e.to_string()),
        Command::Replay(args) => replay::run(args).map_err(|e| e.to_string()),
        Command::Reset(args) => reset::run(args).map_err(|e| e.to_string()),
        Command::ModelHash(args) => model_hash::run(args).map_err(|e| e.to_string()),
        Command::Keys(args) => keys::run(args).map_err(|e| e.to_string()),
        Command::Geometry(args) => geometry::run(args).map_err(|e| e.to_string()),
        Command::Simulate(args) => simulate::run(args).map_err(|e| e.to_string()),
        Command::Train(args) => train::run(args).map_err(|e| e.to_string()),
        Command::Tune(args) => tune::run(args).map_err(|e| e.to_string()),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}
