"""The server's states and which facility command each allows (DESIGN.md, issue #4).

STARTING ──drives enabled──► PARKED ──engage──► ENGAGING ──at neutral──► ENGAGED
    ▲                          ▲                    │ park                  │ park
    │ reset (drives healthy)   └──── at park ◄── PARKING ◄─────────────────┘
FAULT / ESTOP ◄── any fault (FAULT: controlled descent or quick stop) / estop (quick stop)
"""

from __future__ import annotations

from enum import StrEnum


class State(StrEnum):
    """Server states."""

    STARTING = "STARTING"
    PARKED = "PARKED"
    ENGAGING = "ENGAGING"
    ENGAGED = "ENGAGED"
    PARKING = "PARKING"
    FAULT = "FAULT"
    ESTOP = "ESTOP"


COMMANDS = ("engage", "park", "estop", "reset")


def check_command(cmd: str, state: State, drives_healthy: bool, why_unhealthy: str) -> tuple[bool, str]:
    """Whether ``cmd`` is allowed in ``state``: (ok, reason). The caller carries it out."""
    if cmd not in COMMANDS:
        return False, f"unknown command {cmd!r} (one of {', '.join(COMMANDS)})"
    if cmd == "estop":
        return True, "emergency stop"
    if cmd == "engage":
        if state == State.PARKED:
            return True, "engage requested"
        if state in (State.ENGAGING, State.ENGAGED):
            return True, f"already {state.value.lower()}"
        return False, f"cannot engage from {state.value} (engage needs PARKED)"
    if cmd == "park":
        if state in (State.ENGAGING, State.ENGAGED):
            return True, "park requested"
        if state in (State.PARKED, State.PARKING):
            return True, f"already {state.value.lower()}"
        return False, f"cannot park from {state.value}"
    # reset
    if state not in (State.FAULT, State.ESTOP):
        return False, f"nothing to reset in {state.value} (reset leaves FAULT or ESTOP)"
    if not drives_healthy:
        return False, f"drives not healthy: {why_unhealthy}"
    return True, "reset requested"
