"""``kiro bag check``, ``kiro bag recover`` and ``kiro replay`` (registered by :func:`add_parsers`).

    kiro bag check run.mcap            # exit 0 OK, 1 truncated (recoverable), 2 unreadable
    kiro bag recover run.mcap fixed.mcap
    kiro replay run.mcap --topics joint_states wrench --clock --rate 1

Bad input (missing file, non-MCAP, truncated bag for replay, unknown topic) is one line on stderr
and exit status 2; never a traceback.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys

from kiro_hydraulic.bag.check import OK, TRUNCATED, UNREADABLE, BagError, check, recover


def _err(prog: str, msg: str) -> int:
    print(f"kiro {prog}: {msg}", file=sys.stderr)
    return 2


def cmd_bag_check(args) -> int:
    report = check(args.bag)
    for line in report.lines():
        print(line)
    return report.status


def cmd_bag_recover(args) -> int:
    report = check(args.bag)
    if report.status == UNREADABLE:
        return _err("bag recover", report.lines()[0])
    try:
        res = recover(args.bag, args.out)
    except BagError as err:
        return _err("bag recover", str(err))
    except OSError as err:
        return _err("bag recover", f"cannot write {args.out}: {err.strerror}")
    state = "was complete" if report.status == OK else "was truncated"
    print(f"{args.out}: wrote {res.messages} messages on {len(res.channels)} channels, {len(res.metadata)} metadata "
          f"records ({args.bag} {state})")
    after = check(args.out)
    return 0 if after.status == OK else _err("bag recover", f"result not valid: {after.lines()[0]}")


def cmd_replay(args) -> int:
    from kiro_hydraulic.bag.replay import Player, open_bag, parse_remaps, select_topics

    try:
        if not (math.isfinite(args.rate) and args.rate > 0):
            raise BagError(f"--rate must be > 0 and finite, not {args.rate}")
        for option, value in (("--start-offset", args.start_offset), ("--delay", args.delay),
                              ("--wait-for-subscribers", args.wait_for_subscribers)):
            if not (math.isfinite(value) and value >= 0):
                raise BagError(f"{option} must be >= 0 and finite, not {value}")
        if args.subscribers is not None and args.subscribers < 0:
            raise BagError(f"--subscribers must be >= 0, not {args.subscribers}")
        info = open_bag(args.bag)
        span_s = (info.end_ns - info.start_ns) * 1e-9
        if args.start_offset > span_s:  # refused before ROS starts, as every other bad option
            raise BagError(f"--start-offset {args.start_offset:g} s is outside the bag's {span_s:.3f} s")
        topics = select_topics(info, args.topics, args.exclude)
        remaps = parse_remaps(args.remap)
    except BagError as err:
        return _err("replay", str(err))
    import rclpy
    from rclpy.signals import SignalHandlerOptions

    stop = {"flag": False}

    def on_signal(_signum, _frame):
        stop["flag"] = True

    rclpy.init(args=[], signal_handler_options=SignalHandlerOptions.NO)  # argv is ours, not ROS's
    old = signal.signal(signal.SIGINT, on_signal), signal.signal(signal.SIGTERM, on_signal)
    node = rclpy.create_node("kiro_replay")
    try:
        player = Player(node, info, topics, remaps, clock=args.clock)
        if args.wait_for_subscribers > 0 and not player.wait_for_subscribers(
                args.wait_for_subscribers, args.subscribers):
            print(f"kiro replay: not every topic matched a subscriber within {args.wait_for_subscribers} s; "
                  "playing anyway", file=sys.stderr)
        if args.delay > 0:
            # Writer-side matching is not reader-side matching: a volatile reader that has not yet
            # discovered our writer drops what we publish (a CI run lost the first 0.19 s this way).
            import time

            time.sleep(args.delay)
        stats = player.play(rate=args.rate, start_offset_s=args.start_offset, loop=args.loop,
                            should_stop=lambda: stop["flag"])
    except BagError as err:
        return _err("replay", str(err))
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        signal.signal(signal.SIGINT, old[0])
        signal.signal(signal.SIGTERM, old[1])
    total = sum(stats.counts.values())
    p50, p99 = stats.percentile_ms(50), stats.percentile_ms(99)
    timing = "" if p99 is None else f"; schedule deviation p50 {p50:.3f} ms, p99 {p99:.3f} ms"
    clock = f", {stats.clock_published} /clock" if args.clock else ""
    print(f"kiro replay: published {total} messages on {len(stats.counts)} topics{clock} in {stats.wall_s:.2f} s"
          f"{timing}", file=sys.stderr)
    for topic, n in stats.counts.items():
        print(f"  {topic}: {n}", file=sys.stderr)
    return 130 if stop["flag"] else 0


def add_parsers(sub) -> None:
    """Add ``bag {check,recover}`` and ``replay`` to the ``kiro`` subparsers."""
    bag = sub.add_parser("bag", help="check or recover an MCAP bag")
    bag_sub = bag.add_subparsers(dest="bag_command", required=True)
    p = bag_sub.add_parser("check", help="exit 0 complete+indexed, 1 truncated (recoverable), 2 unreadable",
                           description=f"Exit status: {OK} readable and indexed, {TRUNCATED} truncated but "
                           f"recoverable (the report gives the count), {UNREADABLE} not MCAP / unreadable.")
    p.add_argument("bag")
    p.set_defaults(func=cmd_bag_check)
    p = bag_sub.add_parser("recover", help="rewrite a truncated bag into a valid indexed one")
    p.add_argument("bag")
    p.add_argument("out")
    p.set_defaults(func=cmd_bag_recover)

    p = sub.add_parser("replay", help="publish a bag's messages with their original timing and QoS",
                       formatter_class=argparse.ArgumentDefaultsHelpFormatter)
    p.add_argument("bag")
    p.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these topics (default: all)")
    p.add_argument("--exclude", nargs="+", metavar="TOPIC", help="not these topics")
    p.add_argument("--rate", type=float, default=1.0, help="playback speed factor")
    p.add_argument("--loop", action="store_true", help="start over at the end")
    p.add_argument("--start-offset", type=float, default=0.0, metavar="S", help="skip the first S seconds")
    p.add_argument("--clock", action="store_true", help="publish /clock from the bag's log time")
    p.add_argument("--remap", nargs="+", metavar="FROM:=TO", help="publish topic FROM on TO")
    p.add_argument("--delay", type=float, default=0.5, metavar="S",
                   help="then wait S seconds more, for the subscribers' side of discovery, before playing")
    p.add_argument("--wait-for-subscribers", type=float, default=0.0, metavar="S",
                   help="first wait up to S seconds until every topic has a subscriber")
    p.add_argument("--subscribers", type=int, default=None, metavar="N",
                   help="with --wait-for-subscribers: also wait for N subscriptions summed over the topics")
    p.set_defaults(func=cmd_replay)
