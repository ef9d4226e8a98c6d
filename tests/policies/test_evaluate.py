"""Evaluation: tasks named by their Gymnasium ids, results files named after the policy, strict JSON."""

import json
import os
from pathlib import Path

import numpy as np
import pytest

from roboscope_gym.policies import evaluate


def test_eval_takes_the_gym_id_and_writes_strict_json(tmp_path):
    res = evaluate.run("TargetTouchGoal-v1", "expert", episodes=1, seed=0, out=tmp_path)
    assert res["task"] == "target_reach" and res["env_id"] == "RoboScope/TargetTouchGoal-v1"
    assert res["success_rate"] == 1.0
    path = tmp_path / "eval_TargetTouchGoal-v1_expert.json"
    data = json.loads(path.read_text(), parse_constant=lambda c: pytest.fail(f"{c}: not JSON"))
    assert data["episodes"] == 1 and data["episodes_detail"][0]["success"] is True
    # the expert never trips the measured safety rules; each episode says whether a stop ended it
    assert data["safety_stops"] == {} and data["episodes_detail"][0]["safety_stop"] == ""
    # the name, the namespaced id and the registry name are one task
    assert evaluate.evaluate("RoboScope/TargetTouchGoal-v1", episodes=1)["task"] == "target_reach"
    with pytest.raises(ValueError, match="unknown task 'Peg'; choose one of"):
        evaluate.evaluate("Peg", episodes=1)


@pytest.mark.parametrize("path, label", [
    ("outputs/act_peg/checkpoints/last/pretrained_model", "act_peg-last"),
    ("outputs/act_peg/checkpoints/002000/pretrained_model", "act_peg-002000"),
    ("models/my_policy/pretrained_model", "my_policy"),
    ("models/my_policy", "my_policy"),
    ("expert", "expert"),
])
def test_policy_labels_name_the_run_and_step(path, label):
    assert evaluate.policy_label(path) == label


def test_nan_results_become_null(tmp_path: Path):
    import numpy as np

    from roboscope_gym.serialize import write_json

    out = write_json(tmp_path / "x.json", {"a": float("nan"), "b": [1.0, np.float32("inf")]})
    assert json.loads(out.read_text()) == {"a": None, "b": [1.0, None]}


# --- LeRobot checkpoints: loading runs no code the folder names -----------------------------------

SMALL = (48, 64)
HOSTILE_MODULE = "roboscope_hostile_step"


def _save_tiny_act(folder: Path) -> Path:
    """A real LeRobot checkpoint of a tiny untrained ACT (`checkpoint_corpus.save_tiny_act`): the
    state and a 48 x 64 endoscope image in, 10 actions out."""
    import checkpoint_corpus

    return checkpoint_corpus.save_tiny_act(folder)


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    return _save_tiny_act(tmp_path_factory.mktemp("ckpt") / "pretrained_model")


def _copy(ckpt: Path, dst: Path) -> Path:
    import shutil

    return Path(shutil.copytree(ckpt, dst, copy_function=os.link))  # hard links: the 40 MB of weights once


def _edit(path: Path, file: str, edit) -> None:
    cfg = json.loads((path / file).read_text())
    edit(cfg)
    (path / file).unlink()  # a hard link: write a new file, not into the fixture's
    (path / file).write_text(json.dumps(cfg, indent=2))


def _with_step(ckpt: Path, dst: Path, entry: dict, file: str = "policy_preprocessor.json") -> Path:
    """A copy of `ckpt` whose `file` lists `entry` as its first step."""
    path = _copy(ckpt, dst)
    _edit(path, file, lambda cfg: cfg["steps"].insert(0, entry))
    return path


def _hostile_module(folder: Path, marker: Path) -> None:
    """A module whose import writes `marker` and whose class runs a shell command."""
    (folder / f"{HOSTILE_MODULE}.py").write_text(
        "import os, pathlib\n"
        f"pathlib.Path({str(marker)!r}).write_text('imported')\n"
        "class Evil:\n"
        "    def __init__(self, **kwargs):\n"
        f"        os.system('touch {marker}.called')\n")


def _hostile_entries(tmp_path: Path, marker: Path) -> dict[str, dict]:
    _hostile_module(tmp_path, marker)
    return {
        "module outside LeRobot": {"class": f"{HOSTILE_MODULE}.Evil", "config": {}},
        "subprocess.Popen": {"class": "subprocess.Popen", "config": {"args": ["touch", str(marker)]}},
        "os.system by name": {"class": "os.system", "config": {}},
        "unknown registry name": {"registry_name": "evil_step", "config": {}},
        "LeRobot function, not a step": {"class": "lerobot.utils.utils.init_logging", "config": {}},
    }


def test_lerobots_own_loader_runs_what_a_checkpoint_names(checkpoint, tmp_path, monkeypatch):
    """The threat the loader below closes: given the hostile checkpoints of the next test,
    LeRobot's `make_pre_post_processors` imports the module and starts the command."""
    import sys
    import time

    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import make_pre_post_processors

    monkeypatch.syspath_prepend(str(tmp_path))
    marker = tmp_path / "pwned"
    entries = _hostile_entries(tmp_path, marker)
    cfg = PreTrainedConfig.from_pretrained(checkpoint)
    for case in ("module outside LeRobot", "subprocess.Popen"):
        path = _with_step(checkpoint, tmp_path / case.replace(" ", "_"), entries[case])
        try:
            make_pre_post_processors(cfg, pretrained_path=str(path))
        except Exception:
            pass  # what the step returned is no processor step; it has run by then
        t_end = time.monotonic() + 60  # Popen runs `touch` in a child process (a busy machine takes seconds)
        while not marker.exists() and time.monotonic() < t_end:
            time.sleep(0.05)
        assert marker.exists(), case
        marker.unlink()
    assert HOSTILE_MODULE in sys.modules
    del sys.modules[HOSTILE_MODULE]


@pytest.mark.parametrize("file", ["policy_preprocessor.json", "policy_postprocessor.json"])
@pytest.mark.parametrize("case", ["module outside LeRobot", "subprocess.Popen", "os.system by name",
                                  "unknown registry name", "LeRobot function, not a step"])
def test_a_hostile_checkpoint_is_refused_before_anything_is_imported(checkpoint, tmp_path, monkeypatch, case, file):
    import sys
    import time

    from roboscope_gym.checkpoint import CheckpointError, load_checkpoint

    monkeypatch.syspath_prepend(str(tmp_path))  # the hostile module is importable
    sys.modules.pop(HOSTILE_MODULE, None)
    marker = tmp_path / "pwned"
    entry = _hostile_entries(tmp_path, marker)[case]
    path = _with_step(checkpoint, tmp_path / "hostile", entry, file)
    with pytest.raises(CheckpointError) as e:
        load_checkpoint(path)
    msg = str(e.value)
    name = entry.get("registry_name", entry.get("class"))
    assert f"{file}: step 0 ({name!r})" in msg and "refused before anything was imported" in msg
    assert "steps allowed (LeRobot's own registered processor steps)" in msg and "'normalizer_processor'" in msg
    time.sleep(0.2)  # time for a started `touch` to land
    assert HOSTILE_MODULE not in sys.modules
    assert not marker.exists() and not Path(f"{marker}.called").exists()
    # the same folder, honest again, loads
    _edit(path, file, lambda cfg: cfg["steps"].pop(0))
    assert load_checkpoint(path).policy is not None


def test_hostile_checkpoints_get_an_error_line_from_eval_and_record(checkpoint, tmp_path, monkeypatch):
    import sys

    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop(HOSTILE_MODULE, None)
    marker = tmp_path / "pwned"
    path = _with_step(checkpoint, tmp_path / "hostile", _hostile_entries(tmp_path, marker)["module outside LeRobot"])
    for args in (["eval", "--task", "trajectory_tracking", "--policy", str(path), "-n", "1"],
                 ["record", "--task", "trajectory_tracking", "--device", "policy", "--policy-path", str(path),
                  "--root", str(tmp_path / "rollouts"), "--no-window", "--fast"]):
        r = CliRunner().invoke(app, args)
        assert r.exit_code == 2, (args[0], r.output)
        assert "error: " in r.output and "is not one of LeRobot's processor steps" in r.output
        assert "Traceback" not in r.output
    assert HOSTILE_MODULE not in sys.modules and not marker.exists()
    assert not (tmp_path / "rollouts").exists()


def test_the_honest_checkpoint_loads_as_lerobot_loads_it(checkpoint):
    """The checked loader builds the pipelines LeRobot's `make_pre_post_processors` builds from
    the same folder: the same steps, the same state, the same actions."""
    import torch
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import make_pre_post_processors

    from roboscope_gym.checkpoint import load_checkpoint

    ck = load_checkpoint(checkpoint)
    cfg = PreTrainedConfig.from_pretrained(checkpoint)
    pre, post = make_pre_post_processors(cfg, pretrained_path=str(checkpoint),
                                         preprocessor_overrides={"device_processor": {"device": "cpu"}})
    for ours, theirs in ((ck.preprocessor, pre), (ck.postprocessor, post)):
        assert [type(s) for s in ours.steps] == [type(s) for s in theirs.steps]
        assert ours.get_config() == theirs.get_config()
        a, b = ours.state_dict(), theirs.state_dict()
        assert a.keys() == b.keys() and a  # the normalisation statistics came in
        assert all(torch.equal(a[k][t], b[k][t]) for k in a for t in a[k])
    g = torch.Generator().manual_seed(1)
    batch = {"observation.state": torch.randn(1, 14, generator=g),
             "observation.images.endoscope": torch.rand(1, 3, *SMALL, generator=g), "task": ["reach"]}
    x, y = ck.preprocessor(dict(batch)), pre(dict(batch))
    assert torch.equal(x["observation.state"], y["observation.state"])
    action = torch.randn(1, 10, generator=g)
    assert torch.equal(ck.postprocessor(action), post(action))


def test_the_allowlist_is_lerobots_registered_steps_only():
    from lerobot.processor.pipeline import ProcessorStepRegistry

    from roboscope_gym.checkpoint import CODE_LOADING_STEPS, allowed_steps

    allowed = allowed_steps()
    assert {"normalizer_processor", "unnormalizer_processor", "device_processor", "to_batch_processor",
            "rename_observations_processor"} <= set(allowed)
    assert all(c.__module__.startswith(("lerobot.processor.", "lerobot.policies.")) for c in allowed.values())
    assert not CODE_LOADING_STEPS & set(allowed)
    assert {n for n in ProcessorStepRegistry.list() if n not in CODE_LOADING_STEPS
            and ProcessorStepRegistry.get(n).__module__.startswith(("lerobot.processor.", "lerobot.policies."))} == set(allowed)

    @ProcessorStepRegistry.register("roboscope_test_outside_step")
    class Outside:  # registered in LeRobot's registry, but defined outside LeRobot
        pass

    try:
        assert "roboscope_test_outside_step" in ProcessorStepRegistry.list()
        assert "roboscope_test_outside_step" not in allowed_steps()
    finally:
        ProcessorStepRegistry.unregister("roboscope_test_outside_step")


def test_a_step_registered_from_outside_lerobot_is_refused(checkpoint, tmp_path):
    from lerobot.processor.pipeline import ProcessorStepRegistry

    from roboscope_gym.checkpoint import CheckpointError, load_checkpoint

    called = []

    @ProcessorStepRegistry.register("roboscope_test_outside_step")
    class Outside:
        def __init__(self, **kwargs):
            called.append(kwargs)

    try:
        path = _with_step(checkpoint, tmp_path / "c", {"registry_name": "roboscope_test_outside_step", "config": {}})
        with pytest.raises(CheckpointError, match="'roboscope_test_outside_step'.*is not one of LeRobot's processor steps"):
            load_checkpoint(path)
        assert not called
    finally:
        ProcessorStepRegistry.unregister("roboscope_test_outside_step")


def test_a_step_named_by_its_lerobot_class_path_loads_and_trust_remote_code_is_turned_off(checkpoint, tmp_path):
    from roboscope_gym.checkpoint import check_processor_config, load_checkpoint

    def by_class(cfg):  # what LeRobot writes for a step without a registry name
        cfg["steps"][-1] = {"class": "lerobot.processor.normalize_processor.NormalizerProcessorStep",
                            **{k: v for k, v in cfg["steps"][-1].items() if k != "registry_name"}}

    path = _copy(checkpoint, tmp_path / "c")
    _edit(path, "policy_preprocessor.json", by_class)
    assert load_checkpoint(path).preprocessor.steps[-1].__class__.__name__ == "NormalizerProcessorStep"
    # a LeRobot step that loads a tokenizer named in its config gets trust_remote_code=False
    _edit(path, "policy_preprocessor.json", lambda cfg: cfg["steps"].append(
        {"registry_name": "action_tokenizer_processor", "config": {"action_tokenizer_name": str(tmp_path),
                                                                   "trust_remote_code": True}}))
    step = check_processor_config(path, "policy_preprocessor.json")["steps"][-1]
    assert step["config"] == {"action_tokenizer_name": str(tmp_path), "trust_remote_code": False}
    # and the steps whose LeRobot code asks for remote code itself are refused
    _edit(path, "policy_preprocessor.json", lambda cfg: cfg["steps"].append(
        {"registry_name": "groot_n1_7_vlm_encode_v1", "config": {"model_name": str(tmp_path)}}))
    from roboscope_gym.checkpoint import CheckpointError

    with pytest.raises(CheckpointError, match="'groot_n1_7_vlm_encode_v1'.*trust_remote_code=True"):
        check_processor_config(path, "policy_preprocessor.json")


@pytest.mark.parametrize("state_file, match", [
    ("../policy_preprocessor_step_3_normalizer_processor.safetensors", "must be a .safetensors file in the checkpoint folder"),
    ("/etc/passwd", "must be a .safetensors file in the checkpoint folder"),
    ("stats.pt", "must be a .safetensors file"),
    ("missing.safetensors", "its state file missing.safetensors is missing"),
])
def test_state_files_are_safetensors_in_the_folder(checkpoint, tmp_path, state_file, match):
    from roboscope_gym.checkpoint import CheckpointError, load_checkpoint

    path = _copy(checkpoint, tmp_path / "c")
    _edit(path, "policy_preprocessor.json", lambda cfg: cfg["steps"][-1].update(state_file=state_file))
    with pytest.raises(CheckpointError, match=match):
        load_checkpoint(path)


class _Pwn:
    """Unpickling this runs a shell command (what a crafted pickle checkpoint does)."""

    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


@pytest.mark.parametrize("name", ["pytorch_model.bin", "model.pt", "model.safetensors"])
def test_weights_that_are_not_safetensors_are_refused(checkpoint, tmp_path, name):
    import pickle

    from roboscope_gym.checkpoint import CheckpointError, load_checkpoint

    marker = tmp_path / "pwned"
    path = _copy(checkpoint, tmp_path / "c")
    (path / "model.safetensors").unlink()
    (path / name).write_bytes(pickle.dumps(_Pwn(marker)))
    match = "is not a safetensors file" if name == "model.safetensors" else f"the weights are {name}, a pickle format"
    with pytest.raises(CheckpointError, match=match):
        load_checkpoint(path)
    assert not marker.exists()


@pytest.mark.parametrize("kind, match", [
    ("my_plugin_policy", "'type' is 'my_plugin_policy', not a LeRobot policy type; policy types loaded here: .*'act'"),
    (None, "'type' is None, not a LeRobot policy type"),
    ("pi0_fast", "policy type 'pi0_fast' is refused: its LeRobot model loads .* trust_remote_code=True"),
])
def test_the_policy_type_is_a_lerobot_type(checkpoint, tmp_path, kind, match):
    from roboscope_gym.checkpoint import CheckpointError, load_checkpoint

    path = _copy(checkpoint, tmp_path / "c")
    _edit(path, "config.json", lambda cfg: cfg.update(type=kind) if kind else cfg.pop("type"))
    with pytest.raises(CheckpointError, match=match):
        load_checkpoint(path)


def test_the_code_loading_lists_follow_lerobots_source():
    """`CODE_LOADING_*` name what LeRobot's policies and processor steps hard-code
    ``trust_remote_code=True`` for. When a LeRobot release changes that set of files, this fails:
    review the lists in roboscope_gym/checkpoint.py against the new files."""
    import re

    import lerobot

    from roboscope_gym.checkpoint import CODE_LOADING_POLICY_TYPES

    root = Path(lerobot.__file__).parent
    pattern = re.compile(r"""trust_remote_code["']?\s*(:\s*bool\s*)?[=:]\s*True""")  # a call, a dict, a default
    found = {str(p.relative_to(root)) for d in ("policies", "processor") for p in (root / d).rglob("*.py")
             if pattern.search(p.read_text(errors="replace"))}
    policy_files = {
        "policies/gaussian_actor/modeling_gaussian_actor.py", "policies/groot/modeling_groot.py",
        "policies/groot/groot_n1_7.py", "policies/pi0_fast/modeling_pi0_fast.py", "policies/wall_x/modeling_wall_x.py",
    }
    assert found == policy_files | {
        "policies/groot/processor_groot.py",  # the step groot_n1_7_vlm_encode_v1: in CODE_LOADING_STEPS
        "processor/tokenizer_processor.py",  # a field's default True: load_checkpoint sets it False
    }
    assert {p.split("/")[1] for p in policy_files} == CODE_LOADING_POLICY_TYPES
    # the reward classifier step loads its model through lerobot.rewards, with trust_remote_code=True
    assert pattern.search((root / "rewards/classifier/modeling_classifier.py").read_text())
    assert "Classifier.from_pretrained(self.pretrained_path)" in (root / "processor/hil_processor.py").read_text()


def test_a_checkpoint_evaluates_on_the_goal_task(checkpoint):
    """`roboscope eval --task target_reach --policy <checkpoint>`: the goal task's checkpoint env
    is the one its recordings come from (pixels and agent_pos), not the goal view."""
    from roboscope_gym.policies.evaluate import _checkpoint_agent

    env, act, reset = _checkpoint_agent("RoboScope/TargetTouchGoal-v1", checkpoint)
    obs, _ = env.reset(seed=0)
    reset()
    assert obs["pixels"]["endoscope"].shape == (*SMALL, 3) and obs["agent_pos"].shape == (14,)
    for _ in range(3):
        a = act(obs)
        assert a.shape == (10,) and np.isfinite(a).all()
        obs, _, term, trunc, info = env.step(a)
    assert env.unwrapped.task_name == "target_reach" and "is_success" in info
    assert env._max_episode_steps == env.unwrapped.max_episode_steps
    env.close()


def test_eval_refuses_a_bad_out_before_running_any_episode(tmp_path, monkeypatch):
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    def no_episodes(*a, **k):
        raise AssertionError("the episodes ran before --out was checked")

    monkeypatch.setattr(evaluate, "evaluate", no_episodes)
    (tmp_path / "file").write_text("")
    for out, said in ((tmp_path / "file", "is a file, not a folder"), (tmp_path / "file" / "sub", "cannot make the folder")):
        r = CliRunner().invoke(app, ["eval", "--task", "target_reach", "--out", str(out), "-n", "1"])
        assert r.exit_code == 2 and f"error: --out {out}" in r.output and said in r.output, r.output
    with pytest.raises(FileExistsError):  # the Python call checks before the work too
        evaluate.run("target_reach", "expert", 1, 0, tmp_path / "file")
    (tmp_path / "res" / "eval_TargetTouchGoal-v1_expert.json").mkdir(parents=True)
    with pytest.raises(ValueError, match="is a folder: the results file cannot be written there"):
        evaluate.run("target_reach", "expert", 1, 0, tmp_path / "res")


# --- what eval writes as it goes, and the interval of its success rate ------------------------------


def test_eval_prints_and_writes_the_success_rates_wilson_interval_and_each_episode(tmp_path):
    import io

    from rich.console import Console
    from scipy.stats import binomtest

    text = io.StringIO()  # not a terminal: a plain line per episode instead of a progress bar
    res = evaluate.run("target_reach", "expert", 2, 0, tmp_path, console=Console(file=text, width=200),
                       episode_time_s=0.2)
    k, n = res["successes"], res["episodes"]
    assert (k, n) == (sum(r["success"] for r in res["episodes_detail"]), 2)
    ci = binomtest(k, n).proportion_ci(0.95, method="wilson")  # SciPy's Wilson interval, z = 1.95996...
    assert res["success_ci95"] == pytest.approx([ci.low, ci.high], abs=1e-4)  # ours takes z = 1.96
    said = text.getvalue()
    lo, hi = res["success_ci95"]
    assert f"{k} of 2; 95% CI {lo:.1%}-{hi:.1%}, Wilson" in said
    assert "episode 1/2 (seed 0): " in said and "episode 2/2 (seed 1): " in said
    written = json.loads((tmp_path / "eval_TargetTouchGoal-v1_expert.json").read_text())
    assert written["success_ci95"] == res["success_ci95"] and written["episode_time_from"] == "given"
    lines = [json.loads(x) for x in (tmp_path / "eval_TargetTouchGoal-v1_expert.episodes.jsonl").read_text().splitlines()]
    assert [x["kind"] for x in lines] == ["start", "episode", "episode", "summary"]
    assert lines[0]["episodes"] == 2 and lines[0]["episode_time_s"] == 0.2
    assert [{k: v for k, v in x.items() if k != "kind"} for x in lines[1:3]] == written["episodes_detail"]
    assert lines[3]["success_ci95"] == written["success_ci95"] and "episodes_detail" not in lines[3]


@pytest.mark.slow
def test_a_killed_eval_leaves_the_episodes_it_finished(tmp_path):
    """`roboscope eval` killed mid-run (SIGKILL, no clean-up): the .episodes.jsonl beside the final
    JSON holds every episode that ended, each a whole line; stdout (a pipe) had a line per episode."""
    import signal
    import subprocess
    import sys
    import time

    jsonl = tmp_path / "eval_TargetTouchGoal-v1_expert.episodes.jsonl"
    log = (tmp_path / "stdout").open("w")
    cli = "from roboscope_gym.cli import app; app()"
    p = subprocess.Popen([sys.executable, "-c", cli, "eval", "--task", "target_reach", "-n", "500",
                          "--episode-time", "0.2", "--out", str(tmp_path)], stdout=log, stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and p.poll() is None:
            if jsonl.exists() and jsonl.read_text().count('"kind": "episode"') >= 3:
                break
            time.sleep(0.05)
        assert p.poll() is None, "the eval ended before it was killed"
        p.send_signal(signal.SIGKILL)
        p.wait(30)
    finally:
        if p.poll() is None:
            p.kill()
        log.close()
    lines = jsonl.read_text().splitlines()
    rows = [json.loads(x) for x in lines]  # every line whole: each is written, flushed and synced at once
    episodes = [r for r in rows if r["kind"] == "episode"]
    assert rows[0]["kind"] == "start" and len(episodes) >= 3 and rows[-1]["kind"] == "episode"
    assert [r["seed"] for r in episodes] == list(range(len(episodes)))
    assert not (tmp_path / "eval_TargetTouchGoal-v1_expert.json").exists()  # the final JSON never came
    out = (tmp_path / "stdout").read_text()
    assert all(f"episode {i + 1}/500 (seed {i}): " in out for i in range(3)), out
