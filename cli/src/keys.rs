//! `tipguard keys DIR`: writes a deployment's black-channel keys (issue 34): `command.key`,
//! `status.key` and `reset.key` ([`tipguard_wire::auth::write_new_keys`]: 32 random bytes
//! each, `EPOCH:HEX` lines, mode 0600 in a directory of mode 0700). It never overwrites a key:
//! a new key is a new epoch, written to a new directory and deployed to every holder at once.
//!
//! Who holds which key: deploy/README.md, section 6.

use std::path::PathBuf;

use tipguard_wire::auth::{KeyError, write_new_keys};

/// Arguments of `tipguard keys`.
#[derive(Debug, clap::Args)]
pub struct Args {
    /// The directory to write the three keys into (created, mode 0700).
    dir: PathBuf,
    /// The keys' epoch (1 or more): the `key_epoch` every message signed with them carries.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u32).range(1..))]
    epoch: u32,
}

/// Runs `tipguard keys`.
///
/// # Errors
/// [`KeyError`] naming the file that could not be written (an existing key among them).
pub fn run(args: Args) -> Result<(), KeyError> {
    for path in write_new_keys(&args.dir, args.epoch)? {
        println!("wrote {} (epoch {})", path.display(), args.epoch);
    }
    Ok(())
}
