//! The service manager's notification protocol (systemd's `sd_notify`, issue 34 item 2):
//! `READY=1` once the loop runs, `WATCHDOG=1` from the loop itself, `STOPPING=1` at a clean
//! shutdown, as datagrams to the socket in `NOTIFY_SOCKET`.
//!
//! The watchdog is a second stall detector beside the controllers' permit: the pings come only
//! from the tick loop, so a stalled or hung loop stops them, and the service manager kills the
//! process after `WatchdogSec=` and restarts it into the restart interlock. The supervisor
//! pings at least every quarter of `WATCHDOG_USEC` (systemd's own advice is half; a quarter
//! leaves room for a VM stall).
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
    /// The ping interval (ns), when the service manager watches this process.
    ping_every_ns: Option<u64>,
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
        socket.set_nonblocking(true).map_err(socket_err)?;
        Ok(Notifier {
            socket,
            ping_every_ns: interval_us
                .filter(|_| ours)
                .map(|us| us.saturating_mul(1000) / 4),
            last_ping_ns: None,
            missed: 0,
        })
    }

    /// The ping interval (ns), when a watchdog watches this process.
    pub fn ping_every_ns(&self) -> Option<u64> {
        self.ping_every_ns
    }

    /// Pings the service manager didn't take (its queue was full; never waited for).
    pub fn missed(&self) -> u64 {
        self.missed
    }

    /// Says `READY=1`: the loop is about to run. Call once, after init.
    ///
    /// # Errors
    /// The socket's: the service manager did not take it.
    pub fn ready(&mut self) -> io::Result<()> {
        self.socket.send(b"READY=1").map(drop)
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
        let Some(every) = self.ping_every_ns else {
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
    fn pings_come_once_a_quarter_of_the_watchdog_interval() {
        let dir = scratch("quarter");
        let (socket, path) = listener(&dir);
        let mut n = Notifier::new(&path, Some("400000"), None, 7).unwrap();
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
