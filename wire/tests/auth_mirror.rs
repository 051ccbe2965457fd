//! The black channel's Python mirror (`python/tipguard_auth.py`, standard library only) signs
//! and verifies as the Rust reference (`tipguard_wire::auth`): the same commands, statuses and
//! requests, signed, unsigned, tampered, for another role and under another key, go through
//! both, and every verdict and every signed byte must agree.
//!
//! Needs `python3` (`.ci/run` makes sure of it); without it the test fails and names it.

mod common;

use std::path::Path;

use tipguard_wire::auth::{Authenticated, KEY_LEN, MacKey, MacRefusal, sign, source, verify};
use tipguard_wire::{Cause, CommandKind, ResetKind, ResetRequest, SafetyCommand, SupervisorStatus};

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn rust_verdict(refusal: Result<(), MacRefusal>) -> String {
    match refusal {
        Ok(()) => "ok".to_owned(),
        Err(MacRefusal::Unsigned) => "unsigned".to_owned(),
        Err(MacRefusal::WrongSource { found, .. }) => format!("wrong_source_{found}"),
        Err(MacRefusal::WrongEpoch { found, .. }) => format!("wrong_epoch_{found}"),
        Err(MacRefusal::BadMac) => "bad_mac".to_owned(),
    }
}

/// One case: the message as sent, and the role the receiver expects.
struct Case {
    kind: &'static str,
    raw: Vec<u8>,
    role: u32,
    verdict: String,
    signed: Vec<u8>,
}

fn case<M: Authenticated>(kind: &'static str, message: M, key: &MacKey, role: u32) -> Case {
    let mut signed = message;
    sign(&mut signed, key, role);
    Case {
        kind,
        raw: message.wire_bytes().as_ref().to_vec(),
        role,
        verdict: rust_verdict(verify(&message, key, role)),
        signed: signed.wire_bytes().as_ref().to_vec(),
    }
}

#[test]
fn the_python_black_channel_signs_and_verifies_as_the_rust_one() {
    let key_bytes: [u8; KEY_LEN] = std::array::from_fn(|i| (i as u8).wrapping_mul(37) ^ 0x5c);
    let key = MacKey::new(&key_bytes, 3).unwrap();
    let other = MacKey::new(&[0x11; KEY_LEN], 3).unwrap();
    let mut command = SafetyCommand::stop(9, 123_456, 8, CommandKind::Sample, Cause::TILT);
    command.run_id = 0xfeed_beef;
    command.speed_scale = 0.5;
    let status = SupervisorStatus {
        stop_id: 4,
        mse: [0.25, f32::NAN, 1.0, 2.0, -0.0, 1e-30],
        ..SupervisorStatus::default()
    };
    let request = ResetRequest::of_kind(ResetKind::Start, 77, 0xfeed_beef, 4, 999);

    let mut cases = Vec::new();
    for role in [source::SUPERVISOR, source::OPERATOR] {
        cases.push(case("command", command, &key, role));
        cases.push(case("status", status, &key, role));
        cases.push(case("request", request, &key, role));
        // Signed by the right role, by another role, under another key, then tampered.
        for (signer, signing_key) in [(role, &key), (3 - role, &key), (role, &other)] {
            let mut signed = command;
            sign(&mut signed, signing_key, signer);
            cases.push(case("command", signed, &key, role));
            let mut tampered = signed;
            tampered.level ^= 1;
            cases.push(case("command", tampered, &key, role));
            let mut signed = request;
            sign(&mut signed, signing_key, signer);
            cases.push(case("request", signed, &key, role));
            let mut signed = status;
            sign(&mut signed, signing_key, signer);
            cases.push(case("status", signed, &key, role));
        }
    }
    let mut epoch_other = command;
    sign(
        &mut epoch_other,
        &MacKey::new(&key_bytes, 4).unwrap(),
        source::SUPERVISOR,
    );
    cases.push(case("command", epoch_other, &key, source::SUPERVISOR));

    let mut input: String = cases
        .iter()
        .map(|c| {
            format!(
                "{} {} 3 {} {}\n",
                c.kind,
                hex(&key_bytes),
                c.role,
                hex(&c.raw)
            )
        })
        .collect();
    // The boot's key: the mirror derives the very key the Rust side signs with.
    let boot = "0b3f5a2e-1c4d-4e5f-8a9b-0c1d2e3f4a5b";
    input.push_str(&format!("boot {} 3 - {boot}\n", hex(&key_bytes)));
    let script = concat!(env!("CARGO_MANIFEST_DIR"), "/python/tipguard_auth.py");
    let out = common::run(Path::new("python3"), &[Path::new(script)], &input);
    let answers: Vec<String> = out.lines().map(str::to_owned).collect();
    assert_eq!(answers.len(), cases.len() + 1);
    // The derived key signs what Rust's boot key signs.
    let derived_hex = answers[cases.len()].strip_prefix("derived ").unwrap();
    let derived: Vec<u8> = (0..KEY_LEN)
        .map(|i| u8::from_str_radix(&derived_hex[2 * i..2 * i + 2], 16).unwrap())
        .collect();
    let derived = MacKey::new(&derived.try_into().unwrap(), 3).unwrap();
    assert_eq!(derived.tag(b"probe"), key.for_boot(boot).tag(b"probe"));
    let mut verdicts = std::collections::BTreeSet::new();
    for (c, answer) in cases.iter().zip(&answers) {
        let (verdict, signed) = answer.split_once(' ').unwrap();
        assert_eq!(verdict, c.verdict, "{} for role {}", c.kind, c.role);
        assert_eq!(
            signed,
            hex(&c.signed),
            "{} signed for role {}",
            c.kind,
            c.role
        );
        verdicts.insert(c.verdict.clone());
    }
    // Every kind of verdict was compared.
    for v in ["ok", "unsigned", "bad_mac", "wrong_epoch_4"] {
        assert!(verdicts.contains(v), "{v} in {verdicts:?}");
    }
    assert!(verdicts.iter().any(|v| v.starts_with("wrong_source")));
}
