//! `tipguard-latency`: the end-to-end latency benchmark, every configuration in one command.
//! Run it through `benches/latency.sh` (which builds the binaries first), from the repository
//! root. See `tools/latency/README.md`.

use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

use tipguard_latency::orchestrate::{self, Case, CaseResult, Setup};
use tipguard_latency::report::{self, Machine, us};
use tipguard_latency::{ArgError, Args, Transport, Wake, plot};
use tipguard_latency::{FIFO, fifo_priority};
use tipguard_supervisor::rt;

const USAGE: &str = "\
tipguard-latency: IMU sample -> supervisor -> SafetyCommand end to end, over iceoryx2 and UDP.

USAGE: tipguard-latency [OPTIONS]          (from the repository root; see benches/latency.sh)

  --seconds S          length of each run (default 10)
  --rates LIST         sample rates in Hz (default 100,1000,10000)
  --transports LIST    iceoryx2,udp (default both)
  --wakes LIST         event,busy-poll (default both)
  --hog LIST           off,on: without and with a CPU hog on the other CPU (default both)
  --record LIST        off,on: the supervisor without and with its black box (--record), iceoryx2
                       runs only (default off); the report's recording table compares them
  --view LIST          off,on: without and with the live view beside the supervisor (tipguard
                       monitor --imu and 4 Foxglove-protocol viewers, on the other CPU), iceoryx2
                       runs only (default off); the report's live-view table compares them
  --long S             add 10 kHz iceoryx2 runs of S seconds (both wakes, idle): the no-loss check
  --model FILE         model (default models/paper_sim.json)
  --policy FILE        policy the benchmark's is derived from (default models/policy_sim.toml)
  --out DIR            raw results, logs, report.md, results.csv, latency.png
                       (default target/latency)
  --supervisor-cpu N   CPU of the supervisor's tick thread (default 1)
  --other-cpu N        CPU of the publisher, controller, hog and this process (default 0)
  --fifo PRIO          SCHED_FIFO for the processes that sleep (default: SCHED_OTHER)
  --drain-ms N         wait after the last sample before stopping (default 500)
  -h, --help           this text";

struct Options {
    seconds: f64,
    rates: Vec<u32>,
    transports: Vec<Transport>,
    wakes: Vec<Wake>,
    hogs: Vec<bool>,
    records: Vec<bool>,
    views: Vec<bool>,
    long: Option<f64>,
    model: PathBuf,
    policy: PathBuf,
    out: PathBuf,
    supervisor_cpu: usize,
    other_cpu: usize,
    fifo: Option<i32>,
    drain_ms: u64,
}

fn list<T>(
    flag: &str,
    value: &str,
    expected: &'static str,
    parse: impl Fn(&str) -> Option<T>,
) -> Result<Vec<T>, ArgError> {
    let items: Option<Vec<T>> = value.split(',').map(|s| parse(s.trim())).collect();
    match items {
        Some(v) if !v.is_empty() => Ok(v),
        _ => Err(ArgError::Invalid {
            flag: flag.to_owned(),
            value: value.to_owned(),
            expected,
        }),
    }
}

/// `off`, `on` or both, comma-separated.
fn off_on(flag: &str, value: &str) -> Result<Vec<bool>, ArgError> {
    list(flag, value, "off and/or on, comma-separated", |s| match s {
        "off" => Some(false),
        "on" => Some(true),
        _ => None,
    })
}

fn parse(mut args: Args) -> Result<Option<Options>, ArgError> {
    let mut o = Options {
        seconds: 10.0,
        rates: vec![100, 1000, 10_000],
        transports: vec![Transport::Iceoryx2, Transport::Udp],
        wakes: vec![Wake::Event, Wake::BusyPoll],
        hogs: vec![false, true],
        records: vec![false],
        views: vec![false],
        long: None,
        model: PathBuf::from("models/paper_sim.json"),
        policy: PathBuf::from("models/policy_sim.toml"),
        out: PathBuf::from("target/latency"),
        supervisor_cpu: 1,
        other_cpu: 0,
        fifo: None,
        drain_ms: 500,
    };
    let seconds = |flag: &str, v: f64| {
        if v > 0.0 && v <= 3600.0 {
            Ok(v)
        } else {
            Err(ArgError::Invalid {
                flag: flag.to_owned(),
                value: v.to_string(),
                expected: "a length in s within (0, 3600]",
            })
        }
    };
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "-h" | "--help" => return Ok(None),
            "--seconds" => {
                o.seconds = seconds("--seconds", args.parse("--seconds", "a length in s")?)?
            }
            "--long" => o.long = Some(seconds("--long", args.parse("--long", "a length in s")?)?),
            "--rates" => {
                o.rates = list(
                    "--rates",
                    &args.value("--rates")?,
                    "rates in Hz (1 to 100000), comma-separated",
                    |s| s.parse().ok().filter(|r| (1..=100_000).contains(r)),
                )?
            }
            "--transports" => {
                o.transports = list(
                    "--transports",
                    &args.value("--transports")?,
                    "iceoryx2 and/or udp, comma-separated",
                    Transport::parse,
                )?
            }
            "--wakes" => {
                o.wakes = list(
                    "--wakes",
                    &args.value("--wakes")?,
                    "event and/or busy-poll, comma-separated",
                    Wake::parse,
                )?
            }
            "--hog" => o.hogs = off_on("--hog", &args.value("--hog")?)?,
            "--record" => o.records = off_on("--record", &args.value("--record")?)?,
            "--view" => o.views = off_on("--view", &args.value("--view")?)?,
            "--model" => o.model = PathBuf::from(args.value("--model")?),
            "--policy" => o.policy = PathBuf::from(args.value("--policy")?),
            "--out" => o.out = PathBuf::from(args.value("--out")?),
            "--supervisor-cpu" => {
                o.supervisor_cpu = args.parse("--supervisor-cpu", "a CPU number")?
            }
            "--other-cpu" => o.other_cpu = args.parse("--other-cpu", "a CPU number")?,
            "--fifo" => o.fifo = Some(args.value_with("--fifo", FIFO, fifo_priority)?),
            "--drain-ms" => o.drain_ms = args.parse("--drain-ms", "a whole number of ms")?,
            other => return Err(ArgError::Unknown(other.to_owned())),
        }
    }
    if o.supervisor_cpu == o.other_cpu {
        return Err(ArgError::Invalid {
            flag: "--other-cpu".into(),
            value: o.other_cpu.to_string(),
            expected: "a CPU other than --supervisor-cpu",
        });
    }
    Ok(Some(o))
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
                            // The UDP baseline has no recorder and no live view.
                            if (record || view) && transport != Transport::Iceoryx2 {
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
                            });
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
    let options = match parse(Args::from_env()) {
        Ok(Some(o)) => o,
        Ok(None) => {
            println!("{USAGE}");
            return ExitCode::SUCCESS;
        }
        Err(e) => {
            eprintln!("tipguard-latency: {e}\n\n{USAGE}");
            return ExitCode::from(2);
        }
    };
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
