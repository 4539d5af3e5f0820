"""Shared machinery of the radiosity solvers: input checks, the residual, the monitor.

Nothing here is public API; :mod:`luxsim.radiosity` re-exports what callers need.

The system solved by every method, for ``N`` patches and ``K`` bands, is::

    B = rho * (E0 + F @ B)

with ``F`` (N, N) the form factors (dimensionless), ``rho`` (N, K) the reflectances
(dimensionless), ``E0`` (N, K) the direct irradiance (lux per band, lm/m²) and ``B`` (N, K)
the reflected exitance (lm/m² per band).  The residual of a candidate ``B`` is::

    r = rho * (E0 + F @ B) - B                       # lm/m² per band

and its *relative residual flux* is ``sum_i A_i sum_k |r_ik| / sum_i A_i sum_k rho_ik E0_ik``:
the reflected flux not yet accounted for, relative to the first-bounce reflected flux.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import scipy.sparse as sp

__all__ = [
    "RadiosityProblem",
    "SolveOutcome",
    "Monitor",
    "prepare_problem",
    "ROW_SUM_SLACK",
]

#: Row sums of ``F`` may exceed 1 by this much (rounding in the caller's normalisation).
ROW_SUM_SLACK = 1e-6

Callback = Callable[..., Any]


@dataclass
class RadiosityProblem:
    """A validated radiosity system, float64 throughout.

    Attributes
    ----------
    F : scipy.sparse CSR, shape (N, N)
        Form factors (dimensionless), canonical CSR (sorted, no duplicates).
    rho : ndarray, shape (N, K)
        Reflectance per patch and band, in [0, 1].
    E0 : ndarray, shape (N, K)
        Direct irradiance per patch and band, lux (lm/m²), >= 0.
    areas : ndarray, shape (N,)
        Patch areas, m², > 0.
    rho_E0 : ndarray, shape (N, K)
        First-bounce reflected exitance ``rho * E0``, lm/m².
    denominator : float
        ``sum_i A_i sum_k rho_ik E0_ik``, the first-bounce reflected flux, lm.
    band_denominators : ndarray, shape (K,)
        The same per band, lm.
    row_sums : ndarray, shape (N,)
        ``F @ 1``: fraction of the energy leaving each patch that lands on a patch.
    contraction : float
        ``q = max_{j,k} sum_i A_i rho_ik F_ij / A_j``: the norm of ``diag(rho_k) F`` induced by
        the area-weighted L1 norm (the flux norm), maximised over bands.  With reciprocity it
        equals ``max_{j,k} (F @ rho_k)_j``.  ``q < 1`` makes every method here a contraction in
        flux and gives the error bound ``residual / (1 - q)``.
    contraction_rows : float
        ``max_{i,k} rho_ik * row_sums_i``: the max-norm counterpart (used by the ``auto`` rule).
    reflected_fraction : ndarray, shape (N, K)
        ``c_jk = sum_i A_i rho_ik F_ij / A_j``: fraction of the flux leaving patch ``j`` in band
        ``k`` that is reflected at the next bounce (``contraction = c.max()``).
    matvecs : int
        Products of ``F`` (or a same-sized operator) with one length-N vector spent so far on
        this problem (setup included).
    """

    F: Any
    rho: np.ndarray
    E0: np.ndarray
    areas: np.ndarray
    rho_E0: np.ndarray
    denominator: float
    band_denominators: np.ndarray
    row_sums: np.ndarray
    contraction: float
    contraction_rows: float
    reflected_fraction: np.ndarray
    matvecs: int = 0

    @property
    def n_patches(self) -> int:
        """Number of patches N."""
        return int(self.rho.shape[0])

    @property
    def n_bands(self) -> int:
        """Number of bands K."""
        return int(self.rho.shape[1])

    def apply(self, B: np.ndarray) -> np.ndarray:
        """One bounce: ``rho * (E0 + F @ B)``, lm/m² (counts ``K`` matvecs).

        Parameters
        ----------
        B : ndarray, shape (N, K)
            Reflected exitance, lm/m².

        Returns
        -------
        ndarray, shape (N, K)
            Reflected exitance after one more bounce, lm/m².
        """
        self.matvecs += B.shape[1]
        return self.rho * (self.E0 + self.F @ B)

    def flux_norm(self, r: np.ndarray) -> float:
        """Relative flux norm ``sum_i A_i sum_k |r_ik| / denominator`` (dimensionless).

        Parameters
        ----------
        r : ndarray, shape (N, K)
            An exitance-like quantity, lm/m².
        """
        if self.denominator <= 0.0:
            return 0.0
        # (A @ |r|).sum(): BLAS gemv, far faster than |r|.sum(axis=1) for small K
        return float((self.areas @ np.abs(r)).sum()) / self.denominator

    def residual(self, B: np.ndarray) -> tuple[np.ndarray, float]:
        """Exact residual of ``B`` (computed from scratch, ``K`` matvecs).

        Parameters
        ----------
        B : ndarray, shape (N, K)
            Candidate reflected exitance, lm/m².

        Returns
        -------
        r : ndarray, shape (N, K)
            ``rho * (E0 + F @ B) - B``, lm/m².
        relative : float
            Relative residual flux (dimensionless), see the module docstring.
        """
        r = self.apply(B) - B
        return r, self.flux_norm(r)

    def error_bound(self, relative_residual: float) -> float:
        """Upper bound on the relative flux error implied by a relative residual.

        ``||B - B*||_A / denominator <= residual / (1 - q)`` where ``||x||_A = sum A_i |x_i|``
        and ``q`` is :attr:`contraction`; this also bounds the relative error of the total
        reflected flux (whose exact value is >= the first-bounce flux).  ``inf`` if ``q >= 1``.
        The bound is exact arithmetic: the computed residual itself carries rounding of about
        ``eps * |B|`` per entry, so errors below ``~ eps * sum A |B| / denominator / (1 - q)``
        are not covered (1e-12 relative at ``rho = 0.999``).
        """
        if not math.isfinite(relative_residual):
            return math.inf
        if relative_residual == 0.0:
            return 0.0
        if self.contraction >= 1.0:
            return math.inf
        return relative_residual / (1.0 - self.contraction)


@dataclass
class SolveOutcome:
    """What a method function hands back to :func:`luxsim.radiosity.solve_radiosity`.

    Attributes
    ----------
    radiosity : ndarray, shape (N, K)
        The returned reflected exitance, lm/m².
    residual : float
        Exact relative residual of *this* ``radiosity`` (from :meth:`RadiosityProblem.residual`).
    iterations : int
        Iterations / steps performed (method-specific unit, see each method).
    history : list of float
        Residual per iteration.
    message : str
        Human-readable account of how the run ended.
    extras : dict
        Method-specific extras (e.g. ``ambient`` for progressive refinement).
    """

    radiosity: np.ndarray
    residual: float
    iterations: int
    history: list[float] = field(default_factory=list)
    message: str = ""
    extras: dict[str, Any] = field(default_factory=dict)


class Monitor:
    """Records the residual history and forwards it to the user callback.

    The callback is called as ``callback(iteration, residual, B)``; if it also accepts a keyword
    argument listed in ``keywords`` (e.g. ``ambient``) that is passed too.  A callback returning
    ``True`` asks the solver to stop early (the result then says so).

    Parameters
    ----------
    callback : callable or None
        The user callback.
    keywords : tuple of str
        Optional keyword arguments the method can supply.
    """

    def __init__(self, callback: Callback | None, keywords: tuple[str, ...] = ()) -> None:
        self.callback = callback
        self.history: list[float] = []
        self.stopped = False
        self._keywords: tuple[str, ...] = ()
        if callback is not None and keywords:
            try:
                params = inspect.signature(callback).parameters
            except (TypeError, ValueError):  # builtins, some C callables
                params = {}
            var_kw = any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())
            self._keywords = tuple(k for k in keywords if var_kw or k in params)

    @property
    def wants_state(self) -> bool:
        """Whether a callback is installed (so the method should build ``B`` for it)."""
        return self.callback is not None

    def __call__(self, iteration: int, residual: float, B: np.ndarray | None = None,
                 **kwargs: Any) -> bool:
        """Record ``residual``; call the user callback.  Returns True if the solve must stop."""
        self.history.append(float(residual))
        if self.callback is None:
            return False
        extra = {k: kwargs[k] for k in self._keywords if k in kwargs}
        if self.callback(int(iteration), float(residual), B, **extra) is True:
            self.stopped = True
        return self.stopped


def _as_csr(F: Any, n: int | None) -> Any:
    """``F`` as canonical float64 CSR without copying when it already is one.

    A hierarchical operator (a :class:`scipy.sparse.linalg.LinearOperator` with
    ``hierarchical = True``, :mod:`luxsim.hierarchy`) is passed through as it is.
    """
    if is_operator(F):
        if F.shape != (n, n) and n is not None:
            raise ValueError(f"F is {F.shape} but there are {n} patches")
        return F
    if sp.issparse(F):
        if F.format == "csr" and F.dtype == np.float64 and F.has_canonical_format:
            out = F
        else:
            out = sp.csr_array(F, dtype=np.float64)
            out.sum_duplicates()
            out.sort_indices()
    else:
        arr = np.asarray(F, dtype=np.float64)
        if arr.ndim != 2:
            raise ValueError(f"F must be a 2-D (N, N) matrix, got shape {arr.shape}")
        out = sp.csr_array(arr)
    if out.shape[0] != out.shape[1]:
        raise ValueError(f"F must be square, got shape {out.shape}")
    if n is not None and out.shape[0] != n:
        raise ValueError(f"F is {out.shape} but there are {n} patches")
    return out


def is_operator(F: Any) -> bool:
    """Whether ``F`` is a matrix-free (hierarchical) form-factor operator rather than a matrix."""
    return bool(getattr(F, "hierarchical", False))


def _band_array(x: Any, name: str, n: int) -> np.ndarray:
    arr = np.asarray(x, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[0] != n:
        raise ValueError(f"{name} must have shape (N, K) or (N,) with N={n}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} has non-finite values")
    return arr


def prepare_problem(F: Any, rho: Any, E0: Any, areas: Any) -> RadiosityProblem:
    """Validate the inputs and precompute what every method needs.

    Parameters
    ----------
    F : scipy.sparse matrix or array_like, shape (N, N)
        Form factors, >= 0, row sums <= 1 (+ :data:`ROW_SUM_SLACK`).
    rho : array_like, shape (N, K) or (N,)
        Reflectance in [0, 1]; a 1-D array is grey (same in every band).
    E0 : array_like, shape (N, K) or (N,)
        Direct irradiance, lux, >= 0.
    areas : array_like, shape (N,)
        Patch areas, m², > 0.

    Returns
    -------
    RadiosityProblem

    Raises
    ------
    ValueError
        On any shape, range or finiteness problem, or when the system is singular because a
        patch with reflectance 1 sees only itself (``rho_ik * F_ii >= 1``).
    """
    A = np.asarray(areas, dtype=np.float64)
    if A.ndim != 1:
        raise ValueError(f"areas must be 1-D (N,), got shape {A.shape}")
    n = A.shape[0]
    if not np.all(np.isfinite(A)) or np.any(A <= 0.0):
        raise ValueError("areas must be finite and > 0 (m²)")
    Fc = _as_csr(F, n)
    op = is_operator(Fc)
    if not op and Fc.nnz and (not np.all(np.isfinite(Fc.data)) or Fc.data.min() < 0.0):
        raise ValueError("F must be finite and >= 0")
    R = _band_array(rho, "rho", n)
    E = _band_array(E0, "E0", n)
    try:
        R, E = np.broadcast_arrays(R, E)
    except ValueError:
        raise ValueError(f"rho {R.shape} and E0 {E.shape} have incompatible band counts") from None
    R = np.ascontiguousarray(R, dtype=np.float64)
    E = np.ascontiguousarray(E, dtype=np.float64)
    if np.any(R < 0.0) or np.any(R > 1.0):
        raise ValueError("rho must lie in [0, 1]")
    if np.any(E < 0.0):
        raise ValueError("E0 must be >= 0 (lux)")
    row_sums = (Fc @ np.ones(n)) if op else np.asarray(Fc.sum(axis=1)).ravel()
    # a hierarchical operator's rows are estimates whose error its bound covers: not checked
    if n and not op and row_sums.max() > 1.0 + ROW_SUM_SLACK:
        i = int(row_sums.argmax())
        raise ValueError(f"row sums of F must be <= 1; patch {i} has {row_sums[i]:.9g}")
    diag = Fc.diagonal()
    if n and np.any(R * diag[:, None] >= 1.0):
        i = int(np.argwhere(R * diag[:, None] >= 1.0)[0, 0])
        raise ValueError(f"singular system: patch {i} has rho = 1 and sees only itself (F_ii = 1)")
    rho_E0 = R * E
    band_den = A @ rho_E0 if n else np.zeros(R.shape[1])
    den = float(band_den.sum())
    matvecs = 0
    if n and (op or Fc.nnz):
        # q = max_j sum_i A_i rho_i F_ij / A_j: the induced area-weighted L1 norm of diag(rho) F.
        col = np.asarray(Fc.rmatmat(A[:, None] * R) if op else Fc.T @ (A[:, None] * R)) / A[:, None]
        q = float(col.max())
        matvecs += R.shape[1]
        q_rows = float((R * row_sums[:, None]).max())
    else:
        col = np.zeros_like(R)
        q, q_rows = 0.0, 0.0
    return RadiosityProblem(F=Fc, rho=R, E0=E, areas=A, rho_E0=rho_E0, denominator=den,
                            band_denominators=np.asarray(band_den, dtype=np.float64),
                            row_sums=row_sums, contraction=q, contraction_rows=q_rows,
                            reflected_fraction=np.ascontiguousarray(col), matvecs=matvecs)
