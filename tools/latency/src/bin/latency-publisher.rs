//! `latency-publisher`: the benchmark's IMU. Publishes `--samples` ImuSamples at `--rate` Hz,
//! each stamped with CLOCK_MONOTONIC just before it is published, after a `go` line on stdin;
//! writes the stamps (u64 per sample) to `--stamps`. See the crate docs.

use std::io::{BufRead, Write};
use std::net::UdpSocket;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};

use tipguard_ipc::{Endpoint, Publisher, ServiceNames};
use tipguard_latency::clock::{monotonic_ns, set_timer_slack_ns, sleep_until_ns};
use tipguard_latency::pacer::Pacer;
use tipguard_latency::{ArgError, Args, Transport, files, udp};
use tipguard_latency::{FIFO, enter_realtime, fifo_priority, run_tool};
use tipguard_wire::ImuSample;

static STOP: AtomicBool = AtomicBool::new(false);

const USAGE: &str = "\
latency-publisher: the IMU of the latency benchmark.

USAGE: latency-publisher --transport iceoryx2|udp (--prefix NAME | --port PORT)
                         --rate HZ --samples N --stamps FILE [--cpu N] [--fifo PRIO]

Prints `ready` once its publisher exists, waits for a `go` line on stdin, publishes, writes the
stamps and prints a summary line (key=value).";

struct Options {
    transport: Transport,
    prefix: Option<String>,
    port: Option<u16>,
    rate_hz: u32,
    samples: usize,
    stamps: PathBuf,
    cpu: Option<usize>,
    fifo: Option<i32>,
}

fn parse(mut args: Args) -> Result<Options, ArgError> {
    let (mut transport, mut prefix, mut port, mut rate, mut samples, mut stamps) =
        (None, None, None, None, None, None);
    let (mut cpu, mut fifo) = (None, None);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--transport" => {
                transport =
                    Some(args.value_with("--transport", "iceoryx2 or udp", Transport::parse)?)
            }
            "--prefix" => prefix = Some(args.value("--prefix")?),
            "--port" => port = Some(args.parse("--port", "a port number")?),
            "--rate" => rate = Some(args.parse("--rate", "a rate in Hz (1 to 1000000)")?),
            "--samples" => samples = Some(args.parse("--samples", "a sample count")?),
            "--stamps" => stamps = Some(PathBuf::from(args.value("--stamps")?)),
            "--cpu" => cpu = Some(args.parse("--cpu", "a CPU number")?),
            "--fifo" => fifo = Some(args.value_with("--fifo", FIFO, fifo_priority)?),
            other => return Err(ArgError::Unknown(other.to_owned())),
        }
    }
    let rate_hz: u32 = rate.ok_or(ArgError::Required("--rate"))?;
    if !(1..=1_000_000).contains(&rate_hz) {
        return Err(ArgError::Invalid {
            flag: "--rate".into(),
            value: rate_hz.to_string(),
            expected: "a rate in Hz (1 to 1000000)",
        });
    }
    let transport = transport.ok_or(ArgError::Required("--transport"))?;
    match transport {
        Transport::Iceoryx2 if prefix.is_none() => return Err(ArgError::Required("--prefix")),
        Transport::Udp if port.is_none() => return Err(ArgError::Required("--port")),
        _ => {}
    }
    Ok(Options {
        transport,
        prefix,
        port,
        rate_hz,
        samples: samples.ok_or(ArgError::Required("--samples"))?,
        stamps: stamps.ok_or(ArgError::Required("--stamps"))?,
        cpu,
        fifo,
    })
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
    run_tool("latency-publisher", USAGE, parse, &STOP, run)
}
