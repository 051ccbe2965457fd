//! Writing trials: CSV plus JSON sidecar, byte for byte deterministic.

use std::fs::File;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use crate::load::{LABEL_COLUMN, TRUTH_COLUMNS, sidecar_path};
use crate::trial::{IMU_AXIS_NAMES, Trial};

/// Why a trial could not be written.
#[derive(Debug, thiserror::Error)]
pub enum WriteError {
    /// A file could not be created (missing folder, permissions).
    #[error("cannot create {}: {source}", path.display())]
    Create {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: io::Error,
    },
    /// Writing to a created file failed (disk full).
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The operating system's reason.
        source: io::Error,
    },
}

impl Trial {
    /// Writes `csv_path` and its sidecar ([`sidecar_path`]: the same path with extension
    /// `json`). The folder must exist. Same trial, same bytes.
    pub fn write(&self, csv_path: impl AsRef<Path>) -> Result<(), WriteError> {
        let path = csv_path.as_ref();
        write_file(path, |w| self.write_csv(w))?;
        let json = sidecar_path(path);
        write_file(&json, |w| self.write_sidecar(w))
    }

    /// Writes the CSV part: header, then one row per sample (see the crate docs for the
    /// columns). Times are exact decimals of the ns stamps; values use the shortest
    /// spelling that reads back to the same f32.
    pub fn write_csv(&self, w: &mut impl Write) -> io::Result<()> {
        write!(w, "t")?;
        for n in IMU_AXIS_NAMES {
            write!(w, ",{n}")?;
        }
        if self.truth.is_some() {
            for n in TRUTH_COLUMNS {
                write!(w, ",{n}")?;
            }
        }
        if self.labels.is_some() {
            write!(w, ",{LABEL_COLUMN}")?;
        }
        writeln!(w)?;
        for (i, (&stamp, s)) in self.stamps_ns.iter().zip(&self.samples).enumerate() {
            write_seconds(w, stamp)?;
            for v in s {
                write!(w, ",{v}")?;
            }
            if let Some(truth) = &self.truth {
                let g = &truth[i];
                write!(
                    w,
                    ",{},{},{},{}",
                    g.roll_rad, g.pitch_rad, g.stability_margin_rad, g.slip_ratio
                )?;
            }
            if let Some(labels) = &self.labels {
                write!(w, ",{}", labels[i])?;
            }
            writeln!(w)?;
        }
        Ok(())
    }

    /// Writes the sidecar JSON (pretty-printed, with a final newline).
    pub fn write_sidecar(&self, w: &mut impl Write) -> io::Result<()> {
        serde_json::to_writer_pretty(&mut *w, &self.meta)?;
        writeln!(w)
    }
}

fn write_file(
    path: &Path,
    body: impl FnOnce(&mut BufWriter<File>) -> io::Result<()>,
) -> Result<(), WriteError> {
    let file = File::create(path).map_err(|source| WriteError::Create {
        path: path.to_owned(),
        source,
    })?;
    let mut w = BufWriter::new(file);
    body(&mut w)
        .and_then(|()| w.flush())
        .map_err(|source| WriteError::Write {
            path: path.to_owned(),
            source,
        })
}

/// `stamp_ns` as seconds, exactly: `12.34` for 12,340,000,000 ns, `0.0` for 0.
fn write_seconds(w: &mut impl Write, stamp_ns: u64) -> io::Result<()> {
    let whole = stamp_ns / 1_000_000_000;
    let mut frac = stamp_ns % 1_000_000_000;
    if frac == 0 {
        return write!(w, "{whole}.0");
    }
    let mut width = 9;
    while frac.is_multiple_of(10) {
        frac /= 10;
        width -= 1;
    }
    write!(w, "{whole}.{frac:0width$}")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn secs(ns: u64) -> String {
        let mut v = Vec::new();
        write_seconds(&mut v, ns).unwrap();
        String::from_utf8(v).unwrap()
    }

    #[test]
    fn seconds_are_written_exactly_and_briefly() {
        assert_eq!(secs(0), "0.0");
        assert_eq!(secs(10_000_000), "0.01");
        assert_eq!(secs(51_850_000_000), "51.85");
        assert_eq!(secs(1_000_000_001), "1.000000001");
        assert_eq!(secs(3_000_000_000), "3.0");
        assert_eq!(secs(2_500), "0.0000025");
    }
}
