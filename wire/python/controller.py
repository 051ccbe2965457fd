"""A tipguard motion controller in Python: the same behaviour as `tipguard controller`.

Subscribes to PREFIX/command, scales a simulated drive by the commanded speed scale, stops on
EmergencyStop, stops by itself when no command arrives within its deadline, and prints each
transition.

    python3 wire/python/controller.py --prefix tipguard --deadline-ms 200
"""

import argparse
import math
import time

import iceoryx2 as iox2

import tipguard


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--prefix", default="tipguard")
    parser.add_argument("--deadline-ms", type=float, default=200.0)
    parser.add_argument("--speed-mps", type=float, default=0.5)
    parser.add_argument("--period-ms", type=float, default=10.0)
    parser.add_argument("--max-seconds", type=float, default=None)
    args = parser.parse_args()

    iox2.set_log_level(iox2.LogLevel.Error)
    node = (
        iox2.NodeBuilder.new()
        .signal_handling_mode(iox2.SignalHandlingMode.Disabled)
        .create(iox2.ServiceType.Ipc)
    )
    pubsub, event = tipguard.open_service(node, args.prefix, "command")
    subscriber = pubsub.subscriber_builder().create()
    listener = event.listener_builder().create()
    period = iox2.Duration.from_millis(int(args.period_ms))

    start = time.monotonic()
    last_heard = None
    state = None  # (level, scale), "silence" or "refused"
    pinned_run, pinned_origin, last_seq, refused = None, None, -1, None
    print(
        f"controller.py: listening on {args.prefix}/command, deadline {args.deadline_ms:g} ms; "
        "stopped until commanded",
        flush=True,
    )
    while True:
        try:
            listener.timed_wait(period)
        except iox2.ListenerWaitError as e:
            # A signal (SIGCONT after a pause, a terminal's SIGWINCH) cut the wait short: read
            # what came, as after a timeout. Any other wait failure ends the controller.
            if "InterruptSignal" not in str(e):
                raise
        now = time.monotonic()
        latest = None
        while True:
            sample = subscriber.receive()
            if sample is None:
                break
            c = sample.payload().contents
            origin = sample.header.publisher_id.value
            # CommandGate's rule (wire/src/gate.rs), in its order: follow one supervisor run
            # from one publisher; a new run only from its fresh start (seq 0, awaiting input);
            # a sequence that never goes back; anything else stops for good.
            if refused is None:
                if c.version != tipguard.WIRE_VERSION:
                    refused = f"command of wire version {c.version}"
                elif c.run_id == 0:
                    refused = f"command #{c.seq} has run id 0"
                elif pinned_run is None:
                    pass
                elif c.run_id == pinned_run and origin != pinned_origin:
                    refused = f"command #{c.seq} from another publisher: a second command source"
                elif c.run_id == pinned_run and c.seq <= last_seq:
                    refused = f"command #{c.seq} after #{last_seq}: the sequence went back"
                elif c.run_id != pinned_run and not (c.seq == 0 and c.kind == 3):
                    refused = f"run {c.run_id:#x} without a fresh start"
                if refused is None:
                    pinned_run, pinned_origin, last_seq = c.run_id, origin, c.seq
                    latest = (c.seq, c.sample_seq, c.level, c.speed_limit(), c.cause, c.kind)
                if refused is not None:
                    print(
                        f"controller.py: REFUSED, stopped until restarted: {refused}"
                        " -> speed 0.00 m/s",
                        flush=True,
                    )
                    state = "refused"
                    # Nothing of this batch drives, not even a valid command before the
                    # refused one.
                    latest = None
            sample.delete()
        if latest is not None:
            last_heard = now
            seq, sample_seq, level, scale, cause, kind = latest
            if state != (level, scale):
                state = (level, scale)
                name = tipguard.LEVELS[level] if level < 4 else f"unknown level {level}"
                what = tipguard.KINDS[kind] if kind < len(tipguard.KINDS) else "unknown"
                print(
                    f"t={now - start:.3f}s command #{seq} sample #{sample_seq}: {name} ({what})"
                    f" cause 0x{cause:08x} -> speed {scale * args.speed_mps:.2f} m/s",
                    flush=True,
                )
        if (
            refused is None
            and last_heard is not None
            and (now - last_heard) * 1000.0 > args.deadline_ms
            and state != "silence"
        ):
            state = "silence"
            print(
                f"t={now - start:.3f}s: no command within the deadline: stopped by itself"
                " -> speed 0.00 m/s",
                flush=True,
            )
        if args.max_seconds is not None and now - start >= args.max_seconds:
            print("controller.py: exit", flush=True)
            return


if __name__ == "__main__":
    main()
