"""The ``hw_bridge`` command line: ``hw_bridge sim`` runs the simulated six-drive rig."""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from collections.abc import Sequence
from types import FrameType

from mcserver.canlink import open_bus
from mcserver.config import load_config
from mcserver.errors import McServerError

from .faults import KINDS, FaultSpecError, parse_fault
from .rig import SimRig


def _cmd_sim(args: argparse.Namespace) -> int:
    cfg = load_config(args.config)
    faults = [parse_fault(s) for s in args.fault]
    bus = open_bus(cfg.can, channel=args.channel, interface=args.interface)
    stop = threading.Event()

    def on_signal(signum: int, frame: FrameType | None) -> None:
        del signum, frame
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    start = [args.initial] * 6 if args.initial is not None else None
    rig = SimRig(bus, cfg, faults, start)
    nodes = ", ".join(str(int(n)) for n in cfg.can.node_ids)
    print(
        f"hw_bridge sim: six drives (nodes {nodes}) on {args.interface}:{args.channel}, "
        f"tick {cfg.loop.dt * 1000:.2f} ms per SYNC" + (f", faults: {', '.join(args.fault)}" if args.fault else ""),
        flush=True,
    )
    try:
        rig.serve(stop, args.duration)
    finally:
        bus.shutdown()
    print(
        f"hw_bridge sim: stopped after {rig.syncs} SYNCs, {rig.frames_in} frames in, {rig.bad_frames} malformed",
        flush=True,
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser."""
    parser = argparse.ArgumentParser(prog="hw_bridge", description="The hardware side of the mcserver CAN bus.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    sim = sub.add_parser(
        "sim",
        help="run the simulated six-drive rig on a CAN bus",
        description="Six simulated leg drives (CiA 402 state machine, CSP target latched on "
        "SYNC, the thesis's servo model integrated one tick per SYNC, 1 µm quantisation, "
        "heartbeats, EMCY) answering the protocol of config/actuators.dbc on any python-can "
        "bus. Runs until SIGTERM/SIGINT or --duration.",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="fault specs: KIND[:NODE][:VALUE][@SECONDS], KIND one of "
        + ", ".join(KINDS)
        + "\n  e.g. --fault silent:3@2 (drive 3 falls silent 2 s in), --fault drop:2:0.5",
    )
    sim.add_argument("--config", metavar="FILE", help="config TOML (default: the shipped one)")
    sim.add_argument(
        "--interface", choices=("virtual", "socketcan"), default="socketcan",
        help="python-can interface (default: socketcan)",
    )  # fmt: skip
    sim.add_argument("--channel", default="vcan0", help="bus channel (default: vcan0)")
    sim.add_argument("--fault", action="append", default=[], metavar="SPEC", help="inject a fault (repeatable)")
    sim.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    sim.add_argument("--initial", type=float, metavar="M", help="initial leg length, m (default: retracted)")
    sim.set_defaults(func=_cmd_sim)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: bad input exits 2 with a one-line reason."""
    args = build_parser().parse_args(argv)
    try:
        rc: int = args.func(args)
    except (McServerError, FaultSpecError) as e:
        print(f"hw_bridge: error: {e}", file=sys.stderr)
        return 2
    return rc


if __name__ == "__main__":
    sys.exit(main())
