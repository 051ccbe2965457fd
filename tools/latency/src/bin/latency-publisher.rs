//! `latency-publisher`: the benchmark's IMU. Publishes `--samples` ImuSamples at `--rate` Hz,
//! each stamped with CLOCK_MONOTONIC just before it is published, after a `go` line on stdin;
//! writes the stamps (u64 per sample) to `--stamps`. See the crate docs.

use std::io::{BufRead, Write};
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use tipguard_ipc::{Endpoint, Publisher, ServiceNames};
use tipguard_latency::args::{fifo, run_tool, transport};
use tipguard_latency::clock::{monotonic_ns, set_timer_slack_ns, sleep_until_ns};
use tipguard_latency::pacer::Pacer;
use tipguard_latency::{Transport, enter_realtime, files, udp};
use tipguard_wire::ImuSample;

static STOP: AtomicBool = AtomicBool::new(false);

/// The IMU of the latency benchmark. Prints `ready` once its publisher exists, waits for a
/// `go` line on stdin, publishes, writes the stamps and prints a summary line (key=value).
#[derive(clap::Parser)]
#[command(name = "latency-publisher")]
struct Options {
    /// Where the samples go.
    #[arg(long, value_name = "iceoryx2|udp", value_parser = transport)]
    transport: Transport,
    /// The iceoryx2 service prefix.
    #[arg(long, value_name = "NAME", required_if_eq("transport", "iceoryx2"))]
    prefix: Option<String>,
    /// The supervisor's UDP port on loopback.
    #[arg(long, required_if_eq("transport", "udp"))]
    port: Option<u16>,
    /// Samples a second.
    #[arg(long = "rate", value_name = "HZ", value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    rate_hz: u32,
    /// Samples to publish.
    #[arg(long, value_name = "N")]
    samples: usize,
    /// Where the stamps go (u64 per sample).
    #[arg(long, value_name = "FILE")]
    stamps: PathBuf,
    /// The CPU to pin to.
    #[arg(long, value_name = "N")]
    cpu: Option<usize>,
    /// SCHED_FIFO priority (1 to 99).
    #[arg(long, value_name = "PRIO", value_parser = fifo)]
    fifo: Option<i32>,
}

/// Where the samples go.
#[allow(clippy::large_enum_variant)] // one value per process, never moved in the loop
enum Sink {
    Iceoryx2 {
        publisher: Publisher<ImuSample>,
        /// The node the publisher lives on (kept alive with it).
        _endpoint: Endpoint,
    },
    Udp(UdpSocket),
}

impl Sink {
    /// # Real-time
    /// Does not block; iceoryx2 boxes a small state per loan (see `Publisher::publish`).
    fn publish(&self, sample: &ImuSample) -> Result<(), String> {
        match self {
            Sink::Iceoryx2 { publisher, .. } => {
                publisher.publish(sample).map_err(|e| e.to_string())
            }
            Sink::Udp(socket) => udp::send(socket, sample).map_err(|e| e.to_string()),
        }
    }
}

/// A level rover at rest with LSB-sized noise (xorshift), different on every axis and sample:
/// the sample guard's stuck-axis check never fires, the tilt guard sees 0 degrees.
struct Rest(u64);

impl Rest {
    fn noise(&mut self) -> f32 {
        let mut s = self.0;
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        self.0 = s;
        ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.02
    }

    fn sample(&mut self, seq: u64, stamp_ns: u64) -> ImuSample {
        let accel = [self.noise(), self.noise(), 9.81 + self.noise()];
        let gyro = [self.noise() * 0.1, self.noise() * 0.1, self.noise() * 0.1];
        ImuSample::new(seq, stamp_ns, accel, gyro)
    }
}

fn run(options: &Options) -> Result<(), String> {
    if let Err(e) = set_timer_slack_ns(1) {
        eprintln!("latency-publisher: cannot set the timer slack: {e}");
    }
    enter_realtime("latency-publisher", options.cpu, options.fifo)?;
    let sink = match options.transport {
        Transport::Iceoryx2 => {
            let prefix = options.prefix.as_deref().unwrap_or_default();
            let endpoint = Endpoint::new("latency-publisher", ServiceNames::with_prefix(prefix))
                .map_err(|e| e.to_string())?;
            let publisher = endpoint
                .publisher::<ImuSample>()
                .map_err(|e| e.to_string())?;
            Sink::Iceoryx2 {
                publisher,
                _endpoint: endpoint,
            }
        }
        Transport::Udp => {
            let port = options.port.unwrap_or_default();
            Sink::Udp(udp::connect_loopback(port).map_err(|e| format!("UDP to port {port}: {e}"))?)
        }
    };
    let mut stamps = vec![0u64; options.samples];
    println!("ready");
    std::io::stdout().flush().map_err(|e| e.to_string())?;
    let mut line = String::new();
    std::io::stdin()
        .lock()
        .read_line(&mut line)
        .map_err(|e| format!("reading stdin: {e}"))?;
    if line.trim() != "go" {
        return Err(format!("expected `go` on stdin, got {:?}", line.trim()));
    }

    let period_ns = 1_000_000_000 / u64::from(options.rate_hz);
    let start_ns = monotonic_ns() + 1_000_000;
    let mut pacer = Pacer::new(start_ns, period_ns);
    let mut rest = Rest(0x2545_F491_4F6C_DD1D);
    let (mut published, mut errors, mut first_error) = (0usize, 0u64, None);
    let mut last_stamp = 0u64;
    for (seq, slot) in stamps.iter_mut().enumerate() {
        if STOP.load(Ordering::Relaxed) {
            break;
        }
        sleep_until_ns(pacer.due_ns());
        let now = monotonic_ns();
        // Strictly increasing stamps: the sample guard rejects a stamp that does not advance.
        let stamp = now.max(last_stamp + 1);
        let sample = rest.sample(seq as u64, stamp);
        match sink.publish(&sample) {
            Ok(()) => {}
            Err(e) => {
                errors += 1;
                first_error.get_or_insert(e);
            }
        }
        *slot = stamp;
        last_stamp = stamp;
        published += 1;
        pacer.published(now);
    }
    let seconds = (monotonic_ns().saturating_sub(start_ns)) as f64 * 1e-9;
    stamps.truncate(published);
    files::write_u64s(&options.stamps, &stamps)
        .map_err(|e| format!("cannot write {}: {e}", options.stamps.display()))?;
    println!(
        "publisher: published={published} skipped_slots={} max_late_ns={} errors={errors} seconds={seconds:.3}",
        pacer.skipped(),
        pacer.max_late_ns()
    );
    if let Some(e) = first_error {
        eprintln!("latency-publisher: first publish error: {e}");
    }
    Ok(())
}

fn main() -> ExitCode {
    run_tool("latency-publisher", &STOP, run)
}
