"""Small PNG charts drawn with OpenImageIO (no plotting library): a labelled log-log scatter.

The chart is drawn straight into an :class:`OpenImageIO.ImageBuf` with ``render_box``,
``render_line`` and ``render_text`` (the default font, as in :mod:`luxsim.render`), and written
under a temporary name in the target folder, then renamed into place.
"""

from __future__ import annotations

import math
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["ChartPoint", "log_ticks", "log_range", "loglog_chart", "write_png"]

_INK = (0.10, 0.10, 0.12)
_GRID = (0.88, 0.88, 0.90)
_POINT = (0.15, 0.35, 0.75)
_MARK = (0.10, 0.60, 0.25)
_LINE = (0.80, 0.15, 0.15)


@dataclass(frozen=True)
class ChartPoint:
    """One labelled point of a chart.

    Attributes
    ----------
    x, y : float
        Position in data units (values <= 0 are drawn on the lower edge of a log axis).
    label : str
        Text drawn beside the point.
    marked : bool
        Draw the point larger, in another colour, with a ring (e.g. the recommended setting).
    """

    x: float
    y: float
    label: str
    marked: bool = False


def log_range(values: Sequence[float], min_ratio: float = 4.0, pad: float = 1.5) -> tuple[float, float]:
    """Bounds of a log axis showing every positive value with a margin.

    Parameters
    ----------
    values : sequence of float
        Data values; values <= 0 or not finite are ignored.
    min_ratio : float
        The axis spans at least this factor (so a 1-2-5 tick pattern has two ticks on it).
    pad : float
        Factor of margin below the smallest and above the largest value.

    Returns
    -------
    (lo, hi) : tuple of float
        0 < lo < hi.
    """
    v = [float(x) for x in values if math.isfinite(x) and x > 0]
    lo, hi = (min(v) / pad, max(v) * pad) if v else (1e-3, 1.0)
    if hi / lo < min_ratio:
        mid = math.sqrt(lo * hi)
        lo, hi = mid / math.sqrt(min_ratio), mid * math.sqrt(min_ratio)
    return lo, hi


def log_ticks(lo: float, hi: float, max_ticks: int = 7) -> list[float]:
    """Tick values of a log axis: the densest of 1-2-3-5, 1-2-5 or 1 per decade with few enough ticks.

    Parameters
    ----------
    lo, hi : float
        Axis bounds, 0 < lo < hi.
    max_ticks : int
        Largest number of ticks returned.

    Returns
    -------
    list of float
        Ascending tick values inside [lo, hi].
    """
    k0, k1 = math.floor(math.log10(lo)), math.ceil(math.log10(hi))
    ticks: list[float] = []
    for mantissas in ((1, 2, 3, 5), (1, 2, 5), (1,)):
        ticks = [float(f"{m}e{k}") for k in range(k0, k1 + 1) for m in mantissas]
        ticks = [t for t in ticks if lo <= t <= hi]
        if len(ticks) <= max_ticks:
            return ticks
    return ticks[::math.ceil(len(ticks) / max_ticks)]


def loglog_chart(points: Sequence[ChartPoint], *, title: str, xlabel: str, ylabel: str,
                 hline: float | None = None, hline_label: str = "", diagonal_label: str | None = None,
                 note: str = "",
                 x_format: Callable[[float], str] = "{:g}".format,
                 y_format: Callable[[float], str] = "{:g}".format,
                 width: int = 800, height: int = 520) -> np.ndarray:
    """Draw a log-log scatter of labelled points, with an optional horizontal line.

    Parameters
    ----------
    points : sequence of ChartPoint
    title, xlabel, ylabel : str
        Texts above the chart, under the x axis and above the y axis.
    hline : float, optional
        y value of a dashed horizontal line (e.g. a tolerance), drawn across the plot.
    hline_label : str
        Text at the right end of that line.
    diagonal_label : str, optional
        Given: a dashed line y = x across the plot (e.g. error = its interval), with this text at
        its upper end; both axes then span the same decades.
    note : str
        Small text at the bottom of the picture.
    x_format, y_format : callable(float) -> str
        Tick label of a value.
    width, height : int
        Picture size, pixels.

    Returns
    -------
    numpy.ndarray
        RGB float image, shape (height, width, 3), values in [0, 1].
    """
    import OpenImageIO as oiio
    alg = oiio.ImageBufAlgo
    buf = oiio.ImageBuf(oiio.ImageSpec(width, height, 3, oiio.FLOAT))
    alg.fill(buf, (1.0, 1.0, 1.0))
    left, right, top, bottom = 90, width - 40, 60, height - 80
    xlo, xhi = log_range([p.x for p in points])
    ylo, yhi = log_range([p.y for p in points] + ([hline] if hline else []))
    if diagonal_label is not None:  # one range for both axes, so that y = x is the diagonal
        xlo = ylo = min(xlo, ylo)
        xhi = yhi = max(xhi, yhi)

    def px(x: float) -> int:
        t = (math.log10(x) - math.log10(xlo)) / (math.log10(xhi) - math.log10(xlo)) if x > 0 else 0.0
        return int(round(left + t * (right - left)))

    def py(y: float) -> int:
        t = (math.log10(y) - math.log10(ylo)) / (math.log10(yhi) - math.log10(ylo)) if y > 0 else 0.0
        return int(round(bottom - t * (bottom - top)))

    for t in log_ticks(xlo, xhi):
        alg.render_line(buf, px(t), top, px(t), bottom, _GRID)
        alg.render_text(buf, px(t), bottom + 18, x_format(t), 13, "", _INK, alignx="center")
    for t in log_ticks(ylo, yhi):
        alg.render_line(buf, left, py(t), right, py(t), _GRID)
        alg.render_text(buf, left - 8, py(t) + 5, y_format(t), 13, "", _INK, alignx="right")
    alg.render_box(buf, left, top, right, bottom, _INK)
    alg.render_text(buf, left, 26, title, 17, "", _INK)
    alg.render_text(buf, left, top - 10, ylabel, 13, "", _INK)
    alg.render_text(buf, (left + right) // 2, bottom + 42, xlabel, 14, "", _INK, alignx="center")
    if note:
        alg.render_text(buf, left, height - 12, note, 12, "", _INK)
    if hline is not None and hline > 0:
        y = py(hline)
        for x in range(left, right, 14):  # dashes
            alg.render_line(buf, x, y, min(x + 8, right), y, _LINE)
            alg.render_line(buf, x, y + 1, min(x + 8, right), y + 1, _LINE)
        if hline_label:
            alg.render_text(buf, right - 6, y - 6, hline_label, 13, "", _LINE, alignx="right")
    if diagonal_label is not None:
        n_dash = 60
        for k in range(0, n_dash, 2):  # dashes along y = x, equal steps in log
            a, b = (xlo * (xhi / xlo) ** (k / n_dash), xlo * (xhi / xlo) ** ((k + 1) / n_dash))
            alg.render_line(buf, px(a), py(a), px(b), py(b), _LINE)
            alg.render_line(buf, px(a), py(a) + 1, px(b), py(b) + 1, _LINE)
        if diagonal_label:
            alg.render_text(buf, right - 6, top + 18, diagonal_label, 13, "", _LINE, alignx="right")
    for p in points:
        x, y = px(p.x), py(p.y)
        r = 7 if p.marked else 4
        colour = _MARK if p.marked else _POINT
        alg.render_box(buf, x - r, y - r, x + r, y + r, colour, fill=True)
        if p.marked:
            alg.render_box(buf, x - r - 4, y - r - 4, x + r + 4, y + r + 4, colour)
        to_left = x > (left + right) // 2
        alg.render_text(buf, x - r - 8 if to_left else x + r + 8, y - r - 4, p.label, 14, "",
                        colour if p.marked else _INK, alignx="right" if to_left else "left")
    return np.asarray(buf.get_pixels(oiio.FLOAT)).reshape(height, width, 3)


def write_png(path: str | os.PathLike, image: np.ndarray, description: str = "") -> Path:
    """Write an RGB float image (values in [0, 1]) as an 8-bit PNG, atomically.

    The image goes to a temporary name in the target folder first and is renamed into place,
    so ``path`` is either the old file or the complete new one.

    Parameters
    ----------
    path : str or os.PathLike
        Target ``.png`` file; its folder must exist.
    image : numpy.ndarray
        Shape (height, width, 3).
    description : str, optional
        The PNG's ``ImageDescription`` text chunk (luxsim writes ``luxsim run <run id>: ...``).

    Returns
    -------
    pathlib.Path
        ``path``.

    Raises
    ------
    OSError
        The file cannot be created or written.
    """
    import OpenImageIO as oiio
    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp.png")
    img = np.clip(np.asarray(image) * 255 + 0.5, 0, 255).astype(np.uint8)
    try:
        out = oiio.ImageOutput.create(str(tmp))
        spec = oiio.ImageSpec(img.shape[1], img.shape[0], 3, oiio.UINT8)
        if description:
            spec.attribute("ImageDescription", description)
        if out is None or not out.open(str(tmp), spec):
            raise OSError(f"{path}: cannot create image: {oiio.geterror()}")
        ok = out.write_image(img)
        out.close()
        if not ok:
            raise OSError(f"{path}: cannot write image: {oiio.geterror()}")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
