//! The supervisor's policy file is read through the bounded, regular-file-only loader.

use tipguard_fileio::testing::{mkfifo, within_20_s};
use tipguard_supervisor::runner::{InitError, load_policy};

/// Regression (red team, issue 12 item 8): a FIFO given as `--policy` hung `tipguard
/// supervise` for ever (`read_to_string` waits for a writer). It is refused, naming the path.
#[test]
fn a_fifo_as_the_policy_is_refused_without_hanging() {
    let dir = std::env::temp_dir().join(format!("tipguard-policy-fifo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("policy.toml");
    let _ = std::fs::remove_file(&fifo);
    mkfifo(&fifo);
    let path = fifo.clone();
    let error = within_20_s("the policy FIFO", move || {
        load_policy(Some(&path)).map(|_| ())
    })
    .expect_err("a FIFO is not a policy file");
    assert!(matches!(error, InitError::Policy(_)), "{error:?}");
    assert!(
        error.to_string().contains("policy.toml"),
        "the message names the file: {error}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
