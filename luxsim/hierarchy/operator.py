"""The hierarchical form-factor operator: gather over links with pull and push.

``F_h @ B`` for a per-patch reflected exitance ``B`` (N, K), lm/m²:

1. *pull*: ``Bbar_n`` = area-weighted mean of ``B`` over every node ``n``
   (:meth:`ClusterTree.node_mean`, prefix sums);
2. *gather*: ``E_r = sum_links F_rs Bbar_s`` at every receiver node (one sparse product over
   the links, memory linear in their number);
3. *push*: every patch gets the irradiance of every node that contains it
   (:meth:`ClusterTree.push`, a difference array and a prefix sum).

It is a :class:`scipy.sparse.linalg.LinearOperator` (N, N) with the transpose (``rmatvec``)
too, so the radiosity solvers' residual, contraction and flux bookkeeping apply unchanged.
Nothing of size N x N is ever formed: memory is the links plus O(N) per band.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import LinearOperator

from .links import Links
from .tree import ClusterTree

__all__ = ["HierarchicalOperator"]


class HierarchicalOperator(LinearOperator):
    """Link-based form-factor operator (see the module docstring).

    Parameters
    ----------
    tree : ClusterTree
    links : Links
    closed : bool
        The scene is closed: ``F_h`` becomes ``diag(d) F_h diag(d)`` with unit row sums, still
        reciprocal (:meth:`_balance`), as the flat matrix is corrected; this removes most of the
        links' Monte Carlo noise and of their averaging over large receivers from what a patch
        receives in total, and conserves energy exactly.

    Attributes
    ----------
    nnz : int
        Number of links (what replaces the flat matrix's non-zeros).
    n_cluster_links : int
        Links that carry a hierarchical error (a cluster at one end, ``hi > lo``).
    """

    hierarchical = True

    def __init__(self, tree: ClusterTree, links: Links, closed: bool = False) -> None:
        N = tree.n_patches
        super().__init__(dtype=np.float64, shape=(N, N))
        self.tree = tree
        self.links = links
        M = tree.n_nodes
        self._L = sp.csr_array((links.form_factor, (links.receiver, links.source)), shape=(M, M))
        cl = links.is_cluster
        self._Leaf = sp.csr_array((links.form_factor[~cl], (links.receiver[~cl], links.source[~cl])), shape=(M, M))
        self.scale = np.ones(N)
        self.closed = bool(closed)
        self.closure_defect = 0.0
        if closed:
            self.scale, self.closure_defect = self._balance()
        self._U = sp.csr_array((links.upper[cl], (links.receiver[cl], links.source[cl])), shape=(M, M))
        self._Lo = sp.csr_array((links.lower[cl], (links.receiver[cl], links.source[cl])), shape=(M, M))
        self.nnz = int(links.n)
        self.n_cluster_links = int(cl.sum())

    def _matmat(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64).reshape(self.shape[1], -1) * self.scale[:, None]
        return self.tree.push(self._L @ self.tree.node_mean(X)) * self.scale[:, None]

    def _matvec(self, x: np.ndarray) -> np.ndarray:
        return self._matmat(np.asarray(x).reshape(-1, 1)).ravel()

    def _rmatmat(self, X: np.ndarray) -> np.ndarray:
        # F_h = P L R with R the area-mean (pull) and P the push: F_h^T = R^T L^T P^T
        X = np.asarray(X, dtype=np.float64).reshape(self.shape[0], -1) * self.scale[:, None]
        t = self.tree
        Z = self._L.T @ t.node_sum(X)
        return t.push(Z / t.area_m2[:, None]) * (self._areas() * self.scale)[:, None]

    def _balance(self, rtol: float = 1e-10, max_sweeps: int = 2000) -> tuple[np.ndarray, float]:
        """Symmetric closure scaling: d > 0 with d_i (F_h d)_i = 1 for every patch with links.

        ``diag(A) F_h`` is symmetric (every pair of links is reciprocal), so
        ``diag(d) F_h diag(d)`` stays reciprocal and gets unit row sums (a closed scene) -- the
        flat matrix's correction (:mod:`luxsim.transport.ff_correction`), by the symmetric
        Sinkhorn-Knopp fixed point ``d <- sqrt(d / (F_h d))`` (matrix-free).

        Returns
        -------
        d : ndarray (N,)
        defect : float
            Largest ``|d_i (F_h d)_i - 1|`` left.
        """
        N = self.shape[0]
        d = np.ones(N)
        self.scale = np.ones(N)
        rows = self._matvec(d)
        has = rows > 0
        if not has.any():
            return d, 0.0
        for _ in range(max_sweeps):  # sweeps, each one matrix-free product
            Fd = self._matvec(d)
            dev = np.abs(d[has] * Fd[has] - 1.0).max()
            if dev <= rtol:
                break
            d[has] = np.sqrt(d[has] / Fd[has])
        Fd = self._matvec(d)
        return d, float(np.abs(d[has] * Fd[has] - 1.0).max())

    def _rmatvec(self, x: np.ndarray) -> np.ndarray:
        return self._rmatmat(np.asarray(x).reshape(-1, 1)).ravel()

    def _adjoint(self) -> LinearOperator:
        return LinearOperator(shape=(self.shape[1], self.shape[0]), dtype=self.dtype, matvec=self._rmatvec,
                              rmatvec=self._matvec, matmat=self._rmatmat, rmatmat=self._matmat)

    def _areas(self) -> np.ndarray:
        a = np.empty(self.tree.n_patches)
        a[self.tree.order] = self.tree.area_m2_sorted
        return a

    def diagonal(self) -> np.ndarray:
        """F_h,ii = 0: links join disjoint nodes only (the refinement never links a node to itself)."""
        return np.zeros(self.shape[0])

    def bound(self, radiosity: np.ndarray) -> np.ndarray:
        """Per patch and band, the bound on the irradiance error of the hierarchical transport, lux.

        The true (leaf-level) irradiance of patch ``i`` from the others lies in ``[LO_i, HI_i]``:
        ``HI_i = sum hi_rs Bmax_s`` and ``LO_i = sum lo_rs Bmin_s`` over its cluster links and
        those of its ancestors (:mod:`luxsim.hierarchy.links`), plus its patch-patch links'
        ``F B`` in both.  The bound is ``max(HI_i - E_i, E_i - LO_i, 0)`` with ``E_i = (F_h B)_i``
        the estimate (row-scaled in a closed scene): at most ``sum beta``, less where the
        estimate lies inside the range.

        Parameters
        ----------
        radiosity : ndarray (N, K)
            Reflected exitance, lm/m² (>= 0).

        Returns
        -------
        ndarray (N, K)
        """
        B = np.asarray(radiosity, dtype=np.float64).reshape(self.shape[0], -1)
        B = np.maximum(B, 0.0)
        t = self.tree
        leaf = t.push(self._Leaf @ t.node_mean(B))
        hi = t.push(self._U @ t.node_max(B)) + leaf
        lo = t.push(self._Lo @ t.node_min(B)) + leaf
        est = self._matmat(B)
        return np.maximum(np.maximum(hi - est, est - lo), 0.0)

    def estimate(self, radiosity: np.ndarray) -> np.ndarray:
        """Per patch and band, the oracle's estimate of the irradiance error, lux (N, K).

        The sum over the patch's links and its ancestors' of
        :func:`luxsim.hierarchy.links.link_estimate` (first order in the pair's size over its
        distance where visibility was decided; the range where it was not), with the level ``c``
        the receiver's mean incoming exitance ``F_h B`` in a closed scene, else 0.

        Parameters
        ----------
        radiosity : ndarray (N, K)
            Reflected exitance, lm/m² (>= 0).
        """
        B = np.maximum(np.asarray(radiosity, dtype=np.float64).reshape(self.shape[0], -1), 0.0)
        return self._estimate(B, self.level(B))

    def level(self, B: np.ndarray) -> np.ndarray:
        """Per node, the level ``c`` (M, K): the mean incoming exitance ``F_h B`` (closed), else 0."""
        if not self.closed:
            return np.zeros((self.tree.n_nodes, B.shape[1]))
        return self.tree.node_mean(self._matmat(B))

    def _estimate(self, B: np.ndarray, level: np.ndarray) -> np.ndarray:
        from .links import link_estimate

        t, lk = self.tree, self.links
        cl = np.flatnonzero(lk.is_cluster)
        out = np.zeros((t.n_nodes, B.shape[1]))
        if len(cl):
            src, rec = lk.source[cl], lk.receiver[cl]
            e = link_estimate(lk.form_factor[cl], lk.variation[cl], lk.partial[cl], lk.upper[cl], t.node_mean(B)[src],
                              t.node_max(B)[src], t.node_min(B)[src], level[rec])
            for k in range(B.shape[1]):  # bands
                out[:, k] = np.bincount(rec, e[:, k], minlength=t.n_nodes)
        return np.maximum(t.push(out), 0.0) * self.scale[:, None]  # >= 0 (prefix-sum rounding)

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the links and the tree (the operator's memory)."""
        t = self.tree
        tree_b = sum(a.nbytes for a in (t.order, t.lo, t.hi, t.left, t.right, t.leaf_patch, t.area_m2,
                                         t.box_min_m, t.box_max_m, t.centre_m, t.radius_m, t.cum_area_m2))
        mats = sum(m.data.nbytes + m.indices.nbytes + m.indptr.nbytes for m in (self._L, self._U, self._Lo, self._Leaf))
        mats += self.scale.nbytes
        return int(tree_b + mats)
