//! `tipguard model-hash`: a model file's seal. Prints each file's content SHA-256 (what
//! `--expect-model-sha256` names) and whether its seal holds; with `--seal`, writes the seal
//! into a valid file whose seal is missing or broken (a deliberate act, after checking the
//! file: the supervisor refuses an unsealed or broken one).

use std::path::PathBuf;

use tipguard_lstm_kernel::{LoadModelError, ModelFile, SealError};

/// Arguments of `tipguard model-hash`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// Model files.
    #[arg(required = true)]
    files: Vec<PathBuf>,
    /// Write the seal into each file (its content unchanged).
    #[arg(long)]
    seal: bool,
}

/// Why `tipguard model-hash` failed.
#[derive(Debug, thiserror::Error)]
pub enum ModelHashError {
    /// A file is not a valid model.
    #[error(transparent)]
    Load(#[from] LoadModelError),
    /// A file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// Without `--seal`: some files are unsealed or broken.
    #[error("{0} of the files are not sealed as they are: see above")]
    NotSealed(usize),
}

/// Runs `tipguard model-hash`.
pub fn run(args: Args) -> Result<(), ModelHashError> {
    let mut not_sealed = 0;
    for path in &args.files {
        let model = ModelFile::load(path)?;
        let state = match model.check_seal() {
            Ok(()) => "sealed",
            Err(SealError::Unsealed) => "UNSEALED",
            Err(SealError::Broken { .. }) => "BROKEN SEAL",
        };
        let hash = model.content_sha256();
        if args.seal && state != "sealed" {
            std::fs::write(path, model.to_json_string()).map_err(|source| {
                ModelHashError::Write {
                    path: path.clone(),
                    source,
                }
            })?;
            println!("{hash}  {}  sealed now (was {state})", path.display());
        } else {
            println!("{hash}  {}  {state}", path.display());
            not_sealed += usize::from(state != "sealed");
        }
    }
    if not_sealed > 0 {
        return Err(ModelHashError::NotSealed(not_sealed));
    }
    Ok(())
}
