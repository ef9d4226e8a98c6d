"""`roboscope rig ...`: the rig file and the three set-up procedures as guided commands.

    roboscope rig init rig.toml                       a commented rig file (the twin's geometry)
    roboscope rig check rig.toml                      validate it and show what it says
    roboscope rig tcp rig.toml --arm left             4-point TCP calibration    -> arms.left.tcp
    roboscope rig port rig.toml --arm left            the port's pivot           -> arms.left.port
    roboscope rig payload rig.toml --arm left --estimate   (or --mass M --cog X Y Z)
                                                      -> arms.left.payload_mass, payload_cog

`--backend`: by default the arm the rig file's `robot.interface` names (the real UR3 over ur_rtde
for "ur_rtde"); `--backend sim` practises on the twin (a simulated operator moves the arm, and the
results are the twin's: practise on a copy of the rig file, `--dry-run` writes nothing). A result
is written (`Rig.update`: comments kept, the previous file as <name>.bak) only when it passes its
checks; a refusal exits with status 1 and a message that says why and what to do. The twin is
never the default: a calibration must not come from the simulation by accident.
"""

from __future__ import annotations

import math
import shutil
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.table import Table

from roboscope_gym.config import ARM_NAMES, DEFAULT
from roboscope_gym.rig.file import Rig, RigError, load_rig, template
from roboscope_gym.rig.procedures import (
    PAYLOAD_MAX_FORCE_RMS,
    PAYLOAD_MAX_TORQUE_RMS,
    PORT_MAX_SPREAD,
    TCP_MAX_RESIDUAL,
    TCP_MIN_CONDITION,
    Aborted,
    Action,
    Refused,
    RigArm,
    RigArmError,
    SimGuide,
    SimNoise,
    SimOperatorError,
    SimRigArm,
    calibrate_tcp,
    connect_arm,
    connect_ur,
    estimate_payload,
    format_payload,
    format_pivot,
    format_tcp,
    register_port,
    set_payload,
    validate_payload,
)

app = typer.Typer(
    help="The trainer's rig file (arms, TCPs, ports, payloads) and its set-up procedures, on the real arms "
    "or practised on the twin: `init` a template, `check` one, calibrate the TCP (`tcp`, the 4-point method), "
    "register a port's pivot (`port`), set or estimate the payload (`payload`).",
    no_args_is_help=True,
)

BACKENDS = ("ur", "sim")
RigFile = Annotated[Path, typer.Argument(help="The rig file (TOML), e.g. rig.toml.")]
Arm = Annotated[str, typer.Option("--arm", "-a", help="Which arm: left or right.")]
#: not the shared --backend: here the default is the rig file's, and the twin is only for practice
RigBackend = Annotated[str | None, typer.Option(
    "--backend", "-b", help="ur: the real arm at the rig's arms.<arm>.ip (ur_rtde); sim: practise on the twin (a "
    "simulated operator moves the arm; the numbers are the twin's). Default: what the rig file's robot.interface says "
    "(ur_rtde: the real arm).")]
SimSeed = Annotated[int, typer.Option("--seed", help="--backend sim: the simulated operator's and sensor's seed.")]
SimTcp = Annotated[tuple[float, float, float], typer.Option(  # None when not given
    "--sim-tcp", help="--backend sim: the twin's true tool tip, X Y Z m from the flange (default: the twin's forceps, "
    "0 0 0.295).")]
SimNoiseMm = Annotated[float, typer.Option("--sim-noise-mm", min=0.0, help="--backend sim: each touch's error, mm per "
                                         "axis (Gaussian).")]
DryRun = Annotated[bool, typer.Option(
    "--dry-run", help="Run the procedure and show the result; write nothing and send no result to the controller (an "
    "estimate still zeroes the payload while it runs, then puts the rig file's back).")]


def _fail(text: str, code: int = 1):
    typer.secho(f"error: {text}", fg="red", err=True)
    raise typer.Exit(code)


@contextmanager
def _errors():
    """What a user can act on: the message in red on stderr, exit status 1, no traceback."""
    try:
        yield
    except (RigError, RigArmError, SimOperatorError, NotImplementedError) as e:
        _fail(str(e))
    except OSError as e:
        _fail(f"{e.strerror}: {e.filename}" if e.strerror and e.filename else str(e))


def _arm_name(arm: str) -> str:
    if arm not in ARM_NAMES:
        raise typer.BadParameter(f"{arm!r} is not an arm: choose one of {list(ARM_NAMES)}", param_hint="--arm")
    return arm


def _backend(backend: str | None) -> str | None:
    if backend is not None and backend not in BACKENDS:
        raise typer.BadParameter(f"{backend!r}: choose ur (the real arm) or sim (the twin)", param_hint="--backend")
    return backend


def _load(path: Path) -> Rig:
    with _errors():
        return load_rig(path)


class TerminalGuide:
    """The real arm's guide: each step on the terminal, Enter when done, q to abort."""

    PROMPTS = {"touch": "Press Enter when the tip touches the point, q to abort",
               "pivot": "Press Enter when the tip is at the pivot, q to abort",
               "orient": "Press Enter when the wrist is there, q to abort",
               "let_go": "Press Enter when your hands are off, q to abort"}

    def step(self, text: str, action: Action | None = None) -> None:
        typer.echo(text)
        prompt = self.PROMPTS.get(action.kind if action else "", "Press Enter when done, q to abort")
        try:
            answer = typer.prompt(prompt, default="", show_default=False, prompt_suffix=": ")
        except typer.Abort:  # end of input, Ctrl-C
            raise Aborted() from None
        if answer.strip().lower() in ("q", "quit", "abort"):
            raise Aborted()

    def info(self, text: str) -> None:
        typer.echo(text)

    def result(self, text: str) -> None:
        typer.secho(text, bold=True)


def _sim_config(rig: Rig):
    """The twin with the rig's arm bases (its tool and box stay the twin's own: the sim's truth)."""
    return replace(DEFAULT, mounts=rig.config().mounts)


@contextmanager
def _session(rig: Rig, arm: str, backend: str | None, seed: int = 0, sim_tcp=None, sim_noise_mm: float = 0.2):
    """(the arm, its guide), closed at the end."""
    with _errors():
        if backend == "sim":
            typer.secho("simulation: a simulated operator moves the twin's arm; the results are the twin's, not your "
                        "trainer's", fg="yellow")
            a: RigArm = SimRigArm(arm, _sim_config(rig), true_tcp=sim_tcp, seed=seed,
                                  noise=SimNoise(touch=sim_noise_mm / 1e3))
            guide = SimGuide(a.operator, echo=typer.echo)
        elif backend == "ur":
            a = connect_ur(rig.arm(arm).ip, arm)
            guide = TerminalGuide()
        else:
            a = connect_arm(rig, arm)
            guide = TerminalGuide()
    try:
        with _errors():
            try:
                yield a, guide
            except Aborted:
                _fail("aborted: nothing was written")
            except Refused as e:
                _fail(f"refused: {e} (nothing was written)")
    finally:
        with _errors():
            a.close()


def _mm(v) -> str:
    return "[" + ", ".join(f"{1e3 * x:.2f}" for x in v) + "] mm"


def _write(rig: Rig, arm: str, values: dict, dry_run: bool) -> None:
    keys = ", ".join(f"arms.{arm}.{k}" for k in values)
    if dry_run:
        typer.echo(f"dry run: {keys} not written")
        return
    with _errors():
        try:
            rig.update({f"arms.{arm}": values})
        except RigError as e:
            _fail(f"{e} (the rig file was not changed)")
    typer.echo(f"wrote {keys} to {rig.path} (the previous file: {rig.path.name}.bak)")


@app.command("init")
def init_cmd(
    path: RigFile,
    standin: Annotated[bool, typer.Option("--standin", help="A rig whose arms the MuJoCo stand-in plays "
                                          "(robot.interface = \"standin\").")] = False,
    force: Annotated[bool, typer.Option("--force", help="Overwrite an existing file (kept as <name>.bak).")] = False,
) -> None:
    """Write a commented rig file with the twin's own geometry; then set the arms' IPs and bases."""
    if path.exists() and not force:
        _fail(f"{path} exists: give another path, or --force to overwrite it (the old file is kept as {path.name}.bak)")
    with _errors():
        if path.exists():
            shutil.copyfile(path, path.with_name(path.name + ".bak"))
        path.write_text(template("standin" if standin else "ur_rtde"))
        load_rig(path)
    typer.echo(f"wrote {path}: set each arm's ip and base_pos, then `roboscope rig check {path}`, `roboscope rig tcp`, "
               "`roboscope rig port` and `roboscope rig payload`")


@app.command("check")
def check_cmd(path: RigFile) -> None:
    """Validate a rig file and show what it says (exit status 1 and the problem if it is not valid)."""
    rig = _load(path)
    r = rig.robot
    console = Console()
    console.print(f"[bold]{path}[/]: valid. robot: {r.interface}, {r.rate_hz:g} Hz, lookahead {r.lookahead_time:g} s, "
                  f"gain {r.gain:g}, watchdog {r.watchdog_hz:g} Hz")
    t = Table(show_header=True, header_style="bold")
    t.add_column("")
    for a in rig.arms:
        t.add_column(a.name)
    rows = [
        ("ip", lambda a: a.ip),
        ("base (m, deg)", lambda a: f"{list(a.base_pos)}, {math.degrees(a.base_yaw):.1f}"),
        ("tcp (mm)", lambda a: ", ".join(f"{1e3 * x:.2f}" for x in a.tcp)),
        ("port (mm, world)", lambda a: ", ".join(f"{1e3 * x:.2f}" for x in a.port)),
        ("payload (g)", lambda a: f"{1e3 * a.payload_mass:.1f}"),
        ("cog (mm)", lambda a: ", ".join(f"{1e3 * x:.1f}" for x in a.payload_cog)),
        ("jaw", lambda a: str(rig.jaws.get(a.name, {}).get("driver", "none"))),
    ]
    for label, fn in rows:
        t.add_row(label, *(fn(a) for a in rig.arms))
    console.print(t)
    if rig.standin is not None:
        s = rig.standin
        console.print(f"stand-in: clock {s.clock}, latency {s.latency_s:g} s, jitter {s.jitter_s:g} s, {len(s.faults)} fault(s)")


@app.command("tcp")
def tcp_cmd(
    path: RigFile,
    arm: Arm,
    backend: RigBackend = None,
    points: Annotated[int, typer.Option("--points", "-n", min=4, help="Touches of the point (4 or more).")] = 4,
    max_residual_mm: Annotated[float, typer.Option(
        "--max-residual-mm", min=0.0, help="Refuse when a touch lies farther than this from the fitted point "
        "(mm).")] = 1e3 * TCP_MAX_RESIDUAL,
    min_condition_deg: Annotated[float, typer.Option(
        "--min-condition-deg", min=0.0, help="Refuse when the touches' orientations differ by less than this "
        "(deg).")] = round(math.degrees(TCP_MIN_CONDITION), 1),
    seed: SimSeed = 0,
    sim_tcp: SimTcp = None,
    sim_noise_mm: SimNoiseMm = 0.2,
    dry_run: DryRun = False,
) -> None:
    """Calibrate the TCP (4-point method). Writes arms.<arm>.tcp.

    In freedrive, touch one fixed point with the tool tip from 4 or more orientations; the TCP is their
    least-squares solution, refused when the touches disagree or were made from too alike angles."""
    arm, backend = _arm_name(arm), _backend(backend)
    rig = _load(path)
    with _session(rig, arm, backend, seed, sim_tcp, sim_noise_mm) as (a, guide):
        try:
            res = calibrate_tcp(a, guide, n=points, max_residual=max_residual_mm / 1e3,
                                min_condition=math.radians(min_condition_deg), apply=not dry_run)
        except Refused as e:
            if e.result is not None:
                guide.result(format_tcp(e.result))
            raise
    guide.result(format_tcp(res))
    old = np.array(rig.arm(arm).tcp)
    typer.echo(f"was {_mm(old)}: changed by {1e3 * np.linalg.norm(res.tcp - old):.2f} mm")
    _write(rig, arm, {"tcp": res.tcp}, dry_run)


@app.command("port")
def port_cmd(
    path: RigFile,
    arm: Arm,
    backend: RigBackend = None,
    touches: Annotated[int, typer.Option("--touches", "-n", min=1, help="Times the tip is brought to the pivot.")] = 3,
    max_spread_mm: Annotated[float, typer.Option(
        "--max-spread-mm", min=0.0, help="Refuse when a touch lies farther than this from the touches' mean "
        "(mm).")] = 1e3 * PORT_MAX_SPREAD,
    seed: SimSeed = 0,
    sim_tcp: SimTcp = None,
    sim_noise_mm: SimNoiseMm = 0.2,
    dry_run: DryRun = False,
) -> None:
    """Register the port's pivot. Writes arms.<arm>.port.

    In freedrive, the calibrated tip (arms.<arm>.tcp) at the centre of the port's ring a few times; their mean
    in the world frame (through arms.<arm>.base_pos and base_yaw), refused when they spread too far."""
    arm, backend = _arm_name(arm), _backend(backend)
    rig = _load(path)
    a_rig = rig.arm(arm)
    with _session(rig, arm, backend, seed, sim_tcp, sim_noise_mm) as (a, guide):
        try:
            res = register_port(a, guide, a_rig.tcp, a_rig.base_pos, a_rig.base_yaw, n=touches,
                                max_spread=max_spread_mm / 1e3)
        except Refused as e:
            if e.result is not None:
                guide.result(format_pivot(e.result))
            raise
    guide.result(format_pivot(res))
    shift = 1e3 * np.linalg.norm(res.point - np.array(a_rig.port))
    typer.echo(f"was {_mm(a_rig.port)}: moved by {shift:.2f} mm")
    if shift > 10.0:
        typer.secho(f"warning: {shift:.0f} mm from the file's port: check arms.{arm}.base_pos and base_yaw", fg="yellow")
    _write(rig, arm, {"port": res.point}, dry_run)


@app.command("payload")
def payload_cmd(
    path: RigFile,
    arm: Arm,
    backend: RigBackend = None,
    mass: Annotated[float | None, typer.Option("--mass", help="The end effector's mass (kg), with --cog.")] = None,
    cog: Annotated[tuple[float, float, float], typer.Option(  # None when not given
        "--cog", help="Its centre of gravity, X Y Z m from the flange (flange frame).")] = None,
    estimate: Annotated[bool, typer.Option(
        "--estimate", help="Estimate mass and cog from the wrist's wrench, the arm held still in several orientations "
        "(the payload set to zero meanwhile).")] = False,
    orientations: Annotated[int, typer.Option("--orientations", "-n", min=3, help="--estimate: wrist "
                                              "orientations.")] = 6,
    max_force_rms: Annotated[float, typer.Option("--max-force-rms", min=0.0, help="--estimate: refuse above this force "
                                                 "residual (N).")] = PAYLOAD_MAX_FORCE_RMS,
    max_torque_rms: Annotated[float, typer.Option("--max-torque-rms", min=0.0, help="--estimate: refuse above this "
                                                  "torque residual (N m).")] = PAYLOAD_MAX_TORQUE_RMS,
    seed: SimSeed = 0,
    dry_run: DryRun = False,
) -> None:
    """Set or estimate the payload. Writes arms.<arm>.payload_mass and payload_cog.

    The end effector's mass and cog, given (--mass and --cog) or estimated from the wrist's wrench
    (--estimate), sent to the controller (setPayload) and written to the rig file."""
    arm, backend = _arm_name(arm), _backend(backend)
    given = mass is not None or cog is not None
    if given == estimate:
        raise typer.BadParameter("give either --mass M --cog X Y Z or --estimate", param_hint="--mass/--estimate")
    if given:
        if mass is None or cog is None:
            raise typer.BadParameter("--mass and --cog go together: --mass M --cog X Y Z", param_hint="--mass/--cog")
        try:
            validate_payload(mass, cog)
        except ValueError as e:
            raise typer.BadParameter(str(e), param_hint="--mass/--cog") from None
    rig = _load(path)
    a_rig = rig.arm(arm)
    with _session(rig, arm, backend, seed) as (a, guide):
        if given:
            if not dry_run:
                set_payload(a, mass, cog)
            m, c = float(mass), np.array(cog, dtype=float)
            guide.result(f"payload = {1e3 * m:.1f} g, cog = {_mm(c)} (given)")
        else:
            try:
                res = estimate_payload(a, guide, a_rig.tcp, n=orientations, restore=(a_rig.payload_mass, a_rig.payload_cog),
                                       max_force_rms=max_force_rms, max_torque_rms=max_torque_rms, apply=not dry_run)
            except Refused as e:
                if e.result is not None:
                    guide.result(format_payload(e.result))
                raise
            guide.result(format_payload(res))
            m, c = res.mass, res.cog
    typer.echo(f"was {1e3 * a_rig.payload_mass:.1f} g, cog {_mm(a_rig.payload_cog)}")
    _write(rig, arm, {"payload_mass": m, "payload_cog": c}, dry_run)
