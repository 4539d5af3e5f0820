"""luxsim's validation record: reference data with provenance and the cases built on it.

Installed as the package ``luxsim_validation`` so that ``luxsim validate`` works from a
non-editable install; every data file is found relative to this package
(``Path(__file__).parent``), never via the repository root.

Modules: ``case_files`` (paths and data files a case names, references), ``overrides``
(``--case-override``), ``loading`` (the cases of a suite), ``context`` (shared state of a suite
run), ``runners`` (one runner per case kind, ``RUNNERS`` and ``run_case``), ``suite``
(``luxsim validate``), ``build_scenes`` (generates ``scenes/``).  The calibration and uncertainty
engine is :mod:`luxsim.calibration`, the report writer :mod:`luxsim.report`.  See README.md.
"""
