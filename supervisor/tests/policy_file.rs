//! The supervisor's policy file is read through the bounded, regular-file-only loader.

use std::sync::mpsc;
use std::time::Duration;

use tipguard_supervisor::runner::{InitError, load_policy};

/// Regression (red team, issue 12 item 8): a FIFO given as `--policy` hung `tipguard
/// supervise` for ever (`read_to_string` waits for a writer). It is refused, naming the path.
#[test]
fn a_fifo_as_the_policy_is_refused_without_hanging() {
    let dir = std::env::temp_dir().join(format!("tipguard-policy-fifo-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("policy.toml");
    let _ = std::fs::remove_file(&fifo);
    let made = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .expect("mkfifo runs");
    assert!(made.success(), "mkfifo {}", fifo.display());
    let (tx, rx) = mpsc::channel();
    let path = fifo.clone();
    std::thread::spawn(move || {
        let _ = tx.send(load_policy(Some(&path)).map(|_| ()));
    });
    let outcome = rx
        .recv_timeout(Duration::from_secs(20))
        .expect("load_policy hung on the FIFO (no writer ever comes)");
    let error = outcome.expect_err("a FIFO is not a policy file");
    assert!(matches!(error, InitError::Policy(_)), "{error:?}");
    assert!(
        error.to_string().contains("policy.toml"),
        "the message names the file: {error}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
