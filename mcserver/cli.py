"""The ``mcserver`` command line."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from .config import DEFAULT_CONFIG_PATH, load_config
from .errors import McServerError
from .profiles import BUILTIN, resolve


def _positive(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not v > 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be a positive number of seconds")
    return v


def _cmd_simulate(args: argparse.Namespace) -> int:
    from .simulate import simulate

    cfg = load_config(args.config)
    profile = resolve(args.profile, args.input, cfg.loop.dt, args.duration)
    s = simulate(cfg, profile, args.out, args.duration)
    print(
        f"simulated {s.duration_s:.2f} s ({s.ticks} ticks at {cfg.loop.rate_hz:g} Hz) of "
        f"{profile.name} in {s.wall_s:.2f} s ({s.speed:.0f}x real time)"
    )
    print(
        f"legs {s.min_length:.4f}..{s.max_length:.4f} m (stroke {cfg.platform.leg_min}.."
        f"{cfg.platform.leg_max}); clamp active {s.clamp_ticks} ticks; faults {s.faults}; "
        f"FK failures {s.fk_failures}"
    )
    print(f"log: {s.out} ({s.messages} messages)")
    return 1 if s.faults else 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser (also used to render --help in the docs)."""
    parser = argparse.ArgumentParser(
        prog="mcserver",
        description="Motion-cueing server for a six-actuator synergistic motion platform "
        "(classical washout after Acres 1985).",
    )
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    sim = sub.add_parser(
        "simulate",
        help="run a profile offline through the cueing chain and simulated legs, log to MCAP",
        description="Run an input profile through the same tick step the server uses, in "
        "simulated time and as fast as possible, starting engaged at neutral, with the "
        "thesis's actuator servo model closing the loop through forward kinematics. Writes "
        "every MCAP topic of the design (log_time = simulated time).",
    )
    sim.add_argument(
        "--config",
        default=None,
        metavar="FILE",
        help=f"platform and cueing config (TOML); default: {DEFAULT_CONFIG_PATH.name}",
    )
    src = sim.add_mutually_exclusive_group(required=True)
    src.add_argument("--profile", choices=sorted(BUILTIN), help="a built-in input profile")
    src.add_argument(
        "--input",
        metavar="CSV",
        help="a profile CSV: t,accel_x,accel_y,accel_z,alpha_x,alpha_y,alpha_z"
        "[,omega_x,omega_y,omega_z][,roll,pitch,yaw]",
    )
    sim.add_argument("--out", required=True, metavar="RUN.mcap", help="the log to write")
    sim.add_argument(
        "--duration",
        type=_positive,
        metavar="S",
        help="simulated seconds (default: the profile's own length; the last sample holds)",
    )
    sim.set_defaults(func=_cmd_simulate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point: run a command; a bad input exits 2 with a one-line reason."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        rc: int = args.func(args)
    except McServerError as e:
        print(f"mcserver: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("mcserver: interrupted", file=sys.stderr)
        return 130
    return rc


if __name__ == "__main__":
    sys.exit(main())
