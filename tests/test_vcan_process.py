"""`hw_bridge sim` as its own process on a real kernel vcan0, the server's link in this one."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from hw_bridge.codec import DriveState
from mcserver.canlink import CanLink, open_bus
from mcserver.config import Config, with_overrides

from .conftest import require_vcan


@pytest.mark.vcan
def test_separate_rig_process_over_vcan(cfg: Config) -> None:
    require_vcan()
    c = with_overrides(
        cfg,
        can={
            "interface": "socketcan",
            "channel": "vcan0",
            "heartbeat_timeout_ms": 2000.0,
            "bring_up_timeout_s": 20.0,
        },
    )
    rig = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "hw_bridge",
            "sim",
            "--interface",
            "socketcan",
            "--channel",
            "vcan0",
            "--duration",
            "120",
            "--initial",
            "3.0",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert rig.stdout is not None
        banner = rig.stdout.readline()
        assert "six drives" in banner, banner
        bus = open_bus(c.can)
        link = CanLink(bus, c.can, c.loop.dt)
        r = link.bring_up()
        assert r.all_enabled and np.allclose(r.lengths, 3.0, atol=1e-6)
        target = np.full(6, 3.05)
        for _ in range(60):
            link.send(target)
            time.sleep(c.loop.dt)
            r = link.collect()
        assert np.allclose(r.lengths, 3.05, atol=1e-4), r.lengths
        assert all(s == DriveState.OPERATION_ENABLED for s in r.states)
        link.disable()
        bus.shutdown()
    finally:
        rig.terminate()
        out, _ = rig.communicate(timeout=30)
    assert rig.returncode == 0
    assert "stopped after" in out
