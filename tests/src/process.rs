//! The one child-process helper of every process test: a program started with its stdout lines
//! on a channel (and in a transcript) and its stderr in a file, so a pipe nobody reads can never
//! fill and block it; signalled, waited for with a deadline, and killed and reaped on drop
//! however the test ends, with the dead node's shared memory cleaned and the output printed when
//! the test failed.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use crate::fixtures::{TempDir, root, shipped_model};

/// A binary of the workspace built next to the running test (`target/<profile>/NAME`).
/// `cargo test --workspace` builds every binary before any test runs; a test run of one package
/// may not have, and then this panics saying what to build (it does not skip).
pub fn bin(name: &str) -> PathBuf {
    let exe = std::env::current_exe().expect("the test's own path");
    // target/<profile>/deps/<test>-<hash> -> target/<profile>/<name>
    let dir = exe
        .parent()
        .and_then(Path::parent)
        .expect("a test binary under target/<profile>/deps");
    let path = dir.join(name);
    assert!(
        path.is_file(),
        "{} is not built: run `cargo test --workspace` (it builds every binary first), or \
         `cargo build --workspace --bins` before this package's tests",
        path.display()
    );
    path
}

/// `tipguard ARGS` as a child process.
pub fn tipguard(dir: &TempDir, args: &[&str]) -> Proc {
    Proc::spawn(&bin("tipguard"), dir, args)
}

/// `tipguard supervise` (the runner of `tipguard-supervisor`) with the shipped model, `policy`,
/// the services of `prefix` and `extra` flags.
pub fn supervise(dir: &TempDir, prefix: &str, policy: &Path, extra: &[&str]) -> Proc {
    supervise_model(dir, Path::new(&shipped_model()), prefix, policy, extra)
}

/// [`supervise`] with another model file.
pub fn supervise_model(
    dir: &TempDir,
    model: &Path,
    prefix: &str,
    policy: &Path,
    extra: &[&str],
) -> Proc {
    let model = model.to_str().expect("a UTF-8 path");
    let policy = policy.to_str().expect("a UTF-8 path");
    let store = dir.latch_store();
    let mut args = vec![
        "supervise",
        "--model",
        model,
        "--policy",
        policy,
        "--prefix",
        prefix,
        "--latch-store",
        store.to_str().expect("a UTF-8 path"),
    ];
    args.extend_from_slice(extra);
    tipguard(dir, &args)
}

/// A child process; see the module.
pub struct Proc {
    /// The child (its id for /proc and signals).
    pub child: Child,
    lines: mpsc::Receiver<String>,
    transcript: Arc<Mutex<Vec<String>>>,
    stderr: PathBuf,
}

impl Proc {
    /// Starts `program` with `args` in the workspace root, its stderr in a file in `dir`.
    pub fn spawn(program: &Path, dir: &TempDir, args: &[&str]) -> Proc {
        Proc::spawn_with(Command::new(program).args(args), dir)
    }

    /// Starts a prepared command (extra environment, say) as [`Proc::spawn`] does.
    pub fn spawn_with(command: &mut Command, dir: &TempDir) -> Proc {
        let n = std::fs::read_dir(dir.path()).unwrap().count();
        let name = Path::new(command.get_program())
            .file_name()
            .map_or_else(|| "child".into(), |n| n.to_string_lossy().into_owned());
        let stderr = dir.path().join(format!("{name}-{n}.err"));
        let mut child = command
            .current_dir(root())
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .unwrap_or_else(|e| panic!("cannot start {:?}: {e}", command.get_program()));
        let stdout = child.stdout.take().unwrap();
        let (tx, lines) = mpsc::channel();
        let transcript = Arc::new(Mutex::new(Vec::new()));
        let copy = Arc::clone(&transcript);
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                copy.lock().unwrap().push(line.clone());
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Proc {
            child,
            lines,
            transcript,
            stderr,
        }
    }

    /// The next stdout line containing `text`, within `within`.
    pub fn expect(&self, text: &str, within: Duration) -> String {
        let start = Instant::now();
        let mut seen = Vec::new();
        while let Some(left) = within.checked_sub(start.elapsed()) {
            match self.lines.recv_timeout(left) {
                Ok(line) if line.contains(text) => return line,
                Ok(line) => seen.push(line),
                Err(mpsc::RecvTimeoutError::Timeout) => break,
                Err(mpsc::RecvTimeoutError::Disconnected) => {
                    std::thread::sleep(Duration::from_millis(10));
                    break;
                }
            }
        }
        panic!(
            "no line with {text:?} within {within:?}; saw {seen:#?}\nstderr: {}",
            self.stderr_text()
        );
    }

    /// Every stdout line so far.
    pub fn transcript(&self) -> Vec<String> {
        self.transcript.lock().unwrap().clone()
    }

    /// Its stderr so far.
    pub fn stderr_text(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    /// Sends `signal` (SIGTERM, SIGKILL, SIGSTOP, ...).
    #[allow(unsafe_code)]
    pub fn signal(&self, signal: libc::c_int) {
        // SAFETY: kill(2) on our own child's pid (not reaped before drop) and a valid signal.
        unsafe { libc::kill(self.child.id() as libc::pid_t, signal) };
    }

    /// Waits for the exit (panics after `within`); returns (success, stdout, stderr).
    pub fn finish(mut self, within: Duration) -> (bool, String, String) {
        let start = Instant::now();
        let status = loop {
            if let Some(status) = self.child.try_wait().unwrap() {
                break status;
            }
            assert!(
                start.elapsed() < within,
                "the process did not exit within {within:?}"
            );
            std::thread::sleep(Duration::from_millis(5));
        };
        // The reader thread ends at EOF; give it a moment to take the last lines.
        let end = Instant::now();
        while self.lines.recv_timeout(Duration::from_millis(50)).is_ok()
            && end.elapsed() < Duration::from_secs(5)
        {}
        (
            status.success(),
            self.transcript().join("\n"),
            self.stderr_text(),
        )
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
        // A killed peer cannot remove its shared memory; its dead node is cleaned here.
        tipguard_ipc::cleanup_dead_nodes();
        if std::thread::panicking() {
            eprintln!(
                "--- child stdout:\n{}\n--- child stderr:\n{}",
                self.transcript().join("\n"),
                self.stderr_text()
            );
        }
    }
}
