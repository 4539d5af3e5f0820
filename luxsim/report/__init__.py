"""Reports of ``luxsim validate`` and ``luxsim calibrate``: result records, report.json/html, junit.xml, SVG plots.

Modules: ``records`` (Row, Check, CaseResult: what one case or calibration produced),
``document`` (the report.json document and writing the three files), ``render`` (report.html and
junit.xml text), ``svgplot`` (inline SVG plots).  The format is ``schemas/report.schema.json``.
"""
