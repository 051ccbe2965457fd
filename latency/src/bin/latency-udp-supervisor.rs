//! `latency-udp-supervisor`: the UDP baseline of the latency benchmark. The supervisor's own
//! tick and loop (`tipguard_latency::udp_supervisor`) with UDP loopback datagrams in place of
//! iceoryx2 shared memory.

use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use tipguard_latency::udp_supervisor::{self, UdpOptions};
use tipguard_latency::{ArgError, Args, Wake};
use tipguard_supervisor::alloc::TickAllocator;
use tipguard_supervisor::runner::{DEFAULT_BUDGET_NS, DEFAULT_HEARTBEAT_NS};

#[global_allocator]
static ALLOCATOR: TickAllocator = TickAllocator;

static SHUTDOWN: AtomicBool = AtomicBool::new(false);

const USAGE: &str = "\
latency-udp-supervisor: tipguard's tick behind UDP loopback sockets (the benchmark's baseline).

USAGE: latency-udp-supervisor --model FILE --command-port PORT --status-port PORT [OPTIONS]

  --model FILE          model file (JSON), required
  --policy FILE         policy file (TOML); default: the documented defaults
  --listen-port PORT    loopback port for IMU samples (default 0: any; printed as `ready port=N`)
  --command-port PORT   loopback port of the controller, required
  --status-port PORT    loopback port of the status monitor, required
  --budget-us N         per-tick compute budget, microseconds (default 1000)
  --heartbeat-ms N      command interval without samples, ms (default 10)
  --wake MODE           event (ppoll, default) or busy-poll
  --cpu N               pin the tick thread to CPU N
  --fifo PRIO           SCHED_FIFO at priority PRIO (1-99)
  --mlockall            lock all memory

Stops on SIGINT or SIGTERM, sending a final EmergencyStop. Exit code 2: refused to start.";

fn parse(mut args: Args) -> Result<UdpOptions, ArgError> {
    let mut model = None;
    let (mut command_port, mut status_port) = (None, None);
    let mut options = UdpOptions {
        model: PathBuf::new(),
        policy: None,
        listen_port: 0,
        command_port: 0,
        status_port: 0,
        budget_ns: DEFAULT_BUDGET_NS,
        heartbeat_ns: DEFAULT_HEARTBEAT_NS,
        wake: Wake::Event,
        cpu: None,
        fifo_priority: None,
        lock_memory: false,
    };
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--model" => model = Some(PathBuf::from(args.value("--model")?)),
            "--policy" => options.policy = Some(PathBuf::from(args.value("--policy")?)),
            "--listen-port" => {
                options.listen_port = args.parse("--listen-port", "a port number")?
            }
            "--command-port" => command_port = Some(args.parse("--command-port", "a port number")?),
            "--status-port" => status_port = Some(args.parse("--status-port", "a port number")?),
            "--budget-us" => {
                let us: u64 = args.parse("--budget-us", "a whole number of microseconds")?;
                options.budget_ns = us.saturating_mul(1000);
            }
            "--heartbeat-ms" => {
                let ms: u64 = args.parse("--heartbeat-ms", "a whole number of ms (at least 1)")?;
                if ms == 0 {
                    return Err(ArgError::Invalid {
                        flag: "--heartbeat-ms".into(),
                        value: "0".into(),
                        expected: "a whole number of ms (at least 1)",
                    });
                }
                options.heartbeat_ns = ms.saturating_mul(1_000_000);
            }
            "--wake" => {
                let v = args.value("--wake")?;
                options.wake = Wake::parse(&v).ok_or(ArgError::Invalid {
                    flag: "--wake".into(),
                    value: v,
                    expected: "event or busy-poll",
                })?;
            }
            "--cpu" => options.cpu = Some(args.parse("--cpu", "a CPU number")?),
            "--fifo" => {
                let p: i32 = args.parse("--fifo", "a priority (1 to 99)")?;
                if !(1..=99).contains(&p) {
                    return Err(ArgError::Invalid {
                        flag: "--fifo".into(),
                        value: p.to_string(),
                        expected: "a priority (1 to 99)",
                    });
                }
                options.fifo_priority = Some(p);
            }
            "--mlockall" => options.lock_memory = true,
            "-h" | "--help" => return Err(ArgError::Unknown(arg)),
            other => return Err(ArgError::Unknown(other.to_owned())),
        }
    }
    options.model = model.ok_or(ArgError::Required("--model"))?;
    options.command_port = command_port.ok_or(ArgError::Required("--command-port"))?;
    options.status_port = status_port.ok_or(ArgError::Required("--status-port"))?;
    Ok(options)
}

fn main() -> ExitCode {
    let options = match parse(Args::from_env()) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("latency-udp-supervisor: {e}\n\n{USAGE}");
            return ExitCode::from(2);
        }
    };
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_target(false)
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    tipguard_supervisor::rt::stop_on_signals(&SHUTDOWN);
    let ready = |port: u16| {
        println!("ready port={port}");
        let _ = std::io::stdout().flush();
    };
    match udp_supervisor::run(&options, &SHUTDOWN, ready) {
        Ok(u) => {
            let s = u.summary;
            println!(
                "latency-udp-supervisor: {} ticks, {} commands, last level {}, heap allocations on the tick thread {}, pool allocations {}, overruns {}, max tick {} us, log events dropped {}, send errors {}, malformed datagrams {}",
                s.ticks,
                s.commands,
                s.last_level.name(),
                s.heap_allocs,
                s.pool_allocs,
                s.overruns,
                s.tick_max_ns / 1000,
                s.log_dropped,
                u.send_errors,
                u.malformed
            );
            ExitCode::SUCCESS
        }
        Err(error) => {
            eprintln!("latency-udp-supervisor: refusing to start: {error}");
            ExitCode::from(2)
        }
    }
}
