"""tipguard's wire messages (version 3) for Python peers (iceoryx2's Python bindings, `pip
install iceoryx2==0.10.0`). Mirrors wire/include/tipguard.h; ipc/tests/python_peer.rs checks
the layout against the Rust types. Run `python3 tipguard.py` to print the layout."""

import ctypes
import sys

import iceoryx2 as iox2

import tipguard_gate
from tipguard_gate import SLOW_DOWN_CEILING, WIRE_VERSION, Gate  # noqa: F401 (re-exported)

MAC_LEN = 16
AXES = 6
STAGES = 5
LEVELS = ["nominal", "warning", "slow_down", "emergency_stop"]
KINDS = [
    "sample",
    "heartbeat",
    "stale input",
    "awaiting input",
    "supervisor shutdown",
    "operator reset",
]
RESET_RESULTS = [
    "none",
    "accepted",
    "not_latched",
    "cause_persists",
    "stale_stop",
    "other_run",
    "expired",
    "duplicate",
    "invalid",
    "awaiting_input",
    "wrong_version",
    "interlocked",
    "not_interlocked",
    "unknown_kind",
    "started",
    "unauthenticated",
]
REQUEST_RESET = 1
REQUEST_START = 2
INTERLOCK_NONE, INTERLOCK_AWAITING_START = 0, 1


class ImuSample(ctypes.Structure):
    """40 bytes: seq, stamp_ns, values (ax, ay, az m/s^2; gx, gy, gz rad/s)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("values", ctypes.c_float * AXES),
    ]

    @staticmethod
    def type_name() -> str:
        return "TipguardImuSample"


class SafetyCommand(ctypes.Structure):
    """96 bytes: the supervisor's command, every tick. Drive through tipguard_gate.Gate
    (admit every command, drive at gate.speed(now)), never at speed_scale as it is."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("run_id", ctypes.c_uint64),
        ("sample_seq", ctypes.c_uint64),
        ("cause_seq", ctypes.c_uint64),
        ("received_ns", ctypes.c_uint64),
        ("cause", ctypes.c_uint32),
        ("active", ctypes.c_uint32),
        ("speed_scale", ctypes.c_float),
        ("permit_ns", ctypes.c_uint32),
        ("source_id", ctypes.c_uint32),
        ("key_epoch", ctypes.c_uint32),
        ("level", ctypes.c_uint8),
        ("requested", ctypes.c_uint8),
        ("kind", ctypes.c_uint8),
        ("version", ctypes.c_uint8),
        ("stop_profile", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8 * 3),
        ("mac", ctypes.c_uint8 * MAC_LEN),
    ]

    @staticmethod
    def type_name() -> str:
        return "TipguardSafetyCommandV3"

    def speed_limit(self, slow_down_ceiling: float = SLOW_DOWN_CEILING) -> float:
        """The fastest a controller may drive, in [0, 1] (tipguard_gate.speed_limit: the
        same rule as the Rust and C gates); the permit is the gate's."""
        return tipguard_gate.speed_limit(self, slow_down_ceiling)


class SupervisorStatus(ctypes.Structure):
    """352 bytes: the supervisor's status, every tick (and the answer to reset requests)."""

    _fields_ = [
        ("seq", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("sample_seq", ctypes.c_uint64),
        ("ticks", ctypes.c_uint64),
        ("samples_rejected", ctypes.c_uint64),
        ("overruns_total", ctypes.c_uint64),
        ("heap_allocs", ctypes.c_uint64),
        ("pool_allocs", ctypes.c_uint64),
        ("residual_seq", ctypes.c_uint64),
        ("mse", ctypes.c_float * AXES),
        ("mae", ctypes.c_float * AXES),
        ("mse_threshold", ctypes.c_float * AXES),
        ("mae_threshold", ctypes.c_float * AXES),
        ("roll_rad", ctypes.c_float),
        ("pitch_rad", ctypes.c_float),
        ("tilt_margin_rad", ctypes.c_float),
        ("tick_ns", ctypes.c_uint32),
        ("tick_max_ns", ctypes.c_uint32),
        ("budget_ns", ctypes.c_uint32),
        ("stage_ns", ctypes.c_uint32 * STAGES),
        ("stage_max_ns", ctypes.c_uint32 * STAGES),
        ("consecutive_overruns", ctypes.c_uint32),
        ("active", ctypes.c_uint32),
        ("faults", ctypes.c_uint32),
        ("samples_until_judged", ctypes.c_uint32),
        ("level", ctypes.c_uint8),
        ("wake_mode", ctypes.c_uint8),
        ("reset_result", ctypes.c_uint8),
        ("version", ctypes.c_uint8),
        ("interlock", ctypes.c_uint8),
        ("latch_store", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8 * 2),
        ("run_id", ctypes.c_uint64),
        ("stop_id", ctypes.c_uint64),
        ("reset_request_id", ctypes.c_uint64),
        ("reset_cause", ctypes.c_uint32),
        ("resets_accepted", ctypes.c_uint32),
        ("policy_hash", ctypes.c_uint64),
        ("received_ns", ctypes.c_uint64),
        ("samples_dropped", ctypes.c_uint64),
        ("model_hash", ctypes.c_uint64),
        ("profile_hash", ctypes.c_uint64),
        ("source_id", ctypes.c_uint32),
        ("key_epoch", ctypes.c_uint32),
        ("mac", ctypes.c_uint8 * MAC_LEN),
    ]

    @staticmethod
    def type_name() -> str:
        return "TipguardSupervisorStatusV3"


class ResetRequest(ctypes.Structure):
    """64 bytes: an operator's request to release a latched emergency stop (kind
    REQUEST_RESET) or to lift the restart interlock (REQUEST_START); names the supervisor run
    and the stop acknowledged (from the status), stamped with CLOCK_MONOTONIC
    (time.clock_gettime_ns(time.CLOCK_MONOTONIC))."""

    _fields_ = [
        ("request_id", ctypes.c_uint64),
        ("run_id", ctypes.c_uint64),
        ("stop_id", ctypes.c_uint64),
        ("stamp_ns", ctypes.c_uint64),
        ("source_id", ctypes.c_uint32),
        ("key_epoch", ctypes.c_uint32),
        ("version", ctypes.c_uint8),
        ("kind", ctypes.c_uint8),
        ("reserved", ctypes.c_uint8 * 6),
        ("mac", ctypes.c_uint8 * MAC_LEN),
    ]

    @staticmethod
    def type_name() -> str:
        return "TipguardResetRequestV3"


# (max_publishers, max_subscribers, subscriber buffer, history): tipguard_ipc's *_SETTINGS in
# ipc/src/services.rs (ipc/tests/python_peer.rs checks these against them).
SETTINGS = {
    "imu": (1, 8, 4096, 0),
    "command": (1, 8, 256, 1),
    "status": (1, 8, 64, 1),
    "reset": (1, 4, 8, 0),
}
PAYLOADS = {
    "imu": ImuSample,
    "command": SafetyCommand,
    "status": SupervisorStatus,
    "reset": ResetRequest,
}
# Every service drops a full queue's oldest sample: ipc/src/ports.rs opens each with
# enable_safe_overflow(true) and refuses a service without (check_settings there).
SAFE_OVERFLOW = True


def open_service(node, prefix: str, topic: str):
    """The publish-subscribe and event services of `PREFIX/topic`, with tipguard's settings."""
    max_pub, max_sub, buffer, history = SETTINGS[topic]
    name = iox2.ServiceName.new(f"{prefix}/{topic}")
    pubsub = (
        node.service_builder(name)
        .publish_subscribe(PAYLOADS[topic])
        .max_publishers(max_pub)
        .max_subscribers(max_sub)
        .subscriber_max_buffer_size(buffer)
        .history_size(history)
        .enable_safe_overflow(SAFE_OVERFLOW)
        .open_or_create()
    )
    event = node.service_builder(name).event().open_or_create()
    return pubsub, event


def settings_mismatch(pubsub, topic: str):
    """The first setting of an opened `topic` service that differs from tipguard's, as
    (setting, expected, found), or None: the checks of check_settings in ipc/src/ports.rs, in
    its order and with its names. iceoryx2 takes an opener's settings as minimums, so a service
    another process created with 8 command publisher slots opens without an error; a peer must
    refuse it. (The payload's type name and size iceoryx2 checks itself when opening.)"""
    max_pub, max_sub, buffer, history = SETTINGS[topic]
    found = pubsub.static_config
    pairs = [
        ("max_publishers", max_pub, found.max_publishers),
        ("max_subscribers", max_sub, found.max_subscribers),
        ("buffer_size", buffer, found.subscriber_max_buffer_size),
        ("history_size", history, found.history_size),
        ("safe_overflow", int(SAFE_OVERFLOW), int(found.has_safe_overflow)),
    ]
    for setting, expected, have in pairs:
        if expected != have:
            return setting, expected, have
    return None


def layout() -> str:
    """`Struct size align` then `Struct.field offset` lines, then `settings.topic` lines."""
    lines = []
    for t in (ImuSample, SafetyCommand, SupervisorStatus, ResetRequest):
        lines.append(f"{t.type_name()} {ctypes.sizeof(t)} {ctypes.alignment(t)}")
        for field, _ in t._fields_:
            lines.append(f"{t.type_name()}.{field} {getattr(t, field).offset}")
    for topic, values in SETTINGS.items():
        lines.append(f"settings.{topic} " + " ".join(str(v) for v in values))
    return "\n".join(lines)


if __name__ == "__main__":
    sys.stdout.write(layout() + "\n")
