"""Many luminaires at bounded error: each receiver evaluates the luminaires that matter.

For every (receiver, luminaire) pair an **influence bound** ``b`` (an upper bound of the
unoccluded direct illuminance that luminaire can produce at that receiver, lx) is computed from
a few numbers per luminaire -- vectorised over receivers, no shadow rays, no contour integrals:

* **Lambertian area emitters** (luminance ``L = Phi / (pi A)``, bounding sphere of centre ``c``
  and radius ``r`` around the emitting triangles, receiver at distance ``d = |c - x|``, receiver
  normal ``n_r``): every emitter point ``y`` has ``|y - x| >= d - r`` and
  ``n_r . (y - x) <= n_r . (c - x) + r``, so ``cos theta_r <= k_r = clip((n_r . (c - x) + r) / (d - r), 0, 1)``.
  For a **planar** emitter (all triangles share the plane normal ``m``), ``cos theta_e = h / |y - x|``
  with ``h = m . (x - c)`` (``|h|`` when two-sided; 0 behind a one-sided emitter), so the contour
  integral is at most ``L A_1 h k_r / (d - r)^3`` (``A_1`` one face's area); for other shapes at
  most ``L A k_r / (d - r)^2``.  Either is capped by ``pi L`` (the projected solid angle of a
  hemisphere), which also covers ``d <= r``.
* **point, sphere and photometric** luminaires: ``I_max k_r / (d - r)^2`` with ``I_max`` the
  largest intensity (``Phi / 4 pi`` isotropic; the web's largest table value -- its bilinear
  interpolant never exceeds it -- times the flux scale), ``r`` the sphere radius or the
  opening's radius about the luminaire origin (the near-field sub-sources lie in it); a
  distribution of unknown kind is never culled (``b = inf``).

**Selection** (two passes, both vectorised; the evaluation is grouped by luminaire):

1. Per receiver, the luminaires are sorted by ``b``; the smallest ones are skipped as long as
   their bound sum ``S`` stays <= ``tol / PASS1_SAFETY`` x the kept ones' estimated unoccluded
   value (the centre-point rule for planar emitters, the bound for the others:
   :meth:`InfluenceBounds.bounds_and_estimates`).  The kept pairs are evaluated (shadow rays
   only for them): illuminance ``E``.
2. Receivers where ``S > tol E`` (the bounds over-estimate the kept ones' share, or the kept
   luminaires are hidden) skip only as many as keep ``S <= tol E`` with the ``E`` of pass 1
   (``E = 0``: none), and the newly kept pairs are evaluated.  ``E`` only grows, so afterwards
   **every receiver has S <= tol E** (E the computed direct illuminance; its shadow-ray noise
   is in ci95 separately).

Pairs whose bound is 0 (the luminaire's bounding sphere below the receiver's horizon, or the
receiver behind a one-sided planar emitter) are skipped at any tolerance > 0: they contribute
exactly nothing.  The kept pairs go through the luminaire's own evaluation unchanged (exact
contour integrals, adaptive penumbrae, the photometric near field with its quadrature bound):
culling never turns exact light into approximate light, it only leaves pairs out.

The skipped part is a **bound**, not an estimate: the computed value is low by at most the
skipped pairs' bounds (lx, kept per pair, so a flux scale applies to them exactly).  At sensors
they enter ci95 directly; the patches' (patch means of their points' bounds) are carried through
the inter-reflection by one more radiosity solve with them as its source, as the photometric
quadrature bound is (the operator ``(I - rho F)^-1 rho`` is positive).  Both together are the
``culling`` part of ci95 (``ci95_culling_lux``, :mod:`luxsim.error_budget`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..luminaires import LuminaireModel
from ..processes import MIN_TASKS, default_processes, map_in_processes
from ..raycast import default_threads, thread_pool
from ..luminaires.base import DirectResult

__all__ = ["InfluenceBounds", "influence_bounds", "CullReport", "culled_direct", "PASS1_SAFETY", "culling_summary",
           "budget_class", "MINOR_SHARE", "MINOR_CLASSES", "kept_pair_share"]

#: Pass 1 skips while the skipped bound sum is <= tol / PASS1_SAFETY of the kept pairs' estimated
#: unoccluded value (a margin for occlusion and the estimate's error; receivers that then miss
#: S <= tol E are re-opened by pass 2).
PASS1_SAFETY = 1.5

_PAIRS_PER_CHUNK = 1 << 18  # receiver x luminaire pairs per chunk of pass 1: its ~15 (P, J) temporaries stay in cache (2 MiB each)


@dataclass(frozen=True)
class InfluenceBounds:
    """Per-luminaire numbers of the influence bound (see the module docstring).

    Attributes
    ----------
    centre_m : ndarray (J, 3)
    radius_m : ndarray (J,)
    peak_lux_m2 : ndarray (J,)
        Area emitters: ``L A_1`` (planar) or ``L A`` (other), cd; points: ``I_max``, cd.
    cap_lux : ndarray (J,)
        Largest possible illuminance (``pi L`` for area emitters, inf for points), lx.
    plane_normal : ndarray (J, 3)
        Emitting normal of planar area emitters (zeros otherwise).
    planar : ndarray (J,), bool
    two_sided : ndarray (J,), bool
    """

    centre_m: np.ndarray
    radius_m: np.ndarray
    peak_lux_m2: np.ndarray
    cap_lux: np.ndarray
    plane_normal: np.ndarray
    planar: np.ndarray
    two_sided: np.ndarray

    def _pair_terms(self, points_m: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per pair (P, J): ``d^2 = |c - x|^2``, ``n_r . (c - x)`` and the planar emitter's height
        ``h`` (``|m . (x - c)|`` two-sided, else clipped at 0), component by component."""
        x = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
        nr = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
        c, m = self.centre_m, self.plane_normal
        vx = c[None, :, 0] - x[:, 0:1]
        vy = c[None, :, 1] - x[:, 1:2]
        vz = c[None, :, 2] - x[:, 2:3]
        d2 = vx * vx + vy * vy + vz * vz
        vn = vx * nr[:, 0:1] + vy * nr[:, 1:2] + vz * nr[:, 2:3]
        h = -(vx * m[None, :, 0] + vy * m[None, :, 1] + vz * m[None, :, 2])  # m . (x - c)
        h = np.where(self.two_sided[None], np.abs(h), np.maximum(h, 0.0))
        return d2, vn, h

    def _bounds_from(self, d2: np.ndarray, vn: np.ndarray, h: np.ndarray) -> np.ndarray:
        d = np.sqrt(d2)
        r = self.radius_m[None]
        gap = d - r
        far = gap > 0
        g = np.where(far, gap, 1.0)
        k_r = np.clip((vn + r) / g, 0.0, 1.0)
        geo = np.where(self.planar[None], h / g, 1.0)
        b = self.peak_lux_m2[None] * k_r * geo / (g * g)
        b = np.where(far, np.minimum(b, self.cap_lux[None]), self.cap_lux[None])
        return np.where(k_r > 0, b, np.where(far, 0.0, b))

    def bounds(self, points_m: np.ndarray, normals: np.ndarray) -> np.ndarray:
        """Influence bound of every luminaire at each receiver, lx, shape (P, J)."""
        return self._bounds_from(*self._pair_terms(points_m, normals))

    def bounds_and_estimates(self, points_m: np.ndarray, normals: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The bounds (P, J) and a cheap estimate of each pair's unoccluded value, lx.

        The estimate is the centre-point rule ``L A_1 cos_e cos_r / d^2`` for planar area
        emitters (exact in the far field) and the bound itself for every other luminaire
        (``I_max cos / d^2`` is already an estimate from above) and inside the bounding sphere.
        It only guides the first pass (:func:`culled_direct`); the stated bound never rests on it.
        """
        d2, vn, h = self._pair_terms(points_m, normals)
        b = self._bounds_from(d2, vn, h)
        with np.errstate(divide="ignore", invalid="ignore"):
            est = self.peak_lux_m2[None] * h * np.maximum(vn, 0.0) / (d2 * d2)
        use = self.planar[None] & (d2 > self.radius_m[None] ** 2)
        return b, np.where(use, np.minimum(est, b), b)


def _intensity_max_cd(model: LuminaireModel) -> float:
    """Largest far-field intensity of a point-like model, cd (inf when unknown: never culled).

    A photometric web's bilinear interpolant never exceeds its largest tabulated value
    (``peak_cd``; a lamp-tilt factor is already in the table); a UsdLux-shaped distribution is
    ``I0 x base x shaping`` with ``base <= 1``, a cone factor ``<= 1`` and a focus factor
    ``<= max(1, focusTint)``.
    """
    lum = model.luminaire
    dist = lum.distribution
    if dist is None:
        return lum.flux_lm / (4.0 * np.pi)
    dflux = float(getattr(dist, "flux_lm", 0.0))
    scale = lum.flux_lm / dflux if dflux > 0 else 0.0
    shaping = getattr(dist, "shaping", None)
    if shaping is not None and hasattr(dist, "i0_cd"):
        return scale * float(dist.i0_cd) * max(1.0, float(getattr(shaping, "focus_tint", 1.0)))
    peak = getattr(dist, "peak_cd", None)
    if peak is None:
        return np.inf
    return scale * float(peak)


def influence_bounds(models: list[LuminaireModel]) -> InfluenceBounds:
    """The per-luminaire numbers of the influence bound.

    Parameters
    ----------
    models : list of LuminaireModel

    Returns
    -------
    InfluenceBounds
    """
    J = len(models)
    centre = np.zeros((J, 3))
    radius = np.zeros(J)
    peak = np.zeros(J)
    cap = np.full(J, np.inf)
    plane = np.zeros((J, 3))
    planar = np.zeros(J, dtype=bool)
    two = np.zeros(J, dtype=bool)
    for j, m in enumerate(models):  # per luminaire, O(J)
        lum = m.luminaire
        tri = lum.triangles_m
        if m.flux_lm == 0:
            centre[j] = lum.position_m
            cap[j] = 0.0
            continue
        if m.name == "area":
            pts = tri.reshape(-1, 3)
            centre[j] = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
            radius[j] = float(np.linalg.norm(pts - centre[j], axis=1).max())
            A = lum.emitting_area_m2
            L = m.flux_lm / (np.pi * A)
            cap[j] = np.pi * L
            nrm = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            nrm = nrm / np.linalg.norm(nrm, axis=1, keepdims=True)
            n0 = nrm[0]
            flat = (np.all(nrm @ n0 > 1.0 - 1e-9)
                    and np.abs((pts - centre[j]) @ n0).max() <= 1e-9 * max(radius[j], 1e-12))
            two[j] = lum.two_sided
            if flat:
                planar[j] = True
                plane[j] = n0
                peak[j] = L * A / (2.0 if lum.two_sided else 1.0)
            else:
                peak[j] = L * A
        else:
            centre[j] = lum.position_m
            r = lum.radius_m
            if len(tri):
                r = max(r, float(np.linalg.norm(tri.reshape(-1, 3) - lum.position_m, axis=1).max()))
            radius[j] = r
            peak[j] = _intensity_max_cd(m)
    return InfluenceBounds(centre, radius, peak, cap, plane, planar, two)


@dataclass
class CullReport:
    """What light culling skipped at a set of receivers.

    Attributes
    ----------
    tolerance : float
        The stated relative bound: at every receiver the skipped part is <= tolerance x the
        computed direct illuminance (both summed over luminaires).
    skipped_bound_lux : ndarray (P, J)
        Influence bound of each skipped (receiver, luminaire) pair, lx (0 for evaluated pairs and
        for skipped pairs that provably contribute nothing): the computed value is low by at
        most the row sum.
    n_culled : ndarray (P,), int
        Luminaires skipped at each receiver (with a bound 0 or not).
    n_culled_positive : ndarray (P,), int
        Of those, the ones with a positive bound (the receiver's direct light is then bounded,
        not exact).
    achieved_relative : float
        max over receivers with E > 0 of skipped / E (<= tolerance; 0 when nothing was skipped).
    pairs_evaluated, pairs_total : int
    receivers_second_pass : int
        Receivers whose first-pass skip exceeded ``tolerance x E`` and were re-opened.
    roulette_share : float
        Russian roulette of minor pairs (:func:`culled_direct`), 0 when off.
    roulette_pairs, roulette_evaluated : int
        Minor kept pairs that went through the roulette, and those of them evaluated.
    roulette_variance_lux2 : ndarray (P,) or None
        The roulette's estimated variance of each receiver's direct illuminance (summed over
        luminaires), lx^2 (None without the roulette).
    """

    tolerance: float
    skipped_bound_lux: np.ndarray
    n_culled: np.ndarray
    n_culled_positive: np.ndarray
    achieved_relative: float
    pairs_evaluated: int
    pairs_total: int
    receivers_second_pass: int
    roulette_share: float = 0.0
    roulette_pairs: int = 0
    roulette_evaluated: int = 0
    roulette_variance_lux2: np.ndarray | None = None

    @property
    def luminaires_per_receiver(self) -> float:
        """Mean number of luminaires evaluated per receiver."""
        n = len(self.n_culled)
        return self.pairs_evaluated / n if n else 0.0

    def roulette_summary(self, E_lux: np.ndarray) -> dict:
        """The roulette's relative standard error of the receivers' direct illuminance ``E_lux``
        (P,), median and max over the lit receivers (zeros without the roulette)."""
        v = self.roulette_variance_lux2
        lit = np.asarray(E_lux) > 0
        if v is None or not lit.any():
            return {"roulette_rel_stderr_median": 0.0, "roulette_rel_stderr_max": 0.0}
        rel = np.sqrt(v[lit]) / np.asarray(E_lux)[lit]
        return {"roulette_rel_stderr_median": float(np.median(rel)), "roulette_rel_stderr_max": float(rel.max())}

    def to_dict(self) -> dict:
        """Scalars for results.json."""
        return {"tolerance": self.tolerance, "achieved_relative": self.achieved_relative,
                "luminaires_per_receiver": self.luminaires_per_receiver,
                "pairs_evaluated": int(self.pairs_evaluated), "pairs_total": int(self.pairs_total),
                "receivers_second_pass": int(self.receivers_second_pass),
                "roulette_share": float(self.roulette_share), "roulette_pairs": int(self.roulette_pairs),
                "roulette_evaluated": int(self.roulette_evaluated),
                "skipped_bound_max_lux": float(self.skipped_bound_lux.sum(axis=1).max())
                if self.skipped_bound_lux.size else 0.0}

    def mean_over(self, n_points: int) -> "CullReport":
        """The report of receivers grouped ``n_points`` at a time (patch means of their points).

        The mean of the points' bounds bounds the error of their mean; counts are per point.
        """
        k = max(int(n_points), 1)
        if k == 1:  # one point per patch: the means are the values themselves
            return self
        sk = self.skipped_bound_lux.reshape(-1, k, self.skipped_bound_lux.shape[1]).mean(axis=1)
        rv = self.roulette_variance_lux2
        rv = None if rv is None else rv.reshape(-1, k).sum(axis=1) / (k * k)  # variance of the mean of k points
        return CullReport(self.tolerance, sk, self.n_culled, self.n_culled_positive, self.achieved_relative,
                          self.pairs_evaluated, self.pairs_total, self.receivers_second_pass,
                          self.roulette_share, self.roulette_pairs, self.roulette_evaluated, rv)


def _seed_sequence(rng: np.random.Generator) -> np.random.SeedSequence:
    """The seed sequence behind ``rng`` (children spawned from it leave rng's stream untouched);
    for a generator without one, a sequence seeded by one draw of it."""
    bg = rng.bit_generator
    seq = getattr(bg, "seed_seq", None) or getattr(bg, "_seed_seq", None)
    if isinstance(seq, np.random.SeedSequence):
        return seq
    return np.random.SeedSequence(rng.integers(0, 2 ** 63, size=4).tolist())


#: Largest candidates per receiver that pass 1 sorts (:func:`first_pass_keep`): receivers whose
#: other luminaires' bounds already fit the skip rule sort only these.
FIRST_PASS_CANDIDATES = 128


def _keep_sorted(b: np.ndarray, est: np.ndarray, share: float, base_b: np.ndarray | float = 0.0,
                 base_e: np.ndarray | float = 0.0, total_e: np.ndarray | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Pass 1's rule on rows of bounds ``b`` and estimates ``est`` (R, K): the order sorting
    each row by ``b`` (stable) and which sorted pairs are kept.  ``base_b``, ``base_e``: bound and
    estimate sums of pairs already skipped ahead of these (R,); ``total_e``: each row's estimate
    sum of all its pairs (default ``base_e`` + the row's)."""
    order = np.argsort(b, axis=1, kind="stable")
    bs = np.take_along_axis(b, order, axis=1)
    cs = np.cumsum(bs, axis=1)
    cs += np.reshape(base_b, (-1, 1))
    ce = np.cumsum(np.take_along_axis(est, order, axis=1), axis=1)
    ce += np.reshape(base_e, (-1, 1))
    tot = ce[:, -1:] if total_e is None else np.reshape(total_e, (-1, 1))
    with np.errstate(invalid="ignore"):  # inf - inf (a never-culled luminaire): nan, not skipped
        skip = (cs <= share * (tot - ce)) & np.isfinite(cs)
    skip |= bs <= 0.0  # provably dark pairs (cs is non-decreasing: the skips are a prefix)
    return order, ~skip


def first_pass_keep(b: np.ndarray, est: np.ndarray, share: float,
                    candidates: int = FIRST_PASS_CANDIDATES) -> np.ndarray:
    """Pass 1's selection (P, J) bool: per receiver, skip the smallest bounds ``b`` while their
    sum stays <= ``share`` x the kept pairs' estimates ``est`` (the module docstring).

    The skipped pairs are a prefix of the row sorted by ``b``, and most of a large row is in
    it: a receiver among hundreds of luminaires keeps a few dozen.  So each row is first split
    (``numpy.argpartition``, linear) into its ``candidates`` largest bounds and the rest; where
    the rest's bound sum already satisfies the rule against the whole row's estimates, all of
    the rest is skipped (the rule holds at the end of the prefix, so it holds for all of it)
    and only the candidates are sorted.  Rows where it does not (or holding an infinite bound)
    sort in full.  The selection is the full sort's, up to the rounding of the sums (and the
    order among equal bounds straddling the split).
    """
    P, J = b.shape
    kept = np.zeros((P, J), dtype=bool)
    K = int(candidates)
    if J <= K or P == 0:
        order, k_sorted = _keep_sorted(b, est, share)
        np.put_along_axis(kept, order, k_sorted, axis=1)
        return kept
    split = J - K
    idx = np.argpartition(b, split, axis=1)
    top = idx[:, split:]  # (P, K) the candidates' columns
    bt, et = np.take_along_axis(b, top, axis=1), np.take_along_axis(est, top, axis=1)
    with np.errstate(invalid="ignore"):  # inf - inf (a never-culled luminaire): nan, the full sort
        b_rest = b.sum(axis=1) - bt.sum(axis=1)  # the rest's sums, lx
        e_top = et.sum(axis=1)
        e_rest = est.sum(axis=1) - e_top
        fast = np.isfinite(b_rest) & np.isfinite(e_rest) & (b_rest <= share * e_top)
    slow = np.flatnonzero(~fast)
    if len(slow):
        order, k_sorted = _keep_sorted(b[slow], est[slow], share)
        sub = np.zeros((len(slow), J), dtype=bool)
        np.put_along_axis(sub, order, k_sorted, axis=1)
        kept[slow] = sub
    g = np.flatnonzero(fast)
    if len(g):
        order, k_sorted = _keep_sorted(bt[g], et[g], share, np.maximum(b_rest[g], 0.0), e_rest[g],
                                       e_rest[g] + e_top[g])
        cols = np.take_along_axis(top[g], order, axis=1)
        rows = np.broadcast_to(g[:, None], cols.shape)
        kept[rows[k_sorted], cols[k_sorted]] = True
    return kept


#: Budget classes of the kept pairs (``budget_classes=True``): a pair whose estimated unoccluded
#: value is below ``MINOR_SHARE ** c`` of the receiver's largest is in class ``c`` (at most
#: ``MINOR_CLASSES``); the caller gives it ``MINOR_SHARE ** c`` of the shadow-ray budget.
MINOR_SHARE = 0.25
MINOR_CLASSES = 2


def share_of_largest(estimates: np.ndarray) -> np.ndarray:
    """Each pair's estimate (P, J) over its receiver's largest, dimensionless; 1 where the
    receiver's largest is 0 (the roulette's version over the kept pairs only: :func:`_roulette`)."""
    est = np.asarray(estimates, dtype=np.float64)
    top = est.max(axis=1, keepdims=True) if est.shape[1] else np.zeros((len(est), 1))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(top > 0, est / np.where(top > 0, top, 1.0), 1.0)


def budget_class(estimates: np.ndarray) -> np.ndarray:
    """Shadow-ray budget class (P, J) int8 of each pair from its estimated unoccluded value,
    relative to the receiver's largest: 0 at >= 1/4 of it, 1 at >= 1/16, else 2.

    Shadow-ray noise of a pair is proportional to its value over the square root of its rays, so
    the variance-optimal allocation (Neyman) gives each pair rays in proportion to its value;
    the classes quantise that in factors of 4 (docs/direct-light.md, "Light culling")."""
    est = np.asarray(estimates, dtype=np.float64)
    rel = share_of_largest(est)
    c = np.zeros(est.shape, dtype=np.int8)
    for k in range(1, MINOR_CLASSES + 1):
        c[rel < MINOR_SHARE ** k] = k
    return c


#: Russian roulette of minor pairs (``roulette_share``): a kept pair whose estimated unoccluded
#: value is a fraction ``rel`` of the receiver's largest, ``rel < share``, is evaluated with
#: probability ``rel / share`` and weighted by its inverse (docs/direct-light.md).
ROULETTE_SHARE = 0.25


def _roulette(kept: np.ndarray, estimates: np.ndarray, share: float, rng: np.random.Generator
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The roulette's draw on one chunk's kept pairs (``kept`` (R, J) bool, their estimates).

    A kept pair whose estimate is ``rel < share`` of its receiver's largest kept one (finite
    estimates only; ``rel = 1`` where that largest is 0) is a minor pair: evaluated with
    probability ``p = clip(rel / share, 1e-12, 1)``, one uniform draw of ``rng`` per minor pair in
    row-major order.  Works on the kept pairs only (a few dozen of hundreds per receiver), not on
    the dense rows: the same draws.

    Returns
    -------
    rows, cols : ndarray (M,)
        The minor pairs (row within the chunk, luminaire), row-major.
    p : ndarray (M,)
        Their probabilities.
    drawn : ndarray (M,), bool
        Whether each is evaluated (then weighted ``1 / p``).
    """
    r, c = np.nonzero(kept)
    e = estimates[r, c]
    top = np.zeros(len(kept))
    if len(r):
        first = np.flatnonzero(np.concatenate([[True], r[1:] != r[:-1]]))
        top[r[first]] = np.maximum.reduceat(e, first)  # each receiver's largest kept estimate
    t = top[r]
    with np.errstate(invalid="ignore", divide="ignore"):
        rel = np.where(t > 0, e / np.where(t > 0, t, 1.0), 1.0)
    minor = np.flatnonzero((rel < share) & np.isfinite(e))
    p = np.clip(rel[minor] / share, 1e-12, 1.0)
    drawn = rng.random(len(minor)) < p
    return r[minor], c[minor], p, drawn


def culled_direct(points_m: np.ndarray, normals: np.ndarray, models: list[LuminaireModel],
                  evaluate: Callable[..., DirectResult], tolerance: float, budget_classes: bool = False,
                  roulette_share: float = 0.0, rng: np.random.Generator | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, CullReport]:
    """Direct illuminance per luminaire, evaluating only the pairs that matter (module docstring).

    Parameters
    ----------
    points_m, normals : ndarray (P, 3)
        Receivers, world metres, unit normals.
    models : list of LuminaireModel
    evaluate : callable(j, receiver_index[, budget_class][, rng=]) -> DirectResult
        Luminaire j's direct light at the receivers ``receiver_index`` (the caller's own exact /
        bounded evaluation with shadow rays: contour integrals, adaptive penumbrae, the
        photometric near field); called once or twice per luminaire (per budget class), each
        call vectorised.  With ``rng`` given here, every call gets ``rng=`` its own generator
        (spawned from ``rng``'s seed sequence) and the calls run on ``default_threads()`` threads.
    tolerance : float
        Stated relative bound (> 0): the skipped part is <= tolerance x the computed value.
    budget_classes : bool
        Also classify every pair by its estimated share (:func:`budget_class`) and call
        ``evaluate(j, receiver_index, budget_class)`` once per class present: the caller gives
        minor pairs fewer shadow rays (their noise is in the returned stderr as before).
    roulette_share : float
        > 0: Russian roulette on the minor kept pairs -- a pair whose estimate is ``rel <
        roulette_share`` of the receiver's largest is evaluated with probability ``p = rel /
        roulette_share`` (drawn from ``rng``) and its result weighted by ``1 / p``; the others
        contribute 0.  Unbiased (each pair's expected contribution is its value), sampled: such
        pairs are not ``exact``, and the roulette's variance, estimated without bias by
        ``(1 - p) (E / p)^2`` for each evaluated pair, is added to its ``stderr``.  0: every
        kept pair is evaluated.
    rng : numpy.random.Generator, optional
        The roulette's draws (required with ``roulette_share > 0``) and the seeds of the
        evaluation calls' own streams; None: ``evaluate`` draws from the caller's stream, one call
        after another.

    Returns
    -------
    E, near, stderr, exact, bound : ndarray (P, J)
        As :func:`luxsim.transport.direct.direct_illuminance` returns them; skipped pairs have
        E = 0, near False, stderr 0, exact True (nothing sampled) and quadrature bound 0 (their
        whole value is bounded by ``report.skipped_bound_lux`` instead).
    report : CullReport
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)
    P, J = len(pts), len(models)
    E = np.zeros((P, J))
    near = np.zeros((P, J), dtype=bool)
    err = np.zeros((P, J))
    exact = np.ones((P, J), dtype=bool)
    qbound = np.zeros((P, J))
    ib = influence_bounds(models)
    tol = float(tolerance)
    rows = max(1, _PAIRS_PER_CHUNK // max(J, 1))
    keep = np.zeros((P, J), dtype=bool)
    skipped = np.zeros((P, J))
    cls = np.zeros((P, J), dtype=np.int8) if budget_classes else None
    roulette = roulette_share > 0
    if roulette and rng is None:
        raise ValueError("culled_direct: roulette_share > 0 needs rng")
    weight = np.ones((P, J), dtype=np.float32) if roulette else None  # 1 / p of the kept pairs
    n_roulette = [0, 0]  # minor pairs drawn into the roulette, and those of them evaluated
    roulette_var = np.zeros(P) if roulette else None  # per receiver, lx^2

    def run(I: np.ndarray, Jj: np.ndarray) -> int:
        # by luminaire, receivers ascending within each: the pairs come in receiver order (from
        # np.nonzero), so a stable sort by luminaire alone gives lexsort's order (radix-sorted as
        # int16, ~4x faster than lexsort on 10^6-10^7 pairs)
        if J < (1 << 15) and (len(I) < 2 or bool((np.diff(I) >= 0).all())):
            order = np.argsort(Jj.astype(np.int16), kind="stable")
        else:
            order = np.lexsort((I, Jj))
        I, Jj = I[order], Jj[order]
        cuts = np.searchsorted(Jj, np.arange(J + 1))
        vE, vS, vB = np.zeros(len(I)), np.zeros(len(I)), np.zeros(len(I))
        vN, vX = np.zeros(len(I), dtype=bool), np.ones(len(I), dtype=bool)
        c_all = cls[I, Jj] if cls is not None else None
        tasks = []  # (luminaire, budget class or None, positions in I)
        for j in range(J):  # grouped by luminaire: each call vectorised over its receivers
            lo, hi = int(cuts[j]), int(cuts[j + 1])
            if lo == hi or models[j].flux_lm == 0:
                continue
            if c_all is None:
                tasks.append((j, None, np.arange(lo, hi)))
            else:
                c = c_all[lo:hi]
                tasks.extend((j, int(k), lo + np.flatnonzero(c == k)) for k in np.unique(c))  # a few classes

        def compute(task, task_rng) -> tuple:
            j, k, at = task
            args = (j, I[at]) if k is None else (j, I[at], k)
            res = evaluate(*args) if task_rng is None else evaluate(*args, rng=task_rng)
            return res.E_lux, res.near_field, res.stderr_lux, res.exact, res.absolute_bound()

        def store(task, values: tuple) -> None:
            at = task[2]
            vE[at], vN[at], vS[at], vX[at], vB[at] = values

        def one(task, task_rng) -> None:
            store(task, compute(task, task_rng))

        if rng is None:  # the caller's evaluate draws from its own stream: one call after another
            for t in tasks:
                one(t, None)
        else:
            # each call gets its own stream, spawned from rng's seed sequence (rng's own stream is
            # not consumed): the same numbers whatever the number of workers.  Many calls run in
            # forked worker processes (their numpy steps hold the GIL, luxsim/processes.py); a few
            # side by side in threads (each writes its own positions; their rays go to the ray threads)
            rngs = [np.random.default_rng(c) for c in _seed_sequence(rng).spawn(len(tasks))]
            threads, procs = default_threads(), default_processes()
            if procs > 1 and len(tasks) >= MIN_TASKS:
                for t, values in zip(tasks, map_in_processes(compute, list(zip(tasks, rngs)), procs, min_tasks=MIN_TASKS)):
                    store(t, values)
            elif threads > 1 and len(tasks) > 1:
                for f in [thread_pool(threads, "direct").submit(one, t, r) for t, r in zip(tasks, rngs)]:
                    f.result()
            else:
                for t, r in zip(tasks, rngs):
                    one(t, r)
        if roulette:  # weight 1 / p; the roulette's own variance, estimated without bias: (1 - p) (E / p)^2
            w = weight[I, Jj].astype(np.float64)
            vE, vB = vE * w, vB * w
            rvar = (1.0 - 1.0 / w) * vE ** 2
            roulette_var[:] += np.bincount(I, weights=rvar, minlength=P)
            vS = np.sqrt((vS * w) ** 2 + rvar)
            vX &= w == 1.0
        # scatter only what differs from the arrays' defaults (dense P x J arrays, sparse pairs:
        # every page an entry lands on is touched)
        E[I, Jj] = vE
        for arr, val, nz in ((near, vN, vN), (err, vS, vS != 0), (exact, vX, ~vX), (qbound, vB, vB != 0)):
            if nz.any():
                arr[I[nz], Jj[nz]] = val[nz]
        return len(I)

    # pass 1: skip the smallest bounds while their sum <= tol / PASS1_SAFETY x the kept pairs' estimates
    def select(s: int, e: int) -> tuple[np.ndarray, np.ndarray]:
        """One chunk of receivers: bounds, estimates, classes and the first-pass selection (numpy
        releases the GIL here: chunks run on the ray threads, each writing only its own rows)."""
        b, est = ib.bounds_and_estimates(pts[s:e], nrm[s:e])
        if cls is not None:
            cls[s:e] = budget_class(est)
        # luminaires provably dark for the whole chunk (a ceiling under down-lights) are skipped
        # without sorting: their bounds are 0, and so are their estimates
        live = np.flatnonzero(~(b <= 0.0).all(axis=0))
        bl, el = (b, est) if len(live) == J else (b[:, live], est[:, live])
        kl = first_pass_keep(bl, el, tol / PASS1_SAFETY)
        if len(live) == J:
            kp = kl
        else:
            kp = np.zeros(b.shape, dtype=bool)
            kp[:, live] = kl
        skipped[s:e] = np.where(kp, 0.0, b)
        return kp, est

    chunks = [(s, min(s + rows, P)) for s in range(0, P, rows)]
    threads = default_threads()
    for w in range(0, len(chunks), threads):  # a window of chunks at a time (bounded memory)
        window = chunks[w:w + threads]
        if threads > 1 and len(window) > 1:
            pool = thread_pool(threads)
            done = [f.result() for f in [pool.submit(select, s, e) for s, e in window]]
        else:
            done = [select(s, e) for s, e in window]
        for (s, e), (kp, est) in zip(window, done):  # in order: the roulette's draws are the serial ones
            if roulette:  # minor kept pairs: evaluated with probability rel / share, weighted 1 / p
                r, c, p, drawn = _roulette(kp, est, roulette_share, rng)
                n_roulette[0] += len(r)
                n_roulette[1] += int(drawn.sum())
                weight[s + r[drawn], c[drawn]] = 1.0 / p[drawn]
                kp[r[~drawn], c[~drawn]] = False
            keep[s:e] = kp
    dark = np.array([m.flux_lm == 0 for m in models], dtype=bool)
    keep[:, dark] = False
    skipped[:, dark] = 0.0
    I, Jj = np.nonzero(keep)
    evaluated = run(I, Jj)
    # pass 2: receivers whose skipped sum exceeds tol x E re-open their largest skipped bounds
    Esum = E.sum(axis=1)
    S = skipped.sum(axis=1)
    fail = np.flatnonzero(S > tol * Esum)
    if len(fail):
        sk = skipped[fail]
        order = np.argsort(sk, axis=1, kind="stable")
        cs = np.cumsum(np.take_along_axis(sk, order, axis=1), axis=1)
        still = cs <= tol * Esum[fail, None]  # smallest ones that may stay skipped (a prefix)
        reopen_sorted = ~still & (np.take_along_axis(sk, order, axis=1) > 0)
        reopen = np.zeros_like(reopen_sorted)
        np.put_along_axis(reopen, order, reopen_sorted, axis=1)
        a, j2 = np.nonzero(reopen)
        evaluated += run(fail[a], j2)
        keep[fail[a], j2] = True
        skipped[fail[a], j2] = 0.0
        Esum[fail] = E[fail].sum(axis=1)  # only these rows changed (full passes over P x J cost)
        S[fail] = skipped[fail].sum(axis=1)
    pos = Esum > 0
    achieved = float((S[pos] / Esum[pos]).max()) if pos.any() else 0.0
    # a kept pair's skipped bound is 0, so the culled pairs with a positive bound are those with one
    report = CullReport(tol, skipped, J - np.count_nonzero(keep, axis=1), np.count_nonzero(skipped > 0, axis=1), achieved,
                        evaluated, P * J, len(fail), roulette_share, n_roulette[0], n_roulette[1], roulette_var)
    return E, near, err, exact, qbound, report


#: Receivers sampled by :func:`kept_pair_share` (the memory guard's estimate of the kept pairs).
KEPT_SHARE_SAMPLE = 2048


def kept_pair_share(points_m: np.ndarray, normals: np.ndarray, models: list[LuminaireModel], tolerance: float,
                    rng: np.random.Generator, n_sample: int = KEPT_SHARE_SAMPLE) -> float:
    """Share of the (receiver, luminaire) pairs that culling evaluates, sampled, dimensionless.

    Pass 1's selection (:func:`first_pass_keep`, no shadow rays) on ``n_sample`` receivers drawn
    without replacement; returned is an upper estimate: the sampled share plus three binomial
    standard errors plus 1 / n_sample, times 1.5 for pass 2's re-opened pairs, at most 1.
    The memory guard (:mod:`luxsim.memory_guard`) sizes the kept pairs' work arrays by it.

    Parameters
    ----------
    points_m, normals : ndarray (P, 3)
        Receivers, world metres, unit normals.
    models : list of LuminaireModel
    tolerance : float
        The culling tolerance (> 0).
    rng : numpy.random.Generator
        The sample's draws (its own stream: nothing else reads it).
    n_sample : int
        Receivers sampled.

    Returns
    -------
    float
        In (0, 1].
    """
    pts = np.asarray(points_m, dtype=np.float64).reshape(-1, 3)
    P, J = len(pts), len(models)
    if P == 0 or J == 0:
        return 1.0
    idx = rng.choice(P, size=min(int(n_sample), P), replace=False) if P > n_sample else np.arange(P)
    nrm = np.asarray(normals, dtype=np.float64).reshape(-1, 3)[idx]
    b, est = influence_bounds(models).bounds_and_estimates(pts[idx], nrm)
    share = float(first_pass_keep(b, est, float(tolerance) / PASS1_SAFETY).mean())
    n = len(idx)
    upper = share + 3.0 * np.sqrt(share * (1.0 - share) / n) + 1.0 / n
    return float(min(1.0, 1.5 * upper))


def culling_summary(patches: CullReport | None, sensors: CullReport | None,
                    patch_direct_lux: np.ndarray | None = None) -> dict | None:
    """What culling did in one prepare, for results.json (None when nothing was culled); with the
    patches' direct illuminance (N,) lx, also the roulette's relative standard error of it."""
    if patches is None and sensors is None:
        return None
    p = patches.to_dict() if patches else None
    if p is not None and patch_direct_lux is not None:
        p.update(patches.roulette_summary(patch_direct_lux))
    return {"tolerance": (patches or sensors).tolerance,
            "luminaires_per_patch": patches.luminaires_per_receiver if patches else None,
            "luminaires_per_sensor": sensors.luminaires_per_receiver if sensors else None,
            "patches": p,
            "sensors": sensors.to_dict() if sensors else None}
