//! Round trip IMU sample -> supervisor tick -> SafetyCommand, one sample in flight at a time,
//! through a real `tipguard-supervisor` process: a latency histogram per wake-up mode.
//!
//! ```text
//! cargo build -p tipguard-supervisor --release --examples --bins
//! target/release/examples/roundtrip target/release/tipguard-supervisor MODEL.json [N]
//! ```
//! The round trip is two IPC hops (this process -> supervisor -> this process), so it bounds
//! the one-way sample-to-command latency from above. Each mode's supervisor publishes its own
//! status; the tick's compute time (receive to publish) is read from the last status.

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use tipguard_ipc::{Endpoint, ServiceNames, Waiter, WakeMode, new_waitset};
use tipguard_wire::{CommandKind, ImuSample, SafetyCommand, SupervisorStatus};

fn percentile(sorted: &[u64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize] as f64 / 1000.0
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let (Some(supervisor), Some(model)) = (args.get(1), args.get(2)) else {
        eprintln!("usage: roundtrip SUPERVISOR_BINARY MODEL.json [SAMPLES]");
        std::process::exit(2);
    };
    let n: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(5000);
    println!(
        "| supervisor wake | client wake | samples | p50 us | p99 us | p99.9 us | max us | last tick us | tick max us |"
    );
    println!("|---|---|---|---|---|---|---|---|---|");
    for (mode, client) in [
        (WakeMode::WaitSet, WakeMode::WaitSet),
        (WakeMode::Listener, WakeMode::Listener),
        (WakeMode::BusyPoll, WakeMode::BusyPoll),
    ] {
        let prefix = format!("tipguard-roundtrip-{}-{}", std::process::id(), mode.name());
        let names = ServiceNames::with_prefix(&prefix);
        let endpoint = Endpoint::new("roundtrip", names).unwrap();
        let commands = endpoint.subscriber::<SafetyCommand>().unwrap();
        let statuses = endpoint.subscriber::<SupervisorStatus>().unwrap();
        let policy = std::env::temp_dir().join(format!("{prefix}.toml"));
        std::fs::write(
            &policy,
            "extends = \"defaults\"\n[sample_guard]\nstale_after_ms = 5000.0\n",
        )
        .unwrap();
        let store = std::env::temp_dir().join(format!("{prefix}.latch"));
        let _ = std::fs::remove_file(&store);
        tipguard_supervisor::latch::LatchFile::new(&store)
            .create_fresh()
            .unwrap();
        let mut child = Command::new(supervisor)
            .args(["--model", model, "--prefix", &prefix, "--wake", mode.name()])
            .arg("--latch-store")
            .arg(&store)
            .arg("--policy")
            .arg(&policy)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let imu = endpoint.publisher::<ImuSample>().unwrap();
        let waitset = new_waitset().unwrap();
        let waiter = Waiter::new(client, &commands, &waitset).unwrap();
        // Up: its first command.
        while commands.receive_latest().unwrap().is_none() {
            std::thread::sleep(Duration::from_millis(5));
        }
        let mut rtt = Vec::with_capacity(n);
        for i in 0..n as u64 {
            let w = (i % 7) as f32 * 1e-3;
            let sample = ImuSample::new(i, i * 10_000_000, [w, -w, 9.81 + w], [w, 0.001, -w]);
            let sent = Instant::now();
            imu.publish(&sample).unwrap();
            'wait: loop {
                let _ = waiter.wait(Duration::from_millis(100)).unwrap();
                while let Some(c) = commands.receive().unwrap() {
                    if c.kind() == Some(CommandKind::Sample) && c.sample_seq == i {
                        break 'wait;
                    }
                }
            }
            rtt.push(sent.elapsed().as_nanos() as u64);
        }
        std::thread::sleep(Duration::from_millis(50));
        let status = statuses.receive_latest().unwrap().unwrap_or_default();
        // SAFETY: kill with the pid of our own child and a valid signal.
        unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
        let _ = child.wait();
        let _ = std::fs::remove_file(&policy);
        tipguard_ipc::cleanup_dead_nodes();
        rtt.sort_unstable();
        let stages: Vec<String> = tipguard_wire::STAGE_NAMES
            .iter()
            .zip(status.stage_ns)
            .map(|(name, ns)| format!("{name} {:.1}", f64::from(ns) / 1000.0))
            .collect();
        eprintln!(
            "{}: last tick's stages (us): {}",
            mode.name(),
            stages.join(", ")
        );
        println!(
            "| {} | {} | {n} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |",
            mode.name(),
            client.name(),
            percentile(&rtt, 0.5),
            percentile(&rtt, 0.99),
            percentile(&rtt, 0.999),
            percentile(&rtt, 1.0),
            f64::from(status.tick_ns) / 1000.0,
            f64::from(status.tick_max_ns) / 1000.0,
        );
    }
}
