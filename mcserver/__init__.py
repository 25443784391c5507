"""mcserver — a real-time motion-cueing server for a six-actuator synergistic motion platform.

The maths follows M. J. Acres, *The development of an algorithm for the control of a six degree
of freedom motion simulation platform* (Wits, 1985). Frames as the thesis: x forward, y right,
z down; roll φ about x, pitch θ about y, yaw ψ about z. SI units throughout.
"""

import os as _os

# The matrices here are 6×6 at most: OpenBLAS worker threads only spin and compete with the
# real-time loop for the two cores. One BLAS thread unless the user asked otherwise.
_os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

__version__ = "0.1.0"
