"""Exporters: the same scene written for other lighting codes, to run them side by side.

:mod:`luxsim.export.radiance` writes a scene for Radiance (``luxsim export radiance``).
"""

from __future__ import annotations

from .radiance import RadianceExport, export_radiance, illuminance_lux, radiance_value, run_radiance

__all__ = ["RadianceExport", "export_radiance", "illuminance_lux", "radiance_value", "run_radiance"]
