//! Trials for tipguard: the trial file format, its loader and writer, the BorealTC loader,
//! labels, and the events derived from them.
//!
//! # Overview
//! - [`Trial`]: one run in memory. Stamps as `u64` ns ([`Trial::stamps_ns`]), IMU samples as
//!   [`ImuVector`] = `[f32; 6]` in the project-wide order **ax, ay, az, gx, gy, gz**
//!   (specific force in m/s^2, body rates in rad/s, body frame x forward, y left, z up),
//!   optional [`Label`]s and optional [`GroundTruth`] per sample, and the sidecar
//!   [`TrialMeta`]. Its invariants (two samples or more, strictly increasing stamps, equal
//!   lengths, finite values) hold for every `Trial` value.
//! - Loading: [`Trial::load`] (project format + sidecar), [`Trial::load_borealtc`],
//!   [`Trial::load_any`] (layout from the header), [`Trial::read_csv`] (any reader),
//!   [`Trial::load_folder`] (a dataset split folder), [`borealtc_files`], [`csv_files`]. Failures are [`LoadError`]s naming file, line and column.
//! - Writing: [`Trial::write`] (CSV + sidecar), [`Trial::write_csv`]; same trial, same bytes.
//! - [`SampleRate`]: the rate detected from the stamps (median interval, gaps).
//! - [`Events`]: risk onsets, point of no return, tipped, slip intervals, from the labels.
//! - [`WindowSpec`] / [`Trial::windows`]: (input, output) windows for forecasting, as in the
//!   paper (input 25, output 5, step 10); [`AxisStats`]: per-axis mean and standard
//!   deviation (of normal samples) for normalisation.
//!
//! ```no_run
//! use tipguard_trials::{Events, Trial};
//! let trial = Trial::load("trials/near_tip_over_descent_s1.csv")?;
//! println!("{} samples at {:.1} Hz", trial.len(), trial.sample_rate().hz());
//! if let Some(events) = Events::from_trial(&trial) {
//!     println!("risk onsets: {:?}", events.risk_onsets);
//! }
//! # Ok::<(), tipguard_trials::LoadError>(())
//! ```
//!
//! # Trial format (`tipguard-trial/1`)
//! A trial is two files with one stem: `<stem>.csv` (the samples) and `<stem>.json` (the
//! sidecar, optional when loading, always written).
//!
//! ## CSV
//! UTF-8, comma-separated, one header line, then one row per sample. Columns are found by
//! header name, in any order; unknown columns are ignored; a known name may appear once.
//! Whitespace around cells is trimmed.
//!
//! | column | unit | required | meaning |
//! |---|---|---|---|
//! | `t` | s | yes | sample time; >= 0, strictly increasing (exact to 1 ns for plain decimals) |
//! | `ax`, `ay`, `az` | m/s^2 | yes | specific force at the IMU, body frame (+9.81 on `az` level at rest) |
//! | `gx`, `gy`, `gz` | rad/s | yes | body rates |
//! | `roll`, `pitch` | rad | all four or none | ZYX Euler angles of the body (roll about x, left side up positive; pitch about y, nose down positive) |
//! | `stability_margin` | rad | all four or none | smallest angle between gravity through the centre of mass and the support polygon's tip-over axes; <= 0 means tipping |
//! | `slip_ratio` | 1 | all four or none | longitudinal slip in [-1, 1]: 0 rolling, 1 spinning in place, negative skidding |
//! | `label` | - | no | `normal`, `slip`, `tip_over_risk` or `tipped_over` ([`Label`]) |
//!
//! Numbers are anything Rust parses as `f32` (`t` as `f64`) but NaN and infinities, which are
//! rejected. The writer emits `t` as the exact decimal of the ns stamp (`12.34`) and values
//! in the shortest spelling that reads back to the same `f32`, so write -> load -> write is
//! the identity. Column order when written: `t,ax,ay,az,gx,gy,gz[,roll,pitch,stability_margin,slip_ratio][,label]`.
//!
//! ```text
//! t,ax,ay,az,gx,gy,gz,roll,pitch,stability_margin,slip_ratio,label
//! 0.0,0.12,-0.03,9.79,0.001,-0.02,0.0004,0.01,-0.26,0.61,0.05,normal
//! 0.01,0.15,-0.02,9.83,0.002,-0.03,0.0003,0.01,-0.26,0.61,0.04,normal
//! ```
//!
//! ## Label semantics
//! `normal`: ordinary driving. `slip`: the slip ratio is above the annotator's limit
//! (rover_sim: 0.3). `tip_over_risk`: the stability margin is below the risk limit but the
//! rover has not passed the point of no return. `tipped_over`: from the point of no return
//! on (the margin reached zero and did not recover), through the fall and lying on the side.
//!
//! ## JSON sidecar
//! An object ([`TrialMeta`]): `format` (required, `"tipguard-trial/1"`), `name` (required),
//! `source` (`recorded`, `simulated`, `unknown`; default `unknown`), and optional
//! `scenario`, `seed`, `rover` (object), `terrain` (object), `generator`, `notes`.
//!
//! ```json
//! {
//!   "format": "tipguard-trial/1",
//!   "name": "slip_loose_slope_s7",
//!   "source": "simulated",
//!   "scenario": "slip_loose_slope",
//!   "seed": 7,
//!   "rover": { "track_m": 0.5, "wheelbase_m": 0.6, "derived_com_height_m": 0.3 },
//!   "generator": "tipguard-rover-sim 0.1.0"
//! }
//! ```
//!
//! ## Errors on load
//! Every bad-input case is a [`LoadError`] variant with the file, and for a cell its 1-based
//! line (the header is line 1) and column with the column's name ([`Cell`]): malformed
//! number, NaN or infinity, missing column, duplicate column, wrong field count, negative
//! time, duplicated time, time going backwards, unknown label, fewer than two samples, bad
//! sidecar JSON (its line and column) or a foreign sidecar format tag.
//!
//! # BorealTC layout
//! `time,wx,wy,wz,ax,ay,az` (s, rad/s, m/s^2) at 100 Hz, found by name like the project's
//! columns, reordered into [`ImuVector`] order. No labels, no ground truth: it is normal
//! driving only, so every alarm on it is a false alarm.

#![forbid(unsafe_code)]
mod events;
mod label;
mod load;
mod meta;
mod rate;
mod rng;
mod trial;
mod window;
mod write;

pub use events::{Event, Events, Interval, TIPPED_TILT_RAD};
pub use label::{Label, UnknownLabel};
pub use load::{
    Cell, LABEL_COLUMN, Layout, LoadError, SIDECAR_MAX_BYTES, TRIAL_CSV_MAX_BYTES, TRUTH_COLUMNS,
    borealtc_files, csv_files, sidecar_path,
};
pub use meta::{FORMAT_TAG, TrialMeta, TrialSource};
pub use rate::SampleRate;
pub use rng::SplitMix64;
pub use trial::{
    AX, AY, AZ, GX, GY, GZ, GroundTruth, IMU_AXES, IMU_AXIS_NAMES, ImuVector, Trial, TrialError,
};
pub use window::{AxisStats, Window, WindowSpec};
pub use write::WriteError;
