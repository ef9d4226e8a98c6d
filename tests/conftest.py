import os

os.environ.setdefault("MUJOCO_GL", "egl")

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from roboscope_gym.config import ARM_NAMES, DEFAULT
from roboscope_gym.model.placement import home_configuration


@pytest.fixture(scope="session")
def homes() -> np.ndarray:
    return np.array([home_configuration(a) for a in ARM_NAMES])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(1234)


@pytest.fixture(scope="session")
def cfg():
    return DEFAULT


def kill_9_at_marker(script: Path, args: list[str], marker: Path, what: str, timeout: float = 240.0,
                     env: dict | None = None) -> None:
    """Run `script` with `args` in a fresh Python, wait until it writes `marker` (the point to kill
    it at), then `kill -9` it: what a crash or a pulled plug leaves behind. `what` names the point
    in the failure message if it is never reached."""
    proc = subprocess.Popen([sys.executable, str(script), *args], stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env={**os.environ, **(env or {})})
    try:
        deadline = time.monotonic() + timeout
        while not marker.exists():
            if proc.poll() is not None:
                raise AssertionError(f"recorder exited early: {proc.stderr.read().decode()[-2000:]}")
            assert time.monotonic() < deadline, f"recorder never reached {what}"
            time.sleep(0.1)
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()


CHROMIUM = Path("/usr/bin/chromium")  # Debian's chromium, which Playwright drives (its own download is never used)


def playwright_or_skip(what: str):
    """Playwright's sync API for a browser test, with Debian's Chromium there: missing, the test
    skips on a developer's machine and fails on CI (`.ci/run` installs it). `what` names the test's
    subject in the failure."""
    if not CHROMIUM.exists():
        if os.environ.get("CI"):
            pytest.fail(f"{CHROMIUM} is missing on CI: .ci/run installs Debian's chromium for {what}")
        pytest.skip(f"{CHROMIUM} is missing (apt-get install chromium); CI runs this test")
    return pytest.importorskip("playwright.sync_api")
