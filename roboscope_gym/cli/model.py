"""`roboscope model ...`: the digital twin's model: export, render, reachability."""

# heavy imports (MuJoCo, Pinocchio, matplotlib) inside the commands: `roboscope --help` stays fast

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from roboscope_gym.cli.options import UserError, out_dir, user_errors

app = typer.Typer(help="The digital twin's model: export, render, reachability.", no_args_is_help=True)


@app.command("export")
def export_cmd(
    out: Annotated[Path, typer.Option("--out", "-o", help="Folder to write into.")] = Path("results/model"),
) -> None:
    """Write the scene MJCF (with tuned servos) and the single-arm MJCF that Pinocchio reads."""
    from roboscope_gym.model import mjcf, scene

    with user_errors(OSError):
        out_dir(out)
        (out / "roboscope_scene.xml").write_text(scene.scene_xml_with_gains())
        (out / "ur3_forceps.xml").write_text(mjcf.arm_xml())
    typer.echo(f"wrote {out / 'roboscope_scene.xml'} and {out / 'ur3_forceps.xml'}")


@app.command("render")
def render_cmd(
    out: Annotated[Path, typer.Option("--out", "-o", help="PNG to write.")] = Path("results/twin.png"),
    width: Annotated[int, typer.Option(min=64, max=1280, help="Width of each camera's image (px).")] = 480,
    height: Annotated[int, typer.Option(min=48, max=960, help="Height of each camera's image (px).")] = 360,
) -> None:
    """Render every camera of the twin at home into one PNG (headless: MUJOCO_GL=egl): the images
    at --width x --height px each, as the environment renders them, in a grid of three columns
    with each camera's name above its image."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import mujoco

    from roboscope_gym.model.cameras import CAMERAS, make_renderer, render_cameras
    from roboscope_gym.model.scene import build_model, reset_home

    with user_errors():  # where the PNG goes, before the rendering
        if out.is_dir():
            raise UserError(f"--out {out} is a folder: give the PNG file to write (e.g. {out / 'twin.png'})")
        out_dir(out.parent, "--out's folder")
    m = build_model()
    d = mujoco.MjData(m)
    reset_home(m, d)
    renderer = make_renderer(m, height, width)
    try:
        images = render_cameras(renderer, m, mujoco.MjData(m), (d.qpos, d.mocap_pos, d.mocap_quat), CAMERAS)
    finally:
        renderer.close()
    cols = min(3, len(images))
    rows = -(-len(images) // cols)
    dpi, title = 100, 28  # px of the title band above each image
    fig = plt.figure(figsize=(cols * width / dpi, rows * (height + title) / dpi), dpi=dpi)
    W, H = cols * width, rows * (height + title)
    for k, (cam, img) in enumerate(images.items()):
        r, c = divmod(k, cols)
        # one axes per image, placed in pixels so that each image pixel is one PNG pixel
        ax = fig.add_axes((c * width / W, 1 - (r * (height + title) + title + height) / H, width / W, height / H))
        ax.imshow(img, interpolation="nearest", aspect="auto")
        ax.set_axis_off()
        fig.text((c + 0.5) * width / W, 1 - (r * (height + title) + title / 2) / H, cam, ha="center", va="center",
                 fontsize=12)
    fig.savefig(out, dpi=dpi)
    plt.close(fig)
    typer.echo(f"wrote {out} ({W} x {H} px: {len(images)} cameras at {width} x {height})")


@app.command("reach")
def reach_cmd() -> None:
    """How much of the box workspace each tool reaches through its port."""
    from roboscope_gym.model.placement import reach_map

    for arm in ("left", "right"):
        r = reach_map(arm)
        typer.echo(f"{arm}: {r.cone_fraction:.0%} of the workspace grid lies in the port's tilt cone; "
                   f"the arm reaches {r.coverage:.1%} of those ({int(r.reached.sum())}/{int(r.in_cone.sum())})")
