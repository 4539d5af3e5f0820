"""Links between cluster-tree nodes, refined by a BF oracle with a stated error bound.

A link ``(r, s)`` means: every patch of the receiver node ``r`` gathers the irradiance
``F_rs * Bbar_s`` from the source node ``s`` (``Bbar_s`` the area-weighted mean reflected
exitance of ``s``, lm/m²; ``F_rs`` the area-averaged form factor from ``r`` to ``s``).

Form-factor bounds (geometric)
------------------------------
For every point x of ``r`` the unoccluded form factor to the patches of ``s`` lies in
``[F_lo, F_hi]``:

    F_hi = min(1, c_r (R_s / (D - R_r))^2, c_r c_s A_s / (pi d_lo^2))
    F_lo = k_r k_s A_s / (pi d_hi^2)            (both nodes flat, s wholly in front of r and
                                                 r wholly in front of s; else 0)

``D`` is the distance of the bounding-sphere centres, ``R`` their radii (the projected solid
angle of the sphere around ``s`` seen from anywhere in the sphere around ``r`` is at most
``pi (R_s / (D - R_r))^2``), ``A_s`` the area of ``s``, ``d_lo`` / ``d_hi`` the smallest /
largest distance between the two bounding boxes.  A node is *flat* when all its patches share
one normal ``n`` (a leaf, a piece of a wall); then ``cos theta_x = n.(y - x) / |y - x|`` and the
height ``n.(y - x)`` ranges over ``[h_min, h_max]`` (extremes of a linear function over the two
boxes): ``c = h_max / d_lo`` and ``k = h_min / d_hi`` (``c = 1``, ``k = 0`` for a node that is not
flat).  ``h_max <= 0`` (the other node wholly behind the plane) gives ``F_hi = 0``, as does a pair
of nodes that share one normal (a flat node with itself included): no light, dropped (exact).

Visibility and the link's range
-------------------------------
A cluster link's ``F_rs`` is a Monte Carlo estimate over ``samples`` point pairs (both ends on
patches drawn by area, stratified), one Embree shadow ray each.  As for luxsim's direct light,
visibility is *decided* where all its rays agree: every ray clear -- the unoccluded bounds hold,
and the estimate is clipped into ``[F_lo, F_hi]``; every ray blocked -- the link carries nothing
(``F = 0``).  Where they disagree the range is ``[0, F_hi]``.  With ``[lo, hi]`` the link's range
and ``Bmin_s``, ``Bmax_s`` the smallest and largest patch exitance of ``s`` (per band), the true
(leaf-level) irradiance a patch of ``r`` receives from ``s`` and the link's ``F_rs Bbar_s`` both
lie in ``[lo Bmin_s, hi Bmax_s]``: a rigorous *range bound* (summed over a patch's links by
:meth:`luxsim.hierarchy.operator.HierarchicalOperator.bound`).  It is loose (the 1/d^4 kernel's
extremes over two boxes are far apart: 3-30x the link's value), so it is reported and tested,
but it does not steer the refinement.

The oracle
----------
A link's error is *estimated* by :func:`link_estimate`: ``F * variation * (|Bbar_s - c| +
spread_s)`` where visibility was decided (``variation = VARIATION (R_r + R_s) / D``, first order
in the pair's size over its distance; ``c`` the receiver's mean incoming exitance in a closed
scene, else 0), ``hi * max(Bmax_s - c, c - Bmin_s)`` where it was not.  The pair ``(r, s)`` is
**accepted** (two links, ``(r, s)`` and ``(s, r)``, from one reciprocal estimate) when both
directions' estimate, bands summed, is at most ``epsilon * E_ref`` (``E_ref``: the area-mean
irradiance of the scene, lux, bands summed) and both nodes are flat; else the larger node is
split (a non-flat one first; a node paired with itself gives its halves' three pairs).  Pairs
of two patches are always accepted: they are the flat solver's own leaf-level entries,
computed with luxsim's pair quadrature (:func:`luxsim.transport.ff_analytic.pair_form_factors`:
exact near-field rules for touching patches, a Gauss rule with one shadow ray per point
otherwise) and carry no hierarchical error.  A patch's stated error is the sum of the estimates
over the links of it and of its ancestors
(:meth:`luxsim.hierarchy.operator.HierarchicalOperator.estimate`).  What neither covers:
visibility decided by rays that all agree but are wrong (a sampled decision, as in the direct
light), and the leaf-level pairs' own quadrature and shadow-ray error.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh import Patches
from ..raycast import RayCaster
from ..transport.ff_analytic import pair_form_factors
from .tree import ClusterTree

__all__ = ["Links", "form_factor_bounds", "refine_links", "link_estimate", "VARIATION", "cluster_form_factors", "DEFAULT_SAMPLES",
           "DEFAULT_LEAF_POINTS"]

#: Monte Carlo point pairs (shadow rays) per cluster link.
DEFAULT_SAMPLES = 16
#: Quadrature points of a non-touching patch-patch link (one shadow ray each).
DEFAULT_LEAF_POINTS = 4

#: Constant of the first-order variation estimate ``VARIATION (R_r + R_s) / D`` of a link's form
#: factor over its two nodes (the kernel falls as d^-2 and each cosine changes with the
#: direction: 4 is twice the distance term alone).
VARIATION = 4.0
_PLANE_EPS = 1e-9  # relative tolerance of "behind the plane"
_CHUNK = 1 << 16  # candidate links per vectorised step (bounds memory)


@dataclass
class Links:
    """Accepted links (structure of arrays).

    Attributes
    ----------
    receiver, source : ndarray (L,), int64
        Node ids.
    form_factor : ndarray (L,)
        Estimated area-averaged form factor F_rs (dimensionless).
    lower, upper : ndarray (L,)
        The link's range ``[lo, hi]`` of the point-to-source form factor over the receiver (module
        docstring), dimensionless; ``lo = hi = F`` for patch-patch links.
    variation : ndarray (L,)
        ``VARIATION (R_r + R_s) / D``: the first-order relative variation of the point-to-node
        form factor over the pair (0 for patch-patch links), dimensionless.
    partial : ndarray (L,), bool
        The link's shadow rays disagreed (visibility not decided).
    n_rays : int
        Shadow rays cast for them.
    """

    receiver: np.ndarray
    source: np.ndarray
    form_factor: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    variation: np.ndarray
    partial: np.ndarray
    n_rays: int = 0

    @property
    def n(self) -> int:
        return int(len(self.receiver))

    @staticmethod
    def empty() -> "Links":
        z = np.zeros(0, dtype=np.int64)
        return Links(z, z.copy(), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0), np.zeros(0, bool), 0)

    def concat(self, other: "Links") -> "Links":
        return Links(*(np.concatenate([getattr(self, f), getattr(other, f)])
                       for f in ("receiver", "source", "form_factor", "lower", "upper", "variation", "partial")),
                     self.n_rays + other.n_rays)

    @staticmethod
    def join(parts: list) -> "Links":
        """One Links from many (one copy)."""
        return Links(*(np.concatenate([getattr(p, f) for p in parts])
                       for f in ("receiver", "source", "form_factor", "lower", "upper", "variation", "partial")),
                     sum(p.n_rays for p in parts))

    def select(self, keep: np.ndarray) -> "Links":
        return Links(self.receiver[keep], self.source[keep], self.form_factor[keep], self.lower[keep],
                     self.upper[keep], self.variation[keep], self.partial[keep], self.n_rays)

    @property
    def is_cluster(self) -> np.ndarray:
        """(L,) bool: links that carry a hierarchical error (``hi > lo``)."""
        return self.upper > self.lower


def _heights(tree: ClusterTree, a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Range [h_min, h_max] of n_a.(y - x) over x in box a, y in box b (n_a: a's normal)."""
    n = tree.normal[a]
    lo_b, hi_b, lo_a, hi_a = tree.box_min_m[b], tree.box_max_m[b], tree.box_min_m[a], tree.box_max_m[a]
    top = np.maximum(n * lo_b, n * hi_b).sum(axis=1) - np.minimum(n * lo_a, n * hi_a).sum(axis=1)
    bottom = np.minimum(n * lo_b, n * hi_b).sum(axis=1) - np.maximum(n * lo_a, n * hi_a).sum(axis=1)
    return bottom, top


def form_factor_bounds(tree: ClusterTree, r: np.ndarray, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(F_lo, F_hi)`` of the module docstring for node pairs (dimensionless, in [0, 1]).

    Parameters
    ----------
    tree : ClusterTree
    r, s : ndarray (L,), int
        Receiver and source nodes.

    Returns
    -------
    F_lo, F_hi : ndarray (L,)
    """
    D = np.linalg.norm(tree.centre_m[r] - tree.centre_m[s], axis=1)
    gap = D - tree.radius_m[r]
    Rs = tree.radius_m[s]
    sphere = np.where(gap > Rs, (Rs / np.where(gap > 0, gap, 1.0)) ** 2, 1.0)
    bl_r, bh_r, bl_s, bh_s = tree.box_min_m[r], tree.box_max_m[r], tree.box_min_m[s], tree.box_max_m[s]
    d_lo = np.sqrt((np.maximum(0.0, np.maximum(bl_s - bh_r, bl_r - bh_s)) ** 2).sum(axis=1))
    d_hi = np.sqrt((np.maximum(bh_s - bl_r, bh_r - bl_s) ** 2).sum(axis=1))
    scale = np.maximum(1.0, tree.radius_m[r] + tree.radius_m[s] + D)
    hmin_r, hmax_r = _heights(tree, r, s)
    hmin_s, hmax_s = _heights(tree, s, r)
    pos = d_lo > 0
    dl = np.where(pos, d_lo, 1.0)
    c_r = np.where(tree.flat[r], np.where(pos, np.clip(hmax_r / dl, 0.0, 1.0), 1.0), 1.0)
    c_s = np.where(tree.flat[s], np.where(pos, np.clip(hmax_s / dl, 0.0, 1.0), 1.0), 1.0)
    behind = (tree.flat[r] & (hmax_r <= _PLANE_EPS * scale)) | (tree.flat[s] & (hmax_s <= _PLANE_EPS * scale))
    parallel = tree.flat[r] & tree.flat[s] & (np.abs(tree.normal[r] - tree.normal[s]).max(axis=1) < 1e-9)
    cc = c_r * c_s
    area = np.where(pos & (cc > 0), cc * tree.area_m2[s] / (np.pi * dl ** 2), np.where(cc > 0, np.inf, 0.0))
    hi = np.minimum(1.0, np.minimum(c_r * sphere, area))
    hi = np.where(behind | parallel, 0.0, hi)
    both_front = tree.flat[r] & tree.flat[s] & (hmin_r > 0) & (hmin_s > 0)
    dh = np.where(d_hi > 0, d_hi, 1.0)
    lo = np.where(both_front, (hmin_r / dh) * (hmin_s / dh) * tree.area_m2[s] / (np.pi * dh ** 2), 0.0)
    return np.minimum(lo, hi), hi


def _sample_points(tree: ClusterTree, patches: Patches, nodes: np.ndarray, samples: int, rng: np.random.Generator):
    """``samples`` points per node: patches drawn by area, stratified along the node's (Morton)
    order -- sample k falls in the k-th ``1/samples`` of its cumulative area, the strata
    shuffled per node -- and a uniform point on each."""
    cum = tree.cum_area_m2
    L = len(nodes)
    strata = rng.permuted(np.tile(np.arange(samples), (L, 1)), axis=1).ravel()
    nodes = np.repeat(nodes, samples)
    frac = (strata + rng.random(len(nodes))) / samples
    u = cum[tree.lo[nodes]] + frac * tree.area_m2[nodes]
    pos = np.clip(np.searchsorted(cum, u, side="right") - 1, tree.lo[nodes], tree.hi[nodes] - 1)
    p = tree.order[pos]
    a = rng.random((len(nodes), 2))
    sa = np.sqrt(a[:, 0])
    bary = np.stack([1.0 - sa, a[:, 1] * sa, sa * (1.0 - a[:, 1])], axis=1)
    x = np.einsum("rc,rcx->rx", bary, patches.corners_m[p])
    return x, patches.normals[p]


def cluster_form_factors(tree: ClusterTree, patches: Patches, caster: RayCaster, r: np.ndarray, s: np.ndarray,
                         samples: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
    """Monte Carlo area-averaged form factors F_rs with visibility (not yet clipped).

    ``F_rs ~= A_s mean(cos_x cos_y V(x, y) / (pi |x - y|^2))`` over ``samples`` pairs (x on a patch
    of r, y on a patch of s, both drawn by area, stratified along each node's order and paired by
    independent shuffles): an unbiased estimate of the average over r of the point-to-s form
    factor.  A shadow ray is cast for every pair with a positive kernel.

    Returns
    -------
    F : ndarray (L,)
    n_cast, n_blocked : ndarray (L,), int
        Shadow rays cast and blocked per link.
    n_rays : int
    """
    L = len(r)
    x, nx = _sample_points(tree, patches, r, samples, rng)
    y, ny = _sample_points(tree, patches, s, samples, rng)
    d = y - x
    d2 = np.einsum("ij,ij->i", d, d)
    ok = d2 > 0
    inv = np.where(ok, 1.0 / np.where(ok, d2, 1.0), 0.0)
    cx = np.einsum("ij,ij->i", nx, d)
    cy = -np.einsum("ij,ij->i", ny, d)
    g = np.where((cx > 0) & (cy > 0), cx * cy * inv * inv / np.pi, 0.0)
    vis = np.flatnonzero(g > 0)
    blocked = np.zeros(len(g), bool)
    if len(vis):
        blocked[vis] = caster.occluded(x[vis], y[vis], normals=nx[vis], target_normals=ny[vis])
    cast = np.zeros(len(g), bool)
    cast[vis] = True
    g[blocked] = 0.0
    F = tree.area_m2[s] * g.reshape(L, samples).mean(axis=1) if L else np.zeros(0)
    return (F, cast.reshape(L, samples).sum(axis=1), blocked.reshape(L, samples).sum(axis=1), int(len(vis)))


def link_estimate(F: np.ndarray, variation: np.ndarray, partial, upper: np.ndarray, bmean: np.ndarray,
                  bmax: np.ndarray, bmin: np.ndarray, level: np.ndarray | float = 0.0) -> np.ndarray:
    """The oracle: estimated irradiance error of links at their receivers' patches, lux.

    A link gives a patch i of r ``F_rs Bbar_s`` for the true ``sum_j F_ij B_j``.  For any level
    ``c`` the difference is ``(F_is - F_rs)(Bbar_s - c) + sum_j (F_ij - F_is A_j / A_s)(B_j - Bbar_s)
    + c (F_is - F_rs)``; the last term sums to 0 over a patch's links in a closed scene (the
    true and the balanced hierarchical rows both sum to 1, and a patch's links partition the
    scene), so there ``c`` is the receiver's mean incoming exitance and elsewhere ``c = 0``.
    Where visibility was decided the form factor varies over the pair by ``F variation`` to
    first order in its size over its distance, so the estimate is

        F * variation * (|Bbar_s - c| + max(Bmax_s - Bbar_s, Bbar_s - Bmin_s));

    where the shadow rays disagreed the visible part is unknown (``|F_is - F_rs| <= upper``):

        upper * max(Bmax_s - c, c - Bmin_s).

    Parameters
    ----------
    F, variation, upper : ndarray (L,)
        Link form factor, relative variation, F_hi (dimensionless).
    partial : ndarray (L,) of bool, or bool
    bmean, bmax, bmin : ndarray (L,) or (L, K)
        The source's mean, largest and smallest patch exitance, lm/m².
    level : ndarray like ``bmean``, or float
        ``c``, lm/m² (0 in an open scene).

    Returns
    -------
    ndarray, like ``bmean``
    """
    ex = lambda a: a[:, None] if np.ndim(bmean) == 2 else a  # noqa: E731
    spread = np.maximum(bmax - bmean, bmean - bmin)
    decided = ex(F * variation) * (np.abs(bmean - level) + spread)
    undecided = ex(upper) * np.maximum(bmax - level, level - bmin)
    return np.where(ex(np.broadcast_to(partial, np.shape(F))), undecided, decided)


def _centre_factor(tree: ClusterTree, r: np.ndarray, s: np.ndarray, upper: np.ndarray) -> np.ndarray:
    """Unoccluded centroid-to-centroid form factor ``A_s cos_r cos_s / (pi D^2)`` of flat nodes, <= ``upper``
    (the one-point (midpoint) rule of the pair: its error is of second order in size / distance)."""
    d = tree.centroid_m[s] - tree.centroid_m[r]
    D2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-300)
    cr = np.clip(np.einsum("ij,ij->i", tree.normal[r], d), 0.0, None)
    cs = np.clip(-np.einsum("ij,ij->i", tree.normal[s], d), 0.0, None)
    return np.minimum(tree.area_m2[s] * cr * cs / (np.pi * D2 * D2), upper)


def refine_links(tree: ClusterTree, patches: Patches, caster: RayCaster, r: np.ndarray, s: np.ndarray,
                 bmax_sum: np.ndarray, bmin_sum: np.ndarray, bmean_sum: np.ndarray, level_sum: np.ndarray,
                 threshold_lux: float, rng: np.random.Generator,
                 samples: int = DEFAULT_SAMPLES, leaf_points: int = DEFAULT_LEAF_POINTS,
                 eps_m: float = 1e-9) -> tuple[Links, int]:
    """Refine candidate node pairs top-down until each is accepted by the oracle (or dropped).

    Pairs are unordered: an accepted pair gives the two links ``(r, s)`` and ``(s, r)`` from one
    estimate of ``A_r F_rs = A_s F_sr`` (reciprocal by construction), accepted when the oracle
    holds both ways and both nodes are flat; otherwise the larger node is split (a non-flat one
    first; both halves of a node paired with itself give three pairs).  One vectorised step per
    depth (a Python loop over levels, never over links or patches).

    Parameters
    ----------
    tree, patches, caster
        The hierarchy, its leaves and the Embree scene of ``patches.corners_m[:n_front]``.
    r, s : ndarray, int
        Candidate node pairs (``[0], [0]`` for a fresh start).
    bmax_sum, bmin_sum, bmean_sum : ndarray (M,)
        Per node: sum over bands of the largest / smallest / area-mean patch reflected
        exitance, lm/m².
    level_sum : ndarray (M,)
        Per node: the level ``c`` of :func:`link_estimate` (bands summed), lm/m².
    threshold_lux : float
        ``epsilon * E_ref``: a link is accepted when its error estimate (:func:`link_estimate`)
        is at most this, both ways.
    rng : numpy.random.Generator
    samples, leaf_points : int
        Shadow rays per cluster pair, quadrature points per non-touching patch pair.
    eps_m : float
        Plane tolerance of the pair quadrature, m.

    Returns
    -------
    Links
        The accepted links (both directions of every pair).
    int
        Refinement steps taken.
    """
    parts = [Links.empty()]
    r = np.asarray(r, dtype=np.int64)
    s = np.asarray(s, dtype=np.int64)
    leaf, flat, A = tree.is_leaf, tree.flat, tree.area_m2
    steps = 0
    while len(r):
        steps += 1
        nxt_r, nxt_s = [], []
        for c0 in range(0, len(r), _CHUNK):  # bounded memory per step
            cr, cs = r[c0:c0 + _CHUNK], s[c0:c0 + _CHUNK]
            same = cr == cs
            lo1, hi1, lo2, hi2 = (np.zeros(len(cr)) for _ in range(4))
            d = ~same
            lo1[d], hi1[d] = form_factor_bounds(tree, cr[d], cs[d])  # r receiving from s
            lo2[d], hi2[d] = form_factor_bounds(tree, cs[d], cr[d])  # s receiving from r
            live = (same & ~flat[cr]) | (d & (hi1 > 0) & (hi2 > 0))  # else no light (exact)
            both = leaf[cr] & leaf[cs] & d & live

            var = np.zeros(len(cr))
            var[d] = VARIATION * (tree.radius_m[cr[d]] + tree.radius_m[cs[d]]) / np.maximum(
                np.linalg.norm(tree.centre_m[cr[d]] - tree.centre_m[cs[d]], axis=1), 1e-300)

            def beta(f1, i, partial, h1, h2):  # the oracle both ways (f1 = F_rs; F_sr = f1 A_r / A_s)
                f2 = f1 * A[cr[i]] / A[cs[i]]
                e1 = link_estimate(f1, var[i], partial, h1, bmean_sum[cs[i]], bmax_sum[cs[i]], bmin_sum[cs[i]],
                                   level_sum[cr[i]])
                e2 = link_estimate(f2, var[i], partial, h2, bmean_sum[cr[i]], bmax_sum[cr[i]], bmin_sum[cr[i]],
                                   level_sum[cs[i]])
                return np.maximum(e1, e2)

            idx = np.arange(len(cr))
            cand = live & d & ~both & flat[cr] & flat[cs]
            ic = idx[cand]  # before casting rays: the centre-to-centre factor as F_rs, visibility assumed
            cand[cand] = beta(_centre_factor(tree, cr[ic], cs[ic], hi1[ic]), ic, False, hi1[ic], hi2[ic]) <= threshold_lux
            accept = np.zeros(len(cr), bool)
            bi = np.flatnonzero(both)
            if len(bi):  # patch-patch: the pair quadrature (leaf level, no hierarchical error)
                pr, ps = tree.leaf_patch[cr[bi]], tree.leaf_patch[cs[bi]]
                f = pair_form_factors(patches, pr, ps, leaf_points, caster=caster, rng=rng, eps_m=eps_m)
                keep = f > 0
                a_, b_ = cr[bi][keep], cs[bi][keep]
                f1 = f[keep]
                f2 = f1 * A[a_] / A[b_]
                n2 = 2 * len(a_)
                parts.append(Links(np.concatenate([a_, b_]), np.concatenate([b_, a_]), np.concatenate([f1, f2]),
                                       np.concatenate([f1, f2]), np.concatenate([f1, f2]), np.zeros(n2),
                                       np.zeros(n2, bool), int(len(bi)) * leaf_points))
            ci = np.flatnonzero(cand)
            if len(ci):
                f, n_cast, n_blk, n_rays = cluster_form_factors(tree, patches, caster, cr[ci], cs[ci], samples, rng)
                clear = n_blk == 0
                dark = (n_blk == n_cast) & (n_cast > 0)
                part = ~clear & ~dark
                l1 = np.where(clear, lo1[ci], 0.0)
                h1 = np.where(dark, 0.0, hi1[ci])
                l2 = np.where(clear, lo2[ci], 0.0)
                h2 = np.where(dark, 0.0, hi2[ci])
                f = np.clip(f, l1, h1)
                ok = beta(f, ci, part, h1, h2) <= threshold_lux
                ai = ci[ok]
                accept[ai] = True
                T = f[ok] * A[cr[ai]]  # A_r F_rs = A_s F_sr, m²
                T = np.clip(T, np.maximum(l1[ok] * A[cr[ai]], l2[ok] * A[cs[ai]]),
                            np.minimum(h1[ok] * A[cr[ai]], h2[ok] * A[cs[ai]]))
                keep = T > 0
                a_, b_, T = cr[ai][keep], cs[ai][keep], T[keep]
                vv = var[ai][keep]
                pp = part[ok][keep]
                parts.append(Links(np.concatenate([a_, b_]), np.concatenate([b_, a_]),
                                       np.concatenate([T / A[a_], T / A[b_]]),
                                       np.concatenate([l1[ok][keep], l2[ok][keep]]),
                                       np.concatenate([h1[ok][keep], h2[ok][keep]]), np.concatenate([vv, vv]),
                                       np.concatenate([pp, pp]), n_rays))
            # split the rest: the halves of a node paired with itself; else the larger node
            sp_ = live & ~both & ~accept
            si = np.flatnonzero(sp_ & same)
            if len(si):
                a, b = tree.left[cr[si]], tree.right[cr[si]]
                nxt_r += [a, a, b]
                nxt_s += [a, b, b]
            oi = np.flatnonzero(sp_ & d)
            if len(oi):
                orr, oss = cr[oi], cs[oi]
                bigger_r = tree.radius_m[orr] >= tree.radius_m[oss]
                pref_r = np.where(flat[orr] == flat[oss], bigger_r, ~flat[orr])
                split_r = ~leaf[orr] & (leaf[oss] | pref_r)
                sr = np.flatnonzero(split_r)
                ss_ = np.flatnonzero(~split_r)
                nxt_r += [tree.left[orr[sr]], tree.right[orr[sr]], orr[ss_], orr[ss_]]
                nxt_s += [oss[sr], oss[sr], tree.left[oss[ss_]], tree.right[oss[ss_]]]
        r = np.concatenate(nxt_r) if nxt_r else np.zeros(0, np.int64)
        s = np.concatenate(nxt_s) if nxt_s else np.zeros(0, np.int64)
    return Links.join(parts), steps
