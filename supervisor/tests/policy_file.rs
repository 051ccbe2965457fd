//! The supervisor's policy file is read through the bounded, regular-file-only loader.

use tipguard_fileio::testing::{mkfifo, within_20_s};
use tipguard_supervisor::runner::{InitError, load_policy, load_policy_for};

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

/// Issue 18 item 1: the guards take their geometry from the rover profile. A policy whose
/// geometry is another rover's is refused, naming the key, both values and both files; a policy
/// that agrees keeps its own figures; no policy at all takes the profile's geometry, and then
/// nothing is a placeholder.
#[test]
fn the_rover_profile_gives_the_geometry_and_a_policy_for_another_rover_is_refused() {
    let root = std::path::Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/.."));
    let policy = root.join("models/policy_sim.toml");
    let (asguard, husky) = (
        root.join("profiles/asguard.toml"),
        root.join("profiles/husky.toml"),
    );
    let error = load_policy_for(Some(&policy), Some(&husky)).unwrap_err();
    assert!(
        matches!(error, InitError::ProfileConflict { .. }),
        "{error:?}"
    );
    let text = error.to_string();
    for part in [
        "policy_sim.toml",
        "husky.toml",
        "tilt.track_m",
        "[0.5]",
        "[0.555",
    ] {
        assert!(text.contains(part), "{part} in: {text}");
    }
    let (config, rover) = load_policy_for(Some(&policy), Some(&asguard)).unwrap();
    assert_eq!(config, load_policy(Some(&policy)).unwrap());
    assert_eq!(rover.unwrap().name, "asguard");
    let out = logged(|| {
        let (config, _) = load_policy_for(None, Some(&husky)).unwrap();
        assert_eq!(config.tilt.track_m, 0.555_f32 as f64);
        assert_eq!(config.stability.mass_kg, 50.0);
    });
    assert!(!out.contains("PLACEHOLDER"), "{out}");
}

/// A profile whose rover no policy can guard (a centre of mass so high that the tip angle is
/// below the warning margin) is refused at start, naming the profile, not the model.
#[test]
fn a_profile_the_policy_cannot_guard_is_refused_naming_it() {
    let dir = std::env::temp_dir().join(format!("tipguard-profile-tall-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let tall = dir.join("tall.toml");
    std::fs::write(
        &tall,
        tipguard_profile::ASGUARD_TOML.replace(
            "chassis_com_over_hubs_m = 0.13333334",
            "chassis_com_over_hubs_m = 2.0",
        ),
    )
    .unwrap();
    let error = load_policy_for(None, Some(&tall)).unwrap_err();
    assert!(
        matches!(error, InitError::ProfileGeometry { .. }),
        "{error:?}"
    );
    assert!(error.to_string().contains("tall.toml"), "{error}");
    let _ = std::fs::remove_dir_all(&dir);
}
