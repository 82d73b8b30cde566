"""Small dense solves without numpy's per-call overhead.

``np.linalg.solve`` and ``np.linalg.inv`` spend about 8 us a call in Python-level checks
around LAPACK's ``dgesv`` on the 3x3 to 9x9 systems the tracker and the detector solve
thousands of times a second; SciPy's direct binding of the same routine takes under 2 us and
gives the same numbers (LU with partial pivoting, as numpy's). SciPy is imported on first use.
"""

from __future__ import annotations

import numpy as np

_DGESV = None


def _dgesv():
    global _DGESV
    if _DGESV is None:
        from scipy.linalg import lapack

        _DGESV = lapack.dgesv
    return _DGESV


def dgesv():
    """SciPy's binding of LAPACK's ``dgesv`` (``lu, piv, x, info = dgesv(a, b)``), for a caller
    that solves many small systems in a loop and reads ``info`` itself (as `solve` does)."""
    return _dgesv()


def load() -> None:
    """Import the LAPACK binding now (a judge does at its start, so that its first frames do
    not wait for SciPy's import)."""
    _dgesv()


def solve(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``x`` with ``a @ x = b`` (``a``: ``(n, n)``, ``b``: ``(n,)`` or ``(n, k)``), float64.

    Raises:
        numpy.linalg.LinAlgError: ``a`` is singular (as ``np.linalg.solve``).
    """
    _, _, x, info = _dgesv()(a, b)
    if info > 0:
        raise np.linalg.LinAlgError("Singular matrix")
    if info < 0:
        raise ValueError(f"dgesv: illegal argument {-info}")
    return x


def inv(a: np.ndarray) -> np.ndarray:
    """The inverse of a square float64 matrix (as ``np.linalg.inv``).

    Raises:
        numpy.linalg.LinAlgError: ``a`` is singular.
    """
    return solve(a, np.eye(a.shape[0]))
