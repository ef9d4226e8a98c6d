"""The standard demonstration datasets (`roboscope datasets make`): a task's scripted expert recorded
the same way on every machine, with a dataset card.

A standard dataset is a function of its recipe (`Recipe`: the task and its arguments, the number
of episodes, the first seed, DART's noise, the cameras, the episode cut-off) and of the installed
versions: episode k is the expert on seed ``seed + k``, recorded as fast as the machine goes (the
simulation does not depend on the wall clock), and DART's noise is seeded with the episode's seed.
Two makes of the same recipe with the same versions write the same frames (`tests/test_datasets_make.py`
compares them value for value). Nothing is downloaded or pushed: LeRobot's hub is not used.

The card (``README.md``, LeRobot's own card template through `create_lerobot_dataset_card`, with
``meta/info.json`` in it) says what the dataset is, the recipe, the command that makes it again,
how many episodes succeeded, and the versions that made it; ``meta/roboscope_dataset.json`` holds the
same recipe for programs. The card carries no date, no path of the machine and nothing else
that would differ between two makes.
"""

from __future__ import annotations

import json
import shlex
from dataclasses import asdict, dataclass, field
from pathlib import Path

from roboscope_gym.dataset import durability

#: the recipe of a made dataset, for programs (the card says the same for people)
RECIPE_META = "meta/roboscope_dataset.json"

#: DART's noise (of the [-1, 1] command, on the tip rates) where it was measured to help imitation:
#: TargetTouch, ACT from 50 demonstrations at 0.3 on 50 held-out episodes 84 % against 72 % without
#: (policies/README.md, fourth sweep). The other tasks' experts are recorded without noise until
#: someone measures it: a noisy grasp or hand-off can fail where a noisy reach is corrected.
DEFAULT_DART = {"TargetTouch-v1": 0.3}


#: the system the simulation models (the card's "Paper" line)
PAPER = ("W. Shaker and M. S. Erden, Developing a Robotic Surgery Training System for Wide Accessibility and "
         "Research (Heriot-Watt University)")


@dataclass(frozen=True)
class Recipe:
    """What a standard dataset is made of (see the module docstring)."""

    task: str  # the Gymnasium id
    episodes: int
    seed: int = 0
    dart: float = 0.0
    cameras: tuple[str, ...] = ()
    task_kwargs: dict = field(default_factory=dict)
    episode_time_s: float | None = None  # None: the task's own cut-off

    def name(self) -> str:
        """The folder name under ``datasets/`` when none is given: task, DART, cameras, episodes."""
        stem = self.task.split("-v")[0].lower()
        parts = [stem, "expert"]
        if self.dart:
            parts.append(f"dart{self.dart:g}".replace(".", ""))
        if self.task_kwargs:
            parts.append("_".join(f"{k}{_short(v)}" for k, v in sorted(self.task_kwargs.items())))
        parts.append("_".join(self.cameras) if self.cameras else "state")
        if self.episode_time_s is not None:
            parts.append(f"cut{self.episode_time_s:g}s")
        parts.append(f"{self.episodes}ep")
        return "_".join(parts)

    def command(self, out: Path | None = None) -> str:
        """The `roboscope datasets make` command line that makes this recipe again."""
        args = ["uv", "run", "roboscope", "datasets", "make", self.task, "--episodes", str(self.episodes)]
        if self.seed:
            args += ["--seed", str(self.seed)]
        if self.dart != DEFAULT_DART.get(self.task, 0.0):
            args += ["--dart", f"{self.dart:g}"]
        for cam in self.cameras:
            args += ["--camera", cam]
        if self.task_kwargs:
            args += ["--task-kwargs", json.dumps(self.task_kwargs, sort_keys=True)]
        if self.episode_time_s is not None:
            args += ["--episode-time", f"{self.episode_time_s:g}"]
        if out is not None:
            args += ["--out", str(out)]
        return shlex.join(args)


def _short(v) -> str:
    return ("t" if v else "f") if isinstance(v, bool) else str(v).replace(".", "").replace(" ", "")


def make_dataset(recipe: Recipe, root: Path, on_episode=None) -> dict:
    """Record `recipe` into a new dataset at `root` and write its card. `on_episode(info)` after
    each saved episode (an `EpisodeInfo`). Returns ``{"root", "episodes", "successes", "frames"}``."""
    # deferred: the recorder pulls in MuJoCo, LeRobot and the env (~10 s) that `roboscope --help` does not need
    from roboscope_gym.dataset.writer import check_destination
    from roboscope_gym.recording.session import make_env, open_device, record_session
    from roboscope_gym.recording.settings import SessionConfig

    root = Path(root)
    check_destination(root)
    cfg = SessionConfig(task=recipe.task, root=root, episodes=recipe.episodes, device="expert",
                        cameras=recipe.cameras, seed=recipe.seed, realtime=False,
                        episode_time_s=recipe.episode_time_s, task_kwargs=dict(recipe.task_kwargs) or None)
    env = make_env(cfg)
    try:
        device = open_device("expert", env, dart_sigma=recipe.dart)
        summary = record_session(cfg, device, env=env, on_episode=on_episode)
    finally:
        env.close()
    infos = durability.read_episode_info(root)
    successes = sum(bool(i.get("success")) for i in infos)
    frames = sum(int(i.get("frames", 0)) for i in infos)
    durability.write_atomic(root / RECIPE_META, json.dumps(
        {"recipe": asdict(recipe), "command": recipe.command(), "successes": successes,
         "episodes": len(infos), "versions": versions()}, indent=2, sort_keys=True) + "\n")
    write_card(root, recipe, successes, len(infos))
    return {"root": str(root), "episodes": len(summary["episodes"]), "successes": successes, "frames": frames}


def versions() -> dict[str, str | None]:
    """The installed versions that make a dataset (those that make a checkpoint)."""
    # deferred: the checkpoint module reads LeRobot's config classes, which a recipe's name or command needs not
    from roboscope_gym.checkpoint import library_versions

    return library_versions()


def write_card(root: Path, recipe: Recipe, successes: int, episodes: int) -> None:
    """``README.md`` at `root`: LeRobot's dataset card with what this dataset is and how to make it."""
    # deferred: LeRobot (~9 s)
    from lerobot.datasets.dataset_metadata import LeRobotDatasetMetadata
    from lerobot.datasets.utils import create_lerobot_dataset_card

    meta = LeRobotDatasetMetadata(durability.default_repo_id(root), root=root)
    noise = (f"DART (Laskey et al. 2017): the expert's command executed with Gaussian noise of {recipe.dart:g} "
             "(of the [-1, 1] command) on each tool's tip rates, drawn every step from a generator seeded with the "
             "episode's seed, and recorded without it (the executed command is in `tick_commands`)"
             if recipe.dart else "none: the expert's command is executed and recorded as it is")
    seeds = f"{recipe.seed} to {recipe.seed + recipe.episodes - 1}"
    vers = ", ".join(f"{k} {v}" for k, v in versions().items() if v)
    text = "\n".join([
        (f"A standard demonstration dataset of roboscope-gym: the scripted expert of `{recipe.task}` "
        f"(simulated RoboScope trainer, two UR3 arms holding laparoscopic tools through the ports of a "
        f"training box, each tool pivoting about its port)."),
        "",
        (f"- **Episodes:** {episodes}, of which {successes} succeeded; episode k is the expert on seed "
        f"`{recipe.seed} + k` (seeds {seeds})."),
        f"- **Task arguments:** `{json.dumps(recipe.task_kwargs, sort_keys=True)}`.",
        "- **Cut-off:** " + (f"{recipe.episode_time_s:g} s per episode (shorter than the task's own)"
                              if recipe.episode_time_s is not None else "the task's own") + ".",
        f"- **Noise:** {noise}.",
        "- **Images:** " + (", ".join(recipe.cameras) if recipe.cameras else
                             "none (state only: `observation.state` and `observation.environment_state`)"),
        ("- **Actions:** the 10-number rate command (5 per tool: in/out, left/right, up/down, roll, grasp); "
        "`roboscope datasets convert-actions` writes the same episodes with absolute or delta tool targets."),
        f"- **Made by:** {vers}.",
        "",
        "Make it again (the same frames with the same versions):",
        "",
        "```bash",
        recipe.command(),
        "```",
    ])
    card = create_lerobot_dataset_card(tags=["roboscope-gym", "surgical-robotics", "laparoscopy"],
                                       dataset_info=meta.info, license="apache-2.0", dataset_description=text,
                                       paper=PAPER)
    durability.write_atomic(root / "README.md", str(card))
