"""Plant identification from recorded runs: what the data says about ``config/plant`` presets.

``data`` turns bags into control-period series, ``segments`` cuts them into usable stretches,
``fit`` estimates the plant's parameters by a simulation-error least-squares fit that runs
:class:`crawler_sm_adrc.core.plant.CrawlerPlant` itself (no second copy of the model), ``preset``
writes the complete plant preset and ``report`` the Markdown report (docs/identify.md).
"""

from .fit import FitResult, IdentifyError, identify
from .segments import Segment, cut_segments

__all__ = ["FitResult", "IdentifyError", "Segment", "cut_segments", "identify"]
