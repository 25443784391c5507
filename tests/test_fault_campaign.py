"""The fault campaign as a property (issue #6): generated input streams, drive-fault schedules
and facility commands through the whole server tick — states, engage/park mover, fault
descent, CAN link, simulated drives on the virtual bus — stepped in simulated time.

For every example (bus sends may also start failing at some tick): every command sent is
finite and inside the stroke; over every window in which the drives were told *enable
operation* (they follow the target), with every send gone out (a command whose frames failed
never reached them), the commanded lengths keep the velocity, acceleration and jerk limits,
measured by finite differences of what went on the bus; and the MCAP the run wrote reads
back. In *quick stop* the drives brake on their own ramp (CiA 402) and ignore the target, so
those windows are excluded from the v/a/j check, not from the stroke check.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path
from typing import Any

import can
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hw_bridge.codec import CW_ENABLE_OPERATION
from hw_bridge.faults import KINDS
from mcserver.config import default_config, with_overrides
from mcserver.mcaplog import read_run
from mcserver.server import RunOptions, Server
from mcserver.zenoh_io import Command

CFG = with_overrides(
    default_config(),
    server={
        "zenoh_listen": "",  # no endpoint: the harness hands samples to the tick directly
        "zenoh_connect": "",
        "engage_velocity": 0.5,  # a quicker engage move, so each example reaches cueing
        "engage_acceleration": 2.0,
        "engage_jerk": 20.0,
    },
)
DT = CFG.loop.dt
V = max(CFG.smoother.max_velocity, CFG.server.engage_velocity)
A = max(CFG.smoother.max_acceleration, CFG.server.engage_acceleration)
J = max(CFG.smoother.max_jerk, CFG.server.engage_jerk)

finite = st.floats(-12.0, 12.0, allow_nan=False)
wild = st.sampled_from([math.nan, math.inf, -math.inf, 1e9, -1e9, 40.0])
JUNK = [b"{", b"[]", b'{"seq": 1}', b'{"seq": "x", "t": 0}', b"\xff\xfe", b"x" * 5000]

#: One stretch of input: (kind, ticks, amplitude per axis, frequency Hz, a wild value).
segment = st.tuples(
    st.sampled_from(["sine", "sine", "step", "silence", "wild", "junk", "seq-back", "flood"]),
    st.integers(5, 90),
    st.lists(finite, min_size=6, max_size=6),
    st.floats(0.05, 3.0),
    wild,
)


def expand(segments: list[tuple[str, int, list[float], float, float]]) -> list[list[bytes]]:
    """Per tick, the payloads that arrive during it (the loop uses the newest)."""
    out: list[list[bytes]] = []
    seq = 0

    def sample(k: int, amp: list[float], f: float, s: int, bad: float | None = None) -> bytes:
        w = math.sin(2 * math.pi * f * k * DT)
        v = [a * w for a in amp]
        if bad is not None:
            v[k % 6] = bad
        body = {"seq": s, "t": k * DT, "accel": v[:3], "alpha": [x / 4 for x in v[3:]]}
        return json.dumps(body).encode()  # NaN/Infinity as the non-JSON tokens a publisher may send

    for kind, ticks, amp, f, bad in segments:
        for _ in range(ticks):
            k = len(out)
            seq += 1
            if kind == "silence":
                out.append([])
            elif kind == "junk":
                out.append([JUNK[k % len(JUNK)]])
            elif kind == "wild":
                out.append([sample(k, amp, f, seq, bad)])
            elif kind == "seq-back":
                out.append([sample(k, amp, f, max(seq - 10, 0))])
            elif kind == "flood":  # a burst of samples inside one tick
                out.append([sample(k, amp, f, seq + i) for i in range(20)])
                seq += 20
            elif kind == "step":
                out.append([_step(k, amp, seq)])
            else:
                out.append([sample(k, amp, f, seq)])
    return out


def _step(k: int, amp: list[float], seq: int) -> bytes:
    body = {"seq": seq, "t": k * DT, "accel": amp[:3], "alpha": [x / 4 for x in amp[3:]]}
    return json.dumps(body).encode()


@st.composite
def fault_spec(draw: st.DrawFn) -> str:
    kind = draw(st.sampled_from(KINDS))
    node = draw(st.integers(0, 6)) if kind != "flood" else 0
    when = draw(st.floats(0.5, 6.0))
    return (
        f"{kind}:{node}@{when:.2f}"
        if kind not in ("lag", "drop")
        else f"{kind}:{node}:{draw(st.floats(0.2, 20))}@{when:.2f}"
    )


commands = st.lists(st.tuples(st.integers(0, 600), st.sampled_from(["engage", "park", "estop", "reset"])), max_size=4)


def run_campaign(
    tmp: Path,
    payloads: list[list[bytes]],
    faults: list[str],
    cmds: list[tuple[int, str]],
    send_fails_from: int | None = None,
) -> Server:
    """Run the server tick over ``payloads`` (per tick, the samples arriving in it) with the rig's
    ``faults``, facility ``cmds`` at given ticks and, from tick ``send_fails_from``, every CAN
    send failing as python-can reports it (``CanOperationError``)."""
    srv = Server(CFG, RunOptions(sim_rig=True, engage=True, log_dir=tmp, quiet=True, sim_faults=tuple(faults)))
    rig = srv.rig
    assert rig is not None
    # The server steps the rig after each SYNC; its heartbeats go by simulated time here.
    beat = rig.heartbeats
    rig.heartbeats = lambda now=None: None  # type: ignore[method-assign]
    clock = [1000.0]
    srv.clock = lambda: clock[0]
    current: list[bytes] = []
    srv.zio.newest_sample = lambda: current[-1] if current else None  # type: ignore[method-assign]
    due: dict[int, list[str]] = {}
    for k, c in cmds:
        due.setdefault(k, []).append(c)
    tick = [0]
    srv.zio.pending_commands = lambda: [Command(c) for c in due.get(tick[0], [])]  # type: ignore[method-assign]
    sent: list[tuple[np.ndarray, Any]] = []
    send = srv.link.send

    def recording_send(lengths: Any, controlword: Any = CW_ENABLE_OPERATION) -> list[str]:
        problems = send(lengths, controlword)
        # A command whose frames did not go out never reached the drives: it breaks the window.
        sent.append((np.array(lengths, dtype=float), controlword if not problems else None))
        return problems

    srv.link.send = recording_send  # type: ignore[method-assign]
    beat(clock[0])
    rig.poll(0.0)  # the NMT start the server sent while starting up
    for k in range(len(payloads) + 60):  # the input, then a second of nothing
        tick[0] = k
        if k == send_fails_from:
            srv.bus.send = _failing_send  # type: ignore[method-assign]
        clock[0] += DT
        beat(clock[0])
        current[:] = payloads[k] if k < len(payloads) else []
        msgs = srv.tick(clock[0])  # (the drives answer its SYNC inside it)
        srv.writer.put(msgs, 1_000_000_000 + k * round(DT * 1e9))
    srv.request_exit("campaign over")
    srv.shutdown()
    srv.sent = sent  # type: ignore[attr-defined]
    return srv


def _failing_send(msg: object, timeout: float | None = None) -> None:
    raise can.CanOperationError("Transmit buffer full")


def check_invariant(sent: list[tuple[np.ndarray, Any]], log: Path) -> None:
    L = np.array([s[0] for s in sent])
    assert np.all(np.isfinite(L))
    p = CFG.platform
    assert L.min() >= p.leg_min - 1e-9 and L.max() <= p.leg_max + 1e-9
    following = np.array([isinstance(w, int) and w == CW_ENABLE_OPERATION for _, w in sent])
    for order, limit in ((1, V), (2, A), (3, J)):
        d = np.diff(L, n=order, axis=0) / DT**order
        ok_rows = np.array([following[i : i + order + 1].all() for i in range(len(d))], dtype=bool)
        worst = float(np.max(np.abs(d[ok_rows]), initial=0.0))
        assert worst <= limit * (1 + 1e-6) + 1e-6, (order, worst, limit)
    run = read_run(log)
    assert run.finished and len(run.topics["/platform/command"]) > 0


@settings(max_examples=30, deadline=None)
@given(
    segments=st.lists(segment, min_size=2, max_size=8),
    faults=st.lists(fault_spec(), max_size=2),
    cmds=commands,
    send_fails_from=st.one_of(st.none(), st.none(), st.integers(0, 600)),
)
def test_no_input_fault_or_command_schedule_breaks_the_safety_invariant(
    tmp_path_factory: pytest.TempPathFactory,
    segments: list,
    faults: list[str],
    cmds: list,
    send_fails_from: int | None,
) -> None:
    payloads = expand([("silence", 150, [0.0] * 6, 1.0, 0.0), *segments])  # the engage move first
    srv = run_campaign(tmp_path_factory.mktemp("campaign"), payloads, faults, cmds, send_fails_from)
    check_invariant(srv.sent, srv.log_path)  # type: ignore[attr-defined]


def test_the_campaign_harness_reaches_cueing_and_sees_a_fault(tmp_path: Path) -> None:
    """The harness itself: without faults the platform engages and cues; with a stuck drive it
    faults — so the property above exercises the states it claims to."""
    payloads = expand([("sine", 420, [2.0, 1.0, 0.5, 0.3, 0.2, 0.1], 0.5, 0.0)])
    srv = run_campaign(tmp_path / "a", payloads, [], [])
    run = read_run(srv.log_path)
    states = [m["state"] for m in run.topics["/server/state"]]
    assert "ENGAGED" in states and "FAULT" not in states
    check_invariant(srv.sent, srv.log_path)  # type: ignore[attr-defined]
    srv = run_campaign(tmp_path / "b", payloads, ["stuck:2@3"], [])
    states = [m["state"] for m in read_run(srv.log_path).topics["/server/state"]]
    assert "ENGAGED" in states and "FAULT" in states
    check_invariant(srv.sent, srv.log_path)  # type: ignore[attr-defined]


def test_a_quick_stop_brakes_on_the_drive_ramp_and_never_leaves_the_stroke() -> None:
    """Found by the campaign: the simulated drive's quick stop used to aim its servo at the
    stopping point, a loop that *gained* speed above about 0.4 m/s and ran past the stroke."""
    import random

    from hw_bridge.drive import SimDrive

    cfg = default_config()
    stroke = cfg.platform.leg_max - cfg.platform.leg_min
    for v0, start in ((1.0, 3.2), (-0.6, 3.0), (2.0, 3.9)):
        d = SimDrive(1, cfg.actuator, cfg.rig, DT, cfg.platform.leg_min, stroke, start, random.Random(1))
        d.velocity = v0
        speeds = []
        for _ in range(120):
            d._quick_stop()
            speeds.append(abs(d.velocity))
            assert cfg.platform.leg_min - 1e-12 <= d.length <= cfg.platform.leg_max + 1e-12
        assert all(b <= a + 1e-12 for a, b in itertools.pairwise(speeds))  # never faster
        assert speeds[-1] == 0.0
        if start + v0 * v0 / (2 * cfg.rig.quick_stop_decel) < cfg.platform.leg_max:
            travelled = abs(d.length - start)
            assert travelled <= v0 * v0 / (2 * cfg.rig.quick_stop_decel) + abs(v0) * DT


def test_failing_bus_sends_while_cueing_are_a_fault_with_the_reason_logged(tmp_path: Path) -> None:
    payloads = expand([("sine", 420, [2.0, 1.0, 0.5, 0.3, 0.2, 0.1], 0.5, 0.0)])
    srv = run_campaign(tmp_path, payloads, [], [], send_fails_from=330)
    states = read_run(srv.log_path).topics["/server/state"]
    faults = [m["reason"] for m in states if m["state"] == "FAULT"]
    assert "ENGAGED" in [m["state"] for m in states]
    assert faults and "CAN send of 0x" in faults[0] and "failed" in faults[0], faults
    check_invariant(srv.sent, srv.log_path)  # type: ignore[attr-defined]
