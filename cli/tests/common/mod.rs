//! Helpers of the process tests: `tipguard` subcommands as child processes, a command
//! recorder on the test's side, trial and policy files. Deadlines are generous everywhere (this
//! VM stalls for up to 120 ms); the time semantics are tested with time passed in elsewhere.
#![allow(dead_code)] // each test binary uses a different subset

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex, mpsc};
use std::time::{Duration, Instant};

use tipguard_ipc::{
    Endpoint, IpcWaitSet, SafetyCommand, ServiceNames, Subscriber, Waiter, WakeMode, new_waitset,
};
use tipguard_policies::PolicyConfig;

pub const TIPGUARD: &str = env!("CARGO_BIN_EXE_tipguard");

/// The workspace root (the shipped models are under it).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// Service names apart from every other test's (tests run in parallel, in several binaries).
pub fn prefix(test: &str) -> String {
    format!("tipguard-clitest-{}-{test}", std::process::id())
}

/// A fresh directory for one test's files, removed on drop.
pub struct TempDir(PathBuf);

impl TempDir {
    pub fn new(test: &str) -> TempDir {
        let dir =
            std::env::temp_dir().join(format!("tipguard-clitest-{}-{test}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }

    pub fn path(&self) -> &Path {
        &self.0
    }

    /// Writes `config` as a policy file and returns its path.
    pub fn policy(&self, name: &str, config: &PolicyConfig) -> PathBuf {
        let path = self.0.join(name);
        std::fs::write(&path, config.to_toml_string()).unwrap();
        path
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// A `tipguard` subcommand as a child process: stdout lines arrive on a channel (and in a
/// transcript), stderr goes to a file. Killed and reaped on drop, however the test ends; the
/// output is printed when the test fails.
pub struct Proc {
    pub child: Child,
    lines: mpsc::Receiver<String>,
    transcript: Arc<Mutex<Vec<String>>>,
    stderr: PathBuf,
}

impl Proc {
    pub fn spawn(dir: &TempDir, args: &[&str]) -> Proc {
        let n = std::fs::read_dir(dir.path()).unwrap().count();
        let stderr = dir.path().join(format!("{}-{n}.err", args[0]));
        let mut child = Command::new(TIPGUARD)
            .current_dir(root())
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(std::fs::File::create(&stderr).unwrap())
            .spawn()
            .unwrap();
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

    pub fn stderr_text(&self) -> String {
        std::fs::read_to_string(&self.stderr).unwrap_or_default()
    }

    pub fn signal(&self, signal: libc::c_int) {
        // SAFETY: kill(2) on our own child's pid with a valid signal number.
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
            std::thread::sleep(Duration::from_millis(10));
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

/// The test's own command subscriber (a recorder beside the controllers).
pub struct Recorder {
    _endpoint: Endpoint,
    pub commands: Subscriber<SafetyCommand>,
    waitset: IpcWaitSet,
}

impl Recorder {
    pub fn new(prefix: &str) -> Recorder {
        let endpoint = Endpoint::new("test-recorder", ServiceNames::with_prefix(prefix)).unwrap();
        let commands = endpoint.subscriber::<SafetyCommand>().unwrap();
        Recorder {
            _endpoint: endpoint,
            commands,
            waitset: new_waitset().unwrap(),
        }
    }

    /// Receives commands until `done` says so and returns them all; panics after `within`.
    pub fn until(
        &self,
        within: Duration,
        mut done: impl FnMut(&SafetyCommand) -> bool,
    ) -> Vec<SafetyCommand> {
        let waiter = Waiter::new(WakeMode::Listener, &self.commands, &self.waitset).unwrap();
        let start = Instant::now();
        let mut seen = Vec::new();
        loop {
            while let Some(c) = self.commands.receive().unwrap() {
                seen.push(*c);
                if done(&c) {
                    return seen;
                }
            }
            assert!(
                start.elapsed() < within,
                "condition not met within {within:?}; last command: {:?}",
                seen.last()
            );
            let _ = waiter.wait(Duration::from_millis(10));
        }
    }
}

/// The shipped simulated-rover policy with a stale deadline this VM can keep (its stalls
/// reach 120 ms; a rover keeps 50 ms), as the demo runs it.
pub fn shipped_policy(stale_after_ms: f64) -> PolicyConfig {
    let mut config =
        tipguard_supervisor::runner::load_policy(Some(&root().join("models/policy_sim.toml")))
            .unwrap();
    config.sample_guard.stale_after_ms = stale_after_ms;
    config
}

/// [`shipped_policy`] with a learned detector that only warns: synthetic IMU streams are not
/// the motion the shipped model learned, so there the tilt guard, the sample guard and the
/// stale deadline decide the stops.
pub fn warning_only_policy(stale_after_ms: f64) -> PolicyConfig {
    let mut config = shipped_policy(stale_after_ms);
    config.detector.slow_down.enabled = false;
    config.detector.emergency_stop.enabled = false;
    config
}

/// The shipped model, trained on the default simulated dataset.
pub fn shipped_model() -> String {
    root()
        .join("models/paper_sim.json")
        .to_string_lossy()
        .into_owned()
}

/// A deterministic xorshift noise source, `amplitude` peak to peak.
pub fn noise(seed: u64, amplitude: f32) -> impl FnMut() -> f32 {
    let mut state = seed | 1;
    move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        ((state >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * amplitude
    }
}

/// A trial CSV of a level rover at rest with sensor noise on every axis (no axis stuck),
/// `seconds` long at 100 Hz.
pub fn write_rest_trial(dir: &TempDir, seconds: f64) -> PathBuf {
    let mut accel = noise(0x2545_F491_4F6C_DD1D, 0.02);
    let mut gyro = noise(0x9E37_79B9_7F4A_7C15, 0.002);
    let mut csv = String::from("t,ax,ay,az,gx,gy,gz\n");
    for i in 0..(seconds * 100.0) as usize {
        csv.push_str(&format!(
            "{:.2},{},{},{},{},{},{}\n",
            i as f64 * 0.01,
            accel(),
            accel(),
            9.81 + accel(),
            gyro(),
            gyro(),
            gyro()
        ));
    }
    let path = dir.path().join("rest.csv");
    std::fs::write(&path, csv).unwrap();
    path
}

/// A smooth, unlabelled six-axis trial of `n` samples at 100 Hz (for training tests).
pub fn write_trial(dir: &Path, name: &str, n: usize, seed: u64) {
    let samples = (0..n)
        .map(|i| {
            let t = i as f32 * 0.01 + seed as f32;
            let g = (t * 8.0).sin();
            [
                0.3 * g,
                0.2 * (t * 3.0).cos(),
                9.81 + 0.5 * g.abs(),
                0.1 * g,
                0.2 * (t * 5.0).sin(),
                0.05 * t.sin(),
            ]
        })
        .collect();
    let stamps = (0..n as u64).map(|i| i * 10_000_000).collect();
    let t = tipguard_trials::Trial::new(
        tipguard_trials::TrialMeta::named(name),
        stamps,
        samples,
        None,
        None,
    )
    .unwrap();
    std::fs::create_dir_all(dir).unwrap();
    t.write(dir.join(format!("{name}.csv"))).unwrap();
}
