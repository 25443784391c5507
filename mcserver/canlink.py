"""The server's side of the CAN bus to the six leg drives (frames: :mod:`hw_bridge.codec`).

One small interface, python-can bus chosen by name from config (``socketcan`` in production,
``virtual`` for the in-process rig):

* :meth:`CanLink.bring_up` — NMT start, then the CiA 402 controlword sequence (shutdown →
  switch on → enable operation) until all six drives report *operation enabled*;
* per tick: :meth:`CanLink.collect` (never blocks: what arrived since the last SYNC — the
  TPDOs answering it, EMCYs, heartbeats) then :meth:`CanLink.send` (six RPDOs, then SYNC);
* :meth:`CanLink.quick_stop` and :meth:`CanLink.disable` to stop.

``collect`` names every problem it sees, so the server can fault with a reason: a missing or
late TPDO, a counter mismatch, drive fault or following-error bits, an EMCY, a lost heartbeat, a
malformed frame, a flood; ``send`` reports failed sends. Nothing here raises on the hot path.
"""

from __future__ import annotations

import errno
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import can
import numpy as np
from numpy.typing import NDArray

from hw_bridge.codec import (
    CW_DISABLE_VOLTAGE,
    CW_ENABLE_OPERATION,
    CW_FAULT_RESET,
    CW_QUICK_STOP,
    CW_SHUTDOWN,
    CW_SWITCH_ON,
    EMCY_BASE,
    HEARTBEAT_BASE,
    SYNC_ID,
    TPDO_BASE,
    CodecError,
    DriveState,
    Emcy,
    ErrorFlags,
    Heartbeat,
    Nmt,
    NmtCommand,
    NmtState,
    Rpdo,
    Statusword,
    Sync,
    Tpdo,
    drive_state,
    metres_to_um,
    um_to_metres,
)

from .config import CanConfig
from .errors import McServerError

Arr = NDArray[np.float64]


# The bits the per-tick collect tests, as plain ints: an IntFlag ``&`` costs microseconds.
_SW_FOLLOWING_ERROR = int(Statusword.FOLLOWING_ERROR)
_EF_FOLLOWING_ERROR = int(ErrorFlags.FOLLOWING_ERROR)
_EF_STROKE_LIMIT = int(ErrorFlags.STROKE_LIMIT)


class LinkError(McServerError):
    """The CAN link cannot be opened or brought up."""


def open_bus(cfg: CanConfig, channel: str | None = None, interface: str | None = None) -> can.BusABC:
    """Open the python-can bus the config names; a one-line :class:`LinkError` if it cannot."""
    iface = interface or cfg.interface
    chan = channel or cfg.channel
    try:
        if iface == "virtual":
            return can.Bus(interface="virtual", channel=chan, receive_own_messages=False)
        return can.Bus(interface=iface, channel=chan)
    except OSError as e:
        if e.errno == errno.EAFNOSUPPORT:
            raise LinkError(
                f"SocketCAN is not available on this host (AF_CAN missing, errno 97) for "
                f"{iface}:{chan}; load it with 'modprobe can-raw' on a Linux with CAN, or use "
                "--sim-rig (in-process virtual bus) or tools/uml_vcan.py"
            ) from e
        if e.errno == errno.ENODEV:
            raise LinkError(
                f"no CAN interface {chan!r}: bring it up first (ip link set {chan} up type can "
                f"bitrate {cfg.bitrate}, or for a test bus: ip link add dev {chan} type vcan)"
            ) from e
        raise LinkError(f"cannot open CAN {iface}:{chan}: {e.strerror or e}") from e
    except (can.CanError, ValueError) as e:
        raise LinkError(f"cannot open CAN {iface}:{chan}: {e}") from e


@dataclass
class LinkReading:
    """What the drives reported for the last SYNC."""

    lengths: Arr  # measured leg lengths, m (NaN for a drive that did not answer)
    states: list[DriveState]
    statuswords: list[int]
    faults: list[str] = field(default_factory=list)  # named problems, empty when healthy
    frames: int = 0

    @property
    def ok(self) -> bool:
        """No problem seen and every drive answered."""
        return not self.faults and bool(np.all(np.isfinite(self.lengths)))

    @property
    def all_enabled(self) -> bool:
        """Every drive is in *operation enabled*."""
        return all(s == DriveState.OPERATION_ENABLED for s in self.states)


class CanLink:
    """The six drives as the server sees them."""

    def __init__(self, bus: can.BusABC, cfg: CanConfig, dt: float):
        self.bus = bus
        self.cfg = cfg
        self.dt = dt
        self.nodes = [int(n) for n in cfg.node_ids]
        self.leg_of = {n: i for i, n in enumerate(self.nodes)}
        self.retracted = np.array(cfg.retracted_length)
        self.counter = 0  # counter of the last RPDOs sent
        self.sent_sync = False
        self.lengths = np.full(6, math.nan)
        self.states = [DriveState.NOT_READY_TO_SWITCH_ON] * 6
        self.statuswords = [0] * 6
        now = time.monotonic()
        self.last_heartbeat = dict.fromkeys(self.nodes, now)
        self.nmt_state: dict[int, int] = dict.fromkeys(self.nodes, -1)
        self.send_failures = 0
        self._heartbeat_lost: set[int] = set()

    # --- per tick ------------------------------------------------------------------------------
    def send(self, lengths: Arr, controlword: int | Sequence[int] = CW_ENABLE_OPERATION) -> list[str]:
        """Six RPDOs (legs 1..6) and SYNC; ``controlword`` for all or per leg. Returns the send
        failures (empty when all went)."""
        self.counter = (self.counter + 1) & 0xFF
        problems: list[str] = []
        words = [controlword] * 6 if isinstance(controlword, int) else list(controlword)
        for i, node in enumerate(self.nodes):
            stroke = float(lengths[i]) - float(self.retracted[i])
            um = metres_to_um(stroke) if math.isfinite(stroke) else 0
            problems += self._send(*Rpdo(node, words[i], um, self.counter).encode())
        problems += self._send(*Sync().encode())
        self.sent_sync = True
        return problems

    def _send(self, can_id: int, data: bytes) -> list[str]:
        try:
            self.bus.send(can.Message(arbitration_id=can_id, data=data, is_extended_id=False), timeout=0.0)
        except can.CanOperationError as e:
            self.send_failures += 1
            return [f"CAN send of 0x{can_id:03X} failed: {e}"]
        except OSError as e:  # e.g. ENOBUFS on a full queue
            self.send_failures += 1
            return [f"CAN send of 0x{can_id:03X} failed: {e.strerror or e}"]
        return []

    def collect(self, now: float | None = None) -> LinkReading:
        """Everything that arrived since the last call; never blocks."""
        now = time.monotonic() if now is None else now
        faults: list[str] = []
        answered: dict[int, Tpdo] = {}
        frames = 0
        limit = self.cfg.max_frames_per_tick
        junk = 0
        while frames < limit:
            msg = self.bus.recv(0.0)
            if msg is None:
                break
            frames += 1
            if msg.is_error_frame:
                faults.append("CAN error frame on the bus")
                continue
            can_id, data = msg.arbitration_id, bytes(msg.data)
            try:
                if TPDO_BASE < can_id <= TPDO_BASE + 127:
                    t = Tpdo.decode(can_id, data)
                    if t.node in self.leg_of:
                        answered[t.node] = t  # the newest wins
                elif EMCY_BASE < can_id <= EMCY_BASE + 127:
                    e = Emcy.decode(can_id, data)
                    if e.error_code != 0:
                        faults.append(
                            self._name(e.node) + f": EMCY 0x{e.error_code:04X} (register 0x{e.error_register:02X})"
                        )
                elif HEARTBEAT_BASE < can_id <= HEARTBEAT_BASE + 127:
                    h = Heartbeat.decode(can_id, data)
                    if h.node in self.leg_of:
                        self.last_heartbeat[h.node] = now
                        self.nmt_state[h.node] = h.state
                        if h.state == NmtState.BOOT_UP and self.sent_sync:
                            faults.append(self._name(h.node) + ": rebooted (boot-up heartbeat)")
                elif can_id == SYNC_ID:
                    pass
                else:
                    junk += 1
            except CodecError as e:
                faults.append(f"malformed frame: {e}")
        if frames >= limit:
            faults.append(f"bus flood: more than {limit} frames in one tick")
        elif junk > limit // 2:
            faults.append(f"bus flood: {junk} foreign frames in one tick")
        lengths = np.full(6, math.nan)
        for node in self.nodes:
            i = self.leg_of[node]
            if node not in answered:
                if self.sent_sync:
                    faults.append(self._name(node) + f": no TPDO for SYNC (counter {self.counter})")
                continue
            t = answered[node]
            if self.sent_sync and t.counter == (self.counter - 1) & 0xFF:
                # The answer to the previous SYNC, arriving late: this SYNC's is missing (the
                # server bridges and counts that like any missing TPDO).
                faults.append(
                    self._name(node) + f": no TPDO for SYNC (counter {self.counter}; a late one echoed {t.counter})"
                )
                continue
            if self.sent_sync and t.counter != self.counter:
                faults.append(self._name(node) + f": counter {t.counter} does not echo {self.counter}")
            self.statuswords[i] = t.statusword
            self.states[i] = drive_state(t.statusword)
            lengths[i] = float(self.retracted[i]) + um_to_metres(t.actual_um)
            if self.states[i] == DriveState.FAULT:
                faults.append(self._name(node) + ": drive in FAULT")
            if t.statusword & _SW_FOLLOWING_ERROR or t.error_flags & _EF_FOLLOWING_ERROR:
                faults.append(self._name(node) + ": following error")
            if t.error_flags & _EF_STROKE_LIMIT:
                faults.append(self._name(node) + ": target outside the stroke")
        timeout = self.cfg.heartbeat_timeout_ms / 1000.0
        for node in self.nodes:
            silent_ms = 1000.0 * (now - self.last_heartbeat[node])
            if silent_ms > 1000.0 * timeout:
                faults.append(self._name(node) + f": heartbeat lost (none for {silent_ms:.0f} ms)")
        self.lengths = np.where(np.isfinite(lengths), lengths, self.lengths)
        return LinkReading(lengths, list(self.states), list(self.statuswords), faults, frames)

    def _name(self, node: int) -> str:
        return f"drive {node} (leg {self.leg_of[node] + 1})"

    # --- bring-up and stop ---------------------------------------------------------------------
    def start_nodes(self) -> list[str]:
        """NMT: reset communication, then start, every node."""
        out = self._send(*Nmt(NmtCommand.RESET_COMMUNICATION).encode())
        return out + self._send(*Nmt(NmtCommand.START).encode())

    def bring_up_controlwords(self) -> list[int]:
        """The next CiA 402 controlword for each drive on its way to *operation enabled*, from
        the state it last reported: fault → fault reset; switch on disabled → shutdown; ready
        → switch on; switched on → enable operation."""
        words = []
        for s in self.states:
            if s == DriveState.FAULT:
                words.append(CW_FAULT_RESET)
            elif s in (DriveState.SWITCH_ON_DISABLED, DriveState.NOT_READY_TO_SWITCH_ON):
                words.append(CW_SHUTDOWN)
            elif s == DriveState.READY_TO_SWITCH_ON:
                words.append(CW_SWITCH_ON)
            else:
                words.append(CW_ENABLE_OPERATION)
        return words

    def hold_lengths(self) -> Arr:
        """Where to hold the legs while they are not being moved: as measured."""
        return np.where(np.isfinite(self.lengths), self.lengths, self.retracted)

    def bring_up(self, step: Callable[[], object] | None = None) -> LinkReading:
        """NMT start every node, then walk each drive through the CiA 402 sequence to
        *operation enabled*, holding each leg at its measured length. Raises
        :class:`LinkError` (naming the drives that did not make it) after
        ``bring_up_timeout_s``. ``step`` is called after each SYNC (an in-process lockstep
        rig's poll); without it, one tick of wall time passes."""
        self.start_nodes()
        self._settle(step)
        self.sent_sync = False
        deadline = time.monotonic() + self.cfg.bring_up_timeout_s
        reading = self.collect()
        while time.monotonic() < deadline:
            self.send(self.hold_lengths(), self.bring_up_controlwords())
            self._settle(step)
            reading = self.collect()
            if reading.all_enabled and np.all(np.isfinite(reading.lengths)):
                return reading
        missing = [self._name(n) for i, n in enumerate(self.nodes) if self.states[i] != DriveState.OPERATION_ENABLED]
        why = f" ({'; '.join(reading.faults[:3])})" if reading.faults else ""
        raise LinkError(
            f"bring-up: {', '.join(missing)} not in operation enabled after {self.cfg.bring_up_timeout_s:g} s{why}"
        )

    def _settle(self, step: Callable[[], object] | None) -> None:
        if step is not None:
            step()
        else:
            time.sleep(min(self.dt, 0.02))

    def quick_stop(self) -> list[str]:
        """CiA 402 quick stop on every drive (they decelerate and disable)."""
        return self.send(self.hold_lengths(), CW_QUICK_STOP)

    def disable(self) -> list[str]:
        """Disable voltage on every drive and stop NMT."""
        out = self.send(self.hold_lengths(), CW_DISABLE_VOLTAGE)
        return out + self._send(*Nmt(NmtCommand.STOP).encode())
