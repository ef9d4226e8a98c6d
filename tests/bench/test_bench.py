"""The RCM bench on short runs: the default controller meets its targets, the paper's
method does not, and the command line writes its results."""

import json
import subprocess
from datetime import datetime
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from roboscope_gym.bench.rcm import TARGETS, Errors, Run, results_table, run_path, run_teleop, teleop_actions
from roboscope_gym.cli import app
from roboscope_gym.trajectories import PathSpec, path_points, trajectory


def test_paths_have_their_documented_shape():
    for shape in ("cone", "pyramid"):
        spec = PathSpec(shape)
        pts = path_points(spec, np.zeros(3))
        assert pts[:, 2].min() == pytest.approx(0.0) and pts[:, 2].max() == pytest.approx(spec.height)
        bottom = pts[np.isclose(pts[:, 2], 0.0)]
        r = np.linalg.norm(bottom[:, :2], axis=1) if shape == "cone" else np.abs(bottom[:, :2]).max(axis=1)
        assert np.allclose(r, spec.bottom, atol=1e-9)
        t, begin = trajectory(spec, np.zeros(3), 0.008, start=np.array([0, 0, 0.1]))
        steps = np.linalg.norm(np.diff(t[begin:], axis=0), axis=1)
        assert steps.max() <= spec.speed * 0.008 + 1e-12
    with pytest.raises(ValueError, match="unknown path shape"):
        PathSpec("sphere")


@pytest.mark.parametrize("shape", ["cone", "pyramid"])
def test_default_controller_meets_the_targets(shape):
    run = run_path("closed_loop", PathSpec(shape))  # the documented 10 mm/s
    for kind, limits in TARGETS.items():
        errs = getattr(run, kind)
        for key, limit in limits.items():
            assert getattr(errs, key) <= limit, f"{kind} {key} = {getattr(errs, key):.3g} mm > {limit} mm"
    assert run.guard_stops == 0


def test_paper_method_drifts_where_the_default_does_not():
    spec = PathSpec("cone", speed=0.02)
    paper, ours = run_path("paper", spec), run_path("closed_loop", spec)
    assert paper.kinematic.rcm_max > 100 * ours.kinematic.rcm_max
    assert paper.kinematic.tracking_rmse > 10 * ours.kinematic.tracking_rmse


def test_teleoperation_keeps_the_pivot():
    actions = teleop_actions(5.0, 125.0, seed=3)
    assert set(np.unique(actions)) <= {-1.0, 0.0, 1.0}
    run = run_teleop("closed_loop", seconds=5.0, seed=3)
    assert run.kinematic.rcm_max < 1e-3  # mm: under a micrometre from the commanded joints
    assert run.sim.rcm_max < 0.2


@pytest.mark.slow
def test_cli_bench_rcm_quick(tmp_path):
    result = CliRunner().invoke(app, ["bench", "rcm", "--quick", "--out", str(tmp_path)])
    assert result.exit_code == 0, result.output
    data = json.loads((tmp_path / "rcm_bench.json").read_text())
    assert all(data["default_controller_targets_met"].values())
    assert {r["controller"] for r in data["runs"]} == {"paper", "closed_loop"}
    assert (tmp_path / "rcm_bench.png").stat().st_size > 10_000
    # where and when it ran (the docs' benchmarks page shows them beside every figure)
    assert data["machine"]["cpus"] >= 1 and data["machine"]["processor"]
    assert datetime.fromisoformat(data["date"]).tzinfo is not None
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True, cwd=Path(__file__).parent)
    if head.returncode == 0:  # a git checkout (a source archive has no commit to name)
        assert data["commit"].removesuffix("+dirty") == head.stdout.strip()


def test_rcm_table_fits_80_columns_in_micrometres():
    """The printed table in an 80-column terminal: no cell cut short, every figure in micrometres
    (the JSON keeps mm). The runs span the widest figures the bench prints: a guard that stopped
    thousands of ticks, errors above a millimetre and below a nanometre."""
    from rich.console import Console

    none = np.zeros((0, 2, 3))
    runs = [
        Run("closed_loop", "pyramid", Errors(0.013, 0.00017, 0.00020, 0.000067), Errors(0.129, 0.0058, 0.067, 0.0028),
            0, 10, none, none, none, none),
        Run("paper", "teleoperation", Errors(None, None, 1.2, 0.716), Errors(None, None, 2.114, 4e-7),
            5353, 7500, none, none, none, none),
    ]
    console = Console(width=80, record=True)
    console.print(results_table(runs))
    text = console.export_text()
    lines = text.splitlines()
    assert "…" not in text and max(map(len, lines)) <= 80
    assert "µm" in text and "closed_loop" in text and "Table II" in text
    cells = {tuple(c.strip() for c in line.split("│")[1:4]): [c.strip() for c in line.split("│")[4:9]]
             for line in lines if line.startswith("│")}
    assert cells[("closed_loop", "pyramid", "a")] == ["13.0", "0.170", "0.200", "0.067", "0"]
    assert cells[("closed_loop", "pyramid", "b")] == ["129", "5.80", "67.0", "2.80", ""]
    assert cells[("paper", "teleop", "a")] == ["-", "-", "1200", "716", "5353"]
    assert cells[("paper", "teleop", "b")] == ["-", "-", "2114", "<0.001", ""]
    assert cells[("Table II", "cone", "a")] == ["217", "87.1", "4.00", "2.00", ""]  # the paper's mm, in µm


def test_cli_rejects_bad_options(tmp_path):
    result = CliRunner().invoke(app, ["bench", "rcm", "--speed", "-1", "--out", str(tmp_path)])
    assert result.exit_code != 0 and "speed must be in" in result.output
    result = CliRunner().invoke(app, ["--help"])
    assert result.exit_code == 0 and "bench" in result.output


def test_vector_bench_splits_a_vector_step_even_across_autoresets():
    """The env bench's vector figures on a tiny run: episodes of 5 steps, so the workers reset
    themselves inside the timed steps and the step logs must still line up with the vector steps."""
    from roboscope_gym.bench.env import _idle_penalty, _vector

    vec = _vector("RoboScope/TrajectoryTracking-v1", 12, rounds=1, max_episode_steps=5)
    p = vec["vector_step_ms"]
    assert vec["speedup_vs_one_process"] > 0 and len(vec["speedup_per_round"]) == 1
    assert 0 < p["slower_worker_step"] < p["vector_step"] and p["exchange"] > 0
    idle = _idle_penalty("RoboScope/TrajectoryTracking-v1", steps=10, rounds=1)
    assert idle["step_ms_awake"] > 0 and idle["step_ms_after_sleep"] > 0 and idle["gap_ms"] == 0.5


def test_env_bench_table_fits_80_columns():
    from rich.console import Console

    from roboscope_gym.bench.env import env_table

    rows = [{"env": f"RoboScope/{name}-v0", "kwargs": kw, "actions": act, "steps_per_s": 612.3, "physics_ratio": 4.61,
             "per_step_ms": {"total": 1.63, "physics": 0.59, "control": 0.86, "observation": 3.13, "python_rest": 0.13}}
            for name, kw, act in (("TrajectoryTracking", {}, "expert"), ("PatternTrace", {}, "random"),
                                  ("PegTransfer", {}, "random"),
                                  ("TrajectoryTracking", {"obs_type": "pixels_agent_pos"}, "expert"))]
    console = Console(width=80, record=True)
    console.print(env_table(rows))
    text = console.export_text()
    assert "…" not in text and "TrajectoryTracking" in text and "endo " in text and "612" in text
    assert "4.61" in text and "rand" in text and "x phys" in text


def test_simulation_hashes_repeat_and_see_a_change():
    from roboscope_gym.bench.hashes import random_stream, tick_streams

    a, b = tick_streams(2.0), tick_streams(2.0)
    assert a == b and len(a["tick_q"]) == 16
    assert tick_streams(2.0, seed=2)["tick_q"] != a["tick_q"]  # other commands, other joints
    assert random_stream("RoboScope/TargetTouch-v1", 10) == random_stream("RoboScope/TargetTouch-v1", 10)
    assert random_stream("RoboScope/TargetTouch-v1", 11) != random_stream("RoboScope/TargetTouch-v1", 10)


@pytest.mark.parametrize("args, said", [
    (["bench", "teleop", "--rate", "nan"], "control rate (control_rate_hz) must be a positive number of Hz, got nan "
                                           "(--task peg_transfer, --rate nan)"),
    (["bench", "teleop", "--rate", "100"], "control period 0.01 s is not a whole number of physics steps of 0.004 s; "
                                           "pick a rate that divides 250 Hz (--task peg_transfer, --rate 100.0)"),
    (["bench", "teleop", "--task", "nosuch"], "unknown task 'nosuch'; choose one of"),
    (["bench", "teleop", "--out", "{file}"], "--out {file} is a file, not a folder"),
    (["bench", "tick", "--seconds", "nan"], "--seconds must be a positive number of seconds, got nan"),
    (["bench", "rcm", "--teleop-seconds", "nan"], "--teleop-seconds must be a positive number of seconds, got nan"),
    (["bench", "rcm", "--speed", "nan"], "--speed: speed must be in (0, 0.05] m/s, got nan"),
    (["bench", "env", "--out", "{file}"], "--out {file} is a file, not a folder"),
    (["bench", "hashes", "--out", "{file}/sub"], "--out {file}/sub: cannot make the folder"),
    (["model", "export", "--out", "{file}"], "--out {file} is a file, not a folder"),
    (["model", "export", "--out", "{file}/sub"], "--out {file}/sub: cannot make the folder (Not a directory)"),
    (["model", "render", "--out", "{dir}"], "--out {dir} is a folder: give the PNG file to write"),
])
def test_bench_and_model_commands_refuse_bad_input_with_an_error_line_before_the_work(tmp_path, monkeypatch, args, said):
    from roboscope_gym.bench import env, hashes, rcm, teleop, tick

    def no_work(*a, **k):
        raise AssertionError("the benchmark started before its input was checked")

    for mod in (env, hashes, rcm, teleop, tick):
        monkeypatch.setattr(mod, "run_all", no_work)
    file = tmp_path / "file"
    file.write_text("")
    fill = {"file": str(file), "dir": str(tmp_path)}
    r = CliRunner().invoke(app, [a.format(**fill) for a in args])
    assert r.exit_code == 2, r.output
    assert f"error: {said.format(**fill)}" in r.output.replace("\n", " ") and "Traceback" not in r.output
    assert file.read_text() == ""  # nothing written over it


def test_bench_teleop_takes_the_e_series_rate(tmp_path, monkeypatch):
    from roboscope_gym.bench import teleop

    calls = []
    monkeypatch.setattr(teleop, "run_all", lambda *a, **k: calls.append(k))
    r = CliRunner().invoke(app, ["bench", "teleop", "--rate", "500", "--task", "TargetTouch-v1", "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    assert calls == [{"task": "TargetTouch-v1", "seconds": 20.0, "rate_hz": 500.0}] and (tmp_path / "o").is_dir()


def test_bench_mjwarp_without_mujoco_warp_says_how_to_install_it(tmp_path, monkeypatch):
    """The batched-physics prototype is an optional extra: without MuJoCo Warp the command says
    what to install, before any work, with exit status 2 and no traceback."""
    import sys

    monkeypatch.setitem(sys.modules, "mujoco_warp", None)  # `import mujoco_warp` raises ImportError
    r = CliRunner().invoke(app, ["bench", "mjwarp", "--out", str(tmp_path / "o"), "--worlds", "2"])
    assert r.exit_code == 2, r.output
    text = r.output.replace("\n", " ")
    assert "error: MuJoCo Warp is not installed" in text and "uv sync --extra mjwarp" in text
    assert "Traceback" not in r.output and not (tmp_path / "o" / "mjwarp_bench.json").exists()


def test_bench_mjwarp_refuses_bad_world_counts(tmp_path):
    from roboscope_gym.bench import batched_physics

    with pytest.raises(ValueError, match="worlds must be positive world counts"):
        batched_physics.run(tmp_path, [4, 0])


def test_tick_budget_times_every_part_of_the_tick():
    """The tick budget times every part of the command path (each part's timer ran: a positive
    time), counts the ticks it divides by, and states physics as 1.00 x physics."""
    from roboscope_gym.bench.env import TICK_PARTS, budget_table, tick_budget

    b = tick_budget("RoboScope/PegTransfer-v1", steps=8, actions="random")
    assert b["ticks"] == 8 * 5 and set(b["parts_us"]) == set(TICK_PARTS)
    assert all(b["parts_us"][k] > 0 for k in TICK_PARTS[:-1]), b["parts_us"]
    assert b["parts_x_physics"]["physics"] == pytest.approx(1.0)
    from rich.console import Console

    console = Console(width=80, record=True)
    console.print(budget_table(b))
    text = console.export_text()
    assert "measured guard" in text and "whole tick" in text


def test_scaling_bench_times_every_configuration_in_each_round(tmp_path):
    """The env bench's scaling rounds on a tiny run (episodes of 5 steps: autoresets inside)."""
    from roboscope_gym.bench.env import SCALING_CONFIGS, _scaling, scaling_plot

    res = _scaling("RoboScope/TrajectoryTracking-v1", 16, rounds=2, max_episode_steps=5)
    assert list(res["configs"]) == [name for name, *_ in SCALING_CONFIGS]
    for c in res["configs"].values():
        assert len(c["steps_per_s_per_round"]) == 2 and c["steps_per_s"] > 0
        assert c["ratio_min"] <= c["ratio_vs_one_process"] <= c["ratio_max"]
    assert res["configs"]["one_process"]["ratio_per_round"] == [1.0, 1.0]
    assert scaling_plot([res], tmp_path / "s.png").stat().st_size > 1000


def test_serve_bench_counts_the_watchdogs_trips_in_its_window():
    from roboscope_gym.bench.serve import run_all, watchdog_trips

    trips = [(9.0, 0.5, True), (10.5, 0.104, True), (20.0, 0.130, False), (40.0, 0.2, True), (71.0, 0.3, True)]
    w = watchdog_trips(trips, (10.0, 70.0), presses=240, watchdog_s=0.1)  # one minute
    assert w["trips"] == 3 and w["per_minute"] == pytest.approx(3.0)
    assert w["held_keys_cut"] == 2 and w["held_keys_cut_per_minute"] == pytest.approx(2.0)
    assert w["gap_ms"]["median"] == pytest.approx(130.0) and w["gap_ms"]["max"] == pytest.approx(200.0)
    assert w["watchdog_ms"] == pytest.approx(100.0) and w["presses"] == 240
    none = watchdog_trips([], (0.0, 30.0), presses=0, watchdog_s=0.1)
    assert none["trips"] == 0 and none["gap_ms"]["n"] == 0
    with pytest.raises(ValueError, match="at least 1"):
        run_all(Path("."), repeat=0)
