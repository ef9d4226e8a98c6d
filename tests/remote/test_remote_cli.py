"""`roboscope serve` as a user runs it: a process that prints one URL per role, serves the page to
the right token only, refuses to bind beyond loopback unless told, and stops cleanly on Ctrl-C."""

import os
import re
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request

import pytest

CLI = [sys.executable, "-c", "from roboscope_gym.cli import app; app()"]


def _run(args, timeout=120):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"), "COLUMNS": "250"})


@pytest.mark.parametrize("args, needle", [
    (["--host", "0.0.0.0"], "--allow-remote"),
    (["--host", "192.168.1.20"], "reverse proxy with TLS"),
    (["--backend", "ur"], "--rig"),
    (["--allow-origin", "trainer.example.org"], "scheme://host"),
])
def test_serve_refuses_unsafe_or_incomplete_settings_before_building_anything(args, needle, tmp_path):
    r = _run(["serve", "--root", str(tmp_path / "s"), *args])
    assert r.returncode == 2, r.stdout + r.stderr
    assert needle in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "s").exists()


@pytest.mark.slow
def test_serve_prints_a_url_per_role_serves_them_and_stops_on_ctrl_c(tmp_path):
    root = tmp_path / "session"
    proc = subprocess.Popen([*CLI, "serve", "--port", "0", "--root", str(root), "--trainee", "cli-test"],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                            env={**os.environ, "COLUMNS": "250", "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")})
    lines: list[str] = []
    urls: dict[str, str] = {}
    try:
        deadline = time.monotonic() + 240
        while len(urls) < 4:
            assert time.monotonic() < deadline, "".join(lines)
            line = proc.stdout.readline()
            assert line or proc.poll() is None, "".join(lines)
            lines.append(line)
            m = re.match(r"\s+(operator|supervisor|observer|instructor)\s+(http://127\.0\.0\.1:\d+/\?token=\S+)", line)
            if m:
                urls[m[1]] = m[2]
        assert len(set(urls.values())) == 4
        for role, url in urls.items():
            with urllib.request.urlopen(url, timeout=10) as r:
                assert r.status == 200 and b"RoboScope console" in r.read()
        with pytest.raises(urllib.error.HTTPError) as e:
            urllib.request.urlopen(urls["operator"].split("?")[0], timeout=10)
        assert e.value.code == 403
        proc.send_signal(signal.SIGINT)
        out, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    text = "".join(lines) + out
    assert proc.returncode == 0, text
    assert "saved 0 episode(s)" in text and "Traceback" not in text  # nobody pressed Start: nothing recorded
