//! Issue 34 item 2: the service units in deploy/ are what systemd accepts and run what exists.
//!
//! - `systemd-analyze verify` (Debian's systemd; `.ci/run` installs it) passes every unit with
//!   no output at all: it exits 0 on an unknown key or a bad value and only warns, so any
//!   warning fails here. The units are verified as copies whose `ExecStart=` program is this
//!   build's binary (the installed path does not exist on a build machine).
//! - Every `--flag` an `ExecStart=` passes is one its program's `--help` names.
//! - The supervisor's `WatchdogSec=` is below the controller's `--deadline-ms`, so the watchdog
//!   is a second stall detector, not a slower first one, and on (not 0, at least four
//!   heartbeats); the unit is `Type=notify` with `NotifyAccess=main`, `Restart=on-failure`
//!   and a crash-loop limit.
//! - `systemd-sysusers --dry-run` accepts deploy/sysusers.d and creates every unit's `User=`.

use std::path::{Path, PathBuf};
use std::process::Command;

use tipguard_tests::{TempDir, bin, root};

const UNITS: [&str; 4] = [
    "tipguard-supervisor.service",
    "tipguard-controller.service",
    "tipguard-monitor.service",
    "tipguard-imu.service",
];

fn unit_text(name: &str) -> String {
    let path = root().join("deploy/systemd").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A unit's `Key=` values in `[Service]`-style lines, continuation lines joined.
fn values(text: &str, key: &str) -> Vec<String> {
    let joined = text.replace("\\\n", " ");
    joined
        .lines()
        .filter_map(|l| l.trim().strip_prefix(&format!("{key}=")))
        .map(str::to_owned)
        .collect()
}

fn exec_start(text: &str) -> Vec<String> {
    let lines = values(text, "ExecStart");
    assert_eq!(lines.len(), 1, "one ExecStart: {lines:?}");
    lines[0].split_whitespace().map(str::to_owned).collect()
}

/// The build's binary for an installed program path.
fn built(program: &str) -> PathBuf {
    let name = Path::new(program).file_name().unwrap().to_str().unwrap();
    bin(name)
}

fn tool(name: &str) -> PathBuf {
    for dir in ["/usr/bin", "/bin", "/usr/sbin"] {
        let path = Path::new(dir).join(name);
        if path.is_file() {
            return path;
        }
    }
    panic!(
        "{name} is not installed: the units' test needs Debian's systemd package \
         (apt-get install systemd; .ci/run installs it)"
    );
}

/// Runs `command`: whether it succeeded, and all it printed (stdout, then stderr).
fn run(command: &mut Command) -> (bool, String) {
    let out = command.output().expect("the tool runs");
    let said = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    (out.status.success(), said)
}

#[test]
fn systemd_verifies_every_unit_without_a_warning() {
    let dir = TempDir::new("units");
    let mut copies = Vec::new();
    for name in UNITS {
        let text = unit_text(name);
        let program = exec_start(&text)[0].clone();
        let copy = text.replacen(
            &format!("ExecStart={program}"),
            &format!("ExecStart={}", built(&program).display()),
            1,
        );
        copies.push(dir.write(name, &copy));
    }
    let (ok, said) = run(Command::new(tool("systemd-analyze"))
        .args(["verify", "--man=no"])
        .args(&copies));
    assert!(
        ok && said.trim().is_empty(),
        "systemd-analyze verify: {said}"
    );
}

/// The check above can fail: a misspelt key is a warning it turns into a failure.
#[test]
fn a_misspelt_key_is_caught() {
    let dir = TempDir::new("units-misspelt");
    let text = unit_text("tipguard-supervisor.service");
    let program = exec_start(&text)[0].clone();
    let copy = text
        .replacen(
            &format!("ExecStart={program}"),
            &format!("ExecStart={}", built(&program).display()),
            1,
        )
        .replacen("WatchdogSec=", "WatchdogSecs=", 1);
    let path = dir.write("tipguard-supervisor.service", &copy);
    let (_, said) = run(Command::new(tool("systemd-analyze"))
        .args(["verify", "--man=no"])
        .arg(&path));
    assert!(said.contains("WatchdogSecs"), "{said}");
}

#[test]
fn every_flag_a_unit_passes_is_one_its_program_takes() {
    for name in UNITS {
        let args = exec_start(&unit_text(name));
        let program = built(&args[0]);
        // `tipguard SUBCOMMAND ...`: the subcommand's own help.
        let subcommand: Vec<&str> = if args[0].ends_with("/tipguard") {
            vec![args[1].as_str()]
        } else {
            Vec::new()
        };
        let help = Command::new(&program)
            .args(&subcommand)
            .arg("--help")
            .output()
            .expect("the program runs");
        assert!(help.status.success(), "{name}: {program:?} --help failed");
        let help = String::from_utf8_lossy(&help.stdout);
        for flag in args.iter().filter(|a| a.starts_with("--")) {
            let flag = flag.split('=').next().unwrap();
            assert!(
                help.contains(&format!("{flag} ")) || help.contains(&format!("{flag}\n")),
                "{name}: {} {} has no {flag}",
                args[0],
                subcommand.join(" ")
            );
        }
    }
}

#[test]
fn the_watchdog_is_below_the_controllers_deadline() {
    let supervisor = unit_text("tipguard-supervisor.service");
    let watchdog = values(&supervisor, "WatchdogSec");
    assert_eq!(watchdog.len(), 1, "{watchdog:?}");
    let watchdog_ms: f64 = match watchdog[0].strip_suffix("ms") {
        Some(ms) => ms.parse().unwrap(),
        None => watchdog[0].trim_end_matches('s').parse::<f64>().unwrap() * 1000.0,
    };
    let controller = exec_start(&unit_text("tipguard-controller.service"));
    let deadline_ms: f64 = controller
        .iter()
        .position(|a| a == "--deadline-ms")
        .map(|i| controller[i + 1].parse().unwrap())
        .expect("the controller unit names its --deadline-ms");
    assert!(
        watchdog_ms < deadline_ms,
        "WatchdogSec={watchdog_ms} ms is not below --deadline-ms {deadline_ms}"
    );
    // 0 turns the watchdog off; below four 10 ms heartbeats the supervisor refuses to start.
    assert!(
        watchdog_ms >= 40.0,
        "WatchdogSec={watchdog_ms} ms: off, or shorter than four heartbeats"
    );
}

/// The settings the supervisor's liveness and restart rest on, which `verify` accepts in any
/// form: the watchdog only works with `Type=notify` and the main process allowed to notify,
/// and a crash or watchdog kill must restart it (into the interlock).
#[test]
fn the_supervisor_unit_is_notify_with_a_restart() {
    let text = unit_text("tipguard-supervisor.service");
    for (key, want) in [
        ("Type", "notify"),
        ("NotifyAccess", "main"),
        ("Restart", "on-failure"),
    ] {
        assert_eq!(values(&text, key), [want], "{key}=");
    }
    let burst = values(&text, "StartLimitBurst");
    assert!(
        burst.len() == 1 && burst[0].parse::<u32>().is_ok_and(|b| b > 0),
        "a crash-loop limit: {burst:?}"
    );
}

/// The STPA row "process: controller restart" (ISO 14118, unexpected start-up): a controller
/// that crashed and was restarted by the service manager followed the running supervisor and
/// drove again on its next go, with nobody's act. Its unit must not restart it by itself: a
/// crashed controller stays stopped until the operator starts it (`systemctl start`), and that
/// start is the deliberate act. (The supervisor restarts itself into its own interlock.)
#[test]
fn a_crashed_controller_is_not_restarted_without_the_operator() {
    let text = unit_text("tipguard-controller.service");
    let restart = values(&text, "Restart");
    assert!(
        restart.is_empty() || restart == ["no"],
        "the controller unit restarts by itself: Restart={restart:?}"
    );
}

#[test]
fn sysusers_creates_every_units_user() {
    let dir = TempDir::new("sysusers");
    let conf = root().join("deploy/sysusers.d/tipguard.conf");
    let (ok, said) = run(Command::new(tool("systemd-sysusers"))
        .arg("--dry-run")
        .arg(format!("--root={}", dir.path().display()))
        .arg(&conf));
    assert!(ok, "{said}");
    let text = std::fs::read_to_string(&conf).unwrap();
    for name in UNITS {
        for user in values(&unit_text(name), "User") {
            assert!(
                text.lines()
                    .any(|l| l.split_whitespace().nth(1) == Some(user.as_str())),
                "{name}: User={user} is not in {}",
                conf.display()
            );
        }
    }
}
