"""Crafted checkpoint folders (tests/policies/checkpoint_corpus.py): `roboscope eval` refuses each
with exit status 2 and one ``error:`` line naming the field or file, never a traceback, before
any episode runs; a 2 GB JSON is refused before it is read; a checkpoint never chooses the
backend, the rig or the safety settings; nothing is downloaded; weights fit exactly."""

import json
import os
import socket
import subprocess
import sys
from pathlib import Path

import checkpoint_corpus
import pytest
from typer.testing import CliRunner

from roboscope_gym.cli import app

pytestmark = [pytest.mark.slow, pytest.mark.xdist_group("checkpoint_corpus")]

REFUSED = [n for n in checkpoint_corpus.case_names() if n != "pretrained_backbone_weights named"]


@pytest.fixture(scope="module")
def corpus(tmp_path_factory) -> dict[str, checkpoint_corpus.Case]:
    return checkpoint_corpus.build(tmp_path_factory.mktemp("corpus"))


@pytest.fixture
def no_network(monkeypatch) -> list:
    """Every name lookup and connection fails (and is recorded): nothing may be downloaded."""
    tries: list = []

    def blocked(*args, **kwargs):
        tries.append(args)
        raise OSError("network blocked by the test")

    for obj, name in ((socket, "getaddrinfo"), (socket, "create_connection"), (socket.socket, "connect"),
                      (socket.socket, "connect_ex")):
        monkeypatch.setattr(obj, name, blocked)
    return tries


@pytest.mark.parametrize("name", REFUSED)
def test_a_crafted_checkpoint_gets_one_error_line(corpus, name, no_network, monkeypatch):
    import roboscope_gym.policies.evaluate as evaluate

    case = corpus[name]
    ran = []
    monkeypatch.setattr(evaluate, "run_episode", lambda *a, **k: ran.append(a) or pytest.fail("an episode ran"))
    r = CliRunner().invoke(app, checkpoint_corpus.eval_args(case))
    lines = [ln for ln in r.output.splitlines() if ln.strip()]
    assert r.exit_code == 2, (name, r.exit_code, r.output[-2000:], r.exception)
    assert "Traceback" not in r.output
    assert len(lines) == 1 and lines[0].startswith("error: "), (name, r.output[-2000:])
    assert case.expect in lines[0], (name, case.expect, lines[0])
    assert not ran and not no_network


def test_the_corpus_has_every_kind_the_issue_names():
    """Issue 27's kinds (and more): the corpus is no smaller than what was measured there."""
    names = set(REFUSED)
    for kind in ("type is a list", "type is a dict", "unknown config field", "state shape unlike the weights",
                 "config.json deep nesting", "image feature of shape [3]", "state file a symlink out of the folder",
                 "state file a pickle", "state file of a 300-character name", "baseline.json malformed",
                 "config.json 2 GB sparse", "model.safetensors empty", "model.safetensors unrelated",
                 "backend ur and a rig", "safety_stop penalty"):
        assert kind in names
    assert len(names) >= 60


@pytest.mark.parametrize("name, file", [("config.json 2 GB sparse", "config.json"),
                                        ("baseline.json 2 GB sparse", "baseline.json")])
def test_a_2gb_json_is_refused_before_it_is_read(corpus, name, file):
    """The file is sparse (2 GB long, no disk used): refused by its size, in a process whose peak
    memory stays that of its imports (reading it whole took 4.7 GB)."""
    case = corpus[name]
    assert (case.path / file).stat().st_size == checkpoint_corpus.SPARSE_SIZE
    code = "import sys; from roboscope_gym.cli import app; app(args=sys.argv[1:], prog_name='roboscope')"
    p = subprocess.Popen([sys.executable, "-c", code, *checkpoint_corpus.eval_args(case)],
                         stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    out = p.stdout.read()
    _, status, usage = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    assert p.returncode == 2, out
    assert f"{file} is 2,147,483,648 bytes, over the 1,048,576 bytes" in out and "refused before reading it" in out
    peak_mb = usage.ru_maxrss / 1024  # kB on Linux
    assert peak_mb < 1500, f"peak RSS {peak_mb:.0f} MB"


def test_a_baseline_never_chooses_the_backend_rig_or_safety(tmp_path, monkeypatch):
    """baseline.json's env_kwargs may name the task's options and the observation only: refused
    before any env is made (`roboscope eval` made the ur backend's, which connects to the arms)."""
    import shutil

    from roboscope_gym.policies import sb3
    from roboscope_gym.policies.sb3 import ENV_KWARGS, load_policy

    rig = tmp_path / "rig.toml"
    rig.write_text("")
    made = []
    real_make_env = sb3.make_env
    monkeypatch.setattr(sb3, "make_env", lambda *a, **k: made.append(a) or real_make_env(*a, **k))
    for kw, field in (({"backend": "ur", "rig": str(rig)}, "'backend', 'rig'"), ({"safety_stop": "penalty"},
                      "'safety_stop'"), ({"safety_penalty": 0.0}, "'safety_penalty'"), ({"controller": "paper"},
                      "'controller'"), ({"control_rate_hz": 500.0}, "'control_rate_hz'")):
        path = Path(shutil.copytree(checkpoint_corpus.SAC, tmp_path / f"b{len(list(tmp_path.iterdir()))}"))
        spec = json.loads((path / "baseline.json").read_text())
        spec["env_kwargs"].update(kw)
        (path / "baseline.json").write_text(json.dumps(spec))
        with pytest.raises(ValueError, match="which a saved baseline may not choose") as e:
            load_policy(path)
        assert f"[{field}]" in str(e.value) and str(list(ENV_KWARGS)) in str(e.value)
    assert not made
    # what the allowlist keeps: the committed baseline (tools, velocities, task_kwargs) loads
    assert load_policy(checkpoint_corpus.SAC).spec["env_kwargs"]["tools"] == "task"


def test_pretrained_backbone_weights_download_nothing(corpus, no_network):
    """A config naming torchvision's ImageNet weights: the model is built without them (nothing
    is downloaded; the network is blocked here), its weights all from model.safetensors."""
    from safetensors.torch import load_file

    from roboscope_gym.checkpoint import load_checkpoint

    case = corpus["pretrained_backbone_weights named"]
    assert json.loads((case.path / "config.json").read_text())["pretrained_backbone_weights"]
    ckpt = load_checkpoint(case.path)
    assert ckpt.cfg.pretrained_backbone_weights is None and not no_network
    saved = load_file(str(case.path / "model.safetensors"))
    state = ckpt.policy.state_dict()
    assert set(saved) <= set(state)
    for k, v in saved.items():
        assert (state[k] == v).all(), k  # the backbone's too: not ImageNet's, not random


def test_weights_missing_or_unexpected_keys_are_named(corpus):
    from roboscope_gym.checkpoint import CheckpointError, load_checkpoint

    with pytest.raises(CheckpointError) as e:
        load_checkpoint(corpus["model.safetensors unrelated"].path)
    msg = str(e.value)
    assert "1 unexpected: encoder.weight" in msg and "missing: model." in msg and "random weights" in msg
    with pytest.raises(CheckpointError, match=r"of another shape: model\.encoder_robot_state_input_proj\.weight "
                                              r"\[128, 14\] \(the model's \[128, 15\]\)"):
        load_checkpoint(corpus["state shape unlike the weights"].path)
