//! Loading a policy file from disk: only a regular file of at most 1 MiB.

use std::path::Path;

use tipguard_fileio::ReadFileError;
use tipguard_fileio::testing::{TempDir, mkfifo, within_20_s};
use tipguard_policies::{ConfigError, LoadPolicyError, POLICY_MAX_BYTES, PolicyConfig};

#[test]
fn the_shipped_policies_load_complete() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    for path in [
        root.join("policy.default.toml"),
        root.join("../models/policy_sim.toml"),
    ] {
        let loaded = PolicyConfig::load(&path).unwrap();
        assert!(loaded.defaulted.is_empty(), "{}", path.display());
    }
}

/// Red team, issue 12 item 8: a FIFO as the policy hung for ever, /dev/zero grew until out of
/// memory, /dev/null loaded as an empty policy (every key at its default).
#[test]
fn regression_a_fifo_or_device_as_the_policy_is_refused_without_hanging() {
    let dir = TempDir::new("policy-load-fifo");
    let fifo = dir.0.join("policy.toml");
    mkfifo(&fifo);
    let error = within_20_s("fifo", {
        let fifo = fifo.clone();
        move || PolicyConfig::load(&fifo)
    })
    .unwrap_err();
    assert_eq!(
        error.to_string(),
        format!(
            "cannot read policy file: {} is a FIFO, not a regular file",
            fifo.display()
        )
    );
    for device in ["/dev/zero", "/dev/null"] {
        match within_20_s(device, move || PolicyConfig::load(device)) {
            Err(LoadPolicyError::Read {
                source: ReadFileError::NotRegular { kind, .. },
                ..
            }) => assert_eq!(kind, "a character device"),
            other => panic!("{device}: expected NotRegular, got {other:?}"),
        }
    }
}

#[test]
fn a_policy_over_the_size_cap_is_refused() {
    let dir = TempDir::new("policy-load-cap");
    let path = dir.0.join("huge.toml");
    std::fs::File::create(&path)
        .unwrap()
        .set_len(POLICY_MAX_BYTES + 1)
        .unwrap();
    assert_eq!(POLICY_MAX_BYTES, 1 << 20);
    let error = PolicyConfig::load(&path).unwrap_err();
    assert!(
        matches!(
            error,
            LoadPolicyError::Read {
                source: ReadFileError::TooLarge { .. },
                ..
            }
        ),
        "{error}"
    );
}

#[test]
fn an_invalid_policy_names_the_file_and_the_problem() {
    let dir = TempDir::new("policy-load-invalid");
    let path = dir.0.join("empty.toml");
    std::fs::write(&path, "").unwrap();
    match PolicyConfig::load(&path) {
        Err(LoadPolicyError::Invalid {
            path: p,
            source: ConfigError::MissingKeys { .. },
        }) => assert_eq!(p, path),
        other => panic!("expected MissingKeys, got {other:?}"),
    }
}
