//! The raw results the processes hand to the orchestrator: arrays of u64 (little-endian).

use std::io;
use std::path::Path;

/// Writes `values` to `path`, 8 bytes each, little-endian.
///
/// # Errors
/// The OS error of writing the file.
pub fn write_u64s(path: &Path, values: &[u64]) -> io::Result<()> {
    let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(path, bytes)
}

/// Reads a file written by [`write_u64s`].
///
/// # Errors
/// The OS error, or `InvalidData` when the length is not a multiple of 8.
pub fn read_u64s(path: &Path) -> io::Result<Vec<u64>> {
    let bytes = std::fs::read(path)?;
    if !bytes.len().is_multiple_of(8) {
        return Err(io::Error::new(
            io::ErrorKind::InvalidData,
            format!(
                "{}: {} bytes is not a whole number of u64 values",
                path.display(),
                bytes.len()
            ),
        ));
    }
    Ok(bytes
        .chunks_exact(8)
        .map(|c| u64::from_le_bytes(c.try_into().expect("chunks of 8")))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_read_back() {
        let path =
            std::env::temp_dir().join(format!("tipguard-latency-{}.u64", std::process::id()));
        write_u64s(&path, &[0, 1, u64::MAX]).unwrap();
        assert_eq!(read_u64s(&path).unwrap(), vec![0, 1, u64::MAX]);
        std::fs::write(&path, [1, 2, 3]).unwrap();
        assert_eq!(
            read_u64s(&path).unwrap_err().kind(),
            io::ErrorKind::InvalidData
        );
        let _ = std::fs::remove_file(&path);
    }
}
