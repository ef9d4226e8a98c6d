"""Results and metadata as strict JSON (what a browser's or another language's parser accepts), and
text read from a file made safe for a terminal (`terminal_text`)."""

from __future__ import annotations

import json
import math
import os
import stat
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


#: the most bytes `read_json` reads by default (1 MiB: a config, a spec, a processor's settings)
JSON_LIMIT = 1 << 20


def read_json(path: Path, limit: int = JSON_LIMIT, error: type[Exception] = ValueError):
    """The JSON value in the file `path`, read from a file of at most `limit` bytes, or `error`
    (a `ValueError` by default) naming the file and what is wrong with it: not a regular file (a
    folder, a device, a pipe, including through a symlink), larger than `limit` (checked before
    anything is read, and again while reading, so a file that grows or lies about its size is
    not read past `limit` either), not UTF-8, not JSON, or nested too deeply for the parser."""
    path = Path(path)
    try:
        fd = os.open(path, os.O_RDONLY | getattr(os, "O_NONBLOCK", 0))  # a pipe must not block the open
    except OSError as e:
        raise error(f"cannot read {path}: {e.strerror or e}") from None
    with os.fdopen(fd, "rb") as f:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise error(f"{path} is not a regular file")
        if st.st_size > limit:
            raise error(f"{path} is {st.st_size:,} bytes, over the {limit:,} bytes such a file may have; "
                        "refused before reading it")
        try:
            data = f.read(limit + 1)
        except OSError as e:
            raise error(f"cannot read {path}: {e.strerror or e}") from None
    if len(data) > limit:
        raise error(f"{path} holds over {limit:,} bytes, the most such a file may have")
    try:
        return json.loads(data.decode("utf-8"))
    except UnicodeDecodeError as e:
        raise error(f"{path} is not UTF-8 text: {e}") from None
    except RecursionError:
        raise error(f"{path} nests its JSON too deeply to be read") from None
    except ValueError as e:  # JSONDecodeError, and integers of too many digits
        raise error(f"{path} is not valid JSON: {e}") from None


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
