//! `latency-udp-supervisor`: the UDP baseline of the latency benchmark. The supervisor's own
//! tick and loop (`tipguard_latency::udp_supervisor`) with UDP loopback datagrams in place of
//! iceoryx2 shared memory.

use std::io::Write;
use std::process::ExitCode;
use std::sync::atomic::AtomicBool;

use clap::Parser;
use tipguard_latency::Wake;
use tipguard_latency::udp_supervisor::{self, UdpOptions};
use tipguard_supervisor::alloc::TickAllocator;
use tipguard_supervisor::args::LoopArgs;

#[global_allocator]
static ALLOCATOR: TickAllocator = TickAllocator;

static SHUTDOWN: AtomicBool = AtomicBool::new(false);

/// `latency-udp-supervisor`: tipguard's tick behind UDP loopback sockets (the benchmark's
/// baseline). Stops on SIGINT or SIGTERM, sending a final EmergencyStop. Exit code 2: a usage
/// error, or refused to start.
#[derive(Debug, Parser)]
#[command(name = "latency-udp-supervisor")]
struct Cli {
    /// Model, policy, budget, heartbeat and CPU placement: the supervisor's own flags.
    #[command(flatten)]
    run: LoopArgs,
    /// Loopback port for IMU samples (0: any; printed as `ready port=N`).
    #[arg(long, default_value_t = 0)]
    listen_port: u16,
    /// Loopback port of the controller.
    #[arg(long)]
    command_port: u16,
    /// Loopback port of the status monitor.
    #[arg(long)]
    status_port: u16,
    /// How the loop waits: event (ppoll) or busy-poll.
    #[arg(long, default_value = "event", value_parser = wake)]
    wake: Wake,
}

fn wake(text: &str) -> Result<Wake, String> {
    Wake::parse(text).ok_or_else(|| format!("{text:?} is neither event nor busy-poll"))
}

impl Cli {
    fn options(&self) -> UdpOptions {
        UdpOptions {
            model: self.run.model.clone(),
            policy: self.run.policy.clone(),
            listen_port: self.listen_port,
            command_port: self.command_port,
            status_port: self.status_port,
            budget_ns: self.run.budget_ns(),
            heartbeat_ns: self.run.heartbeat_ns(),
            wake: self.wake,
            cpu: self.run.cpu,
            fifo_priority: self.run.fifo,
            lock_memory: self.run.mlockall,
        }
    }
}

fn main() -> ExitCode {
    let options = Cli::parse().options();
    tipguard_supervisor::log::to_stderr(tracing_subscriber::filter::LevelFilter::INFO);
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
