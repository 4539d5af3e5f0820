"""Text renderings of a report document: ``report.html`` (tables and inline SVG plots) and
``junit.xml`` (one testcase per case)."""

from __future__ import annotations

import html
import json
import xml.etree.ElementTree as ET

__all__ = ["render_html", "render_junit"]


def _e(x) -> str:
    return html.escape(str(x), quote=True)


def _num(v, pct: bool = False) -> str:
    if v is None:
        return "&ndash;"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        if pct:
            return f"{100 * v:+.3f} %"
        a = abs(v)
        if a != 0 and (a >= 1e5 or a < 1e-3):
            return f"{v:.4e}"
        return f"{v:.6g}"
    return _e(v)


_CSS = """
body{font-family:sans-serif;margin:24px;max-width:1200px;color:#222}
table{border-collapse:collapse;margin:8px 0 16px 0;font-size:12px}
th,td{border:1px solid #ccc;padding:3px 6px;text-align:right}
th{background:#f0f0f0} td.l,th.l{text-align:left}
.pass{color:#1a7f37;font-weight:bold}.fail{color:#cf222e;font-weight:bold}.error{color:#9a6700;font-weight:bold}
.badrow td{background:#fff0f0} .case{border-top:2px solid #888;margin-top:28px;padding-top:6px}
.meta{font-size:12px;color:#444} pre{font-size:11px;background:#f7f7f7;padding:6px;overflow-x:auto}
figure{display:inline-block;margin:6px 12px 6px 0;vertical-align:top} figcaption{font-size:11px;max-width:640px}
"""


def _rows_table(rows: list[dict]) -> str:
    if not rows:
        return ""
    extra_keys = []
    for r in rows:
        for k, v in r.get("extra", {}).items():
            if k not in extra_keys and not isinstance(v, (list, dict)):
                extra_keys.append(k)
    head = ["label", "reference", "ref &sigma;", "luxsim", "luxsim &sigma;", "error", "tolerance", "pass", "unit"]
    out = ["<table><tr>" + "".join(f'<th class="{"l" if h == "label" else ""}">{h}</th>' for h in head)
           + "".join(f"<th>{_e(k)}</th>" for k in extra_keys) + "</tr>"]
    for r in rows:
        cls = ' class="badrow"' if r.get("passed") is False else ""
        p = r.get("passed")
        pstr = "&ndash;" if p is None else ('<span class="pass">pass</span>' if p else '<span class="fail">FAIL</span>')
        tol = r.get("tolerance_rel")
        cells = [f'<td class="l">{_e(r["label"])}</td>', f"<td>{_num(r.get('reference'))}</td>",
                 f"<td>{_num(r.get('reference_sigma'))}</td>", f"<td>{_num(r.get('luxsim'))}</td>",
                 f"<td>{_num(r.get('luxsim_sigma'))}</td>", f"<td>{_num(r.get('error_rel'), pct=True)}</td>",
                 f"<td>{'&plusmn;' + format(100 * tol, '.3g') + ' %' if tol is not None else '&ndash;'}</td>",
                 f"<td>{pstr}</td>", f"<td>{_e(r.get('unit', ''))}</td>"]
        for k in extra_keys:
            v = r.get("extra", {}).get(k)
            cells.append(f"<td>{_num(v, pct=k.endswith('_rel') and isinstance(v, float))}</td>")
        out.append(f"<tr{cls}>" + "".join(cells) + "</tr>")
    out.append("</table>")
    return "".join(out)


def render_html(report: dict, plots: dict[str, list] | None = None, title: str | None = None) -> str:
    """The HTML report: summary table, then per case its provenance, checks, rows and plots.

    Parameters
    ----------
    report : dict
        From :func:`luxsim.report.document.build_report`.
    plots : dict case id -> list of (caption, svg), optional
    title : str, optional
        Page title (default ``luxsim <kind> report (<suite> suite)``).

    Returns
    -------
    str
        A self-contained HTML page.
    """
    plots = plots or {}
    t = title or f"luxsim {report['kind']} report" + (f" ({report['suite']} suite)" if report.get("suite") else "")
    s = report["summary"]
    verdict = '<span class="pass">PASSED</span>' if report["passed"] else '<span class="fail">FAILED</span>'
    rid = f"<meta name='luxsim-run-id' content='{_e(report['run_id'])}'>" if report.get("run_id") else ""
    out = [f"<!DOCTYPE html><html><head><meta charset='utf-8'>{rid}<title>{_e(t)}</title><style>{_CSS}</style></head><body>",
           f"<h1>{_e(t)}</h1>",
           f"<p class='meta'>luxsim {_e(report['luxsim_version'])} &middot; {_e(report['created_utc'])} &middot; "
           f"{_e(report['host']['platform'])}, {report['host']['cpus']} CPUs &middot; wall time "
           f"{report['wall_time_s']:.1f} s" + (f" &middot; run {_e(report['run_id'])}" if report.get("run_id") else "") + "</p>",
           f"<p>{verdict}: {s['passed']}/{s['cases']} cases passed"
           + (f"; failed: {_e(', '.join(s['failed_ids']))}" if s["failed_ids"] else "") + "</p>"]
    bench = report.get("benchmarks", {}).get("likelihood")
    if bench:
        out.append(f"<p>Likelihood evaluations (PreparedScene.evaluate re-solves, Cornell box, preset "
                   f"{_e(bench.get('preset'))}, {bench.get('patches')} patches, {bench.get('bands')} bands): "
                   f"<b>{bench['evals_per_s_median']:.0f} evaluations/s</b> (median of {len(bench['runs'])} runs of "
                   f"{bench['n_per_run']}: {', '.join(f'{x:.0f}' for x in bench['runs'])})</p>")
    out.append("<table><tr><th class='l'>case</th><th class='l'>compares against</th><th>status</th><th>time (s)</th>"
               "<th class='l'>title</th></tr>")
    for c in report["cases"]:
        out.append(f"<tr><td class='l'><a href='#{_e(c['id'])}'>{_e(c['id'])}</a></td>"
                   f"<td class='l'>{_e(c['compares_against']['type'])}</td>"
                   f"<td><span class='{c['status']}'>{c['status'].upper()}</span></td><td>{c['wall_time_s']:.1f}</td>"
                   f"<td class='l'>{_e(c['title'])}</td></tr>")
    out.append("</table>")
    for c in report["cases"]:
        ca = c["compares_against"]
        out.append(f"<div class='case' id='{_e(c['id'])}'><h2>{_e(c['id'])}: <span class='{c['status']}'>"
                   f"{c['status'].upper()}</span></h2><p>{_e(c['title'])}</p>")
        out.append("<table>" + "".join(
            f"<tr><th class='l'>{k}</th><td class='l'>{_e(v)}</td></tr>" for k, v in [
                ("compares against", f"{ca['type']}: {ca.get('label', '')}"), ("source", ca.get("source", "")),
                ("provenance", ca.get("provenance", "")), ("scene", c.get("scene") or ""),
                ("tolerance", c["tolerance"].get("description", json.dumps(c["tolerance"]))),
                ("rationale", c["rationale"]), ("settings", json.dumps(c.get("settings", {}))),
                ("overrides", ", ".join(c.get("overrides") or []) or "none")]) + "</table>")
        if c.get("message"):
            out.append(f"<p class='{c['status']}'>{_e(c['message'])}</p>")
        if c["checks"]:
            out.append("<table><tr><th class='l'>acceptance check</th><th class='l'>value</th><th class='l'>required</th>"
                       "<th>result</th></tr>" + "".join(
                           f"<tr{' class=badrow' if not k['passed'] else ''}><td class='l'>{_e(k['name'])}</td>"
                           f"<td class='l'>{_e(k['value'])}</td><td class='l'>{_e(k['threshold'])}</td>"
                           f"<td><span class='{'pass' if k['passed'] else 'fail'}'>{'pass' if k['passed'] else 'FAIL'}"
                           f"</span></td></tr>" for k in c["checks"]) + "</table>")
        out.append(_rows_table(c["rows"]))
        for cap, svg in plots.get(c["id"], []):
            out.append(f"<figure>{svg}<figcaption>{_e(cap)}</figcaption></figure>")
        m = {k: v for k, v in c.get("metrics", {}).items() if k != "traceback"}
        if m:
            out.append("<details><summary>metrics</summary><pre>" + _e(json.dumps(m, indent=1)) + "</pre></details>")
        if c.get("metrics", {}).get("traceback"):
            out.append("<pre>" + _e(c["metrics"]["traceback"]) + "</pre>")
        out.append("</div>")
    out.append("</body></html>")
    return "\n".join(out)


def render_junit(report: dict) -> str:
    """JUnit XML: one ``testcase`` per case; failures and errors carry the failing rows/checks.

    Parameters
    ----------
    report : dict
        From :func:`luxsim.report.document.build_report`.

    Returns
    -------
    str
        The XML document.
    """
    s = report["summary"]
    name = f"luxsim-{report['kind']}" + (f".{report['suite']}" if report.get("suite") else "")
    root = ET.Element("testsuites", name=name, tests=str(s["cases"]), failures=str(s["failed"]),
                      errors=str(s["errors"]), time=f"{report['wall_time_s']:.2f}")
    suite = ET.SubElement(root, "testsuite", name=name, tests=str(s["cases"]), failures=str(s["failed"]),
                          errors=str(s["errors"]), time=f"{report['wall_time_s']:.2f}",
                          timestamp=report["created_utc"])
    if report.get("run_id"):
        props = ET.SubElement(suite, "properties")
        ET.SubElement(props, "property", name="luxsim.run_id", value=str(report["run_id"]))
    for c in report["cases"]:
        tc = ET.SubElement(suite, "testcase", classname=name, name=c["id"], time=f"{c['wall_time_s']:.2f}")
        if c["status"] in ("fail", "error"):
            tag = "failure" if c["status"] == "fail" else "error"
            el = ET.SubElement(tc, tag, message=f"{c['id']}: {c.get('message', '')}"[:2000])
            bad = [k for k in c["checks"] if not k["passed"]]
            el.text = "\n".join([f"{k['name']}: {k['value']} (required {k['threshold']})" for k in bad]
                                + [f"{r['label']}: reference {r['reference']}, luxsim {r['luxsim']}, error "
                                   f"{100 * (r['error_rel'] or 0):+.3f} %" for r in c["rows"] if r.get("passed") is False]
                                + ([c["metrics"]["traceback"]] if c.get("metrics", {}).get("traceback") else []))
        out = ET.SubElement(tc, "system-out")
        out.text = "; ".join(f"{k['name']}: {k['value']}" for k in c["checks"])
    ET.indent(root)
    return '<?xml version="1.0" encoding="UTF-8"?>\n' + ET.tostring(root, encoding="unicode") + "\n"
