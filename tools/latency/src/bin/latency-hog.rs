//! `latency-hog`: a CPU hog for the loaded runs of the latency benchmark. Spins (integer
//! arithmetic, no system calls) on one CPU for at most `--seconds`, or until SIGTERM.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Parser;
use tipguard_latency::args::seconds;
use tipguard_latency::clock::monotonic_ns;
use tipguard_supervisor::rt;

static STOP: AtomicBool = AtomicBool::new(false);

/// Spins on one CPU for a bounded time (at most 3600 s), or until SIGTERM.
#[derive(clap::Parser)]
#[command(name = "latency-hog")]
struct Options {
    /// How long to spin (s, within (0, 3600]).
    #[arg(long, value_name = "S", value_parser = seconds)]
    seconds: f64,
    /// The CPU to pin to.
    #[arg(long, value_name = "N")]
    cpu: Option<usize>,
}

fn main() -> ExitCode {
    let Options { seconds, cpu } = Options::parse();
    if let Some(cpu) = cpu
        && let Err(e) = rt::pin_to_cpu(cpu)
    {
        eprintln!(
            "latency-hog: cannot pin to CPU {cpu}: {e} ({})",
            rt::hint(&e)
        );
        return ExitCode::FAILURE;
    }
    rt::stop_on_signals(&STOP);
    let start = monotonic_ns();
    let end = start + (seconds * 1e9) as u64;
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    let mut rounds = 0u64;
    while !STOP.load(Ordering::Relaxed) && monotonic_ns() < end {
        for _ in 0..4096 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
        }
        x = std::hint::black_box(x);
        rounds += 1;
    }
    println!(
        "hog: seconds={:.3} rounds={rounds}",
        (monotonic_ns() - start) as f64 * 1e-9
    );
    ExitCode::SUCCESS
}
