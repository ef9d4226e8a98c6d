"""The usability study's questionnaires: the System Usability Scale (SUS) and the NASA Task Load
Index (NASA-TLX), each with its items, its scale, its scoring and the checks of an answer sheet.

- **SUS** (Brooke, "SUS: a quick and dirty usability scale", 1996): ten statements, each answered
  on a 5-point Likert scale, 1 = strongly disagree .. 5 = strongly agree. The score is
  2.5 x (sum over the odd items of (answer - 1) + sum over the even items of (5 - answer)), 0-100.
  `sus_band` gives the adjective whose mean SUS score is nearest in Bangor, Kortum & Miller
  ("Determining what individual SUS scores mean: adding an adjective rating scale", 2009, Table 3).
- **NASA-TLX** (Hart & Staveland 1988): six subscales, each 0-100 in steps of 5 (the paper form's
  21 marks); on performance 0 = perfect and 100 = failure, on the others 0 = very low and
  100 = very high. The score is the **Raw TLX** (Hart, "NASA-TLX: 20 years later", 2006): the
  unweighted mean of the six, with each subscale kept. Simplification: the 15 pairwise comparisons
  that weight the subscales in the original procedure are left out (Raw TLX is their common,
  published shortcut).

An answer sheet is a mapping of item id -> answer; `Instrument.check` refuses a sheet with a missing
item, an unknown item or an answer off the scale, in a `QuestionnaireError` naming the item and the
values it allows. `response` builds the record that `dataset.durability.append_questionnaire`
stores (answered, with its score; or skipped, with no answers).
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime


class QuestionnaireError(ValueError):
    """An answer sheet (or a questionnaire's name) that cannot be taken: it says which item and what
    it allows."""


@dataclass(frozen=True)
class Item:
    """One question: its id (the answer sheet's key), its text, its scale (lowest, highest, step)
    and the words at the scale's two ends."""

    id: str
    text: str
    low: int
    high: int
    step: int
    low_label: str
    high_label: str
    #: a short name (the TLX subscale's); the SUS items have none
    name: str = ""

    @property
    def values(self) -> list[int]:
        return list(range(self.low, self.high + 1, self.step))

    def allowed(self) -> str:
        if self.step == 1:
            return f"a whole number from {self.low} ({self.low_label}) to {self.high} ({self.high_label})"
        return (f"{self.low} ({self.low_label}) to {self.high} ({self.high_label}) in steps of {self.step} "
                f"({', '.join(map(str, self.values[:3]))}, ..., {self.high})")

    def check(self, value) -> int:
        """`value` as this item's answer, or a `QuestionnaireError` naming the item and what it allows."""
        if isinstance(value, bool) or not isinstance(value, int | float | str):
            raise QuestionnaireError(f"item {self.id} ({self.short()}): {value!r} is not an answer; "
                                     f"give {self.allowed()}")
        try:
            v = float(value)
        except ValueError:
            raise QuestionnaireError(f"item {self.id} ({self.short()}): {value!r} is not a number; "
                                     f"give {self.allowed()}") from None
        if not math.isfinite(v) or v != int(v) or not self.low <= v <= self.high or (int(v) - self.low) % self.step:
            raise QuestionnaireError(f"item {self.id} ({self.short()}): {value!r} is not on the scale; "
                                     f"give {self.allowed()}")
        return int(v)

    def short(self) -> str:
        return self.name or (self.text if len(self.text) <= 48 else self.text[:45] + "...")


@dataclass(frozen=True)
class Instrument:
    id: str
    title: str
    version: str
    instructions: str
    items: tuple[Item, ...]
    citation: str

    def check(self, answers: Mapping) -> dict[str, int]:
        """The answer sheet `answers` (item id -> answer; ids as strings or ints) checked against
        every item: a `QuestionnaireError` for the first problem (a missing or unknown item, an
        answer off its scale), naming the item and the values it allows."""
        if not isinstance(answers, Mapping):
            raise QuestionnaireError(f"{self.title}: the answers must map each item to its answer, got "
                                     f"{type(answers).__name__}")
        given = {str(k): v for k, v in answers.items()}
        ids = [i.id for i in self.items]
        unknown = [k for k in given if k not in ids]
        if unknown:
            raise QuestionnaireError(f"{self.title}: unknown item(s) {', '.join(unknown)}; its items are "
                                     f"{', '.join(ids)}")
        out = {}
        for item in self.items:
            if item.id not in given or given[item.id] is None:
                raise QuestionnaireError(f"{self.title}: item {item.id} ({item.short()}) is not answered; "
                                         f"give {item.allowed()}")
            out[item.id] = item.check(given[item.id])
        return out

    def score(self, answers: Mapping) -> dict:
        """The score of a checked (or checkable) answer sheet."""
        a = self.check(answers)
        if self.id == "sus":
            return {"sus": sus_score(a)}
        subscales = {item.name: a[item.id] for item in self.items}
        return {"raw_tlx": raw_tlx(subscales), "subscales": subscales}

    def form(self) -> dict:
        """The questionnaire as plain data (for the on-site window's form and the remote page)."""
        return {"id": self.id, "title": self.title, "instructions": self.instructions,
                "items": [{"id": i.id, "text": i.text, "name": i.name, "low": i.low, "high": i.high, "step": i.step,
                           "low_label": i.low_label, "high_label": i.high_label} for i in self.items]}


SUS_STATEMENTS = (
    "I think that I would like to use this system frequently.",
    "I found the system unnecessarily complex.",
    "I thought the system was easy to use.",
    "I think that I would need the support of a technical person to be able to use this system.",
    "I found the various functions in this system were well integrated.",
    "I thought there was too much inconsistency in this system.",
    "I would imagine that most people would learn to use this system very quickly.",
    "I found the system very cumbersome to use.",
    "I felt very confident using the system.",
    "I needed to learn a lot of things before I could get going with this system.",
)

SUS = Instrument(
    id="sus", title="System Usability Scale (SUS)", version="brooke-1996",
    instructions="For each statement, how much do you agree with it about the trainer you just used?",
    items=tuple(Item(str(k), text, 1, 5, 1, "strongly disagree", "strongly agree")
                for k, text in enumerate(SUS_STATEMENTS, start=1)),
    citation='J. Brooke, "SUS: a quick and dirty usability scale", in Usability Evaluation in Industry, 1996')

#: (subscale, question, low end, high end): the NASA-TLX paper form's wording
TLX_SUBSCALES = (
    ("mental", "Mental demand: how mentally demanding was the task?", "very low", "very high"),
    ("physical", "Physical demand: how physically demanding was the task?", "very low", "very high"),
    ("temporal", "Temporal demand: how hurried or rushed was the pace of the task?", "very low", "very high"),
    ("performance", "Performance: how successful were you in accomplishing what you were asked to do?", "perfect",
     "failure"),
    ("effort", "Effort: how hard did you have to work to accomplish your level of performance?", "very low",
     "very high"),
    ("frustration", "Frustration: how insecure, discouraged, irritated, stressed and annoyed were you?", "very low",
     "very high"),
)

TLX = Instrument(
    id="tlx", title="NASA Task Load Index (NASA-TLX)", version="raw-tlx-hart-2006",
    instructions="Rate the session you just did on each scale (0 to 100 in steps of 5).",
    items=tuple(Item(name, text, 0, 100, 5, low, high, name=name) for name, text, low, high in TLX_SUBSCALES),
    citation="S. G. Hart and L. E. Staveland, Development of NASA-TLX, 1988; S. G. Hart, NASA-TLX: 20 years later, "
             "2006 (Raw TLX)")

INSTRUMENTS = {"sus": SUS, "tlx": TLX}


def sus_score(answers: Mapping) -> float:
    """Brooke's SUS score (0-100) of a sheet of the ten items' answers (1-5)."""
    a = SUS.check(answers)
    odd = sum(a[str(k)] - 1 for k in (1, 3, 5, 7, 9))
    even = sum(5 - a[str(k)] for k in (2, 4, 6, 8, 10))
    return 2.5 * (odd + even)


def raw_tlx(subscales: Mapping[str, int]) -> float:
    """The Raw TLX: the unweighted mean of the six subscales (0-100)."""
    names = [name for name, *_ in TLX_SUBSCALES]
    return sum(float(subscales[n]) for n in names) / len(names)


#: Bangor, Kortum & Miller (2009), Table 3: the mean SUS score of the answers given with each adjective
SUS_ADJECTIVES = (("worst imaginable", 12.5), ("awful", 20.3), ("poor", 35.7), ("OK", 50.9), ("good", 71.4),
                  ("excellent", 85.5), ("best imaginable", 90.9))
#: the average SUS score over many studies (Sauro 2011; Bangor et al. 2008 found about 70)
SUS_AVERAGE = 68.0


def sus_band(score: float) -> str:
    """The adjective of Bangor et al. (2009) whose mean SUS score is nearest `score`."""
    return min(SUS_ADJECTIVES, key=lambda a: abs(a[1] - score))[0]


def parse_names(text: str | Sequence[str] | None) -> tuple[str, ...]:
    """``"sus,tlx"`` (or a list of names) as the instruments' ids in order, or a `QuestionnaireError`
    naming the unknown one and the known ones."""
    if text is None:
        return ()
    parts = text.split(",") if isinstance(text, str) else list(text)
    out: list[str] = []
    for p in (str(p).strip().lower() for p in parts):
        if not p:
            continue
        if p not in INSTRUMENTS:
            raise QuestionnaireError(f"unknown questionnaire {p!r}: give sus, tlx or sus,tlx")
        if p not in out:
            out.append(p)
    return tuple(out)


def response(instrument: str, answers: Mapping | None, *, trainee: str, episodes: Sequence[int], mode: str,
             by: str = "trainee", task: str | None = None) -> dict:
    """The record of one questionnaire at a session's end: answered (`answers` checked, scored) or
    skipped (`answers` None). Raises `QuestionnaireError` for a sheet that does not check."""
    ins = INSTRUMENTS.get(instrument)
    if ins is None:
        raise QuestionnaireError(f"unknown questionnaire {instrument!r}: give sus or tlx")
    checked = None if answers is None else ins.check(answers)
    return {"instrument": ins.id, "version": ins.version, "status": "skipped" if checked is None else "answered",
            "answers": checked, "score": None if checked is None else ins.score(checked),
            "trainee": trainee, "by": by, "mode": mode, "task": task, "episodes": [int(k) for k in episodes],
            "answered_at": datetime.now(UTC).isoformat(timespec="seconds")}


def summary(records: Sequence[dict]) -> dict:
    """The study's figures from stored records: per trainee their latest answered SUS and Raw TLX
    (with subscales), and for the class the SUS mean, median, n and band, the Raw TLX's and each
    subscale's mean; how many were skipped. Records of other instruments or versions are left out."""
    per: dict[str, dict] = {}
    skipped = 0
    for r in sorted(records, key=lambda r: str(r.get("answered_at", ""))):
        ins = INSTRUMENTS.get(str(r.get("instrument")))
        if ins is None or r.get("version") != ins.version:
            continue
        if r.get("status") == "skipped":
            skipped += 1
            continue
        try:
            score = ins.score(r.get("answers") or {})
        except QuestionnaireError:
            continue  # the reader reports a damaged record; its figures are not trusted
        per.setdefault(str(r.get("trainee", "anonymous")), {})[ins.id] = {**score, "answered_at": r.get("answered_at")}
    sus = [p["sus"]["sus"] for p in per.values() if "sus" in p]
    tlx = [p["tlx"] for p in per.values() if "tlx" in p]
    out: dict = {"trainees": per, "skipped": skipped, "sus": None, "tlx": None}
    if sus:
        mean = statistics.fmean(sus)
        out["sus"] = {"n": len(sus), "mean": mean, "median": statistics.median(sus), "band": sus_band(mean),
                      "min": min(sus), "max": max(sus)}
    if tlx:
        out["tlx"] = {"n": len(tlx), "raw_tlx_mean": statistics.fmean(t["raw_tlx"] for t in tlx),
                      "subscales": {name: statistics.fmean(t["subscales"][name] for t in tlx)
                                    for name, *_ in TLX_SUBSCALES}}
    return out
