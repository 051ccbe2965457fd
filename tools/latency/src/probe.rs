//! The controller's side of the measurement: when the command caused by each sample arrived.

use tipguard_wire::{CommandKind, SafetyCommand};

/// Receipt times per sample sequence number, and counts of every command seen. Sized at
/// construction for the run's samples; [`Probe::record`] never allocates.
#[derive(Debug, Clone)]
pub struct Probe {
    receipts_ns: Vec<u64>,
    counts: ProbeCounts,
    last_command_seq: Option<u64>,
}

/// What a controller saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ProbeCounts {
    /// Commands received.
    pub commands: u64,
    /// Commands of [`CommandKind::Sample`] whose sample was recorded (first command per sample).
    pub samples: u64,
    /// Heartbeat commands (no new sample within the heartbeat interval).
    pub heartbeats: u64,
    /// Deadline commands (stale input past the policy's deadline).
    pub deadlines: u64,
    /// Commands before the first sample (awaiting input) and the shutdown command.
    pub other: u64,
    /// A second Sample command for one sample (none expected).
    pub duplicates: u64,
    /// Sample commands naming a sequence number beyond the run's samples.
    pub out_of_range: u64,
    /// Commands missing by their sequence numbers (a queue overflowed or a datagram was lost).
    pub command_gaps: u64,
}

impl Probe {
    /// A probe for samples `0..samples`.
    pub fn new(samples: usize) -> Probe {
        Probe {
            receipts_ns: vec![0; samples],
            counts: ProbeCounts::default(),
            last_command_seq: None,
        }
    }

    /// `command` arrived at `now_ns` (CLOCK_MONOTONIC, read right after the receive).
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    #[inline]
    pub fn record(&mut self, command: &SafetyCommand, now_ns: u64) {
        let c = &mut self.counts;
        c.commands += 1;
        if let Some(last) = self.last_command_seq
            && command.seq > last + 1
        {
            c.command_gaps += command.seq - last - 1;
        }
        self.last_command_seq = Some(command.seq);
        match command.kind() {
            Some(CommandKind::Sample) => {
                match usize::try_from(command.sample_seq)
                    .ok()
                    .and_then(|i| self.receipts_ns.get_mut(i))
                {
                    Some(slot) if *slot == 0 => {
                        // 0 marks "none": a receipt at the clock's origin is impossible.
                        *slot = now_ns.max(1);
                        c.samples += 1;
                    }
                    Some(_) => c.duplicates += 1,
                    None => c.out_of_range += 1,
                }
            }
            Some(CommandKind::Heartbeat) => c.heartbeats += 1,
            Some(CommandKind::Deadline) => c.deadlines += 1,
            _ => c.other += 1,
        }
    }

    /// Receipt time per sample (ns), 0 where no command for it arrived.
    pub fn receipts_ns(&self) -> &[u64] {
        &self.receipts_ns
    }

    /// The counts so far.
    pub fn counts(&self) -> ProbeCounts {
        self.counts
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tipguard_wire::Cause;

    fn command(seq: u64, sample_seq: u64, kind: CommandKind) -> SafetyCommand {
        SafetyCommand::stop(seq, 0, sample_seq, kind, Cause::NONE)
    }

    #[test]
    fn the_first_sample_command_per_sample_is_its_receipt() {
        let mut p = Probe::new(3);
        p.record(&command(0, 0, CommandKind::AwaitingInput), 5);
        p.record(&command(1, 0, CommandKind::Sample), 10);
        p.record(&command(2, 0, CommandKind::Heartbeat), 20);
        p.record(&command(3, 0, CommandKind::Sample), 30);
        p.record(&command(4, 2, CommandKind::Sample), 40);
        p.record(&command(5, 9, CommandKind::Sample), 50);
        assert_eq!(p.receipts_ns(), &[10, 0, 40]);
        let c = p.counts();
        assert_eq!(
            (
                c.commands,
                c.samples,
                c.heartbeats,
                c.other,
                c.duplicates,
                c.out_of_range
            ),
            (6, 2, 1, 1, 1, 1)
        );
        assert_eq!(c.command_gaps, 0);
    }

    #[test]
    fn missing_command_numbers_are_counted() {
        let mut p = Probe::new(10);
        p.record(&command(0, 0, CommandKind::Sample), 1);
        p.record(&command(4, 1, CommandKind::Sample), 2);
        assert_eq!(p.counts().command_gaps, 3);
    }
}
