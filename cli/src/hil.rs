//! `tipguard simulate --closed-loop --hil PREFIX`: the simulated rover as its own process, in
//! a loop with the real supervisor and the real controller. Each IMU sample is published on
//! `PREFIX/imu` at its time (real-time pacing: the supervisor judges holds and deadlines on
//! its own clock), and the rover steps on when the controller's motor bus
//! ([`crate::motor_bus`]) says what it applies after that sample's command. The rover's
//! physics depend only on those speed scales, so the run is as deterministic as the
//! supervisor's decisions are; the harness checks it by re-running the same scenario and seed
//! in process, with the same tick code fed the receive times the supervisor reported in its
//! commands.

use std::net::{Ipv4Addr, UdpSocket};
use std::time::{Duration, Instant};

use tipguard_ipc::{
    Endpoint, NodeError, PublisherError, ServiceNames, Subscriber, SubscriberError,
};
use tipguard_rover_sim::Governor;
use tipguard_trials::{GroundTruth, ImuVector};
use tipguard_wire::{CommandKind, ImuSample, Level, SafetyCommand, SupervisorStatus};

use crate::motor_bus::{DATAGRAM_LEN, MotorCommand};

/// How long the rover waits for the motors' answer to a sample before it takes a stop and
/// counts the sample as unanswered.
const ANSWER_TIMEOUT: Duration = Duration::from_secs(2);

/// How long the harness waits for the controller's first datagram at start.
const START_TIMEOUT: Duration = Duration::from_secs(30);

/// The hardware-in-the-loop harness could not start.
#[derive(Debug, thiserror::Error)]
pub enum HilError {
    /// The iceoryx2 node could not be created.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The IMU publisher could not be created (another IMU driver runs on the prefix?).
    #[error(transparent)]
    Publisher(#[from] PublisherError),
    /// The command subscriber could not be created.
    #[error(transparent)]
    Subscriber(#[from] SubscriberError),
    /// The motor bus port could not be bound.
    #[error("cannot listen on the motor bus 127.0.0.1:{port}: {source}")]
    Bind {
        /// The port.
        port: u16,
        /// The OS error.
        source: std::io::Error,
    },
    /// No controller spoke on the motor bus.
    #[error(
        "no datagram on the motor bus 127.0.0.1:{port} within {START_TIMEOUT:?}: start `tipguard \
         controller --prefix PREFIX --motor-bus {port}` (and the supervisor) first"
    )]
    NoController {
        /// The port.
        port: u16,
    },
}

/// The rover's side of the loop: its IMU publisher, the motor bus it obeys, and what it saw.
pub struct HilRover {
    imu: tipguard_ipc::Publisher<ImuSample>,
    commands: Subscriber<SafetyCommand>,
    statuses: Subscriber<SupervisorStatus>,
    bus: UdpSocket,
    start: Instant,
    /// The level behind each sample's speed scale (EmergencyStop for an unanswered one).
    pub levels: Vec<Level>,
    /// The supervisor's receive time of each sample (from its command), 0 where none came.
    pub received_ns: Vec<u64>,
    /// Samples the motors did not answer within [`ANSWER_TIMEOUT`] (the rover stopped).
    pub unanswered: Vec<usize>,
    /// Samples that could not be published.
    pub publish_errors: usize,
    /// The effective policy hash in the supervisor's statuses (every one must agree), so the
    /// check can tell that the supervisor ran the policy and profile it is compared with.
    pub policy_hashes: Vec<u64>,
    /// The sample after which the supervisor first stopped on stale input (its own clock saw
    /// no sample within the deadline: a stall of this host), if it did.
    pub stale_stop_after: Option<u64>,
    /// The node behind the ports (dropped after them: fields drop in order).
    _endpoint: Endpoint,
}

impl HilRover {
    /// Connects to the supervisor's services on `prefix` and the motor bus on `port`, and
    /// waits for the controller's first datagram (it sends one per command, so it is up and
    /// hears a supervisor).
    ///
    /// # Errors
    /// [`HilError`] when a port cannot be had or no controller answers.
    pub fn connect(prefix: &str, port: u16) -> Result<HilRover, HilError> {
        let endpoint = Endpoint::new("tipguard-hil-rover", ServiceNames::with_prefix(prefix))?;
        let imu = endpoint.publisher::<ImuSample>()?;
        let commands = endpoint.subscriber::<SafetyCommand>()?;
        let statuses = endpoint.subscriber::<SupervisorStatus>()?;
        let bus = UdpSocket::bind((Ipv4Addr::LOCALHOST, port))
            .map_err(|source| HilError::Bind { port, source })?;
        let mut rover = HilRover {
            imu,
            commands,
            statuses,
            bus,
            start: Instant::now(),
            levels: Vec::new(),
            received_ns: Vec::new(),
            unanswered: Vec::new(),
            publish_errors: 0,
            policy_hashes: Vec::new(),
            stale_stop_after: None,
            _endpoint: endpoint,
        };
        let deadline = Instant::now() + START_TIMEOUT;
        if rover.next_datagram(deadline).is_none() {
            return Err(HilError::NoController { port });
        }
        rover.start = Instant::now();
        Ok(rover)
    }

    /// The next motor datagram before `deadline`, `None` at the deadline.
    fn next_datagram(&mut self, deadline: Instant) -> Option<MotorCommand> {
        let mut buf = [0u8; 64];
        loop {
            let left = deadline.checked_duration_since(Instant::now())?;
            // A zero timeout means "block forever" to the OS.
            let _ = self
                .bus
                .set_read_timeout(Some(left.max(Duration::from_millis(1))));
            match self.bus.recv(&mut buf) {
                Ok(n) if n == DATAGRAM_LEN => return MotorCommand::decode(&buf[..n]),
                // Another length is no motor datagram; a timeout or an interrupted read is
                // judged by the deadline above.
                _ => continue,
            }
        }
    }

    /// Takes the supervisor's receive times out of the commands it published, and the policy
    /// hash out of its statuses.
    fn note_receive_times(&mut self) {
        while let Ok(Some(status)) = self.statuses.receive() {
            if !self.policy_hashes.contains(&status.policy_hash) {
                self.policy_hashes.push(status.policy_hash);
            }
        }
        while let Ok(Some(command)) = self.commands.receive() {
            if command.kind == CommandKind::Sample as u8 {
                let k = command.sample_seq as usize;
                if k < self.received_ns.len() {
                    self.received_ns[k] = command.received_ns;
                }
            } else if command.kind == CommandKind::Deadline as u8 && !self.received_ns.is_empty() {
                self.stale_stop_after.get_or_insert(command.sample_seq);
            }
        }
    }
}

impl Governor for HilRover {
    fn on_sample(
        &mut self,
        index: usize,
        stamp_ns: u64,
        sample: &ImuVector,
        _truth: &GroundTruth,
    ) -> f32 {
        // Real time: the sample leaves when the IMU would have measured it.
        let due = self.start + Duration::from_nanos(stamp_ns);
        if let Some(wait) = due.checked_duration_since(Instant::now()) {
            std::thread::sleep(wait);
        }
        self.received_ns.push(0);
        let message = ImuSample {
            seq: index as u64,
            stamp_ns,
            values: *sample,
        };
        if self.imu.publish(&message).is_err() {
            self.publish_errors += 1;
        }
        let deadline = Instant::now() + ANSWER_TIMEOUT;
        let answer = loop {
            match self.next_datagram(deadline) {
                Some(m) if m.answers_sample(index as u64) => break Some(m),
                Some(_) => continue,
                None => break None,
            }
        };
        self.note_receive_times();
        match answer {
            Some(m) => {
                self.levels.push(m.level());
                m.scale()
            }
            None => {
                self.unanswered.push(index);
                self.levels.push(Level::EmergencyStop);
                0.0
            }
        }
    }
}
