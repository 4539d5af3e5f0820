"""The lighting engineer's report: one self-contained HTML file from a results folder.

``luxsim report RESULTS_DIR`` and ``luxsim solve --report`` write ``report.html`` into the
folder a solve wrote (``results.json``, ``luxmap_*.png``, ``isolux_*.png``, ``view.png``).  Every
image is embedded as a ``data:`` URI and the styles are inline: the file has no external
resource and can be mailed to a client as it is.

Sections (each one only when results.json has what it needs, so an older results.json still
gives a report): project summary (scene, dates, luxsim version, quality preset, seed,
maintenance factor), luminaire schedule, calculation surfaces (E_m, E_min, E_max, U0,
requirement and verdict), glare (UGR at observer positions), cylindrical illuminance, walls and
ceiling, plots, rendered view, accuracy (the 95 % intervals and how they were obtained), notes.
"""

from __future__ import annotations

import base64
import datetime as _dt
import json
import math
from pathlib import Path

import numpy as np

from ..errors import InputError
from ..output_set import OutputSet
from ..results import atomic_write_text
from .render import _e

__all__ = ["REPORT_NAME", "load_results", "render_engineer_html", "write_engineer_report"]

#: File name of the report inside the results folder.
REPORT_NAME = "report.html"

_CSS = """
:root{--ink:#1d232b;--muted:#5b6570;--line:#d5dbe1;--head:#eef2f5;--accent:#1f4e79}
*{box-sizing:border-box}
body{font-family:"Segoe UI",Helvetica,Arial,sans-serif;color:var(--ink);margin:0;background:#fff;font-size:14px;line-height:1.45}
main{max-width:1040px;margin:0 auto;padding:28px 32px 48px}
header.title{border-bottom:3px solid var(--accent);padding-bottom:10px;margin-bottom:18px}
header.title h1{margin:0;font-size:26px;color:var(--accent)} header.title p{margin:4px 0 0;color:var(--muted)}
h2{font-size:18px;color:var(--accent);border-bottom:1px solid var(--line);padding-bottom:4px;margin:30px 0 10px}
h3{font-size:15px;margin:18px 0 6px}
table{border-collapse:collapse;width:100%;margin:6px 0 12px;font-size:13px}
th,td{border:1px solid var(--line);padding:4px 8px;text-align:right;vertical-align:top}
th{background:var(--head);font-weight:600} .l{text-align:left}
table.kv th{width:28%;text-align:left} table.kv td{text-align:left}
.pass{color:#1a7f37;font-weight:700}.fail{color:#c62828;font-weight:700}.undecided{color:#9a6700;font-weight:700}
.badge{display:inline-block;padding:1px 8px;border-radius:10px;font-size:12px;font-weight:700}
.badge.pass{background:#e6f4ea}.badge.fail{background:#fde7e7}.badge.undecided{background:#fff4d6}
.note{color:var(--muted);font-size:12.5px} .small{font-size:12px}
figure{margin:10px 0 18px;page-break-inside:avoid} figure img{max-width:100%;border:1px solid var(--line)}
figcaption{font-size:12.5px;color:var(--muted);margin-top:4px}
.pair figure img{max-width:min(100%,820px)}
.summary{display:flex;gap:12px;flex-wrap:wrap;margin:8px 0 4px}
.card{border:1px solid var(--line);border-radius:6px;padding:8px 12px;min-width:150px}
.card b{display:block;font-size:20px} .card span{color:var(--muted);font-size:12px}
footer{margin-top:36px;border-top:1px solid var(--line);padding-top:8px;color:var(--muted);font-size:12px}
@media print{main{padding:0} h2{page-break-after:avoid} .pair figure{flex:1 1 100%}}
"""

_VERDICT_CLASS = {"pass": "pass", "fail": "fail", "not decidable": "undecided"}


def load_results(results_dir: str | Path) -> dict:
    """Read ``results.json`` of a results folder.

    Raises
    ------
    InputError
        The folder or its results.json is missing or not a luxsim results file.
    """
    d = Path(results_dir)
    f = d / "results.json"
    if not d.is_dir():
        raise InputError(str(d), "is not a folder (expected the --out folder of luxsim solve)")
    if not f.is_file():
        raise InputError(str(f), "not found (expected the --out folder of luxsim solve)")
    try:
        res = json.loads(f.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(str(f), f"is not valid JSON ({exc})") from None
    if not isinstance(res, dict) or "grids" not in res or "luxsim_version" not in res:
        raise InputError(str(f), "is not a luxsim results file (no 'grids' / 'luxsim_version')")
    return res


# ------------------------------------------------------------------ formatting
def _lx(v) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "&ndash;"
    v = float(v)
    if v == 0:
        return "0"
    return f"{v:.0f}" if abs(v) >= 100 else f"{v:.1f}" if abs(v) >= 1 else f"{v:.2f}"


def _f(v, digits: int = 2) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "&ndash;"
    return f"{float(v):.{digits}f}"


def _verdict(v) -> str:
    if not v:
        return "&ndash;"
    cls = _VERDICT_CLASS.get(str(v), "")
    text = "not decidable at this accuracy" if v == "not decidable" else str(v)
    return f"<span class='badge {cls}'>{_e(text)}</span>"


def _vec(v, digits: int = 2) -> str:
    return "(" + ", ".join(f"{float(x):.{digits}f}" for x in v) + ")" if v else "&ndash;"


def _table(head: list[str], rows: list[list[str]], left=1, cls: str = "") -> str:
    """An HTML table; ``left``: the first n columns, or a set of column indices, are text (left-aligned)."""
    lc = set(range(left)) if isinstance(left, int) else set(left)
    th = "".join(f"<th class='{'l' if i in lc else ''}'>{h}</th>" for i, h in enumerate(head))
    body = "".join("<tr>" + "".join(f"<td class='{'l' if i in lc else ''}'>{c}</td>" for i, c in enumerate(r))
                   + "</tr>" for r in rows)
    return f"<table class='{cls}'><tr>{th}</tr>{body}</table>"


def _img(data: bytes, alt: str, mime: str = "image/png") -> str:
    return f"<img alt='{_e(alt)}' src='data:{mime};base64,{base64.b64encode(data).decode('ascii')}'>"


def _grid_name(path: str) -> str:
    return path.strip("/").replace("/", "_")


# ------------------------------------------------------------------ sections
def _summary(res: dict, results_dir: Path) -> str:
    mf = res.get("maintenance_factor")
    mf_src = res.get("maintenance_factor_source")
    if mf is None:
        mf_txt = "1.00 assumed (not recorded in results.json): all values are initial values"
    else:
        mf_txt = f"{float(mf):.2f}" + (f" ({_e(mf_src)})" if mf_src else "")
    rj = results_dir / "results.json"  # absent while the report joins a solve's output set: now
    written = (_dt.datetime.fromtimestamp(rj.stat().st_mtime, _dt.timezone.utc) if rj.is_file()
               else _dt.datetime.now(_dt.timezone.utc))
    q = res.get("quality", {})
    p = res.get("patches", {})
    sp = res.get("spectral", {})
    rows = [("Scene", _e(res.get("scene", ""))),
            ("Calculated", written.strftime("%Y-%m-%d %H:%M UTC") + " <span class='note'>(time of results.json)</span>"),
            ("Software", f"luxsim {_e(res.get('luxsim_version', '?'))}"),
            ("Quality preset", f"{_e(q.get('name', '?'))} <span class='note'>(patch edge "
             f"{_f(q.get('patch_edge_used_m', q.get('patch_edge_m')), 2)} m, {_e(p.get('count', '?'))} patches, "
             f"{_e(q.get('gather_rays', '?'))} gather rays per point)</span>"),
            ("Random seed", _e(res.get("seed", "?")) + " <span class='note'>(the same seed gives the same numbers)</span>"),
            ("Maintenance factor", mf_txt),
            ("Spectral bands", f"{_e(sp.get('bands', '?'))} <span class='note'>({_e(sp.get('reason', ''))})</span>")]
    cards = []
    for g in res.get("grids", []):
        v = (g.get("verdict") or {}).get("overall")
        if v:
            cards.append(f"<div class='card'><span>{_e(g['path'])}</span><b>{_verdict(v)}</b></div>")
    kv = "<table class='kv'>" + "".join(f"<tr><th>{k}</th><td>{v}</td></tr>" for k, v in rows) + "</table>"
    return ("<h2>1. Project summary</h2>" + kv
            + (f"<div class='summary'>{''.join(cards)}</div>" if cards else ""))


def _tabular_ugr(t) -> str:
    """CIE 190 tabular UGR: crosswise / endwise (a dict from luxsim.glare.tabular_ugr), or a number."""
    if t is None:
        return "&ndash;"
    if isinstance(t, dict):
        c, e = t.get("ugr_crosswise"), t.get("ugr_endwise")
        if c is None and e is None:
            return "&ndash;"
        return f"{_f(c, 1)} / {_f(e, 1)}<br><span class='note'>crosswise / endwise</span>"
    return _f(t, 1)


def _schedule(res: dict) -> str:
    sched = res.get("luminaire_schedule")
    note = ""
    if sched is None:  # older results: group the luminaire list by kind and flux
        groups: dict = {}
        for lum in res.get("luminaires", []):
            key = (lum.get("kind", "?"), round(float(lum.get("flux_lm", 0.0)), 1))
            groups.setdefault(key, []).append(lum["path"])
        sched = [{"path": ", ".join(paths), "count": len(paths), "lumens": flux, "kind": kind}
                 for (kind, flux), paths in groups.items()]
        note = ("<p class='note'>Photometric file, CCT and tabular UGR are not recorded in this results.json; "
                "luminaires are grouped by kind and flux.</p>")
    rows, total_n, total_lm = [], 0, 0.0
    for k, s in enumerate(sched, start=1):
        n, lm = int(s.get("count", 1)), float(s.get("lumens", 0.0))
        total_n += n
        total_lm += n * lm
        rows.append([str(k), f"<span class='small'>{_e(s.get('path', ''))}</span>", str(n), f"{lm:.0f}",
                     f"{n * lm:.0f}", _e(Path(str(s["file"])).name) if s.get("file") else _e(s.get("kind", "&ndash;")),
                     _f(s.get("cct_K"), 0) if s.get("cct_K") else "&ndash;",
                     _tabular_ugr(s.get("tabular_ugr"))])
    rows.append(["", "<b>total</b>", f"<b>{total_n}</b>", "", f"<b>{total_lm:.0f}</b>", "", "", ""])
    return ("<h2>2. Luminaire schedule</h2>"
            + _table(["#", "luminaires", "count", "flux each / lm", "flux total / lm", "photometry file (or kind)", "CCT / K",
                      "tabular UGR<br><span class='note'>CIE 190</span>"], rows, left={1, 5}) + note)


def _requirement_text(req: dict | None) -> str:
    if not req:
        return "&ndash;"
    parts = []
    if req.get("illuminance_lux") is not None:
        parts.append(f"&#274;<sub>m</sub> &ge; {float(req['illuminance_lux']):g} lx")
    if req.get("uniformity") is not None:
        parts.append(f"U<sub>0</sub> &ge; {float(req['uniformity']):g}")
    if req.get("ugr") is not None:
        parts.append(f"UGR<sub>L</sub> &le; {float(req['ugr']):g}")
    return "<br>".join(parts) or "&ndash;"


def _grids(res: dict) -> str:
    mf = res.get("maintenance_factor")
    maint = any(g.get("stats_maintained") for g in res.get("grids", []))
    head = ["calculation surface", "points", "&#274;<sub>m</sub> / lx", "E<sub>min</sub> / lx",
            "E<sub>max</sub> / lx", "U<sub>0</sub>", "&plusmn; 95 % / lx<br><span class='note'>largest</span>"]
    if maint:
        head[2:2] = ["&#274; initial / lx"]
        head[3] = "&#274;<sub>m</sub> / lx<br><span class='note'>maintained</span>"
    head += ["requirement", "verdict"]
    rows, reasons = [], []
    for g in res.get("grids", []):
        s0 = g.get("stats", {})
        s = g.get("stats_maintained") or s0
        ci = max(g.get("ci95_lux") or [0.0])
        row = [_e(g["path"]) + (" <span class='note'>(generated work plane)</span>" if g.get("generated") else ""),
               str(len(g.get("illuminance_lux", [])))]
        if maint:
            row.append(_lx(s0.get("E_avg_lux")))
        v = g.get("verdict") or {}
        row += [_lx(s.get("E_avg_lux")), _lx(s.get("E_min_lux")), _lx(s.get("E_max_lux")), _f(s.get("U0")),
                _lx(ci * (float(mf) if (maint and mf is not None) else 1.0)), _requirement_text(g.get("requirement")),
                _verdict(v.get("overall")) + ("".join(
                    f"<br><span class='small'>{label}: {_verdict(v.get(k))}</span>"
                    for k, label in (("illuminance", "&#274;<sub>m</sub>"), ("uniformity", "U<sub>0</sub>"), ("ugr", "UGR"))
                    if v.get(k)) if v else "")]
        rows.append(row)
        if v.get("reason"):
            reasons.append(f"<li><b>{_e(g['path'])}</b>: {_e(v['reason'])}</li>")
    mf_note = (f"Maintained values = initial &times; maintenance factor {float(mf):.2f}." if maint and mf is not None
               else "Values are initial illuminances (maintenance factor 1.00)." if mf is None or float(mf) == 1.0
               else f"Maintenance factor {float(mf):.2f}.")
    return ("<h2>3. Calculation surfaces (illuminance)</h2>" + _table(head, rows, left={0, len(head) - 2, len(head) - 1})
            + f"<p class='note'>&#274;<sub>m</sub> average, E<sub>min</sub> / E<sub>max</sub> smallest / largest point value, "
              f"U<sub>0</sub> = E<sub>min</sub> / &#274;<sub>m</sub> (EN 12464-1). {mf_note} A verdict is "
              f"<i>not decidable at this accuracy</i> when the 95 % interval straddles the limit.</p>"
            + ("" if any(g.get("requirement") for g in res.get("grids", [])) else
               "<p class='note'>No requirement was set for these calculation surfaces (the stage's "
               "<code>luxsim:requirement:*</code> attributes or <code>luxsim solve --requirement</code>), so no "
               "verdict is given.</p>")
            + (f"<ul class='small'>{''.join(reasons)}</ul>" if reasons else ""))


def _glare(res: dict) -> str:
    obs = res.get("observers")
    if not obs:
        return ""
    rows = []
    for o in obs:
        lums = o.get("luminaires") or []
        ci = o.get("ugr_ci95")
        rows.append([_e(o.get("path", "")), _vec(o.get("position_m")), _vec(o.get("view_dir")),
                     f"<b>{_f(o.get('ugr'), 1)}</b>" + (f" &plusmn; {_f(ci, 1)}" if ci is not None else ""),
                     _f(o.get("background_luminance_cd_m2"), 1), str(len(lums))])
    return ("<h2>4. Glare: unified glare rating at the observer positions</h2>"
            + _table(["observer", "eye position / m", "view direction", "UGR", "background L<sub>b</sub> / cd/m&sup2;",
                      "luminaires in view"], rows)
            + "<p class='note'>UGR = 8 log<sub>10</sub>[(0.25 / L<sub>b</sub>) &Sigma; L<sup>2</sup>&omega; / p<sup>2</sup>] "
              "(CIE 117:1995), Guth position index p, luminaire luminance L from its photometry towards the eye, "
              "background luminance L<sub>b</sub> from the solved indirect illuminance at the eye.</p>")


def _cylindrical(res: dict) -> str:
    rows = []
    for g in res.get("grids", []):
        c = g.get("cylindrical")
        if c:
            rows.append([_e(g["path"]), _f(c.get("height_m"), 2), _lx(c.get("E_z_avg_lux")), _lx(c.get("E_z_min_lux")),
                         _lx(c.get("semi_cylindrical_avg_lux")), _f(c.get("modelling_index"), 2)])
    if not rows:
        return ""
    return ("<h2>5. Cylindrical illuminance and modelling</h2>"
            + _table(["calculation surface", "height / m", "&#274;<sub>z</sub> / lx", "E<sub>z,min</sub> / lx",
                      "&#274; semi-cylindrical / lx", "modelling index &#274;<sub>z</sub> / &#274;<sub>h</sub>"], rows)
            + "<p class='note'>EN 12464-1:2021 asks for &#274;<sub>z</sub> &ge; 50 lx (150 lx where faces must be seen "
              "well) and a modelling index between 0.30 and 0.60.</p>")


def _surfaces(res: dict) -> str:
    out = ["<h2>6. Walls, ceiling and other surfaces</h2>"]
    rs = res.get("room_surfaces")
    if rs:
        rows = [[_e(name), _lx(v.get("E_avg_lux")),
                 f"&#274;<sub>m</sub> &ge; {float(v['requirement_lux']):g} lx" if v.get("requirement_lux") is not None
                 else "&ndash;", _verdict(v.get("verdict"))] for name, v in rs.items()]
        out.append(_table(["surface", "&#274;<sub>m</sub> / lx", "requirement (EN 12464-1:2021, offices)", "verdict"], rows,
                          left={0, 2, 3}))
    surf = res.get("surfaces") or []
    if surf:
        rows = [[_e(s["path"]), _f(s.get("area_m2"), 2), _lx(s.get("illuminance_avg_lux")),
                 _lx(s.get("illuminance_direct_avg_lux")), _f(s.get("luminance_avg_cd_m2"), 1)] for s in surf]
        out.append("<h3>Per surface (area-weighted means over its patches)</h3>"
                   + _table(["surface", "area / m&sup2;", "&#274; / lx", "&#274; direct / lx", "L / cd/m&sup2;"], rows))
    return "".join(out) if len(out) > 1 else ""


def _plots(res: dict, results_dir: Path) -> str:
    out = []
    for g in res.get("grids", []):
        name = _grid_name(g["path"])
        figs = []
        for prefix, cap in (("luxmap_", "false-colour illuminance, lx, one cell per calculation point"),
                            ("isolux_", "isolux lines, lx, over the plan section of the walls; squares: luminaires")):
            f = results_dir / f"{prefix}{name}.png"
            if f.is_file():
                figs.append(f"<figure>{_img(f.read_bytes(), f'{prefix}{name}')}<figcaption>{_e(g['path'])}: {cap}"
                            f"</figcaption></figure>")
        if figs:
            out.append(f"<h3>{_e(g['path'])}</h3><div class='pair'>{''.join(figs)}</div>")
    view = results_dir / "view.png"
    if view.is_file():
        out.append("<h3>Rendered view</h3><figure>" + _img(view.read_bytes(), "rendered view")
                   + "<figcaption>Rendered view of the solved scene (view.png).</figcaption></figure>")
    return ("<h2>7. Plots</h2>" + "".join(out)) if out else ""


def _worst(g: dict) -> tuple[float, int]:
    """Relative width and index of the widest relative 95 % interval on a grid (-1 if none)."""
    E = np.asarray(g.get("illuminance_lux") or [], dtype=np.float64)
    ci = np.asarray(g.get("ci95_lux") or [], dtype=np.float64)
    if not len(E) or len(ci) != len(E) or E.max() <= 0:
        return 0.0, -1
    ok = E > 1e-6 * E.max()
    rel = np.where(ok, ci / np.where(ok, E, 1.0), -1.0)
    i = int(np.argmax(rel))
    return (float(rel[i]), i) if rel[i] >= 0 else (0.0, -1)


def _accuracy(res: dict) -> str:
    err, sv = res.get("error", {}), res.get("solver", {})
    parts = ("gather", "form_factor", "shadow", "mesh", "band")
    rows = []
    for g in res.get("grids", []):
        rel, i = _worst(g)
        if i < 0:
            continue
        E = g["illuminance_lux"][i]
        cells = [_e(g["path"]), _lx(max(g.get("ci95_lux") or [0.0])), f"{100 * rel:.1f} %", f"{_lx(E)} &plusmn; {_lx(g['ci95_lux'][i])}"]
        for p in parts:
            v = g.get(f"ci95_{p}_lux")
            cells.append(_lx(v[i]) if v else "&ndash;")
        rows.append(cells)
    eb = err.get("energy_balance") or {}
    items = [f"<li><b>What the &plusmn; 95 % intervals contain.</b> {_e(err.get('ci95_note', 'not recorded'))}</li>"]
    if sv:
        items.append(f"<li><b>Radiosity solver.</b> {_e(sv.get('method', '?'))}, {_e(sv.get('iterations', '?'))} iterations, "
                     f"residual {float(sv.get('residual', float('nan'))):.1e} (tolerance {float(sv.get('tolerance', float('nan'))):.0e}, "
                     f"{'converged' if sv.get('converged') else '<b>not converged</b>'})"
                     + (f", error bound {float(sv['error_bound']):.1e} of the reflected flux"
                        if isinstance(sv.get("error_bound"), (int, float)) else "") + ".</li>")
    if eb:
        items.append(f"<li><b>Energy balance.</b> Emitted {float(eb.get('emitted_lm', 0)):.0f} lm; absorbed + escaped "
                     f"differs by {100 * float(eb.get('residual', 0)):+.2f} % &plusmn; {100 * float(eb.get('sigma', 0)):.2f} % "
                     f"(ray-counted escape; a check of the whole solve, not part of the intervals).</li>")
    mesh = err.get("mesh_error")
    if mesh:
        coarser = mesh.get("coarser_patch_edge_m")
        items.append(f"<li><b>Patch-size error.</b> {_e(mesh.get('method', ''))}, coarse mesh edges "
                     f"{_f(mesh.get('coarse_patch_edge_m'), 2)}" + (f" and {_f(coarser, 2)}" if coarser else "")
                     + " m.</li>")
    t = res.get("target")
    if t:
        items.append(f"<li><b>Target accuracy.</b> {100 * float(t.get('target_error_rel', 0)):.2f} % requested, "
                     f"{100 * float(t.get('achieved_rel', 0)):.2f} % achieved ({'met' if t.get('met') else 'not met'}: "
                     f"{_e(t.get('stopped_because', ''))}).</li>")
    return ("<h2>8. Accuracy of the results</h2>"
            "<p>Every value carries a 95 % interval: the sampled parts of the calculation (Monte Carlo) at 95 % "
            "confidence plus the bounded ones; the table gives, per calculation surface, the point with the widest "
            "relative interval and what its interval is made of (the sampled parts, final gather, form factors and "
            "shadow rays, add in quadrature; the bounded ones, patch size and spectral bands, add linearly).</p>"
            + (_table(["calculation surface", "largest &plusmn; / lx", "widest relative", "at that point / lx",
                       "final gather", "form factors", "shadow rays", "patch size", "spectral bands"], rows)
               if rows else "")
            + f"<ul class='small'>{''.join(items)}</ul>")


def _notes(res: dict) -> str:
    w = res.get("warnings") or []
    if not w:
        return ""
    return "<h2>9. Notes from the calculation</h2><ul class='small'>" + "".join(f"<li>{_e(x)}</li>" for x in w) + "</ul>"


def render_engineer_html(res: dict, results_dir: str | Path, title: str | None = None) -> str:
    """The report as one self-contained HTML page.

    Parameters
    ----------
    res : dict
        The parsed results.json (:func:`load_results`).
    results_dir : path
        Folder holding results.json and the images (``luxmap_<grid>.png``, ``isolux_<grid>.png``,
        ``view.png``), which are embedded as ``data:`` URIs.
    title : str, optional
        Default: "Lighting calculation: <scene file stem>".

    Returns
    -------
    str
    """
    d = Path(results_dir)
    scene = Path(str(res.get("scene", "scene"))).stem or "scene"
    t = title or f"Lighting calculation: {scene}"
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    body = [f"<header class='title'><h1>{_e(t)}</h1><p>Illuminance, uniformity, glare and surface illuminance "
            f"checked against EN 12464-1 &middot; luxsim {_e(res.get('luxsim_version', '?'))}</p></header>",
            _summary(res, d), _schedule(res), _grids(res), _glare(res), _cylindrical(res), _surfaces(res),
            _plots(res, d), _accuracy(res), _notes(res),
            f"<footer>Report generated {now} by luxsim {_e(res.get('luxsim_version', '?'))} from "
            f"{_e(d.resolve().name)}/results.json. Units: lx (illuminance), cd/m&sup2; (luminance), lm (flux), m.</footer>"]
    html_body = "".join(body)
    parts = html_body.split("<h2>")
    for k in range(1, len(parts)):  # number the sections that are there
        parts[k] = f"{k}. " + parts[k].split(". ", 1)[1]
    html_body = "<h2>".join(parts)
    rid = f"<meta name='luxsim-run-id' content='{_e(res['run_id'])}'>" if res.get("run_id") else ""
    return (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>{rid}<title>{_e(t)}</title>"
            f"<meta name='viewport' content='width=device-width, initial-scale=1'><style>{_CSS}</style></head>"
            f"<body><main>{html_body}</main></body></html>\n")


def write_engineer_report(results_dir: str | Path, out: str | Path | None = None) -> Path:
    """Write the report of a results folder.

    ``RESULTS_DIR/report.html`` (the default) joins the solve's output set: the set is staged
    again with the report added and swapped in whole (:class:`luxsim.output_set.OutputSet`), under
    the solve's run id (the report is of that run; its ``<meta name='luxsim-run-id'>`` says so)
    and with ``results.json`` listing it.  Another ``out`` is one file, written atomically.
    A folder of an older luxsim (no ``files`` in results.json) gets report.html written in place.

    Parameters
    ----------
    results_dir : path
        A folder written by ``luxsim solve`` / :meth:`luxsim.results.Results.write`.
    out : path, optional
        The HTML file; default ``RESULTS_DIR/report.html``.

    Returns
    -------
    Path

    Raises
    ------
    InputError
        Not a results folder, a file its results.json lists is missing, or the folder cannot be
        replaced (it is the current folder or holds files that are not the set's).
    """
    import os

    d = Path(results_dir)
    res = load_results(d)
    path = Path(out) if out is not None else d / REPORT_NAME
    files, rid = res.get("files"), res.get("run_id")
    in_set = os.path.realpath(path) == os.path.realpath(d / REPORT_NAME)
    if not in_set or not isinstance(files, list) or not isinstance(rid, str) or not rid:
        atomic_write_text(path, render_engineer_html(res, d))
        return path
    names = [f["name"] for f in files if isinstance(f, dict) and isinstance(f.get("name"), str)
             and f["name"] != REPORT_NAME]
    missing = [n for n in names if not (d / n).is_file()]
    if missing:
        raise InputError(str(d / missing[0]), "listed in results.json but missing: the folder is not a complete set")
    try:
        stage = OutputSet(d, run_id=rid, flag="RESULTS_DIR")
    except ValueError:
        raise InputError(str(d / "results.json"), f"run_id {rid!r} is not a luxsim run id") from None
    with stage as s:
        for n in names:  # the solve's files, unchanged (hard links where the file system has them)
            target = s.path(n)
            try:
                os.link(d / n, target)
            except OSError:
                s.add_file(n, d / n)
            s.add_written(n)
        s.add_text(REPORT_NAME, render_engineer_html(res, s.staging))
        manifest = {k: v for k, v in res.items() if k not in ("run_id", "files")}
        final = s.commit(manifest)
    return final[REPORT_NAME]
