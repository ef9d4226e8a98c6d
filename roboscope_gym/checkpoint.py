"""Loading a LeRobot policy checkpoint (lerobot-train's ``.../pretrained_model``) without running
code that the folder names.

LeRobot's own loader (`make_pre_post_processors(cfg, pretrained_path=...)`, through
`DataProcessorPipeline.from_pretrained`) builds each processor step that
``policy_preprocessor.json`` / ``policy_postprocessor.json`` lists: an entry with a
``registry_name`` is looked up in `ProcessorStepRegistry`, an entry with a ``class`` is imported
with `importlib` from any module and called with the entry's ``config`` as keyword arguments. A
crafted checkpoint can therefore import a module of its choosing or call ``subprocess.Popen``.

Here the JSON files are read and checked first, and the pipelines are built from the checked
copy (`DataProcessorPipeline.from_config`, which never sees the file):

- every step must be one of LeRobot's own registered processor steps (`allowed_steps`: the
  entries of LeRobot's `ProcessorStepRegistry` whose class is defined in ``lerobot.processor`` or
  ``lerobot.policies``), named by its registry name or by its class's own dotted path; anything
  else is refused before any import, with the step and the allowlist in the message;
- the few LeRobot steps that load a Hugging Face model named in their arguments with
  ``trust_remote_code=True`` written into LeRobot's code (`CODE_LOADING_STEPS`) are refused, and a
  step with a ``trust_remote_code`` argument gets ``False``;
- state files are plain ``.safetensors`` files in the folder;
- ``config.json``'s ``type`` must be a LeRobot policy type (its config class in
  ``lerobot.policies``), not one whose model loads code (`CODE_LOADING_POLICY_TYPES`);
- the weights must be ``model.safetensors`` (LeRobot's format, which holds tensors only); a
  pickle (``.bin``, ``.pt``, ...), which can run code when it is loaded, is refused.
"""

from __future__ import annotations

import copy
import dataclasses
import importlib
import importlib.util
import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from safetensors import safe_open

#: the processor step classes allowed are LeRobot's own, defined in these packages
ALLOWED_MODULES = ("lerobot.processor.", "lerobot.policies.")
#: LeRobot steps that load a Hugging Face model, tokenizer or checkpoint named in their arguments
#: with ``trust_remote_code=True`` fixed in LeRobot's code (the folder could ship the code it runs):
#: GR00T's VLM encoder (`lerobot/policies/groot/processor_groot.py`) and HIL-SERL's reward
#: classifier (`lerobot/processor/hil_processor.py` -> `lerobot/rewards/classifier`)
CODE_LOADING_STEPS = frozenset({"groot_n1_7_vlm_encode_v1", "reward_classifier_processor"})
#: LeRobot policy types whose model loads a Hugging Face model or tokenizer named in config.json
#: with ``trust_remote_code=True`` fixed in LeRobot's code (`modeling_*.py` of each)
CODE_LOADING_POLICY_TYPES = frozenset({"gaussian_actor", "groot", "pi0_fast", "wall_x"})
PROCESSOR_FILES = ("policy_preprocessor.json", "policy_postprocessor.json")
WEIGHTS = "model.safetensors"
#: weight files in pickle formats (torch.save, pickle): loading one can run code
PICKLE_SUFFIXES = (".bin", ".pt", ".pth", ".ckpt", ".pkl", ".pickle")


class CheckpointError(ValueError):
    """A folder that is not a loadable LeRobot checkpoint, or one that names code to run."""


@dataclass
class Checkpoint:
    path: Path
    cfg: Any  # lerobot.configs.policies.PreTrainedConfig
    policy: Any  # lerobot.policies.pretrained.PreTrainedPolicy, in eval mode
    preprocessor: Any  # PolicyProcessorPipeline
    postprocessor: Any


def _register_lerobot_steps(policy_type: str | None = None) -> None:
    """Import what registers LeRobot's processor steps: `lerobot.processor`, every policy's
    processor module (`lerobot.policies.factory` imports them), and `policy_type`'s by name."""
    # deferred: LeRobot's import takes ~8 s (with its policies ~13 s); checking a checkpoint's folder needs none
    import lerobot.policies.factory
    import lerobot.processor  # noqa: F401 (importing it registers the steps)

    if policy_type is not None:
        module = _policy_config_class(policy_type).__module__.replace("configuration_", "processor_")
        if module.startswith("lerobot.policies.") and importlib.util.find_spec(module) is not None:
            importlib.import_module(module)


def allowed_steps() -> dict[str, type]:
    """LeRobot's own processor steps, registry name -> class: the entries of LeRobot's
    `ProcessorStepRegistry` whose class is defined in ``lerobot.processor`` or ``lerobot.policies``,
    less `CODE_LOADING_STEPS`. Read from the registry at each call (a step that other code
    registers from outside LeRobot is not in it)."""
    from lerobot.processor.pipeline import ProcessorStepRegistry  # deferred: LeRobot (~8 s), as above

    _register_lerobot_steps()
    out = {}
    for name in ProcessorStepRegistry.list():
        cls = ProcessorStepRegistry.get(name)
        if getattr(cls, "__module__", "").startswith(ALLOWED_MODULES) and name not in CODE_LOADING_STEPS:
            out[name] = cls
    return out


def lerobot_policy_types() -> list[str]:
    """LeRobot's policy types that this loader accepts: those whose config class is defined in
    ``lerobot.policies``, less `CODE_LOADING_POLICY_TYPES`."""
    from lerobot.configs.policies import PreTrainedConfig  # deferred: LeRobot (~8 s), as above

    _register_lerobot_steps()
    return sorted(n for n, c in PreTrainedConfig.get_known_choices().items()
                  if c.__module__.startswith("lerobot.policies.") and n not in CODE_LOADING_POLICY_TYPES)


def _policy_config_class(policy_type: str):
    from lerobot.configs.policies import PreTrainedConfig  # deferred: LeRobot (~8 s), as above

    return PreTrainedConfig.get_known_choices()[policy_type]


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CheckpointError(f"cannot read {path}: {e}") from None


def check_policy_config(path: Path) -> str:
    """config.json's policy type, checked to be one of `lerobot_policy_types`."""
    cfg = _read_json(path / "config.json")
    kind = cfg.get("type") if isinstance(cfg, dict) else None
    types = lerobot_policy_types()
    if kind in CODE_LOADING_POLICY_TYPES:
        raise CheckpointError(f"{path / 'config.json'}: policy type {kind!r} is refused: its LeRobot model loads a "
                              "Hugging Face model or tokenizer named in config.json with trust_remote_code=True, which "
                              f"can run code shipped with the checkpoint; policy types loaded here: {types}")
    if not isinstance(kind, str) or kind not in types:
        raise CheckpointError(f"{path / 'config.json'}: 'type' is {kind!r}, not a LeRobot policy type; "
                              f"policy types loaded here: {types}")
    return kind


def check_weights(path: Path) -> Path:
    """The checkpoint's ``model.safetensors``; a folder whose weights are a pickle is refused."""
    weights = path / WEIGHTS
    if weights.is_file():
        try:  # its header only: safetensors parses it as data, whatever the file holds
            with safe_open(str(weights), framework="pt") as f:
                f.keys()
        except Exception as e:  # noqa: BLE001 - whatever safetensors raises, the file is not weights
            raise CheckpointError(f"{weights} is not a safetensors file ({type(e).__name__}: {e}); "
                                  "give the weights lerobot-train wrote") from None
        return weights
    pickles = sorted(p.name for p in path.iterdir() if p.suffix.lower() in PICKLE_SUFFIXES)
    if pickles:
        raise CheckpointError(f"{path}: the weights are {', '.join(pickles)}, a pickle format, which can run code when "
                              f"it is loaded; only {WEIGHTS} (safetensors, tensors only, as lerobot-train writes) is "
                              "loaded: convert the weights with a copy of the model you trust")
    raise CheckpointError(f"{path} has no {WEIGHTS}: give the pretrained_model folder lerobot-train wrote "
                          "(.../checkpoints/<step>/pretrained_model)")


def _step_name(entry: dict) -> str:
    return str(entry.get("registry_name", entry.get("class", "?")))


def check_processor_config(path: Path, filename: str, allowed: dict[str, type] | None = None) -> dict:
    """The processor pipeline config in `path`/`filename`, checked, as a copy in which every
    step is named by its LeRobot registry name (nothing in it is imported by a dotted path).
    Raises `CheckpointError` naming the first step outside `allowed` (default `allowed_steps()`)."""
    file = path / filename
    if not file.is_file():
        raise CheckpointError(f"{path} has no {filename}: a LeRobot checkpoint since LeRobot 0.4 has its processors "
                              "there (older ones: lerobot/processor/migrate_policy_normalization.py)")
    raw = _read_json(file)
    if not isinstance(raw, dict) or not isinstance(raw.get("steps"), list):
        raise CheckpointError(f"{file} is not a LeRobot processor config (no list of 'steps')")
    allowed = allowed_steps() if allowed is None else allowed
    by_path = {f"{c.__module__}.{c.__qualname__}": n for n, c in allowed.items()}
    allowlist = f"steps allowed (LeRobot's own registered processor steps): {sorted(allowed)}"
    steps = []
    for k, entry in enumerate(raw["steps"]):
        if not isinstance(entry, dict):
            raise CheckpointError(f"{file}: step {k} is not an object")
        where = f"{file}: step {k} ({_step_name(entry)!r})"
        if "registry_name" in entry:  # LeRobot looks the registry name up first, as here
            name = entry["registry_name"]
            if not isinstance(name, str) or name not in allowed:
                why = ("loads a Hugging Face model with trust_remote_code=True" if name in CODE_LOADING_STEPS
                       else "is not one of LeRobot's processor steps")
                raise CheckpointError(f"{where} {why}; refused before anything was imported; {allowlist}")
        elif "class" in entry:
            name = by_path.get(entry["class"]) if isinstance(entry["class"], str) else None
            if name is None:
                raise CheckpointError(f"{where} names a class that is not one of LeRobot's processor steps; refused "
                                      f"before anything was imported; {allowlist}")
        else:
            raise CheckpointError(f"{where} has neither 'registry_name' nor 'class'")
        config = entry.get("config", {})
        if not isinstance(config, dict):
            raise CheckpointError(f"{where}: 'config' is not an object")
        config = copy.deepcopy(config)
        cls = allowed[name]
        if dataclasses.is_dataclass(cls) and "trust_remote_code" in {f.name for f in dataclasses.fields(cls)}:
            config["trust_remote_code"] = False  # a tokenizer or processor named here must not bring code
        clean = {"registry_name": name, "config": config}
        if "state_file" in entry:
            state = entry["state_file"]
            if (not isinstance(state, str) or Path(state).name != state or state in ("", ".", "..")
                    or "\\" in state or not state.endswith(".safetensors")):
                raise CheckpointError(f"{where}: state_file {state!r} must be a .safetensors file in the checkpoint "
                                      "folder")
            if not (path / state).is_file():
                raise CheckpointError(f"{where}: its state file {state} is missing from {path}")
            clean["state_file"] = state
        steps.append(clean)
    return {"name": str(raw.get("name", Path(filename).stem)), "steps": steps}


def build_pipeline(path: Path, config: dict, overrides: dict, to_transition, to_output):
    """A `PolicyProcessorPipeline` from a checked config (`check_processor_config`), with each
    stateful step's tensors from its safetensors file, as LeRobot's `from_pretrained` loads them."""
    # deferred: LeRobot (~8 s) and torch (safetensors.torch), only to load a checkpoint
    from lerobot.processor import PolicyProcessorPipeline
    from safetensors.torch import load_file

    names = {s["registry_name"] for s in config["steps"]}
    pipe = PolicyProcessorPipeline.from_config(config, overrides={k: v for k, v in overrides.items() if k in names},
                                               to_transition=to_transition, to_output=to_output)
    for step, entry in zip(pipe.steps, config["steps"], strict=True):
        if "state_file" in entry and hasattr(step, "load_state_dict"):
            step.load_state_dict(load_file(str(path / entry["state_file"])))
    return pipe


def load_checkpoint(path, device: str = "cpu") -> Checkpoint:
    """The policy and its pre- and post-processors from a LeRobot checkpoint folder, after the
    checks of this module; raises `CheckpointError` (a `ValueError`) for a folder that fails one."""
    path = Path(path)
    if not (path / "config.json").is_file():
        raise CheckpointError(f"{path} is not a LeRobot policy checkpoint (no config.json); give the pretrained_model "
                              "folder lerobot-train wrote (.../checkpoints/<step>/pretrained_model)")
    kind = check_policy_config(path)
    check_weights(path)
    _register_lerobot_steps(kind)
    allowed = allowed_steps()
    pre_cfg, post_cfg = (check_processor_config(path, f, allowed) for f in PROCESSOR_FILES)

    # deferred: LeRobot and its policies (~13 s), after the folder has passed the checks
    from lerobot.configs.policies import PreTrainedConfig
    from lerobot.policies.factory import _reconnect_relative_absolute_steps, get_policy_class
    from lerobot.processor.converters import (
        batch_to_transition,
        policy_action_to_transition,
        transition_to_batch,
        transition_to_policy_action,
    )

    cfg = PreTrainedConfig.from_pretrained(path)
    cfg.device = device
    cfg.pretrained_path = path
    policy = get_policy_class(cfg.type).from_pretrained(path, config=cfg)
    policy.eval()
    pre = build_pipeline(path, pre_cfg, {"device_processor": {"device": device}}, batch_to_transition,
                         transition_to_batch)
    post = build_pipeline(path, post_cfg, {}, policy_action_to_transition, transition_to_policy_action)
    # what make_pre_post_processors(cfg, pretrained_path=...) does after loading the two pipelines
    _reconnect_relative_absolute_steps(pre, post)
    if cfg.type == "evo1":
        from lerobot.policies.evo1.processor_evo1 import reconcile_evo1_processors  # deferred: an evo1 policy only

        pre, post = reconcile_evo1_processors(cfg, pre, post)
    return Checkpoint(path, cfg, policy, pre, post)
