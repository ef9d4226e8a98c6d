"""The `roboscope` command line."""

from __future__ import annotations

import os
from pathlib import Path

import typer

app = typer.Typer(
    help="roboscope-gym: RCM control, safety guard and MuJoCo digital twin of the RoboScope trainer "
    "(two UR3 arms holding laparoscopic forceps through the ports of a training box).",
    no_args_is_help=True,
    pretty_exceptions_show_locals=False,
)
bench = typer.Typer(help="Benchmarks that print their figures and write them to a results folder.", no_args_is_help=True)
model = typer.Typer(help="The digital twin's model: export, render, reachability.", no_args_is_help=True)
app.add_typer(bench, name="bench")
app.add_typer(model, name="model")

OUT = typer.Option(Path("results"), "--out", "-o", help="Folder for the JSON results and plots.")


@bench.command("rcm")
def bench_rcm(
    out: Path = OUT,
    teleop_seconds: float = typer.Option(60.0, help="Length of the random teleoperation run (s)."),
    speed: float = typer.Option(0.01, help="Tool-tip speed along the cone and pyramid (m/s)."),
    quick: bool = typer.Option(False, help="A 10 s teleoperation run instead of 60 s, for a fast check."),
) -> None:
    """Reproduce the paper's Table II: tip tracking and RCM error on a truncated cone and pyramid,
    for both controllers, (a) from the commanded joints and (b) on the simulated robot."""
    from roboscope_gym.bench import rcm

    if quick:
        teleop_seconds = 10.0
    if not (0.0 < speed <= 0.05):
        raise typer.BadParameter(f"speed must be in (0, 0.05] m/s, got {speed}", param_hint="--speed")
    if teleop_seconds <= 0:
        raise typer.BadParameter("must be positive", param_hint="--teleop-seconds")
    rcm.run_all(out, teleop_seconds=teleop_seconds, speed=speed)


@bench.command("tick")
def bench_tick(
    out: Path = OUT,
    seconds: float = typer.Option(30.0, help="Seconds of teleoperation input to time (125 ticks per second)."),
) -> None:
    """Time one control tick for both arms (controller + safety guard) and its parts."""
    from roboscope_gym.bench import tick

    if seconds <= 0:
        raise typer.BadParameter("must be positive", param_hint="--seconds")
    tick.run_all(out, seconds=seconds)


@app.command("eval")
def eval_cmd(
    task: str = typer.Option(..., "--task", "-t", help="Task name (trajectory_tracking, target_touch, target_reach, ...)."),
    policy: str = typer.Option("expert", "--policy", "-p", help="Policy to run: 'expert' (the task's scripted oracle)."),
    episodes: int = typer.Option(10, "--episodes", "-n", min=1, help="Seeded episodes to run."),
    seed: int = typer.Option(0, help="Seed of the first episode."),
    out: Path = typer.Option(None, "--out", "-o", help="Folder for a JSON of every episode (optional)."),
) -> None:
    """Run a policy on a task and report success rate, mean time and the task's metrics."""
    from policies import evaluate

    try:
        evaluate.run(task, policy, episodes, seed, out)
    except ValueError as e:
        raise typer.BadParameter(str(e)) from None


@bench.command("env")
def bench_env(
    out: Path = OUT,
    steps: int = typer.Option(1500, min=100, help="Environment steps to time per configuration."),
) -> None:
    """Environment steps per second: state observations, the 240 x 320 endoscope, a 2-worker async
    vector env; and what a step is made of (physics, control, rendering, Python)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    from roboscope_gym.bench import env

    env.run_all(out, steps=steps)


@model.command("export")
def model_export(out: Path = typer.Option(Path("results/model"), "--out", "-o", help="Folder to write into.")) -> None:
    """Write the scene MJCF (with tuned servos) and the single-arm MJCF that Pinocchio reads."""
    from roboscope_gym.model import mjcf, scene

    out.mkdir(parents=True, exist_ok=True)
    (out / "roboscope_scene.xml").write_text(scene.scene_xml_with_gains())
    (out / "ur3_forceps.xml").write_text(mjcf.arm_xml())
    typer.echo(f"wrote {out / 'roboscope_scene.xml'} and {out / 'ur3_forceps.xml'}")


@model.command("render")
def model_render(
    out: Path = typer.Option(Path("results/twin.png"), "--out", "-o", help="PNG to write."),
    width: int = typer.Option(480, min=64, max=1280),
    height: int = typer.Option(360, min=48, max=960),
) -> None:
    """Render every camera of the twin at home into one PNG (headless: MUJOCO_GL=egl)."""
    os.environ.setdefault("MUJOCO_GL", "egl")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco

    from roboscope_gym.model.scene import build_model, reset_home

    m = build_model()
    d = mujoco.MjData(m)
    reset_home(m, d)
    names = [m.camera(i).name for i in range(m.ncam)]
    fig, axes = plt.subplots(1, len(names), figsize=(4 * len(names), 3.2))
    with mujoco.Renderer(m, height, width) as r:
        for ax, cam in zip(axes, names):
            r.update_scene(d, camera=cam)
            ax.imshow(r.render())
            ax.set_title(cam)
            ax.axis("off")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=100)
    typer.echo(f"wrote {out}")


@model.command("reach")
def model_reach() -> None:
    """How much of the box workspace each tool reaches through its port."""
    from roboscope_gym.model.placement import reach_map

    for arm in ("left", "right"):
        r = reach_map(arm)
        typer.echo(f"{arm}: {r.cone_fraction:.0%} of the workspace grid lies in the port's tilt cone; "
                   f"the arm reaches {r.coverage:.1%} of those ({int(r.reached.sum())}/{int(r.in_cone.sum())})")


def main() -> None:  # pragma: no cover
    app()
