"""Hierarchical radiosity with clustering (Hanrahan, Salzman & Aupperle 1991; Smits, Arvo & Greenberg 1994).

Instead of the flat (N x N sparse) form-factor matrix, light is transported over *links* between
nodes of a cluster tree whose leaves are the patches (:mod:`.tree`).  Links are refined
top-down from the root-root pair by a BF oracle with a stated error bound (:mod:`.links`), the
solver gathers over them with pull and push (:mod:`.operator`), and the oracle is re-checked
with each solution (``rounds``) so that links whose source turned out bright are refined.

:func:`hierarchical_form_factors` is the pipeline's entry point: it returns a
:class:`luxsim.transport.formfactors.FormFactors` whose ``matrix`` is a
:class:`HierarchicalOperator`; the radiosity method ``"hierarchical"``
(:mod:`luxsim.radiosity`) solves with it.  :meth:`HierarchicalOperator.estimate` (the sum of the
oracle's link errors) and :meth:`HierarchicalOperator.bound` (a rigorous range bound) give each
patch's irradiance error, :func:`reflected_bound` carries either through the inter-reflection
and :func:`sensor_bound` to the sensors (ci95; docs/hierarchical.md).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..mesh import Patches
from ..raycast import RayCaster
from ..transport.ff_analytic import _scene_eps
from ..transport.formfactors import FormFactors
from .links import DEFAULT_LEAF_POINTS, DEFAULT_SAMPLES, Links, form_factor_bounds, link_estimate, refine_links
from .operator import HierarchicalOperator
from .tree import ClusterTree, build_tree

__all__ = ["hierarchical_form_factors", "HierarchicalOperator", "ClusterTree", "build_tree", "Links",
           "form_factor_bounds", "refine_links", "HierarchyInfo", "DEFAULT_EPSILON", "DEFAULT_ROUNDS",
           "ambient_estimate", "estimate_hierarchy_memory"]

#: Oracle tolerance: a cluster link is accepted when its estimated irradiance error is at most
#: this share of the scene's mean irradiance.
DEFAULT_EPSILON = 5e-3
#: Solve / re-check rounds of the oracle after the first refinement.
DEFAULT_ROUNDS = 3
#: Residual tolerance of the intermediate solves that feed the oracle (the final solve uses the
#: preset's tolerance).
ROUND_TOLERANCE = 1e-3

#: Links per patch at oracle tolerance epsilon, an upper estimate: ``LINKS_PER_PATCH_AT_5PCT *
#: (0.05 / epsilon) ** LINKS_EPSILON_EXPONENT``.  Measured on the open-plan office at draft
#: (docs/hierarchical.md, docs/scale.md): 17-20 per patch at 0.05, 61-73 at 0.01, 117-149 at
#: 0.005 (n = 4, 2, 1: small rooms need the most), 242-253 at 0.002; the CIE 171 5.8 cube needs
#: 3-20x fewer.  The estimate gives 25, 88, 151 and 307.
LINKS_PER_PATCH_AT_5PCT = 25.0
LINKS_EPSILON_EXPONENT = 0.78
#: Peak traced memory of the link refinement = a fixed part (its candidate arrays are made in
#: chunks of a fixed size) + bytes per link: fitted to the office's peaks at n = 8 (149 MiB,
#: 240 B per link), rounded up; measured at epsilon 0.005, n = 1 / 2 / 4: 124 / 268 / 456 MiB
#: against 211 / 293 / 586 MiB estimated from the measured links.
HIERARCHY_FIXED_BYTES = 160 << 20
HIERARCHY_BYTES_PER_LINK = 260


def estimate_hierarchy_memory(n_patches: int, epsilon: float = DEFAULT_EPSILON) -> tuple[int, int]:
    """Upper estimate of the links and of the peak memory of :func:`hierarchical_form_factors`.

    Parameters
    ----------
    n_patches : int
        Patches (front and back twins).
    epsilon : float
        Oracle tolerance (share of the mean irradiance), dimensionless.

    Returns
    -------
    bytes : int
        ``HIERARCHY_FIXED_BYTES + HIERARCHY_BYTES_PER_LINK * links``.
    links : int
        ``n_patches * LINKS_PER_PATCH_AT_5PCT * (0.05 / epsilon) ** LINKS_EPSILON_EXPONENT``
        (measured, see the constants).
    """
    per_patch = LINKS_PER_PATCH_AT_5PCT * (0.05 / float(epsilon)) ** LINKS_EPSILON_EXPONENT
    links = int(np.ceil(max(int(n_patches), 0) * per_patch))
    return int(HIERARCHY_FIXED_BYTES + HIERARCHY_BYTES_PER_LINK * links), links


@dataclass
class HierarchyInfo:
    """What the refinement did (for results.json and the benchmark).

    Attributes
    ----------
    epsilon : float
        Oracle tolerance (share of ``reference_irradiance_lux``).
    reference_irradiance_lux : float
        E_ref: area-mean irradiance (bands summed) of the last solution the oracle used, lx.
    n_nodes, n_links, n_cluster_links : int
    rounds : int
        Oracle re-check rounds that refined something.
    steps : list of int
        Refinement depth steps per round.
    n_rays : int
        Shadow rays cast for the links.
    links_per_round : list of int
    """

    epsilon: float
    reference_irradiance_lux: float
    n_nodes: int
    n_links: int
    n_cluster_links: int
    rounds: int
    steps: list = field(default_factory=list)
    n_rays: int = 0
    links_per_round: list = field(default_factory=list)

    def to_dict(self) -> dict:
        return dict(self.__dict__)


def ambient_estimate(rho: np.ndarray, E0: np.ndarray, areas_m2: np.ndarray) -> np.ndarray:
    """Per band, the integrating-sphere estimate of the inter-reflected irradiance, lx.

    ``sum A rho E0 / (A_total (1 - rho_mean))`` (Cohen's ambient term), the oracle's first
    guess of how bright the sources will be.
    """
    A = areas_m2
    rbar = np.clip((A @ rho) / A.sum(), 0.0, 0.99)
    return (A @ (rho * E0)) / A.sum() / (1.0 - rbar)


def _gather_jacobi(op: HierarchicalOperator, rho: np.ndarray, E0: np.ndarray, areas: np.ndarray,
                   tol: float, max_iterations: int = 2000) -> np.ndarray:
    """A quick Jacobi solve over the links (the oracle's intermediate solutions), lm/m²."""
    B = rho * E0
    den = float((areas @ (rho * E0)).sum())
    if den <= 0:
        return B
    for _ in range(max_iterations):  # iterations, not patches
        Y = rho * (E0 + op @ B)
        res = float((areas @ np.abs(Y - B)).sum()) / den
        B = Y
        if res <= tol:
            break
    return B


def hierarchical_form_factors(patches: Patches, caster: RayCaster, rho: np.ndarray, E0: np.ndarray,
                              rng: np.random.Generator, epsilon: float = DEFAULT_EPSILON,
                              rounds: int = DEFAULT_ROUNDS, samples: int = DEFAULT_SAMPLES,
                              leaf_points: int = DEFAULT_LEAF_POINTS, closed: bool = False,
                              progress=None) -> tuple[FormFactors, HierarchyInfo]:
    """Cluster tree + oracle-refined links for a patch set, as a :class:`FormFactors`.

    Parameters
    ----------
    patches : Patches
    caster : RayCaster
        Built from ``patches.corners_m[:patches.n_front]``.
    rho : ndarray (N, K)
        Reflectance per patch and band (the scene's; other reflectances may be solved with the
        same links -- the error is recomputed from each solution).
    E0 : ndarray (N, K)
        Direct irradiance per patch and band, lx.
    rng : numpy.random.Generator
        Shadow-ray and link-sample stream.
    epsilon : float
        Oracle tolerance, a share of the mean irradiance (> 0).
    rounds : int
        Solve / re-check rounds after the first refinement.
    samples, leaf_points : int
        Shadow rays per cluster link; quadrature points per non-touching patch-patch link.
    closed : bool
        The scene is closed: the operator is balanced to unit row sums, reciprocity kept
        (:class:`HierarchicalOperator`).
    progress : callable(fraction), optional

    Returns
    -------
    FormFactors
        ``matrix`` a :class:`HierarchicalOperator`; ``nnz`` its number of links.
    HierarchyInfo
    """
    rho = np.asarray(rho, dtype=np.float64).reshape(patches.n, -1)
    E0 = np.asarray(E0, dtype=np.float64).reshape(patches.n, -1)
    if not (epsilon > 0 and np.isfinite(epsilon)):
        raise ValueError(f"hierarchy epsilon must be finite and > 0, got {epsilon}")
    A = patches.areas_m2
    tree = build_tree(patches)
    eps_m = _scene_eps(patches)
    amb = ambient_estimate(rho, E0, A)
    B = rho * (E0 + amb[None, :])
    E_ref = float((A @ (E0 + amb[None, :])).sum() / A.sum())
    if E_ref <= 0:
        E_ref = 1.0
    thr = epsilon * E_ref
    links, steps0 = refine_links(tree, patches, caster, np.array([0]), np.array([0]), tree.node_max(B).sum(axis=1),
                                 tree.node_min(B).sum(axis=1), tree.node_mean(B).sum(axis=1),
                                 np.full(tree.n_nodes, float((A @ B).sum() / A.sum()) if closed else 0.0), thr, rng,
                                 samples, leaf_points, eps_m)
    steps, per_round, n_refined = [steps0], [links.n], 0
    op = HierarchicalOperator(tree, links, closed)
    for rnd in range(int(rounds)):  # a few oracle rounds
        if progress is not None:
            progress((rnd + 1) / (rounds + 1))
        B = _gather_jacobi(op, rho, E0, A, ROUND_TOLERANCE)
        E = E0 + op @ B
        E_ref = max(float((A @ E).sum() / A.sum()), 1e-300)
        thr = epsilon * E_ref
        bmax = tree.node_max(B).sum(axis=1)
        bmin = tree.node_min(B).sum(axis=1)
        bmean = tree.node_mean(B).sum(axis=1)
        src = links.source
        level = op.level(B).sum(axis=1)
        est = link_estimate(links.form_factor, links.variation, links.partial, links.upper, bmean[src], bmax[src],
                            bmin[src], level[links.receiver])
        fail = links.is_cluster & (est > thr)
        if not fail.any():
            break
        M = tree.n_nodes  # a failing link re-refines its pair: both directions go
        key = links.receiver * M + links.source
        fail |= np.isin(key, (links.source * M + links.receiver)[fail])
        pair = fail & (links.receiver < links.source)
        n_refined += 1
        new, st = refine_links(tree, patches, caster, links.receiver[pair], links.source[pair], bmax, bmin, bmean, level,
                               thr,
                               rng, samples, leaf_points, eps_m)
        kept = links.select(~fail)
        kept.n_rays = links.n_rays
        links = kept.concat(new)
        steps.append(st)
        per_round.append(links.n)
        op = HierarchicalOperator(tree, links, closed)
    row = op @ np.ones(patches.n)
    escape = float(np.clip(A @ (1.0 - row), 0.0, None) / A.sum()) if patches.n else 0.0
    ff = FormFactors(matrix=op, raw_row_sums=row, rays_per_patch=int(samples), n_rays=int(links.n_rays),
                     escape_fraction=escape, method="hierarchical", memory_bytes=op.memory_bytes, closed=closed)
    info = HierarchyInfo(epsilon=float(epsilon), reference_irradiance_lux=E_ref, n_nodes=tree.n_nodes,
                         n_links=links.n, n_cluster_links=op.n_cluster_links, rounds=n_refined, steps=steps,
                         n_rays=int(links.n_rays), links_per_round=per_round)
    return ff, info


def reflected_bound(op: HierarchicalOperator, rho: np.ndarray, radiosity: np.ndarray, areas_m2: np.ndarray,
                    tol: float = 1e-6, kind: str = "oracle") -> tuple[np.ndarray, np.ndarray]:
    """The links' error bound at every patch, carried through the inter-reflection.

    With ``B_h`` the hierarchical solution and ``B*`` the leaf-level (flat, exact-form-factor)
    one, ``B_h - B* = (I - rho F*)^-1 rho (F_h - F*) B_h`` exactly, and
    ``|(F_h - F*) B_h| <= beta`` patch by patch: ``beta`` the sum of the oracle's link errors
    (``kind="oracle"``, :meth:`HierarchicalOperator.estimate`, first order) or the rigorous
    range bound (``kind="range"``, :meth:`HierarchicalOperator.bound`).  The positive operator
    ``(I - rho F*)^-1`` is applied as ``(I - rho F_h)^-1`` (one more solve over the links with
    ``beta`` as the source): exact to first order in the bound.

    Parameters
    ----------
    op : HierarchicalOperator
    rho : ndarray (N, K)
    radiosity : ndarray (N, K)
        The hierarchical solution B_h, lm/m².
    areas_m2 : ndarray (N,)
    tol : float
        Residual tolerance of the bound's solve.

    Returns
    -------
    dB : ndarray (N, K)
        Bound on ``|B_h - B*|``, lm/m².
    dE : ndarray (N, K)
        Bound on the error of the patches' incident irradiance ``E0 + F_h B_h``, lx.
    """
    from ..radiosity import solve_radiosity

    if kind not in ("oracle", "range"):
        raise ValueError(f"kind must be 'oracle' or 'range', got {kind!r}")
    beta = op.estimate(radiosity) if kind == "oracle" else op.bound(radiosity)
    if not beta.any():
        z = np.zeros_like(beta)
        return z, z
    dB = solve_radiosity(op, rho, beta, areas_m2, method="hierarchical", tol=tol).radiosity
    return dB, beta + op @ dB


def sensor_bound(op: HierarchicalOperator, rho: np.ndarray, radiosity: np.ndarray, areas_m2: np.ndarray,
                 gather_hits: np.ndarray, tol: float = 1e-6) -> np.ndarray:
    """The links' error bound at the sensors (their final gather of :func:`reflected_bound` with the
    oracle's link errors), lx (S,)."""
    from ..gather import gather_from_hits

    dB, _ = reflected_bound(op, rho, radiosity, areas_m2, tol)
    return gather_from_hits(gather_hits, dB).illuminance_lux.sum(axis=1)


def hierarchy_for_scene(patches: Patches, caster: RayCaster, setup, patch_direct_lux: np.ndarray, closed: bool,
                        rng: np.random.Generator, epsilon: float = DEFAULT_EPSILON,
                        progress=None) -> tuple[FormFactors, HierarchyInfo]:
    """:func:`hierarchical_form_factors` for the pipeline: the scene's band reflectances and its
    direct light (luminaires at their stated flux) feed the oracle.

    Parameters
    ----------
    patches, caster
    setup : luxsim.spectral.SpectralSetup
    patch_direct_lux : ndarray (N, n_luminaires)
    closed : bool
    rng : numpy.random.Generator
    epsilon : float

    Returns
    -------
    FormFactors, HierarchyInfo
    """
    rho = setup.material_rho[patches.material_index]
    if patch_direct_lux.shape[1]:
        E0 = patch_direct_lux @ setup.luminaire_fractions
    else:
        E0 = np.zeros((patches.n, setup.K))
    return hierarchical_form_factors(patches, caster, rho, E0, rng, epsilon=epsilon, closed=closed,
                                     progress=progress)


__all__ += ["reflected_bound", "sensor_bound", "hierarchy_for_scene"]
