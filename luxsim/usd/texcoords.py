"""Texture coordinates of a UsdGeom.Mesh, one per face-vertex (what triangles' corners need).

A texcoord primvar (``primvars:st``, or whatever a texture's primvar reader names) is read with
``ComputeFlattened`` (indexed primvars resolved) and expanded to face-vertices by its
interpolation: ``faceVarying`` as is, ``vertex`` / ``varying`` through ``faceVertexIndices``,
``uniform`` per face, ``constant`` everywhere.
"""

from __future__ import annotations

import numpy as np

__all__ = ["face_varying_uv"]


def face_varying_uv(prim, varname: str, time) -> tuple[np.ndarray | None, str]:
    """Texture coordinates per face-vertex of a mesh, (n_face_vertices, 2).

    Parameters
    ----------
    prim : pxr.Usd.Prim
        A UsdGeom.Mesh.
    varname : str
        Primvar name without ``primvars:`` (``st``).
    time : pxr.Usd.TimeCode

    Returns
    -------
    uv : ndarray (n_face_vertices, 2) or None
        None when the prim has no usable primvar.
    reason : str
        Why ``uv`` is None (for a warning naming the prim), else ``""``.
    """
    from pxr import UsdGeom
    if prim is None or not prim.IsA(UsdGeom.Mesh):
        return None, "not a mesh"
    pv = UsdGeom.PrimvarsAPI(prim).GetPrimvar(varname)
    if not pv or not pv.HasAuthoredValue():
        return None, f"no primvars:{varname}"
    st = pv.ComputeFlattened(time)
    mesh = UsdGeom.Mesh(prim)
    pts = mesh.GetPointsAttr().Get(time)
    counts = mesh.GetFaceVertexCountsAttr().Get(time)
    idx = mesh.GetFaceVertexIndicesAttr().Get(time)
    if st is None or pts is None or counts is None or idx is None:
        return None, f"primvars:{varname} has no value"
    st = np.asarray(st, dtype=np.float64)
    if st.ndim != 2 or st.shape[1] < 2:
        return None, f"primvars:{varname} is not a 2-component texcoord"
    st = st[:, :2]
    counts = np.asarray(counts, dtype=np.int64)
    idx = np.asarray(idx, dtype=np.int64)
    interp = pv.GetInterpolation()
    if interp == UsdGeom.Tokens.faceVarying and len(st) == len(idx):
        out = st
    elif interp in (UsdGeom.Tokens.vertex, UsdGeom.Tokens.varying) and len(st) == len(pts):
        out = st[idx]
    elif interp == UsdGeom.Tokens.uniform and len(st) == len(counts):
        out = st[np.repeat(np.arange(len(counts)), counts)]
    elif interp == UsdGeom.Tokens.constant and len(st) >= 1:
        out = np.repeat(st[:1], len(idx), axis=0)
    else:
        return None, f"primvars:{varname} has {len(st)} values for {interp} interpolation"
    if not np.all(np.isfinite(out)):
        return None, f"primvars:{varname} has non-finite values"
    return out, ""
