"""Run `mcserver run` as a process and talk to it over Zenoh, as a facility would."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import zenoh

from mcserver.demo import free_port
from mcserver.zenoh_io import open_session


@dataclass
class ServerProcess:
    """A running server, its Zenoh endpoint and a client session connected to it."""

    proc: subprocess.Popen[str]
    endpoint: str
    log_dir: Path
    platform: str
    session: zenoh.Session
    status_sub: Any = None
    lines: list[str] = field(default_factory=list)

    def command(self, cmd: str, timeout: float = 5.0) -> dict[str, Any]:
        """Send a facility command; the reply as a dict."""
        replies = self.session.get(f"motion/{self.platform}/command", payload=json.dumps({"cmd": cmd}), timeout=timeout)
        for r in replies:
            if r.ok is not None:
                return dict(json.loads(r.ok.payload.to_bytes()))
        raise AssertionError(f"no reply to {cmd!r}")

    def raw_command(self, payload: bytes, timeout: float = 5.0) -> dict[str, Any]:
        for r in self.session.get(f"motion/{self.platform}/command", payload=payload, timeout=timeout):
            if r.ok is not None:
                return dict(json.loads(r.ok.payload.to_bytes()))
        raise AssertionError("no reply")

    def status(self) -> dict[str, Any] | None:
        """The newest status message, if one arrived."""
        s = self.status_sub.try_recv()
        return None if s is None else dict(json.loads(s.payload.to_bytes()))

    def wait_state(self, state: str, timeout: float = 20.0) -> dict[str, Any]:
        """Wait until the status says ``state``."""
        end = time.monotonic() + timeout
        last = None
        while time.monotonic() < end:
            st = self.status()
            if st is not None:
                last = st
                if st["state"] == state:
                    return st
            if self.proc.poll() is not None:
                raise AssertionError(f"server exited ({self.proc.returncode}) waiting for {state}")
            time.sleep(0.02)
        raise AssertionError(f"no {state} within {timeout} s; last status {last}")

    def publisher(self, *args: str) -> subprocess.Popen[bytes]:
        """A profile publisher in its own process."""
        return subprocess.Popen(
            [
                sys.executable,
                "-m",
                "mcserver.publisher",
                "--connect",
                self.endpoint,
                "--platform",
                self.platform,
                *args,
            ],
            stdout=subprocess.DEVNULL,
        )

    def put(self, payload: bytes) -> None:
        """Publish one raw input payload from the test's own session."""
        self.session.put(f"motion/{self.platform}/aircraft", payload)

    def wait_exit(self, timeout: float = 90.0) -> str:
        """Wait for the server to end on its own (``--duration``); assert it exited 0."""
        out, _ = self.proc.communicate(timeout=timeout)
        self.lines += out.splitlines()
        assert self.proc.returncode == 0, out
        return out

    def stop(self, sig: int = signal.SIGTERM, timeout: float = 60.0) -> int:
        """Signal the server and wait for it; returns its exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(sig)
        try:
            out, _ = self.proc.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        self.lines += out.splitlines()
        return int(self.proc.returncode)

    def log_path(self) -> Path:
        logs = sorted(self.log_dir.glob("*.mcap"))
        assert len(logs) == 1, logs
        return logs[0]

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
            self.proc.communicate()
        self.session.close()


def start_server(
    log_dir: Path, *extra: str, platform: str = "t", env: dict[str, str] | None = None, client_config: str = ""
) -> ServerProcess:
    """`mcserver run --sim-rig` on a free loopback port, with a client session (its Zenoh
    config file, for credentials, in ``client_config``)."""
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    cmd = [
        sys.executable, "-m", "mcserver", "run", "--sim-rig", "--zenoh-listen", endpoint,
        "--platform", platform, "--log-dir", str(log_dir), *extra,
    ]  # fmt: skip
    proc = subprocess.Popen(
        cmd,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=dict(os.environ, **(env or {})),
    )
    time.sleep(0.3)
    try:
        session = open_session("", endpoint, client_config)
    except BaseException:
        proc.kill()  # never leave a server behind a test that could not reach it
        proc.wait()
        raise
    sp = ServerProcess(proc, endpoint, log_dir, platform, session)
    sp.status_sub = session.declare_subscriber(f"motion/{platform}/status", zenoh.handlers.RingChannel(1))
    return sp


def sample(seq: int, accel: list[float], alpha: list[float] | None = None, t: float | None = None) -> bytes:
    """An input-contract payload."""
    return json.dumps(
        {
            "seq": seq,
            "t": seq / 100 if t is None else t,
            "accel": accel,
            "alpha": alpha or [0.0, 0.0, 0.0],
        }
    ).encode()
