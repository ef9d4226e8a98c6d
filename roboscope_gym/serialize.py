"""Results and metadata as strict JSON (what a browser's or another language's parser accepts), and
text read from a file made safe for a terminal (`terminal_text`)."""

from __future__ import annotations

import json
import math
import unicodedata
from pathlib import Path

import numpy as np


def jsonable(x):
    """`x` as strict JSON values: numpy scalars and arrays as numbers and lists, and NaN or
    infinite floats as None (JSON has no NaN; Python's json would write a bare NaN)."""
    if isinstance(x, dict):
        return {k: jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_json(path: Path, obj, indent: int | None = 2) -> Path:
    """Write `obj` to `path` as strict JSON (see `jsonable`)."""
    path = Path(path)
    path.write_text(json.dumps(jsonable(obj), indent=indent, allow_nan=False))
    return path


def terminal_text(s: object) -> str:
    """`s` as text that is safe to print in a terminal: every control character (ESC, which starts
    an ANSI escape sequence, BEL, backspace, carriage return, the C1 controls, newlines too) and
    every Unicode format character (bidirectional overrides) written as a visible escape
    (``\\x1b``, ``\\u202e``). For names and lines read from a file (a trainee's name, a path), so
    that a file cannot move the cursor, recolour, retitle or clear the terminal."""
    out = []
    for ch in str(s):
        if unicodedata.category(ch) in ("Cc", "Cf"):
            out.append(ch.encode("unicode_escape").decode("ascii"))
        else:
            out.append(ch)
    return "".join(out)
