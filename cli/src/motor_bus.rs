//! The simulated motor bus of a hardware-in-the-loop run: what `tipguard controller
//! --motor-bus PORT` tells the drive, one UDP datagram on loopback per command it handles and
//! per stop of its own, read by `tipguard simulate --closed-loop --hil` as the rover's
//! motors. A real rover's controller writes its motor bus (CAN, serial) instead; the
//! supervisor's wire contract (`tipguard-wire`) is not involved.
//!
//! A datagram is 24 bytes, little-endian: the command's `sample_seq` (u64), its `seq` (u64),
//! the speed scale the drive applies after it (f32), the command's level (u8), its kind (u8,
//! [`OWN_STOP`] when the controller stopped by itself: silence past its deadline), 2 zero
//! bytes.

use tipguard_wire::{CommandKind, Level};

/// Bytes in a datagram.
pub const DATAGRAM_LEN: usize = 24;

/// The kind byte of a stop the controller made by itself (no command behind it).
pub const OWN_STOP: u8 = u8::MAX;

/// What the drive was told.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotorCommand {
    /// The sample the command answered (`SafetyCommand::sample_seq`).
    pub sample_seq: u64,
    /// The command's sequence number.
    pub command_seq: u64,
    /// The speed scale applied, in [0, 1].
    pub scale: f32,
    /// The command's level as its wire byte.
    pub level: u8,
    /// The command's kind as its wire byte, or [`OWN_STOP`].
    pub kind: u8,
}

impl MotorCommand {
    /// The datagram.
    pub fn encode(&self) -> [u8; DATAGRAM_LEN] {
        let mut b = [0u8; DATAGRAM_LEN];
        b[0..8].copy_from_slice(&self.sample_seq.to_le_bytes());
        b[8..16].copy_from_slice(&self.command_seq.to_le_bytes());
        b[16..20].copy_from_slice(&self.scale.to_le_bytes());
        b[20] = self.level;
        b[21] = self.kind;
        b
    }

    /// A datagram read back; `None` for one of another length.
    pub fn decode(bytes: &[u8]) -> Option<MotorCommand> {
        let b: &[u8; DATAGRAM_LEN] = bytes.try_into().ok()?;
        let u64_at = |i: usize| u64::from_le_bytes(b[i..i + 8].try_into().unwrap_or_default());
        Some(MotorCommand {
            sample_seq: u64_at(0),
            command_seq: u64_at(8),
            scale: f32::from_le_bytes([b[16], b[17], b[18], b[19]]),
            level: b[20],
            kind: b[21],
        })
    }

    /// The command answered sample `seq`'s tick.
    pub fn answers_sample(&self, seq: u64) -> bool {
        self.kind == CommandKind::Sample as u8 && self.sample_seq == seq
    }

    /// The level, an unknown byte (and a stop of the controller's own) as EmergencyStop.
    pub fn level(&self) -> Level {
        match self.kind {
            OWN_STOP => Level::EmergencyStop,
            _ => Level::from_u8(self.level).unwrap_or(Level::EmergencyStop),
        }
    }

    /// The scale, anything that is not a number in [0, 1] as a stop.
    pub fn scale(&self) -> f32 {
        if (0.0..=1.0).contains(&self.scale) {
            self.scale
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_datagram_reads_back_as_written_and_a_short_one_is_refused() {
        let m = MotorCommand {
            sample_seq: 1234,
            command_seq: 99,
            scale: 0.5,
            level: Level::SlowDown.as_u8(),
            kind: CommandKind::Sample as u8,
        };
        let bytes = m.encode();
        assert_eq!(MotorCommand::decode(&bytes), Some(m));
        assert!(m.answers_sample(1234) && !m.answers_sample(1233));
        assert_eq!(MotorCommand::decode(&bytes[..23]), None);
    }

    #[test]
    fn an_own_stop_or_a_bad_scale_is_a_stop() {
        let own = MotorCommand {
            sample_seq: 5,
            command_seq: 0,
            scale: 1.0,
            level: Level::Nominal.as_u8(),
            kind: OWN_STOP,
        };
        assert_eq!(own.level(), Level::EmergencyStop);
        assert!(!own.answers_sample(5));
        for bad in [f32::NAN, -0.1, 1.5] {
            assert_eq!(MotorCommand { scale: bad, ..own }.scale(), 0.0);
        }
    }
}
