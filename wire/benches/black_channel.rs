//! The black channel's cost per message (issue 34: at most 1 us on the end-to-end median):
//! signing and verifying a command (80 bytes covered), a status (336) and a reset request
//! (48), beside copying the message (what a receiver does anyway).
//!
//! Run: `cargo bench -p tipguard-wire --bench black_channel`. Figures go to BENCHMARKS.md with
//! the machine.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use tipguard_wire::auth::{Authenticated, KEY_LEN, MacKey, sign, source, verify};
use tipguard_wire::{Cause, CommandKind, ResetRequest, SafetyCommand, SupervisorStatus};

fn bench_one<M: Authenticated>(c: &mut Criterion, name: &str, message: M, role: u32) {
    let key = MacKey::new(&[0x42; KEY_LEN], 1).unwrap();
    let mut signed = message;
    sign(&mut signed, &key, role);
    c.bench_function(&format!("{name}_copy"), |b| {
        b.iter(|| black_box(*black_box(&signed)))
    });
    c.bench_function(&format!("{name}_sign"), |b| {
        b.iter(|| {
            let mut m = *black_box(&message);
            sign(&mut m, &key, role);
            black_box(m)
        })
    });
    c.bench_function(&format!("{name}_verify"), |b| {
        b.iter(|| verify(black_box(&signed), &key, role).is_ok())
    });
}

fn bench_black_channel(c: &mut Criterion) {
    let command = SafetyCommand::stop(7, 1_000, 6, CommandKind::Sample, Cause::NONE);
    bench_one(c, "command", command, source::SUPERVISOR);
    bench_one(c, "status", SupervisorStatus::default(), source::SUPERVISOR);
    bench_one(
        c,
        "request",
        ResetRequest::new(1, 2, 3, 4),
        source::OPERATOR,
    );
}

criterion_group!(benches, bench_black_channel);
criterion_main!(benches);
