//! Windows to a file, for the PyTorch peer benchmark (`benches/peers/train_peer.py`), so both
//! sides train on identical data.
//!
//! Format `tipguard-windows/1`, little-endian: the 16-byte magic `TIPGUARD-WIN-V1\0`, then
//! `u32` input_len, output_len, features, then `u64` window counts of train, validation
//! and test, then `f32` arrays: train inputs, train targets, validation inputs, validation
//! targets, test inputs, test targets (each `n x len x features`, row-major).

use std::io::Write;
use std::path::Path;

use crate::data::WindowSet;

/// The file's first 16 bytes.
pub const MAGIC: &[u8; 16] = b"TIPGUARD-WIN-V1\0";

/// Writes the three window sets (same spec) to `path`.
pub fn write_windows(
    path: &Path,
    train: &WindowSet,
    validation: &WindowSet,
    test: &WindowSet,
) -> std::io::Result<()> {
    let mut out = std::io::BufWriter::new(std::fs::File::create(path)?);
    out.write_all(MAGIC)?;
    for v in [train.spec.input_len, train.spec.output_len, train.features] {
        out.write_all(&(v as u32).to_le_bytes())?;
    }
    for s in [train, validation, test] {
        out.write_all(&(s.len() as u64).to_le_bytes())?;
    }
    for s in [train, validation, test] {
        for xs in [&s.inputs, &s.targets] {
            for x in xs.iter() {
                out.write_all(&x.to_le_bytes())?;
            }
        }
    }
    out.flush()
}
