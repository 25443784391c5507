"""The 60 Hz server: Zenoh in, the tick step, CAN out and back, MCAP log, facility control.

Each tick, against an absolute deadline (``next += period``; never a burst of catch-up ticks):

    read the newest input sample (non-blocking) → read the drives' TPDOs (non-blocking)
    → FK and the step → the state's leg commands → six RPDOs + SYNC
    → hand the log record to the writer thread → status (every few ticks) → watchdog

Nothing in the loop blocks: Zenoh input is a RingChannel(1) ``try_recv``, the writer and the
status publisher have bounded queues that drop and count when full, and commands from the
queryable are answered at the next tick.
"""

from __future__ import annotations

import contextlib
import ctypes
import gc
import json
import math
import os
import queue
import signal
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from types import FrameType
from typing import Any

import numpy as np
from numpy.typing import NDArray

from . import __version__
from .canlink import CanLink, LinkReading, open_bus
from .config import Config, SmootherConfig, to_toml
from .errors import McServerError
from .guard import AircraftSample, parse_sample
from .logwriter import LogWriter
from .messages import AircraftInput, Message, PlatformCommand, ServerState, ServerTiming
from .sdnotify import Notifier
from .smoother import LegSmoother
from .states import State, check_command
from .step import MotionCore, TickRecord
from .zenoh_io import Command, ZenohIO, open_session

Arr = NDArray[np.float64]


#: Samples in a row, counting up after a silence, that make a restarted publisher a new stream.
NEW_STREAM_SAMPLES = 3


@dataclass(frozen=True)
class RunOptions:
    """Command-line choices of ``mcserver run``."""

    sim_rig: bool = False
    engage: bool = False
    duration: float | None = None
    log_dir: Path | None = None
    quiet: bool = False
    sim_faults: tuple[str, ...] = ()  # hw_bridge fault specs for the in-process rig


def smoothstep(x: float) -> float:
    """0 → 1 with zero slope at both ends."""
    x = min(1.0, max(0.0, x))
    return x * x * (3.0 - 2.0 * x)


def park_lengths(core: MotionCore) -> Arr:
    """Leg lengths of the park pose: straight down (heave), legs ``park_clearance`` above the
    shortest command."""
    cfg = core.cfg
    want = cfg.platform.command_min + cfg.platform.leg_knee + cfg.server.park_clearance
    lo, hi = 0.0, 2.0  # z down, m
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        pose = np.array([0.0, 0.0, mid, 0.0, 0.0, 0.0])
        if float(np.min(core.kinematics.inverse(pose))) > want:
            lo = mid
        else:
            hi = mid
    return core.kinematics.inverse(np.array([0.0, 0.0, lo, 0.0, 0.0, 0.0]))


def realtime_setup(cfg: Config, helpers: list[threading.Thread] | None = None) -> list[str]:
    """Best-effort SCHED_FIFO, CPU affinity and mlockall; returns what was (not) done.

    The helper threads (log writer, status, console, in-process rig) get SCHED_FIFO one
    priority below the loop: a helper preempted by an ordinary process while it holds the GIL
    would otherwise hold up the loop behind it (priority inversion through the GIL)."""
    out = []
    s = cfg.server
    if s.realtime_priority > 1:
        done = 0
        for th in helpers or []:
            if th.native_id is None:
                continue
            try:
                os.sched_setscheduler(th.native_id, os.SCHED_FIFO, os.sched_param(s.realtime_priority - 1))
                done += 1
            except OSError:
                pass
        out.append(f"{done} helper threads at SCHED_FIFO priority {s.realtime_priority - 1}")
    if s.cpu >= 0:
        try:
            os.sched_setaffinity(0, {s.cpu})
            out.append(f"pinned to CPU {s.cpu}")
        except OSError as e:
            out.append(f"CPU affinity refused ({e.strerror})")
    if s.realtime_priority > 0:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(s.realtime_priority))
            out.append(f"SCHED_FIFO priority {s.realtime_priority}")
        except OSError as e:
            out.append(f"SCHED_FIFO refused ({e.strerror}; needs CAP_SYS_NICE)")
    if s.lock_memory:
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.mlockall(3) == 0:  # MCL_CURRENT | MCL_FUTURE
            out.append("memory locked")
        else:
            out.append(f"mlockall refused ({os.strerror(ctypes.get_errno())})")
    return out or ["no real-time settings requested"]


class Server:
    """One run of the server."""

    def __init__(self, cfg: Config, opts: RunOptions):
        self.cfg = cfg
        self.opts = opts
        self.dt = cfg.loop.dt
        #: The time the tick logic reads (s): the loop's monotonic clock; a test may step it.
        self.clock: Callable[[], float] = time.monotonic
        self.core = MotionCore(cfg)
        self.neutral = self.core.neutral_lengths
        self.park = park_lengths(self.core)
        s = cfg.server
        gentle = SmootherConfig(s.engage_velocity, s.engage_acceleration, s.engage_jerk)
        lo, hi = cfg.platform.command_min, cfg.platform.command_max
        self.mover = LegSmoother(gentle, self.dt, lo, hi)  # engage and park moves
        self.descent = LegSmoother(cfg.smoother, self.dt, lo, hi)  # fault descent
        self.state = State.STARTING
        self.reason = "bring-up"
        self.bringup_t0 = self.clock()
        self.quick_stopping = False
        self.gain = 0.0
        self._gain_lin = 0.0  # the fade before its smoothstep, 0..1
        self.missing_count = np.zeros(6, dtype=int)  # ticks in a row without each drive's TPDO
        self.last_send_t = self.clock()
        self.parking_phase = 0
        self.exit_requested = ""
        self.engage_on_park = opts.engage
        self.tick_no = 0
        self.overruns = 0
        self.last_overrun_report = 0.0
        self.last_valid_t = -math.inf
        self.sample_seen_t = 0.0
        self.sample_seq: int | None = None
        self._new_stream: tuple[int, int] | None = None  # (last seq, count) of a restarted stream
        self.rejected = 0
        self.reading: LinkReading | None = None
        self.command_lengths = np.full(6, math.nan)
        #: Velocity and acceleration (m/s, m/s²) of the command last sent, beside its lengths.
        self.command_rates: tuple[Arr, Arr] = (np.zeros(6), np.zeros(6))
        self.started = time.monotonic()
        self.notifier = Notifier()
        self._console: queue.Queue[tuple[str, bool] | None] = queue.Queue(maxsize=256)
        self._console_thread = threading.Thread(target=self._console_writer, name="console", daemon=True)
        self._console_thread.start()
        # I/O: Zenoh, CAN (and the in-process rig), the log.
        try:
            self._open_io()
        except (McServerError, ValueError):  # ValueError: a bad --sim-fault spec
            self._abandon()
            raise

    def _open_io(self) -> None:
        """Zenoh, CAN (and the in-process rig), the log; McServerError with one line on failure."""
        cfg, opts, s = self.cfg, self.opts, self.cfg.server
        self.session = open_session(s.zenoh_listen, s.zenoh_connect, s.zenoh_config)
        self.zio = ZenohIO(self.session, s.platform)
        self.rig = None
        if opts.sim_rig:
            from hw_bridge.faults import parse_fault
            from hw_bridge.rig import SimRig

            channel = f"sim-rig-{os.getpid()}"
            can_cfg = replace(cfg.can, interface="virtual", channel=channel)
            self.bus = open_bus(can_cfg)
            faults = [parse_fault(f) for f in opts.sim_faults]
            # The simulated drives are stepped by the loop itself, right after each SYNC (mock
            # hardware in the loop, as ros2_control does): no thread to starve or to share the
            # GIL with, and their answers are on the bus for the next tick's collect.
            self.rig = SimRig(open_bus(can_cfg), cfg, faults, initial_lengths=list(self.park))
        else:
            self.bus = open_bus(cfg.can)
        self.link = CanLink(self.bus, cfg.can, self.dt)
        log_dir = opts.log_dir if opts.log_dir is not None else Path(s.log_dir)
        stamp = time.strftime("%Y%m%d-%H%M%S")
        self.log_path = log_dir / f"run-{stamp}-{s.platform}.mcap"
        meta = {
            "command": "run",
            "platform": s.platform,
            "rate_hz": repr(cfg.loop.rate_hz),
            "config_source": cfg.source,
            "can": "sim-rig (virtual)" if opts.sim_rig else f"{cfg.can.interface}:{cfg.can.channel}",
            "mcserver_version": __version__,
        }
        self.writer = LogWriter(self.log_path, config_text=to_toml(cfg), metadata=meta, queue_size=s.log_queue)
        self.link.start_nodes()
        self._transition(State.STARTING, "bring-up: NMT start, CiA 402 enable sequence")

    def _abandon(self) -> None:
        """Undo a start that failed half-way: what was opened is closed and the console thread
        (which holds this object) ends, so nothing outlives the error."""
        rig = getattr(self, "rig", None)
        if rig is not None:
            rig.stop()
            rig.bus.shutdown()
        bus = getattr(self, "bus", None)
        if bus is not None:
            with contextlib.suppress(Exception):
                bus.shutdown()
        session = getattr(self, "session", None)
        if session is not None:
            with contextlib.suppress(Exception):
                session.close()
        self._console.put(None)
        self._console_thread.join(timeout=2.0)

    # --- helpers ---------------------------------------------------------------------------
    def say(self, text: str, err: bool = False) -> None:
        """One line for the operator, printed by the console thread: a stdout or stderr that
        blocks (a full pipe, a slow journal) never holds up the loop; a full queue drops."""
        if not self.opts.quiet or err:
            with contextlib.suppress(queue.Full):
                self._console.put_nowait((f"mcserver: {text}", err))

    def _console_writer(self) -> None:
        while True:
            item = self._console.get()
            if item is None:
                return
            line, err = item
            print(line, file=sys.stderr if err else sys.stdout, flush=True)

    def _transition(self, state: State, reason: str) -> None:
        if state != self.state:
            self.say(f"{self.state.value} -> {state.value}: {reason}")
        else:
            self.say(f"{state.value}: {reason}")
        if state == State.STARTING:
            self.bringup_t0 = self.clock()
        self.state = state
        self.reason = reason
        self.writer.put([ServerState(state.value, reason)], time.time_ns())

    def _drives_healthy(self) -> tuple[bool, str]:
        r = self.reading
        if r is None:
            return False, "no reading from the drives yet"
        silent = [f for f in r.faults if "no TPDO" in f or "heartbeat lost" in f or "flood" in f]
        if silent or not np.all(np.isfinite(r.lengths)):
            return False, "; ".join(silent[:2]) or "a drive does not answer"
        return True, ""

    def _trustworthy(self, r: LinkReading, record: TickRecord) -> bool:
        from hw_bridge.codec import DriveState

        fb = record.feedback
        return (
            bool(np.all(np.isfinite(r.lengths)))
            and all(st != DriveState.FAULT for st in r.states)
            and fb is not None
            and fb.fk_ok
        )

    def _fault(self, reason: str, r: LinkReading, record: TickRecord) -> None:
        if self.state in (State.FAULT, State.ESTOP):
            return
        if self._trustworthy(r, record) and self.state != State.STARTING:
            # Start from the state last sent: the cueing smoother may already have advanced a
            # tick further in this one, and its newer velocity with the older position is a
            # jerk the limits do not allow (found by the fault campaign).
            if np.all(np.isfinite(self.command_lengths)):
                self.descent.reset_state(self.command_lengths, *self.command_rates)
            else:
                self.descent.reset_state(r.lengths, np.zeros(6), np.zeros(6))
            self.quick_stopping = False
            self._transition(State.FAULT, f"{reason}; controlled descent to park")
        else:
            self.quick_stopping = True
            self._transition(State.FAULT, f"{reason}; quick stop (feedback not trustworthy)")

    def request_exit(self, why: str) -> None:
        """Park (if moving) and exit: SIGTERM, SIGINT, --duration."""
        if not self.exit_requested:
            self.exit_requested = why
            self.say(f"exit requested ({why})")
            if self.state in (State.ENGAGING, State.ENGAGED):
                self._begin_parking(why)

    def _begin_parking(self, why: str) -> None:
        self.parking_phase = 0 if self.state == State.ENGAGED else 1
        if self.parking_phase == 1:
            self.mover.reset_state(self.mover.position, self.mover.velocity, self.mover.acceleration)
        self._transition(State.PARKING, why)

    # --- commands --------------------------------------------------------------------------
    def _handle(self, c: Command) -> None:
        healthy, why = self._drives_healthy()
        ok, reason = check_command(c.cmd, self.state, healthy, why)
        if ok and not reason.startswith("already"):
            if c.cmd == "estop":
                self.quick_stopping = True
                self._transition(State.ESTOP, "estop command: quick stop")
            elif c.cmd == "engage":
                self.mover.reset_state(self.mover.position, self.mover.velocity, self.mover.acceleration)
                self._transition(State.ENGAGING, "engage command: moving to neutral")
            elif c.cmd == "park":
                self._begin_parking("park command")
            elif c.cmd == "reset":
                self.quick_stopping = False
                self._transition(State.STARTING, "reset command: re-enabling the drives")
        c.reply = {"ok": ok, "state": self.state.value, "reason": reason}
        c.done.set()

    # --- input -----------------------------------------------------------------------------
    def _input(self, now: float) -> tuple[AircraftSample | None, str]:
        payload = self.zio.newest_sample()
        if payload is None:
            return None, ""
        if len(payload) > self.cfg.server.max_payload_bytes:
            return (
                None,
                f"payload of {len(payload)} bytes exceeds {self.cfg.server.max_payload_bytes}",
            )
        try:
            obj = json.loads(payload)
        except (ValueError, UnicodeDecodeError) as e:
            return None, f"not JSON: {str(e)[:80]}"
        parsed = parse_sample(obj)
        if isinstance(parsed, str):
            return None, parsed
        self.sample_seen_t = now
        return parsed, ""

    def _tolerate_late(self, r: LinkReading) -> LinkReading:
        """A TPDO that misses one tick (a late answer) is bridged with the drive's last
        measurement; ``can.missing_tpdo_ticks`` misses in a row are a fault."""
        missing = ~np.isfinite(r.lengths)
        # The drives answer within the tick after SYNC; when this loop itself came back late
        # and collects sooner than half a period after its last SYNC, a missing answer is not
        # the drive's fault and is not counted (it is still bridged with the last value).
        window = self.clock() - self.last_send_t
        counted = missing if window >= 0.5 * self.dt else np.zeros(6, dtype=bool)
        self.missing_count = np.where(missing, self.missing_count + counted, 0)
        if not missing.any() or np.any(self.missing_count >= self.cfg.can.missing_tpdo_ticks):
            return r
        if not np.all(np.isfinite(self.link.lengths)):
            return r
        late = {f"leg {i + 1})" for i in np.flatnonzero(missing)}
        faults = [f for f in r.faults if not ("no TPDO" in f and any(x in f for x in late))]
        return LinkReading(self.link.lengths.copy(), r.states, r.statuswords, faults, r.frames)

    def _maybe_new_stream(self, seq: int) -> None:
        """A publisher that restarted counts from 1 again. After a silence (input stale),
        ``NEW_STREAM_SAMPLES`` samples in a row counting up from below the last good ``seq`` are
        a new stream and are taken; a lone old or repeated sample never is."""
        last = self.core.last_seq
        if last is None or seq > last:
            self._new_stream = None
            return
        run = self._new_stream
        self._new_stream = (seq, run[1] + 1) if run is not None and seq > run[0] else (seq, 1)
        if self._new_stream[1] >= NEW_STREAM_SAMPLES:
            self.say(f"input: a new stream (seq {seq} after {last} and a silence)")
            self.core.last_seq = None
            self._new_stream = None

    def _update_gain(self, now: float, target: float) -> float:
        step = self.dt / self.cfg.server.fade_s
        lin = self._gain_lin
        lin = min(target, lin + step) if lin < target else max(target, lin - step)
        self._gain_lin = lin
        self.gain = smoothstep(lin)
        return self.gain

    # --- the tick --------------------------------------------------------------------------
    def tick(self, now: float) -> list[Message]:
        """One tick; returns the messages to log."""
        for c in self.zio.pending_commands():
            self._handle(c)
        sample, parse_reason = self._input(now)
        r = self._tolerate_late(self.link.collect(now))
        self.reading = r
        measured = r.lengths if np.all(np.isfinite(r.lengths)) else None
        stale = (now - self.last_valid_t) * 1000.0 > self.cfg.server.stale_after_ms
        if sample is not None and stale:
            self._maybe_new_stream(sample.seq)
        cueing = self.state == State.ENGAGED or (self.state == State.PARKING and self.parking_phase == 0)
        want = 1.0 if (self.state == State.ENGAGED and not stale) else 0.0
        gain = self._update_gain(now, want) if cueing else 0.0
        age_ms = (now - self.sample_seen_t) * 1000.0
        record = self.core.step(sample, measured, age_ms=age_ms, gain=gain)
        if record.aircraft.valid and sample is not None:
            self.last_valid_t = now
        if parse_reason:
            self.rejected += 1
            record.aircraft = AircraftInput(
                -1, math.nan, [math.nan] * 3, [math.nan] * 3, [math.nan] * 3, [math.nan] * 3,
                0.0, False, parse_reason, True, False, False,
            )  # fmt: skip
        elif sample is not None and not record.aircraft.valid:
            self.rejected += 1
        lengths, word, status = self._commands(r, record)
        problems = self.link.send(lengths, word)
        self.last_send_t = self.clock()
        if self.rig is not None:
            self.rig.poll(0.0)  # the in-process drives answer this SYNC
        if problems and self.state not in (State.FAULT, State.ESTOP, State.STARTING):
            self._fault(problems[0], r, record)
        self.command_lengths = np.asarray(lengths, dtype=float)
        msgs = record.messages()
        if not cueing:  # the command is the mover's (or a hold), not the step's
            msgs[3] = self._mover_command(lengths, status)
        sent = msgs[3]
        if isinstance(sent, PlatformCommand):
            self.command_rates = (np.asarray(sent.velocity, dtype=float), np.asarray(sent.acceleration, dtype=float))
        if sample is None and not parse_reason:
            msgs = msgs[1:]  # log /aircraft/input only when a sample arrived
        return msgs

    def _commands(self, r: LinkReading, record: TickRecord) -> tuple[Arr, Any, str]:
        from hw_bridge.codec import CW_ENABLE_OPERATION, CW_QUICK_STOP

        st = self.state
        if st == State.STARTING:
            if r.all_enabled and r.ok:
                self.mover.reset(r.lengths)
                self._transition(State.PARKED, "drives in operation enabled; holding")
                self.notifier.ready(f"PARKED, platform {self.cfg.server.platform}")
                return self.mover.position, CW_ENABLE_OPERATION, "parked"
            elif self.clock() - self.bringup_t0 > self.cfg.can.bring_up_timeout_s:
                missing = "; ".join(r.faults[:2]) or "drives not in operation enabled"
                self.quick_stopping = True
                self._transition(State.FAULT, f"bring-up timed out: {missing}")
                return self.link.hold_lengths(), CW_QUICK_STOP, "bring-up failed"
            else:
                return self.link.hold_lengths(), self.link.bring_up_controlwords(), "bring-up"
        if st in (State.FAULT, State.ESTOP) and self.quick_stopping:
            return self.link.hold_lengths(), CW_QUICK_STOP, "quick stop"
        if not r.ok and st not in (State.FAULT, State.ESTOP):
            self._fault(r.faults[0] if r.faults else "drive feedback missing", r, record)
            return self._commands(r, record)
        if st == State.PARKED:
            if self.engage_on_park and not self.exit_requested:
                self.engage_on_park = False
                self._transition(State.ENGAGING, "--engage: moving to neutral")
                return self._commands(r, record)
            if self.exit_requested:
                return self.mover.position, CW_ENABLE_OPERATION, "parked"
            return self.mover.update(self.mover.position).position, CW_ENABLE_OPERATION, "parked"
        if st == State.ENGAGING:
            out = self.mover.update(self.neutral)
            if np.max(np.abs(out.position - self.neutral)) < 1e-5 and np.max(np.abs(out.velocity)) < 1e-4:
                self.core.reset(self.neutral)
                self._gain_lin = 0.0
                self._transition(State.ENGAGED, "at neutral: cueing (fading in)")
            return out.position, CW_ENABLE_OPERATION, "engage move"
        if st == State.ENGAGED:
            cmd = record.command
            if not cmd.ok:
                self._fault(f"step: {cmd.status}", r, record)
                return self._commands(r, record)
            if record.feedback is not None and not record.feedback.fk_ok:
                self._fault(f"FK: {record.feedback.fk_reason}", r, record)
                return self._commands(r, record)
            return np.asarray(cmd.lengths), CW_ENABLE_OPERATION, "cueing"
        if st == State.PARKING:
            if self.parking_phase == 0:
                cmd = record.command
                sm = self.core.smoother
                if self._gain_lin <= 0.0 and np.max(np.abs(sm.velocity)) < 1e-3:
                    self.parking_phase = 1
                    self.mover.reset_state(sm.position, sm.velocity, sm.acceleration)
                else:
                    return np.asarray(cmd.lengths), CW_ENABLE_OPERATION, "fading out"
            out = self.mover.update(self.park)
            if np.max(np.abs(out.position - self.park)) < 1e-5 and np.max(np.abs(out.velocity)) < 1e-4:
                self._transition(State.PARKED, "at park")
            return out.position, CW_ENABLE_OPERATION, "park move"
        # FAULT with trustworthy feedback: controlled descent to park.
        out = self.descent.update(self.park)
        return out.position, CW_ENABLE_OPERATION, "fault descent"

    def _mover_command(self, lengths: Arr, status: str) -> PlatformCommand:
        sm = self.descent if status == "fault descent" else self.mover
        nan6 = [math.nan] * 6
        holding = status in ("bring-up", "quick stop", "bring-up failed")
        zeros = np.zeros(6)
        return PlatformCommand(
            pose=nan6,
            pose_limited=nan6,
            lengths_ik=nan6,
            lengths_target=nan6,
            lengths=lengths,
            velocity=zeros if holding else sm.velocity,
            acceleration=zeros if holding else sm.acceleration,
            jerk=zeros,
            clamped=[False] * 6,
            pose_clamped=[False] * 6,
            ok=True,
            status=f"{self.state.value.lower()}: {status}",
        )

    def status(self) -> dict[str, Any]:
        """The status message (DESIGN.md: state, faults, tick, measured lengths, pose)."""
        r = self.reading
        fb_pose = self.core.fk_pose
        return {
            "state": self.state.value,
            "reason": self.reason,
            "faults": r.faults[:6] if r else [],
            "tick": self.tick_no,
            "lengths": [round(float(x), 6) if math.isfinite(x) else None for x in (r.lengths if r else [])],
            "pose": [round(float(x), 6) for x in fb_pose],
            "overruns": self.overruns,
            "rejected_samples": self.rejected,
            "input_stale": (self.clock() - self.last_valid_t) * 1000 > self.cfg.server.stale_after_ms,
            "cue_gain": round(self.gain, 4),
            "log": str(self.log_path),
            "log_dropped": self.writer.dropped,
            "log_error": self.writer.error,
        }

    # --- the loop --------------------------------------------------------------------------
    def run(self) -> int:
        """Run until exit; returns the process exit code."""

        def on_signal(signum: int, frame: FrameType | None) -> None:
            del frame
            self.request_exit(signal.Signals(signum).name)

        signal.signal(signal.SIGTERM, on_signal)
        signal.signal(signal.SIGINT, on_signal)
        sys.setswitchinterval(0.0005)  # let the loop thread win the GIL back quickly
        helpers = [self.writer.thread, self.zio.status_thread, self._console_thread]
        for line in realtime_setup(self.cfg, helpers):
            self.say(f"real-time: {line}")
        sc = self.cfg.server
        self.say(
            f"platform {sc.platform}: input motion/{sc.platform}/aircraft, control "
            f"motion/{sc.platform}/command; Zenoh listen {sc.zenoh_listen or '-'}, connect "
            f"{sc.zenoh_connect or '-'}; log {self.log_path}"
        )
        period = self.dt
        status_every = max(1, round(self.cfg.loop.rate_hz / self.cfg.server.status_hz))
        wd = self.notifier.watchdog_interval
        last_wd = 0.0
        exit_deadline = math.inf
        gc.collect()
        gc.freeze()
        gc.disable()
        next_t = time.monotonic() + period
        try:
            while True:
                now = time.monotonic()
                if now < next_t:
                    time.sleep(next_t - now)
                start = time.monotonic()
                lateness = start - next_t
                if self.opts.duration is not None and start - self.started >= self.opts.duration:
                    self.request_exit(f"--duration {self.opts.duration:g} s")
                if self.exit_requested:
                    if exit_deadline == math.inf:
                        exit_deadline = start + 60.0
                    if self.state in (State.PARKED, State.FAULT, State.ESTOP) or start > exit_deadline:
                        break
                msgs = self.tick(start)
                compute = time.monotonic() - start
                msgs.append(
                    ServerTiming(
                        self.tick_no,
                        lateness * 1e6,
                        compute * 1e6,
                        self.overruns,
                        self.writer.dropped,
                        round(start * 1e9),
                        round(self.last_send_t * 1e9),
                    )
                )
                self.writer.put(msgs, time.time_ns())
                if self.tick_no % status_every == 0:
                    self.zio.publish_status(self.status())
                if wd is not None and start - last_wd > wd:
                    self.notifier.watchdog()
                    last_wd = start
                self.tick_no += 1
                end = time.monotonic()
                next_t += period
                if end > next_t:
                    self.overruns += 1
                    if end - self.last_overrun_report > 1.0:
                        self.last_overrun_report = end
                        self.say(
                            f"overrun at tick {self.tick_no}: {1e3 * (end - start):.2f} ms (total {self.overruns})",
                            err=True,
                        )
                    while next_t <= end:  # no burst of catch-up ticks
                        next_t += period
                if gc.get_count()[0] > 2000 and next_t - time.monotonic() > 0.5 * period:
                    gc.collect(0)
        finally:
            self.shutdown()
        return 0

    def shutdown(self) -> None:
        """Disable the drives, finish the log, close everything."""
        self.notifier.stopping()
        gc.enable()
        try:
            self.link.disable()
        except Exception as e:
            print(f"mcserver: disabling the drives failed: {e}", file=sys.stderr)
        if self.rig is not None:
            self.rig.poll(0.0)  # the drives take the disable
            self.rig.stop()
            self.rig.bus.shutdown()
        self.writer.put([ServerState("STOPPED", self.exit_requested or "stopped")], time.time_ns())
        self.writer.close()
        self.bus.shutdown()
        self.zio.close()
        self.say(
            f"stopped: {self.tick_no} ticks, {self.overruns} overruns, {self.rejected} rejected "
            f"samples, {self.writer.dropped} log records dropped; log {self.log_path}"
        )
        self._console.put(None)
        self._console_thread.join(timeout=2.0)
