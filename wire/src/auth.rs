//! The black channel (issue 34): a message authentication code on every command, status and
//! reset request, so that a process without its role's key cannot make one that a receiver
//! accepts.
//!
//! # The rule, byte for byte
//! A message's MAC is HMAC-SHA256 under its role's 32-byte key, truncated to its first
//! [`MAC_LEN`] (16) bytes, over every byte of the message before the `mac` field, in the
//! message's wire layout (little-endian, no padding: the offsets in each type's docs and in
//! `include/tipguard.h`). Those bytes include `source_id` and `key_epoch`, so a MAC binds the
//! role and the key's epoch too. [`Authenticated::wire_bytes`] gives the exact bytes; a C peer
//! computes HMAC-SHA256 over the first [`Authenticated::MAC_OFFSET`] bytes of the struct as it
//! lies in shared memory, a Python peer the same with `hmac` and `hashlib`:
//! `hmac.new(key, raw[:offset], "sha256").digest()[:16]`.
//!
//! # Who signs what (deploy/README.md, section 6)
//! | message | signed by, `source_id` | key file | verified by |
//! |---|---|---|---|
//! | [`SafetyCommand`] | the supervisor, [`source::SUPERVISOR`] | [`COMMAND_KEY_FILE`] | controllers |
//! | [`SupervisorStatus`] | the supervisor, [`source::SUPERVISOR`] | [`STATUS_KEY_FILE`] | `tipguard reset`, monitors |
//! | [`ResetRequest`] | the operator's `tipguard reset`, [`source::OPERATOR`] | [`RESET_KEY_FILE`] | the supervisor |
//!
//! A receiver copies the message out of shared memory, then verifies it before it reads any
//! other field ([`verify`]). What it does with a refusal is its role's: a controller treats
//! the command as never heard (silence: its permit runs out and it stops), the supervisor
//! refuses the request ([`ResetResult::Unauthenticated`](crate::ResetResult::Unauthenticated)).
//! Replays of a genuine message of this boot are refused by what the message already carries:
//! a command's run, rising sequence and stamp (the drive gate, on the shared clock), a
//! request's age, id, run, stop and a stamp after the last one admitted (the supervisor's
//! reset gate); a message of an earlier boot fails its MAC (below).
//!
//! # One key per boot
//! CLOCK_MONOTONIC starts again at every boot, so a command recorded in an earlier boot can
//! carry a stamp that is "now" in this one. Every process therefore signs and verifies under
//! the boot's key, derived from the role's key and the kernel's boot id:
//! `HMAC-SHA256(key, "tipguard-boot-key-v1:" + boot_id)` (32 bytes), where `boot_id` is
//! `/proc/sys/kernel/random/boot_id` without its newline ([`MacKey::load`] does it; a peer
//! derives the same). A message of another boot fails its MAC.
//!
//! Keys never travel in a message, an environment variable or a log: a process reads its key
//! files once at start ([`MacKey::load`]); [`MacKey`]'s `Debug` shows the epoch only.

use std::fmt;
use std::path::{Path, PathBuf};

use hmac::{Hmac, Mac};
use sha2::Sha256;
use thiserror::Error;

use crate::{MAC_LEN, ResetRequest, SafetyCommand, SupervisorStatus};

/// Bytes of a key: 256 bits, SHA-256's block-size-safe choice (RFC 2104 advises at least the
/// hash's output length).
pub const KEY_LEN: usize = 32;

/// The command key's file name in a key directory (`--keys DIR`; under systemd the unit's
/// `$CREDENTIALS_DIRECTORY`): the supervisor signs with it, controllers verify.
pub const COMMAND_KEY_FILE: &str = "command.key";
/// The status key's file name: the supervisor signs, `tipguard reset` and monitors verify.
pub const STATUS_KEY_FILE: &str = "status.key";
/// The reset key's file name: the operator's `tipguard reset` signs, the supervisor verifies.
pub const RESET_KEY_FILE: &str = "reset.key";

/// The role ids a message's `source_id` carries. A receiver expects one: a message signed
/// under the right key for another role is refused too.
pub mod source {
    /// The supervisor (commands, statuses).
    pub const SUPERVISOR: u32 = 1;
    /// The operator's tool (reset and start requests).
    pub const OPERATOR: u32 = 2;
}

/// One role's key, keyed once: signing and verifying copy the keyed state and hash the
/// message (no allocation, no lock; about 3 SHA-256 blocks for a command).
#[derive(Clone)]
pub struct MacKey {
    keyed: Hmac<Sha256>,
    epoch: u32,
}

impl fmt::Debug for MacKey {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("MacKey")
            .field("epoch", &self.epoch)
            .finish_non_exhaustive()
    }
}

/// A key that cannot be used, or a key file that cannot be read.
#[derive(Debug, Error)]
pub enum KeyError {
    /// Epoch 0 means "no keys" on the wire, so no key has it.
    #[error("key epoch 0 is reserved for unsigned messages; give 1 or more")]
    ZeroEpoch,
    /// The text is not `EPOCH:HEX`.
    #[error(
        "a key is one line `EPOCH:HEX` (a decimal epoch of 1 or more, a colon, {hex} hex \
         digits; `tipguard keys` writes them): {problem}",
        hex = 2 * KEY_LEN
    )]
    Format {
        /// What is wrong with the text.
        problem: String,
    },
    /// The kernel's boot id (`/proc/sys/kernel/random/boot_id`) could not be read: the boot's
    /// key cannot be derived.
    #[error("cannot read the boot id ({BOOT_ID_FILE}) the boot's key is derived from: {0}")]
    BootId(String),
    /// The key file could not be read.
    #[error("cannot read key file {}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The key file is readable by every user: the key is no secret.
    #[error(
        "key file {} has mode {mode:04o}, readable by every user: a key others can read \
         authenticates nobody (chmod o-rwx, or deliver it with systemd's LoadCredential=)",
        path.display()
    )]
    OpenToOthers {
        /// The file.
        path: PathBuf,
        /// Its permission bits.
        mode: u32,
    },
    /// A key file or its directory could not be written (an existing key is never
    /// overwritten: `File exists`).
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The key file's text is not a key.
    #[error("key file {}: {source}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong with its text.
        source: Box<KeyError>,
    },
}

impl MacKey {
    /// The key `bytes` of epoch `epoch`.
    ///
    /// # Errors
    /// [`KeyError::ZeroEpoch`].
    pub fn new(bytes: &[u8; KEY_LEN], epoch: u32) -> Result<MacKey, KeyError> {
        if epoch == 0 {
            return Err(KeyError::ZeroEpoch);
        }
        let keyed =
            <Hmac<Sha256> as Mac>::new_from_slice(bytes).expect("HMAC accepts a key of any length");
        Ok(MacKey { keyed, epoch })
    }

    /// The key written as `EPOCH:HEX` (one line; surrounding white space ignored).
    ///
    /// # Errors
    /// [`KeyError::Format`] naming what is wrong, [`KeyError::ZeroEpoch`].
    pub fn parse(text: &str) -> Result<MacKey, KeyError> {
        let format = |problem: &str| KeyError::Format {
            problem: problem.to_owned(),
        };
        let (epoch, hex) = text
            .trim()
            .split_once(':')
            .ok_or_else(|| format("no colon"))?;
        // Digits only (`u32::from_str` would take a sign): the Python mirror reads the same.
        let epoch: u32 = epoch
            .bytes()
            .all(|b| b.is_ascii_digit())
            .then(|| epoch.parse().ok())
            .flatten()
            .ok_or_else(|| format(&format!("epoch {epoch:?} is not a decimal u32")))?;
        if hex.len() != 2 * KEY_LEN {
            return Err(format(&format!(
                "{} hex digits, not {}",
                hex.len(),
                2 * KEY_LEN
            )));
        }
        if let Some(at) = hex.bytes().position(|b| !b.is_ascii_hexdigit()) {
            return Err(format(&format!("digit {at} is not hex")));
        }
        let mut bytes = [0u8; KEY_LEN];
        for (i, byte) in bytes.iter_mut().enumerate() {
            *byte = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16)
                .map_err(|_| format(&format!("digit {} is not hex", 2 * i)))?;
        }
        MacKey::new(&bytes, epoch)
    }

    /// This boot's key of the role key in file `path` (see [`MacKey::parse`] and "One key per
    /// boot" above): what every process signs and verifies with. A file any user may read is
    /// refused.
    ///
    /// # Errors
    /// [`KeyError::Read`], [`KeyError::OpenToOthers`], [`KeyError::File`],
    /// [`KeyError::BootId`].
    pub fn load(path: &Path) -> Result<MacKey, KeyError> {
        Ok(MacKey::load_role_key(path)?.for_boot(&this_boot_id()?))
    }

    /// The role key in file `path` as written, not derived for a boot (tests, tools).
    ///
    /// # Errors
    /// As [`MacKey::load`], without [`KeyError::BootId`].
    pub fn load_role_key(path: &Path) -> Result<MacKey, KeyError> {
        let read = |source| KeyError::Read {
            path: path.to_owned(),
            source,
        };
        #[cfg(unix)]
        {
            use std::os::unix::fs::PermissionsExt;
            let mode = std::fs::metadata(path).map_err(read)?.permissions().mode() & 0o7777;
            if mode & 0o007 != 0 {
                return Err(KeyError::OpenToOthers {
                    path: path.to_owned(),
                    mode,
                });
            }
        }
        let text = std::fs::read_to_string(path).map_err(read)?;
        MacKey::parse(&text).map_err(|source| KeyError::File {
            path: path.to_owned(),
            source: Box::new(source),
        })
    }

    /// The key file text for `bytes` at `epoch` (what [`MacKey::parse`] reads).
    pub fn to_text(bytes: &[u8; KEY_LEN], epoch: u32) -> String {
        let hex: String = bytes.iter().map(|b| format!("{b:02x}")).collect();
        format!("{epoch}:{hex}\n")
    }

    /// The key's epoch (`key_epoch` of what it signs).
    pub fn epoch(&self) -> u32 {
        self.epoch
    }

    /// The key of boot `boot_id` derived from this role key (same epoch).
    pub fn for_boot(&self, boot_id: &str) -> MacKey {
        let mut mac = self.keyed.clone();
        mac.update(BOOT_KEY_LABEL);
        mac.update(boot_id.as_bytes());
        let derived: [u8; KEY_LEN] = mac.finalize().into_bytes().into();
        MacKey::new(&derived, self.epoch).expect("the epoch of a key is never 0")
    }

    /// The truncated HMAC of `bytes`.
    ///
    /// # Real-time
    /// Does not allocate, lock or block (a copy of the keyed state, then SHA-256).
    pub fn tag(&self, bytes: &[u8]) -> [u8; MAC_LEN] {
        let mut mac = self.keyed.clone();
        mac.update(bytes);
        let full = mac.finalize().into_bytes();
        let mut out = [0u8; MAC_LEN];
        out.copy_from_slice(&full[..MAC_LEN]);
        out
    }

    /// Whether `tag` is the truncated HMAC of `bytes`, compared in constant time.
    ///
    /// # Real-time
    /// Does not allocate, lock or block.
    pub fn check(&self, bytes: &[u8], tag: &[u8; MAC_LEN]) -> bool {
        let mut mac = self.keyed.clone();
        mac.update(bytes);
        mac.verify_truncated_left(tag).is_ok()
    }
}

/// Writes a deployment's three keys ([`COMMAND_KEY_FILE`], [`STATUS_KEY_FILE`],
/// [`RESET_KEY_FILE`]) into `dir`: 32 random bytes each from the kernel (`/dev/urandom`), as
/// [`MacKey::to_text`] lines of `epoch`, mode 0600 in a directory created 0700. An existing key
/// is never overwritten: a new key is a new epoch in a new directory. The files written.
///
/// # Errors
/// [`KeyError::Read`] (the random source), [`KeyError::Write`] naming the file.
#[cfg(unix)]
pub fn write_new_keys(dir: &Path, epoch: u32) -> Result<[PathBuf; 3], KeyError> {
    use std::io::{Read, Write};
    use std::os::unix::fs::{DirBuilderExt, OpenOptionsExt};
    let write = |path: &Path| {
        let path = path.to_owned();
        move |source| KeyError::Write { path, source }
    };
    std::fs::DirBuilder::new()
        .recursive(true)
        .mode(0o700)
        .create(dir)
        .map_err(write(dir))?;
    let random = Path::new("/dev/urandom");
    let mut source = std::fs::File::open(random).map_err(|source| KeyError::Read {
        path: random.to_owned(),
        source,
    })?;
    let files = [COMMAND_KEY_FILE, STATUS_KEY_FILE, RESET_KEY_FILE].map(|name| dir.join(name));
    for path in &files {
        let mut bytes = [0u8; KEY_LEN];
        source
            .read_exact(&mut bytes)
            .map_err(|source| KeyError::Read {
                path: random.to_owned(),
                source,
            })?;
        let mut file = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(path)
            .map_err(write(path))?;
        file.write_all(MacKey::to_text(&bytes, epoch).as_bytes())
            .and_then(|()| file.sync_all())
            .map_err(write(path))?;
    }
    Ok(files)
}

/// Where the kernel says which boot this is.
pub const BOOT_ID_FILE: &str = "/proc/sys/kernel/random/boot_id";

/// What the boot's key is derived over, before the boot id.
const BOOT_KEY_LABEL: &[u8] = b"tipguard-boot-key-v1:";

/// This boot's id ([`BOOT_ID_FILE`], trimmed).
///
/// # Errors
/// [`KeyError::BootId`]: unreadable or empty.
pub fn this_boot_id() -> Result<String, KeyError> {
    let text =
        std::fs::read_to_string(BOOT_ID_FILE).map_err(|e| KeyError::BootId(e.to_string()))?;
    let id = text.trim();
    if id.is_empty() {
        return Err(KeyError::BootId("it is empty".to_owned()));
    }
    Ok(id.to_owned())
}

/// A message with a black channel: `source_id`, `key_epoch` and `mac`, the MAC last.
pub trait Authenticated: Copy {
    /// The offset of `mac`: the MAC covers bytes `0..MAC_OFFSET`.
    const MAC_OFFSET: usize;
    /// The message's bytes in its wire layout (little-endian, every field at its offset).
    type Bytes: AsRef<[u8]>;

    /// The exact bytes of the message as a C or Python peer sees it in shared memory.
    ///
    /// # Real-time
    /// Does not allocate, lock or block (an array on the stack).
    fn wire_bytes(&self) -> Self::Bytes;
    /// `(source_id, key_epoch, mac)`.
    fn black_channel(&self) -> (u32, u32, [u8; MAC_LEN]);
    /// Sets `source_id`, `key_epoch` and `mac`.
    fn set_black_channel(&mut self, source_id: u32, key_epoch: u32, mac: [u8; MAC_LEN]);
}

/// Why a message's black channel was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Error)]
pub enum MacRefusal {
    /// No MAC at all (`key_epoch` 0): a sender without keys, or a peer of a keyless build.
    #[error("the message is unsigned (key epoch 0); this receiver requires the black channel")]
    Unsigned,
    /// Signed for another role.
    #[error("the message claims source {found}; this receiver accepts only source {expected}")]
    WrongSource {
        /// The role this receiver accepts.
        expected: u32,
        /// The message's `source_id`.
        found: u32,
    },
    /// Signed with a key of another epoch.
    #[error("the message is signed with key epoch {found}; this receiver holds epoch {expected}")]
    WrongEpoch {
        /// This receiver's key epoch.
        expected: u32,
        /// The message's `key_epoch`.
        found: u32,
    },
    /// The MAC does not match: forged, corrupted, or signed with another key.
    #[error("the message's MAC does not match (forged, corrupted, or another key)")]
    BadMac,
}

/// Signs `message` as role `source_id` under `key`: sets its black channel.
///
/// # Real-time
/// Does not allocate, lock or block.
pub fn sign<M: Authenticated>(message: &mut M, key: &MacKey, source_id: u32) {
    message.set_black_channel(source_id, key.epoch, [0; MAC_LEN]);
    let tag = key.tag(&message.wire_bytes().as_ref()[..M::MAC_OFFSET]);
    message.set_black_channel(source_id, key.epoch, tag);
}

/// Checks `message`'s black channel: from role `source_id`, under `key`. Check it on a copy
/// taken out of shared memory, before any other field.
///
/// # Errors
/// [`MacRefusal`] naming what failed.
///
/// # Real-time
/// Does not allocate, lock or block.
pub fn verify<M: Authenticated>(
    message: &M,
    key: &MacKey,
    source_id: u32,
) -> Result<(), MacRefusal> {
    let (found_source, epoch, tag) = message.black_channel();
    if epoch == 0 {
        return Err(MacRefusal::Unsigned);
    }
    if found_source != source_id {
        return Err(MacRefusal::WrongSource {
            expected: source_id,
            found: found_source,
        });
    }
    if epoch != key.epoch {
        return Err(MacRefusal::WrongEpoch {
            expected: key.epoch,
            found: epoch,
        });
    }
    if key.check(&message.wire_bytes().as_ref()[..M::MAC_OFFSET], &tag) {
        Ok(())
    } else {
        Err(MacRefusal::BadMac)
    }
}

/// Writes fields little-endian at rising offsets into a fixed array.
struct Writer<const N: usize> {
    bytes: [u8; N],
    at: usize,
}

impl<const N: usize> Writer<N> {
    fn new() -> Self {
        Writer {
            bytes: [0; N],
            at: 0,
        }
    }

    fn put(&mut self, field: &[u8]) -> &mut Self {
        self.bytes[self.at..self.at + field.len()].copy_from_slice(field);
        self.at += field.len();
        self
    }

    fn u64(&mut self, v: u64) -> &mut Self {
        self.put(&v.to_le_bytes())
    }

    fn u32(&mut self, v: u32) -> &mut Self {
        self.put(&v.to_le_bytes())
    }

    fn f32s(&mut self, values: &[f32]) -> &mut Self {
        for v in values {
            self.put(&v.to_bits().to_le_bytes());
        }
        self
    }

    fn u32s(&mut self, values: &[u32]) -> &mut Self {
        for v in values {
            self.u32(*v);
        }
        self
    }

    fn done(&mut self) -> [u8; N] {
        assert_eq!(self.at, N, "a message's fields fill its layout");
        self.bytes
    }
}

/// The black channel's accessors: every message names its fields alike.
macro_rules! black_channel_fields {
    () => {
        fn black_channel(&self) -> (u32, u32, [u8; MAC_LEN]) {
            (self.source_id, self.key_epoch, self.mac)
        }

        fn set_black_channel(&mut self, source_id: u32, key_epoch: u32, mac: [u8; MAC_LEN]) {
            self.source_id = source_id;
            self.key_epoch = key_epoch;
            self.mac = mac;
        }
    };
}

impl Authenticated for SafetyCommand {
    const MAC_OFFSET: usize = 80;
    type Bytes = [u8; 96];

    fn wire_bytes(&self) -> [u8; 96] {
        Writer::<96>::new()
            .u64(self.seq)
            .u64(self.stamp_ns)
            .u64(self.run_id)
            .u64(self.sample_seq)
            .u64(self.cause_seq)
            .u64(self.received_ns)
            .u32(self.cause)
            .u32(self.active)
            .f32s(&[self.speed_scale])
            .u32(self.permit_ns)
            .u32(self.source_id)
            .u32(self.key_epoch)
            .put(&[
                self.level,
                self.requested,
                self.kind,
                self.version,
                self.stop_profile,
            ])
            .put(&self.reserved)
            .put(&self.mac)
            .done()
    }

    black_channel_fields!();
}

impl Authenticated for SupervisorStatus {
    const MAC_OFFSET: usize = 336;
    type Bytes = [u8; 352];

    fn wire_bytes(&self) -> [u8; 352] {
        Writer::<352>::new()
            .u64(self.seq)
            .u64(self.stamp_ns)
            .u64(self.sample_seq)
            .u64(self.ticks)
            .u64(self.samples_rejected)
            .u64(self.overruns_total)
            .u64(self.heap_allocs)
            .u64(self.pool_allocs)
            .u64(self.residual_seq)
            .f32s(&self.mse)
            .f32s(&self.mae)
            .f32s(&self.mse_threshold)
            .f32s(&self.mae_threshold)
            .f32s(&[self.roll_rad, self.pitch_rad, self.tilt_margin_rad])
            .u32(self.tick_ns)
            .u32(self.tick_max_ns)
            .u32(self.budget_ns)
            .u32s(&self.stage_ns)
            .u32s(&self.stage_max_ns)
            .u32(self.consecutive_overruns)
            .u32(self.active)
            .u32(self.faults)
            .u32(self.samples_until_judged)
            .put(&[
                self.level,
                self.wake_mode,
                self.reset_result,
                self.version,
                self.interlock,
                self.latch_store,
            ])
            .put(&self.reserved)
            .u64(self.run_id)
            .u64(self.stop_id)
            .u64(self.reset_request_id)
            .u32(self.reset_cause)
            .u32(self.resets_accepted)
            .u64(self.policy_hash)
            .u64(self.received_ns)
            .u64(self.samples_dropped)
            .u64(self.model_hash)
            .u64(self.profile_hash)
            .u32(self.source_id)
            .u32(self.key_epoch)
            .put(&self.mac)
            .done()
    }

    black_channel_fields!();
}

impl Authenticated for ResetRequest {
    const MAC_OFFSET: usize = 48;
    type Bytes = [u8; 64];

    fn wire_bytes(&self) -> [u8; 64] {
        Writer::<64>::new()
            .u64(self.request_id)
            .u64(self.run_id)
            .u64(self.stop_id)
            .u64(self.stamp_ns)
            .u32(self.source_id)
            .u32(self.key_epoch)
            .put(&[self.version, self.kind])
            .put(&self.reserved)
            .put(&self.mac)
            .done()
    }

    black_channel_fields!();
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{CommandKind, Level, ResetKind};

    fn key(fill: u8, epoch: u32) -> MacKey {
        MacKey::new(&[fill; KEY_LEN], epoch).unwrap()
    }

    fn command() -> SafetyCommand {
        let mut c = SafetyCommand::stop(7, 1_000, 6, CommandKind::Sample, crate::Cause::NONE);
        c.level = Level::Nominal.as_u8();
        c.speed_scale = 1.0;
        c.run_id = 42;
        c
    }

    /// RFC 4231 test case 2 ("Jefe"): the HMAC is the standard one, truncated.
    #[test]
    fn the_tag_is_hmac_sha256_truncated_to_its_first_16_bytes() {
        let keyed = <Hmac<Sha256> as Mac>::new_from_slice(b"Jefe").unwrap();
        let key = MacKey { keyed, epoch: 1 };
        let tag = key.tag(b"what do ya want for nothing?");
        let expected = [
            0x5b, 0xdc, 0xc1, 0x46, 0xbf, 0x60, 0x75, 0x4e, 0x6a, 0x04, 0x24, 0x26, 0x08, 0x95,
            0x75, 0xc7,
        ];
        assert_eq!(tag, expected);
        assert!(key.check(b"what do ya want for nothing?", &expected));
        assert!(!key.check(b"what do ya want for nothing!", &expected));
    }

    #[test]
    fn a_signed_message_verifies_and_any_change_is_refused() {
        let k = key(1, 3);
        let mut c = command();
        sign(&mut c, &k, source::SUPERVISOR);
        assert_eq!((c.source_id, c.key_epoch), (source::SUPERVISOR, 3));
        assert_eq!(verify(&c, &k, source::SUPERVISOR), Ok(()));
        // A byte of each kind of field the MAC covers matters (seq, run id, scale, level).
        let bytes = c.wire_bytes();
        for at in 0..SafetyCommand::MAC_OFFSET {
            let mut changed = c;
            match at {
                0..8 => changed.seq ^= 1 << (8 * at),
                16..24 => changed.run_id ^= 1 << (8 * (at - 16)),
                56..60 => {
                    changed.speed_scale =
                        f32::from_bits(changed.speed_scale.to_bits() ^ 1 << (8 * (at - 56)))
                }
                72 => changed.level ^= 1,
                _ => continue,
            }
            assert_ne!(changed.wire_bytes(), bytes);
            assert_eq!(
                verify(&changed, &k, source::SUPERVISOR),
                Err(MacRefusal::BadMac),
                "byte {at}"
            );
        }
        let mut tag_changed = c;
        tag_changed.mac[15] ^= 0x80;
        assert_eq!(
            verify(&tag_changed, &k, source::SUPERVISOR),
            Err(MacRefusal::BadMac)
        );
    }

    #[test]
    fn unsigned_another_role_another_epoch_or_another_key_is_refused() {
        let k = key(1, 3);
        assert_eq!(
            verify(&command(), &k, source::SUPERVISOR),
            Err(MacRefusal::Unsigned)
        );
        let mut c = command();
        sign(&mut c, &k, source::OPERATOR);
        assert_eq!(
            verify(&c, &k, source::SUPERVISOR),
            Err(MacRefusal::WrongSource {
                expected: source::SUPERVISOR,
                found: source::OPERATOR
            })
        );
        sign(&mut c, &key(1, 4), source::SUPERVISOR);
        assert_eq!(
            verify(&c, &k, source::SUPERVISOR),
            Err(MacRefusal::WrongEpoch {
                expected: 3,
                found: 4
            })
        );
        sign(&mut c, &key(2, 3), source::SUPERVISOR);
        assert_eq!(verify(&c, &k, source::SUPERVISOR), Err(MacRefusal::BadMac));
        // A status and a request sign and verify the same way.
        let mut status = SupervisorStatus::default();
        sign(&mut status, &k, source::SUPERVISOR);
        assert_eq!(verify(&status, &k, source::SUPERVISOR), Ok(()));
        status.stop_id += 1;
        assert_eq!(
            verify(&status, &k, source::SUPERVISOR),
            Err(MacRefusal::BadMac)
        );
        let mut request = ResetRequest::of_kind(ResetKind::Start, 9, 42, 1, 5);
        sign(&mut request, &k, source::OPERATOR);
        assert_eq!(verify(&request, &k, source::OPERATOR), Ok(()));
        request.kind = ResetKind::Reset as u8;
        assert_eq!(
            verify(&request, &k, source::OPERATOR),
            Err(MacRefusal::BadMac)
        );
    }

    #[test]
    fn key_text_round_trips_and_bad_text_is_refused_saying_why() {
        let bytes: [u8; KEY_LEN] = core::array::from_fn(|i| i as u8 * 7);
        let text = MacKey::to_text(&bytes, 5);
        let parsed = MacKey::parse(&text).unwrap();
        assert_eq!(parsed.epoch(), 5);
        assert_eq!(parsed.tag(b"x"), MacKey::new(&bytes, 5).unwrap().tag(b"x"));
        for (bad, says) in [
            ("00ff", "no colon"),
            ("x:00", "epoch \"x\""),
            ("1:00", "2 hex digits, not 64"),
            (&format!("+1:{}", "0".repeat(64)), "epoch \"+1\""),
            (&format!("1:+{}", "0".repeat(63)), "digit 0 is not hex"),
            (&format!("0:{}", "0".repeat(64)), "epoch 0 is reserved"),
        ] {
            let error = MacKey::parse(bad).unwrap_err().to_string();
            assert!(error.contains(says), "{bad:?}: {error}");
        }
        assert!(!format!("{parsed:?}").contains("keyed"));
    }

    #[cfg(unix)]
    #[test]
    fn a_key_file_any_user_may_read_is_refused() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("tipguard-key-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join(COMMAND_KEY_FILE);
        std::fs::write(&path, MacKey::to_text(&[3; KEY_LEN], 1)).unwrap();
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o644)).unwrap();
        let error = MacKey::load(&path).unwrap_err().to_string();
        assert!(error.contains("mode 0644"), "{error}");
        std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o600)).unwrap();
        assert_eq!(MacKey::load(&path).unwrap().epoch(), 1);
        // The loaded key is this boot's, not the role key itself.
        let role = MacKey::load_role_key(&path).unwrap();
        let boot = this_boot_id().unwrap();
        assert_eq!(
            MacKey::load(&path).unwrap().tag(b"x"),
            role.for_boot(&boot).tag(b"x")
        );
        assert_ne!(role.tag(b"x"), role.for_boot(&boot).tag(b"x"));
        assert_ne!(
            role.for_boot(&boot).tag(b"x"),
            role.for_boot("another-boot").tag(b"x")
        );
        let missing = MacKey::load(&dir.join("none.key")).unwrap_err().to_string();
        assert!(missing.contains("none.key"), "{missing}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
