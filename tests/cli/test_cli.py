"""The `roboscope` command line as a whole: fast to start, one definition of each shared option,
and a recording's defaults taken from `SessionConfig` (the Python API's)."""

from __future__ import annotations

import subprocess
import sys
from dataclasses import fields

import pytest
import typer

from roboscope_gym.cli import app
from roboscope_gym.recording.settings import SessionConfig
from roboscope_gym.remote.settings import ServeConfig

HEAVY = ("mujoco", "numba", "torch", "lerobot", "pinocchio", "pygame", "scipy", "ray", "datasets")


def _commands(group=None, path=()):
    """(path, click command) of every command and subcommand."""
    group = group or typer.main.get_command(app)
    for name, cmd in group.commands.items():
        if hasattr(cmd, "commands"):
            yield from _commands(cmd, (*path, name))
        else:
            yield (*path, name), cmd


COMMANDS = dict(_commands())


def _param(command: tuple[str, ...], option: str):
    (p,) = [p for p in COMMANDS[command].params if option in p.opts]
    return p


def test_every_command_group_is_there():
    top = typer.main.get_command(app).commands
    assert list(top) == ["demo", "eval", "benchmark", "record", "serve", "replay", "recover", "report", "bench", "model",
                         "score", "rig", "datasets"]
    assert ("bench", "hashes") in COMMANDS and ("rig", "payload") in COMMANDS and ("score", "generate") in COMMANDS
    assert ("datasets", "convert-actions") in COMMANDS and ("datasets", "make") in COMMANDS and ("datasets", "merge") in COMMANDS
    assert len(COMMANDS) == 37  # 8 top-level commands, bench 12, model 3, score 6, rig 5, datasets 3


def test_help_loads_no_heavy_module():
    """Building the command line imports no simulation, learning or display library: each command
    imports those when it runs, so `roboscope --help` (and every refusal of a bad option) is quick."""
    code = ("import sys\nfrom roboscope_gym.cli import app\n"
            "try:\n    app(['--help'], prog_name='roboscope')\nexcept SystemExit as e:\n    assert not e.code, e.code\n"
            f"print(sorted(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "Commands" in out.stdout and out.stdout.strip().splitlines()[-1] == "[]", out.stdout[-500:]


# the options that several commands share, and the commands that take each one (the same help text)
SHARED = {
    "--task": [("eval",), ("record",), ("serve",), ("score", "generate"), ("score", "reference"),
               ("bench", "teleop"), ("bench", "standin"), ("bench", "serve"), ("bench", "ray"), ("bench", "assist")],
    "--task-kwargs": [("eval",), ("record",), ("serve",), ("score", "generate"), ("score", "reference")],
    "--backend": [("record",), ("serve",)],
    "--rig": [("record",), ("serve",)],
    "--seed": [("eval",), ("record",), ("serve",), ("score", "reference")],
    "--episodes": [("eval",), ("record",), ("serve",), ("score", "reference")],
    "--episode-time": [("record",), ("serve",), ("score", "generate")],
    "--camera": [("record",), ("score", "generate")],
    "--vcodec": [("record",), ("score", "generate")],
    "--trainee": [("record",), ("serve",)],
    "--resume": [("record",), ("serve",)],
    "--rate": [("record",), ("serve",), ("bench", "teleop")],
    "--twin-fps": [("serve",), ("bench", "serve")],
    "--authority": [("record",), ("bench", "assist")],
    "--ray": [("eval",), ("record",)],
    "--ray-address": [("eval",), ("record",)],
    "--workers": [("eval",), ("record",)],
    "--out": [("score", "eval")] + [c for c in COMMANDS if c[0] == "bench"],
}


@pytest.mark.parametrize("option", sorted(SHARED))
def test_a_shared_option_is_one_option_everywhere(option):
    params = [_param(c, option) for c in SHARED[option]]
    assert len({p.help for p in params}) == 1, {c: p.help for c, p in zip(SHARED[option], params)}
    assert len({tuple(p.opts) for p in params}) == 1, {c: p.opts for c, p in zip(SHARED[option], params)}


def test_the_task_filter_of_the_data_commands_is_one_option():
    params = [_param(c, "--task") for c in (("report",), ("score", "train"), ("score", "eval"))]
    assert len({(p.help, tuple(p.opts)) for p in params}) == 1 and params[0].default is None


def test_record_and_serve_take_their_defaults_from_the_session_config():
    """`roboscope record`'s options default to `SessionConfig`'s fields (the Python API), so the two
    cannot disagree; `roboscope serve`'s to `ServeConfig`'s, whose session fields are `SessionConfig`'s."""
    session = {f.name: f.default for f in fields(SessionConfig)}
    record = {"--device": "device", "--episodes": "episodes", "--repo-id": "repo_id", "--trainee": "trainee",
              "--seed": "seed", "--episode-time": "episode_time_s", "--rate": "control_rate_hz", "--vcodec": "vcodec",
              "--resume": "resume", "--backend": "backend", "--rig": "rig"}
    for option, name in record.items():
        assert _param(("record",), option).default == session[name], option
    assert tuple(_param(("record",), "--camera").default) == session["cameras"]
    assert _param(("score", "generate"), "--vcodec").default == session["vcodec"]
    serve = {f.name: f.default for f in fields(ServeConfig)}
    for name in ("backend", "trainee", "seed", "episode_time_s", "image_size", "vcodec", "control_rate_hz", "resume",
                 "task_kwargs", "scorecard_s"):
        assert serve[name] == session[name], name
    for option, name in {"--task": "task", "--backend": "backend", "--host": "host", "--port": "port",
                         "--trainee": "trainee", "--episodes": "episodes", "--seed": "seed", "--rate": "control_rate_hz",
                         "--twin-fps": "twin_fps", "--resume": "resume"}.items():
        assert _param(("serve",), option).default == serve[name], option
    # the user-facing codec: h264 (LeRobot's own default, AV1, plays in fewer players)
    assert session["vcodec"] == "h264"


def test_the_authority_default_is_the_assistance_default():
    from roboscope_gym.policies.assist import Assistance

    for command in (("record",), ("bench", "assist")):
        assert _param(command, "--authority").default == Assistance().authority


@pytest.mark.parametrize("flag, opens", [("--window", True), (None, False)])
def test_the_expert_with_window_opens_one(tmp_path, monkeypatch, flag, opens):
    """`record --device expert --window` opens the window and draws every frame of the expert's
    episode (it silently opened none); without --window the expert records headless."""
    from typer.testing import CliRunner

    from roboscope_gym.teleop import window as win

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")  # an off-screen window (the real display: tests/teleop)
    shown = []
    show = win.OnsiteWindow.show
    # the attempt's frames (those with its clock), not the countdown's while the dataset opens in its thread
    monkeypatch.setattr(win.OnsiteWindow, "show", lambda self, images, overlay=None: (
        "countdown" in (overlay or {}) and shown.append(sorted(images)), show(self, images, overlay)))
    args = ["record", "--task", "trajectory_tracking", "--device", "expert", "--episodes", "1", "--episode-time",
            "0.4", "--fast", "--root", str(tmp_path / "ds"), *([flag] if flag else [])]
    r = CliRunner().invoke(app, args)
    assert r.exit_code == 0, r.output
    assert (len(shown), shown[:1]) == ((10, [["endoscope"]]) if opens else (0, []))


def test_window_with_no_camera_is_refused(tmp_path):
    from typer.testing import CliRunner

    r = CliRunner().invoke(app, ["record", "--task", "trajectory_tracking", "--device", "expert", "--window",
                                 "--no-camera", "--root", str(tmp_path / "ds")])
    assert r.exit_code != 0 and "--window shows the endoscope" in r.output, r.output
    assert not (tmp_path / "ds").exists()


def test_the_window_shows_a_loading_frame_before_the_scene_is_built(tmp_path, monkeypatch):
    """The window opens and says it is loading before the env is built (the first frame came 42 s
    after launch with a black window before)."""
    from typer.testing import CliRunner

    from roboscope_gym.recording import session
    from roboscope_gym.teleop import window as win

    monkeypatch.setenv("SDL_VIDEODRIVER", "dummy")
    order = []
    show_message, make_env = win.OnsiteWindow.show_message, session.make_env
    monkeypatch.setattr(win.OnsiteWindow, "show_message", lambda self, title, lines=(): (
        order.append(("message", title)), show_message(self, title, lines)))
    monkeypatch.setattr(session, "make_env", lambda cfg: (order.append(("env", cfg.task)), make_env(cfg))[1])
    r = CliRunner().invoke(app, ["record", "--task", "trajectory_tracking", "--device", "expert", "--window",
                                 "--episodes", "1", "--episode-time", "0.2", "--fast", "--root", str(tmp_path / "ds")])
    assert r.exit_code == 0, r.output
    assert order == [("message", "trajectory_tracking: loading"), ("env", "trajectory_tracking")]


def test_demo_records_scores_and_writes_the_report_and_the_video(tmp_path):
    """`roboscope demo`: a newcomer's whole loop; every file it names is there and readable."""
    import json

    import av
    from typer.testing import CliRunner

    out = tmp_path / "demo"
    r = CliRunner().invoke(app, ["demo", "--task", "trajectory_tracking", "--episode-time", "1", "--out", str(out)])
    assert r.exit_code == 0, r.output
    info = json.loads((out / "dataset" / "meta" / "info.json").read_text())
    assert info["total_episodes"] == 1 and info["total_frames"] == 25
    assert "expert" in (out / "report.html").read_text()
    with av.open(str(out / "trajectory_tracking.mp4")) as v:
        assert sum(1 for _ in v.decode(video=0)) == 25
    for said in ("the dataset", "the report", "the video", "roboscope bench rcm"):  # where each went, and what next
        assert said in r.output, r.output
    again = CliRunner().invoke(app, ["demo", "--out", str(out)])  # nothing overwritten
    assert again.exit_code != 0 and "already exists" in again.output


@pytest.mark.parametrize("args, match", [
    (["record", "--episode-time", "inf"], "episode_time_s (--episode-time) must be a finite number of seconds > 0, "
                                          "got inf"),
    (["record", "--episode-time", "nan"], "Invalid value for '--episode-time'"),
    (["record", "--seed", "-1"], "Invalid value for '--seed': Input should be greater than or equal to 0"),
    (["eval", "--seed", "-5"], "Invalid value for '--seed': Input should be greater than or equal to 0"),
    (["serve", "--seed", "-1"], "Invalid value for '--seed': Input should be greater than or equal to 0"),
])
def test_bad_numbers_get_an_error_not_a_traceback(tmp_path, args, match):
    """Issue 27: tracebacks from `record --episode-time inf` (OverflowError), `record --seed -1`
    and `eval --seed -5` (Gymnasium's seed error, from the first reset)."""
    from typer.testing import CliRunner

    common = ["--task", "trajectory_tracking"] + (["--device", "expert", "--fast", "--root", str(tmp_path / "ds")]
                                                  if args[0] == "record" else [])
    r = CliRunner().invoke(app, [*args, *common])
    assert r.exit_code == 2, r.output
    assert match in " ".join(r.output.replace("│", " ").split()), r.output
    assert "Traceback" not in r.output and not (tmp_path / "ds").exists()


def test_the_python_api_refuses_the_same_numbers(tmp_path):
    from roboscope_gym.policies.evaluate import evaluate

    with pytest.raises(ValueError, match=r"seed must be a whole number >= 0 \(episode k runs with seed \+ k"):
        evaluate("trajectory_tracking", episodes=1, seed=-5)
    with pytest.raises(ValueError, match=r"seed \(episode k uses seed \+ k; Gymnasium takes no negative seed\) must "
                                         r"be a whole number >= 0, got -1"):
        SessionConfig(task="trajectory_tracking", root=tmp_path, seed=-1)
    for bad in (float("inf"), 0.0, -1.0, True):
        with pytest.raises(ValueError, match=r"episode_time_s \(--episode-time\) must be a finite number"):
            SessionConfig(task="trajectory_tracking", root=tmp_path, episode_time_s=bad)
    with pytest.raises(ValueError, match="episodes must be a whole number >= 1"):
        SessionConfig(task="trajectory_tracking", root=tmp_path, episodes=0)


def test_a_resumed_session_may_offset_its_seed_but_never_below_zero(tmp_path):
    """Resumed, episode k is the dataset's k-th, so a negative seed can still give seeds >= 0 (the
    synthetic trainees' datasets replay seeds 0.. for each subject); an episode whose seed would be
    negative is refused before it is reset, with the least seed that works."""
    from roboscope_gym.dataset.writer import RecordingError
    from roboscope_gym.recording.session import make_env, record_session
    from roboscope_gym.teleop.devices.policy import expert_device

    root = tmp_path / "ds"
    cfg = SessionConfig(task="trajectory_tracking", root=root, episodes=1, device="expert", realtime=False,
                        episode_time_s=0.1, cameras=())
    env = make_env(cfg)
    assert len(record_session(cfg, expert_device(env), env=env)["episodes"]) == 1
    again = SessionConfig(task="trajectory_tracking", root=root, episodes=1, device="expert", realtime=False,
                          episode_time_s=0.1, cameras=(), resume=True, seed=-1)
    assert [e["seed"] for e in record_session(again, expert_device(env), env=env)["episodes"]] == [0]  # -1 + 1
    worse = SessionConfig(task="trajectory_tracking", root=root, episodes=1, device="expert", realtime=False,
                          episode_time_s=0.1, cameras=(), resume=True, seed=-5)
    with pytest.raises(RecordingError, match=r"episode 2 of the dataset would use seed -5 \+ 2 = -3: .* seed >= -2"):
        record_session(worse, expert_device(env), env=env)
    env.close()


def test_bench_standin_hands_its_clock_to_the_bench(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from roboscope_gym.bench import standin

    seen = {}
    monkeypatch.setattr(standin, "run_all", lambda out, **kw: seen.update(kw))
    r = CliRunner().invoke(app, ["bench", "standin", "--clock", "virtual", "--out", str(tmp_path / "o")])
    assert r.exit_code == 0, r.output
    assert seen["clock"] == "virtual" and type(seen["clock"]) is str
    bad = CliRunner().invoke(app, ["bench", "standin", "--clock", "wall", "--out", str(tmp_path / "o")])
    assert bad.exit_code == 2 and "'wall' is not one of 'real'," in bad.output, bad.output  # rich wraps the rest
