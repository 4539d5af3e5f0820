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

    Attributes
    ----------
    nnz : int
        Number of links (what replaces the flat matrix's non-zeros).
    n_cluster_links : int
        Links with at least one cluster (non-patch) end.
    """

    hierarchical = True

    def __init__(self, tree: ClusterTree, links: Links) -> None:
        N = tree.n_patches
        super().__init__(dtype=np.float64, shape=(N, N))
        self.tree = tree
        self.links = links
        M = tree.n_nodes
        self._L = sp.csr_array((links.form_factor, (links.receiver, links.source)), shape=(M, M))
        cl = links.upper > 0
        self._U = sp.csr_array((links.upper[cl], (links.receiver[cl], links.source[cl])), shape=(M, M))
        self.nnz = int(links.n)
        self.n_cluster_links = int(cl.sum())

    def _matmat(self, X: np.ndarray) -> np.ndarray:
        X = np.asarray(X, dtype=np.float64).reshape(self.shape[1], -1)
        return self.tree.push(self._L @ self.tree.node_mean(X))

    def _matvec(self, x: np.ndarray) -> np.ndarray:
        return self._matmat(np.asarray(x).reshape(-1, 1)).ravel()

    def _rmatmat(self, X: np.ndarray) -> np.ndarray:
        # F_h = P L R with R the area-mean (pull) and P the push: F_h^T = R^T L^T P^T
        X = np.asarray(X, dtype=np.float64).reshape(self.shape[0], -1)
        t = self.tree
        Z = self._L.T @ t.node_sum(X)
        return t.push(Z / t.area_m2[:, None]) * self._areas()[:, None]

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

        ``sum over cluster links (r, s) with the patch in r of F_hi(r, s) * Bmax_s`` (see
        :mod:`luxsim.hierarchy.links`) for the given reflected exitance.

        Parameters
        ----------
        radiosity : ndarray (N, K)
            Reflected exitance, lm/m² (>= 0).

        Returns
        -------
        ndarray (N, K)
        """
        B = np.asarray(radiosity, dtype=np.float64).reshape(self.shape[0], -1)
        return self.tree.push(self._U @ self.tree.node_max(np.maximum(B, 0.0)))

    @property
    def memory_bytes(self) -> int:
        """Bytes held by the links and the tree (the operator's memory)."""
        t = self.tree
        tree_b = sum(a.nbytes for a in (t.order, t.lo, t.hi, t.left, t.right, t.leaf_patch, t.area_m2,
                                         t.box_min_m, t.box_max_m, t.centre_m, t.radius_m, t.cum_area_m2))
        mats = sum(m.data.nbytes + m.indices.nbytes + m.indptr.nbytes for m in (self._L, self._U))
        return int(tree_b + mats)
