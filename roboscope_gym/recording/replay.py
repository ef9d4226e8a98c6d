"""Replay a recorded episode through the same command path and measure how closely it reproduces
the recorded joints.

The episode's seed (``meta/roboscope_episodes.jsonl``) recreates the scene; each frame's
``tick_commands`` (every control tick's action, speed and watchdog flag) drive the runtime's `tick` as
the teleoperation loop did. The simulation is deterministic, so the joints should match to the
float32 resolution of ``observation.state`` (about 2e-7 rad at 3 rad).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from roboscope_gym.dataset.convert import converted_actions
from roboscope_gym.dataset.durability import episode_columns
from roboscope_gym.dataset.writer import RecordingError, read_episode_info, require_dataset
from roboscope_gym.envs.base import RoboScopeEnv
from roboscope_gym.rcm.action import ACTION_DIM
from roboscope_gym.teleop.loop import replay_ticks

#: the columns `load_episode` reads by default (what `replay_episode` needs)
REPLAY_COLUMNS = ("observation.state", "observation.environment_state", "tick_commands", "action", "next.success")


def load_episode(root: Path, episode: int, repo_id: str | None = None,
                 columns: tuple[str, ...] = REPLAY_COLUMNS) -> tuple[dict, dict]:
    """(columns, metadata) of one episode: ``observation.state`` (T, 14),
    ``observation.environment_state`` (T, the task's), ``tick_commands`` (T, ticks, 13; 12 in
    recordings from before per-tool speeds), ``action`` (T, 10), ``next.success`` (T,).
    Read from the episode's data file with pyarrow: no video is decoded, nothing is cached, and a
    folder that needs `recover` says so. (`repo_id` is not needed to read a local folder; it is
    accepted for the command line's sake.)"""
    root = require_dataset(Path(root), "; give the folder passed to --root when recording")
    cols = episode_columns(root, episode, columns)
    meta = next((i for i in read_episode_info(root) if i["episode_index"] == episode), None)
    if meta is None:
        raise RecordingError(f"episode {episode} of {root} has no entry in meta/roboscope_episodes.jsonl (its seed is "
                             "unknown); it cannot be replayed")
    return cols, meta


def replay_episode(root: Path, episode: int, repo_id: str | None = None, env=None) -> dict:
    """Replay episode `episode` of the dataset at `root`; returns the joint errors (rad) and the
    task state's errors (the task's objects and targets, its units: a scene rebuilt otherwise than
    it was recorded shows here even where the arms' joints agree)."""
    cols, meta = load_episode(root, episode, repo_id)
    # the scene as recorded: the task's options too
    env = env or RoboScopeEnv(meta["task"], control_rate_hz=meta["control_rate_hz"],
                              env_rate_hz=meta.get("env_rate_hz"),
                              task_kwargs=meta.get("task_kwargs"))
    if env.task_name != meta["task"]:
        raise RecordingError(f"episode {episode} is a {meta['task']} episode; the env given runs {env.task_name}")
    states, ticks, scene = cols["observation.state"], cols["tick_commands"], cols["observation.environment_state"]
    env.reset(seed=int(meta["seed"]))
    err, scene_err = np.zeros(len(states)), np.zeros(len(states))

    def compare(t: int) -> None:
        err[t] = np.abs(env.agent_pos().astype(np.float64) - states[t]).max()  # arms and jaws
        scene_err[t] = np.abs(env.environment_state().astype(np.float64) - scene[t]).max()

    compare(0)
    success = False
    for t in range(len(states)):
        _, _, _, _, info = replay_ticks(env, ticks[t])
        success = bool(info["is_success"])
        if t + 1 < len(states):
            compare(t + 1)
    return {
        "episode": episode, "frames": len(states), "seed": int(meta["seed"]), "task": meta["task"],
        "max_joint_error_rad": float(err.max()), "mean_joint_error_rad": float(err.mean()),
        "per_frame_error_rad": err, "max_state_error": float(scene_err.max()),
        "recorded_success": bool(meta["success"]), "replayed_success": success,
    }


def replay_in_mode(root: Path, episode: int, action_mode: str, delta_horizon: int = 1) -> dict:
    """Replay episode `episode` of the recording at `root` in an env of another action mode: each
    step's action is the recorded targets in that mode (`dataset.convert.converted_actions`, from
    ``tool.target`` and ``tool.next_target``: what `roboscope datasets convert-actions` writes),
    each tool's speed setting the step's first tick's (``tick_commands``). Returns the joint and task
    state errors against the recording, as `replay_episode` does. The recorded watchdog stops are
    not replayed (an absolute or delta action has none)."""
    cols, meta = load_episode(root, episode, columns=("observation.state", "observation.environment_state",
                                                      "tick_commands", "tool.target", "tool.next_target"))
    env = RoboScopeEnv(meta["task"], control_rate_hz=meta["control_rate_hz"], env_rate_hz=meta.get("env_rate_hz"),
                       task_kwargs=meta.get("task_kwargs"), action_mode=action_mode,
                       delta_horizon=delta_horizon if action_mode == "delta" else 0)
    actions = (converted_actions(cols["tool.target"], cols["tool.next_target"], action_mode, delta_horizon)
               if action_mode != "rate" else None)
    states, scene, ticks = cols["observation.state"], cols["observation.environment_state"], cols["tick_commands"]
    env.reset(seed=int(meta["seed"]))
    err, scene_err = np.zeros(len(states)), np.zeros(len(states))
    success = False
    for t in range(len(states)):
        err[t] = np.abs(env.agent_pos().astype(np.float64) - states[t]).max()
        scene_err[t] = np.abs(env.environment_state().astype(np.float64) - scene[t]).max()
        if actions is None:
            _, _, _, _, info = replay_ticks(env, ticks[t])
        else:
            env.runtime.set_speed((float(ticks[t][0, ACTION_DIM]), float(ticks[t][0, ACTION_DIM + 1])))
            _, _, _, _, info = env.step(actions[t])
        success = bool(info["is_success"])
    env.close()
    return {"episode": episode, "frames": len(states), "action_mode": action_mode, "seed": int(meta["seed"]),
            "max_joint_error_rad": float(err.max()), "mean_joint_error_rad": float(err.mean()),
            "per_frame_error_rad": err, "max_state_error": float(scene_err.max()),
            "recorded_success": bool(meta["success"]), "replayed_success": success}
