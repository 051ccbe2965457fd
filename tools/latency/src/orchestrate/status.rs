//! The status monitor: a thread of this process taking the supervisor's statuses (over
//! iceoryx2, or UDP for the baseline) into [`StageStats`].

use std::net::UdpSocket;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tipguard_ipc::{Endpoint, ServiceNames};
use tipguard_wire::SupervisorStatus;

use super::RunError;
use super::process::Proc;
use crate::stages::StageStats;
use crate::udp::{self, RECV_BUFFER_BYTES, Recv};

/// The status monitor: a thread of this process taking the supervisor's statuses. Dropped
/// without [`StatusMonitor::finish`] (a run that failed), it tells its thread to stop.
pub(super) struct StatusMonitor {
    stop: Arc<AtomicBool>,
    seen: Arc<AtomicBool>,
    thread: Option<JoinHandle<Result<StageStats, String>>>,
}

impl Drop for StatusMonitor {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Release);
    }
}

/// How often the monitor drains the status queue: iceoryx2 keeps 64 statuses (6.4 ms at
/// 10 kHz). A stall of this process loses some (safe overflow), so the stage figures are a
/// sample of the ticks ([`StageStats::ticks_seen`]); waking more often would take more of the
/// CPU the controller shares.
const STATUS_POLL: Duration = Duration::from_millis(5);

impl StatusMonitor {
    pub(super) fn iceoryx2(prefix: &str) -> Result<StatusMonitor, RunError> {
        let (stop, seen) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
        );
        let (ready_tx, ready_rx) = mpsc::channel();
        let names = ServiceNames::with_prefix(prefix);
        let (t_stop, t_seen) = (Arc::clone(&stop), Arc::clone(&seen));
        // iceoryx2's ports are not Send: the subscriber lives on the monitor's thread.
        let thread = std::thread::spawn(move || {
            let attach = || -> Result<_, String> {
                let endpoint =
                    Endpoint::new("latency-monitor", names).map_err(|e| e.to_string())?;
                let statuses = endpoint
                    .subscriber::<SupervisorStatus>()
                    .map_err(|e| e.to_string())?;
                Ok((endpoint, statuses))
            };
            let (_endpoint, statuses) = match attach() {
                Ok(ports) => {
                    let _ = ready_tx.send(Ok(()));
                    ports
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e.clone()));
                    return Err(e);
                }
            };
            let mut stats = StageStats::default();
            loop {
                let stopping = t_stop.load(Ordering::Acquire);
                while let Some(status) = statuses.receive().map_err(|e| e.to_string())? {
                    stats.push(&status);
                    t_seen.store(true, Ordering::Release);
                }
                if stopping {
                    return Ok(stats);
                }
                std::thread::sleep(STATUS_POLL);
            }
        });
        match ready_rx.recv() {
            Ok(Ok(())) => Ok(StatusMonitor {
                stop,
                seen,
                thread: Some(thread),
            }),
            Ok(Err(e)) => Err(RunError::Status(e)),
            Err(_) => Err(RunError::Status("the monitor thread died".to_owned())),
        }
    }

    pub(super) fn udp(socket: UdpSocket) -> StatusMonitor {
        let (stop, seen) = (
            Arc::new(AtomicBool::new(false)),
            Arc::new(AtomicBool::new(false)),
        );
        let (t_stop, t_seen) = (Arc::clone(&stop), Arc::clone(&seen));
        let thread = std::thread::spawn(move || {
            let mut stats = StageStats::default();
            let mut buffer = [0u8; RECV_BUFFER_BYTES];
            loop {
                let stopping = t_stop.load(Ordering::Acquire);
                loop {
                    match udp::try_recv::<SupervisorStatus>(&socket, &mut buffer) {
                        Ok(Recv::Message(status)) => {
                            stats.push(&status);
                            t_seen.store(true, Ordering::Release);
                        }
                        Ok(Recv::Malformed { len }) => {
                            return Err(format!("a status datagram of {len} bytes"));
                        }
                        Ok(Recv::Empty) => break,
                        Err(e) => return Err(e.to_string()),
                    }
                }
                if stopping {
                    return Ok(stats);
                }
                std::thread::sleep(STATUS_POLL);
            }
        });
        StatusMonitor {
            stop,
            seen,
            thread: Some(thread),
        }
    }

    /// Waits for the first status; fails early if `supervisor` exits.
    pub(super) fn wait_seen(
        &self,
        supervisor: &mut Proc,
        within: Duration,
    ) -> Result<(), RunError> {
        let deadline = Instant::now() + within;
        while !self.seen.load(Ordering::Acquire) {
            if !supervisor.running() {
                return Err(supervisor.exited());
            }
            if Instant::now() >= deadline {
                return Err(RunError::Timeout {
                    what: supervisor.what.clone(),
                    doing: "publish a status",
                    waited: within,
                    log: supervisor.log.clone(),
                });
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        Ok(())
    }

    pub(super) fn finish(mut self) -> Result<StageStats, RunError> {
        self.stop.store(true, Ordering::Release);
        match self.thread.take().map(JoinHandle::join) {
            Some(Ok(result)) => result.map_err(RunError::Status),
            _ => Err(RunError::Status("the monitor thread panicked".to_owned())),
        }
    }
}
