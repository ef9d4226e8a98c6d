"""The pinned versions: constraints.txt and pyproject.toml's [tool.uv] constraint-dependencies,
generated from the environment by scripts/freeze_constraints.py, name and version only."""

from __future__ import annotations

import re
import subprocess
import sys
import tomllib
from pathlib import Path

from roboscope_gym.checkpoint import MADE_BY, library_versions

ROOT = Path(__file__).resolve().parents[1]


def test_the_constraints_are_exact_pins_without_addresses_and_uv_sync_reads_them():
    lines = [x for x in (ROOT / "constraints.txt").read_text().splitlines() if x and not x.startswith("#")]
    assert len(lines) > 100 and all(re.fullmatch(r"[a-z0-9][a-z0-9._-]*==[A-Za-z0-9.+!_-]+", x) for x in lines), lines
    text = (ROOT / "constraints.txt").read_text()
    assert "://" not in text and "file:" not in text and "@" not in text and "pypi" not in text.lower()
    names = {x.split("==")[0] for x in lines}
    assert {"torch", "lerobot", "stable-baselines3", "mujoco", "numpy", "gymnasium"} <= names
    assert "roboscope-gym" not in names and "lerobot-env-roboscope" not in names  # the editable project and plugin
    uv = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["uv"]
    assert uv["constraint-dependencies"] == lines  # what `uv sync` (README, .ci/run) installs


def test_the_environment_is_the_pinned_one():
    """The environment the tests run in has exactly the pinned versions (regenerate with
    `uv run python scripts/freeze_constraints.py` after moving a version on purpose)."""
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "freeze_constraints.py"), "--check"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr


def test_library_versions_are_the_installed_ones():
    import mujoco
    import numpy

    import roboscope_gym  # noqa: F401

    v = library_versions()
    assert set(v) == set(MADE_BY)
    assert v["numpy"] == numpy.__version__ and v["mujoco"] == mujoco.__version__ and v["roboscope-gym"] == "0.1.0"
