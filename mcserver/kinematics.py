"""Platform kinematics: inverse (thesis §2.6) and forward (Newton–Raphson on the six pose unknowns).

Pose ``q = [x, y, z, φ, θ, ψ]`` is the platform centre (origin of the platform frame, PLATRF)
from its neutral position in the neutral platform frame (NPLATRF), m and rad. With ``zd_i`` the
platform mounting points in PLATRF and ``B_i`` the base points in NPLATRF:

    PM_i = T(φ, θ, ψ)·zd_i + p                       (eq. 2.6-1)
    l_i  = |B_i − PM_i|                             (eq. 2.6-3)

Forward kinematics solves ``l(q) = l_measured`` by Newton–Raphson with the analytic Jacobian
``∂l_i/∂q = [n_iᵀ, n_iᵀ·(∂T/∂φ zd_i), n_iᵀ·(∂T/∂θ zd_i), n_iᵀ·(∂T/∂ψ zd_i)]`` with
``n_i = (PM_i − B_i)/l_i``, warm-started from the last pose. It reports its iterations and
residual and returns a failure — never a silently wrong pose — when it does not converge.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .config import PlatformConfig

Arr = NDArray[np.float64]


def _rotations(phi: float, theta: float, psi: float) -> tuple[Arr, Arr, Arr, Arr, Arr, Arr]:
    cf, sf = math.cos(phi), math.sin(phi)
    ct, st = math.cos(theta), math.sin(theta)
    cp, sp = math.cos(psi), math.sin(psi)
    Rx = np.array([[1.0, 0.0, 0.0], [0.0, cf, -sf], [0.0, sf, cf]])
    Ry = np.array([[ct, 0.0, st], [0.0, 1.0, 0.0], [-st, 0.0, ct]])
    Rz = np.array([[cp, -sp, 0.0], [sp, cp, 0.0], [0.0, 0.0, 1.0]])
    dRx = np.array([[0.0, 0.0, 0.0], [0.0, -sf, -cf], [0.0, cf, -sf]])
    dRy = np.array([[-st, 0.0, ct], [0.0, 0.0, 0.0], [-ct, 0.0, -st]])
    dRz = np.array([[-sp, -cp, 0.0], [cp, -sp, 0.0], [0.0, 0.0, 0.0]])
    return Rx, Ry, Rz, dRx, dRy, dRz


def mounting_points(zd: Arr, pose: Arr) -> Arr:
    """PM1..PM6 in NPLATRF (eq. 2.6-1) for platform points ``zd`` (PLATRF) at ``pose``."""
    Rx, Ry, Rz, *_ = _rotations(float(pose[3]), float(pose[4]), float(pose[5]))
    out: Arr = zd @ (Rz @ Ry @ Rx).T + pose[:3]
    return out


@dataclass(frozen=True)
class FKResult:
    """Outcome of forward kinematics."""

    ok: bool
    pose: Arr  # [x, y, z, φ, θ, ψ]; the last iterate when not ok
    iterations: int
    residual: float  # max |l(pose) − l_measured|, m
    reason: str = ""


class Kinematics:
    """Inverse and forward kinematics of one platform geometry."""

    def __init__(self, platform: PlatformConfig, *, tolerance: float = 1e-10, max_iter: int = 12):
        self.zd = np.array(platform.platform_points, dtype=float)  # PLATRF, m
        self.base = np.array(platform.base_points, dtype=float)  # NPLATRF, m
        self.tolerance = tolerance  # residual on leg lengths, m
        self.max_iter = max_iter
        self.neutral_lengths = self.inverse(np.zeros(6))
        # Below this the legs cannot be: the mounting geometry would have to pass through itself.
        self._base_z = float(np.min(self.base[:, 2]))

    def mounting_points(self, pose: Arr) -> Arr:
        """PM1..PM6 in NPLATRF for a pose (eq. 2.6-1), shape (6, 3)."""
        return mounting_points(self.zd, pose)

    def inverse(self, pose: Arr) -> Arr:
        """Leg lengths for a pose (eq. 2.6-3), m."""
        d = self.mounting_points(pose) - self.base
        out: Arr = np.sqrt(np.einsum("ij,ij->i", d, d))
        return out

    def lengths_and_jacobian(self, pose: Arr) -> tuple[Arr, Arr]:
        """Leg lengths and their 6×6 Jacobian ∂l/∂pose at ``pose``."""
        Rx, Ry, Rz, dRx, dRy, dRz = _rotations(float(pose[3]), float(pose[4]), float(pose[5]))
        T = Rz @ Ry @ Rx
        d = self.zd @ T.T + pose[:3] - self.base
        lengths = np.sqrt(np.einsum("ij,ij->i", d, d))
        n = d / lengths[:, None]
        J = np.empty((6, 6))
        J[:, :3] = n
        J[:, 3] = np.einsum("ij,ij->i", n, self.zd @ (Rz @ Ry @ dRx).T)
        J[:, 4] = np.einsum("ij,ij->i", n, self.zd @ (Rz @ dRy @ Rx).T)
        J[:, 5] = np.einsum("ij,ij->i", n, self.zd @ (dRz @ Ry @ Rx).T)
        return lengths, J

    def forward(self, lengths: Arr, guess: Arr | None = None) -> FKResult:
        """The pose whose legs have ``lengths``, by Newton–Raphson from ``guess`` (default
        neutral). Converged when every leg matches within ``tolerance`` (1e-10 m), which puts
        the pose within about 1e-9 m / 1e-9 rad. Never raises."""
        target = np.asarray(lengths, dtype=float)
        q = np.zeros(6) if guess is None else np.array(guess, dtype=float)
        if target.shape != (6,) or not np.all(np.isfinite(target)) or np.any(target <= 0.0):
            return FKResult(False, q, 0, math.inf, "lengths must be six finite positive values")
        if not np.all(np.isfinite(q)):
            q = np.zeros(6)
        residual = math.inf
        for it in range(self.max_iter + 1):
            current, J = self.lengths_and_jacobian(q)
            r = current - target
            residual = float(np.max(np.abs(r)))
            if residual <= self.tolerance:
                return self._checked(q, it, residual)
            if it == self.max_iter:
                break
            try:
                dq = np.linalg.solve(J, -r)
            except np.linalg.LinAlgError:
                return FKResult(False, q, it, residual, "singular Jacobian")
            # Keep each step within reason: a wild step means the lengths are unreachable.
            scale = max(1.0, float(np.max(np.abs(dq))) / 0.5)
            q = q + dq / scale
            if not np.all(np.isfinite(q)):
                return FKResult(False, q, it + 1, math.inf, "diverged")
        return FKResult(
            False,
            q,
            self.max_iter,
            residual,
            f"did not converge (residual {residual:.3g} m after {self.max_iter} iterations): "
            "no pose reaches these lengths near the last one",
        )

    def _checked(self, q: Arr, iterations: int, residual: float) -> FKResult:
        # A converged solution must be the physical branch: platform above the base plane and
        # attitudes short of the Euler singularity.
        if abs(q[4]) > 1.4 or abs(q[3]) > math.pi / 2:
            return FKResult(False, q, iterations, residual, "converged to a non-physical attitude")
        if np.any(self.mounting_points(q)[:, 2] >= self._base_z):
            return FKResult(False, q, iterations, residual, "converged below the base (mirror)")
        return FKResult(True, q, iterations, residual)
