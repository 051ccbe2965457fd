//! `latency-controller`: the benchmark's motion controller (a probe). Receives SafetyCommands
//! and notes when the command of each sample arrived (CLOCK_MONOTONIC right after the
//! receive); on SIGTERM writes the receipts (u64 per sample, 0 = none) and a summary line.

use std::io::Write;
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use tipguard_ipc::{Endpoint, ServiceNames, Waiter, Wake as Woken, WakeMode, new_waitset};
use tipguard_latency::args::{fifo, run_tool, transport, wake};
use tipguard_latency::clock::monotonic_ns;
use tipguard_latency::probe::Probe;
use tipguard_latency::udp::{self, RECV_BUFFER_BYTES, Recv};
use tipguard_latency::{Transport, Wake, enter_realtime, files};
use tipguard_wire::SafetyCommand;
use tipguard_wire::auth::{COMMAND_KEY_FILE, MacKey, source, verify};

static STOP: AtomicBool = AtomicBool::new(false);

/// How long one busy-poll spin lasts before the stop flag is checked again.
const SPIN: Duration = Duration::from_millis(10);
/// How long one event-mode sleep lasts at most (SIGTERM ends it at once). Longer than the
/// supervisor's 10 ms heartbeat, so a sleep that times out with commands queued is a lost
/// wake-up, not a command that came as the timeout fell.
const SLEEP: Duration = Duration::from_millis(100);

/// The controller (probe) of the latency benchmark. Prints `ready` (UDP: `ready port=PORT`,
/// its bound loopback port) once subscribed; on SIGTERM or SIGINT writes the receipts and
/// prints a summary line (key=value).
#[derive(clap::Parser)]
#[command(name = "latency-controller")]
struct Options {
    /// Where the commands come from.
    #[arg(long, value_name = "iceoryx2|udp", value_parser = transport)]
    transport: Transport,
    /// The iceoryx2 service prefix.
    #[arg(long, value_name = "NAME", required_if_eq("transport", "iceoryx2"))]
    prefix: Option<String>,
    /// How to wait for a command.
    #[arg(long, value_name = "event|busy-poll", value_parser = wake)]
    wake: Wake,
    /// Samples of the run (the receipts' length).
    #[arg(long, value_name = "N")]
    samples: usize,
    /// Where the receipts go (u64 per sample, 0 = none).
    #[arg(long, value_name = "FILE")]
    receipts: PathBuf,
    /// The CPU to pin to.
    #[arg(long, value_name = "N")]
    cpu: Option<usize>,
    /// SCHED_FIFO priority (1 to 99).
    #[arg(long, value_name = "PRIO", value_parser = fifo)]
    fifo: Option<i32>,
    /// The key directory: every command is verified under its command key before its
    /// receipt.
    #[arg(long, value_name = "DIR")]
    keys: Option<PathBuf>,
}

fn ready(line: &str) -> Result<(), String> {
    println!("{line}");
    std::io::stdout().flush().map_err(|e| e.to_string())
}

/// Failures while receiving, counted (the loop goes on).
#[derive(Default)]
struct Errors {
    receive: u64,
    malformed: u64,
    /// Event mode, iceoryx2: sleeps that timed out although commands were queued (lost
    /// wake-ups).
    timeouts_with_commands: u64,
}

/// The iceoryx2 loop: a WaitSet on the command event (`event`) or a spin on the queue.
///
/// # Real-time
/// The loop does not allocate (beyond iceoryx2's WaitSet, see `Waiter::wait`) or lock.
fn run_iceoryx2(options: &Options, probe: &mut Probe) -> Result<Errors, String> {
    let prefix = options.prefix.as_deref().unwrap_or_default();
    let endpoint = Endpoint::new("latency-controller", ServiceNames::with_prefix(prefix))
        .map_err(|e| e.to_string())?;
    let commands = endpoint
        .subscriber::<SafetyCommand>()
        .map_err(|e| e.to_string())?;
    let key = options
        .keys
        .as_ref()
        .map(|dir| MacKey::load(&dir.join(COMMAND_KEY_FILE)))
        .transpose()
        .map_err(|e| format!("--keys: {e}"))?;
    let waitset = new_waitset().map_err(|e| e.to_string())?;
    let mode = match options.wake {
        Wake::Event => WakeMode::WaitSet,
        Wake::BusyPoll => WakeMode::BusyPoll,
    };
    let waiter = Waiter::new(mode, &commands, &waitset).map_err(|e| e.to_string())?;
    ready("ready")?;
    let mut errors = Errors::default();
    while !STOP.load(Ordering::Relaxed) {
        let woken = waiter.wait(match options.wake {
            Wake::Event => SLEEP,
            Wake::BusyPoll => SPIN,
        });
        match woken {
            Ok(Woken::TimedOut) if options.wake == Wake::Event && commands.has_samples() => {
                errors.timeouts_with_commands += 1
            }
            Ok(_) => {}
            Err(_) => errors.receive += 1,
        }
        loop {
            let mut failed = false;
            loop {
                match commands.receive() {
                    Ok(Some(sample)) => {
                        // As a controller does: a copy, verified before it is acted on.
                        let command = *sample;
                        drop(sample);
                        if let Some(key) = &key
                            && verify(&command, key, source::SUPERVISOR).is_err()
                        {
                            errors.malformed += 1;
                            continue;
                        }
                        let now = monotonic_ns();
                        probe.record(&command, now);
                    }
                    Ok(None) => break,
                    Err(_) => {
                        errors.receive += 1;
                        failed = true;
                        break;
                    }
                }
            }
            if failed || options.wake == Wake::BusyPoll {
                break;
            }
            // iceoryx2 0.10 race (iceoryx2-cal `event/common.rs`): a listener drains its
            // socket after resetting the notification state, so a notifier that sends in
            // between leaves the state "notified" with the socket empty, and every later
            // notify is skipped: a WaitSet then only wakes on its timeout. `Waiter::wait`
            // consumes events only after a notified wake-up, so the state stays stuck.
            // Resetting it here before every sleep, and draining whatever arrived meanwhile,
            // keeps this probe's wake-ups intact. The supervisor's own Waiter has no such
            // reset (see tools/latency/README.md).
            let _ = commands.listener().try_wait(|_| {});
            if !commands.has_samples() {
                break;
            }
        }
    }
    Ok(errors)
}

/// The UDP loop: `ppoll` on the socket (`event`) or a spin on a non-blocking `recv`.
///
/// # Real-time
/// The loop does not allocate or lock.
fn run_udp(options: &Options, probe: &mut Probe) -> Result<Errors, String> {
    let socket: UdpSocket = udp::bind_loopback(0).map_err(|e| format!("UDP bind: {e}"))?;
    let port = udp::port_of(&socket).map_err(|e| e.to_string())?;
    ready(&format!("ready port={port}"))?;
    let mut buffer = [0u8; RECV_BUFFER_BYTES];
    let mut errors = Errors::default();
    while !STOP.load(Ordering::Relaxed) {
        if options.wake == Wake::Event && udp::wait_readable(&socket, SLEEP).is_err() {
            errors.receive += 1;
        }
        loop {
            match udp::try_recv::<SafetyCommand>(&socket, &mut buffer) {
                Ok(Recv::Message(command)) => {
                    let now = monotonic_ns();
                    probe.record(&command, now);
                }
                Ok(Recv::Malformed { .. }) => errors.malformed += 1,
                Ok(Recv::Empty) => break,
                Err(_) => {
                    errors.receive += 1;
                    break;
                }
            }
        }
        if options.wake == Wake::BusyPoll {
            core::hint::spin_loop();
        }
    }
    Ok(errors)
}

fn run(options: &Options) -> Result<(), String> {
    enter_realtime("latency-controller", options.cpu, options.fifo)?;
    let mut probe = Probe::new(options.samples);
    let errors = match options.transport {
        Transport::Iceoryx2 => run_iceoryx2(options, &mut probe)?,
        Transport::Udp => run_udp(options, &mut probe)?,
    };
    files::write_u64s(&options.receipts, probe.receipts_ns())
        .map_err(|e| format!("cannot write {}: {e}", options.receipts.display()))?;
    let c = probe.counts();
    println!(
        "controller: commands={} samples={} heartbeats={} deadlines={} other={} duplicates={} out_of_range={} command_gaps={} receive_errors={} malformed={} timeouts_with_commands={}",
        c.commands,
        c.samples,
        c.heartbeats,
        c.deadlines,
        c.other,
        c.duplicates,
        c.out_of_range,
        c.command_gaps,
        errors.receive,
        errors.malformed,
        errors.timeouts_with_commands
    );
    Ok(())
}

fn main() -> ExitCode {
    run_tool("latency-controller", &STOP, run)
}
