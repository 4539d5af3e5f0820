"""The ``hierarchical`` method: Jacobi gathering over the links of a hierarchical operator.

With ``F`` a :class:`luxsim.hierarchy.HierarchicalOperator` each iteration is one gather over the
links with pull and push (``rho * (E0 + F_h @ B)``), so its cost and memory are linear in the
number of links, not in the flat matrix's non-zeros.  The stopping rule is the flat solvers'
(relative residual flux of the *hierarchical* system, from scratch); the error of the
hierarchical transport itself is bounded separately (:mod:`luxsim.hierarchy.links`).  Given a
plain matrix it is Jacobi.
"""

from __future__ import annotations

from ._common import Callback, RadiosityProblem, SolveOutcome
from .iterative import jacobi

__all__ = ["hierarchical"]


def hierarchical(problem: RadiosityProblem, tol: float, max_iterations: int | None = None,
                 callback: Callback | None = None) -> SolveOutcome:
    """Jacobi gather over links (see the module docstring); parameters as :func:`jacobi`."""
    out = jacobi(problem, tol, max_iterations, callback)
    out.message = out.message.replace("Jacobi", "hierarchical (Jacobi gather over links)", 1)
    out.extras["links"] = int(getattr(problem.F, "nnz", 0))
    return out
