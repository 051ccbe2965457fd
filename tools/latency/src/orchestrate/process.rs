//! A benchmark process: started with its stderr in a log file and its stdout lines on a
//! channel, told to go or stop on its stdin, stopped with SIGTERM; killed and reaped on drop,
//! whatever happened.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, ExitStatus, Stdio};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError};
use std::time::{Duration, Instant};

use super::RunError;

/// A child process; killed and reaped on drop, whatever happened.
pub(super) struct Proc {
    pub(super) what: String,
    child: Child,
    stdin: Option<ChildStdin>,
    lines: Receiver<String>,
    pub(super) log: PathBuf,
}

impl Proc {
    pub(super) fn spawn(
        what: &str,
        program: &Path,
        args: &[String],
        log: PathBuf,
    ) -> Result<Proc, RunError> {
        let stderr = std::fs::File::create(&log).map_err(|source| RunError::File {
            path: log.clone(),
            source,
        })?;
        let mut child = Command::new(program)
            .args(args)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(stderr)
            .spawn()
            .map_err(|source| RunError::Spawn {
                what: what.to_owned(),
                path: program.to_owned(),
                source,
            })?;
        let stdin = child.stdin.take();
        let (tx, lines) = mpsc::channel();
        if let Some(stdout) = child.stdout.take() {
            std::thread::spawn(move || {
                for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                    if tx.send(line).is_err() {
                        return;
                    }
                }
            });
        }
        Ok(Proc {
            what: what.to_owned(),
            child,
            stdin,
            lines,
            log,
        })
    }

    pub(super) fn tail(&self) -> String {
        let text = std::fs::read_to_string(&self.log).unwrap_or_default();
        let lines: Vec<&str> = text.lines().collect();
        lines[lines.len().saturating_sub(12)..].join("\n")
    }

    pub(super) fn exited(&mut self) -> RunError {
        let status = match self.child.try_wait() {
            Ok(Some(s)) => s.to_string(),
            _ => "stdout closed".to_owned(),
        };
        RunError::Exited {
            what: self.what.clone(),
            status,
            log: self.log.clone(),
            tail: self.tail(),
        }
    }

    /// The first stdout line starting with `prefix`.
    pub(super) fn expect_line(
        &mut self,
        prefix: &str,
        within: Duration,
    ) -> Result<String, RunError> {
        let deadline = Instant::now() + within;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.starts_with(prefix) => return Ok(line),
                Ok(_) => {}
                Err(RecvTimeoutError::Timeout) => {
                    return Err(RunError::Timeout {
                        what: self.what.clone(),
                        doing: "report ready",
                        waited: within,
                        log: self.log.clone(),
                    });
                }
                Err(RecvTimeoutError::Disconnected) => {
                    std::thread::sleep(Duration::from_millis(50));
                    return Err(self.exited());
                }
            }
        }
    }

    pub(super) fn send_line(&mut self, line: &str) -> Result<(), RunError> {
        let sent = self
            .stdin
            .as_mut()
            .map(|stdin| writeln!(stdin, "{line}").and_then(|()| stdin.flush()));
        match sent {
            Some(Ok(())) => Ok(()),
            _ => Err(self.exited()),
        }
    }

    pub(super) fn running(&mut self) -> bool {
        matches!(self.child.try_wait(), Ok(None))
    }

    pub(super) fn wait_exit(&mut self, within: Duration) -> Result<ExitStatus, RunError> {
        let deadline = Instant::now() + within;
        loop {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Ok(status);
            }
            if Instant::now() >= deadline {
                return Err(RunError::Timeout {
                    what: self.what.clone(),
                    doing: "exit",
                    waited: within,
                    log: self.log.clone(),
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    /// SIGTERM, then the exit within `within` (SIGKILL after it).
    pub(super) fn terminate(&mut self, within: Duration) -> Result<ExitStatus, RunError> {
        if self.running() {
            // SAFETY: kill with the pid of our own child, not yet reaped, and a valid signal.
            unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        }
        self.wait_exit(within)
    }

    /// Waits for an exit that must succeed.
    pub(super) fn succeed(&mut self, status: ExitStatus) -> Result<(), RunError> {
        if status.success() {
            Ok(())
        } else {
            Err(self.exited())
        }
    }

    /// After the exit: the stdout lines not read yet.
    pub(super) fn remaining_lines(&mut self) -> Vec<String> {
        let mut out = Vec::new();
        loop {
            match self.lines.recv_timeout(Duration::from_secs(2)) {
                Ok(line) => out.push(line),
                Err(_) => return out,
            }
        }
    }

    pub(super) fn summary(&mut self, prefix: &str) -> Result<String, RunError> {
        self.remaining_lines()
            .into_iter()
            .rev()
            .find(|l| l.starts_with(prefix))
            .ok_or_else(|| RunError::Summary {
                what: self.what.clone(),
                detail: format!("no line starting with {prefix:?}"),
            })
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        if self.running() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}
