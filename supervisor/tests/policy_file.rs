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

/// What the supervisor's log says while `f` runs (the `tracing` events, formatted).
fn logged(f: impl FnOnce()) -> String {
    #[derive(Clone, Default)]
    struct Capture(std::sync::Arc<std::sync::Mutex<Vec<u8>>>);
    impl std::io::Write for Capture {
        fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(buf);
            Ok(buf.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }
    let capture = Capture::default();
    let writer = capture.clone();
    let subscriber = tracing_subscriber::fmt()
        .with_ansi(false)
        .with_writer(move || writer.clone())
        .finish();
    tracing::subscriber::with_default(subscriber, f);
    let bytes = capture.0.lock().unwrap().clone();
    String::from_utf8(bytes).unwrap()
}

/// Issue 13 item 5: a supervisor started without the rover's geometry says so loudly, with
/// no policy file and with one that leaves the geometry to its placeholder defaults; a file
/// that sets it says nothing of the kind.
#[test]
fn a_supervisor_without_the_rovers_geometry_warns_that_it_is_a_placeholder() {
    let none = logged(|| {
        load_policy(None).unwrap();
    });
    assert!(
        none.contains("WARN") && none.contains("PLACEHOLDER rover geometry"),
        "{none}"
    );
    let dir = std::env::temp_dir().join(format!("tipguard-policy-geometry-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let partial = dir.join("partial.toml");
    std::fs::write(&partial, "extends = \"defaults\"\n[tilt]\ntrack_m = 0.8\n").unwrap();
    let out = logged(|| {
        load_policy(Some(&partial)).unwrap();
    });
    assert!(out.contains("PLACEHOLDER defaults"), "{out}");
    assert!(
        out.contains("tilt.com_height_m") && !out.contains("tilt.track_m,"),
        "{out}"
    );
    let shipped = concat!(env!("CARGO_MANIFEST_DIR"), "/../models/policy_sim.toml");
    let out = logged(|| {
        load_policy(Some(std::path::Path::new(shipped))).unwrap();
    });
    assert!(!out.contains("PLACEHOLDER"), "{out}");
    let _ = std::fs::remove_dir_all(&dir);
}
