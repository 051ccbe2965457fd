//! The test's own side of the command path: a `SafetyCommand` subscriber beside the
//! controllers, and the bits a command carries of a decision (equal means bit for bit).

use std::time::{Duration, Instant};

use tipguard_ipc::{Endpoint, IpcWaitSet, ServiceNames, Subscriber, Waiter, WakeMode, new_waitset};
use tipguard_policies::{Decision, PolicyConfig};
use tipguard_wire::ImuSample;
use tipguard_wire::SafetyCommand;

/// A command subscriber on the services of a prefix.
pub struct Commands {
    _endpoint: Endpoint,
    /// The subscriber (for tests that drain it themselves).
    pub subscriber: Subscriber<SafetyCommand>,
    waitset: IpcWaitSet,
}

impl Commands {
    /// Subscribes to `prefix`'s command service.
    pub fn new(prefix: &str) -> Commands {
        let endpoint = Endpoint::new("test-commands", ServiceNames::with_prefix(prefix)).unwrap();
        let subscriber = endpoint.subscriber::<SafetyCommand>().unwrap();
        Commands {
            _endpoint: endpoint,
            subscriber,
            waitset: new_waitset().unwrap(),
        }
    }

    /// A listener waiter on the subscriber (for tests that drain it themselves).
    pub fn waiter(&self) -> Waiter<'_, SafetyCommand> {
        Waiter::new(WakeMode::Listener, &self.subscriber, &self.waitset).unwrap()
    }

    /// Receives commands until `done` says so and returns them all; panics after `within`.
    pub fn until(
        &self,
        within: Duration,
        mut done: impl FnMut(&SafetyCommand) -> bool,
    ) -> Vec<SafetyCommand> {
        let waiter = self.waiter();
        let start = Instant::now();
        let mut seen = Vec::new();
        loop {
            while let Some(c) = self.subscriber.receive().unwrap() {
                seen.push(*c);
                if done(&c) {
                    return seen;
                }
            }
            assert!(
                start.elapsed() < within,
                "condition not met within {within:?}; last command: {:?}",
                seen.last()
            );
            let _ = waiter.wait(Duration::from_millis(10));
        }
    }
}

/// What a `SafetyCommand` carries of a decision, as bits: equal means bit for bit.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CommandBits {
    /// The sample the decision is for.
    pub sample_seq: u64,
    /// The level.
    pub level: u8,
    /// The speed scale's bits.
    pub speed_scale: u32,
    /// The causes that raised the level.
    pub cause: u32,
    /// The cause's sequence number.
    pub cause_seq: u64,
    /// The causes active now.
    pub active: u32,
    /// The level the sources asked for.
    pub requested: u8,
}

impl CommandBits {
    /// The bits of `d`, the decision for sample `sample_seq`.
    pub fn of_decision(sample_seq: u64, d: &Decision) -> CommandBits {
        CommandBits {
            sample_seq,
            level: d.level.as_u8(),
            speed_scale: d.speed_scale.to_bits(),
            cause: d.cause.bits(),
            cause_seq: d.cause_seq,
            active: d.active.bits(),
            requested: d.requested.as_u8(),
        }
    }

    /// The bits of a command received.
    pub fn of_command(c: &SafetyCommand) -> CommandBits {
        CommandBits {
            sample_seq: c.sample_seq,
            level: c.level,
            speed_scale: c.speed_scale.to_bits(),
            cause: c.cause,
            cause_seq: c.cause_seq,
            active: c.active,
            requested: c.requested,
        }
    }
}

/// The offline decisions of `samples` (received at `received_ns`) under `config` with the
/// golden model, as command bits.
pub fn offline_bits(
    samples: &[ImuSample],
    received_ns: &[u64],
    config: &PolicyConfig,
) -> Vec<CommandBits> {
    let mut tick = tipguard_core::Tick::new(&crate::fixtures::golden_model(), config).unwrap();
    let decisions = tipguard_core::run_recorded(&mut tick, samples, received_ns);
    samples
        .iter()
        .zip(&decisions)
        .map(|(s, d)| CommandBits::of_decision(s.seq, d))
        .collect()
}
