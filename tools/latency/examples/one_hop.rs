//! One iceoryx2 hop, publisher thread -> subscriber thread, paced like the benchmark's
//! publisher: what a wake-up costs on this machine when the receiving CPU was idle, for a
//! receiver on the other CPU and on the same CPU, sleeping in a WaitSet or busy polling.
//!
//! ```text
//! cargo run --release -p tipguard-latency --example one_hop -- [RATE_HZ] [SAMPLES]
//! ```
//!
//! The stamp is read just before `publish` and the receipt right after `receive`; the
//! publisher runs on CPU 0. `publish()` is the publisher's whole call: loan, send (the sample is
//! visible from here) and the event notification (a system call, which wakes a sleeper).

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use tipguard_ipc::{Endpoint, ServiceNames, Waiter, WakeMode, new_waitset};
use tipguard_latency::clock::{monotonic_ns, set_timer_slack_ns, sleep_until_ns};
use tipguard_latency::stats::new_histogram;
use tipguard_supervisor::rt;
use tipguard_wire::ImuSample;

/// (p50, p99, count) of the hop and the p50 of the publisher's whole `publish` call (loan, send,
/// notify), ns.
fn hop(rate_hz: u64, samples: u64, receiver_cpu: usize, mode: WakeMode) -> (u64, u64, u64, u64) {
    let prefix = format!(
        "tipguard-one-hop-{}-{receiver_cpu}-{}",
        std::process::id(),
        mode.name()
    );
    let ready = AtomicBool::new(false);
    let done = AtomicBool::new(false);
    std::thread::scope(|s| {
        let receiver = s.spawn(|| {
            let _ = rt::pin_to_cpu(receiver_cpu);
            let endpoint = Endpoint::new("one-hop-rx", ServiceNames::with_prefix(&prefix)).unwrap();
            let imu = endpoint.subscriber::<ImuSample>().unwrap();
            let waitset = new_waitset().unwrap();
            let waiter = Waiter::new(mode, &imu, &waitset).unwrap();
            ready.store(true, Ordering::Release);
            let mut h = new_histogram();
            while !done.load(Ordering::Acquire) {
                let _ = waiter.wait(Duration::from_millis(10));
                while let Ok(Some(sample)) = imu.receive() {
                    let now = monotonic_ns();
                    h.saturating_record(now - sample.stamp_ns);
                }
            }
            h
        });
        let _ = rt::pin_to_cpu(0);
        let _ = set_timer_slack_ns(1);
        let endpoint = Endpoint::new("one-hop-tx", ServiceNames::with_prefix(&prefix)).unwrap();
        let imu = endpoint.publisher::<ImuSample>().unwrap();
        while !ready.load(Ordering::Acquire) {
            std::thread::sleep(Duration::from_millis(1));
        }
        std::thread::sleep(Duration::from_millis(50));
        let period = 1_000_000_000 / rate_hz;
        let mut due = monotonic_ns() + period;
        let mut publish = new_histogram();
        for seq in 0..samples {
            sleep_until_ns(due);
            let w = (seq % 7) as f32 * 1e-3;
            let t0 = monotonic_ns();
            imu.publish(&ImuSample::new(seq, t0, [w; 3], [w; 3]))
                .unwrap();
            publish.saturating_record(monotonic_ns() - t0);
            due += period;
        }

        std::thread::sleep(Duration::from_millis(50));
        done.store(true, Ordering::Release);
        let h = receiver.join().unwrap();
        (
            h.value_at_quantile(0.5),
            h.value_at_quantile(0.99),
            h.len(),
            publish.value_at_quantile(0.5),
        )
    })
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let rate: u64 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(100);
    let samples: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(500);
    println!(
        "| receiver | wake | rate Hz | samples | hop p50 us | hop p99 us | publish() p50 us |\n|---|---|---|---|---|---|---|"
    );
    for cpu in [1, 0] {
        for mode in [WakeMode::WaitSet, WakeMode::BusyPoll] {
            if cpu == 0 && mode == WakeMode::BusyPoll {
                continue; // a spinner on the publisher's CPU starves it
            }
            let (p50, p99, n, publish) = hop(rate, samples, cpu, mode);
            println!(
                "| CPU {cpu}{} | {} | {rate} | {n} | {:.1} | {:.1} | {:.1} |",
                if cpu == 0 { " (publisher's)" } else { "" },
                mode.name(),
                p50 as f64 / 1e3,
                p99 as f64 / 1e3,
                publish as f64 / 1e3
            );
        }
    }
    tipguard_ipc::cleanup_dead_nodes();
}
