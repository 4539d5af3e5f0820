"""Small scenes built in Python for the tests (no USD needed)."""

from __future__ import annotations

import numpy as np

from luxsim.scene import Luminaire, Material, Scene, SensorGrid, Surfaces


def box_surfaces(size=(4.0, 4.0, 4.0), origin=(0.0, 0.0, 0.0), inward=True, material=0) -> Surfaces:
    """An axis-aligned box as 12 triangles with normals facing inwards (or outwards)."""
    sx, sy, sz = size
    o = np.asarray(origin, float)
    v = np.array([[x, y, z] for x in (0, sx) for y in (0, sy) for z in (0, sz)], float) + o
    # quads counter-clockwise seen from inside
    quads = np.array([
        [0, 2, 3, 1],  # x = 0, normal +x
        [4, 5, 7, 6],  # x = sx, normal -x
        [0, 1, 5, 4],  # y = 0, normal +y
        [2, 6, 7, 3],  # y = sy, normal -y
        [0, 4, 6, 2],  # z = 0, normal +z
        [1, 3, 7, 5],  # z = sz, normal -z
    ])
    tri = np.concatenate([quads[:, [0, 1, 2]], quads[:, [0, 2, 3]]])
    if not inward:
        tri = tri[:, ::-1]
    n = len(tri)
    return Surfaces(v, tri, np.full(n, material), np.zeros(n, int), ["/Box"])


def rect_emitter(center, size, normal_down=True, flux_lm=1000.0, path="/Light") -> Luminaire:
    """A horizontal Lambertian rectangle emitting downwards (-z)."""
    cx, cy, cz = center
    w, h = size
    q = np.array([[cx - w / 2, cy - h / 2, cz], [cx - w / 2, cy + h / 2, cz],
                  [cx + w / 2, cy + h / 2, cz], [cx + w / 2, cy - h / 2, cz]])
    tris = np.stack([q[[0, 1, 2]], q[[0, 2, 3]]])  # normal -z
    if not normal_down:
        tris = tris[:, ::-1]
    return Luminaire(path, "rect", flux_lm, position_m=center, triangles_m=tris)


def disk_emitter(center, radius, flux_lm, segments=64, path="/Disk") -> Luminaire:
    """A horizontal Lambertian disk (equal-area polygon) emitting downwards."""
    import math
    r_eq = radius * math.sqrt(2 * math.pi / (segments * math.sin(2 * math.pi / segments)))
    a = -2 * np.pi * np.arange(segments) / segments
    ring = np.stack([r_eq * np.cos(a), r_eq * np.sin(a), np.zeros(segments)], 1) + np.asarray(center, float)
    c = np.repeat(np.asarray(center, float)[None], segments, 0)
    tris = np.stack([c, ring, np.roll(ring, -1, 0)], 1)
    return Luminaire(path, "disk", flux_lm, position_m=center, triangles_m=tris)


def point_source(position, flux_lm, path="/Point") -> Luminaire:
    return Luminaire(path, "point", flux_lm, position_m=position)


def scene(surfaces, luminaires, grids=(), rho=0.5, closed=None) -> Scene:
    mats = [Material("/M", rho)] if np.isscalar(rho) else [Material(f"/M{i}", r) for i, r in enumerate(rho)]
    return Scene(surfaces, mats, list(luminaires), list(grids), closed=closed)


def grid(points, normals, path="/Grid") -> SensorGrid:
    return SensorGrid(path, np.asarray(points, float), np.asarray(normals, float))


def merge_surfaces(*parts: Surfaces) -> Surfaces:
    """One Surfaces of several, each part its own prim ``/Part<k>`` (materials kept)."""
    V, T, M, P, off = [], [], [], [], 0
    for k, s in enumerate(parts):
        V.append(s.vertices_m)
        T.append(s.triangles + off)
        off += len(s.vertices_m)
        M.append(s.material_index)
        P.append(np.full(len(s.triangles), k))
    return Surfaces(np.concatenate(V), np.concatenate(T), np.concatenate(M), np.concatenate(P),
                    [f"/Part{k}" for k in range(len(parts))])


def clustered_floor_under_points() -> Scene:
    """A 40 m x 4 m floor of 5 120 triangles (0.25 m quads: clustered into patches of a 1 m patch
    edge, docs/clustering.md) under 20 point sources of 3000 lm 2.5 m up, and 40 sensors 0.75 m up
    facing down (they see only the floor); rho 0.3.  No occluders: the direct light is exact and
    uses no random numbers."""
    kx, ky, s = 160, 16, 0.25
    X, Y = np.meshgrid(np.arange(kx + 1) * s, np.arange(ky + 1) * s, indexing="ij")
    V = np.stack([X, Y, np.zeros_like(X)], -1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(kx), np.arange(ky), indexing="ij")
    a = (i * (ky + 1) + j).ravel()
    b, c, d = a + (ky + 1), a + (ky + 1) + 1, a + 1
    tri = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)])
    floor = Surfaces(V, tri, np.zeros(len(tri), int), np.zeros(len(tri), int), ["/Floor"])
    lums = [point_source((2.0 * k + 1.0, 2.0, 2.5), 3000.0, path=f"/P{k}") for k in range(20)]
    return scene(floor, lums, [grid([[x, 2.0, 0.75] for x in np.linspace(0.5, 39.5, 40)], [[0, 0, -1]] * 40)], rho=0.3)
