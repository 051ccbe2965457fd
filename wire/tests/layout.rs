//! The wire layout of every message equals the C header `include/tipguard.h`: sizes, alignments
//! and every field offset are read from the header text and compared with the Rust types.

use core::mem::{align_of, offset_of, size_of};
use std::collections::HashMap;

use tipguard_wire::{ImuSample, ResetRequest, SafetyCommand, SupervisorStatus};

/// Field name -> offset comment of one struct in the header; plus its size and alignment note.
fn header_struct(name: &str) -> (HashMap<String, usize>, usize, usize) {
    let header = include_str!("../include/tipguard.h");
    let start = header
        .find(&format!("typedef struct {name} {{"))
        .unwrap_or_else(|| panic!("{name} not in the header"));
    let before = &header[..start];
    let note = before.lines().last().unwrap();
    // "/* 40 bytes, alignment 8 */"
    let words: Vec<&str> = note.split_whitespace().collect();
    let size: usize = words[1].parse().unwrap();
    let align: usize = words[4].parse().unwrap();
    let body = &header[start..];
    let body = &body[..body.find(&format!("}} {name};")).unwrap()];
    let mut fields = HashMap::new();
    for line in body.lines().skip(1) {
        let Some((decl, comment)) = line.split_once("/*") else {
            continue;
        };
        let decl = decl.trim().trim_end_matches(';');
        let field = decl.split_whitespace().last().unwrap();
        let field = field.split('[').next().unwrap().to_owned();
        let offset: usize = comment
            .trim()
            .split(|c: char| !c.is_ascii_digit())
            .next()
            .unwrap()
            .parse()
            .unwrap();
        fields.insert(field, offset);
    }
    (fields, size, align)
}

/// The value of `#define NAME VALUE` in the header.
fn header_define<T: std::str::FromStr>(name: &str) -> T {
    let header = include_str!("../include/tipguard.h");
    let line = header
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some(name))
        .unwrap_or_else(|| panic!("#define {name} not in the header"));
    let value = line.split_whitespace().nth(2).unwrap();
    value
        .parse()
        .unwrap_or_else(|_| panic!("#define {name} {value}: not a number"))
}

macro_rules! check {
    ($ty:ty, $cname:literal, [$($field:ident),* $(,)?]) => {{
        let (fields, size, align) = header_struct($cname);
        assert_eq!(size_of::<$ty>(), size, "size of {}", $cname);
        assert_eq!(align_of::<$ty>(), align, "alignment of {}", $cname);
        let mut seen = 0;
        $(
            assert_eq!(
                Some(&offset_of!($ty, $field)),
                fields.get(stringify!($field)),
                "offset of {}.{}", $cname, stringify!($field)
            );
            seen += 1;
        )*
        assert_eq!(seen, fields.len(), "{}: the header and the test name the same fields", $cname);
    }};
}

#[test]
fn imu_sample_matches_the_header() {
    check!(ImuSample, "TipguardImuSample", [seq, stamp_ns, values]);
}

#[test]
fn safety_command_matches_the_header() {
    check!(
        SafetyCommand,
        "TipguardSafetyCommand",
        [
            seq,
            stamp_ns,
            run_id,
            sample_seq,
            cause_seq,
            received_ns,
            cause,
            active,
            speed_scale,
            permit_ns,
            source_id,
            key_epoch,
            level,
            requested,
            kind,
            version,
            stop_profile,
            reserved,
            mac
        ]
    );
}

#[test]
fn supervisor_status_matches_the_header() {
    check!(
        SupervisorStatus,
        "TipguardSupervisorStatus",
        [
            seq,
            stamp_ns,
            sample_seq,
            ticks,
            samples_rejected,
            overruns_total,
            heap_allocs,
            pool_allocs,
            residual_seq,
            mse,
            mae,
            mse_threshold,
            mae_threshold,
            roll_rad,
            pitch_rad,
            tilt_margin_rad,
            tick_ns,
            tick_max_ns,
            budget_ns,
            stage_ns,
            stage_max_ns,
            consecutive_overruns,
            active,
            faults,
            samples_until_judged,
            level,
            wake_mode,
            reset_result,
            version,
            interlock,
            latch_store,
            reserved,
            run_id,
            stop_id,
            reset_request_id,
            reset_cause,
            resets_accepted,
            policy_hash,
            received_ns,
            samples_dropped,
            model_hash,
            profile_hash,
            source_id,
            key_epoch,
            mac
        ]
    );
}

#[test]
fn reset_request_matches_the_header() {
    check!(
        ResetRequest,
        "TipguardResetRequest",
        [
            request_id, run_id, stop_id, stamp_ns, source_id, key_epoch, version, kind, reserved,
            mac
        ]
    );
}

#[test]
fn messages_have_no_implicit_padding() {
    // Every byte is a named field: peers never read uninitialised padding.
    assert_eq!(size_of::<ImuSample>(), 8 + 8 + 6 * 4);
    assert_eq!(size_of::<SafetyCommand>(), 6 * 8 + 6 * 4 + 4 + 1 + 3 + 16);
    assert_eq!(
        size_of::<SupervisorStatus>(),
        9 * 8
            + 4 * 6 * 4
            + 3 * 4
            + 3 * 4
            + 2 * 5 * 4
            + 4 * 4
            + 2
            + 1
            + 1
            + 1
            + 1
            + 2
            + 3 * 8
            + 2 * 4
            + 3 * 8
            + 2 * 8
            + 2 * 4
            + 16
    );
    assert_eq!(size_of::<ResetRequest>(), 4 * 8 + 2 * 4 + 1 + 1 + 6 + 16);
}

#[test]
fn wire_codes_match_the_header() {
    // The C defines of the enums equal the Rust discriminants, both ways.
    let define = header_define::<u8>;
    use tipguard_wire::{CommandKind, ResetResult};
    for (name, kind) in [
        ("SAMPLE", CommandKind::Sample),
        ("HEARTBEAT", CommandKind::Heartbeat),
        ("DEADLINE", CommandKind::Deadline),
        ("AWAITING_INPUT", CommandKind::AwaitingInput),
        ("SHUTDOWN", CommandKind::Shutdown),
        ("RESET", CommandKind::Reset),
    ] {
        let code = define(&format!("TIPGUARD_COMMAND_{name}"));
        assert_eq!(code, kind as u8, "{name}");
        assert_eq!(CommandKind::from_u8(code), Some(kind));
    }
    for code in 0..=u8::MAX {
        let Some(result) = ResetResult::from_u8(code) else {
            continue;
        };
        assert_eq!(result as u8, code);
        let name = format!("TIPGUARD_RESET_{}", result.name().to_uppercase());
        assert_eq!(define(&name), code, "{name}");
    }
    assert_eq!(ResetResult::from_u8(16), None);
    use tipguard_wire::{Interlock, LatchStoreState, ResetKind, StopProfile};
    for (name, kind) in [("RESET", ResetKind::Reset), ("START", ResetKind::Start)] {
        assert_eq!(
            define(&format!("TIPGUARD_REQUEST_{name}")),
            kind as u8,
            "{name}"
        );
        assert_eq!(ResetKind::from_u8(kind as u8), Some(kind));
    }
    assert_eq!(ResetKind::from_u8(0), None);
    for (name, profile) in [
        ("BRAKE_AND_HOLD", StopProfile::BrakeAndHold),
        ("CONTROLLED", StopProfile::Controlled),
        ("CRAWL", StopProfile::Crawl),
    ] {
        assert_eq!(
            define(&format!("TIPGUARD_STOP_{name}")),
            profile as u8,
            "{name}"
        );
        assert_eq!(StopProfile::from_u8(profile as u8), profile);
    }
    assert_eq!(define("TIPGUARD_INTERLOCK_NONE"), Interlock::None as u8);
    assert_eq!(
        define("TIPGUARD_INTERLOCK_AWAITING_START"),
        Interlock::AwaitingStart as u8
    );
    assert_eq!(define("TIPGUARD_LATCH_STORE_OK"), LatchStoreState::Ok as u8);
    assert_eq!(
        define("TIPGUARD_LATCH_STORE_FAILED"),
        LatchStoreState::Failed as u8
    );
    assert_eq!(
        define("TIPGUARD_WIRE_VERSION"),
        tipguard_wire::WIRE_VERSION,
        "one wire version"
    );
}

#[test]
fn the_gate_judges_by_the_wires_own_codes() {
    // tipguard-gate owns the values it judges by; they are the wire's.
    use tipguard_gate as gate;
    use tipguard_wire::{CommandKind, Level};
    assert_eq!(gate::WIRE_VERSION, tipguard_wire::WIRE_VERSION);
    for (code, level) in [
        (gate::level::NOMINAL, Level::Nominal),
        (gate::level::WARNING, Level::Warning),
        (gate::level::SLOW_DOWN, Level::SlowDown),
        (gate::level::EMERGENCY_STOP, Level::EmergencyStop),
    ] {
        assert_eq!(code, level.as_u8());
    }
    for (code, kind) in [
        (gate::kind::SAMPLE, CommandKind::Sample),
        (gate::kind::HEARTBEAT, CommandKind::Heartbeat),
        (gate::kind::DEADLINE, CommandKind::Deadline),
        (gate::kind::AWAITING_INPUT, CommandKind::AwaitingInput),
        (gate::kind::SHUTDOWN, CommandKind::Shutdown),
        (gate::kind::RESET, CommandKind::Reset),
    ] {
        assert_eq!(code, kind as u8);
    }
    assert_eq!(CommandKind::from_u8(gate::kind::LAST + 1), None);
}

/// The bytes a message lies in memory as (every byte a named field: no padding).
fn memory_bytes<T: Copy>(message: &T) -> Vec<u8> {
    // SAFETY: `T` is one of the `#[repr(C)]` wire messages, which have no padding
    // (`messages_have_no_implicit_padding`), so every one of its `size_of::<T>()` bytes is
    // initialised; the slice lives no longer than the borrow.
    unsafe { std::slice::from_raw_parts((message as *const T).cast::<u8>(), size_of::<T>()) }
        .to_vec()
}

#[test]
fn the_bytes_the_mac_covers_are_the_bytes_in_shared_memory() {
    // Issue 34's black channel: a C or Python peer computes the MAC over the struct as it lies
    // in shared memory; `Authenticated::wire_bytes` must be those very bytes, field by field.
    use tipguard_wire::auth::{Authenticated, KEY_LEN, MacKey, sign, source};
    let key = MacKey::new(&[0x5a; KEY_LEN], 2).unwrap();
    let mut command = SafetyCommand::stop(
        1,
        2,
        3,
        tipguard_wire::CommandKind::Heartbeat,
        tipguard_wire::Cause::TILT,
    );
    command.run_id = 0x0102_0304_0506_0708;
    command.received_ns = 0x1112_1314_1516_1718;
    command.speed_scale = 0.37;
    command.permit_ns = 50_000_000;
    command.requested = 2;
    command.stop_profile = 1;
    command.reserved = [7, 8, 9];
    sign(&mut command, &key, source::SUPERVISOR);
    assert_eq!(command.wire_bytes().to_vec(), memory_bytes(&command));
    assert_eq!(SafetyCommand::MAC_OFFSET, offset_of!(SafetyCommand, mac));

    let mut status = SupervisorStatus::default();
    let mut counter = 0u32;
    let mut next = || {
        counter += 1;
        counter
    };
    status.seq = u64::from(next()) << 40 | 3;
    status.mse = std::array::from_fn(|_| next() as f32 * 0.5);
    status.mae_threshold = std::array::from_fn(|_| -(next() as f32));
    status.stage_max_ns = std::array::from_fn(|_| next());
    status.tilt_margin_rad = f32::NAN;
    status.latch_store = 1;
    status.reserved = [4, 5];
    status.policy_hash = 0xdead_beef_0bad_f00d;
    status.profile_hash = u64::MAX;
    sign(&mut status, &key, source::SUPERVISOR);
    assert_eq!(status.wire_bytes().to_vec(), memory_bytes(&status));
    assert_eq!(
        SupervisorStatus::MAC_OFFSET,
        offset_of!(SupervisorStatus, mac)
    );

    let mut request =
        ResetRequest::of_kind(tipguard_wire::ResetKind::Start, 11, 12, 13, 0x0a0b_0c0d);
    request.reserved = [1, 2, 3, 4, 5, 6];
    sign(&mut request, &key, source::OPERATOR);
    assert_eq!(request.wire_bytes().to_vec(), memory_bytes(&request));
    assert_eq!(ResetRequest::MAC_OFFSET, offset_of!(ResetRequest, mac));

    // The header's constants of the black channel are the Rust ones.
    let define = header_define::<usize>;
    assert_eq!(
        define("TIPGUARD_COMMAND_MAC_OFFSET"),
        SafetyCommand::MAC_OFFSET
    );
    assert_eq!(
        define("TIPGUARD_STATUS_MAC_OFFSET"),
        SupervisorStatus::MAC_OFFSET
    );
    assert_eq!(
        define("TIPGUARD_REQUEST_MAC_OFFSET"),
        ResetRequest::MAC_OFFSET
    );
    assert_eq!(
        define("TIPGUARD_SOURCE_SUPERVISOR"),
        source::SUPERVISOR as usize
    );
    assert_eq!(
        define("TIPGUARD_SOURCE_OPERATOR"),
        source::OPERATOR as usize
    );
}
