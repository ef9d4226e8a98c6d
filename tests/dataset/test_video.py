"""The video decoder choice: torchcodec where it loads, PyAV otherwise, said in one line."""

from __future__ import annotations

import importlib.abc
import importlib.machinery
import sys
import types

import pytest

from roboscope_gym.dataset import video


class _Torchcodec(importlib.abc.MetaPathFinder, importlib.abc.Loader):
    """Stands in for the installed torchcodec: importing it raises `error`, or succeeds when None."""

    def __init__(self, error: BaseException | None):
        self.error = error

    def find_spec(self, name, path=None, target=None):
        return importlib.machinery.ModuleSpec(name, self) if name == "torchcodec" else None

    def create_module(self, spec):
        return types.ModuleType(spec.name)

    def exec_module(self, module):
        if self.error is not None:
            raise self.error


@pytest.fixture
def torchcodec(monkeypatch):
    """Install a stand-in torchcodec for one test; the cached choice is forgotten before and after,
    and the stand-in module is not left in sys.modules (the `datasets` library imports
    ``torchcodec.decoders`` wherever ``torchcodec`` is in sys.modules)."""
    real = sys.modules.get("torchcodec")

    def install(error: BaseException | None):
        monkeypatch.delitem(sys.modules, "torchcodec", raising=False)
        monkeypatch.setattr(sys, "meta_path", [_Torchcodec(error), *sys.meta_path])
        video.video_backend.cache_clear()

    yield install
    if real is None:
        sys.modules.pop("torchcodec", None)
    video.video_backend.cache_clear()


# what torchcodec 0.11 raises on a machine without FFmpeg's libraries (abridged)
NO_FFMPEG = RuntimeError(
    "Could not load libtorchcodec. Likely causes:\n  1. FFmpeg is not properly installed in your environment.\n"
    "[start of libtorchcodec loading traceback]\nFFmpeg version 8:\n"
    "OSError: libavutil.so.60: cannot open shared object file: No such file or directory\n")


def test_pyav_when_torchcodec_lacks_ffmpeg_said_in_one_line(torchcodec, capsys):
    torchcodec(NO_FFMPEG)
    assert video.video_backend() == "pyav"
    assert video.video_backend() == "pyav"  # chosen once, said once
    out, err = capsys.readouterr()
    assert out == ""
    assert err == "video decoding: pyav (torchcodec needs FFmpeg's shared libraries, not found)\n"


def test_other_load_failures_name_the_first_line(torchcodec, capsys):
    torchcodec(OSError("undefined symbol: _ZN3c104cuda9SetDeviceEi\nmore detail"))
    assert video.video_backend() == "pyav"
    assert capsys.readouterr().err == "video decoding: pyav (torchcodec cannot load: undefined symbol: _ZN3c104cuda9SetDeviceEi)\n"


def test_not_installed(torchcodec, monkeypatch, capsys):
    torchcodec(None)
    monkeypatch.setitem(sys.modules, "torchcodec", None)  # what importlib reports for a missing package
    assert video.video_backend() == "pyav"
    assert capsys.readouterr().err == "video decoding: pyav (torchcodec is not installed)\n"


def test_torchcodec_when_it_loads(torchcodec, capsys):
    torchcodec(None)
    assert video.video_backend() == "torchcodec"
    assert capsys.readouterr().err == "video decoding: torchcodec\n"
