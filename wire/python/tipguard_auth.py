"""tipguard's black channel (issue 34) for Python peers, standard library only: HMAC-SHA256
truncated to 16 bytes over every byte of a message before its `mac` field, in the message's
wire layout (the bytes in shared memory; wire/src/auth.rs is the reference, and
wire/tests/auth_mirror.rs checks this file against it).

    key = load_key("/run/credentials/tipguard-controller.service/command.key")  # this boot's
    refusal = verify_bytes(bytes(command), "command", key, SOURCE_SUPERVISOR)
    if refusal is not None: ...   # never heard: do not pass it to the gate

A receiver verifies its copy of a message before it reads any other field. Every process
signs and verifies under the boot's key, HMAC-SHA256(role key, "tipguard-boot-key-v1:" +
boot id), so that a message recorded in an earlier boot (CLOCK_MONOTONIC starts again) fails."""

import hashlib
import hmac
import os
import stat
import struct

MAC_LEN = 16
KEY_LEN = 32
SOURCE_SUPERVISOR = 1
SOURCE_OPERATOR = 2
BOOT_ID_FILE = "/proc/sys/kernel/random/boot_id"
BOOT_KEY_LABEL = b"tipguard-boot-key-v1:"

# message kind -> (size, offset of source_id, offset of mac); key_epoch follows source_id.
LAYOUTS = {
    "command": (96, 64, 80),
    "status": (352, 328, 336),
    "request": (64, 32, 48),
}


class BadKey(ValueError):
    """A key file that cannot be used; the message names the file."""


def parse_key(text):
    """(epoch, key bytes) of a key file's text, `EPOCH:HEX`."""
    epoch, sep, digits = text.strip().partition(":")
    if not sep:
        raise BadKey("a key is one line EPOCH:HEX: no colon")
    if not epoch or any(c not in "0123456789" for c in epoch) or not 0 < int(epoch) < 2**32:
        raise BadKey(f"epoch {epoch!r} is not a decimal from 1 to 2^32-1")
    if len(digits) != 2 * KEY_LEN or any(c not in "0123456789abcdefABCDEF" for c in digits):
        raise BadKey(f"the key is not {2 * KEY_LEN} hex digits")
    return int(epoch), bytes.fromhex(digits)


def for_boot(key, boot_id):
    """The boot's key (epoch, bytes) of a role key."""
    derived = hmac.new(key[1], BOOT_KEY_LABEL + boot_id.encode("ascii"), hashlib.sha256)
    return key[0], derived.digest()


def load_key(path):
    """This boot's key (epoch, bytes) of the role key in a key file; a file any user may read,
    or one that is not a key, is refused (BadKey, naming the file)."""
    try:
        mode = stat.S_IMODE(os.stat(path).st_mode)
        if mode & 0o007:
            raise BadKey(f"key file {path} has mode {mode:04o}, readable by every user")
        with open(path, encoding="ascii") as f:
            key = parse_key(f.read())
        with open(BOOT_ID_FILE, encoding="ascii") as f:
            boot_id = f.read().strip()
    except (OSError, ValueError) as e:  # UnicodeDecodeError is a ValueError; BadKey too
        raise BadKey(f"key file {path}: {e}") from None
    if not boot_id:
        raise BadKey(f"{BOOT_ID_FILE} is empty: the boot's key cannot be derived")
    return for_boot(key, boot_id)


def tag(key, covered):
    """The truncated HMAC of the covered bytes."""
    return hmac.new(key[1], covered, hashlib.sha256).digest()[:MAC_LEN]


def sign_bytes(raw, kind, key, source_id):
    """The message's bytes with its black channel set: source_id, key_epoch, mac."""
    size, at, mac_at = LAYOUTS[kind]
    if len(raw) != size:
        raise ValueError(f"a {kind} is {size} bytes, not {len(raw)}")
    out = bytearray(raw)
    struct.pack_into("<II", out, at, source_id, key[0])
    out[mac_at:size] = tag(key, bytes(out[:mac_at]))
    return bytes(out)


def verify_bytes(raw, kind, key, source_id):
    """None when the message's black channel holds, else why not (as the Rust refusals)."""
    size, at, mac_at = LAYOUTS[kind]
    if len(raw) != size:
        return f"a {kind} is {size} bytes, not {len(raw)}"
    found_source, epoch = struct.unpack_from("<II", raw, at)
    if epoch == 0:
        return "unsigned"
    if found_source != source_id:
        return f"wrong source {found_source}"
    if epoch != key[0]:
        return f"wrong epoch {epoch}"
    if not hmac.compare_digest(tag(key, bytes(raw[:mac_at])), bytes(raw[mac_at:size])):
        return "bad mac"
    return None


if __name__ == "__main__":
    # The mirror's driver (wire/tests/auth_mirror.rs): lines `KIND KEYHEX EPOCH SOURCE RAWHEX`;
    # answers `VERDICT SIGNEDHEX` (the verdict of the raw bytes, then the same bytes signed).
    import sys

    for line in sys.stdin:
        kind, key_hex, epoch, source, raw_hex = line.split()
        key = (int(epoch), bytes.fromhex(key_hex))
        if kind == "boot":
            # `boot KEYHEX EPOCH - BOOTID`: the derived key.
            print("derived", for_boot(key, raw_hex)[1].hex())
            continue
        raw = bytes.fromhex(raw_hex)
        verdict = verify_bytes(raw, kind, key, int(source)) or "ok"
        signed = sign_bytes(raw, kind, key, int(source)).hex()
        print(verdict.replace(" ", "_"), signed)
