//! `tipguard convert IN OUT`: a trial between the project's CSV format and MCAP, the direction
//! by the names' extensions. CSV (the project's, with its sidecar, or a BorealTC run) to MCAP
//! keeps the samples, labels, ground truth and sidecar, exactly; MCAP (a converted trial or a
//! supervisor's black box) to CSV keeps what a trial can hold and says what it left out.

use std::path::{Path, PathBuf};

use tipguard_blackbox::{ConvertError, is_mcap};
use tipguard_trials::{LoadError, Trial, WriteError};

/// Arguments of `tipguard convert`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The trial to read: `.csv` (project or BorealTC) or `.mcap`: a black box, a converted
    /// trial, or a ROS 2 bag's MCAP file with one `sensor_msgs/msg/Imu` topic (its header
    /// stamps become the trial's).
    input: PathBuf,
    /// The file to write: `.mcap` for a CSV input, `.csv` (and its `.json` sidecar) for an
    /// MCAP input. An existing MCAP file is not overwritten.
    output: PathBuf,
}

/// Why `tipguard convert` failed.
#[derive(Debug, thiserror::Error)]
pub enum ConvertCommandError {
    /// The CSV trial could not be loaded.
    #[error(transparent)]
    Load(#[from] LoadError),
    /// The CSV trial could not be written.
    #[error(transparent)]
    Write(#[from] WriteError),
    /// The MCAP file could not be read or written.
    #[error(transparent)]
    Mcap(#[from] ConvertError),
    /// The extensions do not say a direction.
    #[error(
        "convert {} to {}: one must end in .mcap and the other in .csv",
        input.display(),
        output.display()
    )]
    Direction {
        /// The input.
        input: PathBuf,
        /// The output.
        output: PathBuf,
    },
}

fn is_csv(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("csv"))
}

/// Runs `tipguard convert`.
///
/// # Errors
/// [`ConvertCommandError`] naming the file.
pub fn run(args: Args) -> Result<(), ConvertCommandError> {
    let (input, output) = (&args.input, &args.output);
    if is_csv(input) && is_mcap(output) {
        let trial = Trial::load_any(input)?;
        tipguard_blackbox::write_trial(&trial, output)?;
        println!(
            "{} -> {}: {} samples{}",
            input.display(),
            output.display(),
            trial.len(),
            if trial.labels().is_some() || trial.truth().is_some() {
                ", labels and ground truth on /tipguard/truth"
            } else {
                ""
            }
        );
    } else if is_mcap(input) && is_csv(output) {
        let read = tipguard_blackbox::read_trial(input)?;
        read.trial.write(output)?;
        println!(
            "{} -> {}: {}",
            input.display(),
            output.display(),
            read.describe()
        );
    } else {
        return Err(ConvertCommandError::Direction {
            input: input.clone(),
            output: output.clone(),
        });
    }
    Ok(())
}
