"""A cluster hierarchy over the existing patches: a binary tree on Morton-ordered centroids.

The leaves are the patches themselves (nothing is re-meshed).  Patches are grouped by the
signed axis nearest their normal and, within a group, sorted along a Morton (Z-order) curve of
their centroids (:func:`patch_order`); every node covers a contiguous range
``[lo, hi)`` of that order, and an internal node's children split its range in halves.
Ranges make the two tree traversals of the solver prefix sums (pull: area-weighted mean
radiosity of every node; push: irradiance inherited by every leaf from its ancestors), so
they cost O(nodes + patches) with no loop over patches.

Each node carries what the link oracle needs: area (m², sum of its patches'), the axis-aligned
bounding box of its patches' corners (m), and the bounding sphere of that box (centre, radius,
m).  There are ``2 N - 1`` nodes for ``N`` patches; the tree is built and reduced level by
level (about ``log2 N`` vectorised steps).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..mesh import Patches

__all__ = ["ClusterTree", "build_tree", "morton_order", "patch_order"]


def morton_order(points_m: np.ndarray, bits: int = 21) -> np.ndarray:
    """Indices that sort points along a 3-D Morton curve (``bits`` bits per axis).

    Parameters
    ----------
    points_m : ndarray (N, 3)
        Points, metres.
    bits : int
        Quantisation bits per axis (21: the code fits in 63 bits).

    Returns
    -------
    ndarray (N,), int64
    """
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    if len(p) == 0:
        return np.zeros(0, dtype=np.int64)
    lo, span = p.min(axis=0), np.ptp(p, axis=0).max()
    q = np.floor((p - lo) / (span if span > 0 else 1.0) * ((1 << bits) - 1)).astype(np.uint64)
    code = np.zeros(len(p), dtype=np.uint64)
    for b in range(bits):  # bits, not points
        for a in range(3):
            code |= ((q[:, a] >> np.uint64(b)) & np.uint64(1)) << np.uint64(3 * b + a)
    return np.argsort(code, kind="stable").astype(np.int64)


def patch_order(patches: Patches) -> np.ndarray:
    """Leaf order: patches grouped by the signed axis their normal is closest to (6 groups), each
    group along the Morton curve of its centroids.

    Parallel patches (walls, floors, desk tops) then form whole subtrees of one normal
    (*flat* nodes), whose cosine bounds are tight (:mod:`luxsim.hierarchy.links`).
    """
    n = patches.normals
    axis = np.abs(n).argmax(axis=1)
    group = 2 * axis + (n[np.arange(len(n)), axis] < 0)
    m = morton_order(patches.centroids_m)
    rank = np.empty(len(m), dtype=np.int64)
    rank[m] = np.arange(len(m))
    return np.lexsort((rank, group)).astype(np.int64)


@dataclass
class ClusterTree:
    """Binary cluster tree over patches (structure of arrays, node 0 = root).

    Attributes
    ----------
    order : ndarray (N,), int64
        Patch index of each position of the Morton order.
    lo, hi : ndarray (M,), int64
        Range ``[lo, hi)`` of the order each node covers (M = 2 N - 1 nodes).
    left, right : ndarray (M,), int64
        Children (-1 for leaves).
    leaf_patch : ndarray (M,), int64
        The patch of a leaf node, -1 for internal nodes.
    area_m2 : ndarray (M,)
        Area of the node's patches, m².
    box_min_m, box_max_m : ndarray (M, 3)
        Bounding box of the node's patch corners, m.
    centre_m : ndarray (M, 3)
        Centre of the box, m.
    radius_m : ndarray (M,)
        Half the box diagonal (the bounding sphere's radius), m.
    levels : list of ndarray
        Node ids per depth (``levels[0] = [0]``).
    cum_area_m2 : ndarray (N + 1,)
        Prefix sums of the patch areas in Morton order, m².
    centroid_m : ndarray (M, 3)
        Area-weighted centroid of the node's patches, m.
    normal : ndarray (M, 3)
        The common unit normal of the node's patches where ``flat`` (else a child's).
    flat : ndarray (M,), bool
        All the node's patches share one normal (a leaf always; walls and floors often).
    """

    order: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    left: np.ndarray
    right: np.ndarray
    leaf_patch: np.ndarray
    area_m2: np.ndarray
    box_min_m: np.ndarray
    box_max_m: np.ndarray
    centre_m: np.ndarray
    radius_m: np.ndarray
    levels: list
    cum_area_m2: np.ndarray
    normal: np.ndarray
    flat: np.ndarray
    centroid_m: np.ndarray

    @property
    def n_nodes(self) -> int:
        """Number of nodes M."""
        return int(len(self.lo))

    @property
    def n_patches(self) -> int:
        """Number of leaves (patches) N."""
        return int(len(self.order))

    @property
    def is_leaf(self) -> np.ndarray:
        """(M,) bool."""
        return self.left < 0

    def node_mean(self, values: np.ndarray) -> np.ndarray:
        """Area-weighted mean of per-patch values over every node (the *pull*).

        Parameters
        ----------
        values : ndarray (N, K)
            Per patch (patch order).

        Returns
        -------
        ndarray (M, K)
        """
        a = self.area_m2_sorted[:, None] * values[self.order]
        cum = np.vstack([np.zeros((1, values.shape[1])), np.cumsum(a, axis=0)])
        return (cum[self.hi] - cum[self.lo]) / self.area_m2[:, None]

    def node_sum(self, values: np.ndarray) -> np.ndarray:
        """Sum of per-patch values over every node (M, K) (the transpose of :meth:`push`)."""
        v = values[self.order]
        cum = np.vstack([np.zeros((1, values.shape[1])), np.cumsum(v, axis=0)])
        return cum[self.hi] - cum[self.lo]

    def push(self, node_values: np.ndarray) -> np.ndarray:
        """Per patch: the sum of the values of every node that contains it (the *push*).

        Parameters
        ----------
        node_values : ndarray (M, K)

        Returns
        -------
        ndarray (N, K), patch order
        """
        N, K = self.n_patches, node_values.shape[1]
        diff = np.zeros((N + 1, K))
        for k in range(K):  # bands
            diff[:, k] = (np.bincount(self.lo, node_values[:, k], minlength=N + 1)
                          - np.bincount(self.hi, node_values[:, k], minlength=N + 1))
        out = np.empty((N, K))
        out[self.order] = np.cumsum(diff, axis=0)[:N]
        return out

    def node_max(self, values: np.ndarray, reduce=np.maximum) -> np.ndarray:
        """Maximum (or ``reduce``) of per-patch values over every node (M, K), level by level."""
        out = np.zeros((self.n_nodes, values.shape[1]))
        leaves = self.leaf_patch >= 0
        out[leaves] = values[self.leaf_patch[leaves]]
        for ids in reversed(self.levels):  # depth levels, bottom up
            inner = ids[self.left[ids] >= 0]
            if len(inner):
                out[inner] = reduce(out[self.left[inner]], out[self.right[inner]])
        return out

    def node_min(self, values: np.ndarray) -> np.ndarray:
        """Minimum of per-patch values over every node (M, K)."""
        return self.node_max(values, np.minimum)

    @property
    def area_m2_sorted(self) -> np.ndarray:
        """Patch areas in Morton order (N,), m²."""
        return np.diff(self.cum_area_m2)


def build_tree(patches: Patches) -> ClusterTree:
    """The cluster tree of a patch set (see the module docstring).

    Parameters
    ----------
    patches : Patches
        Leaves, ``N >= 1``.

    Returns
    -------
    ClusterTree
    """
    N = patches.n
    order = patch_order(patches)
    lo_l, hi_l, left_l, right_l, levels = [np.array([0])], [np.array([N])], [], [], []
    lo, hi = np.array([0]), np.array([N])
    next_id, ids = 1, np.array([0])
    while len(ids):  # one step per depth
        levels.append(ids)
        split = hi - lo > 1
        m = int(split.sum())
        lft = np.full(len(ids), -1)
        rgt = np.full(len(ids), -1)
        lft[split] = next_id + 2 * np.arange(m)
        rgt[split] = lft[split] + 1
        left_l.append(lft)
        right_l.append(rgt)
        mid = (lo[split] + hi[split]) // 2
        new_lo = np.empty(2 * m, dtype=np.int64)
        new_hi = np.empty(2 * m, dtype=np.int64)
        new_lo[0::2], new_hi[0::2] = lo[split], mid
        new_lo[1::2], new_hi[1::2] = mid, hi[split]
        ids = next_id + np.arange(2 * m)
        next_id += 2 * m
        lo, hi = new_lo, new_hi
        if m:
            lo_l.append(lo)
            hi_l.append(hi)
    lo = np.concatenate(lo_l).astype(np.int64)
    hi = np.concatenate(hi_l).astype(np.int64)
    left = np.concatenate(left_l).astype(np.int64)
    right = np.concatenate(right_l).astype(np.int64)
    M = len(lo)
    leaf_patch = np.where(left < 0, order[np.minimum(lo, N - 1)], -1).astype(np.int64)
    cum = np.concatenate([[0.0], np.cumsum(patches.areas_m2[order])])
    area = cum[hi] - cum[lo]
    bmin = np.zeros((M, 3))
    bmax = np.zeros((M, 3))
    lf = leaf_patch >= 0
    bmin[lf] = patches.corners_m[leaf_patch[lf]].min(axis=1)
    bmax[lf] = patches.corners_m[leaf_patch[lf]].max(axis=1)
    for lev in reversed(levels):  # bottom up
        inner = lev[left[lev] >= 0]
        if len(inner):
            bmin[inner] = np.minimum(bmin[left[inner]], bmin[right[inner]])
            bmax[inner] = np.maximum(bmax[left[inner]], bmax[right[inner]])
    normal = np.zeros((M, 3))
    flat = lf.copy()
    normal[lf] = patches.normals[leaf_patch[lf]]
    for lev in reversed(levels):  # bottom up
        inner = lev[left[lev] >= 0]
        if len(inner):
            a, b = left[inner], right[inner]
            normal[inner] = normal[a]
            flat[inner] = flat[a] & flat[b] & (np.abs(normal[a] - normal[b]).max(axis=1) < 1e-9)
    centre = 0.5 * (bmin + bmax)
    radius = 0.5 * np.linalg.norm(bmax - bmin, axis=1)
    cum_c = np.vstack([np.zeros((1, 3)), np.cumsum(patches.areas_m2[order, None] * patches.centroids_m[order], axis=0)])
    centroid = (cum_c[hi] - cum_c[lo]) / area[:, None]
    return ClusterTree(centroid_m=centroid, order=order, lo=lo, hi=hi, left=left, right=right, leaf_patch=leaf_patch, area_m2=area,
                       box_min_m=bmin, box_max_m=bmax, centre_m=centre, radius_m=radius, levels=levels,
                       cum_area_m2=cum, normal=normal, flat=flat)
