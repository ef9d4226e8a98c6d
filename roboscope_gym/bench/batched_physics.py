"""Physics only, batched: PegTransfer's MuJoCo model stepped as many worlds at once by MuJoCo Warp.

The first prototype of docs/gpu_batched_envs.md. It takes the env's own model (the twin with the
task's pegs and objects, built by `gym.make`), at a reset state with the servos holding it, and
steps `nworld` copies with `mujoco_warp.step` on a Warp device (``cuda`` where a GPU is, ``cpu``
elsewhere: Warp's CPU back end, a correctness path, not a fast one). Beside it, in the same run,
MuJoCo's own `mj_step` on one world and one core. It also checks that Warp's float32 physics stays
with MuJoCo's float64 one from the same state (the largest qpos difference after `check_steps`).

Physics only: no controller, no guard, no rendering (those are what the note says must become
batched array code first). MuJoCo Warp is not a dependency of the package: install it to run this
(``uv sync --extra mjwarp``); nothing else imports this module.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import TYPE_CHECKING, cast

import gymnasium as gym
import numpy as np
from rich.console import Console

import roboscope_gym  # noqa: F401 (registers the environments)
from roboscope_gym.bench.provenance import stamp
from roboscope_gym.serialize import write_json

if TYPE_CHECKING:
    from roboscope_gym.envs.base import RoboScopeEnv


class MissingMujocoWarp(RuntimeError):
    pass


def _warp():
    try:
        # deferred: MuJoCo Warp and Warp are optional (the mjwarp extra): a missing one is a clear error
        import mujoco_warp as mjw
        import warp as wp
    except ImportError as e:
        raise MissingMujocoWarp(
            f"MuJoCo Warp is not installed ({e}): `uv sync --extra mjwarp` (or `pip install mujoco-warp`) and run "
            "again; a GPU is not needed to run it (--device cpu), only to run it fast") from e
    return mjw, wp


def peg_transfer_model(seed: int = 0):
    """(model, data): PegTransfer-v1's MuJoCo model and its data at the reset of `seed`."""
    import mujoco  # deferred: MuJoCo (~0.2 s); `roboscope --help` imports this module and needs none

    env = gym.make("RoboScope/PegTransfer-v1")
    env.reset(seed=seed)
    u = cast("RoboScopeEnv", env.unwrapped)
    m = u.model
    d = mujoco.MjData(m)
    mujoco.mj_copyData(d, m, u.data)
    env.close()
    return m, d


def run(out_dir: Path, worlds: list[int], device: str = "cpu", steps: int = 20, check_steps: int = 250,
        console=None) -> dict:
    """Time `steps` batched steps for each world count in `worlds` on Warp `device`; print, and
    write ``mjwarp_bench.json`` under `out_dir`."""
    import mujoco  # deferred: MuJoCo (~0.2 s), as in peg_transfer_model

    console = console or Console()
    if not worlds or any(int(n) < 1 for n in worlds):
        raise ValueError(f"worlds must be positive world counts, got {worlds!r}")
    mjw, wp = _warp()
    wp.config.quiet = True
    try:
        wp.set_device(device)
    except Exception as e:  # Warp raises its own error types for an unknown or absent device
        raise ValueError(f"Warp has no device {device!r} here ({e}); use --device cpu, or cuda where a GPU is") from e
    m, d = peg_transfer_model()
    ref = mujoco.MjData(m)
    mujoco.mj_copyData(ref, m, d)
    n_cpu = 500
    t0 = time.perf_counter()
    for _ in range(n_cpu):
        mujoco.mj_step(m, ref)
    cpu_ms = 1e3 * (time.perf_counter() - t0) / n_cpu
    with console.status("MuJoCo Warp: loading the model (the first step compiles its kernels: a minute on the CPU)"):
        mw = mjw.put_model(m)
    rows = []
    for n in worlds:
        n = int(n)
        dw = mjw.put_data(m, d, nworld=n, nconmax=64 * n, njmax=256 * n)
        with console.status(f"MuJoCo Warp, {n} worlds on {device}: first step"):
            t0 = time.perf_counter()
            mjw.step(mw, dw)
            wp.synchronize()
            first = time.perf_counter() - t0
        t0 = time.perf_counter()
        for _ in range(steps):
            mjw.step(mw, dw)
        wp.synchronize()
        dt = (time.perf_counter() - t0) / steps
        rows.append({"nworld": n, "first_step_s": first, "ms_per_batched_step": 1e3 * dt, "world_steps_per_s": n / dt})
        console.print(f"{n:6d} worlds on {device}: {1e3 * dt:8.2f} ms a batched step = {n / dt:9.0f} world-steps/s "
                      f"(first step {first:.1f} s)")
    # agreement: the same start, `check_steps` steps, float32 (Warp) against float64 (MuJoCo)
    a = mujoco.MjData(m)
    mujoco.mj_copyData(a, m, d)
    dw = mjw.put_data(m, d, nworld=2, nconmax=128, njmax=512)
    for _ in range(check_steps):
        mjw.step(mw, dw)
        mujoco.mj_step(m, a)
    wp.synchronize()
    q = dw.qpos.numpy()
    diff = float(np.abs(q - a.qpos).max())
    console.print(f"MuJoCo mj_step, 1 world, 1 core: {cpu_ms:.4f} ms a step = {1e3 / cpu_ms:.0f} steps/s; after "
                  f"{check_steps} steps from one state Warp's qpos is within {diff:.2g} of MuJoCo's")
    result = {"device": device, "warp_version": wp.__version__, "mujoco_version": mujoco.__version__,
              "model": {"nq": m.nq, "nv": m.nv, "ngeom": m.ngeom, "timestep": m.opt.timestep},
              "batched": rows, "cpu_mj_step_ms": cpu_ms, "check_steps": check_steps, "max_qpos_diff": diff}
    out_dir.mkdir(parents=True, exist_ok=True)
    write_json(out_dir / "mjwarp_bench.json", stamp(result))
    console.print(f"wrote {out_dir / 'mjwarp_bench.json'}")
    return result
