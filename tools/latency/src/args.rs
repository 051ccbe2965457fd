//! The command lines of the benchmark's binaries, all on clap: the value readers they share
//! (each error says what the flag wants) and [`run_tool`], the `main` of the internal binaries
//! the orchestrator spawns (the publisher, the controller and the hog).

use crate::{Transport, Wake};

/// What `--fifo` wants.
pub const FIFO: &str = "a priority (1 to 99)";

/// A SCHED_FIFO priority, 1 to 99 (`--fifo`).
///
/// # Errors
/// [`FIFO`], what the flag wants.
pub fn fifo(text: &str) -> Result<i32, String> {
    text.parse()
        .ok()
        .filter(|p| (1..=99).contains(p))
        .ok_or_else(|| FIFO.to_owned())
}

/// A length of time within (0, 3600] s (`--seconds`).
///
/// # Errors
/// What the flag wants.
pub fn seconds(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(v) if v > 0.0 && v <= 3600.0 => Ok(v),
        _ => Err("a length in s within (0, 3600]".to_owned()),
    }
}

/// `iceoryx2` or `udp` (`--transport`).
///
/// # Errors
/// What the flag wants.
pub fn transport(text: &str) -> Result<Transport, String> {
    Transport::parse(text).ok_or_else(|| "iceoryx2 or udp".to_owned())
}

/// `event` or `busy-poll` (`--wake`).
///
/// # Errors
/// What the flag wants.
pub fn wake(text: &str) -> Result<Wake, String> {
    Wake::parse(text).ok_or_else(|| "event or busy-poll".to_owned())
}

/// The `main` of a benchmark tool: parse the command line with clap (a bad one prints clap's
/// error and usage, exit 2), make SIGINT and SIGTERM set `stop`, run, and exit 0 or print the
/// error (exit 1), starting with the tool's `name`.
pub fn run_tool<O: clap::Parser, E: std::fmt::Display>(
    name: &str,
    stop: &'static std::sync::atomic::AtomicBool,
    run: impl FnOnce(&O) -> Result<(), E>,
) -> std::process::ExitCode {
    let options = O::parse();
    tipguard_supervisor::rt::stop_on_signals(stop);
    match run(&options) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{name}: {e}");
            std::process::ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_parse_and_bad_ones_say_what_the_flag_wants() {
        assert_eq!(fifo("80"), Ok(80));
        assert_eq!(fifo("0").unwrap_err(), FIFO);
        assert_eq!(fifo("x").unwrap_err(), FIFO);
        assert_eq!(seconds("2.5"), Ok(2.5));
        assert!(seconds("0").is_err() && seconds("3601").is_err() && seconds("NaN").is_err());
        assert_eq!(transport("udp"), Ok(Transport::Udp));
        assert_eq!(wake("busy-poll"), Ok(Wake::BusyPoll));
        assert_eq!(wake("poll").unwrap_err(), "event or busy-poll");
    }
}
