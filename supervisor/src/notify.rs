//! The service manager's notification protocol (systemd's `sd_notify`, issue 34 item 2):
//! `READY=1` once the loop runs, `WATCHDOG=1` from the loop itself, `STOPPING=1` at a clean
//! shutdown, as datagrams to the socket in `NOTIFY_SOCKET`.
//!
//! The watchdog is a second stall detector beside the controllers' permit: the pings come only
//! from the tick loop, so a stalled or hung loop stops them, and the service manager kills the
//! process after `WatchdogSec=` and restarts it into the restart interlock. The supervisor
//! pings at least every sixteenth of `WATCHDOG_USEC` (systemd's own advice is half): two pings
//! are then at most a sixteenth plus one pass of the loop (a heartbeat) apart, so a host stall
//! must last nearly the whole `WatchdogSec=` to kill a healthy supervisor. A watchdog shorter
//! than four heartbeats refuses the start: a healthy loop could not keep it.
//!
//! Fail safe: without `NOTIFY_SOCKET` there is no service manager to tell and nothing is sent;
//! with it, a socket that cannot be reached or a `WATCHDOG_USEC` that is not a positive number
//! of microseconds refuses the start, naming the variable, so a unit that asked for a watchdog
//! never runs without one. `WATCHDOG_PID`, when set, must name this process, or the watchdog is
//! another process's and this one does not ping.

use std::io;
use std::os::linux::net::SocketAddrExt;
use std::os::unix::net::{SocketAddr, UnixDatagram};

use thiserror::Error;

/// Why the notification socket cannot be used.
#[derive(Debug, Error)]
pub enum NotifyError {
    /// `NOTIFY_SOCKET` names no socket this process can send to.
    #[error("NOTIFY_SOCKET={path}: cannot reach the service manager's socket: {source}")]
    Socket {
        /// The variable's value.
        path: String,
        /// The OS error.
        source: io::Error,
    },
    /// `WATCHDOG_USEC` is not a positive number of microseconds.
    #[error("WATCHDOG_USEC={value}: not a positive number of microseconds")]
    WatchdogUsec {
        /// The variable's value.
        value: String,
    },
    /// `WATCHDOG_USEC` is too short for the loop's heartbeat.
    #[error(
        "WATCHDOG_USEC={watchdog_us}: shorter than four heartbeats ({heartbeat_us} us each): the \
         loop wakes once a heartbeat when idle and could not keep it; give WatchdogSec= at least \
         {min_ms} ms, or a shorter --heartbeat-ms"
    )]
    WatchdogTooShort {
        /// The watchdog interval, us.
        watchdog_us: u64,
        /// The heartbeat, us.
        heartbeat_us: u64,
        /// The shortest watchdog the heartbeat allows, ms.
        min_ms: u64,
    },
    /// `WATCHDOG_PID` is not a process id.
    #[error("WATCHDOG_PID={value}: not a process id")]
    WatchdogPid {
        /// The variable's value.
        value: String,
    },
}

/// The supervisor's end of the notification socket.
#[derive(Debug)]
pub struct Notifier {
    socket: UnixDatagram,
    /// `WATCHDOG_USEC` in ns, when the service manager watches this process.
    watchdog_ns: Option<u64>,
    last_ping_ns: Option<u64>,
    /// Pings the socket did not take (a full queue: never waited for).
    missed: u64,
}

impl Notifier {
    /// The notifier the environment asks for: `None` without `NOTIFY_SOCKET`.
    ///
    /// # Errors
    /// [`NotifyError`] when the socket cannot be reached or a watchdog variable is malformed.
    pub fn from_env() -> Result<Option<Notifier>, NotifyError> {
        let var = |name: &str| std::env::var_os(name).map(|v| v.to_string_lossy().into_owned());
        let Some(path) = var("NOTIFY_SOCKET") else {
            return Ok(None);
        };
        let watchdog_usec = var("WATCHDOG_USEC");
        let watchdog_pid = var("WATCHDOG_PID");
        Notifier::new(
            &path,
            watchdog_usec.as_deref(),
            watchdog_pid.as_deref(),
            std::process::id(),
        )
        .map(Some)
    }

    /// A notifier for socket `path` (a file path, or `@name` in the abstract namespace), with
    /// the watchdog variables as given and this process's id.
    ///
    /// # Errors
    /// As [`Notifier::from_env`].
    pub fn new(
        path: &str,
        watchdog_usec: Option<&str>,
        watchdog_pid: Option<&str>,
        pid: u32,
    ) -> Result<Notifier, NotifyError> {
        let interval_us = watchdog_usec
            .map(|value| match value.trim().parse::<u64>() {
                Ok(us) if us > 0 => Ok(us),
                _ => Err(NotifyError::WatchdogUsec {
                    value: value.to_owned(),
                }),
            })
            .transpose()?;
        let ours = match watchdog_pid {
            None => true,
            Some(value) => {
                value
                    .trim()
                    .parse::<u32>()
                    .map_err(|_| NotifyError::WatchdogPid {
                        value: value.to_owned(),
                    })?
                    == pid
            }
        };
        let socket_err = |source| NotifyError::Socket {
            path: path.to_owned(),
            source,
        };
        let addr = match path.strip_prefix('@') {
            Some(name) => SocketAddr::from_abstract_name(name.as_bytes()),
            None => SocketAddr::from_pathname(path),
        }
        .map_err(socket_err)?;
        let socket = UnixDatagram::unbound().map_err(socket_err)?;
        socket.connect_addr(&addr).map_err(socket_err)?;
        Ok(Notifier {
            socket,
            watchdog_ns: interval_us
                .filter(|_| ours)
                .map(|us| us.saturating_mul(1000)),
            last_ping_ns: None,
            missed: 0,
        })
    }

    /// The ping interval (ns), when a watchdog watches this process.
    pub fn ping_every_ns(&self) -> Option<u64> {
        self.watchdog_ns.map(|ns| ns / 16)
    }

    /// Refuses a watchdog shorter than four heartbeats of the loop (`heartbeat_ns`).
    ///
    /// # Errors
    /// [`NotifyError::WatchdogTooShort`].
    pub fn check_heartbeat(&self, heartbeat_ns: u64) -> Result<(), NotifyError> {
        match self.watchdog_ns {
            Some(watchdog) if watchdog < heartbeat_ns.saturating_mul(4) => {
                Err(NotifyError::WatchdogTooShort {
                    watchdog_us: watchdog / 1000,
                    heartbeat_us: heartbeat_ns / 1000,
                    min_ms: heartbeat_ns.saturating_mul(4).div_ceil(1_000_000),
                })
            }
            _ => Ok(()),
        }
    }

    /// Pings the service manager didn't take (its queue was full; never waited for).
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// Says `READY=1`: the loop is about to run. Call once, after init, before the first
    /// [`Notifier::pet`]. It waits up to a second for a busy service manager to take it (as
    /// `sd_notify` does), then the socket stops waiting for good.
    ///
    /// # Errors
    /// The socket's: the service manager did not take it within the second.
    pub fn ready(&mut self) -> io::Result<()> {
        self.socket
            .set_write_timeout(Some(std::time::Duration::from_secs(1)))?;
        self.socket.send(b"READY=1")?;
        self.socket.set_nonblocking(true)
    }

    /// Says `STOPPING=1`: a clean shutdown has begun. Best effort.
    pub fn stopping(&mut self) {
        // The process is ending either way; a lost notice costs the service manager nothing
        // but its log line.
        if self.socket.send(b"STOPPING=1").is_err() {
            self.missed += 1;
        }
    }

    /// Pings `WATCHDOG=1` when the interval has passed since the last ping, on the loop's
    /// monotonic time `now_ns`. Call it on every pass of the loop and nowhere else.
    ///
    /// # Real-time
    /// Does not allocate, lock or block: at most one non-blocking `send` of a 10-byte datagram;
    /// a full queue is counted, not waited for (the next pass tries again).
    pub fn pet(&mut self, now_ns: u64) {
        let Some(every) = self.ping_every_ns() else {
            return;
        };
        if self
            .last_ping_ns
            .is_some_and(|last| now_ns.saturating_sub(last) < every)
        {
            return;
        }
        if self.socket.send(b"WATCHDOG=1").is_ok() {
            self.last_ping_ns = Some(now_ns);
        } else {
            self.missed += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn listener(dir: &std::path::Path) -> (UnixDatagram, String) {
        let path = dir.join("notify");
        let socket = UnixDatagram::bind(&path).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        (socket, path.to_string_lossy().into_owned())
    }

    fn scratch(name: &str) -> std::path::PathBuf {
        let dir =
            std::env::temp_dir().join(format!("tipguard-notify-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    fn recv(socket: &UnixDatagram) -> Option<String> {
        let mut buf = [0u8; 64];
        socket
            .recv(&mut buf)
            .ok()
            .map(|n| String::from_utf8_lossy(&buf[..n]).into_owned())
    }

    #[test]
    fn pings_come_once_a_sixteenth_of_the_watchdog_interval() {
        let dir = scratch("sixteenth");
        let (socket, path) = listener(&dir);
        let mut n = Notifier::new(&path, Some("1600000"), None, 7).unwrap();
        assert_eq!(n.ping_every_ns(), Some(100_000_000));
        n.ready().unwrap();
        assert_eq!(recv(&socket).as_deref(), Some("READY=1"));
        n.pet(1_000_000_000);
        assert_eq!(recv(&socket).as_deref(), Some("WATCHDOG=1"));
        n.pet(1_099_999_999);
        n.pet(1_100_000_000);
        assert_eq!(recv(&socket).as_deref(), Some("WATCHDOG=1"));
        socket.set_nonblocking(true).unwrap();
        assert_eq!(recv(&socket), None, "one ping per interval");
        n.stopping();
        assert_eq!(recv(&socket).as_deref(), Some("STOPPING=1"));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn another_processs_watchdog_is_not_pinged_and_bad_variables_are_named() {
        let dir = scratch("vars");
        let (socket, path) = listener(&dir);
        let mut n = Notifier::new(&path, Some("400000"), Some("8"), 7).unwrap();
        assert_eq!(n.ping_every_ns(), None);
        n.pet(1_000_000_000);
        socket.set_nonblocking(true).unwrap();
        assert_eq!(recv(&socket), None);
        assert!(
            Notifier::new(&path, Some("400000"), Some("7"), 7)
                .unwrap()
                .ping_every_ns()
                .is_some()
        );
        for bad in ["", "0", "-1", "1.5", "abc"] {
            let e = Notifier::new(&path, Some(bad), None, 7).unwrap_err();
            assert!(e.to_string().starts_with("WATCHDOG_USEC="), "{e}");
        }
        let short = Notifier::new(&path, Some("39999"), None, 7).unwrap();
        let e = short.check_heartbeat(10_000_000).unwrap_err();
        assert!(e.to_string().contains("at least 40 ms"), "{e}");
        assert!(
            Notifier::new(&path, Some("40000"), None, 7)
                .unwrap()
                .check_heartbeat(10_000_000)
                .is_ok()
        );
        let e = Notifier::new(&path, None, Some("x"), 7).unwrap_err();
        assert!(e.to_string().starts_with("WATCHDOG_PID=x"), "{e}");
        let missing = dir.join("missing").to_string_lossy().into_owned();
        let e = Notifier::new(&missing, None, None, 7).unwrap_err();
        assert!(e.to_string().starts_with("NOTIFY_SOCKET="), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn an_abstract_socket_is_reached_by_its_at_name() {
        let name = format!("tipguard-notify-test-{}", std::process::id());
        let addr = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let socket = UnixDatagram::bind_addr(&addr).unwrap();
        socket
            .set_read_timeout(Some(Duration::from_millis(200)))
            .unwrap();
        let mut n = Notifier::new(&format!("@{name}"), None, None, 7).unwrap();
        n.ready().unwrap();
        assert_eq!(recv(&socket).as_deref(), Some("READY=1"));
    }
}
