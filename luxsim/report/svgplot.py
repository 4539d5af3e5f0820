"""Small self-contained SVG plots for the validation and calibration reports (no matplotlib).

Every function returns an ``<svg>`` string to be inlined in HTML.  Coordinates are computed with
numpy; loops run over plot elements (points, panels), never over rays or patches.
"""

from __future__ import annotations

import html
import math
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

__all__ = ["error_plot", "scatter_plot", "corner_plot", "trace_plot", "autocorr_plot", "histogram"]

_W, _H = 640, 300
_M = dict(l=62, r=14, t=26, b=64)
_FONT = 'font-family="sans-serif" font-size="11"'
_COL = ["#1f77b4", "#d62728", "#2ca02c", "#ff7f0e", "#9467bd", "#8c564b", "#e377c2", "#17becf"]


def _esc(s) -> str:
    return html.escape(str(s), quote=True)


def _nice_ticks(lo: float, hi: float, n: int = 5) -> np.ndarray:
    if not (math.isfinite(lo) and math.isfinite(hi)) or hi <= lo:
        return np.array([lo])
    raw = (hi - lo) / max(n, 1)
    mag = 10 ** math.floor(math.log10(raw))
    step = min((m * mag for m in (1, 2, 2.5, 5, 10) if m * mag >= raw), default=10 * mag)
    return np.arange(math.ceil(lo / step) * step, hi + 0.5 * step, step)


def _title(title: str, width: float, y: int = 15) -> list[str]:
    """A bold centred title line (none for an empty title)."""
    if not title:
        return []
    return [f'<text x="{width / 2:.0f}" y="{y}" text-anchor="middle" font-family="sans-serif" font-size="13" '
            f'font-weight="bold">{_esc(title)}</text>']


def _fmt(v: float) -> str:
    if v == 0:
        return "0"
    a = abs(v)
    if a >= 1e4 or a < 1e-3:
        return f"{v:.1e}"
    return f"{v:.4g}"


class _Axes:
    def __init__(self, xlo, xhi, ylo, yhi, w=_W, h=_H, m=None, logx=False, logy=False):
        self.m = dict(_M if m is None else m)
        self.w, self.h = w, h
        self.logx, self.logy = logx, logy
        f = (lambda v: math.log10(v)) if logx else float
        g = (lambda v: math.log10(v)) if logy else float
        self.x0, self.x1 = f(xlo), f(xhi)
        self.y0, self.y1 = g(ylo), g(yhi)
        if self.x1 <= self.x0:
            self.x1 = self.x0 + 1
        if self.y1 <= self.y0:
            self.y1 = self.y0 + 1

    def X(self, x):
        x = np.log10(np.asarray(x, float)) if self.logx else np.asarray(x, float)
        return self.m["l"] + (x - self.x0) / (self.x1 - self.x0) * (self.w - self.m["l"] - self.m["r"])

    def Y(self, y):
        y = np.log10(np.asarray(y, float)) if self.logy else np.asarray(y, float)
        return self.h - self.m["b"] - (y - self.y0) / (self.y1 - self.y0) * (self.h - self.m["t"] - self.m["b"])

    def frame(self, title="", xlabel="", ylabel="", xticks=True) -> list[str]:
        m, w, h = self.m, self.w, self.h
        out = [f'<rect x="{m["l"]}" y="{m["t"]}" width="{w - m["l"] - m["r"]}" height="{h - m["t"] - m["b"]}" '
               f'fill="none" stroke="#444"/>']
        ys = _nice_ticks(self.y0, self.y1)
        for t in ys:
            yy = float(self.Y(10 ** t if self.logy else t))
            lab = _fmt(10 ** t) if self.logy else _fmt(t)
            out.append(f'<line x1="{m["l"]}" x2="{w - m["r"]}" y1="{yy:.1f}" y2="{yy:.1f}" stroke="#ddd"/>')
            out.append(f'<text x="{m["l"] - 4}" y="{yy + 4:.1f}" text-anchor="end" {_FONT}>{lab}</text>')
        if xticks:
            for t in _nice_ticks(self.x0, self.x1):
                xx = float(self.X(10 ** t if self.logx else t))
                lab = _fmt(10 ** t) if self.logx else _fmt(t)
                out.append(f'<line y1="{m["t"]}" y2="{h - m["b"]}" x1="{xx:.1f}" x2="{xx:.1f}" stroke="#eee"/>')
                out.append(f'<text x="{xx:.1f}" y="{h - m["b"] + 14}" text-anchor="middle" {_FONT}>{lab}</text>')
        out += _title(title, w, 16)
        if xlabel:
            out.append(f'<text x="{(m["l"] + w - m["r"]) / 2:.0f}" y="{h - 6}" text-anchor="middle" {_FONT}>'
                       f'{_esc(xlabel)}</text>')
        if ylabel:
            cy = (m["t"] + h - m["b"]) / 2
            out.append(f'<text x="12" y="{cy:.0f}" text-anchor="middle" transform="rotate(-90 12 {cy:.0f})" '
                       f'{_FONT}>{_esc(ylabel)}</text>')
        return out


def _svg(body: list[str], w=_W, h=_H) -> str:
    return (f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" viewBox="0 0 {w} {h}">'
            + "".join(body) + "</svg>")


def error_plot(labels: Sequence[str], rel_err: ArrayLike, lo: ArrayLike | None = None, hi: ArrayLike | None = None,
               tolerance: float | None = None, title: str = "", ylabel: str = "luxsim / reference - 1 (%)",
               band: tuple[ArrayLike, ArrayLike] | None = None) -> str:
    """Relative error per row with optional error bars and a +-tolerance band.

    Parameters
    ----------
    labels : sequence of str
    rel_err : array_like (n,)
        Relative errors (dimensionless); plotted in percent.
    lo, hi : array_like (n,), optional
        Lower / upper ends of an interval around each error (dimensionless, same frame).
    tolerance : float, optional
        Relative tolerance drawn as a shaded band.
    title, ylabel : str
    band : (array_like, array_like), optional
        Per-row interval drawn as grey boxes (e.g. a predictive 95 % interval), dimensionless.

    Returns
    -------
    str
        An ``<svg>`` element.
    """
    e = 100 * np.asarray(rel_err, float)
    n = len(e)
    vals = [e]
    if lo is not None:
        vals += [100 * np.asarray(lo, float), 100 * np.asarray(hi, float)]
    if band is not None:
        vals += [100 * np.asarray(band[0], float), 100 * np.asarray(band[1], float)]
    if tolerance is not None:
        vals.append(np.array([-100 * tolerance, 100 * tolerance]))
    allv = np.concatenate([v[np.isfinite(v)] for v in vals]) if n else np.array([0.0])
    span = max(float(np.abs(allv).max()) * 1.15, 1e-6)
    h = _H + 40
    ax = _Axes(-0.5, n - 0.5, -span, span, h=h, m=dict(l=62, r=14, t=26, b=110))
    out = ax.frame(title, "", ylabel, xticks=False)
    if tolerance is not None:
        y0, y1 = float(ax.Y(100 * tolerance)), float(ax.Y(-100 * tolerance))
        out.append(f'<rect x="{ax.m["l"]}" y="{y0:.1f}" width="{_W - ax.m["l"] - ax.m["r"]}" height="{y1 - y0:.1f}" '
                   f'fill="#2ca02c" fill-opacity="0.12"/>')
    zy = float(ax.Y(0))
    out.append(f'<line x1="{ax.m["l"]}" x2="{_W - ax.m["r"]}" y1="{zy:.1f}" y2="{zy:.1f}" stroke="#888"/>')
    xs = ax.X(np.arange(n))
    if band is not None:
        b0, b1 = 100 * np.asarray(band[0], float), 100 * np.asarray(band[1], float)
        for x, a, b in zip(xs, b0, b1):
            out.append(f'<rect x="{x - 5:.1f}" y="{float(ax.Y(b)):.1f}" width="10" '
                       f'height="{float(ax.Y(a) - ax.Y(b)):.1f}" fill="#999" fill-opacity="0.35"/>')
    if lo is not None:
        l_, h_ = 100 * np.asarray(lo, float), 100 * np.asarray(hi, float)
        for x, a, b in zip(xs, l_, h_):
            out.append(f'<line x1="{x:.1f}" x2="{x:.1f}" y1="{float(ax.Y(a)):.1f}" y2="{float(ax.Y(b)):.1f}" '
                       f'stroke="#1f77b4"/>')
    ok = np.ones(n, bool) if tolerance is None else np.abs(e) <= 100 * tolerance
    for x, y, good, lab in zip(xs, ax.Y(e), ok, labels):
        col = "#1f77b4" if good else "#d62728"
        out.append(f'<circle cx="{x:.1f}" cy="{y:.1f}" r="3.5" fill="{col}"><title>{_esc(lab)}</title></circle>')
        out.append(f'<text x="{x:.1f}" y="{h - ax.m["b"] + 8}" transform="rotate(60 {x:.1f} {h - ax.m["b"] + 8})" '
                   f'font-family="sans-serif" font-size="9">{_esc(lab)}</text>')
    return _svg(out, h=h)


def scatter_plot(reference: ArrayLike, predicted: ArrayLike, pred_err: ArrayLike | None = None,
                 ref_err: ArrayLike | None = None, title: str = "", xlabel: str = "reference (lx)",
                 ylabel: str = "luxsim (lx)", log: bool = True) -> str:
    """Predicted against reference with error bars and the y = x line (log axes by default).

    Parameters
    ----------
    reference, predicted : array_like (n,)
        Values in the unit of the axis labels (lx by default).
    pred_err, ref_err : array_like (n,), optional
        Half-lengths of the vertical / horizontal error bars, same unit.
    title, xlabel, ylabel : str
    log : bool
        Logarithmic axes (non-positive values are left out).

    Returns
    -------
    str
        An ``<svg>`` element.
    """
    r = np.asarray(reference, float)
    p = np.asarray(predicted, float)
    ok = (r > 0) & (p > 0) if log else np.isfinite(r) & np.isfinite(p)
    if not ok.any():
        return _svg(_Axes(0, 1, 0, 1).frame(title + " (nothing to plot)"))
    lo = float(min(r[ok].min(), p[ok].min())) * (0.8 if log else 1)
    hi = float(max(r[ok].max(), p[ok].max())) * (1.25 if log else 1)
    if not log:
        pad = 0.05 * (hi - lo or 1)
        lo, hi = lo - pad, hi + pad
    ax = _Axes(lo, hi, lo, hi, w=420, h=400, logx=log, logy=log)
    out = ax.frame(title, xlabel, ylabel)
    out.append(f'<line x1="{float(ax.X(lo)):.1f}" y1="{float(ax.Y(lo)):.1f}" x2="{float(ax.X(hi)):.1f}" '
               f'y2="{float(ax.Y(hi)):.1f}" stroke="#888" stroke-dasharray="4 3"/>')
    pe = np.zeros_like(p) if pred_err is None else np.asarray(pred_err, float)
    re = np.zeros_like(r) if ref_err is None else np.asarray(ref_err, float)
    for x, y, ex, ey in zip(r[ok], p[ok], re[ok], pe[ok]):
        X, Y = float(ax.X(x)), float(ax.Y(y))
        if ey > 0:
            out.append(f'<line x1="{X:.1f}" x2="{X:.1f}" y1="{float(ax.Y(max(y - ey, lo))):.1f}" '
                       f'y2="{float(ax.Y(y + ey)):.1f}" stroke="#1f77b4"/>')
        if ex > 0:
            out.append(f'<line y1="{Y:.1f}" y2="{Y:.1f}" x1="{float(ax.X(max(x - ex, lo))):.1f}" '
                       f'x2="{float(ax.X(x + ex)):.1f}" stroke="#ff7f0e"/>')
        out.append(f'<circle cx="{X:.1f}" cy="{Y:.1f}" r="3" fill="#1f77b4"/>')
    return _svg(out, 420, 400)


def corner_plot(samples: ArrayLike, names: Sequence[str], truths: ArrayLike | None = None, bins: int = 20, size: int = 520, title: str = "") -> str:
    """Pairwise 2-D histograms (lower triangle) and 1-D histograms (diagonal) of posterior samples.

    Parameters
    ----------
    samples : ndarray (n, d)
    names : sequence of str (d,)
    truths : array_like (d,), optional
        Marked with lines (e.g. nominal values).
    bins : int
        Histogram bins per axis.
    size : int
        Width in pixels.
    title : str

    Returns
    -------
    str
        An ``<svg>`` element.
    """
    s = np.asarray(samples, float)
    d = s.shape[1]
    pad, top = 46, 24
    cell = (size - pad - 8) / d
    out = _title(title, size)
    lo = np.percentile(s, 0.5, axis=0)
    hi = np.percentile(s, 99.5, axis=0)
    hi = np.where(hi > lo, hi, lo + 1e-12)
    for i in range(d):
        for j in range(i + 1):
            x0 = pad + j * cell
            y0 = top + i * cell
            out.append(f'<rect x="{x0:.1f}" y="{y0:.1f}" width="{cell - 3:.1f}" height="{cell - 3:.1f}" fill="none" '
                       f'stroke="#999"/>')
            if i == j:
                h_, e_ = np.histogram(s[:, i], bins=bins, range=(lo[i], hi[i]))
                hmax = max(h_.max(), 1)
                bw = (cell - 3) / bins
                for k, c in enumerate(h_):
                    bh = (cell - 6) * c / hmax
                    out.append(f'<rect x="{x0 + k * bw:.1f}" y="{y0 + cell - 3 - bh:.1f}" width="{bw:.2f}" '
                               f'height="{bh:.1f}" fill="#1f77b4" fill-opacity="0.7"/>')
            else:
                h2, _, _ = np.histogram2d(s[:, j], s[:, i], bins=bins, range=[[lo[j], hi[j]], [lo[i], hi[i]]])
                hmax = max(h2.max(), 1)
                bw = (cell - 3) / bins
                nz = np.argwhere(h2 > 0)
                for a, b in nz:
                    op = 0.1 + 0.9 * h2[a, b] / hmax
                    out.append(f'<rect x="{x0 + a * bw:.1f}" y="{y0 + cell - 3 - (b + 1) * bw:.1f}" width="{bw:.2f}" '
                               f'height="{bw:.2f}" fill="#1f4e79" fill-opacity="{op:.2f}"/>')
            if truths is not None:
                tx = x0 + (truths[j] - lo[j]) / (hi[j] - lo[j]) * (cell - 3)
                if x0 <= tx <= x0 + cell - 3:
                    out.append(f'<line x1="{tx:.1f}" x2="{tx:.1f}" y1="{y0:.1f}" y2="{y0 + cell - 3:.1f}" '
                               f'stroke="#d62728" stroke-width="1"/>')
                if i != j:
                    ty = y0 + cell - 3 - (truths[i] - lo[i]) / (hi[i] - lo[i]) * (cell - 3)
                    if y0 <= ty <= y0 + cell - 3:
                        out.append(f'<line x1="{x0:.1f}" x2="{x0 + cell - 3:.1f}" y1="{ty:.1f}" y2="{ty:.1f}" '
                                   f'stroke="#d62728" stroke-width="1"/>')
        out.append(f'<text x="{pad + i * cell + cell / 2:.1f}" y="{top + d * cell + 12:.1f}" text-anchor="middle" '
                   f'font-family="sans-serif" font-size="10">{_esc(names[i])}</text>')
        out.append(f'<text x="{pad + i * cell + cell / 2:.1f}" y="{top + d * cell + 24:.1f}" text-anchor="middle" '
                   f'font-family="sans-serif" font-size="9">{_fmt(lo[i])} .. {_fmt(hi[i])}</text>')
    return _svg(out, size, int(top + d * cell + 32))


def trace_plot(chain: ArrayLike, names: Sequence[str], max_walkers: int = 4, max_points: int = 250, title: str = "") -> str:
    """Chain traces: one panel per parameter, a few walkers each.

    Parameters
    ----------
    chain : ndarray (n_steps, n_walkers, d)
    names : sequence of str (d,)
    max_walkers : int
        Walkers drawn per panel.
    max_points : int
        Steps drawn per walker (the chain is subsampled evenly).
    title : str

    Returns
    -------
    str
        An ``<svg>`` element.
    """
    c = np.asarray(chain, float)
    n, w, d = c.shape
    step = max(1, n // max_points)
    idx = np.arange(0, n, step)
    ph = 70
    hgt = 24 + d * ph + 20
    out = _title(title, _W)
    for k in range(d):
        y0 = 24 + k * ph
        v = c[idx, :max_walkers, k]
        lo, hi = float(np.min(v)), float(np.max(v))
        if hi <= lo:
            hi = lo + 1e-12
        out.append(f'<rect x="60" y="{y0}" width="{_W - 74}" height="{ph - 8}" fill="none" stroke="#999"/>')
        out.append(f'<text x="56" y="{y0 + ph / 2:.0f}" text-anchor="end" font-family="sans-serif" '
                   f'font-size="10">{_esc(names[k])}</text>')
        X = 60 + idx / max(n - 1, 1) * (_W - 74)
        for j in range(v.shape[1]):
            Y = y0 + (ph - 8) * (1 - (v[:, j] - lo) / (hi - lo))
            pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(X, Y))
            out.append(f'<polyline points="{pts}" fill="none" stroke="{_COL[j % len(_COL)]}" stroke-width="0.7" '
                       f'stroke-opacity="0.8"/>')
    out.append(f'<text x="{_W / 2:.0f}" y="{hgt - 4}" text-anchor="middle" {_FONT}>step (0 .. {n})</text>')
    return _svg(out, _W, hgt)


def autocorr_plot(n_steps: ArrayLike, tau_estimates: ArrayLike, names: Sequence[str], factor: float = 50.0, title: str = "") -> str:
    """Integrated autocorrelation time estimates against chain length, with the N / factor line.

    Parameters
    ----------
    n_steps : array_like (m,)
        Chain length at each estimate, steps.
    tau_estimates : array_like (m, d)
        Estimates per parameter, steps.
    names : sequence of str (d,)
    factor : float
        Draws the line tau = N / factor (the convergence requirement).
    title : str

    Returns
    -------
    str
        An ``<svg>`` element.
    """
    N = np.asarray(n_steps, float)
    T = np.asarray(tau_estimates, float).reshape(len(N), -1)
    ok = np.isfinite(T) & (T > 0)
    if len(N) == 0 or not ok.any():
        return _svg(_Axes(1, 10, 1, 10).frame(title + " (no estimates)"))
    ymax = max(float(T[ok].max()), float(N.max() / factor)) * 1.3
    ymin = max(min(float(T[ok].min()), float(N.min() / factor)) * 0.7, 1e-3)
    ax = _Axes(max(N.min(), 1), N.max() * 1.05, ymin, ymax, logx=True, logy=True)
    out = ax.frame(title, "chain length N (steps)", "tau (steps)")
    xs = np.geomspace(max(N.min(), 1), N.max(), 20)
    pts = " ".join(f"{float(ax.X(a)):.1f},{float(ax.Y(a / factor)):.1f}" for a in xs)
    out.append(f'<polyline points="{pts}" fill="none" stroke="#888" stroke-dasharray="4 3"/>')
    out.append(f'<text x="{float(ax.X(xs[-1])) - 4:.0f}" y="{float(ax.Y(xs[-1] / factor)) - 5:.0f}" text-anchor="end" '
               f'{_FONT}>N / {factor:g}</text>')
    for k in range(T.shape[1]):
        sel = ok[:, k]
        if sel.sum() < 1:
            continue
        pts = " ".join(f"{float(ax.X(a)):.1f},{float(ax.Y(b)):.1f}" for a, b in zip(N[sel], T[sel, k]))
        col = _COL[k % len(_COL)]
        out.append(f'<polyline points="{pts}" fill="none" stroke="{col}" stroke-width="1.3"/>')
        out.append(f'<text x="{ax.m["l"] + 6}" y="{ax.m["t"] + 12 + 12 * k}" fill="{col}" {_FONT}>'
                   f'{_esc(names[k])}</text>')
    return _svg(out)


def histogram(values: ArrayLike, bins: int = 10, range_: tuple[float, float] | None = None, title: str = "", xlabel: str = "",
              expected: float | None = None) -> str:
    """A histogram (e.g. SBC ranks) with an optional expected count line.

    Parameters
    ----------
    values : array_like
    bins : int
    range_ : (float, float), optional
        Histogram range (default: the data's).
    title, xlabel : str
    expected : float, optional
        Expected count per bin, drawn as a dashed line.

    Returns
    -------
    str
        An ``<svg>`` element.
    """
    v = np.asarray(values, float)
    h_, e_ = np.histogram(v, bins=bins, range=range_)
    top = max(float(h_.max()), float(expected or 0)) * 1.2 or 1.0
    ax = _Axes(float(e_[0]), float(e_[-1]), 0, top)
    out = ax.frame(title, xlabel, "count")
    for k, c in enumerate(h_):
        x0, x1 = float(ax.X(e_[k])), float(ax.X(e_[k + 1]))
        y = float(ax.Y(c))
        out.append(f'<rect x="{x0 + 1:.1f}" y="{y:.1f}" width="{x1 - x0 - 2:.1f}" height="{float(ax.Y(0)) - y:.1f}" '
                   f'fill="#1f77b4" fill-opacity="0.7"/>')
    if expected is not None:
        y = float(ax.Y(expected))
        out.append(f'<line x1="{ax.m["l"]}" x2="{_W - ax.m["r"]}" y1="{y:.1f}" y2="{y:.1f}" stroke="#d62728" '
                   f'stroke-dasharray="4 3"/>')
    return _svg(out)
