"""Which decoder reads the recorded videos: torchcodec where it loads, PyAV otherwise; and one
episode's stretch of a camera's video as a file of its own (`write_segment`, for the report).

Given no decoder, LeRobot tries torchcodec itself. torchcodec needs FFmpeg's shared libraries
(libavutil and friends) from the system; where they are missing, LeRobot logs one traceback per
FFmpeg version torchcodec tried (about a hundred lines that read like an error) and then falls back
to PyAV anyway. `video_backend()` makes the same choice quietly and says it in one line.
"""

from __future__ import annotations

import functools
import importlib
import importlib.util
import shutil
import sys
from fractions import Fraction
from pathlib import Path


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


#: the codecs a browser plays from an mp4 (Chromium's, Firefox's): a segment in another one is re-encoded
BROWSER_CODECS = ("h264", "av1", "vp9")


def write_segment(src: Path, start_s: float, end_s: float, dest: Path) -> str:
    """Write the stretch [`start_s`, `end_s`) of the video `src` to `dest` (an mp4 a browser plays).
    The whole file in a codec browsers play is copied as it is ("copied"); a part of a file, or a
    file in another codec, is decoded and encoded again in H.264 (yuv420p, at the source's frame
    rate; "cut"). Returns which of the two it did. A ValueError for an empty stretch or a file
    without a video stream."""
    import av  # PyAV: the report alone needs it here

    src, dest = Path(src), Path(dest)
    if not end_s > start_s >= 0:
        raise ValueError(f"a video stretch runs from a start >= 0 to a later end; got {start_s} to {end_s} s")
    with av.open(str(src)) as inp:
        if not inp.streams.video:
            raise ValueError(f"{src} has no video stream")
        stream = inp.streams.video[0]
        rate = stream.average_rate or Fraction(25)
        base = stream.time_base or Fraction(1, 90000)
        duration = float(stream.duration * base) if stream.duration else float(inp.duration or 0) / 1e6
        whole = start_s <= 0.5 / float(rate) and end_s >= duration - 0.5 / float(rate)
        if whole and stream.codec_context.name in BROWSER_CODECS:
            shutil.copyfile(src, dest)
            return "copied"
        with av.open(str(dest), "w", format="mp4", options={"movflags": "+faststart"}) as out:
            enc = out.add_stream("h264", rate=rate)
            enc.width, enc.height = stream.codec_context.width, stream.codec_context.height
            enc.pix_fmt = "yuv420p"
            wrote = 0
            for frame in inp.decode(stream):
                t = float(frame.pts * base) if frame.pts is not None else wrote / float(rate)
                if t < start_s - 1e-6:
                    continue
                if t >= end_s - 1e-6:
                    break
                img = frame.reformat(format="yuv420p")
                img.pts, img.time_base = wrote, 1 / Fraction(rate)  # frames from 0, one per 1 / rate
                for packet in enc.encode(img):
                    out.mux(packet)
                wrote += 1
            for packet in enc.encode(None):
                out.mux(packet)
    if wrote == 0:
        dest.unlink(missing_ok=True)
        raise ValueError(f"{src} has no frame between {start_s:.2f} and {end_s:.2f} s")
    return "cut"
