"""Radiosity solvers: reflected exitance from form factors, reflectances and direct light.

For ``N`` patches and ``K`` bands the system is (float64 throughout)::

    B = rho * (E0 + F @ B)

* ``F`` (N, N) sparse CSR form factors: ``F[i, j]`` is the fraction of the energy leaving patch
  ``i`` that arrives at patch ``j`` (dimensionless; row sums <= 1, = 1 for a closed scene).  The
  irradiance at ``i`` due to the others is ``(F @ B)_i``.  Reciprocity ``A_i F_ij = A_j F_ji``
  is the caller's job (only the ``krylov`` CG path relies on it, and it checks).
* ``rho`` (N, K) reflectance in [0, 1] (0 and 1 exactly are fine).
* ``E0`` (N, K) direct irradiance from the luminaires, lux (lm/m²) per band.
* ``B`` (N, K) the *reflected* exitance, lm/m² per band.
* ``areas`` (N,) patch areas, m².

Stopping rule and honesty
-------------------------
Every method stops on the **residual** ``r = rho * (E0 + F @ B) - B``, never on the change
between iterates.  Its size is the relative residual flux::

    residual = sum_i A_i sum_k |r_ik| / sum_i A_i sum_k rho_ik E0_ik

the reflected flux not yet accounted for, relative to the first-bounce reflected flux.  The
``residual`` in a :class:`SolveResult` is always computed from scratch from the returned
``radiosity``, and ``converged`` means ``residual <= tol``.  If the first-bounce flux is 0
(``rho * E0 == 0`` everywhere) the answer is ``B = 0``, converged, residual 0.

``error_bound = residual / (1 - q)`` bounds ``sum_i A_i sum_k |B_ik - B*_ik|`` relative to the
first-bounce flux, and hence the relative error of the total reflected flux.  Here ``q`` is the
norm of ``diag(rho_k) F`` induced by the area-weighted L1 (flux) norm, maximised over bands::

    q = max_{j,k} sum_i A_i rho_ik F_ij / A_j          (= max_{j,k} (F @ rho_k)_j with reciprocity)

the largest fraction of the flux leaving one patch that is reflected at the next bounce.  (The
max-norm constant ``max_i rho_i * rowsum_i`` is only used by the ``auto`` rule: in a closed
reciprocal scene it is >= ``q``, so it would give a valid but looser bound, but in an open scene
it can be smaller than ``q`` and the bound it gives can be wrong -- see the two-patch case in
``tests/test_solve.py``.)  ``error_bound`` is ``inf`` when ``q >= 1``, i.e. when some patch sees
only patches of reflectance exactly 1 in a closed scene (a few white patches in a closed
scene usually leave ``q < 1``; and with ``rho = 1`` everywhere in an open scene ``q`` is still
< 1 because rows sum to < 1).  The bound assumes exact arithmetic: the computed residual is
itself only good to about ``eps * |B|`` per entry.

Methods (:data:`METHODS`)
-------------------------
``"progressive"``
    Batched progressive refinement (shooting) with Cohen's ambient term (display only,
    ``extras["ambient"]``) and safeguarded overshooting; see :mod:`luxsim.radiosity.progressive`.
``"jacobi"``, ``"gauss-seidel"``
    Vectorised stationary iterations; see :mod:`luxsim.radiosity.iterative`.
``"krylov"``
    Block Jacobi-preconditioned CG on the symmetrised system (GMRES if ``F`` is not
    reciprocal); see :mod:`luxsim.radiosity.krylov`.
``"hierarchical"``
    Jacobi gathering over the links of a matrix-free :class:`luxsim.hierarchy.HierarchicalOperator`
    (pull, gather, push); see :mod:`luxsim.radiosity.hierarchical`.  ``F`` may then be that
    operator (no other method takes one; ``auto`` picks this one for it).
``"auto"``
    ``"krylov"`` when ``max_{i,k} rho_ik * rowsum_i > 0.7`` (:data:`AUTO_KRYLOV_THRESHOLD`),
    else ``"gauss-seidel"``: stationary methods need about ``log(tol) / log(q)`` sweeps
    (39 at ``q = 0.7``, ``tol = 1e-6``; 1400 at 0.99) whereas CG needs roughly
    ``sqrt(1 / (1 - q))`` times fewer.  Below 0.7 Gauss–Seidel wins on cost per iteration and
    needs no reciprocity.

``matvecs`` counts products of ``F`` (or a same-sized operator) with one length-N vector,
setup included (progressive refinement: scattered non-zeros / nnz, rounded up).
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np


from ._common import RadiosityProblem, SolveOutcome, is_operator, prepare_problem
from .hierarchical import hierarchical
from .iterative import gauss_seidel, jacobi
from .krylov import krylov
from .progressive import progressive

__all__ = [
    "SolveResult",
    "solve_radiosity",
    "METHODS",
    "AUTO_KRYLOV_THRESHOLD",
    "choose_method",
    "relative_residual",
    "RadiosityProblem",
    "prepare_problem",
    "is_operator",
]

#: ``auto`` picks ``krylov`` above this ``max rho * rowsum``, ``gauss-seidel`` at or below it.
AUTO_KRYLOV_THRESHOLD = 0.7

#: Registry of solvers: ``name -> function(problem, tol, max_iterations, callback, **options)``.
METHODS: dict[str, Callable[..., SolveOutcome]] = {
    "progressive": progressive,
    "jacobi": jacobi,
    "gauss-seidel": gauss_seidel,
    "krylov": krylov,
    "hierarchical": hierarchical,
}

#: Methods that accept a matrix-free (hierarchical) operator for ``F``.
OPERATOR_METHODS = ("hierarchical", "jacobi")


@dataclass
class SolveResult:
    """Outcome of :func:`solve_radiosity`.

    Attributes
    ----------
    radiosity : ndarray, shape (N, K)
        Reflected exitance per patch and band, lm/m².
    method : str
        The method that ran (``auto`` resolved).
    iterations : int
        Iterations performed: sweeps (Jacobi, Gauss–Seidel), steps of ``batch_size`` shots
        (progressive), CG iterations (krylov; GMRES inner iterations on its fallback).
    matvecs : int
        Products of ``F`` (or an operator of its size) with one length-N vector, setup included.
    residual : float
        Relative residual flux of ``radiosity`` (dimensionless), computed from scratch.
    converged : bool
        ``residual <= tolerance``.
    tolerance : float
        The requested ``tol``.
    history : list of float
        Residual per iteration (``history[0]``: initial guess).  Progressive: relative unshot
        flux before each step (an upper bound on the residual of the running estimate).
    message : str
        How the run ended, in words.
    error_bound : float
        Upper bound on the relative flux error: ``residual / (1 - q)``, ``inf`` if ``q >= 1``.
    extras : dict
        Method-specific: progressive ``ambient`` (K,) lm/m² (display only: show
        ``radiosity + rho * ambient``), ``batch_size``, ``shots``, ``overshoot_factor``,
        ``unshot``; krylov ``solver``, ``reciprocity_defect``, ``restarts``; always
        ``contraction`` (``q``) and ``contraction_rows`` (``max rho * rowsum``).
    """

    radiosity: np.ndarray
    method: str
    iterations: int
    matvecs: int
    residual: float
    converged: bool
    tolerance: float
    history: list[float] = field(default_factory=list)
    message: str = ""
    error_bound: float = math.inf
    extras: dict[str, Any] = field(default_factory=dict)


def choose_method(problem: RadiosityProblem) -> str:
    """The ``auto`` rule: ``"krylov"`` if ``max rho * rowsum > 0.7`` else ``"gauss-seidel"``.

    Parameters
    ----------
    problem : RadiosityProblem
        The validated system.

    Returns
    -------
    str
        A key of :data:`METHODS`.
    """
    return "krylov" if problem.contraction_rows > AUTO_KRYLOV_THRESHOLD else "gauss-seidel"


def relative_residual(F: Any, rho: Any, E0: Any, areas: Any, B: Any) -> float:
    """Relative residual flux of a candidate ``B`` (dimensionless).

    Parameters
    ----------
    F, rho, E0, areas
        As for :func:`solve_radiosity`.
    B : array_like, shape (N, K)
        Candidate reflected exitance, lm/m².

    Returns
    -------
    float
        ``sum_i A_i sum_k |rho (E0 + F B) - B|_ik / sum_i A_i sum_k rho_ik E0_ik`` (0 if the
        denominator is 0 and ``B`` solves the system).
    """
    problem = prepare_problem(F, rho, E0, areas)
    Bm = np.asarray(B, dtype=np.float64).reshape(problem.rho.shape)
    r, res = problem.residual(Bm)
    if problem.denominator <= 0.0:
        return 0.0 if not np.any(r) else math.inf
    return res


def solve_radiosity(F: Any, rho: Any, E0: Any, areas: Any, method: str = "auto",
                    tol: float = 1e-6, max_iterations: int | None = None,
                    callback: Callable[..., Any] | None = None,
                    **options: Any) -> SolveResult:
    """Solve ``B = rho * (E0 + F @ B)`` for the reflected exitance ``B``.

    Parameters
    ----------
    F : scipy.sparse matrix (CSR preferred) or array_like, shape (N, N)
        Form factors, dimensionless, >= 0, row sums <= 1.
    rho : array_like, shape (N, K) or (N,)
        Reflectance per patch and band in [0, 1]; 1-D means grey.
    E0 : array_like, shape (N, K) or (N,)
        Direct irradiance per patch and band, lux (lm/m²), >= 0.
    areas : array_like, shape (N,)
        Patch areas, m², > 0.
    method : str
        A key of :data:`METHODS` or ``"auto"`` (see :func:`choose_method`).
    tol : float
        Target relative residual flux (dimensionless, >= 0), default 1e-6.
    max_iterations : int, optional
        Iteration cap in the method's unit (see :attr:`SolveResult.iterations`); default per
        method (10 000 sweeps / CG iterations; progressive 10 000 sweeps of steps).
    callback : callable, optional
        ``callback(iteration, residual, B)`` after each iteration/step (progressive: before
        each step, and also given ``ambient=`` (K,) if it accepts that keyword).  ``B`` is the
        current (N, K) estimate, lm/m² -- do not modify it, and copy it to keep it (krylov
        updates it in place).  ``residual`` is the method's running residual (see
        :attr:`SolveResult.history`).  Returning ``True`` stops the solve (the result then
        reports ``converged`` honestly from its residual).
    **options
        Method-specific keywords: progressive ``batch_size`` (int), ``overshoot`` (bool);
        krylov ``solver`` (``"cg"`` or ``"gmres"``).

    Returns
    -------
    SolveResult
        Always 2-D ``radiosity`` (N, K).

    Raises
    ------
    ValueError
        Unknown method (the message lists the names), bad option, or invalid input (see
        :func:`luxsim.radiosity.prepare_problem`).
    """
    name = str(method).lower()
    if name != "auto" and name not in METHODS:
        raise ValueError(f"unknown radiosity method {method!r}; choose one of "
                         f"{', '.join(['auto', *METHODS])}")
    tol = float(tol)
    if not (tol >= 0.0 and math.isfinite(tol)):
        raise ValueError(f"tol must be finite and >= 0, got {tol}")
    problem = prepare_problem(F, rho, E0, areas)
    if name == "auto":
        name = "hierarchical" if is_operator(problem.F) else choose_method(problem)
    if is_operator(problem.F) and name not in OPERATOR_METHODS:
        raise ValueError(f"method {name!r} needs a form-factor matrix; a hierarchical operator is solved "
                         f"by {' or '.join(OPERATOR_METHODS)}")
    common = {"contraction": problem.contraction, "contraction_rows": problem.contraction_rows}
    if problem.denominator <= 0.0:
        B = np.zeros_like(problem.rho_E0)
        extras = dict(common)
        if name == "progressive":
            extras["ambient"] = np.zeros(problem.n_bands)
        if callback is not None:
            callback(0, 0.0, B)
        return SolveResult(radiosity=B, method=name, iterations=0, matvecs=problem.matvecs,
                           residual=0.0, converged=True, tolerance=tol, history=[0.0],
                           message=f"{name}: no first-bounce flux (rho * E0 = 0): B = 0",
                           error_bound=0.0, extras=extras)
    fn = METHODS[name]
    allowed = {p.name for p in inspect.signature(fn).parameters.values()
               if p.kind is inspect.Parameter.KEYWORD_ONLY}
    unknown = sorted(set(options) - allowed)
    if unknown:
        raise ValueError(f"method {name!r} does not take options {unknown}; "
                         f"it takes {sorted(allowed) or 'none'}")
    out = fn(problem, tol, max_iterations, callback, **options)
    res = float(out.residual)
    return SolveResult(radiosity=out.radiosity, method=name, iterations=int(out.iterations),
                       matvecs=int(problem.matvecs), residual=res,
                       converged=bool(res <= tol), tolerance=tol, history=list(out.history),
                       message=out.message, error_bound=problem.error_bound(res),
                       extras={**common, **out.extras})
