//! The UDP baseline's wire format: the messages' own `#[repr(C)]` bytes (their layout is
//! documented in `wire/include/tipguard.h`), one message per datagram, host byte order. The
//! same bytes iceoryx2 moves through shared memory, copied through the kernel instead.

use tipguard_wire::{ImuSample, SafetyCommand, SupervisorStatus};

/// A message that travels as its raw bytes.
///
/// # Safety
/// Implementors are `#[repr(C)]`, have no padding bytes (every byte of the value is
/// initialised), and every bit pattern of `size_of::<Self>()` bytes is a valid value (only
/// integers, floats and arrays of them).
pub unsafe trait Wire: Copy {
    /// Size on the wire (bytes): the type's size.
    const SIZE: usize = core::mem::size_of::<Self>();
}

// The sizes of the documented layouts, field by field (no padding): 40 and 96 bytes.
const _: () = assert!(core::mem::size_of::<ImuSample>() == 8 + 8 + 6 * 4);
const _: () = assert!(core::mem::size_of::<SafetyCommand>() == 6 * 8 + 6 * 4 + 8 + 16);

// SAFETY: repr(C), u64 seq, u64 stamp_ns, [f32; 6]: 40 bytes, no padding, any bits valid.
unsafe impl Wire for ImuSample {}
// SAFETY: repr(C), six u64, six 32-bit fields, eight u8 (the last three `reserved`), a
// 16-byte MAC: 96 bytes, no padding; `level`, `kind` and `stop_profile` are plain u8 (decoded
// with fallbacks), so any bits are valid.
unsafe impl Wire for SafetyCommand {}
// SAFETY: repr(C), only u64, f32, u32 and u8 fields and arrays; the layout has no implicit
// padding (every gap is a named `reserved` field: include/tipguard.h gives each offset and
// wire/tests/layout.rs checks them); any bits are valid.
unsafe impl Wire for SupervisorStatus {}

/// The bytes of `message`.
///
/// # Real-time
/// Does not allocate, lock or block.
#[inline]
pub fn as_bytes<T: Wire>(message: &T) -> &[u8] {
    // SAFETY: `T: Wire` has no padding, so all `T::SIZE` bytes behind the reference are
    // initialised; the slice borrows `message`.
    unsafe { core::slice::from_raw_parts((message as *const T).cast::<u8>(), T::SIZE) }
}

/// The message in `bytes`, `None` unless `bytes` is exactly one message long.
///
/// # Real-time
/// Does not allocate, lock or block.
#[inline]
pub fn from_bytes<T: Wire>(bytes: &[u8]) -> Option<T> {
    if bytes.len() != T::SIZE {
        return None;
    }
    // SAFETY: `bytes` holds `T::SIZE` initialised bytes, any pattern of which is a valid `T`
    // (`T: Wire`); `read_unaligned` copes with the buffer's alignment.
    Some(unsafe { core::ptr::read_unaligned(bytes.as_ptr().cast::<T>()) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use tipguard_wire::Cause;
    use tipguard_wire::CommandKind;

    #[test]
    fn every_message_reads_back_from_its_bytes() {
        let sample = ImuSample::new(7, 123_456_789, [0.1, -0.2, 9.81], [0.01, 0.02, -0.03]);
        assert_eq!(from_bytes::<ImuSample>(as_bytes(&sample)), Some(sample));
        let command = SafetyCommand::stop(3, 99, 7, CommandKind::Sample, Cause::TILT);
        assert_eq!(
            from_bytes::<SafetyCommand>(as_bytes(&command)),
            Some(command)
        );
        let status = SupervisorStatus {
            ticks: 42,
            stage_ns: [1, 2, 3, 4, 5],
            ..SupervisorStatus::default()
        };
        assert_eq!(
            from_bytes::<SupervisorStatus>(as_bytes(&status)),
            Some(status)
        );
    }

    #[test]
    fn a_datagram_of_another_length_is_refused() {
        let sample = ImuSample::new(1, 2, [0.0; 3], [0.0; 3]);
        let bytes = as_bytes(&sample);
        assert_eq!(from_bytes::<ImuSample>(&bytes[..39]), None);
        assert_eq!(from_bytes::<SafetyCommand>(bytes), None);
    }
}
