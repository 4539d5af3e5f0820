"""Links between cluster-tree nodes, refined by a BF oracle with a stated error bound.

A link ``(r, s)`` means: every patch of the receiver node ``r`` gathers the irradiance
``F_rs * Bbar_s`` from the source node ``s`` (``Bbar_s`` the area-weighted mean reflected
exitance of ``s``, lm/m²; ``F_rs`` the area-averaged form factor from ``r`` to ``s``).

Form-factor bound (geometric, exact)
------------------------------------
For any point x of ``r`` the form factor (with visibility) to the patches of ``s`` is at most

    F_hi(r, s) = min(1, c_r (R_s / (D - R_r))^2, c_r c_s A_s / (pi d_box^2))

with ``D`` the distance of the bounding-sphere centres, ``R`` their radii (the projected solid
angle of the sphere around ``s``, seen from anywhere in the sphere around ``r``, is at most
``pi (R_s / (D - R_r))^2``; the term is 1 when the spheres overlap), ``A_s`` the area of ``s``
and ``d_box`` the distance between the two bounding boxes (``d >= d_box``).  ``c_r`` bounds
``cos theta`` at the receiver: when all patches of ``r`` share one normal ``n`` (a leaf, or a
piece of a wall), ``cos theta_x = n.(y - x) / |y - x| <= h_r / d_box`` with
``h_r = max_{y in box s} n.y - min_{x in box r} n.x`` (else ``c_r = 1``); ``c_s`` likewise at
the source.  ``h <= 0`` (the other node wholly behind the plane) gives ``F_hi = 0``: such a
pair exchanges no light and is dropped (exact), and so is a pair of nodes that share one
normal (at one end the cosine is <= 0), a flat node with itself included.

Oracle and bound
----------------
The true irradiance a patch ``i`` of ``r`` receives from ``s`` (flat, leaf-level transport)
lies in ``[0, F_hi Bmax_s]``, and so does the link's ``F_rs Bbar_s`` (its ``F_rs`` is clipped
to ``F_hi``), with ``Bmax_s`` the largest reflected exitance of a patch of ``s`` per band.
Hence the link's irradiance error at every patch of ``r`` is at most

    beta_rs = F_hi(r, s) * Bmax_s        (lux, per band).

A link is **accepted** when ``sum_k beta_rs,k <= epsilon * E_ref`` (``E_ref``: the area-mean
irradiance of the scene, lux, summed over bands), else the node with the larger bounding
sphere is split (both when ``r = s``).  Links between two patches are always accepted: they
are the flat solver's own leaf-level entries, computed with luxsim's pair quadrature
(:func:`luxsim.transport.ff_analytic.pair_form_factors`: exact near-field rules for touching
patches, a Gauss rule with one shadow ray per point otherwise) and carry no hierarchical error.
A receiver's irradiance error bound is the sum of ``beta`` over the cluster links of it and of
its ancestors (:meth:`luxsim.hierarchy.operator.HierarchicalOperator.bound`).  Pairs that
cannot exchange light -- a patch with the whole box of the other node behind its plane -- are
dropped (exactly 0).

Cluster-link form factors are Monte Carlo estimates (``samples`` point pairs, both ends on
patches drawn by area, one Embree shadow ray each), clipped to ``F_hi``; their noise is
inside ``beta`` (which holds for any estimate in ``[0, F_hi]``), so it is bounded, not sampled.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh import Patches
from ..raycast import RayCaster
from ..transport.ff_analytic import pair_form_factors
from .tree import ClusterTree

__all__ = ["Links", "form_factor_upper_bound", "refine_links", "cluster_form_factors", "DEFAULT_SAMPLES",
           "DEFAULT_LEAF_POINTS"]

#: Monte Carlo point pairs (shadow rays) per cluster link.
DEFAULT_SAMPLES = 16
#: Quadrature points of a non-touching patch-patch link (one shadow ray each).
DEFAULT_LEAF_POINTS = 4

_PLANE_EPS = 1e-9  # relative tolerance of "behind the plane"
_CHUNK = 1 << 18  # candidate links per vectorised step (bounds memory)


@dataclass
class Links:
    """Accepted links (structure of arrays).

    Attributes
    ----------
    receiver, source : ndarray (L,), int64
        Node ids.
    form_factor : ndarray (L,)
        Estimated area-averaged form factor F_rs (dimensionless).
    upper : ndarray (L,)
        F_hi(r, s), dimensionless; 0 for patch-patch links (no hierarchical error).
    n_rays : int
        Shadow rays cast for them.
    """

    receiver: np.ndarray
    source: np.ndarray
    form_factor: np.ndarray
    upper: np.ndarray
    n_rays: int = 0

    @property
    def n(self) -> int:
        return int(len(self.receiver))

    @staticmethod
    def empty() -> "Links":
        z = np.zeros(0, dtype=np.int64)
        return Links(z, z.copy(), np.zeros(0), np.zeros(0), 0)

    def concat(self, other: "Links") -> "Links":
        return Links(np.concatenate([self.receiver, other.receiver]), np.concatenate([self.source, other.source]),
                     np.concatenate([self.form_factor, other.form_factor]),
                     np.concatenate([self.upper, other.upper]), self.n_rays + other.n_rays)

    def select(self, keep: np.ndarray) -> "Links":
        return Links(self.receiver[keep], self.source[keep], self.form_factor[keep], self.upper[keep], self.n_rays)


def form_factor_upper_bound(tree: ClusterTree, r: np.ndarray, s: np.ndarray) -> np.ndarray:
    """F_hi(r, s) of the module docstring for node pairs (dimensionless, in [0, 1]).

    Parameters
    ----------
    tree : ClusterTree
    r, s : ndarray (L,), int
        Receiver and source nodes.

    Returns
    -------
    ndarray (L,)
    """
    D = np.linalg.norm(tree.centre_m[r] - tree.centre_m[s], axis=1)
    gap = D - tree.radius_m[r]
    Rs = tree.radius_m[s]
    sphere = np.where(gap > Rs, (Rs / np.where(gap > 0, gap, 1.0)) ** 2, 1.0)
    sep = np.maximum(0.0, np.maximum(tree.box_min_m[s] - tree.box_max_m[r], tree.box_min_m[r] - tree.box_max_m[s]))
    d2 = (sep ** 2).sum(axis=1)
    d = np.sqrt(d2)
    c_r = _cos_bound(tree, r, s, d)
    c_s = _cos_bound(tree, s, r, d)
    area = np.where(d2 > 0, tree.area_m2[s] / (np.pi * np.where(d2 > 0, d2, 1.0)), np.inf)
    cc = c_r * c_s
    out = np.minimum(1.0, np.minimum(c_r * sphere, np.where(cc > 0, cc * area, 0.0)))
    # two patch sets sharing one normal never exchange light (cos at one end is <= 0)
    parallel = tree.flat[r] & tree.flat[s] & (np.abs(tree.normal[r] - tree.normal[s]).max(axis=1) < 1e-9)
    return np.where(parallel, 0.0, out)


def _cos_bound(tree: ClusterTree, a: np.ndarray, b: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Bound on cos(theta) at flat node ``a`` towards any point of node ``b`` (1 where ``a`` is not flat;
    0 where ``b`` lies wholly behind ``a``'s plane)."""
    n = tree.normal[a]
    top = np.maximum(n * tree.box_min_m[b], n * tree.box_max_m[b]).sum(axis=1)
    bottom = np.minimum(n * tree.box_min_m[a], n * tree.box_max_m[a]).sum(axis=1)
    h = top - bottom
    c = np.where(d > 0, np.minimum(1.0, np.maximum(h, 0.0) / np.where(d > 0, d, 1.0)), 1.0)
    c = np.where(h <= _PLANE_EPS * np.maximum(1.0, tree.radius_m[a] + tree.radius_m[b]), 0.0, c)
    return np.where(tree.flat[a], c, 1.0)


def _sample_points(tree: ClusterTree, patches: Patches, nodes: np.ndarray, rng: np.random.Generator):
    """One point per entry: a patch of the node drawn by area, a uniform point on it."""
    cum = tree.cum_area_m2
    u = cum[tree.lo[nodes]] + rng.random(len(nodes)) * tree.area_m2[nodes]
    pos = np.clip(np.searchsorted(cum, u, side="right") - 1, tree.lo[nodes], tree.hi[nodes] - 1)
    p = tree.order[pos]
    a = rng.random((len(nodes), 2))
    sa = np.sqrt(a[:, 0])
    bary = np.stack([1.0 - sa, a[:, 1] * sa, sa * (1.0 - a[:, 1])], axis=1)
    x = np.einsum("rc,rcx->rx", bary, patches.corners_m[p])
    return x, patches.normals[p]


def cluster_form_factors(tree: ClusterTree, patches: Patches, caster: RayCaster, r: np.ndarray, s: np.ndarray,
                         samples: int, rng: np.random.Generator) -> tuple[np.ndarray, int]:
    """Monte Carlo area-averaged form factors F_rs with visibility (not yet clipped).

    ``F_rs ~= A_s mean(cos_x cos_y V(x, y) / (pi |x - y|^2))`` over ``samples`` pairs (x on a patch
    of r, y on a patch of s, both drawn by area): an unbiased estimate of the average over r of
    the point-to-s form factor.

    Returns
    -------
    F : ndarray (L,)
    n_rays : int
    """
    L = len(r)
    rr = np.repeat(r, samples)
    ss = np.repeat(s, samples)
    x, nx = _sample_points(tree, patches, rr, rng)
    y, ny = _sample_points(tree, patches, ss, rng)
    d = y - x
    d2 = np.einsum("ij,ij->i", d, d)
    ok = d2 > 0
    inv = np.where(ok, 1.0 / np.where(ok, d2, 1.0), 0.0)
    cx = np.einsum("ij,ij->i", nx, d)
    cy = -np.einsum("ij,ij->i", ny, d)
    g = np.where((cx > 0) & (cy > 0), cx * cy * inv * inv / np.pi, 0.0)
    vis = np.flatnonzero(g > 0)
    if len(vis):
        blocked = caster.occluded(x[vis], y[vis], normals=nx[vis], target_normals=ny[vis])
        g[vis[blocked]] = 0.0
    F = tree.area_m2[s] * g.reshape(L, samples).mean(axis=1) if L else np.zeros(0)
    return F, int(len(vis))


def refine_links(tree: ClusterTree, patches: Patches, caster: RayCaster, r: np.ndarray, s: np.ndarray,
                 bmax_sum: np.ndarray, threshold_lux: float, rng: np.random.Generator,
                 samples: int = DEFAULT_SAMPLES, leaf_points: int = DEFAULT_LEAF_POINTS,
                 eps_m: float = 1e-9) -> tuple[Links, int]:
    """Refine candidate links top-down until each is accepted by the oracle (or dropped).

    One vectorised step per depth of the refinement (a Python loop over levels, never over
    links or patches).

    Parameters
    ----------
    tree, patches, caster
        The hierarchy, its leaves and the Embree scene of ``patches.corners_m[:n_front]``.
    r, s : ndarray, int
        Candidate receiver and source nodes (``[0], [0]`` for a fresh start).
    bmax_sum : ndarray (M,)
        Per node: sum over bands of the largest patch reflected exitance, lm/m².
    threshold_lux : float
        ``epsilon * E_ref``: a link is accepted when ``F_hi * bmax_sum[s] <= threshold_lux``.
    rng : numpy.random.Generator
    samples, leaf_points : int
        Shadow rays per cluster link, quadrature points per non-touching patch link.
    eps_m : float
        Plane tolerance of the exact back-facing cull, m.

    Returns
    -------
    Links
        The accepted links.
    int
        Refinement steps taken.
    """
    out = Links.empty()
    r = np.asarray(r, dtype=np.int64)
    s = np.asarray(s, dtype=np.int64)
    leaf = tree.is_leaf
    steps = 0
    while len(r):
        steps += 1
        nxt_r, nxt_s = [], []
        for c0 in range(0, len(r), _CHUNK):  # bounded memory per step
            cr, cs = r[c0:c0 + _CHUNK], s[c0:c0 + _CHUNK]
            lr, ls = leaf[cr], leaf[cs]
            same = cr == cs
            hi = np.where(same, np.inf, 0.0)
            hi[~same] = form_factor_upper_bound(tree, cr[~same], cs[~same])
            live = ~(same & tree.flat[cr]) & (hi > 0)  # a patch with itself, or F_hi = 0 (behind a plane): no light
            both = lr & ls & live
            # receivers of a cluster link must be flat (one normal: the irradiance pushed to its
            # patches is then the one their orientation receives); sources may be any cluster
            cluster_ok = live & ~same & ~both & tree.flat[cr] & (hi * bmax_sum[cs] <= threshold_lux)
            # accepted patch-patch links: the pair quadrature (leaf-level, no hierarchical error)
            bi = np.flatnonzero(both)
            if len(bi):
                pr, ps = tree.leaf_patch[cr[bi]], tree.leaf_patch[cs[bi]]
                f = pair_form_factors(patches, pr, ps, leaf_points, caster=caster, rng=rng, eps_m=eps_m)
                keep = f > 0
                out = out.concat(Links(cr[bi][keep], cs[bi][keep], f[keep], np.zeros(int(keep.sum())),
                                       int(len(bi)) * leaf_points))
            ci = np.flatnonzero(cluster_ok)
            if len(ci):
                f, n_rays = cluster_form_factors(tree, patches, caster, cr[ci], cs[ci], samples, rng)
                f = np.minimum(f, hi[ci])
                out = out.concat(Links(cr[ci], cs[ci], f, hi[ci], n_rays))
            # split the rest: both children of r = s; else the larger non-leaf node
            sp_ = live & ~both & ~cluster_ok
            si = np.flatnonzero(sp_ & same)
            if len(si):
                a, b = tree.left[cr[si]], tree.right[cr[si]]
                nxt_r += [a, a, b, b]
                nxt_s += [a, b, a, b]
            oi = np.flatnonzero(sp_ & ~same)
            if len(oi):
                orr, oss = cr[oi], cs[oi]
                split_r = ~leaf[orr] & (leaf[oss] | ~tree.flat[orr] | (tree.radius_m[orr] >= tree.radius_m[oss]))
                sr = np.flatnonzero(split_r)
                ss_ = np.flatnonzero(~split_r)
                nxt_r += [tree.left[orr[sr]], tree.right[orr[sr]], orr[ss_], orr[ss_]]
                nxt_s += [oss[sr], oss[sr], tree.left[oss[ss_]], tree.right[oss[ss_]]]
        r = np.concatenate(nxt_r) if nxt_r else np.zeros(0, np.int64)
        s = np.concatenate(nxt_s) if nxt_s else np.zeros(0, np.int64)
    return out, steps
