//! `latency-hog`: a CPU hog for the loaded runs of the latency benchmark. Spins (integer
//! arithmetic, no system calls) on one CPU for at most `--seconds`, or until SIGTERM.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use tipguard_latency::clock::monotonic_ns;
use tipguard_latency::{ArgError, Args};
use tipguard_supervisor::rt;

static STOP: AtomicBool = AtomicBool::new(false);

/// The longest a hog may run (s): it is bounded even if nobody stops it.
const MAX_SECONDS: f64 = 3600.0;

const USAGE: &str = "\
latency-hog: spins on one CPU for a bounded time.

USAGE: latency-hog --seconds S [--cpu N]     (S at most 3600)";

fn main() -> ExitCode {
    let mut args = Args::from_env();
    let (mut seconds, mut cpu) = (None, None);
    let parsed: Result<(), ArgError> = (|| {
        while let Some(arg) = args.next() {
            match arg.as_str() {
                "--seconds" => seconds = Some(args.parse::<f64>("--seconds", "a time in s")?),
                "--cpu" => cpu = Some(args.parse::<usize>("--cpu", "a CPU number")?),
                other => return Err(ArgError::Unknown(other.to_owned())),
            }
        }
        Ok(())
    })();
    let seconds = match (parsed, seconds) {
        (Err(e), _) => {
            eprintln!("latency-hog: {e}\n\n{USAGE}");
            return ExitCode::from(2);
        }
        (Ok(()), Some(s)) if s > 0.0 && s <= MAX_SECONDS => s,
        (Ok(()), _) => {
            eprintln!("latency-hog: --seconds must be within (0, {MAX_SECONDS}]\n\n{USAGE}");
            return ExitCode::from(2);
        }
    };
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
