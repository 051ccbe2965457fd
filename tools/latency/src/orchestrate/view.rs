//! The live view beside a run: `tipguard_monitor::run` (what `tipguard monitor --imu` runs)
//! on a thread of this process, which sits on the other CPU with the publisher and the
//! controller, and [`VIEWERS`] Foxglove-protocol viewers reading everything it serves, each on
//! a thread of its own. The supervisor gains three subscribers (status, command, IMU) and the
//! other CPU the monitor's and the viewers' work: the cost the issue asks to be measured.
//! Every live-view thread runs under SCHED_IDLE, as `tipguard monitor` does (the viewers
//! stand in for ground-station laptops, which would not share the rover's CPU at all).

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use tipguard_ipc::ServiceNames;
use tipguard_monitor::viewer::Viewer;
use tipguard_monitor::{Forwarded, MonitorOptions};

use super::{RunError, Viewed};

/// Viewers of a live-view case (the target: four viewers at 1 kHz).
pub const VIEWERS: usize = 4;

/// How long the monitor and its viewers may take to come up.
const START_TIMEOUT: Duration = Duration::from_secs(30);

/// A running live view. Dropped without [`LiveView::finish`] (a run that failed), it tells
/// its threads to stop.
pub(super) struct LiveView {
    /// Stops the monitor; set after the viewers have stopped (a viewer would otherwise read
    /// the server's close as a failure).
    shutdown: Arc<AtomicBool>,
    stop_viewers: Arc<AtomicBool>,
    monitor: Option<JoinHandle<Result<Forwarded, String>>>,
    viewers: Vec<JoinHandle<Result<u64, String>>>,
}

impl Drop for LiveView {
    fn drop(&mut self) {
        self.stop_viewers.store(true, Ordering::Release);
        self.shutdown.store(true, Ordering::Release);
    }
}

impl LiveView {
    /// Starts the monitor on the services of `prefix` (any free port, IMU included) and
    /// [`VIEWERS`] viewers, each subscribed to every channel before this returns.
    pub(super) fn start(prefix: &str) -> Result<LiveView, RunError> {
        let shutdown = Arc::new(AtomicBool::new(false));
        let options = MonitorOptions {
            port: 0,
            imu: true,
            ..MonitorOptions::new(ServiceNames::with_prefix(prefix))
        };
        let (port_tx, port_rx) = mpsc::channel();
        let monitor = {
            let shutdown = Arc::clone(&shutdown);
            // iceoryx2's ports are not Send: the monitor's subscribers live on its thread.
            std::thread::spawn(move || {
                // Before the server's threads start: they inherit it.
                tipguard_supervisor::rt::set_idle().map_err(|e| format!("SCHED_IDLE: {e}"))?;
                tipguard_monitor::run(&options, &shutdown, |port| {
                    let _ = port_tx.send(port);
                })
                .map_err(|e| e.to_string())
            })
        };
        let stop_viewers = Arc::new(AtomicBool::new(false));
        let mut view = LiveView {
            shutdown: Arc::clone(&shutdown),
            stop_viewers: Arc::clone(&stop_viewers),
            monitor: Some(monitor),
            viewers: Vec::new(),
        };
        let port = port_rx
            .recv_timeout(START_TIMEOUT)
            .map_err(|_| view.failed_to_start("the monitor did not start serving"))?;
        let (ready_tx, ready_rx) = mpsc::channel();
        for _ in 0..VIEWERS {
            let (stop, ready) = (Arc::clone(&stop_viewers), ready_tx.clone());
            view.viewers.push(std::thread::spawn(move || {
                if let Err(e) = tipguard_supervisor::rt::set_idle() {
                    let _ = ready.send(Err(format!("SCHED_IDLE: {e}")));
                    return Err(format!("SCHED_IDLE: {e}"));
                }
                let mut viewer = Viewer::connect("127.0.0.1", port, Duration::from_millis(50))
                    .and_then(|mut v| v.subscribe_all(3, START_TIMEOUT).map(|_| v))
                    .map_err(|e| e.to_string());
                let _ = ready.send(viewer.as_ref().map(|_| ()).map_err(Clone::clone));
                let viewer = viewer.as_mut().map_err(|e| e.clone())?;
                let mut received = 0u64;
                while !stop.load(Ordering::Acquire) {
                    if viewer.next_data().map_err(|e| e.to_string())?.is_some() {
                        received += 1;
                    }
                }
                Ok(received)
            }));
        }
        let deadline = Instant::now() + START_TIMEOUT;
        for _ in 0..VIEWERS {
            let left = deadline.saturating_duration_since(Instant::now());
            match ready_rx.recv_timeout(left) {
                Ok(Ok(())) => {}
                Ok(Err(e)) => return Err(RunError::LiveView(e)),
                Err(_) => return Err(view.failed_to_start("a viewer did not subscribe")),
            }
        }
        // Subscriptions travel to the server on its own threads: let them arrive.
        std::thread::sleep(Duration::from_millis(300));
        Ok(view)
    }

    /// Stops the viewers and the monitor; what each viewer received and what the monitor
    /// forwarded.
    pub(super) fn finish(mut self) -> Result<Viewed, RunError> {
        self.stop_viewers.store(true, Ordering::Release);
        let mut received = Vec::new();
        for viewer in self.viewers.drain(..) {
            match viewer.join() {
                Ok(Ok(n)) => received.push(n),
                Ok(Err(e)) => return Err(RunError::LiveView(e)),
                Err(_) => return Err(RunError::LiveView("a viewer panicked".to_owned())),
            }
        }
        self.shutdown.store(true, Ordering::Release);
        let forwarded = match self.monitor.take().map(JoinHandle::join) {
            Some(Ok(Ok(forwarded))) => forwarded,
            Some(Ok(Err(e))) => return Err(RunError::LiveView(e)),
            _ => return Err(RunError::LiveView("the monitor panicked".to_owned())),
        };
        Ok(Viewed {
            viewers: received.len(),
            least_received: received.iter().copied().min().unwrap_or(0),
            statuses: forwarded.statuses,
            commands: forwarded.commands,
            imu: forwarded.imu,
        })
    }

    /// The start failed: the monitor's own error if it ended with one, else `what`.
    fn failed_to_start(&mut self, what: &str) -> RunError {
        self.stop_viewers.store(true, Ordering::Release);
        self.shutdown.store(true, Ordering::Release);
        let monitor = self.monitor.take().filter(|m| m.is_finished());
        match monitor.map(JoinHandle::join) {
            Some(Ok(Err(e))) => RunError::LiveView(e),
            _ => RunError::LiveView(what.to_owned()),
        }
    }
}
