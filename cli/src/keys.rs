//! `tipguard keys DIR`: writes a deployment's black-channel keys (issue 34): `command.key`,
//! `status.key` and `reset.key`, 32 random bytes each from the kernel (`/dev/urandom`), as
//! `EPOCH:HEX` lines, mode 0600 in a directory of mode 0700. It never overwrites a key: a new
//! key is a new epoch, written to a new directory and deployed to every holder at once.
//!
//! Who holds which key: deploy/README.md, section 6.

use std::io::{Read, Write};
use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
use std::path::PathBuf;

use tipguard_wire::auth::{COMMAND_KEY_FILE, KEY_LEN, MacKey, RESET_KEY_FILE, STATUS_KEY_FILE};

/// Arguments of `tipguard keys`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The directory to write the three keys into (created, mode 0700).
    dir: PathBuf,
    /// The keys' epoch (1 or more): the `key_epoch` every message signed with them carries.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    epoch: u32,
}

/// Why `tipguard keys` failed.
#[derive(Debug, thiserror::Error)]
pub enum KeysError {
    /// The kernel's random source could not be read.
    #[error("cannot read /dev/urandom: {0}")]
    Random(std::io::Error),
    /// A file or the directory could not be written (an existing key is never overwritten).
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// The OS error (`File exists` for a key already there).
        source: std::io::Error,
    },
}

/// Runs `tipguard keys`.
pub fn run(args: Args) -> Result<(), KeysError> {
    let write_error = |path: PathBuf| move |source| KeysError::Write { path, source };
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(&args.dir)
        .map_err(write_error(args.dir.clone()))?;
    let mut random = std::fs::File::open("/dev/urandom").map_err(KeysError::Random)?;
    for name in [COMMAND_KEY_FILE, STATUS_KEY_FILE, RESET_KEY_FILE] {
        let path = args.dir.join(name);
        let mut bytes = [0u8; KEY_LEN];
        random.read_exact(&mut bytes).map_err(KeysError::Random)?;
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(&path)
            .map_err(write_error(path.clone()))?;
        file.write_all(MacKey::to_text(&bytes, args.epoch).as_bytes())
            .and_then(|()| file.sync_all())
            .map_err(write_error(path.clone()))?;
        println!("wrote {} (epoch {})", path.display(), args.epoch);
    }
    Ok(())
}
