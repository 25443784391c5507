"""The contract between the server's CAN link and the drives, run against every backend:
python-can's virtual bus always, a real kernel vcan0 where there is one (tools/uml_vcan.py)."""

from __future__ import annotations

import math
import time
from collections.abc import Iterator
from dataclasses import dataclass

import can
import numpy as np
import pytest

from hw_bridge.codec import DriveState
from hw_bridge.faults import parse_fault
from hw_bridge.rig import SimRig
from mcserver.canlink import CanLink, LinkError, LinkReading, open_bus
from mcserver.config import Config, with_overrides

from .conftest import Backend

START = 2.9  # m, where the legs stand at power-on in these tests


@dataclass
class Bench:
    cfg: Config
    link: CanLink
    rig: SimRig
    buses: list[can.BusABC]
    real_socket: bool

    def tick(self, lengths: np.ndarray) -> LinkReading:
        """One lockstep tick: send (RPDOs + SYNC), let the rig answer, collect."""
        self.link.send(lengths)
        self.settle()
        return self.link.collect()

    def settle(self) -> None:
        """Let the rig process everything up to the SYNC just sent and its answers arrive."""
        syncs = self.rig.syncs
        deadline = time.monotonic() + 1.0
        while time.monotonic() < deadline:
            self.rig.poll(timeout=0.05)
            if self.rig.syncs > syncs or not self.real_socket:
                break
        if self.real_socket:  # the rig's answers are still crossing the kernel
            time.sleep(0.005)


@pytest.fixture
def bench(backend: Backend, cfg: Config) -> Iterator[Bench]:
    c = with_overrides(cfg, can=backend.overrides())
    server_bus = open_bus(c.can)
    rig_bus = open_bus(c.can)
    rig = SimRig(rig_bus, c, initial_lengths=[START] * 6)
    link = CanLink(server_bus, c.can, c.loop.dt)
    b = Bench(c, link, rig, [server_bus, rig_bus], backend.interface != "virtual")
    yield b
    for bus in b.buses:
        bus.shutdown()


def _up(b: Bench) -> LinkReading:
    return b.link.bring_up(step=b.settle)


def test_bring_up_reaches_operation_enabled_on_six_drives(bench: Bench) -> None:
    r = _up(bench)
    assert r.all_enabled and r.ok
    assert np.allclose(r.lengths, START, atol=1e-6)
    assert all(d.state == DriveState.OPERATION_ENABLED for d in bench.rig.drives.values())


def test_a_stroke_step_is_followed_with_the_servo_time_constant(bench: Bench) -> None:
    _up(bench)
    step = 0.01  # small enough that the valve does not saturate
    target = np.full(6, START + step)
    got = [bench.tick(target) for _ in range(12)]
    assert all(r.ok for r in got), [r.faults for r in got if not r.ok]
    x = np.array([r.lengths[0] for r in got]) - START
    assert np.all(np.diff(x) >= -1e-9) and x.max() <= step + 1e-6  # first order: no overshoot
    # The TPDO after SYNC k reports the leg after k ticks: 1 − x/step = exp(−k·dt/τ).
    k = np.arange(1, 13)
    frac = 1 - x / step
    keep = frac > 0.02
    tau = -np.sum(k[keep] * bench.cfg.loop.dt) / np.sum(np.log(frac[keep]))
    tau_thesis = bench.cfg.actuator.time_constant
    assert tau_thesis == pytest.approx(0.0329, abs=1e-4)
    assert tau == pytest.approx(tau_thesis, rel=0.10)


FAULTS = [
    ("silent:3", "drive 3 (leg 3): no TPDO"),
    ("stuck:2", "drive 2 (leg 2): following error"),
    ("lag:4:50", "drive 4 (leg 4): following error"),
    ("corrupt:5", "malformed frame: TPDO from node 5"),
    ("drop:1", "drive 1 (leg 1): no TPDO"),
    ("counter:6", "drive 6 (leg 6): counter"),
    ("emcy:2", "drive 2 (leg 2): EMCY 0x6100"),
    ("flood:0:400", "bus flood"),
]


@pytest.mark.parametrize(("spec", "needle"), FAULTS, ids=[f[0] for f in FAULTS])
def test_each_injected_fault_is_detected_within_two_ticks_and_named(bench: Bench, spec: str, needle: str) -> None:
    _up(bench)
    # Move the legs so that a stuck or lagging drive shows a following error quickly.
    for _ in range(3):
        assert bench.tick(np.full(6, START)).ok
    bench.rig.add_fault(parse_fault(spec))
    target = np.full(6, START)
    seen: list[str] = []
    # A following error needs the window to fill first: the drive's own fault ticks, then two.
    allowed = 2 + (bench.cfg.rig.following_error_ticks if "following" in needle else 0)
    ticks = 0
    while ticks < allowed and not any(needle in f for f in seen):
        target = target + 0.02  # 1.2 m/s demand: a healthy servo keeps up within the window
        seen += bench.tick(target).faults
        ticks += 1
    assert any(needle in f for f in seen), seen


def test_heartbeat_loss_is_detected_and_named(bench: Bench) -> None:
    _up(bench)
    bench.rig.add_fault(parse_fault("heartbeat:4"))
    t0 = time.monotonic()
    found = None
    while time.monotonic() - t0 < 1.0 and found is None:
        r = bench.tick(np.full(6, START))
        found = next((f for f in r.faults if "drive 4 (leg 4): heartbeat lost" in f), None)
        time.sleep(0.005)
    assert found is not None
    # detected within one heartbeat timeout + two ticks of the last heartbeat
    assert time.monotonic() - t0 < (
        bench.cfg.can.heartbeat_timeout_ms / 1000 + bench.cfg.rig.heartbeat_ms / 1000 + 3 * bench.cfg.loop.dt + 0.1
    )


def test_quick_stop_and_disable(bench: Bench) -> None:
    _up(bench)
    bench.link.quick_stop()
    bench.settle()
    states = bench.link.collect().states
    assert all(s in (DriveState.QUICK_STOP_ACTIVE, DriveState.SWITCH_ON_DISABLED) for s in states)
    bench.link.disable()
    bench.settle()
    bench.rig.poll(timeout=0.05)
    assert all(d.state == DriveState.SWITCH_ON_DISABLED for d in bench.rig.drives.values())


class _FailingBus(can.BusABC):  # type: ignore[misc]
    """A bus whose sends fail as python-can reports them (CanOperationError)."""

    def __init__(self) -> None:
        super().__init__(channel="failing")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        raise can.CanOperationError("Transmit buffer full")

    def _recv_internal(self, timeout: float | None) -> tuple[None, bool]:
        return None, False


def test_send_failures_are_reported_not_raised(cfg: Config) -> None:
    link = CanLink(_FailingBus(), cfg.can, cfg.loop.dt)
    problems = link.send(np.full(6, 3.0))
    assert len(problems) == 7 and "failed: Transmit buffer full" in problems[0]
    assert link.send_failures == 7


def test_a_missing_bus_is_a_one_line_explanation(cfg: Config) -> None:
    # Here (no AF_CAN in the kernel) python-can raises OSError errno 97; inside UML, where
    # SocketCAN exists but there is no can0, ENODEV. Either way: one line and the fix.
    try:
        open_bus(with_overrides(cfg, can={"interface": "socketcan", "channel": "can0"}).can).shutdown()
    except LinkError as e:
        msg = str(e)
    else:
        pytest.skip("this host has a real can0")
    assert "\n" not in msg
    if "errno 97" in msg:
        assert "SocketCAN is not available" in msg and "--sim-rig" in msg
    else:
        assert "no CAN interface 'can0'" in msg and "ip link" in msg


def test_bring_up_names_the_drive_that_does_not_come_up(cfg: Config) -> None:
    c = with_overrides(cfg, can={"interface": "virtual", "channel": "bringup-fail", "bring_up_timeout_s": 0.3})
    a, b = open_bus(c.can), open_bus(c.can)
    rig = SimRig(b, c, [parse_fault("silent:5")], [START] * 6)
    link = CanLink(a, c.can, c.loop.dt)
    with pytest.raises(LinkError, match=r"drive 5 \(leg 5\)"):
        link.bring_up(step=rig.poll)
    a.shutdown()
    b.shutdown()
    assert math.isfinite(rig.lengths()[0])


def test_measurement_noise_and_latency_are_as_configured(cfg: Config) -> None:
    c = with_overrides(
        cfg,
        can={"interface": "virtual", "channel": "noise"},
        rig={"noise_um": 20.0, "latency_ticks": 2, "seed": 7},
    )
    a, b = open_bus(c.can), open_bus(c.can)
    rig = SimRig(b, c, initial_lengths=[START] * 6)
    link = CanLink(a, c.can, c.loop.dt)
    link.bring_up(step=rig.poll)
    meas, true = [], []
    for k in range(300):
        target = START + 0.05 * np.sin(k / 20)
        link.send(np.full(6, target))
        rig.poll()
        r = link.collect()
        meas.append(r.lengths[0])
        true.append(rig.lengths()[0])
    a.shutdown()
    b.shutdown()
    m, t = np.array(meas[50:]), np.array(true[50:])
    # Reported = true of two ticks before + noise of σ = 20 µm (quantised to 1 µm).
    resid = m[2:] - t[:-2]
    assert abs(np.mean(resid)) < 5e-6
    assert np.std(resid) == pytest.approx(20e-6, rel=0.25)
    assert np.std(m - t) > 3 * np.std(resid)  # without the delay the error is much larger


def test_an_answer_one_sync_late_counts_as_missing_not_as_a_counter_fault(cfg: Config) -> None:
    """On a starved host (seen inside UML) a drive's TPDO for SYNC k can arrive only after SYNC
    k+1 went out. That is a late answer — bridged and counted like a missing one — not the
    wrong-counter fault a confused drive gets."""
    from hw_bridge.codec import STATE_BITS, Statusword, Tpdo

    c = with_overrides(cfg, can={"interface": "virtual", "channel": "late-answer"})
    a, b = open_bus(c.can), open_bus(c.can)
    link = CanLink(a, c.can, c.loop.dt)
    try:
        link.send(np.full(6, 3.0))
        link.send(np.full(6, 3.0))  # SYNC k+1 before anyone answered SYNC k
        sw = STATE_BITS[DriveState.OPERATION_ENABLED] | Statusword.REMOTE
        for node in c.can.node_ids:
            late = (link.counter - 1) & 0xFF if node == c.can.node_ids[2] else link.counter
            can_id, data = Tpdo(int(node), int(sw), 500_000, late, 0).encode()
            b.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False))
        time.sleep(0.01)
        r = link.collect()
    finally:
        a.shutdown()
        b.shutdown()
    assert not any("does not echo" in f for f in r.faults), r.faults
    assert any("leg 3" in f and "no TPDO for SYNC" in f and "late" in f for f in r.faults), r.faults
    assert math.isnan(r.lengths[2]) and np.all(np.isfinite(np.delete(r.lengths, 2)))
