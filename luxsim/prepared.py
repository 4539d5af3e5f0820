"""A scene with all its geometry computed, re-solvable for other reflectances and fluxes.

:func:`luxsim.pipeline.prepare` makes a :class:`PreparedScene`; :meth:`PreparedScene.evaluate`
solves the radiosity system for given reflectances / flux scales and gathers it at the sensors,
reusing the mesh, the Embree scene, the direct light, the form factors and the gather rays.
The emcee checks (:mod:`luxsim.calibration`) call it thousands of times.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from . import spectral
from .error_budget import ci95_half_width, combined_sigma, pooled_half_sigma
from .gather import GatherResult, gather_from_hits
from .mesh import Patches
from .quality import Quality
from .hierarchy import sensor_bound as hierarchy_sensor_bound
from .radiosity import SolveResult, is_operator, solve_radiosity
from .raycast import RayCaster
from .scene import Scene
from .spectral import SpectralSetup
from .transport.formfactors import FormFactors

__all__ = ["PreparedScene", "Evaluation"]


@dataclass
class PreparedScene:
    """Everything about a scene that does not depend on reflectances or luminaire fluxes.

    Geometry is computed once (mesh, Embree build, direct light per luminaire, form factors,
    the final-gather rays' hits); :meth:`evaluate` then only re-solves the radiosity system, so
    sampling reflectance spectra or flux scales (the emcee checks) costs one sparse solve per
    evaluation.

    Attributes
    ----------
    scene : Scene
    quality : Quality
    seed : int
    grids : list of SensorGrid
        The grids solved (the scene's, or the generated work plane).
    warnings : list of str
    spectral : SpectralSetup
    weighting : ndarray (81,)
        The band-weighting SPD (fixed at preparation).
    reflectance_81 : ndarray (n_materials, 81)
        Each material's reflectance on the reference grid.
    patches : Patches
    caster : RayCaster
    form_factors : FormFactors
    patch_direct_lux : ndarray (N, n_luminaires)
        Patch-average direct illuminance per luminaire at its stated flux, lx.
    sensor_direct_lux : ndarray (S, n_luminaires)
    near_field : ndarray (S, n_luminaires), bool
    gather_hits : ndarray (S, n_rays)
    patch_edge_m : float
    timings_s : dict
    form_factor_halves : tuple of FormFactors
        The two independent half-ray estimates whose mean is ``form_factors``.
    n_uniform_patches : int
        Patches before adaptive subdivision.
    sensor_direct_stderr_lux : ndarray (S, n_luminaires)
        Shadow-ray standard error of ``sensor_direct_lux``.
    direct_reached_lm, direct_reached_stderr_lm : ndarray (n_luminaires,)
        Each luminaire's flux that reaches a patch, counted with its emission rays, and its
        standard error, lm (:func:`luxsim.energy.direct_flux_by_rays`; the energy check).
    sensor_direct_exact : ndarray (S, n_luminaires), bool
        The sensor's direct light from the luminaire had no sampled visible fraction (unoccluded
        or every shadow ray agreeing); False: a penumbra was sampled.
    sensor_direct_bound_lux, patch_direct_bound_lux : ndarray (S or N, n_luminaires)
        Bound of the quadrature error of the direct light over a photometric opening (the
        far-field rule or its split), lx (0 for other luminaires).
    patch_textures : PatchTextures or None
        Per-patch texture lookup (``texture_lookup="patch"``, :mod:`luxsim.patch_textures`);
        None: every patch has its material's reflectance.
    patch_rho, patch_rho_error : ndarray (N, K) or None
        Band reflectance of the textured patches (rows of the others unused) and its estimated
        lookup error.
    hierarchy : luxsim.hierarchy.HierarchyInfo or None
        Set when ``form_factors`` are hierarchical links (solver ``hierarchical``).
    sensor_cull_bound_lux, patch_cull_bound_lux : ndarray (S or N, n_luminaires) or None
        Influence bound of each (receiver, luminaire) pair that light culling skipped, lx (0 for
        evaluated pairs; patches: the mean over the patch's points); None: nothing culled
        (:mod:`luxsim.transport.light_culling`).
    culling : dict or None
        What culling did (luminaires per receiver, pairs, the achieved relative bound), for
        results.json.
    gather_rays_requested : int or None
        The preset's (or ``--gather-rays``) rays per sensor; ``quality.gather_rays`` is the
        number cast (:func:`luxsim.gather.gather_rays_for`).
    mesh_gather_hits : ndarray (S, n_mesh_rays), int32, or None
        The gather hits the mesh-error companions (meshes 2h, 4h) were gathered with, kept when
        the gather has since been cast again with more rays (:func:`luxsim.regather.with_gather_rays`):
        the patch-size estimate then compares the meshes along the same rays and needs no new
        companion gather.  None: ``gather_hits``.  See :meth:`mesh_gather_lux`.
    """

    scene: Scene
    quality: Quality
    seed: int
    grids: list
    warnings: list
    spectral: SpectralSetup
    weighting: np.ndarray
    reflectance_81: np.ndarray
    patches: Patches
    caster: RayCaster
    form_factors: FormFactors
    patch_direct_lux: np.ndarray
    sensor_direct_lux: np.ndarray
    near_field: np.ndarray
    gather_hits: np.ndarray
    patch_edge_m: float
    timings_s: dict = field(default_factory=dict)
    form_factor_halves: tuple = ()
    n_uniform_patches: int = 0
    sensor_direct_stderr_lux: np.ndarray | None = None
    direct_reached_lm: np.ndarray | None = None
    direct_reached_stderr_lm: np.ndarray | None = None
    sensor_direct_exact: np.ndarray | None = None
    sensor_direct_bound_lux: np.ndarray | None = None
    patch_direct_bound_lux: np.ndarray | None = None
    patch_textures: object | None = None
    patch_rho: np.ndarray | None = None
    patch_rho_error: np.ndarray | None = None

    def patch_reflectance(self, reflectance_81: np.ndarray | None = None,
                          material_rho: np.ndarray | None = None) -> np.ndarray:
        """Band reflectance of every patch (N, K): its material's, or its texture's (per-patch lookup).

        With other material reflectances than the scene's (``reflectance_81`` / ``material_rho``),
        a textured patch keeps its texture's pattern: its value is scaled by the material's new
        / original band reflectance (clipped to [0, 1])."""
        mrho = self.band_reflectance(reflectance_81) if material_rho is None else np.asarray(material_rho, float)
        rho = mrho[self.patches.material_index]
        if self.patch_rho is None:
            return rho
        t = self.patch_textures.textured
        if reflectance_81 is None and material_rho is None:
            rho[t] = self.patch_rho[t]
            return rho
        base = self.spectral.material_rho[self.patches.material_index[t]]
        ratio = np.divide(rho[t], base, out=np.ones_like(base), where=base > 0)
        rho[t] = np.clip(self.patch_rho[t] * ratio, 0.0, 1.0)
        return rho
    hierarchy: object | None = None
    sensor_cull_bound_lux: np.ndarray | None = None
    patch_cull_bound_lux: np.ndarray | None = None
    culling: dict | None = None
    gather_rays_requested: int | None = None
    mesh_gather_hits: np.ndarray | None = None

    @property
    def mesh_hits(self) -> np.ndarray:
        """The gather hits of the patch-size estimate: ``mesh_gather_hits``, else ``gather_hits``."""
        return self.gather_hits if self.mesh_gather_hits is None else self.mesh_gather_hits

    def mesh_gather_lux(self, radiosity: np.ndarray) -> np.ndarray:
        """Indirect illuminance at the sensors along the mesh-error companions' gather rays, lx.

        The value :func:`luxsim.error_budget.mesh_error_bound` compares with the companions'
        (same rays, so the difference holds the patch-size error and little gather noise).

        Parameters
        ----------
        radiosity : ndarray (N, K)
            Reflected exitance of this mesh's patches, lm/m^2.

        Returns
        -------
        ndarray (S,)
        """
        return gather_from_hits(self.mesh_hits, radiosity).illuminance_lux.sum(axis=1)

    def band_reflectance(self, reflectance_81: np.ndarray | None = None) -> np.ndarray:
        """Per-material band reflectances (n_materials, K) for given spectra (default: the scene's)."""
        if reflectance_81 is None:
            return self.spectral.material_rho
        r = np.asarray(reflectance_81, dtype=np.float64)
        return np.asarray(spectral.band_reflectance(r, self.weighting, self.spectral.bands)).reshape(len(r), -1)

    def evaluate(self, reflectance_81: np.ndarray | None = None, flux_scale: np.ndarray | None = None,
                 material_rho: np.ndarray | None = None, solver: str | None = None, tol: float | None = None,
                 callback: Callable | None = None, form_factor_error: bool = False,
                 direct_bound: bool = False) -> "Evaluation":
        """Solve the radiosity for given reflectances and flux scales, reusing all geometry.

        Parameters
        ----------
        reflectance_81 : ndarray (n_materials, 81), optional
            Reflectance spectra on the reference grid (default: the scene's).
        flux_scale : ndarray (n_luminaires,), optional
            Multiplies each luminaire's flux (default 1).
        material_rho : ndarray (n_materials, K), optional
            Band reflectances directly (overrides ``reflectance_81``).
        solver, tol : optional
            Override the quality preset's solver and tolerance.
        form_factor_error : bool
            Also solve with each half-ray form-factor estimate and estimate the sensors'
            form-factor Monte Carlo error from their difference (two more solves).
        direct_bound : bool
            Also carry the patches' direct-light quadrature bound through the inter-reflection
            (one more solve, with the bound as the source: the system's operator is positive,
            so its solution bounds the error of B) to a bound at the sensors; the same for the
            patches' light-culling bound (one more solve).
        callback : callable(iteration, residual, B), optional
            Called by the solver after each iteration.

        Returns
        -------
        Evaluation
        """
        q = self.quality
        n_lum = len(self.scene.luminaires)
        scale = np.ones(n_lum) if flux_scale is None else np.asarray(flux_scale, dtype=np.float64).reshape(n_lum)
        rho = self.patch_reflectance(reflectance_81, material_rho)
        frac = self.spectral.luminaire_fractions * scale[:, None]
        E0 = self.patch_direct_lux @ frac if n_lum else np.zeros((self.patches.n, self.spectral.K))
        sol = solve_radiosity(self.form_factors.matrix, rho, E0, self.patches.areas_m2,
                              method=solver or q.solver, tol=q.tolerance if tol is None else tol,
                              callback=callback)
        gat = gather_from_hits(self.gather_hits, sol.radiosity)
        Ed_lum = self.sensor_direct_lux * scale[None] if n_lum else np.zeros((len(self.gather_hits), 0))
        ff_sigma = None
        if form_factor_error and self.form_factor_halves:
            E_half = []
            warm = {"initial": sol.radiosity} if sol.method == "krylov" else {}  # the mean's solution is close
            for half in self.form_factor_halves:
                s_h = solve_radiosity(half.matrix, rho, E0, self.patches.areas_m2, method=sol.method,
                                      tol=q.tolerance if tol is None else tol, **warm)
                E_half.append(gather_from_hits(self.gather_hits, s_h.radiosity).illuminance_lux.sum(axis=1))
            ff_sigma = pooled_half_sigma(E_half[0], E_half[1], gat.illuminance_lux.sum(axis=1),
                                         [g.n_points for g in self.grids])
        d_sig = None
        if self.sensor_direct_stderr_lux is not None and n_lum:
            d_sig = np.sqrt(((self.sensor_direct_stderr_lux * scale[None]) ** 2).sum(axis=1))
        exact = d_bound = r_bound = None
        if self.sensor_direct_exact is not None:
            exact = self.sensor_direct_exact.all(axis=1) if n_lum else np.ones(len(self.gather_hits), bool)
        if self.sensor_direct_bound_lux is not None and n_lum:
            d_bound = (self.sensor_direct_bound_lux * scale[None]).sum(axis=1)
        sources = []  # bound sources carried through the inter-reflection, each (N, K)
        if direct_bound and self.patch_direct_bound_lux is not None and n_lum and self.patch_direct_bound_lux.any():
            sources.append(("quadrature", self.patch_direct_bound_lux @ frac))
        if direct_bound and self.patch_cull_bound_lux is not None and n_lum and self.patch_cull_bound_lux.any():
            sources.append(("culling", self.patch_cull_bound_lux @ frac))
        reflected = {}
        for name, src in sources:  # one solve each, the bound as its source
            s_b = solve_radiosity(self.form_factors.matrix, rho, src, self.patches.areas_m2,
                                  method=solver or q.solver, tol=q.tolerance if tol is None else tol)
            reflected[name] = gather_from_hits(self.gather_hits, s_b.radiosity).illuminance_lux.sum(axis=1)
        r_bound = reflected.get("quadrature")
        c_bound = None
        if self.sensor_cull_bound_lux is not None and n_lum:
            c_bound = (self.sensor_cull_bound_lux * scale[None]).sum(axis=1)
            if exact is not None:  # a sensor with a skipped pair of positive bound is bounded, not exact
                exact = exact & ~(self.sensor_cull_bound_lux > 0).any(axis=1)
        if "culling" in reflected:
            c_bound = reflected["culling"] if c_bound is None else c_bound + reflected["culling"]
        t_bound = None
        if direct_bound and self.patch_rho_error is not None and self.patch_rho_error.any():
            t_bound = self._texture_bound(rho, E0, sol.radiosity, solver or q.solver, q.tolerance if tol is None else tol)
        h_bound = None
        if is_operator(self.form_factors.matrix):  # hierarchical links: their bound (docs/hierarchical.md)
            h_bound = hierarchy_sensor_bound(self.form_factors.matrix, rho, sol.radiosity, self.patches.areas_m2,
                                             self.gather_hits, q.tolerance if tol is None else tol)
        proxy = self.spectral.bands.proxy_error
        band_bound = (proxy * gat.illuminance_lux.sum(axis=1)) if np.isfinite(proxy) and proxy > 0 else None
        return Evaluation(sol, rho, E0, Ed_lum, gat, ff_sigma, d_sig, band_bound_lux=band_bound,
                          direct_exact=exact, direct_bound_lux=d_bound, reflected_direct_bound_lux=r_bound,
                          texture_bound_lux=t_bound, hierarchy_bound_lux=h_bound,
                          cull_bound_lux=c_bound)

    def _texture_bound(self, rho: np.ndarray, E0: np.ndarray, B: np.ndarray, method: str, tol: float) -> np.ndarray:
        """The per-patch texture lookup's estimated error carried to the sensors, lx (S,).

        To first order an error d_rho of the patch reflectances changes B by
        dB = (I - rho F)^-1 (d_rho H), H = E0 + F B the incident illuminance.  The operator is
        positive and grows with rho, so solving with rho' = rho + |d_rho| and the source
        |d_rho| H bounds |dB| (the system B' = rho' (S + F B') with S = |d_rho| H / rho')."""
        d = np.abs(self.patch_rho_error)
        H = E0 + self.form_factors.matrix @ B
        rho_up = np.minimum(rho + d, 1.0)
        src = np.divide(d * H, rho_up, out=np.zeros_like(H), where=rho_up > 0)
        s_t = solve_radiosity(self.form_factors.matrix, rho_up, src, self.patches.areas_m2, method=method, tol=tol)
        return gather_from_hits(self.gather_hits, s_t.radiosity).illuminance_lux.sum(axis=1)


@dataclass
class Evaluation:
    """One radiosity solve on a PreparedScene.

    Attributes
    ----------
    solution : SolveResult
    rho, E0 : ndarray (N, K)
        Patch band reflectances and direct illuminance, lx.
    sensor_direct_lux : ndarray (S, n_luminaires)
    gather : GatherResult
        Indirect illuminance at the sensors (per band) and its standard error.
    form_factor_sigma_lux : ndarray (S,) or None
        Standard error of the sensor illuminance due to form-factor sampling, lx (when asked).
    direct_sigma_lux : ndarray (S,) or None
        Shadow-ray standard error of the sensors' direct illuminance, lx.
    mesh_bound_lux : ndarray (S,) or None
        Estimated discretisation (patch-size) error of the inter-reflected part, lx
        (:func:`luxsim.error_budget.mesh_error_bound`; set by :func:`luxsim.solve`).
    band_bound_lux : ndarray (S,) or None
        Bound of the band-averaging error of the inter-reflected part, lx: the bands' worst
        inter-reflection proxy error times the inter-reflected illuminance.
    direct_exact : ndarray (S,) of bool or None
        The sensor's direct light had no sampled visible fraction from any luminaire
        (unoccluded-exact, or every shadow ray agreeing); False: a penumbra was sampled (its
        noise is in ``direct_sigma_lux``).
    direct_bound_lux : ndarray (S,) or None
        Bound of the sensors' direct-light quadrature error over photometric openings, lx.
    reflected_direct_bound_lux : ndarray (S,) or None
        That bound for the patches' direct light, carried through the inter-reflection to the
        sensors, lx (``evaluate(direct_bound=True)``).
    texture_bound_lux : ndarray (S,) or None
        The per-patch texture lookup's estimated error, carried through the inter-reflection to
        the sensors, lx (``evaluate(direct_bound=True)`` with ``texture_lookup="patch"``).
    hierarchy_bound_lux : ndarray (S,) or None
        Bound of the hierarchical links' error (solver ``hierarchical``), carried through the
        inter-reflection to the sensors, lx (:func:`luxsim.hierarchy.sensor_bound`).
    cull_bound_lux : ndarray (S,) or None
        Light-culling bound: the skipped pairs' influence bounds at the sensor plus (with
        ``evaluate(direct_bound=True)``) the patches' skipped bounds carried through the
        inter-reflection, lx (:mod:`luxsim.transport.light_culling`).
    """

    solution: SolveResult
    rho: np.ndarray
    E0: np.ndarray
    sensor_direct_lux: np.ndarray
    gather: GatherResult
    form_factor_sigma_lux: np.ndarray | None = None
    direct_sigma_lux: np.ndarray | None = None
    mesh_bound_lux: np.ndarray | None = None
    band_bound_lux: np.ndarray | None = None
    direct_exact: np.ndarray | None = None
    direct_bound_lux: np.ndarray | None = None
    reflected_direct_bound_lux: np.ndarray | None = None
    texture_bound_lux: np.ndarray | None = None
    hierarchy_bound_lux: np.ndarray | None = None
    cull_bound_lux: np.ndarray | None = None

    @property
    def illuminance_lux(self) -> np.ndarray:
        """Total sensor illuminance (S,), lx."""
        return self.sensor_direct_lux.sum(axis=1) + self.gather.illuminance_lux.sum(axis=1)

    @property
    def sigma_lux(self) -> np.ndarray:
        """Combined Monte Carlo standard error (gather, form factors if estimated, shadow rays), lx."""
        return combined_sigma(self.gather.stderr_total_lux, self.form_factor_sigma_lux, self.direct_sigma_lux)

    @property
    def ci95_lux(self) -> np.ndarray:
        """Half-width of the 95 % interval, lx (what it contains: :mod:`luxsim.error_budget`)."""
        return ci95_half_width(self.sigma_lux, self.mesh_bound_lux, self.band_bound_lux, self.direct_bound_lux,
                               self.reflected_direct_bound_lux, self.texture_bound_lux,
                               self.hierarchy_bound_lux, self.cull_bound_lux)
