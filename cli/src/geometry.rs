//! `tipguard geometry RECORDING...`: the rover's tip angles and centre of mass from tilt-table
//! tests recorded by its own IMU (deploy/GEOMETRY.md has the procedure), and the profile that
//! makes the tilt guard judge by them and by their uncertainty.

use std::path::{Path, PathBuf};

use tipguard_policies::ImuMount;
use tipguard_profile::measure::{
    GeometryFit, LiftAngle, MeasureError, TypedRover, fit_geometry, lift_angle,
};
use tipguard_profile::{ProfileError, RoverProfile, TipDirection};
use tipguard_trials::Trial;

/// Arguments of `tipguard geometry`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The tilt tests: one recording per test (`.csv`, or a black box's `.mcap`), each from
    /// the rover at rest on the level table through the slow tilt to the fall. The side each
    /// tipped toward is read from the recording; give a left and a right test, a forward and a
    /// backward one, or all four (repeats of a side are averaged).
    #[arg(required = true, value_name = "RECORDING")]
    recordings: Vec<PathBuf>,
    /// The rover's profile: its track and wheelbase (measured with a tape), the IMU's
    /// mounting, and the centre of mass it gives now, to compare (required: a geometry fitted
    /// for another rover's track would be wrong for this one).
    #[arg(long, required = true)]
    profile: PathBuf,
    /// The accelerometer's turn-on bias, one standard deviation, in m/s^2 (its datasheet's
    /// bias repeatability): it moves every tilt reading between power-ups by bias / g rad, so
    /// it is part of each tip angle's uncertainty. The default is the simulator's IMU's.
    #[arg(long, default_value_t = 0.02, value_name = "M_PER_S2")]
    accel_bias_mps2: f64,
    /// Write the profile with the measured geometry as its `[measured_geometry]` table (a
    /// copy of `--profile`; an earlier `[measured_geometry]` is replaced). An existing file is
    /// not overwritten.
    #[arg(long, value_name = "FILE")]
    profile_out: Option<PathBuf>,
    /// Write the measurement (each test, each side, each pair, the geometry) as JSON.
    #[arg(long, value_name = "FILE")]
    json: Option<PathBuf>,
}

/// Why `tipguard geometry` failed.
#[derive(Debug, thiserror::Error)]
pub enum GeometryCommandError {
    /// The profile cannot be used.
    #[error(transparent)]
    Profile(#[from] ProfileError),
    /// A recording could not be read.
    #[error(transparent)]
    Recording(#[from] tipguard_blackbox::RecordingError),
    /// A recording is not a usable tilt test, or the tests give no geometry.
    #[error(transparent)]
    Measure(#[from] MeasureError),
    /// A recording with samples left out.
    #[error("{}: {what}: a tilt test must be whole; record it again", path.display())]
    NotWhole {
        /// The file.
        path: PathBuf,
        /// What was left out.
        what: String,
    },
    /// The output exists already.
    #[error("{} exists: choose another output file (nothing was written)", path.display())]
    Exists {
        /// The file.
        path: PathBuf,
    },
    /// Writing an output failed.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

/// Runs `tipguard geometry`.
///
/// # Errors
/// [`GeometryCommandError`] naming the file and what it lacks.
pub fn run(args: Args) -> Result<(), GeometryCommandError> {
    for out in [&args.profile_out, &args.json].into_iter().flatten() {
        if out.exists() {
            return Err(GeometryCommandError::Exists { path: out.clone() });
        }
    }
    let profile = RoverProfile::load(&args.profile)?;
    let r = &profile.rover;
    let mount = ImuMount::from_rpy_deg(r.imu_rotation_rpy_deg.map(f64::from));
    let mut lifts = Vec::with_capacity(args.recordings.len());
    for path in &args.recordings {
        let trial = load(path)?;
        let name = path.display().to_string();
        let lift = lift_angle(
            &name,
            trial.stamps_ns(),
            trial.samples(),
            &mount,
            args.accel_bias_mps2,
        )?;
        println!(
            "{name}: tips {} at {:.2} +- {:.2} deg (1 sigma), {:.1} s in, the table at {:.2} deg/s",
            lift.direction,
            lift.angle_rad.to_degrees(),
            lift.sigma_rad.to_degrees(),
            lift.at_s,
            lift.table_radps.to_degrees()
        );
        lifts.push(lift);
    }
    let source = format!(
        "tipguard geometry: {} tilt tests ({})",
        lifts.len(),
        file_names(&args.recordings)
    );
    let fit = fit_geometry(&lifts, &TypedRover::of(&profile), source)?;
    let measured = rounded(&fit);
    report(&profile, &fit, &measured);
    if let Some(out) = &args.json {
        write_json(out, &lifts, &fit)?;
    }
    if let Some(out) = &args.profile_out {
        write_profile(&args.profile, out, &measured)?;
        println!(
            "wrote {}: the profile with [measured_geometry]",
            out.display()
        );
    }
    Ok(())
}

/// A recording as a trial: CSV (the project's or BorealTC's) or MCAP (a black box, a converted
/// trial, a ROS 2 bag). One with samples left out (non-finite, out of order, from another
/// publisher, or cut by a crash) is refused: a tilt test is short, and a gap in it could hide
/// the lift.
fn load(path: &Path) -> Result<Trial, GeometryCommandError> {
    let read = tipguard_blackbox::read_recording(path)?;
    if !read.is_whole() {
        return Err(GeometryCommandError::NotWhole {
            path: path.to_owned(),
            what: read.describe(),
        });
    }
    Ok(read.trial)
}

fn file_names(paths: &[PathBuf]) -> String {
    paths
        .iter()
        .map(|p| {
            p.file_name()
                .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into())
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// The measured geometry as the profile keeps it: the height rounded up and the offsets to the
/// nearest 0.1 mm (a higher centre of mass gives smaller tip angles: the file never claims
/// more than was measured), the uncertainty as the fit rounds it (up).
fn rounded(fit: &GeometryFit) -> tipguard_profile::MeasuredGeometry {
    let m = &fit.measured;
    let tenth_mm = |x: f64| (x * 1e4).round() / 1e4;
    tipguard_profile::MeasuredGeometry {
        com_height_m: (m.com_height_m * 1e4).ceil() / 1e4,
        com_forward_m: tenth_mm(m.com_forward_m),
        com_left_m: tenth_mm(m.com_left_m),
        ..m.clone()
    }
}

fn report(
    profile: &RoverProfile,
    fit: &GeometryFit,
    measured: &tipguard_profile::MeasuredGeometry,
) {
    for side in &fit.sides {
        println!(
            "{:>8}: {:.2} +- {:.2} deg ({} test{})",
            side.direction,
            side.angle_rad.to_degrees(),
            side.sigma_rad.to_degrees(),
            side.tests,
            if side.tests == 1 { "" } else { "s" }
        );
    }
    let pair = |label: &str, p: Option<tipguard_profile::measure::PairFit>, offset: &str| {
        if let Some(p) = p {
            println!(
                "{label}: centre of mass {:.4} +- {:.4} m high, {:+.4} +- {:.4} m {offset}",
                p.com_height_m.0, p.com_height_m.1, p.offset_m.0, p.offset_m.1
            );
        } else {
            println!(
                "{label}: not tested (the profile's {offset} offset is kept, and the centre of \
                 mass is taken no lower than the profile's, so these angles do not grow)"
            );
        }
    };
    pair("left and right", fit.sideways, "left");
    pair("forward and backward", fit.fore_aft, "forward");
    if let (Some(s), Some(f)) = (fit.sideways, fit.fore_aft) {
        let gap = (s.com_height_m.0 - f.com_height_m.0).abs();
        let joint = (s.com_height_m.1.powi(2) + f.com_height_m.1.powi(2)).sqrt();
        if gap > 3.0 * joint {
            println!(
                "note: the two pairs' heights differ by {gap:.4} m ({:.1} of their joint \
                 uncertainty): the tilt guard's one height cannot give both pairs' angles (the \
                 wheels' shape, tyres or suspension); it takes the higher, so the other pair's \
                 angles are judged below those measured",
                gap / joint
            );
        }
    }
    let track = f64::from(profile.rover.track_m);
    let base = f64::from(profile.rover.wheelbase_m);
    let formula = profile.rover.tip_angles();
    let guard = measured
        .tip_angles(track, base)
        .less(measured.tip_angle_uncertainty_deg.to_radians());
    println!(
        "the tilt guard judges by (deg): {}; the profile's masses gave {}",
        angles(&guard),
        angles(&formula)
    );
    for side in &fit.sides {
        let typed = side.direction.of(&formula);
        if typed > side.angle_rad + 2.0 * side.sigma_rad {
            println!(
                "warning: the profile's masses give {:.2} deg toward {}, above the {:.2} +- \
                 {:.2} deg measured: without the measurement the tilt guard stops too late \
                 there",
                typed.to_degrees(),
                side.direction,
                side.angle_rad.to_degrees(),
                side.sigma_rad.to_degrees()
            );
        }
    }
    println!(
        "[measured_geometry]: com_height_m = {}, com_forward_m = {}, com_left_m = {}, \
         tip_angle_uncertainty_deg = {}",
        measured.com_height_m,
        measured.com_forward_m,
        measured.com_left_m,
        measured.tip_angle_uncertainty_deg
    );
}

fn angles(t: &tipguard_policies::TipAngles) -> String {
    TipDirection::ALL
        .iter()
        .map(|d| format!("{d} {:.2}", d.of(t).to_degrees()))
        .collect::<Vec<_>>()
        .join(", ")
}

fn write_json(
    out: &Path,
    lifts: &[LiftAngle],
    fit: &GeometryFit,
) -> Result<(), GeometryCommandError> {
    let value = serde_json::json!({ "tests": lifts, "fit": fit });
    let text = serde_json::to_string_pretty(&value).unwrap_or_default() + "\n";
    write_new(out, &text)
}

/// Writes `text` to a file that must not exist yet (never overwrites, even one made since the
/// check at the start).
fn write_new(out: &Path, text: &str) -> Result<(), GeometryCommandError> {
    use std::io::Write;
    let fail = |source| GeometryCommandError::Write {
        path: out.to_owned(),
        source,
    };
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .open(out)
        .map_err(|e| {
            if e.kind() == std::io::ErrorKind::AlreadyExists {
                GeometryCommandError::Exists {
                    path: out.to_owned(),
                }
            } else {
                fail(e)
            }
        })?;
    file.write_all(text.as_bytes()).map_err(fail)
}

/// The profile's text with its `[measured_geometry]` table replaced by `measured`'s, checked
/// by parsing it, written to a new file.
fn write_profile(
    profile: &Path,
    out: &Path,
    measured: &tipguard_profile::MeasuredGeometry,
) -> Result<(), GeometryCommandError> {
    let text = tipguard_fileio::read_to_string(profile, tipguard_fileio::MIB)
        .map_err(ProfileError::from)?;
    let mut kept = String::with_capacity(text.len() + 512);
    let mut skipping = false;
    for line in text.lines() {
        let code = line.split('#').next().unwrap_or_default().trim();
        if code.starts_with('[') {
            skipping = code == "[measured_geometry]";
        }
        if !skipping {
            kept.push_str(line);
            kept.push('\n');
        }
    }
    let table = toml::to_string(measured).unwrap_or_default();
    let with = format!(
        "{}\n# The centre of mass measured on a tilt table: the tilt guard judges by it and by\n\
         # each tip angle less tip_angle_uncertainty_deg (deploy/GEOMETRY.md).\n\
         [measured_geometry]\n{table}",
        kept.trim_end()
    );
    RoverProfile::parse(&with, out)?;
    write_new(out, &with)
}
