//! A small command-line reader for the benchmark's internal binaries (the publisher, the
//! controller and the hog the orchestrator spawns, flags with values); the orchestrator a
//! person runs, `tipguard-latency`, parses with clap.

use std::str::FromStr;

use thiserror::Error;

/// A bad command line; the message names the flag and what it wants.
#[derive(Debug, Clone, PartialEq, Eq, Error)]
pub enum ArgError {
    /// A flag without its value.
    #[error("{flag} needs a value")]
    MissingValue {
        /// The flag.
        flag: String,
    },
    /// A value that does not parse.
    #[error("{flag}: {value:?} is not {expected}")]
    Invalid {
        /// The flag.
        flag: String,
        /// The value given.
        value: String,
        /// What it must be.
        expected: &'static str,
    },
    /// An argument nobody knows.
    #[error("unknown argument {0:?}")]
    Unknown(String),
    /// A required flag was not given.
    #[error("{0} is required")]
    Required(&'static str),
}

/// What `--fifo` wants, for [`Args::value_with`] with [`fifo_priority`].
pub const FIFO: &str = "a priority (1 to 99)";

/// A SCHED_FIFO priority, 1 to 99.
pub fn fifo_priority(text: &str) -> Option<i32> {
    text.parse().ok().filter(|p| (1..=99).contains(p))
}

/// The arguments left to read.
#[derive(Debug, Clone)]
pub struct Args {
    items: std::vec::IntoIter<String>,
}

impl Args {
    /// The process's arguments without the program name.
    pub fn from_env() -> Args {
        Args::new(std::env::args().skip(1).collect())
    }

    /// These arguments.
    pub fn new(items: Vec<String>) -> Args {
        Args {
            items: items.into_iter(),
        }
    }

    /// The next argument (a flag, normally).
    #[allow(clippy::should_implement_trait)] // a reader with typed accessors, not an iterator
    pub fn next(&mut self) -> Option<String> {
        self.items.next()
    }

    /// The value after `flag`.
    ///
    /// # Errors
    /// [`ArgError::MissingValue`].
    pub fn value(&mut self, flag: &str) -> Result<String, ArgError> {
        self.items.next().ok_or_else(|| ArgError::MissingValue {
            flag: flag.to_owned(),
        })
    }

    /// The value after `flag`, read by `read` (`None`: not one); `expected` describes it for
    /// the error.
    ///
    /// # Errors
    /// [`ArgError::MissingValue`] or [`ArgError::Invalid`].
    pub fn value_with<T>(
        &mut self,
        flag: &str,
        expected: &'static str,
        read: impl Fn(&str) -> Option<T>,
    ) -> Result<T, ArgError> {
        let value = self.value(flag)?;
        read(&value).ok_or_else(|| ArgError::Invalid {
            flag: flag.to_owned(),
            value,
            expected,
        })
    }

    /// The value after `flag`, parsed; `expected` describes it for the error.
    ///
    /// # Errors
    /// [`ArgError::MissingValue`] or [`ArgError::Invalid`].
    pub fn parse<T: FromStr>(&mut self, flag: &str, expected: &'static str) -> Result<T, ArgError> {
        self.value_with(flag, expected, |v| v.parse().ok())
    }
}

/// The `main` of a benchmark tool: parse the command line (a bad one prints the error and
/// `usage`, exit 2), make SIGINT and SIGTERM set `stop`, run, and exit 0 or print the error
/// (exit 1). Every message starts with the tool's `name`.
pub fn run_tool<O, E: std::fmt::Display>(
    name: &str,
    usage: &str,
    parse: impl FnOnce(Args) -> Result<O, ArgError>,
    stop: &'static std::sync::atomic::AtomicBool,
    run: impl FnOnce(&O) -> Result<(), E>,
) -> std::process::ExitCode {
    let options = match parse(Args::from_env()) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("{name}: {e}\n\n{usage}");
            return std::process::ExitCode::from(2);
        }
    };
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
    fn values_parse_and_bad_ones_name_their_flag() {
        let mut a = Args::new(vec![
            "--rate".into(),
            "100".into(),
            "--cpu".into(),
            "x".into(),
        ]);
        assert_eq!(a.next().as_deref(), Some("--rate"));
        assert_eq!(a.parse::<u32>("--rate", "a number"), Ok(100));
        assert_eq!(a.next().as_deref(), Some("--cpu"));
        let e = a.parse::<usize>("--cpu", "a CPU number").unwrap_err();
        assert_eq!(e.to_string(), "--cpu: \"x\" is not a CPU number");
        assert_eq!(
            a.value("--model"),
            Err(ArgError::MissingValue {
                flag: "--model".into()
            })
        );
    }
}
