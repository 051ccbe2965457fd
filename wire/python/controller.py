"""A tipguard motion controller in Python: the same behaviour as `tipguard controller`.

Subscribes to PREFIX/command and drives through the drive gate (tipguard_gate.Gate, the rules
of the no_std Rust crate tipguard-gate): it follows one supervisor, drives at the command's
speed limit only while its drive permit holds (at most the deadline from the command's stamp
and receipt on CLOCK_MONOTONIC), stops on EmergencyStop, and prints each transition. Refuses to start (exit status 1) on a command service created with other settings
than tipguard's, and (exit status 2) on a wake period above the deadline or a deadline above
MAX_DEADLINE_MS (2000 ms).

    python3 wire/python/controller.py --prefix tipguard --deadline-ms 200
"""

import argparse
import math
import sys
import time
from typing import NoReturn

import iceoryx2 as iox2

import tipguard
import tipguard_auth
import tipguard_gate

# The longest deadline a controller accepts (ms): a silent supervisor must stop the drive within
# 2 s. Mirrors MAX_DEADLINE_MS in cli/src/controller.rs.
MAX_DEADLINE_MS = 2000
# Commands taken per wake-up at most: the command service's subscriber buffer.
COMMANDS_PER_WAKE = 256


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", default="tipguard")
    parser.add_argument("--deadline-ms", type=float, default=200.0)
    parser.add_argument("--speed-mps", type=float, default=0.5)
    parser.add_argument("--period-ms", type=float, default=10.0)
    parser.add_argument("--max-seconds", type=float, default=None)
    parser.add_argument(
        "--keys",
        default=None,
        help="the black channel (issue 34): a directory with command.key; a command whose MAC"
        " fails is never heard (the drive stops when its permit runs out)",
    )
    args = parser.parse_args()
    # Each check is written so that NaN fails it too: a NaN deadline would never stop on
    # silence.
    if not 0.0 < args.deadline_ms <= MAX_DEADLINE_MS:
        parser.error(
            f"--deadline-ms {args.deadline_ms:g}: must be above 0 and at most"
            f" {MAX_DEADLINE_MS} ms (MAX_DEADLINE_MS)"
        )
    if not 0.0 < args.period_ms <= args.deadline_ms:
        parser.error(
            f"--period-ms {args.period_ms:g}: must be above 0 and at most the deadline"
            f" ({args.deadline_ms:g} ms), or silence would be noticed a period late"
        )

    key = None
    if args.keys is not None:
        try:
            key = tipguard_auth.load_key(f"{args.keys}/command.key")
        except (OSError, tipguard_auth.BadKey) as e:
            refuse_to_start(f"--keys: {e}")
    unheard = 0
    last_why = None
    signed_without_key = False

    iox2.set_log_level(iox2.LogLevel.Error)
    node = (
        iox2.NodeBuilder.new()
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    service = f"{args.prefix}/command"
    try:
        pubsub, event = tipguard.open_service(node, args.prefix, "command")
    except iox2.PublishSubscribeOpenOrCreateError as e:
        # Another payload type (or another tipguard version) there.
        refuse_to_start(f"cannot open the publish-subscribe service {service!r}: {e}")
    # iceoryx2 opens a service another process created with more room than asked for (8
    # publisher slots, say: a second command source beside the supervisor). Refuse it as the
    # Rust side does (OpenServiceError::Settings, ipc/src/error.rs), before subscribing.
    mismatch = tipguard.settings_mismatch(pubsub, "command")
    if mismatch is not None:
        setting, expected, found = mismatch
        refuse_to_start(
            f"the service {service!r} was created with {setting} = {found}, tipguard requires"
            f" {expected}: another process created it; stop it and remove the service before"
            " starting"
        )
    subscriber = pubsub.subscriber_builder().create()
    listener = event.listener_builder().create()

    start = time.monotonic()
    # The supervisor stamps with this host's CLOCK_MONOTONIC, which time.monotonic_ns reads.
    gate = tipguard.Gate(int(args.deadline_ms * 1e6), tipguard.SLOW_DOWN_CEILING, True)
    last_heard = None
    state = None  # (level, scale), "silence" or "refused"
    print(
        f"controller.py: listening on {args.prefix}/command, deadline {args.deadline_ms:g} ms; "
        "stopped until commanded; black channel "
        + ("on" if key is not None else "off (no --keys: unsigned commands are taken)"),
        flush=True,
    )
    while True:
        now_ns = time.monotonic_ns()
        wait_ms = args.period_ms
        expires = gate.expires_ns(now_ns)
        if expires is not None:
            # A permit is running: wake when it ends, never a full period past it.
            wait_ms = min(wait_ms, (expires - now_ns) / 1e6)
        # In whole microseconds, at least 1: iceoryx2 0.10's listener hands the timeout to
        # SO_RCVTIMEO, where 0 (anything under 1 us) means wait for ever.
        wait_us = max(math.ceil(wait_ms * 1000.0), 1)
        try:
            listener.timed_wait(iox2.Duration.from_micros(wait_us))
        except iox2.ListenerWaitError as e:
            # A signal (SIGCONT after a pause, a terminal's SIGWINCH) cut the wait short: read
            # what came, as after a timeout. Any other wait failure ends the controller.
            if "InterruptSignal" not in str(e):
                raise
        now = time.monotonic()
        now_ns = time.monotonic_ns()
        latest = None
        unheard_now = 0
        # At most a full queue per wake-up: a flood cannot keep the loop from its permit check.
        for _ in range(COMMANDS_PER_WAKE):
            sample = subscriber.receive()
            if sample is None:
                break
            # A copy out of shared memory: verified, then judged, from the copy alone.
            c = tipguard.SafetyCommand.from_buffer_copy(bytes(sample.payload().contents))
            origin = sample.header.publisher_id.value
            sample.delete()
            if key is not None:
                why = tipguard_auth.verify_bytes(
                    bytes(c), "command", key, tipguard_auth.SOURCE_SUPERVISOR
                )
                if why is not None:
                    # Never heard: no permit, no sign of life.
                    unheard += 1
                    unheard_now += 1
                    last_why = why
                    continue
            elif c.key_epoch != 0 or signed_without_key:
                # Fail safe: the deployment signs and this controller cannot verify: stopped
                # until restarted with the command key.
                if not signed_without_key:
                    print(
                        "controller.py: REFUSED, stopped until restarted: a signed command, and"
                        " no --keys to verify it -> speed 0.00 m/s",
                        flush=True,
                    )
                signed_without_key = True
                gate.permit = None
                state = "refused"
                latest = None
                continue
            # Every queued command goes through the gate (a second source hides between two
            # commands of the first); the last one admitted stands.
            if gate.refused == tipguard_gate.REFUSED_NONE:
                code = gate.admit(c, origin, now_ns)
                if code == tipguard_gate.REFUSED_NONE:
                    latest = (c.seq, c.sample_seq, c.level, c.kind, c.cause)
                else:
                    print(
                        "controller.py: REFUSED, stopped until restarted:"
                        f" command #{c.seq}: {tipguard_gate.REFUSALS[code]} -> speed 0.00 m/s",
                        flush=True,
                    )
                    state = "refused"
                    latest = None
        if unheard_now:
            # Once per wake-up at most: a flood of forgeries cannot flood the log.
            print(
                f"controller.py: {unheard_now} command(s) refused by the black channel, not heard"
                f" ({last_why}; {unheard} in all)",
                flush=True,
            )
        if latest is not None:
            last_heard = now
            seq, sample_seq, level, kind, cause = latest
            scale = gate.speed(now_ns)
            if state != (level, scale):
                state = (level, scale)
                name = tipguard.LEVELS[level] if level < 4 else f"unknown level {level}"
                what = tipguard.KINDS[kind] if kind < len(tipguard.KINDS) else "unknown"
                print(
                    f"t={now - start:.3f}s command #{seq} sample #{sample_seq}: {name} ({what})"
                    f" cause 0x{cause:08x} -> speed {scale * args.speed_mps:.2f} m/s",
                    flush=True,
                )
        moving = isinstance(state, tuple) and state[1] > 0.0
        silent = last_heard is not None and (now - last_heard) * 1000.0 >= args.deadline_ms
        if (
            state not in ("refused", "silence")
            and last_heard is not None
            and (silent or (moving and gate.speed(now_ns) == 0.0))
        ):
            state = "silence"
            print(
                f"t={now - start:.3f}s: no command within the deadline (or its drive permit"
                " ended): stopped by itself -> speed 0.00 m/s",
                flush=True,
            )
        if args.max_seconds is not None and now - start >= args.max_seconds:
            print("controller.py: exit", flush=True)
            return


def refuse_to_start(reason: str) -> NoReturn:
    """Prints why the controller will not run, and exits with status 1: it never drives."""
    print(f"controller.py: REFUSED, not started: {reason} -> speed 0.00 m/s", flush=True)
    sys.exit(1)


if __name__ == "__main__":
    main()
