"""The usability study's questionnaires at a session's end (`SessionConfig.questionnaires`, `roboscope
record --questionnaire sus,tlx`): asked in the on-site window (`OnsiteWindow.ask_questionnaire`)
or on the terminal (`ask_in_terminal`), checked and scored by `assessment.questionnaires`, and
each one stored as soon as it is answered or skipped (`dataset.durability.append_questionnaire`):
a questionnaire left open when the window closes is recorded as skipped, what was answered before
stays. A skipped questionnaire is stored as skipped, never as answers. The remote console asks on
the operator's page instead (`remote.hub`)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path

from roboscope_gym.assessment.questionnaires import INSTRUMENTS, Instrument, QuestionnaireError, response
from roboscope_gym.dataset.durability import append_questionnaire

#: what a person types at the terminal to skip the questionnaire
SKIP_WORDS = ("s", "skip")


def ask_in_terminal(instrument: Instrument, input_fn: Callable[[str], str] = input,
                    print_fn: Callable[[str], None] = print) -> dict[str, int] | None:
    """Ask `instrument` item by item on the terminal: an answer off the scale is refused with what
    the item allows and asked again; ``s`` (or the end of the input) skips the questionnaire (None)."""
    print_fn(f"{instrument.title}: {instrument.instructions} (type s to skip this questionnaire)")
    answers: dict[str, int] = {}
    n = len(instrument.items)
    for k, item in enumerate(instrument.items, start=1):
        print_fn(f"{k}/{n}. {item.text}")
        while True:
            try:
                text = input_fn(f"  {item.low} = {item.low_label} .. {item.high} = {item.high_label}"
                                + (f", steps of {item.step}" if item.step != 1 else "") + ": ").strip()
            except (EOFError, KeyboardInterrupt):  # no more input, or Ctrl-C: skipped, what was kept stays
                print_fn(f"no more answers: {instrument.title} skipped")
                return None
            if text.lower() in SKIP_WORDS:
                print_fn(f"{instrument.title} skipped")
                return None
            try:
                answers[item.id] = item.check(text)
                break
            except QuestionnaireError as e:
                print_fn(f"  {e}")
    return answers


def ask_and_store(names: Sequence[str], ask: Callable[[Instrument], dict | None], root: Path, *, trainee: str,
                  episodes: Sequence[int], mode: str, task: str | None = None,
                  print_fn: Callable[[str], None] = print) -> list[dict]:
    """Ask each questionnaire of `names` in turn with `ask` (answers, or None: skipped) and store
    each response at once with the dataset at `root`; returns the records stored. With no episode
    saved in the session nothing is asked (a questionnaire goes with the session's attempts)."""
    if not names:
        return []
    if not episodes:
        print_fn("no episode was saved in this session: the questionnaires were not asked")
        return []
    out = []
    for name in names:
        ins = INSTRUMENTS[name]
        answers = ask(ins)
        record = response(name, answers, trainee=trainee, episodes=list(episodes), mode=mode, task=task)
        append_questionnaire(root, record)
        out.append(record)
        score = record["score"]
        print_fn(f"{ins.title}: " + ("skipped (recorded as skipped)" if score is None else
                                     f"SUS {score['sus']:.1f}" if name == "sus" else f"Raw TLX {score['raw_tlx']:.1f}")
                 + f", kept in {root}")
    return out
