//! The drive gate's C mirror (`TipguardGate` in `include/tipguard.h`) and Python mirror
//! (`python/tipguard_gate.py`) give the answers of the Rust gate (`tipguard-gate`), the one
//! the Rust controller runs: the same scripts of commands and clock readings (configs,
//! admissions, speed queries, with refusals, stale stamps, clocks going back, permits past
//! the deadline) go through all three, and every line must agree.
//!
//! Needs a C compiler (`cc`) and `python3`; `.ci/run` makes sure of both. Without either the
//! test fails and names what is missing: a mirror that is not checked is not a mirror.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;

use common::run;

use tipguard_gate::{Command as GateCommand, Gate, GateConfig};

const MS: u64 = 1_000_000;

/// xorshift64*: a fixed, seedable stream, so a failing script can be printed and rerun.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn pick<T: Copy>(&mut self, items: &[T]) -> T {
        items[(self.next() % items.len() as u64) as usize]
    }
    fn chance(&mut self, per_mille: u64) -> bool {
        self.next() % 1000 < per_mille
    }
}

/// One script: a few gates, each fed a few hundred events. Returns the script's lines and the
/// Rust gate's answers.
fn script(seed: u64) -> (String, String) {
    let mut rng = Rng(seed | 1);
    let mut lines = String::new();
    let mut answers = String::new();
    for _ in 0..4 {
        let deadline_ns = rng.pick(&[20 * MS, 200 * MS, 2000 * MS, 0, 2001 * MS]);
        let ceiling = rng.pick(&[0.5f32, 0.0, 1.0, 0.3, f32::NAN, 1.5]);
        let shared = rng.chance(500);
        lines += &format!(
            "config {deadline_ns} {:08x} {}\n",
            ceiling.to_bits(),
            u8::from(shared)
        );
        let Ok(config) = GateConfig::new(deadline_ns, ceiling, shared) else {
            answers += "config bad\n";
            continue;
        };
        answers += "config ok\n";
        let mut gate = Gate::new(config);
        let mut now: u64 = 1_000 * MS;
        let mut run: u64 = 0x5EED;
        let mut seq: u64 = 0;
        let mut origin: u128 = 0xA11CE;
        for _ in 0..300 {
            now = if rng.chance(30) {
                now - 5 * MS // a clock that goes back
            } else {
                now + rng.pick(&[0, MS, 9 * MS, 10 * MS, 30 * MS, 60 * MS])
            };
            if rng.chance(300) {
                lines += &format!("speed {now}\n");
                answers += &format!("speed {:08x}\n", (gate.speed(now) + 0.0).to_bits());
                continue;
            }
            // Each way to a refusal a few times per thousand events, so most gates live long
            // enough to grant, renew and expire many permits first.
            seq = match rng.next() % 1000 {
                0..=2 => seq.saturating_sub(1), // back
                3 => 0,
                4..=40 => seq + 5, // lost commands
                _ => seq + 1,
            };
            if rng.chance(3) {
                origin += 1; // a second source
            }
            let fresh_start = rng.chance(5);
            if fresh_start || rng.chance(2) {
                run += 1; // a restarted supervisor, with or without a fresh start
            }
            if fresh_start {
                seq = 0;
            }
            let run_id = if rng.chance(2) { 0 } else { run };
            let delay = rng.pick(&[0i64, 0, 5, 45, 100, -20]);
            let stamp_ns = now.saturating_add_signed(-delay * MS as i64);
            let c = GateCommand {
                run_id,
                seq,
                stamp_ns,
                permit_ns: rng.pick(&[0u32, 10, 50, 50, 50, 300, 3000]) * MS as u32,
                speed_scale: rng.pick(&[1.0f32, 1.0, 0.5, 0.25, 0.0, 1.5, -1.0, -0.0, f32::NAN]),
                level: rng.pick(&[0u8, 0, 0, 1, 2, 2, 3, 4]),
                kind: if fresh_start {
                    3
                } else {
                    rng.pick(&[0u8, 0, 0, 1, 2, 3, 4, 5, 6])
                },
                version: if rng.chance(3) { 2 } else { 3 },
            };
            lines += &format!(
                "admit {} {} {} {} {:08x} {} {} {} {} {} {now}\n",
                c.run_id,
                c.seq,
                c.stamp_ns,
                c.permit_ns,
                c.speed_scale.to_bits(),
                c.level,
                c.kind,
                c.version,
                (origin >> 64) as u64,
                origin as u64
            );
            let code = match gate.admit(&c, origin, now) {
                Ok(_) => 0,
                Err(refusal) => refusal_code(refusal),
            };
            answers += &format!("admit {code} {:08x}\n", (gate.speed(now) + 0.0).to_bits());
        }
    }
    (lines, answers)
}

fn refusal_code(refusal: tipguard_gate::Refusal) -> u8 {
    use tipguard_gate::Refusal::*;
    match refusal {
        WrongVersion { .. } => 1,
        ForeignOrigin { .. } => 2,
        NewRunWithoutStart { .. } => 3,
        SequenceBack { .. } => 4,
        NoRun { .. } => 5,
    }
}

fn c_driver() -> PathBuf {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let binary = Path::new(env!("CARGO_TARGET_TMPDIR")).join("tipguard_gate_driver");
    let output = Command::new("cc")
        .args(["-std=c99", "-Wall", "-Wextra", "-Werror", "-O1", "-I"])
        .arg(dir.join("include"))
        .arg(dir.join("tests/gate_driver.c"))
        .arg("-o")
        .arg(&binary)
        .output()
        .unwrap_or_else(|e| panic!("no C compiler (`cc`): {e}; install gcc"));
    assert!(
        output.status.success(),
        "the C gate does not compile:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    binary
}

fn first_difference(name: &str, script: &str, expected: &str, found: &str) {
    for (k, (e, f)) in expected.lines().zip(found.lines()).enumerate() {
        assert_eq!(
            e,
            f,
            "{name} differs from the Rust gate at line {k}: {}",
            script.lines().nth(k).unwrap_or("")
        );
    }
    assert_eq!(
        expected.lines().count(),
        found.lines().count(),
        "{name}: line count"
    );
}

#[test]
fn the_c_and_python_gates_answer_as_the_rust_gate() {
    let c = c_driver();
    let python = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/gate_driver.py");
    let mut admitted = 0;
    let mut moving = 0;
    for seed in 1..=12u64 {
        let (lines, answers) = script(seed * 0x9E37_79B9);
        admitted += answers
            .lines()
            .filter(|l| l.starts_with("admit 0 "))
            .count();
        moving += answers
            .lines()
            .filter(|l| !l.ends_with(" 00000000") && !l.starts_with("config"))
            .count();
        first_difference("the C gate", &lines, &answers, &run(&c, &[], &lines));
        first_difference(
            "the Python gate",
            &lines,
            &answers,
            &run(Path::new("python3"), &[&python], &lines),
        );
    }
    // The scripts reach the interesting states: commands admitted, and the drive moving.
    assert!(admitted > 500, "{admitted} admissions");
    assert!(moving > 200, "{moving} answers with motion");
}
