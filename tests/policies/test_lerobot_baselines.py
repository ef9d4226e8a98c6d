"""LeRobot baselines on the experts' recordings: state-only recording with task options, a
state-only checkpoint evaluated on the env it was trained for, the demonstrations sweep
(policies/lerobot_demos_sweep.py) on a tiny budget, and the shipped checkpoint."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

from roboscope_gym.cli import app
from testing_helpers import save_act

REPO = Path(__file__).parents[2]
PEG1 = {"n_objects": 1, "round_trip": False}


def _sweep():
    spec = importlib.util.spec_from_file_location("lerobot_demos_sweep", REPO / "policies" / "lerobot_demos_sweep.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod
    spec.loader.exec_module(mod)
    return mod


def test_record_state_only_with_task_options(tmp_path):
    from roboscope_gym.dataset.writer import read_episode_info

    root = tmp_path / "peg1"
    r = CliRunner().invoke(app, ["record", "--task", "peg_transfer", "--device", "expert", "--no-camera",
                                 "--task-kwargs", json.dumps(PEG1), "--episode-time", "0.4", "--root", str(root)])
    assert r.exit_code == 0, r.output
    said = r.output.replace("\n", " ")
    assert "cameras none (state only)" in said and '"n_objects": 1' in said
    info = json.loads((root / "meta" / "info.json").read_text())
    assert not [k for k, v in info["features"].items() if v["dtype"] in ("video", "image")]
    assert info["features"]["observation.environment_state"]["shape"] == [22]  # one object: 7 + two tips + the 9 relative features
    assert info["total_frames"] == 10
    [ep] = read_episode_info(root)
    assert ep["task_kwargs"] == PEG1 and ep["task"] == "peg_transfer"
    # the expert's options go to its constructor and into each episode's labels; bad ones are refused
    opts = tmp_path / "opts"
    r = CliRunner().invoke(app, ["record", "--task", "peg_transfer", "--device", "expert", "--no-camera",
                                 "--task-kwargs", json.dumps(PEG1), "--episode-time", "0.4", "--root", str(opts),
                                 "--expert-options", '{"jaw_opening": 1.0}'])
    assert r.exit_code == 0, r.output
    [ep] = read_episode_info(opts)
    assert ep["labels"]["expert_options"] == {"jaw_opening": 1.0}
    for bad, said in (('{"opening": 1}', "takes no option 'opening'"), ("[1]", "must be a JSON object")):
        r = CliRunner().invoke(app, ["record", "--task", "peg_transfer", "--device", "expert", "--no-camera",
                                     "--episode-time", "0.4", "--root", str(tmp_path / "bad"), "--expert-options", bad])
        assert r.exit_code != 0 and said in r.output.replace("\n", " "), r.output
    # refused before anything is written
    for args, said in ((["--task-kwargs", '{"n_object": 1}'], "unexpected keyword argument 'n_object'"),
                       (["--task-kwargs", "[1]"], "must be a JSON object"),
                       (["--camera", "overview"], "--no-camera records no camera"),
                       (["--device", "keyboard"], "--no-camera is for --device expert or policy")):
        cmd = ["record", "--task", "peg_transfer", "--device", "expert", "--no-camera", "--root", str(tmp_path / "x")]
        r = CliRunner().invoke(app, cmd + args)
        assert r.exit_code == 2 and said in r.output.replace("\n", " "), (args, r.output)
        assert not (tmp_path / "x").exists()


def _state_act(folder: Path, env_dim: int) -> Path:
    """A tiny untrained state-only ACT checkpoint (observation.state + environment_state), saved
    as lerobot-train saves one."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig

    torch.manual_seed(0)
    cfg = ACTConfig(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (14,)),
                        "observation.environment_state": PolicyFeature(FeatureType.ENV, (env_dim,))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (10,))},
        device="cpu", push_to_hub=False, pretrained_backbone_weights=None, dim_model=32, n_heads=2,
        dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1, use_vae=False, chunk_size=5, n_action_steps=5)
    stats = {"observation.state": {"mean": torch.zeros(14), "std": torch.ones(14)},
             "observation.environment_state": {"mean": torch.zeros(env_dim), "std": torch.ones(env_dim)},
             "action": {"mean": torch.zeros(10), "std": torch.full((10,), 0.5)}}
    return save_act(folder, cfg, stats)


def test_a_state_only_checkpoint_evaluates_on_the_state_env_with_the_task_options(tmp_path):
    from roboscope_gym.policies.evaluate import _checkpoint_agent, evaluate

    ckpt = _state_act(tmp_path / "pretrained_model", env_dim=22)
    env, act, reset = _checkpoint_agent("RoboScope/PegTransfer-v1", ckpt, PEG1)
    obs, _ = env.reset(seed=3)
    reset()
    assert set(obs) == {"agent_pos", "environment_state"}  # nothing rendered
    assert env.unwrapped.cameras == () and obs["environment_state"].shape == (22,)
    assert env.unwrapped.task.n == 1 and not env.unwrapped.task.round_trip
    a = act(obs)
    assert a.shape == (10,) and np.isfinite(a).all()
    env.close()
    res = evaluate("peg_transfer", str(ckpt), episodes=2, seed=1_000_000, task_kwargs=PEG1, episode_time_s=0.4)
    assert res["task_kwargs"] == PEG1 and res["seed"] == 1_000_000 and res["episode_time_s"] == 0.4
    assert [r["seed"] for r in res["episodes_detail"]] == [1_000_000, 1_000_001]
    assert all(r["truncated"] and r["time_s"] == pytest.approx(0.4) for r in res["episodes_detail"])


def test_eval_checks_the_task_options_against_the_training_recording(tmp_path):
    """A checkpoint whose train_config.json names a recording on disk is evaluated only with that
    recording's task and task options."""
    ckpt = _state_act(tmp_path / "pretrained_model", env_dim=22)
    data = tmp_path / "data"
    (data / "meta").mkdir(parents=True)
    (data / "meta" / "roboscope_episodes.jsonl").write_text(
        json.dumps({"episode_index": 0, "seed": 0, "task": "peg_transfer", "task_kwargs": PEG1}) + "\n")
    (ckpt / "train_config.json").write_text(json.dumps({"dataset": {"root": str(data)}}))
    runner = CliRunner()
    base = ["eval", "--policy", str(ckpt), "-n", "1", "--episode-time", "0.2"]
    r = runner.invoke(app, base + ["--task", "peg_transfer"])
    assert r.exit_code == 2 and "recorded with the task options" in r.output.replace("\n", " "), r.output
    assert "give --task-kwargs '{\"n_objects\": 1, \"round_trip\": false}'" in r.output.replace("\n", " ")
    r = runner.invoke(app, base + ["--task", "target_touch"])
    assert r.exit_code == 2 and "a recording of peg_transfer, not target_touch" in r.output.replace("\n", " "), r.output
    r = runner.invoke(app, base + ["--task", "peg_transfer", "--task-kwargs", json.dumps(PEG1), "--out", str(tmp_path / "ev")])
    assert r.exit_code == 0, r.output
    [out] = (tmp_path / "ev").glob("eval_PegTransfer-v1_*.json")
    assert json.loads(out.read_text())["task_kwargs"] == PEG1
    for bad, said in ((["--episode-time", "0"], "--episode-time must be a positive number"),
                      (["--task-kwargs", '{"n_objects": 9}'], "--task-kwargs")):
        r = runner.invoke(app, ["eval", "--task", "peg_transfer", "--policy", str(ckpt), "-n", "1", *bad])
        assert r.exit_code == 2 and said in r.output.replace("\n", " "), r.output


@pytest.mark.slow
@pytest.mark.train
def test_the_sweep_on_a_tiny_budget(tmp_path, monkeypatch):
    """TargetTouch, each policy trained for 2 steps and evaluated on 1 short episode. ACT on 1
    recorded episode with --action-mode absolute: the recording converted once (<data>_absolute, its
    actions the tools' targets), trained on, the inference settings chosen on the selection seeds,
    the chosen one evaluated on the evaluation seeds in the absolute mode and carded with it. Then
    diffusion on 2 (the recording topped up with --resume) on its rate actions. The table's figures
    are those of the eval JSONs, and a finished run is reused."""
    sweep = _sweep()
    monkeypatch.chdir(tmp_path)
    out, data = tmp_path / "out", tmp_path / "data" / "touch"
    common = ["--task", "target_touch", "--steps", "2", "--batch-size", "4", "--eval-episodes", "1",
              "--episode-time", "0.2", "--data", str(data), "--out", str(out), "--no-progress"]
    act = [*common, "--policy", "act", "--demos", "1", "--action-mode", "absolute", "--variants", "n1", "te0.01",
           "--select-episodes", "1", "--eval-seed", "3000000"]
    rows = sweep.main(act)
    from roboscope_gym.dataset.writer import read_episode_info

    assert [i["seed"] for i in read_episode_info(data)] == [0]
    [row] = rows
    assert (row["policy"], row["demos"], row["action_mode"]) == ("act", 1, "absolute")
    assert row["inference"] in ("n1", "te0.01")
    assert row["select_seeds"] == [sweep.SELECT_SEED, sweep.SELECT_SEED] and row["eval_seeds"] == [3_000_000] * 2
    train = tmp_path / "data" / "touch_absolute_train"
    assert json.loads((train / "meta" / "roboscope_actions.json").read_text())["action_mode"] == "absolute"
    assert json.loads((train / "meta" / "info.json").read_text())["features"]["action"]["names"][0] == "left.depth"
    ev = json.loads(Path(row["eval_json"]).read_text())
    assert ev["action_mode"] == "absolute" and ev["seed"] == 3_000_000
    run = json.loads((out / "target_touch" / "act_absolute" / "n001" / "run.json").read_text())
    assert [s["variant"] for s in run["selection"]] == ["n1", "te0.01"]
    for s in run["selection"]:
        sel = json.loads(Path(s["eval_json"]).read_text())
        assert sel["seed"] == sweep.SELECT_SEED and sel["action_mode"] == "absolute"
    # the new checkpoint's card: its evaluation (with the episode time eval then takes), its action mode and
    # inference setting, and the versions that made it
    card = json.loads((Path(row["checkpoint"]) / "roboscope.json").read_text())
    assert card["task"] == "TargetTouch-v1" and card["evaluation"]["episode_time_s"] == 0.2
    assert card["action_mode"] == "absolute" and card["inference"]["chosen"] == row["inference"]
    assert card["versions"]["lerobot"] and card["versions"]["torch"] and card["versions"]["roboscope-gym"] == "0.1.0"
    cfg = json.loads((Path(row["checkpoint"]) / "config.json").read_text())
    assert cfg["temporal_ensemble_coeff"] == (0.01 if row["inference"] == "te0.01" else None)
    assert "--action-mode absolute" in row["eval_command"] and "(absolute actions)" in sweep.curve_label(row)
    if importlib.util.find_spec("diffusers") is not None:  # LeRobot's diffusion policy needs it
        rows = sweep.main([*common, "--policy", "diffusion", "--demos", "2"])
        assert [(r["policy"], r["demos"], r["action_mode"]) for r in rows] == [("act", 1, "absolute"),
                                                                                ("diffusion", 2, "rate")]
        assert [i["seed"] for i in read_episode_info(data)] == [0, 1]
    table = json.loads((out / "table.json").read_text())["rows"]
    assert table == json.loads(json.dumps(rows))
    assert (out / "success_vs_demos.png").stat().st_size > 5_000
    for row in table:
        ev = json.loads(Path(row["eval_json"]).read_text())
        assert row["success_rate"] == ev["success_rate"] and row["eval_episodes"] == ev["episodes"] == 1
        assert row["successes"] == sum(e["success"] for e in ev["episodes_detail"])
        assert row["ci95"] == list(sweep.wilson(row["successes"], 1))
        assert row["steps"] == 2
        assert f"--dataset.episodes={json.dumps(list(range(row['demos'])), separators=(',', ':'))}" in row["train_command"]
        assert "step:" in Path(row["train_log"]).read_text()
        cfg = json.loads((Path(row["checkpoint"]) / "config.json").read_text())
        assert not [k for k in cfg["input_features"] if k.startswith("observation.images")]
        assert {"observation.state", "observation.environment_state"} <= set(cfg["input_features"])
        assert cfg["normalization_mapping"]["ENV"] != "IDENTITY"  # LeRobot's default leaves it out
    if len(table) == 2:
        assert table[1]["eval_seeds"] == [sweep.EVAL_SEED, sweep.EVAL_SEED]
    # the training copies have only the columns a policy reads; a second call reuses the finished run
    for copy in ["touch_absolute_train"] + (["touch_train"] if len(table) == 2 else []):
        feats = json.loads((tmp_path / "data" / copy / "meta" / "info.json").read_text())["features"]
        assert set(feats) == set(sweep.TRAIN_COLUMNS + sweep.LEROBOT_COLUMNS), copy
    again = sweep.main(act)
    assert again == rows


SHIPPED = sorted(p for p in (REPO / "policies" / "checkpoints").glob("*") if (p / "config.json").is_file())


@pytest.mark.parametrize("ckpt", SHIPPED, ids=[p.name for p in SHIPPED])
def test_a_shipped_checkpoint_evaluates(ckpt):
    """`roboscope eval --policy policies/checkpoints/<name>` works from a fresh clone: the folder
    holds what the safe loader needs and nothing machine-specific."""
    files = {p.name for p in ckpt.iterdir()}
    assert {"config.json", "model.safetensors", "policy_preprocessor.json", "policy_postprocessor.json"} <= files
    assert sum(p.stat().st_size for p in ckpt.iterdir()) < 3_200_000
    card = json.loads((ckpt / "roboscope.json").read_text())
    r = CliRunner().invoke(app, ["eval", "--task", card["task"], "--policy", str(ckpt), "-n", "1", "--episode-time", "1",
                                 *(["--task-kwargs", json.dumps(card["task_kwargs"])] if card["task_kwargs"] else [])])
    assert r.exit_code == 0, r.output
    assert "success rate" in r.output


def test_the_shipped_checkpoints_are_not_ignored():
    import subprocess

    for ckpt in SHIPPED:
        for f in ckpt.iterdir():
            ignored = subprocess.run(["git", "check-ignore", "-q", str(f)], cwd=REPO).returncode == 0
            assert not ignored, f


def test_eval_runs_a_checkpoint_on_one_torch_thread_unless_told(tmp_path):
    """torch's default (a thread per core) made a small checkpoint's eval ~6x slower on 2 cores;
    eval sets one thread, as the SB3 baselines do, and --torch-threads overrides it."""
    import torch

    from roboscope_gym.policies.evaluate import evaluate

    ckpt = _state_act(tmp_path / "pretrained_model", env_dim=22)
    before = torch.get_num_threads()
    try:
        torch.set_num_threads(2)
        evaluate("peg_transfer", str(ckpt), episodes=1, task_kwargs=PEG1, episode_time_s=0.08)
        assert torch.get_num_threads() == 1
        evaluate("peg_transfer", str(ckpt), episodes=1, task_kwargs=PEG1, episode_time_s=0.08, torch_threads=3)
        assert torch.get_num_threads() == 3
        with pytest.raises(ValueError, match="torch_threads must be a whole number >= 1"):
            evaluate("peg_transfer", str(ckpt), episodes=1, task_kwargs=PEG1, torch_threads=0)
    finally:
        torch.set_num_threads(before)
    r = CliRunner().invoke(app, ["eval", "--task", "peg_transfer", "--policy", str(ckpt), "--torch-threads", "0"])
    assert r.exit_code == 2 and "--torch-threads" in r.output


def test_eval_takes_a_checkpoints_recorded_episode_time_unless_given(tmp_path):
    """A checkpoint's headline is at the episode time its card records (the shipped one: 45 s, not
    the 60 s cut-off): eval uses it when none is given, says so, and writes where it came from."""
    import io

    from rich.console import Console

    from roboscope_gym.checkpoint import CheckpointError
    from roboscope_gym.policies.evaluate import run

    ckpt = _state_act(tmp_path / "pretrained_model", env_dim=22)
    (ckpt / "roboscope.json").write_text(json.dumps({"task": "PegTransfer-v1", "evaluation": {"episode_time_s": 0.2}}))
    text = io.StringIO()
    res = run("peg_transfer", str(ckpt), 1, 0, tmp_path / "out", console=Console(file=text, width=200),
              task_kwargs=PEG1)
    said = text.getvalue()
    assert res["episode_time_s"] == 0.2 and res["episode_time_from"] == "checkpoint"
    assert res["episodes_detail"][0]["time_s"] == pytest.approx(0.2)
    assert "episode time 0.2 s: the checkpoint's own evaluation time" in said and "(the checkpoint's)" in said
    written = json.loads(next((tmp_path / "out").glob("*.json")).read_text())
    assert written["episode_time_s"] == 0.2 and written["episode_time_from"] == "checkpoint"
    given = run("peg_transfer", str(ckpt), 1, 0, None, console=Console(file=io.StringIO()), task_kwargs=PEG1,
                episode_time_s=0.12)
    assert given["episode_time_s"] == 0.12 and given["episode_time_from"] == "given"
    for bad in (-1, "45", True, None):
        (ckpt / "roboscope.json").write_text(json.dumps({"evaluation": {"episode_time_s": bad}}))
        if bad is None:  # a card without the figure: the task's cut-off (not run here: 300 s)
            from roboscope_gym.checkpoint import recorded_episode_time

            assert recorded_episode_time(ckpt) is None
            continue
        with pytest.raises(CheckpointError, match=r"roboscope.json: evaluation.episode_time_s is .* not a positive"):
            run("peg_transfer", str(ckpt), 1, 0, None, console=Console(file=io.StringIO()), task_kwargs=PEG1)


def test_eval_runs_a_checkpoint_in_the_action_mode_it_was_trained_on(tmp_path):
    """A checkpoint trained on converted (absolute) actions says so in its card or through its
    training dataset's meta/roboscope_actions.json: eval's env takes that mode; a contradicting
    --action-mode is refused naming both; where the checkpoint says nothing, rates (or the flag)."""
    import io

    from rich.console import Console

    from roboscope_gym.checkpoint import CheckpointError
    from roboscope_gym.policies.evaluate import make_agent, resolve_action_mode, run

    ckpt = _state_act(tmp_path / "pretrained_model", env_dim=22)
    assert resolve_action_mode(str(ckpt))["action_mode"] == "rate"  # says nothing: what `record` records
    env, _, _ = make_agent("peg_transfer", str(ckpt), PEG1)
    assert env.unwrapped.action_mode == "rate"
    env.close()
    (ckpt / "roboscope.json").write_text(json.dumps({"task": "PegTransfer-v1", "action_mode": "absolute",
                                                     "evaluation": {"episode_time_s": 0.08}}))
    env, _, _ = make_agent("peg_transfer", str(ckpt), PEG1)
    assert env.unwrapped.action_mode == "absolute"
    env.close()
    text = io.StringIO()
    res = run("peg_transfer", str(ckpt), 1, 0, tmp_path / "out", console=Console(file=text, width=200),
              task_kwargs=PEG1)
    assert res["action_mode"] == "absolute" and res["action_mode_from"] == "checkpoint"
    assert "action mode absolute: the checkpoint's own" in text.getvalue()
    written = json.loads(next((tmp_path / "out").glob("*.json")).read_text())
    assert written["action_mode"] == "absolute"
    runner = CliRunner()
    base = ["eval", "--task", "peg_transfer", "--task-kwargs", json.dumps(PEG1), "--policy", str(ckpt), "-n", "1"]
    r = runner.invoke(app, [*base, "--action-mode", "rate"])
    said = r.output.replace("\n", " ")
    assert r.exit_code == 2 and "was trained on absolute actions" in said and "not rate" in said, r.output
    r = runner.invoke(app, [*base, "--action-mode", "absolute", "--out", str(tmp_path / "ok")])
    assert r.exit_code == 0, r.output
    r = runner.invoke(app, [*base, "--action-mode", "joint"])
    assert r.exit_code == 2 and "unknown action mode 'joint'" in r.output.replace("\n", " "), r.output
    # the training dataset's actions file, read through train_config.json, where the card names no mode
    (ckpt / "roboscope.json").write_text(json.dumps({"task": "PegTransfer-v1"}))
    data = tmp_path / "data"
    (data / "meta").mkdir(parents=True)
    (data / "meta" / "roboscope_actions.json").write_text(json.dumps({"action_mode": "delta", "delta_horizon": 5}))
    (ckpt / "train_config.json").write_text(json.dumps({"dataset": {"root": str(data)}}))
    assert resolve_action_mode(str(ckpt)) == {"action_mode": "delta", "delta_horizon": 5,
                                              "action_mode_from": "training dataset"}
    env, _, _ = make_agent("peg_transfer", str(ckpt), PEG1)
    assert env.unwrapped.action_mode == "delta" and env.unwrapped.delta_horizon == 5
    env.close()
    with pytest.raises(ValueError, match=r"trained on delta \(horizon 5\) actions.*not delta \(horizon 1\)"):
        resolve_action_mode(str(ckpt), "delta", 1)
    # card and dataset disagree: refused; a bad card: refused naming the file
    (ckpt / "roboscope.json").write_text(json.dumps({"action_mode": "absolute"}))
    with pytest.raises(CheckpointError, match="holds 'delta' actions"):
        resolve_action_mode(str(ckpt))
    (ckpt / "roboscope.json").write_text(json.dumps({"action_mode": "joints"}))
    with pytest.raises(CheckpointError, match=r"roboscope.json: action_mode is 'joints'"):
        resolve_action_mode(str(ckpt))
    (ckpt / "roboscope.json").write_text(json.dumps({"task": "PegTransfer-v1"}))  # a bad actions file: refused too
    for bad, said in (({"action_mode": "joints"}, "action_mode is 'joints'"),
                      ({"action_mode": "delta", "delta_horizon": -2}, "delta_horizon is -2")):
        (data / "meta" / "roboscope_actions.json").write_text(json.dumps(bad))
        with pytest.raises(CheckpointError, match=rf"roboscope_actions.json: {said}.*convert the recording again"):
            resolve_action_mode(str(ckpt))
    # the scripted expert commands rates
    r = runner.invoke(app, ["eval", "--task", "target_touch", "-n", "1", "--action-mode", "absolute"])
    assert r.exit_code == 2 and "the scripted expert commands rates" in r.output.replace("\n", " "), r.output


def test_the_sweep_passes_its_checkpoint_interval_and_loader_workers():
    """--save-every keeps intermediate checkpoints (lerobot-train's --save_freq; default: the last
    only) and --num-workers sets the data loader's processes (default 0, as before)."""
    sweep = _sweep()
    args = sweep.parse(["--task", "target_touch", "--steps", "8000", "--save-every", "2000", "--num-workers", "1"])
    cmd = sweep.train_command("act", Path("d"), 50, args.steps, 32, None, 1000, Path("o"), args.save_every,
                              args.num_workers)
    assert "--save_freq=2000" in cmd and "--num_workers=1" in cmd
    default = sweep.parse(["--task", "target_touch", "--steps", "8000"])
    cmd = sweep.train_command("act", Path("d"), 50, default.steps, 32, None, 1000, Path("o"), default.save_every,
                              default.num_workers)
    assert "--save_freq=8000" in cmd and "--num_workers=0" in cmd


def test_the_plot_keeps_each_recording_on_its_own_curve(tmp_path):
    """Rows of the same policy and budget trained on different recordings (clean, DART, another
    expert) are separate curves, each named by its recording."""
    sweep = _sweep()
    base = {"task_kwargs": {}, "policy": "act", "env_id": "RoboScope/TargetTouch-v1", "steps": 5000, "demos": 50,
            "eval_episodes": 50, "success_rate": 0.5, "ci95": [0.36, 0.64]}
    rows = [base | {"train_command": f"lerobot-train --dataset.repo_id=local/x --dataset.root=datasets/{name}_train "
                                     "--steps=5000"} for name in ("clean_touch", "dart03_touch")]
    assert [sweep.recording_name(r) for r in rows] == ["clean_touch", "dart03_touch"]
    assert sweep.recording_name(base) == ""
    import matplotlib.pyplot as plt

    seen = []
    real_savefig = plt.Figure.savefig

    def keep(fig, *a, **k):
        seen.extend(t.get_text() for t in fig.axes[0].get_legend().get_texts())
        return real_savefig(fig, *a, **k)

    plt.Figure.savefig = keep
    try:
        sweep.plot(rows, tmp_path / "p.png")
    finally:
        plt.Figure.savefig = real_savefig
    assert len(seen) == 2 and "on clean_touch" in seen[0] and "on dart03_touch" in seen[1], seen


def test_the_sweep_trains_on_dagger_rollouts_but_not_on_a_persons_episodes(tmp_path):
    """A recording whose actions are the expert's (its own episodes, or a policy's labelled by it
    with `record --dagger`) is reused as it is; a person's, or a policy's unlabelled, is refused."""
    sweep = _sweep()
    said = []

    def root_with(*lines):
        root = tmp_path / f"d{len(list(tmp_path.iterdir()))}"
        (root / "meta").mkdir(parents=True)
        (root / "meta" / "roboscope_episodes.jsonl").write_text(
            "".join(json.dumps({"episode_index": k, "seed": 100 + k, "task": "target_touch", **line}) + "\n"
                    for k, line in enumerate(lines)))
        return root

    expert = {"device": "expert"}
    dagger = {"device": "policy (expert-labelled)", "labels": {"dagger": {"driver": "x", "labels": "scripted expert"}}}
    done = sweep.ensure_recording("TargetTouch-v1", {}, root_with(expert, dagger), 2, said.append)
    assert done["recorded_now"] == 0 and "2 episodes with the expert's actions (seeds 100..101)" in said[-1]
    for other in ({"device": "policy"}, {"device": "keyboard", "labels": {"skill": 0.2}}):
        with pytest.raises(SystemExit, match="not the scripted expert's"):
            sweep.ensure_recording("TargetTouch-v1", {}, root_with(expert, other), 2, said.append)


def test_the_sweep_tops_up_a_dart_recording_with_the_same_noise_and_refuses_a_mixed_one(tmp_path):
    """Topping up a recording (more --demos than it holds) records episodes of its own kind: the
    DART noise its episodes carry; a recording of mixed noise, or holding DAgger rollouts, is refused
    rather than topped up with the clean expert."""
    sweep = _sweep()
    root = tmp_path / "rec"
    dart = {"device": "expert", "labels": {"dart_sigma": 0.3, "dart_elements": [0, 1, 2, 5, 6, 7]}}
    assert sweep.top_up_dart([dart, dart], root, 5) == 0.3
    assert sweep.top_up_dart([{"device": "expert"}], root, 5) is None
    cmd = sweep.record_command("TargetTouch-v1", {"near_scale": 0.003}, root, 3, resume=True, dart=0.3)
    assert cmd[cmd.index("--dart") + 1] == "0.3" and cmd[-1] == "--resume"
    assert "--dart" not in sweep.record_command("TargetTouch-v1", {}, root, 3, resume=True)
    with pytest.raises(SystemExit, match=r"mixes episodes of DART noise \[0.3, None\]"):
        sweep.top_up_dart([dart, {"device": "expert"}], root, 5)
    dagger = {"device": "policy (expert-labelled)", "labels": {"dagger": {"driver": "x"}}}
    with pytest.raises(SystemExit, match="holds DAgger rollouts"):
        sweep.top_up_dart([dart, dagger], root, 5)


def test_the_sweeps_derived_copies_are_built_whole_and_never_deleted_under_another_sweep(tmp_path):
    """Two sweeps on one recording (ACT beside diffusion) make its training copy at once: each
    builds into its own folder and renames it into place, so the second sees a whole copy (it
    failed with FileExistsError, or read a half-written one); a copy out of date is set aside,
    not deleted (another sweep may be training from it)."""
    sweep = _sweep()
    said = []
    dst = tmp_path / "rec_train"

    def write(folder, tag):
        (folder / "meta").mkdir(parents=True)
        (folder / "meta" / "info.json").write_text(json.dumps({"total_episodes": 2, "by": tag}))

    def build_while_the_other_lands(tmp):
        write(tmp, "this one")
        write(dst, "the other sweep")  # the other sweep's rename lands while this one builds

    assert sweep.build_atomically(dst, build_while_the_other_lands, said.append) == dst
    assert json.loads((dst / "meta" / "info.json").read_text())["by"] == "the other sweep"
    assert [p.name for p in tmp_path.iterdir()] == ["rec_train"] and "made by another sweep" in said[-1]
    sweep.set_aside(dst, 5, said.append)
    sweep.build_atomically(dst, lambda tmp: write(tmp, "remade"), said.append)
    assert json.loads((tmp_path / "rec_train.old-1" / "meta" / "info.json").read_text())["by"] == "the other sweep"
    assert json.loads((dst / "meta" / "info.json").read_text())["by"] == "remade"
    assert "set aside as" in said[-1] or "set aside as" in said[-2]
