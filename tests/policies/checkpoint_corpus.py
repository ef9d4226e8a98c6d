"""Crafted checkpoint folders: each one a LeRobot checkpoint or a stable-baselines3 baseline of
this repository (``policies/checkpoints/``) with one thing broken or hostile, for
tests/policies/test_checkpoint_corpus.py and for an outside check of `roboscope eval` over the
whole corpus (scripts/checkpoint_corpus_check.py).

`build(root)` writes every case under `root` and returns ``{name: Case}``: the folder, the task to
evaluate it on, and a piece of text the one ``error:`` line must hold (the field or file named).
Every case must be refused by `roboscope eval` with exit status 2 and one ``error:`` line, no
traceback, before any episode runs.
"""

from __future__ import annotations

import json
import os
import pickle
import shutil
import struct
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from testing_helpers import save_act

REPO = Path(__file__).resolve().parents[2]
ACT = REPO / "policies" / "checkpoints" / "act_target_touch_25demos"
SAC = REPO / "policies" / "checkpoints" / "sac_trajectory_tracking"
#: the size of the sparse JSON files (bytes): the issue's 2 GB
SPARSE_SIZE = 2 * 1024**3


@dataclass(frozen=True)
class Case:
    path: Path
    task: str
    #: text the error line must hold (the field or file it names); "" for a case that must run
    expect: str
    #: `roboscope eval`'s exit status: 2 (refused), or 0 for a folder that must run as it is
    exit: int = 2


def _copy(src: Path, dst: Path) -> Path:
    return Path(shutil.copytree(src, dst))


def _edit_json(path: Path, edit: Callable[[dict], object]) -> None:
    """`path`'s JSON changed in place by `edit` (what it returns is ignored)."""
    data = json.loads(path.read_text())
    edit(data)
    path.write_text(json.dumps(data, indent=2))


def _safetensors(path: Path, tensors: dict[str, tuple[str, list[int], bytes]]) -> None:
    """A safetensors file written by hand (no torch needed): name -> (dtype, shape, bytes)."""
    header, offset, blob = {}, 0, b""
    for name, (dtype, shape, data) in tensors.items():
        header[name] = {"dtype": dtype, "shape": shape, "data_offsets": [offset, offset + len(data)]}
        offset += len(data)
        blob += data
    text = json.dumps(header).encode() or b"{}"
    text += b" " * (-len(text) % 8)
    path.write_bytes(struct.pack("<Q", len(text)) + text + blob)


def _deep(depth: int = 100_000) -> str:
    return "[" * depth + "]" * depth


def _sparse(path: Path, prefix: bytes = b'{"type": "act", "pad": "') -> None:
    """`path` as a sparse file of SPARSE_SIZE bytes: `prefix`, then zeros (no disk used)."""
    if path.exists() or path.is_symlink():
        path.unlink()
    with path.open("wb") as f:
        f.write(prefix)
        f.truncate(SPARSE_SIZE)


def _lerobot_cases(root: Path) -> dict[str, tuple[Callable[[Path], None], str]]:
    cfg = "config.json"
    pre = "policy_preprocessor.json"
    state = "policy_preprocessor_step_3_normalizer_processor.safetensors"

    def config(edit):
        return lambda p: _edit_json(p / cfg, edit)

    def feature(name, value):
        return config(lambda c: c["input_features"].__setitem__(name, value))

    def state_file(name):
        return lambda p: _edit_json(p / pre, lambda c: c["steps"][3].__setitem__("state_file", name))

    def symlinked_state(target: Path):
        def make(p):
            (p / state).unlink()
            (p / state).symlink_to(target)
        return make

    outside = root / "outside.safetensors"
    outside.write_text("not tensors, and outside the checkpoint folder\n")

    def pickled_state(p):
        (p / state).write_bytes(pickle.dumps({"observation.state.mean": [0.0] * 14}))

    def long_name(p):
        name = "s" * 288 + ".safetensors"  # 300 characters: over the file system's 255
        _edit_json(p / pre, lambda c: c["steps"][3].__setitem__("state_file", name))

    def weights(tensors):
        return lambda p: _safetensors(p / "model.safetensors", tensors)

    f32 = b"\0" * 16
    return {
        "type is a list": (config(lambda c: c.__setitem__("type", ["act"])), "'type'"),
        "type is a dict": (config(lambda c: c.__setitem__("type", {"act": 1})), "'type'"),
        "type missing": (config(lambda c: c.pop("type")), "'type'"),
        "config.json a list": (lambda p: (p / cfg).write_text("[1, 2]"), "config.json"),
        "config.json malformed": (lambda p: (p / cfg).write_text('{"type": "act",'), "config.json"),
        "config.json not UTF-8": (lambda p: (p / cfg).write_bytes(b'{"type": "\xff\xfe"}'), "config.json"),
        "config.json deep nesting": (lambda p: (p / cfg).write_text('{"type": "act", "x": ' + _deep() + "}"),
                                     "config.json"),
        "config.json 2 GB sparse": (lambda p: _sparse(p / cfg), "config.json"),
        "unknown config field": (config(lambda c: c.__setitem__("evil_field", 1)), "evil_field"),
        "config field of the wrong type": (config(lambda c: c.__setitem__("chunk_size", "twenty")), "chunk_size"),
        "config field null": (config(lambda c: c.__setitem__("dim_model", None)), "dim_model"),
        "config field a list": (config(lambda c: c.__setitem__("n_heads", [4])), "n_heads"),
        "n_action_steps over chunk_size": (config(lambda c: c.__setitem__("n_action_steps", 50)), "n_action_steps"),
        "dim_model of 10^12": (config(lambda c: c.__setitem__("dim_model", 10**12)), "dim_model"),
        "input_features a list": (config(lambda c: c.__setitem__("input_features", [1])), "input_features"),
        "feature shape a string": (feature("observation.state", {"type": "STATE", "shape": "abc"}),
                                   "observation.state"),
        "feature type unknown": (feature("observation.state", {"type": "LASER", "shape": [14]}), "observation.state"),
        "feature shape negative": (feature("observation.state", {"type": "STATE", "shape": [-14]}),
                                   "observation.state"),
        "image feature of shape [3]": (feature("observation.images.endoscope", {"type": "VISUAL", "shape": [3]}),
                                       "observation.images.endoscope"),
        "image feature on a state-only policy": (
            feature("observation.images.endoscope", {"type": "VISUAL", "shape": [3, 48, 64]}), "model.safetensors"),
        "state shape unlike the weights": (feature("observation.state", {"type": "STATE", "shape": [15]}),
                                           "model.safetensors"),
        "state shape unlike the env": (lambda p: None, ""),  # replaced below (needs weights of that shape)
        "dim_model unlike the weights": (config(lambda c: c.__setitem__("dim_model", 64)), "model.safetensors"),
        "action shape unlike the env": (config(lambda c: c["output_features"]["action"].__setitem__("shape", [7])),
                                        "action"),
        "model.safetensors empty": (weights({}), "model.safetensors"),
        "model.safetensors unrelated": (weights({"encoder.weight": ("F32", [2, 2], f32)}), "model.safetensors"),
        "model.safetensors garbage": (lambda p: (p / "model.safetensors").write_bytes(b"\x00" * 64),
                                      "model.safetensors"),
        "processor JSON deep nesting": (lambda p: (p / pre).write_text('{"steps": ' + _deep() + "}"), pre),
        "processor JSON 2 GB sparse": (lambda p: _sparse(p / pre, b'{"steps": ["'), pre),
        "processor JSON malformed": (lambda p: (p / pre).write_text("{"), pre),
        "state file a symlink out of the folder": (symlinked_state(outside), state),
        "state file a symlink to /dev/zero": (symlinked_state(Path("/dev/zero")), state),
        "state file a pickle": (pickled_state, state),
        "state file of a 300-character name": (long_name, "state_file"),
        "state file of unrelated tensors": (lambda p: _safetensors(p / state, {"x": ("F32", [4], f32)}), state),
        "state_file a list": (state_file(["a.safetensors"]), "state_file"),
        "step config of the wrong field": (lambda p: _edit_json(p / pre, lambda c: c["steps"][3]["config"].__setitem__(
            "no_such_argument", 1)), "normalizer_processor"),
    }


def _baseline_cases(root: Path) -> dict[str, tuple[Callable[[Path], None], str]]:
    spec = "baseline.json"

    def env_kwargs(**kw):
        return lambda p: _edit_json(p / spec, lambda s: s["env_kwargs"].update(kw))

    def field(name, value):
        return lambda p: _edit_json(p / spec, lambda s: s.__setitem__(name, value))

    def weights(tensors):
        return lambda p: _safetensors(p / "policy.safetensors", tensors)

    rig = root / "rig.toml"
    rig.write_text("# a rig file a checkpoint names\n")
    return {
        "backend ur and a rig": (env_kwargs(backend="ur", rig=str(rig)), "backend"),
        "rig alone": (env_kwargs(rig=str(rig)), "rig"),
        "safety_stop penalty": (env_kwargs(safety_stop="penalty"), "safety_stop"),
        "safety_penalty 0": (env_kwargs(safety_penalty=0.0), "safety_penalty"),
        "safety_rules": (env_kwargs(safety_rules=[]), "safety_rules"),
        "cfg": (env_kwargs(cfg={"control": {}}), "cfg"),
        "controller": (env_kwargs(controller="paper"), "controller"),
        "control_rate_hz": (env_kwargs(control_rate_hz=500.0), "control_rate_hz"),
        "speed": (env_kwargs(speed=2.0), "speed"),
        "unknown env argument": (env_kwargs(no_such_option=1), "no_such_option"),
        "env_kwargs a list": (field("env_kwargs", [1]), "env_kwargs"),
        "task_kwargs a string": (env_kwargs(task_kwargs="arm=0"), "task_kwargs"),
        "max_episode_steps -1": (env_kwargs(max_episode_steps=-1), "max_episode_steps"),
        "env_id missing": (lambda p: _edit_json(p / spec, lambda s: s.pop("env_id")), "env_id"),
        "env_id a number": (field("env_id", 7), "env_id"),
        "env_id unknown": (field("env_id", "RoboScope/Nope-v1"), "env_id"),
        "algo a list": (field("algo", ["sac"]), "algo"),
        "net_arch strings": (field("net_arch", ["wide"]), "net_arch"),
        "net_arch of 10^9 units": (field("net_arch", [10**9]), "net_arch"),
        "net_arch a number": (field("net_arch", 256), "net_arch"),
        "baseline.json malformed": (lambda p: (p / spec).write_text('{"algo": "sac"'), spec),
        "baseline.json a list": (lambda p: (p / spec).write_text("[]"), spec),
        "baseline.json deep nesting": (lambda p: (p / spec).write_text('{"algo": ' + _deep() + "}"), spec),
        "baseline.json 2 GB sparse": (lambda p: _sparse(p / spec, b'{"algo": "'), spec),
        "policy.safetensors empty": (weights({}), "policy.safetensors"),
        "policy.safetensors unrelated": (weights({"encoder.weight": ("F32", [2, 2], b"\0" * 16)}),
                                         "policy.safetensors"),
        "policy.safetensors garbage": (lambda p: (p / "policy.safetensors").write_bytes(b"\x01" * 64),
                                       "policy.safetensors"),
    }


def _state_unlike_env(p: Path) -> None:
    """A consistent checkpoint (config and weights agree) whose state input is 15 numbers: the env gives 14."""
    import torch
    from safetensors.torch import load_file, save_file

    _edit_json(p / "config.json", lambda c: c["input_features"]["observation.state"].__setitem__("shape", [15]))
    w = load_file(str(p / "model.safetensors"))
    for k, v in w.items():
        if k.endswith("encoder_robot_state_input_proj.weight"):
            w[k] = torch.zeros(v.shape[0], 15)
    (p / "model.safetensors").unlink()
    save_file(w, str(p / "model.safetensors"))


def _image_cases() -> dict[str, tuple[Callable[[Path], None], str]]:
    """Cases on a policy with an image input (the tiny ACT of `save_tiny_act`)."""
    def feature(old, new, shape, keep=False):
        def make(p):
            def edit(c):
                c["input_features"][new] = {"type": "VISUAL", "shape": shape}
                if new != old and not keep:
                    del c["input_features"][old]
            _edit_json(p / "config.json", edit)
        return make

    cam = "observation.images.endoscope"
    return {
        "image feature 10^5 pixels wide": (feature(cam, cam, [3, 100000, 100000]), cam),
        "image of an unknown camera": (feature(cam, "observation.images.nosuchcam", [3, 48, 64]), "nosuchcam"),
        "images of two sizes": (feature(cam, "observation.images.overview", [3, 96, 128], keep=True),
                                "different shapes"),
        "image of 4 channels": (feature(cam, cam, [4, 48, 64]), cam),
    }


def _backbone_download(p: Path) -> None:
    _edit_json(p / "config.json", lambda c: c.__setitem__("pretrained_backbone_weights",
                                                          "ResNet18_Weights.IMAGENET1K_V1"))


def save_tiny_act(folder: Path) -> Path:
    """A real LeRobot checkpoint as lerobot-train writes one (config.json, model.safetensors, the
    two processor JSONs and their safetensors state), of a tiny untrained ACT: the state and a
    48 x 64 endoscope image in, 10 actions out."""
    import torch
    from lerobot.configs.types import FeatureType, PolicyFeature
    from lerobot.policies.act.configuration_act import ACTConfig

    torch.manual_seed(0)
    cfg = ACTConfig(
        input_features={"observation.state": PolicyFeature(FeatureType.STATE, (14,)),
                        "observation.images.endoscope": PolicyFeature(FeatureType.VISUAL, (3, 48, 64))},
        output_features={"action": PolicyFeature(FeatureType.ACTION, (10,))},
        device="cpu", push_to_hub=False, pretrained_backbone_weights=None, dim_model=32, n_heads=2,
        dim_feedforward=64, n_encoder_layers=1, n_decoder_layers=1, n_vae_encoder_layers=1, latent_dim=8,
        chunk_size=5, n_action_steps=5)
    stats = {"observation.state": {"mean": torch.zeros(14), "std": torch.ones(14)},
             "observation.images.endoscope": {"mean": torch.full((3, 1, 1), 0.5), "std": torch.full((3, 1, 1), 0.25)},
             "action": {"mean": torch.zeros(10), "std": torch.full((10,), 0.5)}}
    return save_act(folder, cfg, stats)


def build(root: Path, image_policy: Path | None = None) -> dict[str, Case]:
    """Every crafted folder under `root` (made if missing), by name; `image_policy`: the tiny ACT
    with an image input to start the image cases from (default: made by `save_tiny_act`)."""
    root.mkdir(parents=True, exist_ok=True)
    image_policy = image_policy or save_tiny_act(root / "tiny_act")
    cases: dict[str, Case] = {}
    lerobot = _lerobot_cases(root)
    lerobot["state shape unlike the env"] = (_state_unlike_env, "observation.state")
    for prefix, src, task, table in (("act", ACT, "target_touch", lerobot),
                                     ("sac", SAC, "trajectory_tracking", _baseline_cases(root)),
                                     ("img", image_policy, "trajectory_tracking", _image_cases())):
        for k, (name, (make, expect)) in enumerate(table.items()):
            path = _copy(src, root / f"{prefix}{k:02d}")
            make(path)
            cases[name] = Case(path, task, expect)
    path = _copy(image_policy, root / "backbone")
    _backbone_download(path)
    #: not refused: it runs, on the weights of model.safetensors, and downloads nothing
    cases["pretrained_backbone_weights named"] = Case(path, "trajectory_tracking", "", exit=0)
    return cases


def eval_args(case: Case) -> list[str]:
    """`roboscope eval`'s arguments for `case` (one short episode, were it to run)."""
    return ["eval", "--task", case.task, "--policy", str(case.path), "-n", "1", "--episode-time", "0.2"]


if __name__ == "__main__":  # pragma: no cover - python tests/policies/checkpoint_corpus.py ROOT
    import sys

    for name, case in build(Path(sys.argv[1])).items():
        print(f"{case.path}\t{name}\t{os.path.getsize(case.path)}")


def case_names() -> list[str]:
    """The names of `build`'s cases, without building them (for pytest's parametrize)."""
    import tempfile

    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        lerobot = _lerobot_cases(root)
        return [*lerobot, *_baseline_cases(root), *_image_cases(), "pretrained_backbone_weights named"]
