"""A flight-model stand-in: publishes a profile (built-in or CSV) over Zenoh in real time, as
the input contract of DESIGN.md (``motion/<platform>/aircraft``, one JSON object per sample).

    python -m mcserver.publisher --profile thesis-combined --connect tcp/127.0.0.1:7447

The profile is played at ``--rate`` Hz (resampled: newest row at or before each instant) and
loops when ``--loop`` is given. Bounded: it stops after ``--duration`` seconds or the profile.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence

from .errors import McServerError
from .guard import AircraftSample
from .profiles import BUILTIN, Profile, resolve
from .zenoh_io import open_session


def sample_json(s: AircraftSample, seq: int, t: float) -> bytes:
    """The input-contract JSON of one sample."""
    obj: dict[str, object] = {
        "seq": seq,
        "t": round(t, 6),
        "accel": [float(x) for x in s.accel],
        "alpha": [float(x) for x in s.alpha],
    }
    if s.omega is not None:
        obj["omega"] = [float(x) for x in s.omega]
    if s.euler is not None:
        obj["euler"] = [float(x) for x in s.euler]
    return json.dumps(obj, separators=(",", ":")).encode()


def publish(
    profile: Profile,
    *,
    listen: str = "",
    connect: str = "tcp/127.0.0.1:7447",
    platform: str = "sim",
    rate_hz: float = 100.0,
    duration: float | None = None,
    loop: bool = False,
    start_delay: float = 0.5,
) -> int:
    """Publish in real time; returns the number of samples sent."""
    session = open_session(listen, connect)
    pub = session.declare_publisher(f"motion/{platform}/aircraft")
    time.sleep(start_delay)  # let the session connect
    dt = 1.0 / rate_hz
    end = duration if duration is not None else (math.inf if loop else profile.duration)
    samples = list(profile.at_ticks(dt, profile.duration))
    n = len(samples)
    t0 = time.monotonic()
    k = 0
    try:
        while k * dt <= end:
            s = samples[k % n] if loop else samples[min(k, n - 1)]
            pub.put(sample_json(s, k + 1, k * dt))
            k += 1
            delay = t0 + k * dt - time.monotonic()
            if delay > 0:
                time.sleep(delay)
    except KeyboardInterrupt:
        pass
    finally:
        session.close()  # type: ignore[no-untyped-call]
    return k


def main(argv: Sequence[str] | None = None) -> int:
    """Command line of the profile publisher."""
    ap = argparse.ArgumentParser(
        prog="python -m mcserver.publisher",
        description="Publish an aircraft profile over Zenoh in real time (input contract).",
    )
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--profile", choices=sorted(BUILTIN), help="a built-in profile")
    src.add_argument("--input", metavar="CSV", help="a profile CSV")
    ap.add_argument(
        "--connect", default="tcp/127.0.0.1:7447", metavar="EP", help="Zenoh endpoint of the server"
    )
    ap.add_argument(
        "--listen", default="", metavar="EP", help="or listen here for the server to connect"
    )
    ap.add_argument("--platform", default="sim", help="platform id (default: sim)")
    ap.add_argument(
        "--rate", type=float, default=100.0, metavar="HZ", help="samples per second (default 100)"
    )
    ap.add_argument("--duration", type=float, metavar="S", help="stop after S seconds")
    ap.add_argument("--loop", action="store_true", help="repeat the profile")
    ap.add_argument(
        "--delay",
        type=float,
        default=0.5,
        metavar="S",
        help="wait S seconds before the first sample (default 0.5)",
    )
    args = ap.parse_args(argv)
    if not 0.1 <= args.rate <= 10_000:
        print(f"publisher: error: --rate (={args.rate:g}) must be in [0.1, 10000]", file=sys.stderr)
        return 2
    try:
        profile = resolve(args.profile, args.input, 1.0 / args.rate, None)
        n = publish(
            profile,
            listen=args.listen,
            connect=args.connect if not args.listen else "",
            platform=args.platform,
            rate_hz=args.rate,
            duration=args.duration,
            loop=args.loop,
            start_delay=args.delay,
        )
    except McServerError as e:
        print(f"publisher: error: {e}", file=sys.stderr)
        return 2
    print(f"publisher: sent {n} samples of {profile.name}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
