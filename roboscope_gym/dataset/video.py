"""Which decoder reads the recorded videos: torchcodec where it loads, PyAV otherwise.

Given no decoder, LeRobot tries torchcodec itself. torchcodec needs FFmpeg's shared libraries
(libavutil and friends) from the system; where they are missing, LeRobot logs one traceback per
FFmpeg version torchcodec tried (about a hundred lines that read like an error) and then falls back
to PyAV anyway. `video_backend()` makes the same choice quietly and says it in one line.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import sys


@functools.cache
def video_backend() -> str:
    """``"torchcodec"`` if torchcodec loads here, else ``"pyav"``; the first call prints the choice
    (and why) as one line on stderr, e.g. ``video decoding: pyav (torchcodec needs FFmpeg's shared
    libraries, not found)``."""
    backend, why = _choose()
    print(f"video decoding: {backend}" + (f" ({why})" if why else ""), file=sys.stderr)
    return backend


def _choose() -> tuple[str, str]:
    """The decoder and, when it is PyAV, why torchcodec is not used."""
    if importlib.util.find_spec("torchcodec") is None:
        return "pyav", "torchcodec is not installed"
    try:
        importlib.import_module("torchcodec")
    except (ImportError, OSError, RuntimeError) as e:  # what torchcodec raises when its libraries fail
        text = str(e)
        if "libav" in text or "FFmpeg" in text:
            return "pyav", "torchcodec needs FFmpeg's shared libraries, not found"
        first = text.strip().splitlines()[0] if text.strip() else type(e).__name__
        return "pyav", f"torchcodec cannot load: {first}"
    return "torchcodec", ""
