//! Bytes a study stores to go on from (a trial's checkpoint, its early-stopped outcome): a
//! format tag, an FNV-1a hash of the body, and the body in postcard, every float as its four
//! or eight bytes. Reading them back checks the tag, the hash and that nothing follows, and
//! says which failed.

use serde::Serialize;
use serde::de::DeserializeOwned;

/// FNV-1a, 64 bits: a byte changed in the store is refused rather than read as other values.
fn fnv1a(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, &b| {
        (h ^ u64::from(b)).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

/// `value` as bytes to store under the format tag `tag`.
pub(crate) fn seal<V: Serialize>(tag: &[u8; 8], value: &V) -> Vec<u8> {
    let body = postcard::to_allocvec(value).expect("the stored types always serialise");
    let mut bytes = tag.to_vec();
    bytes.extend(fnv1a(&body).to_le_bytes());
    bytes.extend(body);
    bytes
}

/// The value [`seal`] stored under `tag`, or why `bytes` are not one (a phrase that follows
/// "it": "does not begin with ...", "ends before its hash", ...).
pub(crate) fn unseal<V: DeserializeOwned>(tag: &[u8; 8], bytes: &[u8]) -> Result<V, String> {
    let rest = bytes.strip_prefix(tag).ok_or_else(|| {
        format!(
            "does not begin with the format tag \"{}\"",
            String::from_utf8_lossy(tag)
        )
    })?;
    let (hash, body) = rest
        .split_first_chunk::<8>()
        .ok_or("ends before its hash")?;
    if u64::from_le_bytes(*hash) != fnv1a(body) {
        return Err("does not match its hash".into());
    }
    let (value, rest): (V, &[u8]) =
        postcard::take_from_bytes(body).map_err(|e| format!("does not decode: {e}"))?;
    if !rest.is_empty() {
        return Err(format!("has {} bytes after its value", rest.len()));
    }
    Ok(value)
}
