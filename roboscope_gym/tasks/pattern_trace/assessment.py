"""PatternTrace's own part of the assessment (hooks of its `SPEC`; plain data in, plain data out)."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

# the success rule's module: its thresholds are read from it when used (one figure each, never a copy)
from roboscope_gym.tasks.pattern_trace import task as rule
from roboscope_gym.tasks.spec import AttemptFacts, Outcome, ReportSection

#: penalty seconds times the fraction of contact samples outside the band (ours: docs/assessment.md)
BAND_DEVIATION_S = 100.0


def extra_penalties(metrics: Mapping[str, float], task_metrics: Mapping[str, float]) -> dict[str, float]:
    """FLS scores the pattern cut on the area cut outside the lines: here the tracing's share of
    contact outside the band, ``band_deviation`` = `BAND_DEVIATION_S` x (1 - the in-band fraction)."""
    if "in_band_fraction" not in task_metrics:
        return {}
    return {"band_deviation": BAND_DEVIATION_S * (1.0 - float(task_metrics["in_band_fraction"]))}


def _pct(x) -> str:
    return "n/a" if x is None or not math.isfinite(float(x)) else f"{100.0 * float(x):.0f} %"


def report_section(attempts: Sequence[AttemptFacts]) -> ReportSection:
    """Per attempt: how much of the circle was traced, how much of the contact stayed in the band,
    how often the tip left it, and how far from the line it ran."""
    rows = []
    for a in attempts:
        tm = a.task_metrics
        rms = tm.get("rms_deviation_m")
        rows.append((a.number, _pct(tm.get("coverage")), _pct(tm.get("in_band_fraction")),
                     int(a.metrics.get("band_exits", 0)), "n/a" if rms is None else f"{1e3 * float(rms):.2f}"))
    return ReportSection(
        title="The trace", note=(f"Success needs {_pct(rule.COVERAGE_NEEDED)} of the circle covered with "
              f"{_pct(rule.IN_BAND_NEEDED)} of the contact in the 2 mm band."),
        columns=("attempt", "circle covered", "contact in the band", "band exits", "RMS off the line (mm)"), rows=rows)


def outcome(task_metrics: Mapping[str, float], task_kwargs: Mapping[str, Any], success: bool) -> Outcome:
    """"circle traced 80 % (95 % needed), contact in the band 93 % (90 % needed)"."""
    cover = float(task_metrics.get("coverage", 0.0))
    band = float(task_metrics.get("in_band_fraction", 0.0))
    text = (f"circle traced {_pct(cover)} ({_pct(rule.COVERAGE_NEEDED)} needed), contact in the band {_pct(band)} "
            f"({_pct(rule.IN_BAND_NEEDED)} needed)")
    missing = ""
    if not success:
        missing = " and ".join(w for w, short in (("the circle not traced far enough", cover < rule.COVERAGE_NEEDED),
                                                  ("too much contact outside the band", band < rule.IN_BAND_NEEDED))
                               if short) or "not finished"
    return Outcome(text=text, fraction=min(1.0, max(0.0, cover / rule.COVERAGE_NEEDED)), missing=missing)
