"""tipguard's drive gate in Python: the rules of the no_std Rust crate tipguard-gate
(gate/src/lib.rs) and of TipguardGate in wire/include/tipguard.h, answer for answer
(wire/tests/gate_mirrors.rs runs one script through all three). Pure Python, no iceoryx2: a
controller on any transport can use it.

A controller drives at gate.speed(now_ns) on every wake-up, and passes every command it
receives through gate.admit(command, origin, now_ns) first."""

import math

WIRE_VERSION = 3
SLOW_DOWN_CEILING = 0.5
MAX_DEADLINE_NS = 2_000_000_000
U64_MAX = 2**64 - 1  # the clock's end: a permit saturates there, as in Rust and C

LEVEL_NOMINAL, LEVEL_WARNING, LEVEL_SLOW_DOWN, LEVEL_EMERGENCY_STOP = 0, 1, 2, 3
KIND_SAMPLE, KIND_HEARTBEAT, KIND_DEADLINE, KIND_AWAITING_INPUT, KIND_SHUTDOWN, KIND_RESET = range(6)
KIND_LAST = KIND_RESET

# Refusal codes (TIPGUARD_REFUSED_* in the C header); each latches the gate.
REFUSED_NONE = 0
REFUSED_WRONG_VERSION = 1
REFUSED_FOREIGN_ORIGIN = 2
REFUSED_NEW_RUN_WITHOUT_START = 3
REFUSED_SEQUENCE_BACK = 4
REFUSED_NO_RUN = 5
REFUSALS = [
    "none",
    "another wire version",
    "a second command source (another publisher origin)",
    "a new supervisor run without a fresh start",
    "the sequence went back",
    "run id 0",
]


def speed_limit(c, slow_down_ceiling: float = SLOW_DOWN_CEILING) -> float:
    """The fastest a controller may drive on command `c`, in [0, 1]: the scale capped by the
    level's ceiling; 0 for another version, an unknown level or kind, a stop kind, NaN."""
    if c.version != WIRE_VERSION or c.kind > KIND_LAST:
        return 0.0
    if c.kind in (KIND_DEADLINE, KIND_AWAITING_INPUT, KIND_SHUTDOWN):
        return 0.0
    if c.level in (LEVEL_NOMINAL, LEVEL_WARNING):
        ceiling = 1.0
    elif c.level == LEVEL_SLOW_DOWN:
        if not slow_down_ceiling >= 0.0:
            return 0.0
        ceiling = min(slow_down_ceiling, 1.0)
    else:
        return 0.0
    if not c.speed_scale >= 0.0:
        return 0.0
    return min(c.speed_scale, ceiling)


class Gate:
    """Follows one supervisor; lets the drive move only under an unexpired drive permit."""

    def __init__(self, deadline_ns: int, slow_down_ceiling: float = SLOW_DOWN_CEILING,
                 shared_clock: bool = True):
        if not 0 < deadline_ns <= MAX_DEADLINE_NS:
            raise ValueError(
                f"a deadline of {deadline_ns} ns: it must be above 0 and at most"
                f" {MAX_DEADLINE_NS} ns"
            )
        if math.isnan(slow_down_ceiling) or not 0.0 <= slow_down_ceiling <= 1.0:
            raise ValueError(f"a SlowDown ceiling of {slow_down_ceiling}: it must lie in [0, 1]")
        self.deadline_ns = deadline_ns
        self.slow_down_ceiling = slow_down_ceiling
        self.shared_clock = shared_clock
        self.pinned = None  # (run_id, origin)
        self.last_seq = 0
        self.refused = REFUSED_NONE
        self.permit = None  # (from_ns, until_ns, speed)

    def _check(self, c, origin) -> int:
        if c.version != WIRE_VERSION:
            return REFUSED_WRONG_VERSION
        if c.run_id == 0:
            return REFUSED_NO_RUN
        if self.pinned is None:
            return REFUSED_NONE
        run, pinned_origin = self.pinned
        if c.run_id == run:
            if origin != pinned_origin:
                return REFUSED_FOREIGN_ORIGIN
            if c.seq <= self.last_seq:
                return REFUSED_SEQUENCE_BACK
            return REFUSED_NONE
        if not (c.seq == 0 and c.kind == KIND_AWAITING_INPUT):
            return REFUSED_NEW_RUN_WITHOUT_START
        return REFUSED_NONE

    def admit(self, c, origin, now_ns: int) -> int:
        """REFUSED_NONE when command `c` from publisher `origin`, received at `now_ns`, is
        admitted (its permit replaces the last one); else the refusal, which latches."""
        if self.refused != REFUSED_NONE:
            return self.refused
        refusal = self._check(c, origin)
        if refusal != REFUSED_NONE:
            self.refused = refusal
            self.permit = None
            return refusal
        self.pinned = (c.run_id, origin)
        self.last_seq = c.seq
        length = min(c.permit_ns, self.deadline_ns)
        until = min(now_ns + length, U64_MAX)
        if self.shared_clock:
            until = min(until, c.stamp_ns + length, U64_MAX)
        self.permit = (now_ns, until, speed_limit(c, self.slow_down_ceiling))
        return REFUSED_NONE

    def speed(self, now_ns: int) -> float:
        """The speed the gate lets the drive move at `now_ns`, in [0, 1]."""
        if self.refused != REFUSED_NONE or self.permit is None:
            return 0.0
        from_ns, until_ns, speed = self.permit
        if now_ns < from_ns or now_ns >= until_ns:
            return 0.0
        return speed

    def expires_ns(self, now_ns: int):
        """When the motion granted now ends, or None when nothing is granted."""
        if self.speed(now_ns) > 0.0:
            return self.permit[1]
        return None
