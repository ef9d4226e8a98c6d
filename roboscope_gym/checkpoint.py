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

Nor does a folder get to break the loader (every refusal is a `CheckpointError`, one line):

- each JSON file is read only if it is a regular file of at most `CONFIG_LIMIT` /
  `PROCESSOR_LIMIT` bytes (checked before reading); deep nesting and bad UTF-8 are refused;
- ``config.json`` must be an object whose fields are the policy type's own, each scalar of its
  field's type, every whole number at most `MAX_INT`, every feature ``{"type", "shape"}`` with a
  known type and a shape of whole numbers (an image ``observation.images.*``: 3 x H x W); then
  LeRobot's own parser (draccus) and the config's checks read it, and what they refuse is named;
- ``pretrained_backbone_weights`` is set to None before the model is built: torchvision would
  download ImageNet weights, which ``model.safetensors`` replaces anyway;
- the model is first built on PyTorch's "meta" device (no memory, no weights) and its tensors'
  names and shapes compared with ``model.safetensors``'s header: a missing, unexpected or
  differently shaped tensor is refused with its name (LeRobot's own loader warns and runs the
  policy with random weights instead); the weights are then loaded with strict key checking;
- a processor step's ``state_file`` must be a name of at most `MAX_NAME` characters, a
  safetensors file whose tensors are the ones the step's own state has (same names and shapes).

Simplification: the whole-number bound keeps a crafted size from allocating without end, but a
config can still combine sizes under it into a model of several GB, which is built (on the meta
device first, so the weights' check refuses it unless ``model.safetensors`` holds that much).
"""

from __future__ import annotations

import contextlib
import copy
import dataclasses
import importlib
import importlib.util
import io
import math
import os
import types
import typing
from dataclasses import dataclass
from importlib import metadata
from pathlib import Path
from typing import Any

from safetensors import safe_open

from roboscope_gym.serialize import read_json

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
#: the most bytes of config.json and of each processor JSON (a real one has a few kB)
CONFIG_LIMIT = 1 << 20
PROCESSOR_LIMIT = 4 << 20
#: the largest whole number a config.json field may hold (sizes of layers, chunks, steps)
MAX_INT = 1 << 20
#: the longest state file name (the file systems' 255 bytes)
MAX_NAME = 255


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


def _read_json(path: Path, limit: int = CONFIG_LIMIT) -> Any:
    return read_json(path, limit, CheckpointError)


def check_policy_config(path: Path) -> str:
    """config.json's policy type, checked to be one of `lerobot_policy_types`."""
    cfg = _read_json(path / "config.json")
    if not isinstance(cfg, dict):
        raise CheckpointError(f"{path / 'config.json'} is a JSON {type(cfg).__name__}, not an object: give the "
                              "config.json lerobot-train wrote")
    kind = cfg.get("type")
    types = lerobot_policy_types()
    if isinstance(kind, str) and kind in CODE_LOADING_POLICY_TYPES:
        raise CheckpointError(f"{path / 'config.json'}: policy type {kind!r} is refused: its LeRobot model loads a "
                              "Hugging Face model or tokenizer named in config.json with trust_remote_code=True, which "
                              f"can run code shipped with the checkpoint; policy types loaded here: {types}")
    if not isinstance(kind, str) or kind not in types:
        raise CheckpointError(f"{path / 'config.json'}: 'type' is {kind!r}, not a LeRobot policy type; "
                              f"policy types loaded here: {types}")
    return kind


def _feature_types() -> list[str]:
    from lerobot.configs.types import FeatureType  # deferred: LeRobot (~8 s), as above

    return [t.name for t in FeatureType]


def check_features(file: Path, key: str, value: Any) -> None:
    """``input_features`` / ``output_features`` of config.json: an object of ``name: {"type",
    "shape"}``, each type one of LeRobot's `FeatureType`, each shape 1 to 4 whole numbers in
    1..`MAX_INT`; an image (``observation.images.<camera>``) is 3 x height x width."""
    if value is None:
        return
    form = 'an object of features, name -> {"type": ..., "shape": [...]}'
    if not isinstance(value, dict):
        raise CheckpointError(f"{file}: {key!r} is {_short(value)}, not {form}")
    types = _feature_types()
    for name, feat in value.items():
        where = f"{file}: {key}[{name!r}]"
        if not isinstance(feat, dict) or set(feat) != {"type", "shape"}:
            raise CheckpointError(f"{where} is {_short(feat)}, not {{\"type\": ..., \"shape\": [...]}}")
        if feat["type"] not in types:
            raise CheckpointError(f"{where}: type {_short(feat['type'])} is not one of LeRobot's feature types {types}")
        shape = feat["shape"]
        if (not isinstance(shape, list) or not 1 <= len(shape) <= 4
                or not all(type(n) is int and 1 <= n <= MAX_INT for n in shape)):
            raise CheckpointError(f"{where}: shape {_short(shape)} must be a list of 1 to 4 whole numbers in "
                                  f"1..{MAX_INT}")
        if name.startswith("observation.images.") and (len(shape) != 3 or shape[0] != 3):
            raise CheckpointError(f"{where}: an image's shape is [3, height, width] (channels first, RGB), got "
                                  f"{shape}")


def _short(value: Any, n: int = 80) -> str:
    text = repr(value)
    return text if len(text) <= n else text[: n - 3] + "..."


def _admits_none(cls: type, name: str) -> bool:
    """Whether field `name` of dataclass `cls` is annotated to take None (``str | None``); True
    where its annotations cannot be resolved (then LeRobot's parser decides)."""
    try:
        hint = typing.get_type_hints(cls)[name]
    except Exception:  # noqa: BLE001 - an annotation that does not resolve: leave it to draccus
        return True
    return hint is type(None) or (typing.get_origin(hint) in (typing.Union, types.UnionType)
                                  and type(None) in typing.get_args(hint))


def check_config_fields(path: Path, kind: str) -> dict:
    """config.json as checked data: an object whose fields are those of the policy type's LeRobot
    config class, each scalar of its default's type (a whole number at most `MAX_INT`), the
    features as `check_features` wants them. Returns the object without ``type``."""
    file = path / "config.json"
    raw = _read_json(file)
    cls = _policy_config_class(kind)
    fields = {f.name: f for f in dataclasses.fields(cls) if f.init}
    unknown = sorted(str(k) for k in raw if k != "type" and k not in fields)
    if unknown:
        raise CheckpointError(f"{file}: {unknown} {'is not a field' if len(unknown) == 1 else 'are not fields'} of "
                              f"LeRobot's {kind!r} policy config ({cls.__name__}); give the config.json "
                              "lerobot-train wrote for this LeRobot version")
    for name, value in raw.items():
        if name in ("input_features", "output_features"):
            check_features(file, name, value)
            continue
        if name == "type":
            continue
        default = fields[name].default
        if default is dataclasses.MISSING or default is None or not isinstance(default, bool | int | float | str):
            continue  # a field without a scalar default: LeRobot's parser checks it
        if value is None and _admits_none(cls, name):
            continue
        want = type(default)
        ok = (type(value) is bool if want is bool else type(value) is int if want is int
              else type(value) in (int, float) if want is float else type(value) is str)
        if not ok:
            article = "an" if want is int else "a"
            raise CheckpointError(f"{file}: {name!r} is {_short(value)}, not {article} {want.__name__} (LeRobot's "
                                  f"{kind!r} config has {default!r} there by default)")
        if type(value) is int and not abs(value) <= MAX_INT:
            raise CheckpointError(f"{file}: {name!r} is {value}, over the {MAX_INT} any size in a policy config may "
                                  "be here")
    return {k: v for k, v in raw.items() if k != "type"}


def parse_config(path: Path, kind: str, raw: dict):
    """The policy's LeRobot config from checked config.json data, by LeRobot's own parser
    (draccus, as `PreTrainedConfig.from_pretrained` parses the file) and the config's checks;
    what they refuse becomes a `CheckpointError`. ``pretrained_backbone_weights`` is set to None:
    the backbone's weights are in ``model.safetensors``, and torchvision would download them."""
    import draccus  # deferred: with LeRobot, as above

    cls = _policy_config_class(kind)
    try:
        with draccus.config_type("json"):
            cfg = draccus.decode(cls, copy.deepcopy(raw))
    except Exception as e:  # noqa: BLE001 - whatever draccus or the config's own checks raise: the file's fault
        raise CheckpointError(f"{path / 'config.json'}: LeRobot's {kind!r} config refuses it: "
                              f"{_one_line(e)}") from None
    if getattr(cfg, "pretrained_backbone_weights", None) is not None:
        cfg.pretrained_backbone_weights = None  # no download: model.safetensors holds the backbone
    return cfg


def _one_line(e: BaseException, n: int = 400) -> str:
    """`e` and what caused it (draccus wraps a config's own ValueError in a ParsingError that
    does not say it), as one line of at most `n` characters."""
    parts: list[str] = []
    seen: set[int] = set()
    cur: BaseException | None = e
    while cur is not None and id(cur) not in seen and len(parts) < 4:
        seen.add(id(cur))
        parts.append(f"{type(cur).__name__}: {' '.join(str(cur).split())}")
        cur = cur.__cause__ or cur.__context__
    text = " <- ".join(parts)
    return text if len(text) <= n else text[: n - 3] + "..."


def _safetensors_shapes(file: Path, what: str) -> dict[str, tuple[int, ...]]:
    """Tensor name -> shape in the header of the safetensors file `file` (nothing else is read)."""
    try:
        with safe_open(str(file), framework="pt") as f:
            return {k: tuple(f.get_slice(k).get_shape()) for k in f.keys()}  # noqa: SIM118 - safe_open is not iterable
    except Exception as e:  # noqa: BLE001 - whatever safetensors raises, the file is not weights
        raise CheckpointError(f"{file} is not a safetensors file ({_one_line(e)}); give {what}") from None


def _key_mismatch(expected: dict[str, tuple[int, ...]], got: dict[str, tuple[int, ...]],
                  aliases: dict[str, set[str]] | None = None) -> str:
    """What differs between the tensors a module has and a file's ("" if nothing): missing,
    unexpected and differently shaped names (at most 5 of each, with their counts). A name in
    `aliases` (a tensor shared under several names) is there when one of its names is."""
    aliases = aliases or {}
    missing = [k for k in expected if k not in got and not (aliases.get(k, set()) & set(got))]
    unexpected = [k for k in got if k not in expected]
    shapes = [f"{k} {list(got[k])} (the model's {list(expected[k])})" for k in expected
              if k in got and got[k] != expected[k]]
    parts = []
    for label, names in (("missing", missing), ("unexpected", unexpected), ("of another shape", shapes)):
        if names:
            more = f" and {len(names) - 5} more" if len(names) > 5 else ""
            parts.append(f"{len(names)} {label}: {', '.join(names[:5])}{more}")
    return "; ".join(parts)


def check_model_weights(path: Path, cfg) -> None:
    """The policy of `cfg` built on PyTorch's meta device (no memory is allocated, nothing is
    loaded), and its tensors compared with ``model.safetensors``'s header: the same names and
    shapes, or a `CheckpointError` naming the missing, unexpected and misshapen tensors."""
    import torch  # deferred: torch (~2 s), only to load a checkpoint
    from lerobot.policies.factory import get_policy_class  # deferred: LeRobot, as above

    weights = path / WEIGHTS
    got = _safetensors_shapes(weights, "the weights lerobot-train wrote")
    try:
        with torch.device("meta"):
            model = get_policy_class(cfg.type)(cfg)
    except Exception as e:  # noqa: BLE001 - a config LeRobot's model cannot be built from: the file's fault
        raise CheckpointError(f"{path / 'config.json'}: LeRobot cannot build a {cfg.type!r} policy from it: "
                              f"{_one_line(e)}") from None
    state = model.state_dict(keep_vars=True)
    by_tensor: dict[int, set[str]] = {}
    for k, v in state.items():
        by_tensor.setdefault(id(v), set()).add(k)
    expected = {k: tuple(v.shape) for k, v in state.items()}
    diff = _key_mismatch(expected, got, {k: by_tensor[id(v)] - {k} for k, v in state.items()})
    if diff:
        raise CheckpointError(f"{weights} does not fit the {cfg.type!r} policy of config.json ({diff}): the two files "
                              "are not from one training run; LeRobot's own loader would run such a policy with "
                              "random weights")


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


def _is_file(path: Path) -> bool:
    try:
        return path.is_file()
    except OSError:  # a name the file system refuses (too long, ...)
        return False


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
    raw = _read_json(file, PROCESSOR_LIMIT)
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
            if (not isinstance(state, str) or len(state) > MAX_NAME or Path(state).name != state
                    or state in ("", ".", "..") or "\\" in state or not state.endswith(".safetensors")):
                raise CheckpointError(f"{where}: state_file {_short(state)} must be a .safetensors file in the "
                                      f"checkpoint folder (a name of at most {MAX_NAME} characters, no path)")
            if not _is_file(path / state):
                raise CheckpointError(f"{where}: its state file {state} is missing from {path}")
            clean["state_file"] = state
        steps.append(clean)
    return {"name": str(raw.get("name", Path(filename).stem)), "steps": steps}


#: the statistics each LeRobot normalization mode reads (`lerobot.processor.normalize_processor`)
NORM_STATS = {"MEAN_STD": ("mean", "std"), "MIN_MAX": ("min", "max"), "QUANTILES": ("q01", "q99"),
              "QUANTILE10": ("q10", "q90")}


def _normalizer_state_mismatch(step, got: dict[str, tuple[int, ...]]) -> str:
    """For a LeRobot (un)normalizer step (its ``features`` and ``norm_map``): the statistics its
    features' modes need that the state file lacks or holds in another size ("" if none). Such a
    step leaves a feature with no statistics unnormalised, without a word; other tensors in the
    file (the dataset's other columns) are allowed, as lerobot-train writes them."""
    features, norm_map = getattr(step, "features", None), getattr(step, "norm_map", None)
    if not isinstance(features, dict) or not isinstance(norm_map, dict):
        return ""
    odd = [k for k in got if "." not in k]
    missing, sizes = [], []
    for key, ft in features.items():
        mode = norm_map.get(ft.type)
        for stat in NORM_STATS.get(getattr(mode, "value", str(mode)), ()):
            name = f"{key}.{stat}"
            if name not in got:
                missing.append(name)
            elif getattr(ft.type, "value", "") != "VISUAL" and math.prod(got[name]) != math.prod(ft.shape):
                sizes.append(f"{name} {list(got[name])} (the feature's {list(ft.shape)})")
    parts = [f"{len(v)} {label}: {', '.join(v[:5])}{f' and {len(v) - 5} more' if len(v) > 5 else ''}"
             for label, v in (("missing", missing), ("of another size", sizes), ("not named feature.stat", odd)) if v]
    return "; ".join(parts)


def build_pipeline(path: Path, config: dict, overrides: dict, to_transition, to_output):
    """A `PolicyProcessorPipeline` from a checked config (`check_processor_config`), with each
    stateful step's tensors from its safetensors file, as LeRobot's `from_pretrained` loads them."""
    # deferred: LeRobot (~8 s) and torch (safetensors.torch), only to load a checkpoint
    from lerobot.processor import PolicyProcessorPipeline
    from safetensors.torch import load_file

    names = {s["registry_name"] for s in config["steps"]}
    file = path / f"{config['name']}.json"
    try:
        pipe = PolicyProcessorPipeline.from_config(config, overrides={k: v for k, v in overrides.items() if k in names},
                                                   to_transition=to_transition, to_output=to_output)
    except Exception as e:  # noqa: BLE001 - a step's config its class refuses: the file's fault
        raise CheckpointError(f"{file}: a step's config is refused by its LeRobot class: {_one_line(e)}") from None
    for k, (step, entry) in enumerate(zip(pipe.steps, config["steps"], strict=True)):
        if "state_file" not in entry or not hasattr(step, "load_state_dict"):
            continue
        state_file = path / entry["state_file"]
        where = f"{file}: step {k} ({entry['registry_name']!r}): its state file {state_file}"
        got = _safetensors_shapes(state_file, "the state file lerobot-train wrote")
        diff = _normalizer_state_mismatch(step, got)
        if diff:
            raise CheckpointError(f"{where} does not fit the step ({diff})")
        try:
            step.load_state_dict(load_file(str(state_file)))
        except Exception as e:  # noqa: BLE001 - tensors the step refuses: the file's fault
            raise CheckpointError(f"{where} is refused by the step: {_one_line(e)}") from None
    return pipe


@contextlib.contextmanager
def _offline():
    """Hugging Face Hub offline for the duration (``HF_HUB_OFFLINE``, which huggingface_hub reads
    from its `constants` at each download): a checkpoint is loaded from its folder only."""
    import huggingface_hub.constants as hub  # deferred: with LeRobot, as above

    before, env = hub.HF_HUB_OFFLINE, os.environ.get("HF_HUB_OFFLINE")
    hub.HF_HUB_OFFLINE = True
    os.environ["HF_HUB_OFFLINE"] = "1"
    try:
        yield
    finally:
        hub.HF_HUB_OFFLINE = before
        if env is None:
            os.environ.pop("HF_HUB_OFFLINE", None)
        else:
            os.environ["HF_HUB_OFFLINE"] = env


#: the card beside a checkpoint's files (written by hand or by a script of policies/): how it was
#: trained and evaluated, in words and figures
CARD = "roboscope.json"


def recorded_episode_time(path: Path) -> float | None:
    """The episode time (s) a checkpoint's figures were evaluated at, as its card (`CARD`,
    ``evaluation.episode_time_s``) records it; None where the folder has no card or the card none.
    Read as data (`read_json`, size-limited). The card may name its task and observation settings;
    of it only this task setting is read here, never the backend, the rig or the safety settings. A
    value that is not a positive finite number of seconds is a `CheckpointError` naming the file."""
    card = Path(path) / CARD
    if not card.exists():
        return None
    data = read_json(card, error=CheckpointError)
    ev = data.get("evaluation") if isinstance(data, dict) else None
    value = ev.get("episode_time_s") if isinstance(ev, dict) else None
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value) or value <= 0:
        raise CheckpointError(f"{card}: evaluation.episode_time_s is {_short(value)}, not a positive number of "
                              "seconds; correct the card, or give --episode-time")
    return float(value)


#: the distributions whose versions make a checkpoint (`library_versions`)
MADE_BY = ("roboscope-gym", "torch", "lerobot", "stable-baselines3", "mujoco", "numpy", "gymnasium")


def library_versions() -> dict[str, str | None]:
    """The installed versions of the libraries that make and run a checkpoint (`MADE_BY`; None for
    one not installed), read from the installed distributions' metadata (nothing is imported): a
    new checkpoint records them, so a figure can be reproduced with the same versions."""
    out: dict[str, str | None] = {}
    for name in MADE_BY:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def load_checkpoint(path, device: str = "cpu") -> Checkpoint:
    """The policy and its pre- and post-processors from a LeRobot checkpoint folder, after the
    checks of this module; raises `CheckpointError` (a `ValueError`) for a folder that fails one."""
    path = Path(path)
    if not (path / "config.json").is_file():
        raise CheckpointError(f"{path} is not a LeRobot policy checkpoint (no config.json); give the pretrained_model "
                              "folder lerobot-train wrote (.../checkpoints/<step>/pretrained_model)")
    kind = check_policy_config(path)
    check_weights(path)
    raw = check_config_fields(path, kind)
    _register_lerobot_steps(kind)
    allowed = allowed_steps()
    pre_cfg, post_cfg = (check_processor_config(path, f, allowed) for f in PROCESSOR_FILES)

    # deferred: LeRobot and its policies (~13 s), after the folder has passed the checks
    from lerobot.policies.factory import _reconnect_relative_absolute_steps, get_policy_class
    from lerobot.processor.converters import (
        batch_to_transition,
        policy_action_to_transition,
        transition_to_batch,
        transition_to_policy_action,
    )

    cfg = parse_config(path, kind, raw)
    cfg.device = device
    cfg.pretrained_path = path
    check_model_weights(path, cfg)
    # LeRobot prints "Loading weights from local directory" (stdout: a results pipe's) as it loads
    with _offline(), contextlib.redirect_stdout(io.StringIO()):
        try:  # strict: every tensor, checked above; local files only: nothing is downloaded
            policy = get_policy_class(cfg.type).from_pretrained(path, config=cfg, strict=True, local_files_only=True)
        except Exception as e:  # noqa: BLE001 - whatever LeRobot or safetensors raises here: the folder's fault
            raise CheckpointError(f"{path / WEIGHTS}: LeRobot cannot load the {cfg.type!r} policy from it: "
                                  f"{_one_line(e)}") from None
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
