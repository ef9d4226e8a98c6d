import os

os.environ.setdefault("MUJOCO_GL", "egl")
# Ray run under `uv run` (the README's test command) ships the working folder to each worker and
# starts it with `uv run` there, which builds an environment of its own for every worker: 40 s
# instead of 4 s for the first eval of tests/distributed/test_ray.py. The tests' local Ray instance runs on
# this machine with this interpreter, so its workers use this environment as it is.
os.environ.setdefault("RAY_ENABLE_UV_RUN_RUNTIME_ENV", "0")
# Ray lowers its workers to nice 15 (they yield to the driver); beside other work (the other test
# process, a busy machine) a nice-15 process gets a few per cent of a core, and the --ray record
# test took 20 minutes beside four busy loops. The tests' Ray workers run at the tests' priority.
os.environ.setdefault("RAY_worker_niceness", "0")

import fcntl
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from roboscope_gym.config import ARM_NAMES, DEFAULT
from roboscope_gym.model.placement import home_configuration


# --- the run: workers, order, numba's cache -----------------------------------------------------

#: at most this many xdist workers for `-n auto` (pyproject's addopts): more only add processes
#: that each load torch, LeRobot and MuJoCo, beside tests that start processes of their own
MAX_WORKERS = 4


def pytest_xdist_auto_num_workers(config):
    if os.environ.get("PYTEST_XDIST_AUTO_NUM_WORKERS"):
        return None  # xdist's own reading of it
    cpus = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    return max(1, min(cpus, MAX_WORKERS))


def pytest_collection_modifyitems(config, items):
    """The modules with slow tests first (each module's tests stay together and in their order):
    xdist hands out tests in this order, so the long ones start early and the short ones fill
    the end, rather than a long test starting last."""
    slow = {it.path for it in items if it.get_closest_marker("slow")}
    order = {}
    for it in items:
        order.setdefault(it.path, len(order))
    items.sort(key=lambda it: (it.path not in slow, order[it.path]))


WARM = Path(__file__).with_name("warm_numba.py")
_WARM_LOCK = "ROBOSCOPE_TESTS_NUMBA_WARM_LOCK"


class _Warming:
    """tests/warm_numba.py, run once per test run by the main pytest process (the controller
    under xdist) while the test processes start and collect. A lock file held for its duration
    keeps every test process from running a test before the cache is filled (`_numba_warmed`)."""

    def __init__(self) -> None:
        self.dir = Path(tempfile.mkdtemp(prefix="roboscope-tests-"))
        self.lock = self.dir / "numba-warm.lock"
        self._fd = os.open(self.lock, os.O_CREAT | os.O_RDWR)
        fcntl.flock(self._fd, fcntl.LOCK_EX)
        self.t0 = time.perf_counter()
        self.proc = subprocess.Popen([sys.executable, str(WARM)], stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True)
        self.output, self.seconds = "", None
        self.thread = threading.Thread(target=self._wait, name="numba-warm", daemon=True)
        self.thread.start()

    def _wait(self) -> None:
        try:
            self.output = self.proc.communicate(timeout=900)[0]
        except subprocess.TimeoutExpired:
            self.proc.kill()
            self.output = self.proc.communicate()[0] + "\n(killed after 900 s)"
        finally:
            self.seconds = time.perf_counter() - self.t0
            os.close(self._fd)  # the tests may run

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.kill()
        self.thread.join(30)
        shutil.rmtree(self.dir, ignore_errors=True)


def pytest_sessionstart(session):
    # before xdist's own sessionstart (trylast) starts the workers, which inherit the lock's path
    config = session.config
    if hasattr(config, "workerinput") or config.option.collectonly or os.environ.get("NUMBA_DISABLE_JIT", "0") != "0":
        return
    config._roboscope_warming = warming = _Warming()
    os.environ[_WARM_LOCK] = str(warming.lock)


@pytest.fixture(scope="session", autouse=True)
def _numba_warmed():
    """No test runs before tests/warm_numba.py has filled numba's cache."""
    path = os.environ.get(_WARM_LOCK)
    if path and os.path.exists(path):
        fd = os.open(path, os.O_RDONLY)
        try:
            fcntl.flock(fd, fcntl.LOCK_SH)  # waits for the warm-up's exclusive lock
        finally:
            os.close(fd)


def pytest_terminal_summary(terminalreporter, config):
    warming = getattr(config, "_roboscope_warming", None)
    if warming is None or warming.seconds is None:
        return
    if warming.proc.returncode == 0:
        terminalreporter.write_line(f"numba kernels warmed in {warming.seconds:.1f} s (tests/warm_numba.py)")
    else:
        terminalreporter.section("numba warm-up failed (the tests compiled what they needed themselves)")
        terminalreporter.write_line(warming.output[-4000:])


def pytest_unconfigure(config):
    warming = getattr(config, "_roboscope_warming", None)
    if warming is not None:
        warming.close()


# --- fixtures ---------------------------------------------------------------------------------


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


@pytest.fixture(scope="module")
def own_datasets_cache(tmp_path_factory):
    """LeRobot's loader caches (Hugging Face `datasets`) into a folder of the test module's, not the
    user's: a module asks for it with ``pytestmark = pytest.mark.usefixtures("own_datasets_cache")``."""
    from roboscope_gym import library_patches as lp

    with lp.datasets_cache_in(tmp_path_factory.mktemp("hf-datasets-cache")):
        yield
