//! Why a level was chosen: a stable table of bit flags.

use core::fmt;
use core::ops::{BitAnd, BitAndAssign, BitOr, BitOrAssign, Not};

use serde::{Deserialize, Serialize};

use crate::AXES;

/// Bit flags naming what raised a level: which axes voted, which detector, the tilt guard, each
/// sample-guard fault, stale input, tick overruns, and a refilling forecaster window.
///
/// `#[repr(transparent)]` over `u32`; the ipc crate stores [`Cause::bits`] on the wire, so the bit
/// positions below are a stable format: a bit is never moved or reused, new causes take a
/// reserved bit. Bits not in the table are reserved and always zero
/// ([`Cause::from_bits`] refuses them).
///
/// | bit | value        | constant            | raised when                                              |
/// |-----|--------------|---------------------|----------------------------------------------------------|
/// | 0   | `0x0000_0001`| `ACCEL_X`           | the accel x residual voted                                |
/// | 1   | `0x0000_0002`| `ACCEL_Y`           | the accel y residual voted                                |
/// | 2   | `0x0000_0004`| `ACCEL_Z`           | the accel z residual voted                                |
/// | 3   | `0x0000_0008`| `GYRO_X`            | the gyro x residual voted                                 |
/// | 4   | `0x0000_0010`| `GYRO_Y`            | the gyro y residual voted                                 |
/// | 5   | `0x0000_0020`| `GYRO_Z`            | the gyro z residual voted                                 |
/// | 8   | `0x0000_0100`| `MSE`               | a voting axis was over its MSE threshold                 |
/// | 9   | `0x0000_0200`| `MAE`               | a voting axis was over its MAE threshold                 |
/// | 12  | `0x0000_1000`| `TILT`              | the tilt guard's margin to the static tip angle is small |
/// | 13  | `0x0000_2000`| `STABILITY`         | the dynamic stability guard's force-angle margin is small |
/// | 16  | `0x0001_0000`| `NON_FINITE`        | a sample held NaN or Inf (rejected)                       |
/// | 17  | `0x0002_0000`| `STUCK_AXIS`        | an axis repeated one value for too many samples           |
/// | 18  | `0x0004_0000`| `SATURATED`         | a value was at the sensor's range                         |
/// | 19  | `0x0008_0000`| `SEQUENCE_GAP`      | samples were lost (sequence or time gap, or a restart)    |
/// | 20  | `0x0010_0000`| `TIME_ORDER`        | a sample went back in time or repeated one (rejected)     |
/// | 21  | `0x0020_0000`| `STALE_INPUT`       | no accepted sample for the stale deadline                 |
/// | 22  | `0x0040_0000`| `STAMP_AHEAD`       | a stamp ran ahead of the host clock's elapsed time (rejected) |
/// | 23  | `0x0080_0000`| `FOREIGN_SOURCE`    | a sample came from another publisher than the pinned IMU driver (rejected) |
/// | 24  | `0x0100_0000`| `OVERRUN`           | the supervisor's ticks overran their budget in a row      |
/// | 25  | `0x0200_0000`| `WINDOW_REFILLING`  | the forecaster window is refilling; the detector is blind|
/// | 26  | `0x0400_0000`| `IMU_RATE`          | the rate measured from the stamps is off the configured one |
/// | 27  | `0x0800_0000`| `LATCH_STORE`       | the durable latch store is missing, unreadable, corrupt or failed a write |
/// | 28  | `0x1000_0000`| `RESTART`           | the restart interlock: the last run did not end cleanly; held until the operator's start |
/// | 29  | `0x2000_0000`| `STOP_INEFFECTIVE`  | the IMU still shows motion after a stop's stopping time plus a margin |
///
/// The axis bits follow the order of the IMU sample (accel x, y, z, gyro x, y, z): bit `i` is
/// axis `i`, see [`Cause::axis`].
///
/// Serialises as its `u32` bits; deserialising refuses reserved bits.
#[derive(Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(into = "u32", try_from = "u32")]
#[repr(transparent)]
pub struct Cause(u32);

/// A `u32` with a reserved [`Cause`] bit set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error("cause bits {bits:#010x} set reserved bits {reserved:#010x}")]
pub struct ReservedCauseBits {
    /// The value read.
    pub bits: u32,
    /// Its bits outside the defined table.
    pub reserved: u32,
}

impl TryFrom<u32> for Cause {
    type Error = ReservedCauseBits;

    fn try_from(bits: u32) -> Result<Cause, ReservedCauseBits> {
        Cause::from_bits(bits).ok_or(ReservedCauseBits {
            bits,
            reserved: bits & !Cause::ALL.0,
        })
    }
}

impl Cause {
    /// No cause.
    pub const NONE: Cause = Cause(0);
    /// Accel x residual voted (bit 0).
    pub const ACCEL_X: Cause = Cause(1 << 0);
    /// Accel y residual voted (bit 1).
    pub const ACCEL_Y: Cause = Cause(1 << 1);
    /// Accel z residual voted (bit 2).
    pub const ACCEL_Z: Cause = Cause(1 << 2);
    /// Gyro x residual voted (bit 3).
    pub const GYRO_X: Cause = Cause(1 << 3);
    /// Gyro y residual voted (bit 4).
    pub const GYRO_Y: Cause = Cause(1 << 4);
    /// Gyro z residual voted (bit 5).
    pub const GYRO_Z: Cause = Cause(1 << 5);
    /// A voting axis was over its MSE threshold (bit 8).
    pub const MSE: Cause = Cause(1 << 8);
    /// A voting axis was over its MAE threshold (bit 9).
    pub const MAE: Cause = Cause(1 << 9);
    /// The tilt guard (bit 12).
    pub const TILT: Cause = Cause(1 << 12);
    /// The dynamic stability guard: the force-angle margin, inertial loads included (bit 13).
    pub const STABILITY: Cause = Cause(1 << 13);
    /// A sample held NaN or Inf and was rejected (bit 16).
    pub const NON_FINITE: Cause = Cause(1 << 16);
    /// An axis is stuck at one value (bit 17).
    pub const STUCK_AXIS: Cause = Cause(1 << 17);
    /// A value is at the sensor's range (bit 18).
    pub const SATURATED: Cause = Cause(1 << 18);
    /// Samples were lost: a sequence gap, a time gap or a sequence restart (bit 19).
    pub const SEQUENCE_GAP: Cause = Cause(1 << 19);
    /// A sample went back in time or duplicated one and was rejected (bit 20).
    pub const TIME_ORDER: Cause = Cause(1 << 20);
    /// No accepted sample for the stale deadline (bit 21).
    pub const STALE_INPUT: Cause = Cause(1 << 21);
    /// A sample's stamp is further ahead of the previous one than the host time elapsed
    /// since plus the stale deadline (a sensor clock fault: a jump, an underflowed 0 - 1, a
    /// forged stamp); rejected, never the new clock (bit 22).
    pub const STAMP_AHEAD: Cause = Cause(1 << 22);
    /// A sample came from another iceoryx2 publisher than the IMU driver the supervisor
    /// pinned at its first sample (the driver died and another process took its slot):
    /// rejected, EmergencyStop; only a supervisor restart accepts a new driver (bit 23).
    pub const FOREIGN_SOURCE: Cause = Cause(1 << 23);
    /// Consecutive tick overruns (bit 24).
    pub const OVERRUN: Cause = Cause(1 << 24);
    /// The forecaster window is refilling and the detector does not judge (bit 25).
    pub const WINDOW_REFILLING: Cause = Cause(1 << 25);
    /// The IMU's rate, measured from its stamps over about a second, is off the configured
    /// rate by more than the tolerance.
    pub const IMU_RATE: Cause = Cause(1 << 26);
    /// The durable latch store cannot be trusted: missing, unreadable, corrupt, with loose
    /// permissions, or a write failed.
    pub const LATCH_STORE: Cause = Cause(1 << 27);
    /// The restart interlock: the supervisor's last run did not end cleanly (a crash, kill,
    /// watchdog or power cut), so this one starts stopped until the operator's start
    /// (bit 28).
    pub const RESTART: Cause = Cause(1 << 28);
    /// A stop that does not bring the rover to rest: the IMU still shows motion once the stop
    /// has held for the rover's stopping time plus a margin (bit 29).
    pub const STOP_INEFFECTIVE: Cause = Cause(1 << 29);

    /// The six axis bits.
    pub const AXES_MASK: Cause = Cause(0x3F);
    /// The detector bits (`MSE | MAE`).
    pub const DETECTOR_MASK: Cause = Cause(Self::MSE.0 | Self::MAE.0);
    /// The sample fault bits (bits 16 to 20, 22, 23 and 26; stale input is the policy's own).
    pub const SAMPLE_FAULT_MASK: Cause = Cause(
        Self::NON_FINITE.0
            | Self::STUCK_AXIS.0
            | Self::SATURATED.0
            | Self::SEQUENCE_GAP.0
            | Self::TIME_ORDER.0
            | Self::STAMP_AHEAD.0
            | Self::FOREIGN_SOURCE.0
            | Self::IMU_RATE.0,
    );
    /// Every defined bit.
    pub const ALL: Cause = Cause(
        Self::AXES_MASK.0
            | Self::DETECTOR_MASK.0
            | Self::TILT.0
            | Self::STABILITY.0
            | Self::SAMPLE_FAULT_MASK.0
            | Self::STALE_INPUT.0
            | Self::OVERRUN.0
            | Self::WINDOW_REFILLING.0
            | Self::LATCH_STORE.0
            | Self::RESTART.0
            | Self::STOP_INEFFECTIVE.0,
    );

    /// Every named flag with its name, in bit order (for display and documentation).
    pub const NAMED: [(Cause, &'static str); 25] = [
        (Self::ACCEL_X, "ACCEL_X"),
        (Self::ACCEL_Y, "ACCEL_Y"),
        (Self::ACCEL_Z, "ACCEL_Z"),
        (Self::GYRO_X, "GYRO_X"),
        (Self::GYRO_Y, "GYRO_Y"),
        (Self::GYRO_Z, "GYRO_Z"),
        (Self::MSE, "MSE"),
        (Self::MAE, "MAE"),
        (Self::TILT, "TILT"),
        (Self::STABILITY, "STABILITY"),
        (Self::NON_FINITE, "NON_FINITE"),
        (Self::STUCK_AXIS, "STUCK_AXIS"),
        (Self::SATURATED, "SATURATED"),
        (Self::SEQUENCE_GAP, "SEQUENCE_GAP"),
        (Self::TIME_ORDER, "TIME_ORDER"),
        (Self::STALE_INPUT, "STALE_INPUT"),
        (Self::STAMP_AHEAD, "STAMP_AHEAD"),
        (Self::FOREIGN_SOURCE, "FOREIGN_SOURCE"),
        (Self::OVERRUN, "OVERRUN"),
        (Self::WINDOW_REFILLING, "WINDOW_REFILLING"),
        (Self::IMU_RATE, "IMU_RATE"),
        (Self::LATCH_STORE, "LATCH_STORE"),
        (Self::RESTART, "RESTART"),
        (Self::STOP_INEFFECTIVE, "STOP_INEFFECTIVE"),
        // Kept last so `NAMED` covers the detector mask too in one lookup.
        (Self::DETECTOR_MASK, "DETECTOR"),
    ];

    /// The raw wire value.
    #[inline]
    pub const fn bits(self) -> u32 {
        self.0
    }

    /// The cause of a wire value, or `None` when a reserved bit is set.
    #[inline]
    pub const fn from_bits(bits: u32) -> Option<Cause> {
        if bits & !Self::ALL.0 == 0 {
            Some(Cause(bits))
        } else {
            None
        }
    }

    /// The cause of a wire value with reserved bits dropped.
    #[inline]
    pub const fn from_bits_truncate(bits: u32) -> Cause {
        Cause(bits & Self::ALL.0)
    }

    /// The vote bit of axis `index` (0 accel x .. 5 gyro z).
    ///
    /// # Panics
    /// If `index >= AXES`.
    #[inline]
    pub const fn axis(index: usize) -> Cause {
        assert!(index < AXES, "axis index out of range");
        Cause(1 << index)
    }

    /// The axis bits of a vote mask (bit `i` = axis `i`; higher bits are ignored).
    #[inline]
    pub const fn from_axis_mask(mask: u8) -> Cause {
        Cause(mask as u32 & Self::AXES_MASK.0)
    }

    /// The axis bits as a mask (bit `i` = axis `i`).
    #[inline]
    pub const fn axis_mask(self) -> u8 {
        (self.0 & Self::AXES_MASK.0) as u8
    }

    /// True when no flag is set.
    #[inline]
    pub const fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// True when every flag of `other` is set in `self`.
    #[inline]
    pub const fn contains(self, other: Cause) -> bool {
        self.0 & other.0 == other.0
    }

    /// True when any flag of `other` is set in `self`.
    #[inline]
    pub const fn intersects(self, other: Cause) -> bool {
        self.0 & other.0 != 0
    }

    /// `self` with the flags of `other` added.
    #[inline]
    pub const fn union(self, other: Cause) -> Cause {
        Cause(self.0 | other.0)
    }

    /// `self` with the flags of `other` removed.
    #[inline]
    pub const fn without(self, other: Cause) -> Cause {
        Cause(self.0 & !other.0)
    }

    /// Add the flags of `other`.
    #[inline]
    pub fn insert(&mut self, other: Cause) {
        self.0 |= other.0;
    }
}

impl BitOr for Cause {
    type Output = Cause;
    #[inline]
    fn bitor(self, rhs: Cause) -> Cause {
        Cause(self.0 | rhs.0)
    }
}

impl BitOrAssign for Cause {
    #[inline]
    fn bitor_assign(&mut self, rhs: Cause) {
        self.0 |= rhs.0;
    }
}

impl BitAnd for Cause {
    type Output = Cause;
    #[inline]
    fn bitand(self, rhs: Cause) -> Cause {
        Cause(self.0 & rhs.0)
    }
}

impl BitAndAssign for Cause {
    #[inline]
    fn bitand_assign(&mut self, rhs: Cause) {
        self.0 &= rhs.0;
    }
}

impl Not for Cause {
    type Output = Cause;
    /// The defined flags not in `self` (reserved bits stay zero).
    #[inline]
    fn not(self) -> Cause {
        Cause(!self.0 & Self::ALL.0)
    }
}

impl From<Cause> for u32 {
    #[inline]
    fn from(cause: Cause) -> u32 {
        cause.0
    }
}

/// Writes the flag names joined by `|` (`ACCEL_X|MSE|TILT`), or `NONE`; does not allocate.
impl fmt::Display for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.is_empty() {
            return f.write_str("NONE");
        }
        let mut first = true;
        // The last entry of NAMED is a mask, not a flag: skip it.
        for (flag, name) in &Self::NAMED[..Self::NAMED.len() - 1] {
            if self.contains(*flag) {
                if !first {
                    f.write_str("|")?;
                }
                f.write_str(name)?;
                first = false;
            }
        }
        let reserved = self.0 & !Self::ALL.0;
        if reserved != 0 {
            if !first {
                f.write_str("|")?;
            }
            write!(f, "RESERVED({reserved:#x})")?;
        }
        Ok(())
    }
}

impl fmt::Debug for Cause {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "Cause({:#010x} = {self})", self.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bit_table_is_stable() {
        // Pins the wire format: change nothing here without changing the ipc layout docs.
        let expected: [(Cause, u32); 24] = [
            (Cause::ACCEL_X, 0x1),
            (Cause::ACCEL_Y, 0x2),
            (Cause::ACCEL_Z, 0x4),
            (Cause::GYRO_X, 0x8),
            (Cause::GYRO_Y, 0x10),
            (Cause::GYRO_Z, 0x20),
            (Cause::MSE, 0x100),
            (Cause::MAE, 0x200),
            (Cause::TILT, 0x1000),
            (Cause::STABILITY, 0x2000),
            (Cause::NON_FINITE, 0x1_0000),
            (Cause::STUCK_AXIS, 0x2_0000),
            (Cause::SATURATED, 0x4_0000),
            (Cause::SEQUENCE_GAP, 0x8_0000),
            (Cause::TIME_ORDER, 0x10_0000),
            (Cause::STALE_INPUT, 0x20_0000),
            (Cause::STAMP_AHEAD, 0x40_0000),
            (Cause::FOREIGN_SOURCE, 0x80_0000),
            (Cause::OVERRUN, 0x100_0000),
            (Cause::WINDOW_REFILLING, 0x200_0000),
            (Cause::IMU_RATE, 0x400_0000),
            (Cause::LATCH_STORE, 0x800_0000),
            (Cause::RESTART, 0x1000_0000),
            (Cause::STOP_INEFFECTIVE, 0x2000_0000),
        ];
        let mut all = 0;
        for (flag, bits) in expected {
            assert_eq!(flag.bits(), bits, "{flag}");
            assert_eq!(bits.count_ones(), 1);
            assert_eq!(all & bits, 0, "bits overlap");
            all |= bits;
        }
        assert_eq!(Cause::ALL.bits(), all);
    }

    #[test]
    fn axis_bits_follow_sample_order() {
        assert_eq!(Cause::axis(0), Cause::ACCEL_X);
        assert_eq!(Cause::axis(2), Cause::ACCEL_Z);
        assert_eq!(Cause::axis(3), Cause::GYRO_X);
        assert_eq!(Cause::axis(5), Cause::GYRO_Z);
        assert_eq!(
            Cause::from_axis_mask(0b10_0001),
            Cause::ACCEL_X | Cause::GYRO_Z
        );
        assert_eq!((Cause::ACCEL_Y | Cause::TILT).axis_mask(), 0b10);
    }

    #[test]
    fn reserved_bits_are_refused() {
        assert_eq!(Cause::from_bits(0x40), None);
        assert_eq!(Cause::from_bits(0x1001), Some(Cause::ACCEL_X | Cause::TILT));
        assert_eq!(Cause::from_bits_truncate(0xFFFF_FFFF), Cause::ALL);
        assert_eq!(!Cause::NONE, Cause::ALL);
    }

    #[test]
    fn display_names_flags() {
        assert_eq!(Cause::NONE.to_string(), "NONE");
        assert_eq!(
            (Cause::GYRO_Z | Cause::MSE | Cause::STALE_INPUT).to_string(),
            "GYRO_Z|MSE|STALE_INPUT"
        );
        assert_eq!(Cause(0x40 | 1).to_string(), "ACCEL_X|RESERVED(0x40)");
    }
}
