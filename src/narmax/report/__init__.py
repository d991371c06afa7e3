"""The self-contained HTML report of a fit or a model (``narmax report``, ``narmax fit --report``).

:func:`build_report` renders the Jinja2 template ``templates/report.html.j2`` with the figures embedded as
base64 PNG (the file needs no network access); :mod:`narmax.report.provenance` records the data files of a
fit with their SHA-256 so that a later report can find and check them.
"""

from __future__ import annotations

from .builder import DataSet, build_report
from .provenance import check_data_file, data_file_entry, file_sha256, fit_provenance

__all__ = ["DataSet", "build_report", "check_data_file", "data_file_entry", "file_sha256", "fit_provenance"]
