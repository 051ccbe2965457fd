//! The benchmark's tables (markdown) and its verdict on the targets, all computed from
//! the measured results.

use std::fmt::Write as _;

use tipguard_wire::{STAGE_NAMES, STAGE_ORDER, STAGES};

use crate::orchestrate::{Case, CaseResult, VIEWERS};
use crate::stats::QUANTILES;
use crate::{Transport, Wake};

/// The machine a run was measured on.
#[derive(Debug, Clone, PartialEq)]
pub struct Machine {
    /// `model name` of /proc/cpuinfo.
    pub cpu: String,
    /// Online CPUs.
    pub cpus: usize,
    /// `uname -r`.
    pub kernel: String,
    /// MemTotal (GiB).
    pub memory_gib: f64,
}

impl Machine {
    /// Reads /proc (fields it cannot read say "unknown").
    pub fn probe() -> Machine {
        let cpuinfo = std::fs::read_to_string("/proc/cpuinfo").unwrap_or_default();
        let cpu = cpuinfo
            .lines()
            .find_map(|l| l.strip_prefix("model name"))
            .and_then(|l| l.split_once(':'))
            .map_or("unknown".to_owned(), |(_, v)| v.trim().to_owned());
        let avx512 = cpuinfo.contains(" avx512f");
        let kernel = std::fs::read_to_string("/proc/sys/kernel/osrelease")
            .map_or("unknown".to_owned(), |s| s.trim().to_owned());
        let memory_gib = std::fs::read_to_string("/proc/meminfo")
            .ok()
            .and_then(|m| {
                m.lines()
                    .find_map(|l| l.strip_prefix("MemTotal:"))
                    .and_then(|v| v.trim().trim_end_matches("kB").trim().parse::<f64>().ok())
            })
            .map_or(0.0, |kb| kb / 1024.0 / 1024.0);
        Machine {
            cpu: if avx512 {
                format!("{cpu} (AVX-512F)")
            } else {
                cpu
            },
            // Online CPUs of the machine, not of this process's (pinned) affinity mask.
            // SAFETY: sysconf takes a constant name and has no other effect.
            cpus: usize::try_from(unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) })
                .unwrap_or(0),
            kernel,
            memory_gib,
        }
    }
}

/// Nanoseconds as microseconds, with the decimals that matter at that size.
pub fn us(ns: u64) -> String {
    let v = ns as f64 / 1000.0;
    if v < 10.0 {
        format!("{v:.2}")
    } else if v < 1000.0 {
        format!("{v:.1}")
    } else {
        format!("{v:.0}")
    }
}

fn opt_us(ns: Option<u64>) -> String {
    ns.map_or("-".to_owned(), us)
}

fn rate(hz: u32) -> String {
    if hz >= 1000 && hz.is_multiple_of(1000) {
        format!("{} kHz", hz / 1000)
    } else {
        format!("{hz} Hz")
    }
}

fn hog(on: bool) -> &'static str {
    if on { "hog" } else { "idle" }
}

/// The other CPU's load, and whether the black box recorded and the live view ran.
fn load(c: &Case) -> String {
    let mut out = hog(c.hog).to_owned();
    if c.record {
        out.push_str(", recording");
    }
    if c.view {
        out.push_str(", live view");
    }
    out
}

/// The end-to-end latency table: one row per run.
pub fn latency_table(results: &[CaseResult]) -> String {
    let mut t = String::from("| transport | wake | rate | other CPU | s | samples |");
    for (name, _) in QUANTILES {
        let _ = write!(t, " {name} us |");
    }
    t.push_str(" max us | lost | late (> 1 period) |\n|---|---|---|---|---|---|");
    t.push_str(&"---|".repeat(QUANTILES.len() + 3));
    t.push('\n');
    for r in results {
        let (c, l) = (&r.case, &r.latencies);
        let _ = write!(
            t,
            "| {} | {} | {} | {} | {} | {} |",
            c.transport.name(),
            c.wake.name(),
            rate(c.rate_hz),
            load(c),
            c.seconds,
            l.published
        );
        for (_, q) in QUANTILES {
            let _ = write!(t, " {} |", opt_us(l.quantile_ns(q)));
        }
        let _ = writeln!(t, " {} | {} | {} |", opt_us(l.max_ns()), l.lost, l.late);
    }
    t
}

fn find<'a>(
    results: &'a [CaseResult],
    transport: Transport,
    like: &CaseResult,
) -> Option<&'a CaseResult> {
    results.iter().find(|r| {
        r.case.transport == transport
            && r.case.wake == like.case.wake
            && r.case.rate_hz == like.case.rate_hz
            && r.case.hog == like.case.hog
            && r.case.seconds == like.case.seconds
            && r.case.record == like.case.record
            && r.case.view == like.case.view
    })
}

/// Pairs of an iceoryx2 run and the UDP run of the same configuration, with their medians.
fn pairs(results: &[CaseResult]) -> Vec<(&CaseResult, &CaseResult, u64, u64)> {
    results
        .iter()
        .filter(|r| r.case.transport == Transport::Iceoryx2)
        .filter_map(|iox| {
            let udp = find(results, Transport::Udp, iox)?;
            let a = iox.latencies.quantile_ns(0.5)?;
            let b = udp.latencies.quantile_ns(0.5)?;
            Some((iox, udp, a, b))
        })
        .collect()
}

/// The cells that compare a run `with` something beside the run `without` it (the same
/// configuration in the same benchmark): the tick's compute time from the stage clock at p50
/// and p99, and the end-to-end median with its change. Empty cells for a missing `without` (a
/// long run alone).
fn beside(without: Option<&CaseResult>, with: &CaseResult) -> String {
    let tick = |r: Option<&CaseResult>, q: f64| {
        r.filter(|r| !r.stages.tick.is_empty())
            .map(|r| r.stages.tick.value_at_quantile(q))
    };
    let e2e = |r: Option<&CaseResult>| r.and_then(|r| r.latencies.quantile_ns(0.5));
    let with = Some(with);
    let change = match (e2e(without), e2e(with)) {
        (Some(a), Some(b)) if a > 0 => format!("{:+.1} %", (b as f64 / a as f64 - 1.0) * 100.0),
        _ => "-".to_owned(),
    };
    format!(
        "{} / {} | {} / {} | {} / {} | {change}",
        opt_us(tick(without, 0.5)),
        opt_us(tick(with, 0.5)),
        opt_us(tick(without, 0.99)),
        opt_us(tick(with, 0.99)),
        opt_us(e2e(without)),
        opt_us(e2e(with)),
    )
}

/// The header cells of [`beside`].
const BESIDE_HEADER: &str = "tick p50 us, without / with | tick p99 us, without / with | end to end p50 us, without / with | end to end change";

/// The black box's cost: each recording run beside the same configuration without, in the
/// same benchmark, and what the recording holds (the target: at most 1 us more tick median,
/// at most 5 % more end-to-end median, no record dropped).
pub fn recording_table(results: &[CaseResult]) -> String {
    let mut t = format!(
        "| wake | rate | other CPU | s | {BESIDE_HEADER} | messages recorded | records dropped | MiB |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for with in results.iter().filter(|r| r.case.record) {
        let without = results.iter().find(|r| {
            r.case
                == Case {
                    record: false,
                    ..with.case
                }
        });
        let rec = with.recorded.unwrap_or_default();
        let c = &with.case;
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} | {:.1} |",
            c.wake.name(),
            rate(c.rate_hz),
            load(c),
            c.seconds,
            beside(without, with),
            rec.messages,
            rec.dropped,
            rec.bytes as f64 / f64::from(1u32 << 20)
        );
    }
    t
}

/// The black channel's cost (issue 34: at most 1 us on the end-to-end median): each run
/// with signed commands, statuses and a verifying probe beside the same configuration
/// unsigned.
pub fn keys_table(results: &[CaseResult]) -> String {
    let mut t = format!(
        "| wake | rate | other CPU | s | {BESIDE_HEADER} |\n|---|---|---|---|---|---|---|---|\n"
    );
    for with in results.iter().filter(|r| r.case.keys) {
        let without = results.iter().find(|r| {
            r.case
                == Case {
                    keys: false,
                    ..with.case
                }
        });
        let c = &with.case;
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} |",
            c.wake.name(),
            rate(c.rate_hz),
            load(c),
            c.seconds,
            beside(without, with),
        );
    }
    t
}

/// The live view's cost: each run with the monitor and its viewers beside the same
/// configuration without (the target: the supervisor's latency unchanged beyond noise), and
/// what was served: the messages the monitor forwarded and the least any viewer received.
pub fn view_table(results: &[CaseResult]) -> String {
    let mut t = format!(
        "| wake | rate | other CPU | s | {BESIDE_HEADER} | viewers | forwarded (status / command / IMU) | least received by a viewer |\n|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for with in results.iter().filter(|r| r.case.view) {
        let without = results.iter().find(|r| {
            r.case
                == Case {
                    view: false,
                    ..with.case
                }
        });
        let v = with.viewed.unwrap_or_default();
        let c = &with.case;
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {} / {} / {} | {} |",
            c.wake.name(),
            rate(c.rate_hz),
            load(c),
            c.seconds,
            beside(without, with),
            v.viewers,
            v.statuses,
            v.commands,
            v.imu,
            v.least_received
        );
    }
    t
}

/// iceoryx2 against UDP, median by median, in the same run.
pub fn ratio_table(results: &[CaseResult]) -> String {
    let mut t = String::from(
        "| wake | rate | other CPU | s | iceoryx2 p50 us | UDP p50 us | UDP / iceoryx2 |\n|---|---|---|---|---|---|---|\n",
    );
    for (iox, _, a, b) in pairs(results) {
        let c = &iox.case;
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} | {:.2}x |",
            c.wake.name(),
            rate(c.rate_hz),
            hog(c.hog),
            c.seconds,
            us(a),
            us(b),
            b as f64 / a.max(1) as f64
        );
    }
    t
}

/// The supervisor's tick by stage, in the order the stages run ([`STAGE_ORDER`]: the
/// command is published before the forecast), from its statuses: p50 (p99) per stage, and
/// the largest time per stage the supervisor saw (`stage_max_ns`).
pub fn stage_table(results: &[CaseResult]) -> String {
    let mut t = String::from("| transport | wake | rate | other CPU | ticks seen |");
    for k in STAGE_ORDER {
        let _ = write!(t, " {} |", STAGE_NAMES[k]);
    }
    t.push_str(" tick (receive to command sent) | largest per stage |\n|---|---|---|---|---|");
    t.push_str(&"---|".repeat(STAGES + 2));
    t.push('\n');
    for r in results {
        let (c, s) = (&r.case, &r.stages);
        let _ = write!(
            t,
            "| {} | {} | {} | {} | {} |",
            c.transport.name(),
            c.wake.name(),
            rate(c.rate_hz),
            load(c),
            s.ticks_seen
        );
        let cell = |h: &hdrhistogram::Histogram<u64>| {
            if h.is_empty() {
                "-".to_owned()
            } else {
                format!(
                    "{} ({})",
                    us(h.value_at_quantile(0.5)),
                    us(h.value_at_quantile(0.99))
                )
            }
        };
        for k in STAGE_ORDER {
            let _ = write!(t, " {} |", cell(&s.stage[k]));
        }
        let max = s.last.map_or("-".to_owned(), |st| {
            STAGE_ORDER
                .iter()
                .map(|&k| us(u64::from(st.stage_max_ns[k])))
                .collect::<Vec<_>>()
                .join(" / ")
        });
        let _ = writeln!(t, " {} | {max} |", cell(&s.tick));
    }
    t
}

/// The rover's stale deadline (`sample_guard.stale_after_ms`, the shipped policies') and the
/// example controller's default deadline (`tipguard controller --deadline-ms`), ns: what the
/// tails are judged against.
const STALE_DEADLINE_NS: u64 = 50_000_000;
const CONTROLLER_DEADLINE_NS: u64 = 200_000_000;

/// The tails (issue 32): end to end and the tick's compute time at p99.9, p99.99 and the
/// maximum, and whether the worst end-to-end case stays inside the rover's stale deadline and
/// the controller's deadline. The tick's maximum is the supervisor's own (the largest of its
/// ticks, from its last status), its quantiles over the statuses seen.
pub fn worst_case_table(results: &[CaseResult]) -> String {
    let mut t = String::from(
        "| transport | wake | rate | other CPU | samples | end to end p99.9 / p99.99 / max us | \
         tick p99.9 / p99.99 / max us | max within 50 ms stale deadline | within 200 ms \
         controller deadline |\n|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        let (c, l, s) = (&r.case, &r.latencies, &r.stages);
        let tick_q = |q: f64| (!s.tick.is_empty()).then(|| s.tick.value_at_quantile(q));
        let tick_max = s.last.map(|st| u64::from(st.tick_max_ns));
        let within = |limit: u64| match l.max_ns() {
            Some(max) if max <= limit => "yes",
            Some(_) => "**no**",
            None => "-",
        };
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {} / {} / {} | {} / {} / {} | {} | {} |",
            c.transport.name(),
            c.wake.name(),
            rate(c.rate_hz),
            load(c),
            l.published,
            opt_us(l.quantile_ns(0.999)),
            opt_us(l.quantile_ns(0.9999)),
            opt_us(l.max_ns()),
            opt_us(tick_q(0.999)),
            opt_us(tick_q(0.9999)),
            opt_us(tick_max),
            within(STALE_DEADLINE_NS),
            within(CONTROLLER_DEADLINE_NS),
        );
    }
    t
}

/// What each process counted: the publisher's schedule, the supervisor's ticks and
/// allocations, the commands the controller missed.
pub fn counters_table(results: &[CaseResult]) -> String {
    let mut t = String::from(
        "| transport | wake | rate | other CPU | published | publisher's rate Hz | slots skipped (late wake-ups) | supervisor ticks | rejected | overruns (> 1 ms) | commands missed | controller wake-ups lost | heap allocs, loop | heap allocs, set-up | pool allocs | load before |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in results {
        let c = &r.case;
        let n = |v: Option<u64>| v.map_or("-".to_owned(), |v| v.to_string());
        let last = r.stages.last;
        let achieved = r
            .publisher
            .get("seconds")
            .and_then(|s| s.parse::<f64>().ok())
            .filter(|&s| s > 0.0)
            .map_or("-".to_owned(), |s| {
                format!("{:.0}", r.latencies.published as f64 / s)
            });
        let _ = writeln!(
            t,
            "| {} | {} | {} | {} | {} | {achieved} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            c.transport.name(),
            c.wake.name(),
            rate(c.rate_hz),
            load(c),
            r.latencies.published,
            n(r.publisher_u64("skipped_slots")),
            n(last.map(|s| s.ticks)),
            n(last.map(|s| s.samples_rejected)),
            n(last.map(|s| s.overruns_total)),
            n(r.controller_u64("command_gaps")),
            n(r.controller_u64("timeouts_with_commands")),
            n(r.stages.loop_heap_allocs()),
            n(r.stages.first_tick.map(|s| s.heap_allocs)),
            n(last.map(|s| s.pool_allocs)),
            r.load_before
        );
    }
    t
}

/// The targets, each judged on the measured runs.
pub fn targets(results: &[CaseResult]) -> String {
    let mut t = String::new();
    let verdict = |ok: bool| if ok { "met" } else { "NOT met" };
    let iox = |wake: Wake| {
        results
            .iter()
            .filter(move |r| r.case.transport == Transport::Iceoryx2 && r.case.wake == wake)
    };
    let p50 = |r: &CaseResult| r.latencies.quantile_ns(0.5);
    for (wake, bound_ns) in [(Wake::BusyPoll, 5_000u64), (Wake::Event, 100_000)] {
        let runs: Vec<&CaseResult> = iox(wake).collect();
        let ok = runs
            .iter()
            .filter(|r| p50(r).is_some_and(|v| v <= bound_ns))
            .count();
        let list: Vec<String> = runs
            .iter()
            .map(|r| {
                format!(
                    "{} {}: {}",
                    rate(r.case.rate_hz),
                    hog(r.case.hog),
                    opt_us(p50(r))
                )
            })
            .collect();
        let _ = writeln!(
            t,
            "- iceoryx2 {} median end to end <= {} us: {}; {ok} of {} runs meet it ({} us).",
            wake.name(),
            bound_ns / 1000,
            verdict(!runs.is_empty() && ok == runs.len()),
            runs.len(),
            list.join("; ")
        );
    }
    let pairs = pairs(results);
    for (wake, what) in [
        (Wake::BusyPoll, "at least 5x lower than UDP"),
        (Wake::Event, "no worse than UDP"),
    ] {
        let mine: Vec<_> = pairs.iter().filter(|p| p.0.case.wake == wake).collect();
        let good = |a: u64, b: u64| match wake {
            Wake::BusyPoll => b >= 5 * a,
            Wake::Event => a <= b,
        };
        let ok = mine.iter().filter(|p| good(p.2, p.3)).count();
        let list: Vec<String> = mine
            .iter()
            .map(|(i, _, a, b)| {
                format!(
                    "{} {}: {:.2}x",
                    rate(i.case.rate_hz),
                    hog(i.case.hog),
                    *b as f64 / (*a).max(1) as f64
                )
            })
            .collect();
        let _ = writeln!(
            t,
            "- {} median {what}: {}; {ok} of {} pairs meet it (UDP / iceoryx2: {}).",
            wake.name(),
            verdict(!mine.is_empty() && ok == mine.len()),
            mine.len(),
            list.join("; ")
        );
    }
    let long: Vec<&CaseResult> = results
        .iter()
        .filter(|r| {
            r.case.transport == Transport::Iceoryx2
                && r.case.rate_hz == 10_000
                && r.case.seconds >= 60.0
        })
        .collect();
    if long.is_empty() {
        let _ = writeln!(
            t,
            "- no lost samples at 10 kHz over 60 s: not run (`--long 60` adds the runs)."
        );
    } else {
        let list: Vec<String> = long
            .iter()
            .map(|r| {
                format!(
                    "{} {} {} s: {} lost of {}",
                    r.case.wake.name(),
                    hog(r.case.hog),
                    r.case.seconds,
                    r.latencies.lost,
                    r.latencies.published
                )
            })
            .collect();
        let _ = writeln!(
            t,
            "- no lost samples at 10 kHz over 60 s (iceoryx2): {} ({}).",
            verdict(
                long.iter()
                    .all(|r| r.latencies.lost == 0 && r.latencies.published > 0)
            ),
            list.join("; ")
        );
    }
    let allocs: Vec<(u64, &CaseResult)> = results
        .iter()
        .filter_map(|r| Some((r.stages.loop_heap_allocs()?, r)))
        .collect();
    let nonzero: Vec<String> = allocs
        .iter()
        .filter(|(n, _)| *n > 0)
        .map(|(n, r)| format!("{}: {n}", r.case.label()))
        .collect();
    let _ = writeln!(
        t,
        "- zero heap allocations in the supervisor's loop (status `heap_allocs`, first tick to last): {} ({} of {} runs at 0{}{}).",
        verdict(allocs.len() == results.len() && nonzero.is_empty()),
        allocs.len() - nonzero.len(),
        results.len(),
        if nonzero.is_empty() { "" } else { "; not: " },
        nonzero.join(", ")
    );
    t
}

/// One line per run, comma-separated, for scripts and tests: the configuration, the counts, the
/// quantiles (ns; empty without receipts) and the supervisor's loop allocations.
pub fn csv(results: &[CaseResult]) -> String {
    let mut t = String::from(
        "transport,wake,rate_hz,hog,record,view,seconds,published,received,lost,late,p50_ns,p90_ns,p99_ns,p999_ns,max_ns,ticks_seen,heap_allocs_loop\n",
    );
    for r in results {
        let (c, l) = (&r.case, &r.latencies);
        let n = |v: Option<u64>| v.map_or(String::new(), |v| v.to_string());
        let _ = writeln!(
            t,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            c.transport.name(),
            c.wake.name(),
            c.rate_hz,
            c.hog,
            c.record,
            c.view,
            c.seconds,
            l.published,
            l.received,
            l.lost,
            l.late,
            n(l.quantile_ns(0.5)),
            n(l.quantile_ns(0.9)),
            n(l.quantile_ns(0.99)),
            n(l.quantile_ns(0.999)),
            n(l.max_ns()),
            r.stages.ticks_seen,
            n(r.stages.loop_heap_allocs())
        );
    }
    t
}

/// The whole report: machine, command, the four tables and the targets.
pub fn report(results: &[CaseResult], machine: &Machine, command: &str) -> String {
    format!(
        "Machine: {}, {} CPUs, {:.0} GiB, Linux {}. Command: `{command}`.\n\n\
         End to end (publisher's stamp to the controller's receipt of the command for that \
         sample, CLOCK_MONOTONIC; HdrHistogram, 3 significant digits):\n\n{}\n\
         Medians, iceoryx2 against UDP loopback in the same run:\n\n{}\n\
         The supervisor's tick by stage (us, p50 (p99) over the statuses seen; largest per stage \
         receive / guard / forecast / policy / publish):\n\n{}\n\
         The tails (end to end and the tick), against the rover's stale deadline and the \
         controller's:\n\n{}\n\
         Counters:\n\n{}\n{}{}{}Targets:\n\n{}",
        machine.cpu,
        machine.cpus,
        machine.memory_gib,
        machine.kernel,
        latency_table(results),
        ratio_table(results),
        stage_table(results),
        worst_case_table(results),
        counters_table(results),
        if results.iter().any(|r| r.case.record) {
            format!(
                "The black box's cost (the same configuration without and with `--record`):\n\n{}\n",
                recording_table(results)
            )
        } else {
            String::new()
        },
        if results.iter().any(|r| r.case.keys) {
            format!(
                "The black channel's cost (the same configuration unsigned and with `--keys`, \
                 the probe verifying every command before its receipt):\n\n{}\n",
                keys_table(results)
            )
        } else {
            String::new()
        },
        if results.iter().any(|r| r.case.view) {
            format!(
                "The live view's cost (the same configuration without and with `tipguard monitor \
                 --imu` and {VIEWERS} viewers):\n\n{}\n",
                view_table(results)
            )
        } else {
            String::new()
        },
        targets(results)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::stages::StageStats;
    use crate::stats::Latencies;

    fn result(transport: Transport, wake: Wake, latency_ns: u64) -> CaseResult {
        let stamps: Vec<u64> = (1..=100).map(|i| i * 1_000_000).collect();
        let receipts: Vec<u64> = stamps.iter().map(|s| s + latency_ns).collect();
        CaseResult {
            case: Case {
                transport,
                wake,
                rate_hz: 1000,
                hog: false,
                seconds: 0.1,
                record: false,
                view: false,
                keys: false,
            },
            latencies: Latencies::from_stamps(&stamps, &receipts, 1_000_000),
            stages: StageStats::default(),
            publisher: Default::default(),
            controller: Default::default(),
            supervisor: String::new(),
            load_before: String::new(),
            recorded: None,
            viewed: None,
        }
    }

    #[test]
    fn the_worst_case_is_judged_against_both_deadlines() {
        let fast = result(Transport::Iceoryx2, Wake::BusyPoll, 10_000);
        let late = result(Transport::Iceoryx2, Wake::BusyPoll, 60_000_000);
        let table = worst_case_table(&[fast, late]);
        let rows: Vec<&str> = table.lines().skip(2).collect();
        assert!(rows[0].ends_with("| yes | yes |"), "{table}");
        assert!(rows[1].ends_with("| **no** | yes |"), "{table}");
    }

    #[test]
    fn targets_are_judged_on_the_measured_medians() {
        let results = [
            result(Transport::Iceoryx2, Wake::BusyPoll, 4_000),
            result(Transport::Udp, Wake::BusyPoll, 25_000),
            result(Transport::Iceoryx2, Wake::Event, 150_000),
            result(Transport::Udp, Wake::Event, 140_000),
        ];
        let t = targets(&results);
        assert!(
            t.contains("busy-poll median end to end <= 5 us: met; 1 of 1 runs"),
            "{t}"
        );
        assert!(
            t.contains("event median end to end <= 100 us: NOT met; 0 of 1"),
            "{t}"
        );
        assert!(
            t.contains("busy-poll median at least 5x lower than UDP: met"),
            "{t}"
        );
        assert!(t.contains("event median no worse than UDP: NOT met"), "{t}");
        assert!(t.contains("60 s: not run"), "{t}");
        assert!(ratio_table(&results).contains("| 6.25x |"));
    }

    #[test]
    fn microseconds_keep_the_digits_that_matter() {
        assert_eq!(us(4_321), "4.32");
        assert_eq!(us(45_678), "45.7");
        assert_eq!(us(12_345_678), "12346");
    }
}
