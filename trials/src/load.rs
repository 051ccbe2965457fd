//! Loading trials: the project's CSV + JSON sidecar, and the BorealTC layout.
//!
//! Both layouts go through one parser; they differ only in the names of their columns
//! ([`Layout`]). Columns are found by header name, in any order; columns the layout does not
//! know are ignored, so files may carry extra data.

use std::fmt;
use std::io::{self, BufReader, Read};
use std::path::{Path, PathBuf};

use tipguard_fileio::{CappedFile, MIB, ReadFileError};

use crate::label::Label;
use crate::meta::{FORMAT_TAG, TrialMeta, TrialSource};
use crate::trial::{GroundTruth, IMU_AXES, IMU_AXIS_NAMES, ImuVector, Trial};

/// The largest trial CSV the loaders read: 1 GiB, some 10 hours of 100 Hz samples with ground
/// truth (about 100 bytes a row), beyond any recorded trial; a bigger file is refused before a
/// byte is parsed.
pub const TRIAL_CSV_MAX_BYTES: u64 = 1024 * MIB;
/// The largest JSON sidecar read: 16 MiB (a sidecar is a few kB of metadata).
pub const SIDECAR_MAX_BYTES: u64 = 16 * MIB;

/// Which column names a CSV file uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Layout {
    /// The project's own trial format: `t,ax,ay,az,gx,gy,gz` plus optional ground truth
    /// (`roll,pitch,stability_margin,slip_ratio`, all four or none) and `label`.
    /// See the crate docs, section "Trial format".
    Tipguard,
    /// BorealTC IMU files: `time,wx,wy,wz,ax,ay,az` (s, rad/s, m/s^2); no labels.
    BorealTc,
}

impl Layout {
    /// Name of the time column (seconds).
    pub const fn time_column(self) -> &'static str {
        match self {
            Layout::Tipguard => "t",
            Layout::BorealTc => "time",
        }
    }

    /// Names of the six IMU columns, in [`ImuVector`] order (`ax, ay, az, gx, gy, gz`).
    pub const fn imu_columns(self) -> [&'static str; IMU_AXES] {
        match self {
            Layout::Tipguard => IMU_AXIS_NAMES,
            Layout::BorealTc => ["ax", "ay", "az", "wx", "wy", "wz"],
        }
    }

    /// Guesses the layout from a header: `t` and `gx` mean [`Layout::Tipguard`], `time` and
    /// `wx` mean [`Layout::BorealTc`].
    pub fn detect<'a>(header: impl IntoIterator<Item = &'a str>) -> Option<Layout> {
        let names: Vec<&str> = header.into_iter().map(str::trim).collect();
        let has = |n: &str| names.contains(&n);
        if has("t") && has("gx") {
            Some(Layout::Tipguard)
        } else if has("time") && has("wx") {
            Some(Layout::BorealTc)
        } else {
            None
        }
    }
}

/// Ground-truth column names of [`Layout::Tipguard`], in [`GroundTruth`] field order
/// (rad, rad, rad, dimensionless).
pub const TRUTH_COLUMNS: [&str; 4] = ["roll", "pitch", "stability_margin", "slip_ratio"];

/// Label column name of [`Layout::Tipguard`].
pub const LABEL_COLUMN: &str = "label";

/// A cell of a CSV file: file, 1-based line, 1-based column and the column's header name.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Cell {
    /// The file.
    pub path: PathBuf,
    /// 1-based line number (the header is line 1).
    pub line: u64,
    /// 1-based column number.
    pub column: usize,
    /// The column's header name.
    pub name: String,
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "{}:{}:{} (column `{}`)",
            self.path.display(),
            self.line,
            self.column,
            self.name
        )
    }
}

/// Why a trial could not be loaded. Every bad-input case names the file, and where a cell is
/// at fault, its line and column.
#[derive(Debug, thiserror::Error)]
pub enum LoadError {
    /// A folder of trials could not be listed.
    #[error("cannot list folder {}: {source}", path.display())]
    ReadDir {
        /// The folder.
        path: PathBuf,
        /// The operating system's reason.
        source: io::Error,
    },
    /// The CSV file could not be opened, is not a regular file (a FIFO, a device), or is
    /// larger than [`TRIAL_CSV_MAX_BYTES`].
    #[error("cannot read trial file: {source}")]
    Open {
        /// The file.
        path: PathBuf,
        /// Why (the message names the path).
        source: ReadFileError,
    },
    /// Reading failed below the CSV level (I/O error, invalid UTF-8).
    #[error("cannot read {}:{line}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// 1-based line where reading stopped.
        line: u64,
        /// The reader's reason.
        source: csv::Error,
    },
    /// The file has no header line.
    #[error("{} is empty: expected a header line", path.display())]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The header does not match any known layout (only when the layout is detected).
    #[error("{}:1: header {header:?} is neither the tipguard trial layout (t,ax,..,gz) nor BorealTC (time,wx,..,az)", path.display())]
    UnknownLayout {
        /// The file.
        path: PathBuf,
        /// The header found.
        header: Vec<String>,
    },
    /// A required column is missing from the header.
    #[error("{}:1: missing column `{column}` (header is {header:?})", path.display())]
    MissingColumn {
        /// The file.
        path: PathBuf,
        /// The missing column's name.
        column: String,
        /// The header found.
        header: Vec<String>,
    },
    /// A known column name appears twice in the header.
    #[error("{}:1: column `{column}` appears twice, in columns {first} and {second}", path.display())]
    DuplicateColumn {
        /// The file.
        path: PathBuf,
        /// The repeated name.
        column: String,
        /// 1-based column of its first occurrence.
        first: usize,
        /// 1-based column of its second occurrence.
        second: usize,
    },
    /// A row has a different number of fields from the header.
    #[error("{}:{line}: expected {expected} fields as in the header, found {found}", path.display())]
    FieldCount {
        /// The file.
        path: PathBuf,
        /// 1-based line of the row.
        line: u64,
        /// Fields in the header.
        expected: u64,
        /// Fields in the row.
        found: u64,
    },
    /// A cell that should hold a number does not parse as one.
    #[error("{at}: malformed number {text:?}")]
    MalformedNumber {
        /// Where.
        at: Cell,
        /// The text found.
        text: String,
    },
    /// A cell holds NaN or an infinity.
    #[error("{at}: {text:?} is not a finite number")]
    NonFinite {
        /// Where.
        at: Cell,
        /// The text found.
        text: String,
    },
    /// The time column holds a negative time or one too large for u64 nanoseconds.
    #[error("{at}: time {text:?} is out of range (0 to 1.8e10 s)")]
    TimeOutOfRange {
        /// Where.
        at: Cell,
        /// The text found.
        text: String,
    },
    /// Two consecutive rows have the same time.
    #[error("{at}: time {stamp_ns} ns is duplicated from the previous row")]
    DuplicatedTime {
        /// Where (the second of the two rows).
        at: Cell,
        /// The repeated stamp, in ns.
        stamp_ns: u64,
    },
    /// A row's time is before the previous row's.
    #[error("{at}: time {found_ns} ns goes back from the previous row's {previous_ns} ns")]
    TimeWentBackwards {
        /// Where.
        at: Cell,
        /// The previous row's stamp, in ns.
        previous_ns: u64,
        /// This row's stamp, in ns.
        found_ns: u64,
    },
    /// A label cell holds none of the four label spellings.
    #[error("{at}: unknown label {text:?}; expected normal, slip, tip_over_risk or tipped_over")]
    UnknownLabel {
        /// Where.
        at: Cell,
        /// The text found.
        text: String,
    },
    /// The file holds fewer than two samples, so it has no sample rate.
    #[error("{} has {found} sample rows; a trial needs at least 2", path.display())]
    TooFewSamples {
        /// The file.
        path: PathBuf,
        /// Rows found.
        found: usize,
    },
    /// The JSON sidecar exists but cannot be read (not a regular file, larger than
    /// [`SIDECAR_MAX_BYTES`], an I/O error).
    #[error("cannot read sidecar: {source}")]
    SidecarRead {
        /// The sidecar file.
        path: PathBuf,
        /// Why (the message names the path).
        source: ReadFileError,
    },
    /// The JSON sidecar is not valid JSON or lacks a required field.
    #[error("{}:{line}:{column}: bad sidecar: {message}", path.display())]
    SidecarParse {
        /// The sidecar file.
        path: PathBuf,
        /// 1-based line.
        line: usize,
        /// 1-based column.
        column: usize,
        /// serde_json's description.
        message: String,
    },
    /// The sidecar's `format` is not this crate's.
    #[error("{}: sidecar format is {found:?}, expected {expected:?}", path.display())]
    SidecarFormat {
        /// The sidecar file.
        path: PathBuf,
        /// [`FORMAT_TAG`].
        expected: &'static str,
        /// What the file says.
        found: String,
    },
}

/// The sidecar path of a trial CSV: the same path with the extension `json`.
pub fn sidecar_path(csv_path: &Path) -> PathBuf {
    csv_path.with_extension("json")
}

impl Trial {
    /// Loads a trial in the project's format: `csv_path` and, if it exists, its sidecar
    /// ([`sidecar_path`]). Without a sidecar the metadata is [`TrialMeta::named`] after the
    /// file stem.
    pub fn load(csv_path: impl AsRef<Path>) -> Result<Trial, LoadError> {
        let path = csv_path.as_ref();
        let meta = match read_sidecar(&sidecar_path(path))? {
            Some(m) => m,
            None => TrialMeta::named(file_stem(path)),
        };
        let file = open_csv(path)?;
        Trial::read_csv(BufReader::new(file), path, Some(Layout::Tipguard), meta)
    }

    /// Loads one BorealTC IMU file (`time,wx,wy,wz,ax,ay,az`, columns found by name).
    /// The name is `<TERRAIN>/<stem>` taken from the path, the source is recorded.
    pub fn load_borealtc(csv_path: impl AsRef<Path>) -> Result<Trial, LoadError> {
        let path = csv_path.as_ref();
        let terrain = path
            .parent()
            .and_then(Path::file_name)
            .map(|s| s.to_string_lossy().into_owned());
        let name = match &terrain {
            Some(t) => format!("{t}/{}", file_stem(path)),
            None => file_stem(path),
        };
        let mut meta = TrialMeta::named(name);
        meta.source = TrialSource::Recorded;
        meta.terrain = terrain.map(|t| serde_json::json!({ "class": t }));
        meta.notes = Some(
            "BorealTC (LaRocque et al. 2024, CC0 1.0), Clearpath Husky A200; normal driving only"
                .to_owned(),
        );
        let file = open_csv(path)?;
        Trial::read_csv(BufReader::new(file), path, Some(Layout::BorealTc), meta)
    }

    /// Loads either layout, detected from the header ([`Layout::detect`]); the project's
    /// layout takes its sidecar as [`Trial::load`] does.
    pub fn load_any(csv_path: impl AsRef<Path>) -> Result<Trial, LoadError> {
        let path = csv_path.as_ref();
        let file = open_csv(path)?;
        let mut reader = csv_reader(BufReader::new(file));
        let header = read_header(&mut reader, path)?;
        match Layout::detect(header.iter()) {
            Some(Layout::Tipguard) => Trial::load(path),
            Some(Layout::BorealTc) => Trial::load_borealtc(path),
            None => Err(LoadError::UnknownLayout {
                path: path.to_owned(),
                header: header.iter().map(str::to_owned).collect(),
            }),
        }
    }

    /// Parses CSV text from any reader. `path` is used in error messages only; `layout`
    /// `None` detects it from the header. The sidecar is not read: `meta` is used as is.
    pub fn read_csv(
        reader: impl Read,
        path: &Path,
        layout: Option<Layout>,
        meta: TrialMeta,
    ) -> Result<Trial, LoadError> {
        let mut reader = csv_reader(reader);
        let header = read_header(&mut reader, path)?;
        let layout = match layout.or_else(|| Layout::detect(header.iter())) {
            Some(l) => l,
            None => {
                return Err(LoadError::UnknownLayout {
                    path: path.to_owned(),
                    header: header.iter().map(str::to_owned).collect(),
                });
            }
        };
        let columns = Columns::find(&header, layout, path)?;
        parse_rows(reader, path, &header, &columns, meta)
    }
}

/// Every `*.csv` file directly in `dir`, sorted by path (a dataset split folder such as
/// `dataset/train`).
pub fn csv_files(dir: impl AsRef<Path>) -> io::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for f in std::fs::read_dir(dir)? {
        let f = f?.path();
        if f.is_file() && f.extension().is_some_and(|e| e == "csv") {
            files.push(f);
        }
    }
    files.sort();
    Ok(files)
}

impl Trial {
    /// Loads every trial in a folder ([`csv_files`]), each with [`Trial::load_any`], in path
    /// order; the first failure stops the load.
    pub fn load_folder(dir: impl AsRef<Path>) -> Result<Vec<Trial>, LoadError> {
        let dir = dir.as_ref();
        let files = csv_files(dir).map_err(|source| LoadError::ReadDir {
            path: dir.to_owned(),
            source,
        })?;
        files.iter().map(Trial::load_any).collect()
    }
}

/// Every BorealTC IMU file under `root` (`<root>/<TERRAIN>/*.csv`), sorted by path.
pub fn borealtc_files(root: impl AsRef<Path>) -> io::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for terrain in std::fs::read_dir(root)? {
        let terrain = terrain?.path();
        if !terrain.is_dir() {
            continue;
        }
        for f in std::fs::read_dir(&terrain)? {
            let f = f?.path();
            if f.extension().is_some_and(|e| e == "csv") {
                files.push(f);
            }
        }
    }
    files.sort();
    Ok(files)
}

/// Opens a trial CSV: a regular file (FIFOs and devices refused without blocking) of at most
/// [`TRIAL_CSV_MAX_BYTES`], read through a reader that fails past the cap.
fn open_csv(path: &Path) -> Result<CappedFile, LoadError> {
    tipguard_fileio::open_regular(path, TRIAL_CSV_MAX_BYTES).map_err(|source| LoadError::Open {
        path: path.to_owned(),
        source,
    })
}

fn file_stem(path: &Path) -> String {
    path.file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "trial".to_owned())
}

fn read_sidecar(path: &Path) -> Result<Option<TrialMeta>, LoadError> {
    let text = match tipguard_fileio::read_to_string(path, SIDECAR_MAX_BYTES) {
        Ok(t) => t,
        Err(ReadFileError::Open { source, .. }) if source.kind() == io::ErrorKind::NotFound => {
            return Ok(None);
        }
        Err(source) => {
            return Err(LoadError::SidecarRead {
                path: path.to_owned(),
                source,
            });
        }
    };
    let meta: TrialMeta = serde_json::from_str(&text).map_err(|e| LoadError::SidecarParse {
        path: path.to_owned(),
        line: e.line(),
        column: e.column(),
        message: e.to_string(),
    })?;
    if meta.format != FORMAT_TAG {
        return Err(LoadError::SidecarFormat {
            path: path.to_owned(),
            expected: FORMAT_TAG,
            found: meta.format,
        });
    }
    Ok(Some(meta))
}

fn csv_reader<R: Read>(reader: R) -> csv::Reader<R> {
    csv::ReaderBuilder::new()
        .has_headers(true)
        .trim(csv::Trim::All)
        .flexible(false)
        .from_reader(reader)
}

fn read_header<R: Read>(
    reader: &mut csv::Reader<R>,
    path: &Path,
) -> Result<csv::StringRecord, LoadError> {
    let header = reader
        .headers()
        .map_err(|source| LoadError::Read {
            path: path.to_owned(),
            line: 1,
            source,
        })?
        .clone();
    if header.is_empty() || (header.len() == 1 && header[0].is_empty()) {
        return Err(LoadError::Empty {
            path: path.to_owned(),
        });
    }
    Ok(header)
}

/// 0-based indices of the columns a layout needs, found in a header.
struct Columns {
    time: usize,
    imu: [usize; IMU_AXES],
    truth: Option<[usize; 4]>,
    label: Option<usize>,
}

impl Columns {
    fn find(header: &csv::StringRecord, layout: Layout, path: &Path) -> Result<Columns, LoadError> {
        let find = |name: &str| -> Result<Option<usize>, LoadError> {
            let mut hits = header.iter().enumerate().filter(|(_, h)| *h == name);
            let first = hits.next().map(|(i, _)| i);
            if let (Some(first), Some((second, _))) = (first, hits.next()) {
                return Err(LoadError::DuplicateColumn {
                    path: path.to_owned(),
                    column: name.to_owned(),
                    first: first + 1,
                    second: second + 1,
                });
            }
            Ok(first)
        };
        let missing = |name: &str| LoadError::MissingColumn {
            path: path.to_owned(),
            column: name.to_owned(),
            header: header.iter().map(str::to_owned).collect(),
        };
        let require = |name: &str| find(name)?.ok_or_else(|| missing(name));
        let time = require(layout.time_column())?;
        let mut imu = [0; IMU_AXES];
        for (slot, name) in imu.iter_mut().zip(layout.imu_columns()) {
            *slot = require(name)?;
        }
        let (truth, label) = match layout {
            Layout::BorealTc => (None, None),
            Layout::Tipguard => {
                let found: Vec<Option<usize>> = TRUTH_COLUMNS
                    .iter()
                    .map(|n| find(n))
                    .collect::<Result<_, _>>()?;
                let truth = if found.iter().all(Option::is_none) {
                    None
                } else {
                    // Ground truth is all four columns or none: a partial set is a mistake.
                    let mut idx = [0; 4];
                    for (k, f) in found.iter().enumerate() {
                        idx[k] = f.ok_or_else(|| missing(TRUTH_COLUMNS[k]))?;
                    }
                    Some(idx)
                };
                (truth, find(LABEL_COLUMN)?)
            }
        };
        Ok(Columns {
            time,
            imu,
            truth,
            label,
        })
    }
}

fn parse_rows<R: Read>(
    mut reader: csv::Reader<R>,
    path: &Path,
    header: &csv::StringRecord,
    columns: &Columns,
    meta: TrialMeta,
) -> Result<Trial, LoadError> {
    let cell = |line: u64, col: usize| Cell {
        path: path.to_owned(),
        line,
        column: col + 1,
        name: header[col].to_owned(),
    };
    let mut stamps_ns: Vec<u64> = Vec::new();
    let mut samples: Vec<ImuVector> = Vec::new();
    let mut labels: Option<Vec<Label>> = columns.label.map(|_| Vec::new());
    let mut truth: Option<Vec<GroundTruth>> = columns.truth.map(|_| Vec::new());
    let mut record = csv::StringRecord::new();
    loop {
        match reader.read_record(&mut record) {
            Ok(true) => {}
            Ok(false) => break,
            Err(source) => return Err(map_csv_error(source, path)),
        }
        let line = record.position().map_or(0, |p| p.line());
        let number = |col: usize| -> Result<f32, LoadError> {
            let text = &record[col];
            match text.parse::<f32>() {
                Ok(v) if v.is_finite() => Ok(v),
                Ok(_) => Err(LoadError::NonFinite {
                    at: cell(line, col),
                    text: text.to_owned(),
                }),
                Err(_) => Err(LoadError::MalformedNumber {
                    at: cell(line, col),
                    text: text.to_owned(),
                }),
            }
        };

        let text = &record[columns.time];
        let stamp = parse_seconds_ns(text).map_err(|e| {
            let (at, text) = (cell(line, columns.time), text.to_owned());
            match e {
                TimeParseError::Malformed => LoadError::MalformedNumber { at, text },
                TimeParseError::NonFinite => LoadError::NonFinite { at, text },
                TimeParseError::OutOfRange => LoadError::TimeOutOfRange { at, text },
            }
        })?;
        if let Some(&previous_ns) = stamps_ns.last() {
            if stamp == previous_ns {
                return Err(LoadError::DuplicatedTime {
                    at: cell(line, columns.time),
                    stamp_ns: stamp,
                });
            }
            if stamp < previous_ns {
                return Err(LoadError::TimeWentBackwards {
                    at: cell(line, columns.time),
                    previous_ns,
                    found_ns: stamp,
                });
            }
        }

        let mut s = [0.0f32; IMU_AXES];
        for (v, &col) in s.iter_mut().zip(&columns.imu) {
            *v = number(col)?;
        }
        if let (Some(idx), Some(truth)) = (&columns.truth, truth.as_mut()) {
            truth.push(GroundTruth {
                roll_rad: number(idx[0])?,
                pitch_rad: number(idx[1])?,
                stability_margin_rad: number(idx[2])?,
                slip_ratio: number(idx[3])?,
            });
        }
        if let (Some(col), Some(labels)) = (columns.label, labels.as_mut()) {
            let text = &record[col];
            let l = text.parse::<Label>().map_err(|_| LoadError::UnknownLabel {
                at: cell(line, col),
                text: text.to_owned(),
            })?;
            labels.push(l);
        }
        stamps_ns.push(stamp);
        samples.push(s);
    }
    if stamps_ns.len() < 2 {
        return Err(LoadError::TooFewSamples {
            path: path.to_owned(),
            found: stamps_ns.len(),
        });
    }
    // Every invariant of `Trial` was checked above, cell by cell, with its location.
    Ok(Trial {
        meta,
        stamps_ns,
        samples,
        labels,
        truth,
    })
}

fn map_csv_error(source: csv::Error, path: &Path) -> LoadError {
    if let csv::ErrorKind::UnequalLengths {
        pos,
        expected_len,
        len,
    } = source.kind()
    {
        return LoadError::FieldCount {
            path: path.to_owned(),
            line: pos.as_ref().map_or(0, |p| p.line()),
            expected: *expected_len,
            found: *len,
        };
    }
    if let csv::ErrorKind::Io(e) = source.kind()
        && let Some(cap_bytes) = tipguard_fileio::is_cap_exceeded(e)
    {
        // The file grew past the cap while it was read.
        return LoadError::Open {
            path: path.to_owned(),
            source: ReadFileError::TooLarge {
                path: path.to_owned(),
                cap_bytes,
            },
        };
    }
    let line = source.position().map_or(0, |p| p.line());
    LoadError::Read {
        path: path.to_owned(),
        line,
        source,
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TimeParseError {
    Malformed,
    NonFinite,
    OutOfRange,
}

/// Parses a time in seconds into nanoseconds.
///
/// Plain decimals (`12.345`) are converted exactly, rounding half up past the ninth
/// fractional digit, so that written stamps read back bit for bit; other spellings that Rust
/// parses as f64 (`1e-2`) go through f64 and are rounded to the nearest ns.
fn parse_seconds_ns(text: &str) -> Result<u64, TimeParseError> {
    let value: f64 = text.parse().map_err(|_| TimeParseError::Malformed)?;
    if !value.is_finite() {
        return Err(TimeParseError::NonFinite);
    }
    if value < 0.0 {
        return Err(TimeParseError::OutOfRange);
    }
    let digits = text.strip_prefix('+').unwrap_or(text);
    let (int, frac) = digits.split_once('.').unwrap_or((digits, ""));
    let plain = !(int.is_empty() && frac.is_empty())
        && int.bytes().all(|b| b.is_ascii_digit())
        && frac.bytes().all(|b| b.is_ascii_digit());
    if !plain {
        let ns = (value * 1e9).round();
        return if ns < u64::MAX as f64 {
            Ok(ns as u64)
        } else {
            Err(TimeParseError::OutOfRange)
        };
    }
    let mut whole: u64 = 0;
    for b in int.bytes() {
        whole = whole
            .checked_mul(10)
            .and_then(|w| w.checked_add(u64::from(b - b'0')))
            .ok_or(TimeParseError::OutOfRange)?;
    }
    let mut nanos: u64 = 0;
    let fb = frac.as_bytes();
    for k in 0..9 {
        nanos = nanos * 10 + fb.get(k).map_or(0, |b| u64::from(b - b'0'));
    }
    if fb.get(9).is_some_and(|&b| b >= b'5') {
        nanos += 1;
    }
    whole
        .checked_mul(1_000_000_000)
        .and_then(|w| w.checked_add(nanos))
        .ok_or(TimeParseError::OutOfRange)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plain_decimal_seconds_convert_exactly() {
        assert_eq!(parse_seconds_ns("0"), Ok(0));
        assert_eq!(parse_seconds_ns("0.01"), Ok(10_000_000));
        assert_eq!(parse_seconds_ns("51.85"), Ok(51_850_000_000));
        assert_eq!(parse_seconds_ns("+1.000000001"), Ok(1_000_000_001));
        assert_eq!(parse_seconds_ns(".5"), Ok(500_000_000));
        assert_eq!(parse_seconds_ns("3."), Ok(3_000_000_000));
        // Rounding past the ninth digit.
        assert_eq!(parse_seconds_ns("0.0000000015"), Ok(2));
        assert_eq!(parse_seconds_ns("0.0000000014999"), Ok(1));
    }

    #[test]
    fn exponent_spellings_go_through_f64() {
        assert_eq!(parse_seconds_ns("1e-2"), Ok(10_000_000));
        assert_eq!(parse_seconds_ns("2.5E1"), Ok(25_000_000_000));
    }

    #[test]
    fn bad_times_are_classified() {
        assert_eq!(parse_seconds_ns(""), Err(TimeParseError::Malformed));
        assert_eq!(parse_seconds_ns("."), Err(TimeParseError::Malformed));
        assert_eq!(parse_seconds_ns("1.2.3"), Err(TimeParseError::Malformed));
        assert_eq!(parse_seconds_ns("NaN"), Err(TimeParseError::NonFinite));
        assert_eq!(parse_seconds_ns("inf"), Err(TimeParseError::NonFinite));
        assert_eq!(parse_seconds_ns("-0.01"), Err(TimeParseError::OutOfRange));
        assert_eq!(
            parse_seconds_ns("99999999999999999999"),
            Err(TimeParseError::OutOfRange)
        );
    }

    #[test]
    fn layout_is_detected_from_the_header() {
        assert_eq!(
            Layout::detect("t,ax,ay,az,gx,gy,gz".split(',')),
            Some(Layout::Tipguard)
        );
        assert_eq!(
            Layout::detect("time,wx,wy,wz,ax,ay,az".split(',')),
            Some(Layout::BorealTc)
        );
        assert_eq!(Layout::detect("a,b".split(',')), None);
    }
}
