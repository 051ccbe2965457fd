//! `tipguard-latency`: the end-to-end latency benchmark, every configuration in one command.
//! Run it through `benches/latency.sh` (which builds the binaries first), from the repository
//! root. See `tools/latency/README.md`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use clap::{CommandFactory, Parser};
use tipguard_latency::args::{fifo, seconds, transport, wake};
use tipguard_latency::orchestrate::{self, Case, CaseResult, Setup};
use tipguard_latency::report::{self, Machine, us};
use tipguard_latency::{Transport, Wake, plot};
use tipguard_supervisor::rt;

/// IMU sample -> supervisor -> SafetyCommand end to end, over iceoryx2 and UDP (from the
/// repository root; see benches/latency.sh).
#[derive(Debug, Parser)]
#[command(name = "tipguard-latency")]
struct Options {
    /// Length of each run, s (0 to 3600).
    #[arg(long, default_value_t = 10.0, value_parser = seconds)]
    seconds: f64,
    /// Sample rates in Hz (1 to 100000), comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "100,1000,10000", value_parser = rate)]
    rates: Vec<u32>,
    /// iceoryx2 and/or udp, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "iceoryx2,udp", value_parser = transport)]
    transports: Vec<Transport>,
    /// event and/or busy-poll, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "event,busy-poll", value_parser = wake)]
    wakes: Vec<Wake>,
    /// off,on: without and with a CPU hog on the other CPU.
    #[arg(long = "hog", value_delimiter = ',', default_value = "off,on", value_parser = off_on)]
    hogs: Vec<bool>,
    /// off,on: the supervisor without and with its black box (--record), iceoryx2 runs only;
    /// the report's recording table compares them.
    #[arg(long = "record", value_delimiter = ',', default_value = "off", value_parser = off_on)]
    records: Vec<bool>,
    /// off,on: without and with the live view beside the supervisor (tipguard monitor --imu
    /// and 4 Foxglove-protocol viewers, on the other CPU), iceoryx2 runs only; the report's
    /// live-view table compares them.
    #[arg(long = "view", value_delimiter = ',', default_value = "off", value_parser = off_on)]
    views: Vec<bool>,
    /// off,on: unsigned, and with the black channel (the supervisor's --keys; the probe
    /// verifies each command before its receipt), iceoryx2 runs only; the report's black
    /// channel table compares them.
    #[arg(long = "keys", value_delimiter = ',', default_value = "off", value_parser = off_on)]
    keys: Vec<bool>,
    /// Add 10 kHz iceoryx2 runs of S seconds (both wakes, idle): the no-loss check.
    #[arg(long, value_name = "S", value_parser = seconds)]
    long: Option<f64>,
    /// Model.
    #[arg(long, default_value = "models/paper_sim.json")]
    model: PathBuf,
    /// The policy the benchmark's is derived from.
    #[arg(long, default_value = "models/policy_sim.toml")]
    policy: PathBuf,
    /// Raw results, logs, report.md, results.csv, latency.png.
    #[arg(long, default_value = "target/latency")]
    out: PathBuf,
    /// CPU of the supervisor's tick thread.
    #[arg(long, default_value_t = 1)]
    supervisor_cpu: usize,
    /// CPU of the publisher, controller, hog and this process (not the supervisor's).
    #[arg(long, default_value_t = 0)]
    other_cpu: usize,
    /// SCHED_FIFO priority (1 to 99) for the processes that sleep (default: SCHED_OTHER).
    #[arg(long, value_name = "PRIO", value_parser = fifo)]
    fifo: Option<i32>,
    /// Wait after the last sample before stopping, ms.
    #[arg(long, default_value_t = 500)]
    drain_ms: u64,
}

fn rate(text: &str) -> Result<u32, String> {
    text.parse()
        .ok()
        .filter(|r| (1..=100_000).contains(r))
        .ok_or_else(|| "a rate in Hz from 1 to 100000".to_owned())
}

fn off_on(text: &str) -> Result<bool, String> {
    match text {
        "off" => Ok(false),
        "on" => Ok(true),
        _ => Err("off or on".to_owned()),
    }
}

/// Every case, the transports and wake modes of one rate and load next to each other in time
/// (the machine's load drifts; neighbours see the same).
fn cases(o: &Options) -> Vec<Case> {
    let mut out = Vec::new();
    for &hog in &o.hogs {
        for &rate_hz in &o.rates {
            for &wake in &o.wakes {
                for &transport in &o.transports {
                    for &record in &o.records {
                        for &view in &o.views {
                            for &keys in &o.keys {
                                // The UDP baseline has no recorder, live view or keys.
                                if (record || view || keys) && transport != Transport::Iceoryx2 {
                                    continue;
                                }
                                out.push(Case {
                                    transport,
                                    wake,
                                    rate_hz,
                                    hog,
                                    seconds: o.seconds,
                                    record,
                                    view,
                                    keys,
                                });
                            }
                        }
                    }
                }
            }
        }
    }
    if let Some(seconds) = o.long {
        for &wake in &o.wakes {
            out.push(Case {
                transport: Transport::Iceoryx2,
                wake,
                rate_hz: 10_000,
                hog: false,
                seconds,
                record: false,
                view: false,
                keys: false,
            });
        }
    }
    out
}

fn one_line(r: &CaseResult) -> String {
    let l = &r.latencies;
    let q = |p| l.quantile_ns(p).map_or("-".to_owned(), us);
    format!(
        "p50 {} us, p99 {} us, max {} us, {} samples, {} lost, {} late; supervisor heap allocs in the loop {}",
        q(0.5),
        q(0.99),
        l.max_ns().map_or("-".to_owned(), us),
        l.published,
        l.lost,
        l.late,
        r.stages
            .loop_heap_allocs()
            .map_or("-".to_owned(), |n| n.to_string())
    )
}

fn main() -> ExitCode {
    let options = Options::parse();
    if options.supervisor_cpu == options.other_cpu {
        Options::command()
            .error(
                clap::error::ErrorKind::ArgumentConflict,
                "--other-cpu must name a CPU other than --supervisor-cpu",
            )
            .exit();
    }
    let bin_dir = match std::env::current_exe() {
        Ok(exe) => exe.parent().map(PathBuf::from).unwrap_or_default(),
        Err(e) => {
            eprintln!("tipguard-latency: cannot find its own binary: {e}");
            return ExitCode::FAILURE;
        }
    };
    let needs_iceoryx2 =
        options.transports.contains(&Transport::Iceoryx2) || options.long.is_some();
    for name in [
        "tipguard-supervisor",
        "latency-publisher",
        "latency-controller",
        "latency-udp-supervisor",
        "latency-hog",
    ] {
        if name == "tipguard-supervisor" && !needs_iceoryx2 {
            continue;
        }
        if !bin_dir.join(name).is_file() {
            eprintln!(
                "tipguard-latency: {} is missing: build it first \
                 (cargo build --release -p tipguard-latency -p tipguard-supervisor)",
                bin_dir.join(name).display()
            );
            return ExitCode::FAILURE;
        }
    }
    if !options.model.is_file() {
        eprintln!(
            "tipguard-latency: model {} not found (run from the repository root or pass --model)",
            options.model.display()
        );
        return ExitCode::from(2);
    }
    if let Err(e) = std::fs::create_dir_all(&options.out) {
        eprintln!(
            "tipguard-latency: cannot create {}: {e}",
            options.out.display()
        );
        return ExitCode::FAILURE;
    }
    let policy = options.out.join("bench_policy.toml");
    if let Err(e) = orchestrate::write_bench_policy(&options.policy, &policy) {
        eprintln!("tipguard-latency: {e}");
        return ExitCode::from(2);
    }
    if let Err(e) = rt::pin_to_cpu(options.other_cpu) {
        eprintln!(
            "tipguard-latency: cannot pin itself to CPU {}: {e} ({})",
            options.other_cpu,
            rt::hint(&e)
        );
        return ExitCode::from(2);
    }
    let setup = Setup {
        bin_dir,
        model: options.model.clone(),
        policy,
        out: options.out.clone(),
        supervisor_cpu: options.supervisor_cpu,
        other_cpu: options.other_cpu,
        fifo: options.fifo,
        drain: Duration::from_millis(options.drain_ms),
    };
    let cases = cases(&options);
    let total_s: f64 = cases.iter().map(|c| c.seconds + 2.0).sum();
    eprintln!(
        "tipguard-latency: {} runs, about {:.0} s; supervisor on CPU {}, publisher/controller/hog on CPU {}",
        cases.len(),
        total_s,
        setup.supervisor_cpu,
        setup.other_cpu
    );
    tipguard_ipc::cleanup_dead_nodes();
    let mut results = Vec::new();
    let mut failures = 0;
    for (i, case) in cases.iter().enumerate() {
        eprint!("[{}/{}] {}: ", i + 1, cases.len(), case.label());
        match orchestrate::run_case(&setup, case, i) {
            Ok(r) => {
                eprintln!("{}", one_line(&r));
                results.push(r);
            }
            Err(e) => {
                eprintln!("FAILED: {e}");
                failures += 1;
            }
        }
    }
    let command = format!(
        "benches/latency.sh{}",
        std::env::args()
            .skip(1)
            .map(|a| format!(" {a}"))
            .collect::<String>()
    );
    let text = report::report(&results, &Machine::probe(), &command);
    println!("{text}");
    let report_path = options.out.join("report.md");
    if let Err(e) = std::fs::write(&report_path, &text) {
        eprintln!(
            "tipguard-latency: cannot write {}: {e}",
            report_path.display()
        );
        failures += 1;
    }
    let csv_path = options.out.join("results.csv");
    if let Err(e) = std::fs::write(&csv_path, report::csv(&results)) {
        eprintln!("tipguard-latency: cannot write {}: {e}", csv_path.display());
        failures += 1;
    }
    let png = options.out.join("latency.png");
    match plot::plot_distributions(&results, &png) {
        Ok(()) => eprintln!(
            "tipguard-latency: wrote {} and {}",
            report_path.display(),
            png.display()
        ),
        Err(e) => {
            eprintln!("tipguard-latency: no figure: {e}");
            failures += 1;
        }
    }
    if failures > 0 {
        eprintln!("tipguard-latency: {failures} run(s) or outputs failed");
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}
