"""Lambertian area emitters: UsdLux rect, disk and cylinder lights and emissive meshes.

Uniform luminance ``L = Phi / (pi A)`` over the emitting triangles, front side only unless
two-sided (then ``A`` counts both sides).  The direct illuminance is the *exact* unoccluded value
of every emitting triangle (Lambert's contour integral, clipped to the receiver's horizon,
:mod:`luxsim.transport.analytic`); with occluders the emitter is split adaptively
(:meth:`AreaModel.direct_illuminance_detailed`): pieces whose corner shadow rays all arrive
contribute their exact contour integral, pieces whose rays are all blocked nothing, and only the
pieces still mixed at the end are sampled, so the shadow-ray noise is confined to the finest
pieces along penumbra edges and vanishes where visibility is all-or-nothing.
"""

from __future__ import annotations

import numpy as np

from ..raycast import RayCaster
from ..sampling import cosine_hemisphere, stratified_unit_square, triangle_areas
from ..scene import Luminaire
from ..transport.analytic import corners_above, triangle_irradiance_factor, unclipped_polygon_factor
from .base import PAIR_CHUNK, DirectResult, LuminaireModel
from .lattice import level_pieces, piece_children, piece_corners

__all__ = ["AreaModel", "emitter_samples", "MAX_DEPTH"]

MAX_DEPTH = 8
"""Default finest lattice level of the adaptive penumbra refinement (pieces of 4^-8 of a triangle)."""

TEST_SHARE = 4
"""``1 / TEST_SHARE`` of the shadow-ray budget goes to stratified random test rays over the
emitter's initial pieces, so an occluder whose shadow falls between the corners is still seen."""

VERIFY_SHARE = 8
"""``1 / VERIFY_SHARE`` of the budget goes to fresh samples verifying the initial pieces found
uniform (in proportion to their contribution), so a shadow the test rays missed still enters
the result without bias."""

_CORNER_PULL = 1e-4
"""Corner rays aim this fraction of the way from a lattice point towards its emitting triangle's
centroid, so a corner on the emitter's rim (e.g. an emitting wall's edge on the floor) is not
judged by a segment grazing the adjacent surface."""


def emitter_samples(lum: Luminaire, n_points: int, n_samples: int, rng: np.random.Generator
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Stratified random points on an area emitter's triangles, for shadow rays.

    With few emitting triangles (a rectangle's two) each triangle gets ceil(n / M) points on a
    2-D stratified pattern; with many (a 64-segment disk) the strata are 1-D over the cumulative
    area.  Consecutive samples lie in neighbouring strata (used by the variance estimate).

    Parameters
    ----------
    lum : Luminaire
        Emitter with ``M >= 1`` triangles ``triangles_m``.
    n_points : int
        Number of independent sets (one per receiver).
    n_samples : int
        Samples wanted per set; the 2-D pattern rounds it up to a multiple of ``M``.
    rng : numpy.random.Generator

    Returns
    -------
    points : ndarray (n_points, S, 3)
        An independent stratified set for each receiver, metres.
    normals : ndarray (n_points, S, 3)
        Emitting (front) unit normal of the triangle each point lies on.
    area_weight : ndarray (S,)
        Area each sample stands for, m^2: sums to the area of ``triangles_m`` (one side; a
        two-sided emitter's point stands for both faces).
    """
    tri = lum.triangles_m
    area = triangle_areas(tri)
    M = len(tri)
    if M * 4 <= n_samples:
        k = -(-n_samples // M)
        u = stratified_unit_square(n_points * M, k, rng).reshape(n_points, M * k, 2)
        tri_idx = np.repeat(np.arange(M), k)
        wgt = np.repeat(area / k, k)
        su = np.sqrt(u[..., 0])
        b0 = 1.0 - su
        b1 = u[..., 1] * su
    else:
        cdf = np.cumsum(area) / area.sum()
        uu = (np.arange(n_samples)[None] + rng.random((n_points, n_samples))) / n_samples  # 1-D strata
        k = np.minimum(np.searchsorted(cdf, uu, side="right"), M - 1)
        lo = np.where(k > 0, cdf[k - 1], 0.0)
        frac = np.clip((uu - lo) / np.maximum(cdf[k] - lo, 1e-300), 0.0, 1.0)  # reuse the remainder
        su = np.sqrt(frac)
        b1 = rng.random((n_points, n_samples)) * su
        b0 = 1.0 - su
        tri_idx = k
        wgt = np.full(n_samples, area.sum() / n_samples)
    c = tri[tri_idx]
    pts = b0[..., None] * c[..., 0, :] + b1[..., None] * c[..., 1, :] + (1 - b0 - b1)[..., None] * c[..., 2, :]
    m = np.cross(c[..., 1, :] - c[..., 0, :], c[..., 2, :] - c[..., 0, :])
    m = m / np.maximum(np.linalg.norm(m, axis=-1, keepdims=True), 1e-300)
    if m.ndim == 2:
        m = np.broadcast_to(m, pts.shape)
    return pts, m, wgt


class AreaModel(LuminaireModel):
    """A Lambertian area emitter of uniform luminance over ``triangles_m``.

    The front normal of each triangle (corners counter-clockwise about it) is its emitting
    direction; a ``two_sided`` emitter radiates from both faces with the same luminance.
    """

    name = "area"

    @property
    def emitting_area_m2(self) -> float:
        """Area of the emitting triangles, m^2 (times 2 when two-sided)."""
        return self.luminaire.emitting_area_m2

    @property
    def luminance_cd_m2(self) -> float:
        """Uniform luminance, cd/m^2: ``L = Phi / (pi A)`` (0 for a zero-area emitter)."""
        a = self.emitting_area_m2
        return self.flux_lm / (np.pi * a) if a > 0 else 0.0

    def intensity_cd(self, world_directions: np.ndarray) -> np.ndarray:
        """Far-field intensity ``L * sum_i A_i max(n_i . d, 0)`` (two-sided: ``|n_i . d|``), cd.

        Parameters
        ----------
        world_directions : ndarray (N, 3)
            Unit directions, world frame (memory ~ N x triangles).

        Returns
        -------
        ndarray (N,)
            Intensity, cd.
        """
        tri = self.luminaire.triangles_m
        m = 0.5 * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # area-weighted normals
        proj = np.asarray(world_directions, dtype=np.float64).reshape(-1, 3) @ m.T
        proj = np.abs(proj) if self.luminaire.two_sided else np.maximum(proj, 0.0)
        return self.luminance_cd_m2 * proj.sum(axis=1)

    def sample_points(self, n_receivers: int, n_samples: int, rng: np.random.Generator,
                      towards: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Stratified points on the emitting triangles (see :func:`emitter_samples`).

        ``towards`` is not needed (the emitter looks the same from every receiver).
        """
        return emitter_samples(self.luminaire, n_receivers, n_samples, rng)

    @property
    def surface_prim(self) -> str | None:
        """An emissive mesh (``kind == "mesh"``) is also reflecting geometry: its own prim."""
        return self.luminaire.path if self.luminaire.kind == "mesh" else None

    def emission_rays(self, n_rays: int, rng: np.random.Generator
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Stratified points on the emitter, cosine-distributed directions about their normal
        (Lambertian); a two-sided emitter sends every other ray from its back face.  Each ray
        carries Phi * (its point's area share), so the weights sum to Phi exactly."""
        pts, nrm, wgt = emitter_samples(self.luminaire, 1, n_rays, rng)
        pts, nrm = pts[0], np.array(nrm[0])
        if self.luminaire.two_sided:
            nrm[1::2] *= -1.0
        dirs = cosine_hemisphere(nrm, 1, rng)[:, 0]
        return pts, dirs, self.flux_lm * wgt / wgt.sum(), nrm


    # ------------------------------------------------------------------ direct light
    def _cells(self) -> "_Cells":
        """The emitter as lattice cells (:class:`_Cells`), cached on the model."""
        if "_cell_cache" not in self.__dict__:
            self.__dict__["_cell_cache"] = _Cells.of(self.luminaire)
        return self.__dict__["_cell_cache"]

    def initial_level(self, shadow_rays: int, max_depth: int = MAX_DEPTH) -> int | None:
        """Lattice level at which every emitting cell is first tested by corner rays.

        The finest level whose distinct corner points number at most ``shadow_rays / 16`` (an
        eighth goes to test rays, the rest refines penumbrae), at least 0, at most
        ``max_depth``.  None when even level 0 does not fit: its corners plus a test ray and a
        sample per cell exceed ``shadow_rays`` (e.g. a 64-segment disk with 16 rays); the
        emitter is then handled by the plain ratio estimator.

        Parameters
        ----------
        shadow_rays : int
            The budget of shadow rays per receiver.
        max_depth : int

        Returns
        -------
        int or None
        """
        cells = self._cells()
        if cells.M == 0 or shadow_rays <= 0:
            return None
        if cells.distinct_points(0) + 2 * cells.M_front > shadow_rays:  # corners, a test ray, a sample
            return None
        level = 0
        while level < max_depth and cells.distinct_points(level + 1) <= shadow_rays / 16:
            level += 1
        return level

    def direct_illuminance(self, points_m: np.ndarray, normals: np.ndarray, caster: RayCaster | None,
                           rng: np.random.Generator, *, shadow_rays: int, shadow_samples: int = 0,
                           near_field_sides: int = 0, max_depth: int = MAX_DEPTH,
                           initial_depth: int | None = None, adaptive: bool = True
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(E_lux, near_field, stderr_lux)`` of :meth:`direct_illuminance_detailed`."""
        res = self.direct_illuminance_detailed(points_m, normals, caster, rng, shadow_rays=shadow_rays,
                                               shadow_samples=shadow_samples, near_field_sides=near_field_sides,
                                               max_depth=max_depth, initial_depth=initial_depth, adaptive=adaptive)
        return res.E_lux, res.near_field, res.stderr_lux

    def direct_illuminance_detailed(self, points_m: np.ndarray, normals: np.ndarray,
                                    caster: RayCaster | None, rng: np.random.Generator, *,
                                    shadow_rays: int, shadow_samples: int = 0, near_field_sides: int = 0,
                                    max_depth: int = MAX_DEPTH, initial_depth: int | None = None,
                                    adaptive: bool = True) -> DirectResult:
        """Exact contour integrals of the emitter's visible pieces, penumbrae refined adaptively.

        Unoccluded (or where every piece is decided) the value is exact.  Otherwise the emitter
        is split on a lattice (:class:`_Cells`: parallelograms when its triangles pair into
        them, e.g. a rectangle, else its triangles) and each piece is tested by shadow rays to
        its corners (a corner shared by pieces is cast once):

        1. level ``initial_depth`` (default :meth:`initial_level`): all pieces, tested by their
           corners and by an eighth of the budget in stratified random test rays spread over
           them (an occluder whose shadow on the emitter slips between the corners is caught
           by the test rays inside it; they are evidence for the piece's descendants too).  A
           piece found uniform here is verified by one fresh sample with probability ``q``
           (all of them when there are at most ``shadow_rays / 8``), its correction weighted
           by ``1 / q``: the result stays unbiased even where the classification missed a
           shadow, and exact wherever it did not;
        2. a piece whose corner and test rays all arrive contributes the exact contour integral
           of that piece (Lambert, clipped to the receiver's horizon), one whose rays are all
           blocked contributes 0 (points below the receiver's horizon cast no ray and go with
           the others); a piece whose rays disagree is *mixed*;
        3. mixed pieces are split into their four children while the receiver's budget allows
           it and the level is below ``max_depth``, those with the largest contribution first
           (whatever their level: the mixed pieces form one frontier).
           Of the children's new corners only those on an edge whose ends disagree (and a
           parallelogram's centre) are cast when the piece's corners disagree (a straight
           shadow edge crosses only such edges); all are cast when only its test rays disagree.  The budget keeps one final sample in reserve for
           every mixed piece (four per split piece);
        4. the pieces still mixed at the end share the rest of the receiver's ``shadow_rays``
           as stratified random samples (at least one each, the rest in proportion to their
           exact integrals); each contributes an unbiased estimate of its visible
           integral (see ``_Refiner._sample_final``: a control variate from its corners plus
           the samples' correction).

        The sum is clipped to ``[0, unoccluded value]``, which holds the truth (so the clip can
        only reduce the error; the unbiased per-piece estimates may leave it where almost
        nothing is visible).  Only step 4 is sampled: the standard error is that of the mixed
        pieces (within-piece
        pairs of neighbouring strata; a piece with a single sample is paired with another such
        piece of the same receiver, a lone one counted at ``g^2 / 4``), and ``exact`` is True
        where no piece was left mixed.  One Embree call per level plus one for the samples; no
        loop over receivers or rays.  A straight shadow edge always separates corners of a
        piece it crosses, so it is always found; a shadow that covers no corner is found when
        a test ray falls into it (certainly once it covers a whole test stratum, about
        8 / shadow_rays of the emitter; the former estimator resolved 1 / shadow_rays), and a
        missed one still enters without bias through the verifying samples.  When
        even level 0 does not fit the
        budget (:meth:`initial_level` is None) the whole emitter is estimated by the ratio
        estimator of ``shadow_rays`` stratified rays (the method before issue 9).

        Parameters
        ----------
        points_m, normals, caster, rng, shadow_rays
            See :meth:`LuminaireModel.direct_illuminance`; ``shadow_rays`` is the budget of
            shadow rays per receiver (corner rays and samples together never exceed it).
        shadow_samples, near_field_sides : int
            Unused (there is no near field: the contour integral is exact at any distance).
        max_depth : int
            Finest lattice level (pieces of 4^-max_depth of an emitting cell).
        initial_depth : int, optional
            Level of the first test (default :meth:`initial_level`).
        adaptive : bool
            False: the ratio estimator over the whole emitter (the method before issue 9), for
            comparisons.

        Returns
        -------
        DirectResult
            ``near_field`` is all False and ``bound_rel`` all 0 (the unoccluded value is exact).
        """
        points = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        normals = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        L = self.luminance_cd_m2
        P = len(points)
        out = np.zeros(P)
        err = np.zeros(P)
        near = np.zeros(P, dtype=bool)
        exact = np.ones(P, dtype=bool)
        bound = np.zeros(P)
        cells = self._cells()
        if cells.M == 0 or L == 0 or P == 0:
            return DirectResult(out, near, err, exact, bound)
        G = cells.factors(points, normals)  # (P, M) exact per cell
        g = G.sum(axis=1)
        out[:] = L * g
        if caster is None or not caster.n_triangles or shadow_rays <= 0:
            return DirectResult(out, near, err, exact, bound)
        lit = np.flatnonzero(g > 0)
        if not len(lit):
            return DirectResult(out, near, err, exact, bound)
        max_depth = int(min(max(max_depth, 0), 20))
        level0 = self.initial_level(shadow_rays, max_depth) if initial_depth is None else int(initial_depth)
        if level0 is None or not adaptive:  # the budget does not cover the emitter's corners: ratio estimator
            rows = max(1, PAIR_CHUNK // shadow_rays)
            for s in range(0, len(lit), rows):
                c = lit[s:s + rows]
                frac, rel, decided = self._visible_fraction(points[c], normals[c], caster, rng, shadow_rays)
                out[c] = L * g[c] * frac
                err[c] = L * g[c] * rel
                exact[c] = decided
            return DirectResult(out, near, err, exact, bound)
        refiner = _Refiner(cells, min(max(level0, 0), max_depth), max_depth, int(shadow_rays) // TEST_SHARE)
        rows = max(1, PAIR_CHUNK // max(shadow_rays, refiner.n_pieces0))
        for s in range(0, len(lit), rows):  # chunks of receivers, each vectorised
            c = lit[s:s + rows]
            val, se, ex, untouched = refiner.run(points[c], normals[c], G[c], caster, rng, int(shadow_rays))
            # the truth lies in [0, g]: projecting the (unbiased) estimate onto it never adds error
            val = np.clip(val, 0.0, g[c])
            out[c] = np.where(untouched, L * g[c], L * val)  # unshadowed: bit-identical to the unpieced value
            err[c] = L * se
            exact[c] = ex
        return DirectResult(out, near, err, exact, bound)

    def _visible_fraction(self, x: np.ndarray, nx: np.ndarray, caster: RayCaster, rng: np.random.Generator,
                          n_shadow: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Contribution-weighted visible fraction of the emitter from receivers ``x`` (Q, 3)
        with normals ``nx``, by ``n_shadow`` stratified shadow rays each (the ratio estimator);
        returns the fraction (Q,) and its standard error (Q,), both dimensionless, and whether
        all rays agreed (Q,)."""
        y, m, a = self.sample_points(len(x), n_shadow, rng)
        S = y.shape[1]
        x = x[:, None]
        d = y - x
        r2 = np.einsum("psc,psc->ps", d, d)
        cos_r = np.maximum(np.einsum("psc,pc->ps", d, nx), 0.0)
        cos_e = np.einsum("psc,psc->ps", -d, m)
        cos_e = np.abs(cos_e) if self.luminaire.two_sided else np.maximum(cos_e, 0.0)
        w = a[None] * cos_r * cos_e / np.maximum(r2, 1e-300) ** 2  # dA cos cos / r^2 (d unnormalised)
        origin = np.repeat(x, S, axis=1).reshape(-1, 3)
        nrm = np.repeat(nx[:, None], S, axis=1).reshape(-1, 3)
        vis = (~caster.occluded(origin, y.reshape(-1, 3), normals=nrm,
                                target_normals=m.reshape(-1, 3))).reshape(len(x), S)
        wsum = w.sum(axis=1)
        ok = wsum > 0
        frac = np.where(ok, (w * vis).sum(axis=1) / np.where(ok, wsum, 1.0), vis.mean(axis=1))
        dev = w * (vis - frac[:, None])
        half = S - S % 2
        pair = dev[:, 0:half:2] - dev[:, 1:half:2]
        var = np.sum(pair * pair, axis=1) / np.where(ok, wsum, 1.0) ** 2
        decided = vis.all(axis=1) | ~vis.any(axis=1)
        return frac, np.sqrt(var), decided


# ---------------------------------------------------------------------- the emitter's lattice
_SQUARE = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], dtype=np.int64)


class _Cells:
    """An emitter as lattice cells: parallelograms (``shape`` 4) when all its triangles pair
    into parallelograms across their longest edges (a rectangle: one cell), else its triangles
    (``shape`` 3); a two-sided emitter's reversed copies follow (:attr:`M_front` cells face
    front).  A lattice point ``(a, b)`` of ``n`` divisions is ``base + (a e1 + b e2) / n``;
    pieces on level ``l`` are :mod:`luxsim.luminaires.lattice`'s triangles or squares of the
    ``2^l`` lattice.  A parallelogram's pieces are parallelograms: an axis-aligned shadow edge
    crosses half as many of them as of triangles."""

    def __init__(self, corners: np.ndarray, M_front: int) -> None:
        self.corners = corners  # (M, shape, 3), wound about the emitting normal
        self.shape = corners.shape[1]
        self.M = len(corners)
        self.M_front = M_front
        self.base = corners[:, 0]
        self.e1 = corners[:, 1] - corners[:, 0]
        self.e2 = corners[:, -1] - corners[:, 0] if self.shape == 4 else corners[:, 2] - corners[:, 0]
        m = np.cross(self.e1, self.e2)
        self.normal = m / np.maximum(np.linalg.norm(m, axis=1, keepdims=True), 1e-300)
        self.centroid = corners.mean(axis=1)
        self.size = max(float(np.ptp(corners.reshape(-1, 3), axis=0).max()), 1e-300)

    @classmethod
    def of(cls, lum: Luminaire) -> "_Cells":
        """The cells of an emitter's ``triangles_m``."""
        from ..mesh import find_parallelograms
        tri = np.asarray(lum.triangles_m, np.float64).reshape(-1, 3, 3)
        T = len(tri)
        cells = tri
        if T >= 2 and T % 2 == 0:
            quads, first, used = find_parallelograms(tri, np.zeros(T, np.int64), np.zeros(T, np.int64))
            if used.all():
                q = quads
                nq = np.cross(q[:, 1] - q[:, 0], q[:, 3] - q[:, 0])
                nt = np.cross(tri[first, 1] - tri[first, 0], tri[first, 2] - tri[first, 0])
                flip = np.einsum("ij,ij->i", nq, nt) < 0
                q[flip] = q[flip][:, ::-1]
                cells = q
        front = len(cells)
        if lum.two_sided:
            cells = np.concatenate([cells, cells[:, ::-1]])
        return cls(cells, front)

    # -- lattice -----------------------------------------------------------------------------
    def points(self, cell: np.ndarray, ab: np.ndarray, n: int) -> np.ndarray:
        """Positions (..., 3) of lattice points ``ab`` (..., 2) of ``n`` divisions in cells
        ``cell`` (broadcast against ``ab[..., 0]``)."""
        u = ab[..., 0:1].astype(np.float64) / n
        v = ab[..., 1:2].astype(np.float64) / n
        if self.M == 1 and np.broadcast_shapes(np.shape(cell), ab.shape[:-1]) == ab.shape[:-1]:
            # one cell (a rectangle): its vectors broadcast, not gathered per point (same values)
            return self.base[0] + u * self.e1[0] + v * self.e2[0]
        return self.base[cell] + u * self.e1[cell] + v * self.e2[cell]

    def lattice(self, level: int) -> np.ndarray:
        """All lattice points (V, 2) of one cell on ``level``."""
        n = 1 << level
        a, b = np.meshgrid(np.arange(n + 1), np.arange(n + 1), indexing="ij")
        keep = (a + b <= n) if self.shape == 3 else np.ones(a.shape, bool)
        return np.stack([a[keep], b[keep]], axis=-1)

    def distinct_points(self, level: int) -> int:
        """Number of distinct lattice points of all front cells on ``level``."""
        ab = self.lattice(level)
        cell = np.repeat(np.arange(self.M_front), len(ab))
        return len(_unique_rows(self.points(cell, np.tile(ab, (self.M_front, 1)), 1 << level), self.size)[0])

    def pieces(self, level: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """All pieces ``(i, j, down)`` of one cell on ``level``."""
        if self.shape == 3:
            return level_pieces(level)
        n = 1 << level
        i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
        return i.ravel(), j.ravel(), np.zeros(n * n, bool)

    def piece_corners(self, i: np.ndarray, j: np.ndarray, down: np.ndarray) -> np.ndarray:
        """Lattice corners (K, shape, 2) of pieces, in their own level."""
        if self.shape == 3:
            return piece_corners(i, j, down)
        return np.stack([i, j], axis=-1).astype(np.int64)[:, None, :] + _SQUARE[None]

    def piece_ab(self, i: np.ndarray, j: np.ndarray, down: np.ndarray, lu: np.ndarray, lv: np.ndarray,
                 N: int) -> np.ndarray:
        """Corners (K, shape, 2) of pieces on the global lattice of ``N`` divisions; a piece's
        levels ``lu``, ``lv`` along the cell's two axes may differ (parallelograms only)."""
        base = self.piece_corners(i, j, down)
        return np.stack([base[..., 0] * (N >> lu)[:, None], base[..., 1] * (N >> lv)[:, None]], axis=-1)

    def split_axis(self, lu: np.ndarray, lv: np.ndarray, cell: np.ndarray, max_depth: int) -> np.ndarray:
        """How each piece is split: 0 into four, 1 in two across ``e1`` (halving its length
        along ``e1``), 2 in two across ``e2``, -1 not at all (``max_depth`` reached).  Triangles
        always split in four; a parallelogram more than twice as long along one axis as along
        the other is halved along it only (a thin emitter is not split across its width)."""
        if self.shape == 3:
            return np.where(lu < max_depth, 0, -1)
        length_u = np.linalg.norm(self.e1[cell], axis=1) / (1 << lu).astype(np.float64)
        length_v = np.linalg.norm(self.e2[cell], axis=1) / (1 << lv).astype(np.float64)
        axis = np.where(length_u > 2 * length_v, 1, np.where(length_v > 2 * length_u, 2, 0))
        can_u, can_v = lu < max_depth, lv < max_depth
        axis = np.where((axis == 0) & ~(can_u & can_v), np.where(can_u, 1, np.where(can_v, 2, -1)), axis)
        axis = np.where((axis == 1) & ~can_u, np.where(can_v, 2, -1), axis)
        return np.where((axis == 2) & ~can_v, np.where(can_u, 1, -1), axis)

    def split(self, i: np.ndarray, j: np.ndarray, down: np.ndarray, lu: np.ndarray, lv: np.ndarray,
              axis: np.ndarray) -> tuple[np.ndarray, ...]:
        """Children of pieces split as ``axis`` says (:meth:`split_axis`): their parent index,
        ``i``, ``j``, ``down``, ``lu``, ``lv``."""
        if self.shape == 3:
            ci, cj, cd = piece_children(i, j, down)
            par = np.repeat(np.arange(len(i)), 4)
            return par, ci, cj, cd, lu[par] + 1, lv[par] + 1
        out = []
        for ax, du, dv, au, av in ((0, _SQUARE[:, 0], _SQUARE[:, 1], 1, 1), (1, np.array([0, 1]), np.array([0, 0]), 1, 0),
                                   (2, np.array([0, 0]), np.array([0, 1]), 0, 1)):
            sel = np.flatnonzero(axis == ax)
            n = len(du)
            par = np.repeat(sel, n)
            ci = ((1 + au) * i[sel][:, None] + du[None]).ravel()
            cj = ((1 + av) * j[sel][:, None] + dv[None]).ravel()
            out.append((par, ci, cj, lu[par] + au, lv[par] + av))
        par, ci, cj, clu, clv = (np.concatenate([o[k] for o in out]) for k in range(5))
        return par, ci, cj, np.zeros(len(ci), bool), clu, clv

    def factors(self, x: np.ndarray, nx: np.ndarray, corners: np.ndarray | None = None,
                rows: np.ndarray | None = None) -> np.ndarray:
        """Exact unoccluded ``E / L`` (sr).  Without ``corners``: per receiver and cell (P, M);
        with ``corners`` (K, shape, 3) of pieces and their receivers ``rows`` (K,): per piece."""
        if corners is None:
            P, M = len(x), self.M
            out = np.zeros((P, M))
            step = max(1, PAIR_CHUNK // (M * (self.shape - 2)))
            for s in range(0, P, step):  # chunks of receivers, each vectorised
                e = min(s + step, P)
                r = np.repeat(np.arange(s, e), M)
                out[s:e] = self.factors(x, nx, np.tile(self.corners, (e - s, 1, 1)), r).reshape(e - s, M)
            return out
        xr, nr = x[rows], nx[rows]
        if self.shape == 3:
            return triangle_irradiance_factor(xr, nr, corners)
        # a parallelogram wholly above the horizon: one four-edge contour; else two clipped triangles
        up = corners_above(xr, nr, corners)
        g = np.empty(len(xr))
        g[up] = unclipped_polygon_factor(xr[up], nr[up], corners[up])
        lo = ~up
        if lo.any():
            g[lo] = (triangle_irradiance_factor(xr[lo], nr[lo], corners[lo][:, :3])
                     + triangle_irradiance_factor(xr[lo], nr[lo], corners[lo][:, [0, 2, 3]]))
        return g

    def basis(self, uv: np.ndarray) -> np.ndarray:
        """Interpolation weights (S, shape) of the corners at unit-square coordinates ``uv``
        (S, 2) of a piece (triangle: ``(sqrt(u1), u2)`` mapped uniformly in area; parallelogram:
        bilinear), positions ``weights @ corners``."""
        u, v = uv[:, 0], uv[:, 1]
        if self.shape == 3:
            su = np.sqrt(u)
            return np.stack([1.0 - su, v * su, su * (1.0 - v)], axis=-1)
        return _bilinear(u, v)

    def rule(self) -> tuple[np.ndarray, np.ndarray]:
        """A degree-5 quadrature rule on a piece: corner weights of its points (Q, shape) and
        its weights (Q,), summing to 1 (triangle: Radon's 7 points; parallelogram: 3 x 3
        Gauss-Legendre: module constants, the same for every cell)."""
        if self.shape == 3:
            return _Q7_POINTS, _Q7_WEIGHTS
        return _Q9_POINTS, _Q9_WEIGHTS


def _unique_rows(pts: np.ndarray, size: float) -> tuple[np.ndarray, np.ndarray]:
    """Distinct points (rounded to 1e-9 of ``size``): representatives' indices and the inverse."""
    q = np.round(pts / (1e-9 * size)).astype(np.int64)
    _, first, inverse = np.unique(q, axis=0, return_index=True, return_inverse=True)
    return first, inverse.reshape(-1)


class _Refiner:
    """The adaptive penumbra refinement of :meth:`AreaModel.direct_illuminance_detailed` for one
    emitter (set-up shared by every chunk of receivers)."""

    def __init__(self, cells: _Cells, level0: int, max_depth: int, budget_tests: int = 0) -> None:
        self.c = cells
        self.M = cells.M
        self.S = cells.shape
        self.level0 = level0
        self.max_depth = max_depth
        self.N = 1 << max_depth  # global lattice resolution: every level's corners are on it
        # level-0 lattice points: one id per distinct position (shared by neighbouring cells)
        n0 = 1 << level0
        ab = cells.lattice(level0)
        t_idx = np.repeat(np.arange(self.M), len(ab))
        ab_all = np.tile(ab, (self.M, 1))
        first, inverse = _unique_rows(cells.points(t_idx, ab_all, n0), cells.size)
        self.U = len(first)
        self.id0 = np.full((self.M, n0 + 1, n0 + 1), -1, dtype=np.int64)
        self.id0[t_idx, ab_all[:, 0], ab_all[:, 1]] = inverse
        self.rep_cell = t_idx[first]  # the representative (cell, lattice point) casting each id
        self.rep_ab = ab_all[first] * (self.N >> level0)
        self.key_span = self.U + self.M * (self.N + 1) ** 2
        self.p0 = cells.pieces(level0)
        self.n_pieces0 = self.M * len(self.p0[0])
        self.M_front_pieces = cells.M_front * len(self.p0[0])
        # a split's new corner rays, at most, plus 3 more final samples in reserve: with the
        # midpoints inferred on agreeing edges (2; 3 with a parallelogram's centre), or all of them
        self.split_cost = 5 if self.S == 3 else 6
        self.split_cost_full = 6 if self.S == 3 else 8
        self.tests = max(1, budget_tests // max(self.M_front_pieces, 1)) if budget_tests > 0 else 0

    # -------------------------------------------------------------- keys and corner positions
    def _keys(self, t: np.ndarray, ab: np.ndarray) -> np.ndarray:
        """Vertex keys (without receiver) of lattice points ``ab`` (..., 2) on the global lattice."""
        s0 = self.N >> self.level0
        on0 = (ab[..., 0] % s0 == 0) & (ab[..., 1] % s0 == 0)
        k0 = self.id0[t, np.where(on0, ab[..., 0] // s0, 0), np.where(on0, ab[..., 1] // s0, 0)]
        kk = self.U + (t * (self.N + 1) + ab[..., 0]) * (self.N + 1) + ab[..., 1]
        return np.where(on0, k0, kk)

    def _target(self, key: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Ray target (pulled into its cell, see ``_CORNER_PULL``) and cell of vertex keys."""
        k0 = key < self.U
        kk = np.where(k0, 0, key - self.U)
        r = np.where(k0, key, 0)
        t = np.where(k0, self.rep_cell[r], kk // (self.N + 1) ** 2)
        a = np.where(k0, self.rep_ab[r, 0], (kk // (self.N + 1)) % (self.N + 1))
        b = np.where(k0, self.rep_ab[r, 1], kk % (self.N + 1))
        p = self.c.points(t, np.stack([a, b], axis=-1), self.N)
        return p + _CORNER_PULL * (self.c.centroid[t] - p), t

    # -------------------------------------------------------------- the refinement
    def run(self, x: np.ndarray, nx: np.ndarray, G: np.ndarray, caster: RayCaster, rng: np.random.Generator,
            budget: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Refine for receivers ``x`` (Q, 3) with normals ``nx`` and exact per-cell factors
        ``G`` (Q, M); returns per receiver the visible factor sum E/L (sr), its standard error
        (sr), whether it is exact, and whether no piece was blocked or mixed (untouched).

        Evidence of a piece: the rays to its corners and the test rays (:attr:`tests` random,
        stratified points per initial piece, cast once) that fall inside it.  The mixed pieces
        form a frontier: each round splits, per receiver, the frontier pieces with the largest
        contribution that the budget allows (whatever their level), casts the new corners (one
        Embree call) and classifies the children; the rest wait for the next round.  It ends
        when no receiver can afford a split (or every mixed piece is at ``max_depth``)."""
        Q, N, c = len(x), self.N, self.c
        self._x, self._nx, self._caster, self._Q = x, nx, caster, Q
        self._used = np.zeros(Q, dtype=np.int64)
        self._ck = np.zeros(0, dtype=np.int64)
        self._cv = np.zeros(0, dtype=np.int8)
        acc = np.zeros(Q)
        touched = np.zeros(Q, dtype=bool)
        # the initial level: every piece of every cell the receiver sees
        i0, j0, d0 = self.p0
        r_idx, t_idx = np.nonzero(G > 0)
        K0 = len(i0)
        new = dict(rec=np.repeat(r_idx, K0), t=np.repeat(t_idx, K0), i=np.tile(i0, len(r_idx)),
                   j=np.tile(j0, len(r_idx)), down=np.tile(d0, len(r_idx)),
                   lu=np.full(K0 * len(r_idx), self.level0, dtype=np.int64),
                   lv=np.full(K0 * len(r_idx), self.level0, dtype=np.int64),
                   trust=np.ones(K0 * len(r_idx), dtype=bool))
        tests = None
        front = None  # mixed pieces waiting: the same fields plus ab, corners, vis, g, free
        check = None  # uniform pieces that must be verified by a sample (see below)
        while True:
            p = new
            if len(p["rec"]):
                ab = c.piece_ab(p["i"], p["j"], p["down"], p["lu"], p["lv"], N)
                corners = c.points(p["t"][:, None], ab, N)
                first = tests is None
                if first and K0 == 1:  # the initial pieces are the cells: their factors are G's
                    g = G[p["rec"], p["t"]]
                else:
                    g = c.factors(x, nx, corners, p["rec"])
                keep = g > 0  # a piece the receiver does not see contributes nothing
                p = {k: v[keep] for k, v in p.items()}
                p.update(ab=ab[keep], corners=corners[keep], g=g[keep])
                if first:
                    tests = self._test_rays(p, rng)
                keys = p["rec"][:, None] * self.key_span + self._keys(p["t"][:, None], p["ab"])
                vis = self._lookup(keys)  # casts the corners not yet known (one Embree call)
                if first:  # the test rays were cast piece by piece into exactly these pieces
                    tv = tests["v"].reshape(len(p["rec"]), -1) if self.tests and len(p["rec"]) else None
                    seen1 = (tv == 1).any(axis=1) if tv is not None else np.zeros(len(p["rec"]), bool)
                    seen0 = (tv == 0).any(axis=1) if tv is not None else np.zeros(len(p["rec"]), bool)
                else:
                    seen1, seen0 = self._test_evidence(p, tests)
                # corners below the receiver's horizon (2) go with the others: the part of a
                # piece the receiver sees is spanned by its corners above the horizon
                c_lit = ((vis == 1) | (vis == 2)).all(axis=1)
                c_dark = ((vis == 0) | (vis == 2)).all(axis=1)
                lit = c_lit & ~seen0
                dark = c_dark & ~seen1
                # a uniform child of a piece that only its test rays found mixed (a shadow inside
                # it, between its corners) is not trusted: it is kept for a verifying sample
                doubt = ~p["trust"] & (lit | dark)
                p["wq"] = np.ones(len(doubt))
                p["share"] = doubt.copy()  # sampled like a mixed piece (in proportion to g)
                p["kfix"] = np.zeros(len(doubt), dtype=np.int64)
                if first:  # initial uniform pieces: verified by budget // 8 samples in proportion to g
                    uni = lit | dark
                    gu = np.bincount(p["rec"][uni], weights=p["g"][uni], minlength=Q)
                    e = np.where(uni, (budget // VERIFY_SHARE) * p["g"] / np.maximum(gu[p["rec"]], 1e-300), 0.0)
                    pick = uni & ((e >= 1.0) | (rng.random(len(e)) < e))  # fewer than one: with probability e
                    doubt |= pick
                    p["wq"] = np.where(pick & (e < 1.0), 1.0 / np.maximum(e, 1e-300), 1.0)
                    p["kfix"] = np.where(pick, np.maximum(np.floor(e), 1), 0).astype(np.int64)
                touched[p["rec"][~lit]] = True  # some piece blocked or mixed (verified lit ones are not)
                lit, dark = lit & ~doubt, dark & ~doubt
                acc += np.bincount(p["rec"][lit], weights=p["g"][lit], minlength=Q)
                mixed = ~(lit | dark | doubt)
                p["share"] |= mixed
                p["vis"] = vis
                p["free"] = ~(c_lit | c_dark)  # its corners disagree: midpoints may be inferred
                dq = {k: v[doubt] for k, v in p.items()}
                check = dq if check is None else {k: np.concatenate([check[k], dq[k]]) for k in check}
                p = {k: v[mixed] for k, v in p.items()}
                front = p if front is None else {k: np.concatenate([front[k], p[k]]) for k in front}
            if front is None or not len(front["rec"]):
                break
            rec, g = front["rec"], front["g"]
            axis = c.split_axis(front["lu"], front["lv"], front["t"], self.max_depth)
            # cost of a split: its new corner rays (at most) plus the extra final samples in
            # reserve (one per further child)
            cost = np.where(axis > 0, 3, np.where(front["free"], self.split_cost, self.split_cost_full))
            reserve = (np.bincount(rec, minlength=Q) + np.bincount(check["rec"], minlength=Q)
                       + np.bincount(check["rec"], weights=np.maximum(check["kfix"] - 1, 0), minlength=Q).astype(np.int64))
            avail = np.maximum(budget - self._used - reserve, 0)
            split = _fits_within(rec, -g, cost, avail) & (axis >= 0)
            if not split.any():
                break
            sp = {k: v[split] for k, v in front.items()}
            ax = axis[split]
            front = {k: v[~split] for k, v in front.items()}
            edges = np.ones((len(ax), self.S), dtype=bool)  # the edges whose midpoints are new
            if self.S == 4:
                edges[ax == 1] = [True, False, True, False]
                edges[ax == 2] = [False, True, False, True]
            self._infer_midpoints(sp["rec"], sp["t"], sp["ab"], sp["vis"], edges & sp["free"][:, None])
            par, ci, cj, cd, clu, clv = c.split(sp["i"], sp["j"], sp["down"], sp["lu"], sp["lv"], ax)
            new = dict(rec=sp["rec"][par], t=sp["t"][par], i=ci, j=cj, down=cd, lu=clu, lv=clv,
                       trust=sp["free"][par])
        val = acc.copy()
        var = np.zeros(Q)
        exact = np.ones(Q, dtype=bool)
        fin = [d for d in (front, check) if d is not None and len(d["rec"])]
        if fin:
            fr, ft, fc, fv, fg, fw, fs, fk = (np.concatenate([d[k] for d in fin])
                                              for k in ("rec", "t", "corners", "vis", "g", "wq", "share", "kfix"))
            n_mixed = len(front["rec"]) if front is not None else 0
            fm = np.arange(len(fr)) < n_mixed
            fval, fvar, agree = self._sample_final(fr, ft, fc, fv, fg, np.maximum(budget - self._used, 0), rng,
                                                   weight=fw, mixed=fs, fixed=np.where(fs, 0, fk))
            val += fval
            var += fvar
            exact = (np.bincount(fr[fm], minlength=Q) == 0) & agree
        return val, np.sqrt(var), exact, ~touched & exact

    def _test_rays(self, p: dict, rng: np.random.Generator) -> dict:
        """Cast :attr:`tests` stratified random test rays into each initial piece of ``p`` (one
        Embree call); returns their receiver, cell, global lattice coordinates (continuous) and
        values (1 visible, 0 blocked, 2 below the horizon: not cast)."""
        T, K = self.tests, len(p["rec"])
        empty = dict(rec=np.zeros(0, np.int64), t=np.zeros(0, np.int64), ab=np.zeros((0, 2)),
                     v=np.zeros(0, np.int8))
        if T == 0 or K == 0:
            return empty
        phi = self.c.basis(self._strata(p, T, rng).reshape(-1, 2))  # (K T, S)
        ab = np.einsum("ns,nsk->nk", phi, np.repeat(p["ab"], T, axis=0).astype(np.float64))
        rec, t = np.repeat(p["rec"], T), np.repeat(p["t"], T)
        y = self.c.points(t, ab, self.N)
        x, nx = self._x[rec], self._nx[rec]
        v = np.full(len(rec), 2, dtype=np.int8)
        above = np.flatnonzero(np.einsum("ij,ij->i", y - x, nx) > 0.0)
        if len(above):
            v[above] = ~self._caster.occluded(x[above], y[above], normals=nx[above],
                                              target_normals=self.c.normal[t[above]])
            self._used += np.bincount(rec[above], minlength=self._Q)
        return dict(rec=rec, t=t, ab=ab, v=v)

    def _strata(self, p: dict, T: int, rng: np.random.Generator) -> np.ndarray:
        """``T`` jittered points (K, T, 2) in each piece's unit square, on an ``m_u x m_v`` grid
        shaped like the piece (``m_u / m_v`` about its aspect along the map's two coordinates,
        so a thin piece is stratified along its length; the rest of ``T`` uniform)."""
        cn = p["corners"]
        if self.S == 4:
            lu = np.linalg.norm(cn[:, 1] - cn[:, 0], axis=1)
            lv = np.linalg.norm(cn[:, 3] - cn[:, 0], axis=1)
        else:  # u: from corner 0 towards edge 1-2 (its height); v: along edge 1-2
            e = cn[:, 2] - cn[:, 1]
            lv = np.linalg.norm(e, axis=1)
            lu = np.linalg.norm(np.cross(cn[:, 1] - cn[:, 0], e), axis=1) / np.maximum(lv, 1e-300)
        aspect = lu / np.maximum(lv, 1e-300)
        mu = np.clip(np.floor(np.sqrt(T * aspect)), 1, T).astype(np.int64)
        mv = np.maximum(T // mu, 1)
        out = rng.random((len(cn), T, 2))
        shape_key = mu * (T + 1) + mv
        keys = np.unique(shape_key)
        for key in keys:  # few distinct grid shapes (often one: equal pieces of one emitter)
            a, b = divmod(int(key), T + 1)
            sel = slice(None) if len(keys) == 1 else np.flatnonzero(shape_key == key)
            n = int(a * b)
            gi, gj = np.meshgrid(np.arange(a), np.arange(b), indexing="ij")
            grid = np.stack([gi.ravel() / a, gj.ravel() / b], axis=-1)  # (n, 2) cell origins
            out[sel, :n] = grid[None] + out[sel, :n] / np.array([a, b])
        return out

    def _test_evidence(self, p: dict, tests: dict) -> tuple[np.ndarray, np.ndarray]:
        """For each piece of ``p``: whether a test ray inside it arrived, and whether one was
        blocked (K,), matching the rays' lattice coordinates to the pieces on each level."""
        K = len(p["rec"])
        seen1 = np.zeros(K, dtype=bool)
        seen0 = np.zeros(K, dtype=bool)
        use = tests["v"] < 2
        if not use.any() or K == 0:
            return seen1, seen0
        tr, tt, tab, tv = tests["rec"][use], tests["t"][use], tests["ab"][use], tests["v"][use]
        N, M, D = self.N, self.M, self.max_depth + 1

        def key(rec, t, lu, lv, i, j, down):
            return ((((((rec * M + t) * D + lu) * D + lv) * N + i) * N + j) * 2 + down).astype(np.int64)

        pk = key(p["rec"], p["t"], p["lu"], p["lv"], p["i"], p["j"], p["down"].astype(np.int64))
        order = np.argsort(pk)
        spk = pk[order]
        for lu, lv in np.unique(np.stack([p["lu"], p["lv"]], axis=1), axis=0):  # levels in this round
            su, sv = float(N >> int(lu)), float(N >> int(lv))
            ua, ub = tab[:, 0] / su, tab[:, 1] / sv
            i = np.clip(np.floor(ua), 0, (1 << int(lu)) - 1).astype(np.int64)
            j = np.clip(np.floor(ub), 0, (1 << int(lv)) - 1).astype(np.int64)
            down = np.zeros(len(i), bool)
            if self.S == 3:  # an up piece needs i + j <= n - 1; a down one i + j <= n - 2
                down = ((ua - i) + (ub - j) > 1.0) & ((i + j) <= (1 << int(lu)) - 2)
            tk = key(tr, tt, np.full(len(tr), lu), np.full(len(tr), lv), i, j, down.astype(np.int64))
            pos = np.clip(np.searchsorted(spk, tk), 0, len(spk) - 1)
            hit = spk[pos] == tk
            idx = order[pos[hit]]
            seen1[idx[tv[hit] == 1]] = True
            seen0[idx[tv[hit] == 0]] = True
        return seen1, seen0

    def _lookup(self, keys: np.ndarray) -> np.ndarray:
        """Corner values (1 visible, 0 blocked, 2 below the receiver's horizon) of vertex keys
        (..., with the receiver); the unknown ones are cast now, once each, in one call."""
        ck = self._ck
        if len(ck):
            pos = np.searchsorted(ck, keys)
            new = np.unique(keys[~(ck[np.minimum(pos, len(ck) - 1)] == keys)])
        else:  # the first corners: receiver-major, so sorting each row often sorts them all
            flat = np.sort(keys, axis=-1).ravel() if keys.size else keys.ravel()
            new = flat if (np.diff(flat) > 0).all() else np.unique(flat)
        if len(new):
            x, nx = self._x, self._nx
            nr = new // self.key_span
            y, ty = self._target(new % self.key_span)
            above = np.einsum("ij,ij->i", y - x[nr], nx[nr]) > 0.0
            v = np.full(len(new), 2, dtype=np.int8)  # below the horizon: not cast
            ca = np.flatnonzero(above)
            if len(ca):
                v[ca] = ~self._caster.occluded(x[nr[ca]], y[ca], normals=nx[nr[ca]],
                                               target_normals=self.c.normal[ty[ca]])
                self._used += np.bincount(nr[ca], minlength=self._Q)
            self._insert(new, v)
        return self._cv[np.searchsorted(self._ck, keys)]

    def _insert(self, keys: np.ndarray, values: np.ndarray) -> None:
        """Add distinct new vertex keys and their values to the sorted cache."""
        allk = np.concatenate([self._ck, keys])
        order = np.argsort(allk, kind="stable")
        self._ck, self._cv = allk[order], np.concatenate([self._cv, values])[order]

    def _infer_midpoints(self, rec: np.ndarray, t: np.ndarray, ab: np.ndarray, vis: np.ndarray,
                         edges: np.ndarray) -> None:
        """Before splitting pieces (corners ``ab`` (K, S, 2) on the global lattice, values
        ``vis`` (K, S)): an edge whose two ends agree (both visible or both blocked) takes their
        value at its midpoint without a ray, as a piece whose corners agree is taken as
        uniform; a straight shadow edge crosses a piece through edges whose ends differ, and
        only their midpoints (and a parallelogram's centre) are cast, as the children's corners.
        ``edges`` (K, S): the edges being halved (edge k runs from corner k to corner k + 1) whose
        midpoints may be inferred (the caller passes none for a piece whose corners agree)."""
        a = np.arange(self.S)
        b = np.roll(a, -1)
        agree = (vis[:, a] == vis[:, b]) & (vis[:, a] < 2) & edges  # (K, S) per edge
        mid = (ab[:, a] + ab[:, b]) // 2  # integer on the global lattice (level < max_depth)
        keys = rec[:, None] * self.key_span + self._keys(t[:, None], mid)
        kk, first = np.unique(keys[agree], return_index=True)
        if not len(kk):
            return
        vv = vis[:, a][agree][first]
        ck = self._ck
        pos = np.searchsorted(ck, kk)
        known = (ck[np.minimum(pos, len(ck) - 1)] == kk) if len(ck) else np.zeros(len(kk), dtype=bool)
        self._insert(kk[~known], vv[~known])

    def _sample_final(self, rec: np.ndarray, t: np.ndarray, corners: np.ndarray, cvis: np.ndarray,
                      g: np.ndarray, avail: np.ndarray, rng: np.random.Generator,
                      weight: np.ndarray | None = None, mixed: np.ndarray | None = None,
                      fixed: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Sampled estimates on the pieces left mixed (and the doubted uniform ones): receiver
        ``rec`` (F,), cell ``t``, corners (F, S, 3) and their values ``cvis`` (F, S), exact
        factors ``g`` (F,); ``avail`` (Q,) rays left per receiver; ``weight`` (F,) of each
        piece's sampled correction (``1 / q`` for a piece verified with probability ``q``);
        ``mixed`` (F,): the piece is mixed or doubted (these share the samples left, at least
        one each, in proportion to ``g``); ``fixed`` (F,): samples of each verified uniform
        piece.  Returns the sampled factor sum (Q,), its variance (Q,), sr and sr^2, and
        whether every sample of the receiver agreed with its control variate (Q,): a verified
        uniform piece whose sample agrees contributes exactly its contour integral.

        A piece's visible factor ``int_P w V dA`` (``w = cos cos / r^2``, so ``int_P w dA = g``)
        is estimated without bias as ``int_P w c dA + (A / k) sum_s w_s (V_s - c(y_s))`` from
        ``k`` samples stratified over its area in bands along the shadow edge the corners
        suggest (:func:`_orient`): ``c`` interpolates the corner values linearly
        (bilinearly on a parallelogram), a control variate so the samples only correct the
        corners' guess, and ``int_P w c dA`` is ``g`` times the ``w``-weighted mean of ``c``
        from a degree-5 rule (:meth:`_Cells.rule`); where the corners above the receiver's
        horizon agree ``c`` is their value, exactly; a piece whose corners disagree and one of
        which is below the horizon uses ``c = 0``."""
        x, nx, caster, Q, cl = self._x, self._nx, self._caster, self._Q, self.c
        F = len(rec)
        weight = np.ones(F) if weight is None else weight
        mixed = np.ones(F, dtype=bool) if mixed is None else mixed
        fixed = np.zeros(F, dtype=np.int64) if fixed is None else np.where(mixed, 0, np.maximum(fixed, 1))
        k = np.where(mixed, _allocate(rec, np.where(mixed, g, 0.0),
                                      avail - np.bincount(rec, weights=fixed, minlength=Q).astype(np.int64), Q,
                                      mixed), fixed)
        corners, cvis = _orient(corners, cvis)
        piece = np.repeat(np.arange(F), k)
        start = np.cumsum(k) - k
        s = np.arange(len(piece)) - start[piece]
        uv = np.stack([(s + rng.random(len(piece))) / k[piece], rng.random(len(piece))], axis=-1)  # strata in u
        phi = cl.basis(uv)  # (n, S), uniform in area
        y = np.einsum("sk,skc->sc", phi, corners[piece])
        m = cl.normal[t[piece]]
        xr, nr = x[rec[piece]], nx[rec[piece]]
        e1 = corners[:, 1] - corners[:, 0]
        e2 = corners[:, -1] - corners[:, 0]
        area = np.linalg.norm(np.cross(e1, e2), axis=1) * (0.5 if self.S == 3 else 1.0)
        w = _kernel(xr, nr, y, m) * area[piece]  # one sample's estimate of int_P w dA
        vis = (~caster.occluded(xr, y, normals=nr, target_normals=m)).astype(np.float64)
        known = (cvis < 2).all(axis=1)
        cval = np.where(known[:, None], cvis, 0).astype(np.float64)
        # corners that agree (those below the horizon aside): c is that constant, exactly
        k1, k0 = (cvis == 1).any(axis=1), (cvis == 0).any(axis=1)
        flat = k1 ^ k0
        cval = np.where(flat[:, None], k1[:, None].astype(np.float64), cval)
        # the w-weighted mean of c: the corners' common value where they agree (most pieces:
        # the verified uniform ones), else from the quadrature rule on the piece
        cbar = cval[:, 0].copy()
        mix = np.flatnonzero(~flat)
        if len(mix):
            qp, qw = cl.rule()
            nq = len(qw)
            rm, cm, cv = rec[mix], corners[mix], cval[mix]
            wq = _kernel(np.repeat(x[rm], nq, 0), np.repeat(nx[rm], nq, 0),
                         np.einsum("qk,fkc->fqc", qp, cm).reshape(-1, 3),
                         np.repeat(cl.normal[t[mix]], nq, 0)).reshape(len(mix), nq) * qw[None]
            wsum = wq.sum(axis=1)
            cbar[mix] = np.where(wsum > 0, np.einsum("fq,qk,fk->f", wq, qp, cv) / np.maximum(wsum, 1e-300),
                                 cv.mean(axis=1))
        cy = np.where(flat[piece], cval[piece, 0], np.einsum("sk,sk->s", phi, cval[piece]))
        term = w * (vis - cy)  # each stratum's correction
        corr = weight * np.bincount(piece, weights=term, minlength=F) / k
        val = g * cbar + corr
        # within-piece variance: pairs of neighbouring strata (collapsed strata)
        a = np.flatnonzero((s % 2 == 0) & (s + 1 < k[piece]))
        var = weight ** 2 * np.bincount(piece[a], weights=(term[a] - term[a + 1]) ** 2, minlength=F) / (k * k)
        # single-sample pieces: paired with another of the same receiver, a lone one at g^2 / 4
        one = np.flatnonzero(k == 1)
        if len(one):
            order = one[np.lexsort((-g[one], mixed[one], rec[one]))]  # pairs within a kind
            rr = rec[order]
            grp = 2 * rr + mixed[order]
            rank = _rank_within(grp, np.arange(len(rr)))
            cnt = np.bincount(grp, minlength=2 * Q)[grp]
            head = np.flatnonzero((rank % 2 == 0) & (rank + 1 < cnt))
            pa, pb = order[head], order[head + 1]
            var[pa] = (corr[pa] - corr[pb]) ** 2
            lone = order[(rank % 2 == 0) & (rank + 1 == cnt)]
            var[lone] = np.where(mixed[lone], 0.25 * g[lone] ** 2, corr[lone] ** 2)
        agree = np.bincount(rec[piece], weights=(term != 0), minlength=Q) == 0
        return np.bincount(rec, weights=val, minlength=Q), np.bincount(rec, weights=var, minlength=Q), agree


# 7-point degree-5 rule on a triangle (Radon): barycentric points and weights (sum 1)
_A1, _B1 = 0.0597158717897698, 0.4701420641051151
_A2, _B2 = 0.7974269853530873, 0.1012865073234563
_Q7_POINTS = np.array([[1 / 3, 1 / 3, 1 / 3],
                       [_A1, _B1, _B1], [_B1, _A1, _B1], [_B1, _B1, _A1],
                       [_A2, _B2, _B2], [_B2, _A2, _B2], [_B2, _B2, _A2]])
_Q7_WEIGHTS = np.array([0.225] + [0.1323941527885062] * 3 + [0.1259391805448271] * 3)


def _bilinear(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Bilinear weights (S, 4) of a parallelogram's corners at unit-square coordinates."""
    return np.stack([(1 - u) * (1 - v), u * (1 - v), u * v, (1 - u) * v], axis=-1)


def _gauss_square_rule() -> tuple[np.ndarray, np.ndarray]:
    """3 x 3 Gauss-Legendre on the unit square: corner weights (9, 4) and weights (9,)."""
    x, w = np.polynomial.legendre.leggauss(3)
    x, w = 0.5 * (x + 1.0), 0.5 * w
    U, V = np.meshgrid(x, x, indexing="ij")
    return _bilinear(U.ravel(), V.ravel()), np.outer(w, w).ravel()


_Q9_POINTS, _Q9_WEIGHTS = _gauss_square_rule()


def _kernel(x: np.ndarray, nx: np.ndarray, y: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``cos_r cos_e / r^2`` (1/m^2) from receivers ``x`` with normals ``nx`` to emitter points
    ``y`` with emitting normals ``m``, row by row; 0 behind either."""
    d = y - x
    r2 = np.einsum("ij,ij->i", d, d)
    return (np.maximum(np.einsum("ij,ij->i", d, nx), 0.0) * np.maximum(-np.einsum("ij,ij->i", d, m), 0.0)
            / np.maximum(r2, 1e-300) ** 2)


def _orient(corners: np.ndarray, cvis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cyclically rotate each mixed piece's corners (K, S, 3) and values (K, S) so that the
    sampling strata (bands of constant first coordinate: for a triangle parallel to the edge
    opposite corner 0, for a parallelogram parallel to its edge 0-3) run along the shadow edge
    the corners suggest: a triangle's odd corner out first; a parallelogram whose values change
    along its edge 0-3 turned by one corner.  Rotation keeps the winding."""
    K, S = cvis.shape
    v = cvis.astype(np.int64)
    if S == 3:
        odd = np.where(v[:, 1] == v[:, 2], 0, np.where(v[:, 0] == v[:, 2], 1, 2))
    else:
        along_u = np.abs(v[:, 1] - v[:, 0]) + np.abs(v[:, 2] - v[:, 3])
        along_v = np.abs(v[:, 3] - v[:, 0]) + np.abs(v[:, 2] - v[:, 1])
        odd = (along_v > along_u).astype(np.int64)
    turn = np.flatnonzero(odd)  # odd 0 (all whose corners agree, most of the pieces) stay as they are
    if not len(turn):
        return corners, cvis
    corners, cvis = corners.copy(), cvis.copy()
    idx = (odd[turn, None] + np.arange(S)[None]) % S
    corners[turn] = np.take_along_axis(corners[turn], idx[..., None], axis=1)
    cvis[turn] = np.take_along_axis(cvis[turn], idx, axis=1)
    return corners, cvis


def _allocate(rec: np.ndarray, g: np.ndarray, avail: np.ndarray, Q: int,
              among: np.ndarray | None = None) -> np.ndarray:
    """Samples per final piece (of those in ``among``, default all): one each, the rest of
    each receiver's ``avail`` in proportion to the pieces' exact factors ``g`` (largest
    remainders first), so that the variance ``sum g^2 sigma^2 / k`` of similar mixed pieces is
    smallest (Neyman allocation)."""
    among = np.ones(len(rec), dtype=bool) if among is None else among
    nf = np.bincount(rec[among], minlength=Q)
    rest = np.maximum(avail - nf, 0)
    G = np.bincount(rec, weights=g, minlength=Q)
    share = rest[rec] * g / np.maximum(G[rec], 1e-300)
    k = 1 + np.floor(share).astype(np.int64)
    left = rest - np.bincount(rec, weights=k - 1, minlength=Q).astype(np.int64)
    return k + (_rank_within(rec, -(share - np.floor(share))) < left[rec])


def _fits_within(group: np.ndarray, key: np.ndarray, cost: np.ndarray, avail: np.ndarray) -> np.ndarray:
    """Greedy selection per group: in ascending ``key``, take elements while their cumulative
    ``cost`` stays within the group's ``avail`` (indexed by group)."""
    if not len(group):
        return np.zeros(0, dtype=bool)
    order = np.lexsort((key, group))
    g = group[order]
    cs = np.cumsum(cost[order])
    start = np.searchsorted(g, g, side="left")
    before = np.where(start > 0, cs[np.maximum(start - 1, 0)], 0)
    out = np.empty(len(group), dtype=bool)
    out[order] = (cs - before) <= avail[g]
    return out


def _rank_within(group: np.ndarray, key: np.ndarray) -> np.ndarray:
    """Rank (0, 1, ...) of each element within its group by ascending ``key`` (ties in order)."""
    if not len(group):
        return np.zeros(0, dtype=np.int64)
    order = np.lexsort((key, group))
    g = group[order]
    start = np.searchsorted(g, g, side="left")
    rank = np.empty(len(group), dtype=np.int64)
    rank[order] = np.arange(len(group)) - start
    return rank
