"""Smooth limiting: per-leg jerk-limited trajectories with ruckig (Berscheid & Kröger 2021).

Every tick the smoother is given the clamped leg-length targets and their rates; ruckig plans a
time-optimal trajectory from the current (position, velocity, acceleration) of each leg that
respects ``max_velocity``, ``max_acceleration`` and ``max_jerk``, and the first tick of it is
the command. Feeding the target *velocity* as well as position keeps the added lag small.

ruckig's free edition ignores position limits. Positions are kept safe by construction: targets
are clamped inside ``[leg_min + margin, leg_max − margin]`` first, and the margin is validated to
be at least :func:`worst_case_stopping_distance`, the furthest a leg within its limits can
travel before it can stop. :func:`mcserver.envelope.hard_check` verifies the output afterwards.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from ruckig import (
    ControlInterface,
    InputParameter,
    OutputParameter,
    Result,
    Ruckig,
    RuckigError,
    Synchronization,
)

from .arrays import clip
from .config import SmootherConfig

Arr = NDArray[np.float64]

# Not Synchronization.No: without synchronisation ruckig does not hold each leg to the
# minimum duration, and the legs chatter again.
_SYNC = {
    "phase": Synchronization.Phase,
    "time": Synchronization.Time,
}


def stopping_distance(v0: float, a0: float, a_max: float, j_max: float) -> float:
    """Distance travelled while braking to rest from velocity ``v0`` ≥ 0 and acceleration
    ``a0`` (positive = speeding up) with jerk ≤ ``j_max`` and deceleration ≤ ``a_max``. m."""
    a0 = min(a0, a_max)
    a1 = -math.sqrt(max(0.0, j_max * v0 + 0.5 * a0 * a0))  # lowest acceleration reached
    hold = a1 < -a_max
    if hold:
        a1 = -a_max
    t1 = (a0 - a1) / j_max  # jerk −j: a0 → a1
    v1 = v0 + a0 * t1 - 0.5 * j_max * t1 * t1
    x1 = v0 * t1 + 0.5 * a0 * t1 * t1 - j_max * t1**3 / 6.0
    t2 = max(0.0, (v1 - a1 * a1 / (2.0 * j_max)) / a_max) if hold else 0.0  # hold at −a_max
    x2 = v1 * t2 + 0.5 * a1 * t2 * t2
    v2 = v1 + a1 * t2
    t3 = -a1 / j_max  # jerk +j: a1 → 0, arriving at v = 0
    x3 = v2 * t3 + 0.5 * a1 * t3 * t3 + j_max * t3**3 / 6.0
    return x1 + x2 + x3


def worst_case_stopping_distance(v_max: float, a_max: float, j_max: float) -> float:
    """The longest stopping distance over every state a limited leg can be in: speeds up to
    ``v_max`` and accelerations that can still be brought to zero before ``v_max`` is passed."""
    a_top = min(a_max, math.sqrt(2.0 * j_max * v_max))
    worst = 0.0
    for i in range(201):
        a0 = a_top * i / 200.0
        v0 = v_max - a0 * a0 / (2.0 * j_max)
        worst = max(worst, stopping_distance(v0, a0, a_max, j_max))
    return worst


@dataclass
class SmootherOutput:
    """One tick of the smoother: the commanded state of each leg."""

    position: Arr  # m
    velocity: Arr  # m/s
    acceleration: Arr  # m/s²
    jerk: Arr  # m/s³
    ok: bool
    status: str


#: Planning horizon, ticks: ruckig is asked to take at least this long to reach the target.
HORIZON_TICKS = 4
#: The target is extrapolated this many ticks ahead along its own velocity and acceleration.
LEAD_TICKS = 3


class LegSmoother:
    """Six independent jerk-limited legs driven through one ruckig instance.

    Tracking a moving target by re-planning "reach the target as fast as possible" every tick
    makes ruckig chatter: it arrives within the tick, coasts, and plans again, which shows as
    acceleration spikes of several m/s² on a smooth input. Instead, each tick ruckig is asked
    to arrive in ``HORIZON_TICKS`` ticks (its ``minimum_duration``) at the target's state
    extrapolated ``LEAD_TICKS`` ahead from the target's backward-difference velocity and
    acceleration. Measured on 0.5–2 Hz sines (tests/test_smoother.py): gain 0.99–1.01, phase
    lag under 2 ms, acceleration as the input's; steps are followed time-optimally without
    overshoot. Only when the target asks for more than the limits does the output depart.
    """

    def __init__(self, cfg: SmootherConfig, dt: float, lower: float, upper: float, dofs: int = 6):
        self.cfg = cfg
        self.dt = dt
        self.dofs = dofs
        self.lower = lower  # bounds of the (clamped) targets, m
        self.upper = upper
        self._ruckig = Ruckig(dofs, dt)
        self._inp = InputParameter(dofs)
        self._out = OutputParameter(dofs)
        self._inp.control_interface = ControlInterface.Position
        self._inp.synchronization = _SYNC[cfg.synchronization]
        self._inp.max_velocity = [cfg.max_velocity] * dofs
        self._inp.max_acceleration = [cfg.max_acceleration] * dofs
        self._inp.max_jerk = [cfg.max_jerk] * dofs
        self._inp.minimum_duration = HORIZON_TICKS * dt
        self._lead = LEAD_TICKS * dt
        # ruckig refuses target states it cannot hold within the limits; keep a hair inside.
        self._v_max = cfg.max_velocity * 0.999
        self._a_max = cfg.max_acceleration * 0.999
        self._j_max = cfg.max_jerk
        self.reset(np.full(dofs, 0.5 * (lower + upper)))

    def reset(self, position: Arr) -> None:
        """Put every leg at rest at ``position`` (m)."""
        zeros = [0.0] * self.dofs
        pos = [float(x) for x in position]
        self._inp.current_position = pos
        self._inp.current_velocity = zeros
        self._inp.current_acceleration = zeros
        self._inp.target_position = pos
        self._inp.target_velocity = zeros
        self._inp.target_acceleration = zeros
        self._last_target = np.array(pos)
        self._last_target_velocity = np.zeros(self.dofs)

    def reset_state(self, position: Arr, velocity: Arr, acceleration: Arr) -> None:
        """Continue from a moving state (a hand-over from another trajectory)."""
        self.reset(position)
        self._inp.current_velocity = [float(x) for x in velocity]
        self._inp.current_acceleration = [float(x) for x in acceleration]

    @property
    def position(self) -> Arr:
        """The current commanded position of each leg, m."""
        return np.array(self._inp.current_position)

    @property
    def velocity(self) -> Arr:
        """The current commanded velocity of each leg, m/s."""
        return np.array(self._inp.current_velocity)

    @property
    def acceleration(self) -> Arr:
        """The current commanded acceleration of each leg, m/s²."""
        return np.array(self._inp.current_acceleration)

    def _target_state(self, target: Arr) -> tuple[Arr, Arr, Arr]:
        """The state ruckig aims at: the target extrapolated ``LEAD_TICKS`` ahead, with a
        velocity and acceleration ruckig can hold inside its limits."""
        v = (target - self._last_target) / self.dt
        a = (v - self._last_target_velocity) / self.dt
        self._last_target = target
        self._last_target_velocity = v
        v = clip(v, -self._v_max, self._v_max)
        a = clip(a, -self._a_max, self._a_max)
        # From (v, a) the velocity still grows by a·|a|/(2 j) before a can reach 0: keep that
        # inside ±v_max too.
        room_up = np.sqrt(2.0 * self._j_max * np.maximum(self._v_max - v, 0.0))
        room_down = np.sqrt(2.0 * self._j_max * np.maximum(self._v_max + v, 0.0))
        a = clip(a, -room_down, room_up)
        L = self._lead
        p = clip(target + v * L + 0.5 * a * L * L, self.lower, self.upper)
        v_lead = clip(v + a * L, -self._v_max, self._v_max)
        room_up = np.sqrt(2.0 * self._j_max * np.maximum(self._v_max - v_lead, 0.0))
        room_down = np.sqrt(2.0 * self._j_max * np.maximum(self._v_max + v_lead, 0.0))
        return p, v_lead, clip(a, -room_down, room_up)

    def update(self, target: Arr) -> SmootherOutput:
        """Advance one tick towards the (clamped) target lengths; never raises. On a ruckig
        error the legs are held where they are and ``ok`` is False."""
        inp = self._inp
        if not np.all(np.isfinite(target)):
            return self._hold("target is not finite")
        p, v, a = self._target_state(np.asarray(target, dtype=float))
        inp.target_position = [float(x) for x in p]
        inp.target_velocity = [float(x) for x in v]
        inp.target_acceleration = [float(x) for x in a]
        try:
            result = self._ruckig.update(inp, self._out)
        except RuckigError as e:  # raised for target states it judges unreachable
            return self._hold(f"ruckig: {str(e).strip().splitlines()[-1]}")
        if result not in (Result.Working, Result.Finished):
            return self._hold(f"ruckig: {result.name}")
        out = self._out
        out.pass_to_input(inp)
        return SmootherOutput(
            np.array(out.new_position),
            np.array(out.new_velocity),
            np.array(out.new_acceleration),
            np.array(out.new_jerk),
            True,
            "ok",
        )

    def _hold(self, why: str) -> SmootherOutput:
        """Brake every leg to rest inside its limits from where it is; only if even that is
        refused, stop dead (and say so)."""
        inp = self._inp
        v = np.array(inp.current_velocity)
        a = np.array(inp.current_acceleration)
        stop = np.array(
            [
                math.copysign(
                    stopping_distance(abs(vi), ai * math.copysign(1.0, vi), self._a_max, self._j_max),
                    vi,
                )
                for vi, ai in zip(v, a, strict=True)
            ]
        )
        inp.target_position = [float(x) for x in np.array(inp.current_position) + stop]
        inp.target_velocity = [0.0] * self.dofs
        inp.target_acceleration = [0.0] * self.dofs
        inp.minimum_duration = None
        try:
            result = self._ruckig.update(inp, self._out)
        except RuckigError:
            result = Result.Error
        finally:
            inp.minimum_duration = HORIZON_TICKS * self.dt
        if result in (Result.Working, Result.Finished):
            out = self._out
            out.pass_to_input(inp)
            self._last_target = np.array(out.new_position)
            self._last_target_velocity = np.zeros(self.dofs)
            return SmootherOutput(
                np.array(out.new_position),
                np.array(out.new_velocity),
                np.array(out.new_acceleration),
                np.array(out.new_jerk),
                False,
                f"{why}; braking",
            )
        held = np.array(inp.current_position)
        zeros = np.zeros(self.dofs)
        self.reset(held)
        return SmootherOutput(held, zeros, zeros, zeros, False, f"{why}; stopped")
