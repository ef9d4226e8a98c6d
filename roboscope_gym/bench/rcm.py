"""Reproduce (and beat) the paper's Table II: tip tracking and RCM error on a truncated cone and a
truncated pyramid, for both controllers, measured two ways:

(a) kinematic: forward kinematics of the commanded joints (how the paper measured);
(b) simulated: MuJoCo's arm dynamics with the joint servos following the commands, the tip and the
    shaft read from MuJoCo's own sites after each control period.

Both tools trace their path at once (mirrored about the box's centre plane); the statistics cover
the path itself, not the approach from home. A random keyboard-like teleoperation sequence gives
the RCM error under human-like input (the paper: 0.02 mm max).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from roboscope_gym.bench.provenance import stamp
from roboscope_gym.config import ARM_NAMES, DEFAULT, RoboScopeConfig
from roboscope_gym.model.twin import Twin
from roboscope_gym.rcm import geometry as geo
from roboscope_gym.rcm.action import ACTION_DIM, TOOL_DOF
from roboscope_gym.rcm.controllers import DEFAULT_CONTROLLER, controller_names
from roboscope_gym.rcm.system import RCMSystem
from roboscope_gym.trajectories import PathSpec, trajectory

# matplotlib is imported where the plot is drawn: a run that writes no plot needs none

#: The paper's Table II (real robot, figures from joint kinematics), mm.
PAPER_TABLE_II = {
    "cone": {"tracking_max": 0.217108, "tracking_rmse": 0.087139, "rcm_max": 0.004, "rcm_rmse": 0.002},
    "pyramid": {"tracking_max": 0.207951, "tracking_rmse": 0.091318, "rcm_max": 0.005, "rcm_rmse": 0.002},
    "teleoperation": {"rcm_max": 0.02, "rcm_rmse": 0.01},
}
#: The default controller's targets, mm (ours): from the joint kinematics, tighter than the paper's Table II;
#: the simulated shaft (the twin's servos following the commands), within 0.2 mm of its port
TARGETS = {
    "kinematic": {"rcm_rmse": 0.0005, "rcm_max": 0.001, "tracking_rmse": 0.05, "tracking_max": 0.1},
    "sim": {"rcm_max": 0.2},
}
#: Path centres (bottom outline, world m) of the left tool; the right tool's is mirrored in x.
LEFT_CENTRE = np.array([-0.03, 0.0, 0.04])


@dataclass
class Errors:
    """Error statistics in mm over a run."""

    tracking_max: float | None
    tracking_rmse: float | None
    rcm_max: float
    rcm_rmse: float

    @staticmethod
    def of(rcm: np.ndarray, tracking: np.ndarray | None = None) -> Errors:
        def rmse(x):
            return float(np.sqrt(np.mean(np.square(x)))) * 1e3

        return Errors(
            tracking_max=None if tracking is None else float(tracking.max()) * 1e3,
            tracking_rmse=None if tracking is None else rmse(tracking),
            rcm_max=float(rcm.max()) * 1e3,
            rcm_rmse=rmse(rcm),
        )


@dataclass
class Run:
    controller: str
    path: str
    kinematic: Errors
    sim: Errors
    guard_stops: int
    ticks: int
    tip_sim: np.ndarray
    targets: np.ndarray
    rcm_kinematic: np.ndarray  # (n, 2)
    rcm_sim: np.ndarray


def _sim_measure(sim: Twin) -> tuple[np.ndarray, np.ndarray]:
    """Tips (2, 3) and RCM errors (2,) of the simulated arms, from MuJoCo's sites."""
    tips, rcm = np.empty((2, 3)), np.empty(2)
    for k, idx in enumerate(sim.index):
        R, p = sim.site_pose(idx.flange_site)
        tips[k] = sim.data.site_xpos[idx.tip_site]
        rcm[k] = geo.rcm_error(R, p, sim.cfg.box.port_position(sim.cfg.mount(ARM_NAMES[k]).port))
    return tips, rcm


def _run(system: RCMSystem, sim: Twin, n: int, step, progress=None) -> dict[str, np.ndarray]:
    """Drive system and sim for n ticks; `step(k)` returns the TickResult of tick k."""
    out: dict[str, list] = {k: [] for k in ("tip_a", "rcm_a", "tip_b", "rcm_b")}
    stops = 0
    for k in range(n):
        res = step(k)
        stops += int(res.held.any())
        out["tip_a"].append([kin.tip(q) for kin, q in zip(system.kin, res.q, strict=True)])
        out["rcm_a"].append(res.rcm_error)
        sim.send(res.q, res.qd, res.jaw)
        tip_b, rcm_b = _sim_measure(sim)
        out["tip_b"].append(tip_b)
        out["rcm_b"].append(rcm_b)
        if progress is not None:
            progress()
    arrays = {k: np.asarray(v) for k, v in out.items()}
    arrays["stops"] = np.array(stops)
    return arrays


def run_path(controller: str, spec: PathSpec, cfg: RoboScopeConfig = DEFAULT, guard: bool = True, progress=None) -> Run:
    system = RCMSystem(controller, cfg, guard=guard)
    q0 = system.reset()
    sim = Twin(cfg)
    sim.reset(q0)
    starts = [t.tip.copy() for t in system.targets]
    centres = [LEFT_CENTRE, LEFT_CENTRE * np.array([-1.0, 1.0, 1.0])]
    trajs = [trajectory(spec, c, system.dt, start=s) for c, s in zip(centres, starts, strict=True)]
    n = min(len(t[0]) for t in trajs)
    begin = max(t[1] for t in trajs)
    targets = np.stack([t[0][:n] for t in trajs], axis=1)  # (n, 2, 3)
    rolls = np.array([t.roll for t in system.targets])
    data = _run(system, sim, n, lambda k: system.track(targets[k], rolls), progress)
    sl = slice(begin, n)
    err_a = np.linalg.norm(data["tip_a"][sl] - targets[sl], axis=2)
    err_b = np.linalg.norm(data["tip_b"][sl] - targets[sl], axis=2)
    return Run(
        controller, spec.shape,
        Errors.of(data["rcm_a"][sl], err_a), Errors.of(data["rcm_b"][sl], err_b),
        int(data["stops"]), n - begin,
        data["tip_b"][sl], targets[sl], data["rcm_a"][sl], data["rcm_b"][sl],
    )


def teleop_actions(seconds: float, rate_hz: float, seed: int = 0) -> np.ndarray:
    """A keyboard-like command sequence: segments of 0.3-1.2 s in which each tool holds one or two
    of its motion keys (in/out, left/right, up/down, roll), with pauses and the odd grasp."""
    rng = np.random.default_rng(seed)
    n = int(seconds * rate_hz)
    out = np.zeros((n, ACTION_DIM))
    k = 0
    while k < n:
        length = int(rng.uniform(0.3, 1.2) * rate_hz)
        a = np.zeros(ACTION_DIM)
        for tool in range(2):
            if rng.random() < 0.2:
                continue  # this tool rests
            keys = rng.choice(4, size=rng.integers(1, 3), replace=False)
            a[tool * TOOL_DOF + keys] = rng.choice([-1.0, 1.0], size=keys.size)
            if rng.random() < 0.1:
                a[tool * TOOL_DOF + 4] = rng.choice([-1.0, 1.0])
        out[k : k + length] = a
        k += length
    return out


def run_teleop(controller: str, cfg: RoboScopeConfig = DEFAULT, seconds: float = 60.0, seed: int = 0,
               progress=None) -> Run:
    system = RCMSystem(controller, cfg, guard=True)
    q0 = system.reset()
    sim = Twin(cfg)
    sim.reset(q0)
    actions = teleop_actions(seconds, 1.0 / system.dt, seed)
    data = _run(system, sim, len(actions), lambda k: system.tick(actions[k]), progress)
    return Run(controller, "teleoperation", Errors.of(data["rcm_a"]), Errors.of(data["rcm_b"]), int(data["stops"]),
               len(actions), data["tip_b"], np.zeros((0, 2, 3)), data["rcm_a"], data["rcm_b"])


def check_targets(runs: list[Run], default: str) -> dict[str, bool]:
    """Which of its targets (`TARGETS`) the default controller meets (paths only for tracking)."""
    ok = {}
    for r in runs:
        if r.controller != default or r.path == "teleoperation":
            continue
        for kind, limits in TARGETS.items():
            errs = asdict(getattr(r, kind))
            for key, lim in limits.items():
                if errs.get(key) is not None:
                    ok[f"{r.path}.{kind}.{key} <= {lim} mm"] = errs[key] <= lim
    return ok


def plot(runs: list[Run], path: Path) -> None:
    # deferred: matplotlib (~0.8 s with pyplot) only draws the figure
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # deferred with matplotlib, once its backend is set

    paths = [r for r in runs if r.path != "teleoperation"]
    shapes = sorted({r.path for r in paths})
    ctrls = sorted({r.controller for r in runs})
    fig = plt.figure(figsize=(16, 9))
    for j, shape in enumerate(shapes):
        ax = fig.add_subplot(2, len(shapes) + 1, j + 1, projection="3d")
        for r in paths:
            if r.path != shape:
                continue
            if r.controller == ctrls[0]:
                t = r.targets[:, 0] * 1e3
                ax.plot(t[:, 0], t[:, 1], t[:, 2], "k--", lw=1, label="target")
            s = r.tip_sim[:, 0] * 1e3
            ax.plot(s[:, 0], s[:, 1], s[:, 2], lw=1, label=f"{r.controller} (sim)")
        ax.set_title(f"truncated {shape}, left tool tip (mm)")
        ax.legend(fontsize=7)
        ax2 = fig.add_subplot(2, len(shapes) + 1, len(shapes) + 2 + j)
        for r in paths:
            if r.path != shape:
                continue
            ts = np.arange(len(r.rcm_kinematic)) * DEFAULT.control.dt
            ax2.semilogy(ts, np.maximum(r.rcm_kinematic[:, 0], 1e-12) * 1e3, lw=1,
                         label=f"{r.controller} (a) kinematic")
            ax2.semilogy(ts, np.maximum(r.rcm_sim[:, 0], 1e-12) * 1e3, lw=1, label=f"{r.controller} (b) sim")
        ax2.axhline(PAPER_TABLE_II[shape]["rcm_max"], color="k", ls=":", label="paper Table II max")
        ax2.set_xlabel("time on path (s)")
        ax2.set_ylabel("RCM error, left tool (mm)")
        ax2.legend(fontsize=7)
    for row, kind in enumerate(("sim", "kinematic")):
        ax = fig.add_subplot(2, len(shapes) + 1, (row + 1) * (len(shapes) + 1))
        for r in runs:
            if r.path == "teleoperation":
                err = getattr(r, f"rcm_{kind}").max(axis=1)
                ts = np.arange(len(err)) * DEFAULT.control.dt
                ax.semilogy(ts, np.maximum(err, 1e-12) * 1e3, lw=0.8, label=f"{r.controller}")
        ax.axhline(PAPER_TABLE_II["teleoperation"]["rcm_max"], color="k", ls=":", label="paper teleop max")
        ax.set_title(f"random teleoperation: RCM error {'(b) sim' if kind == 'sim' else '(a) kinematic'}, both tools")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("mm")
        ax.legend(fontsize=7)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def um(mm: float | None) -> str:
    """An error given in mm, printed in micrometres with three significant figures at most."""
    if mm is None:
        return "-"
    v = mm * 1e3
    if v >= 100:
        return f"{v:.0f}"
    if v >= 10:
        return f"{v:.1f}"
    if v >= 1:
        return f"{v:.2f}"
    return f"{v:.3f}" if v >= 0.001 else "<0.001"


def results_table(runs: list[Run]):
    """The bench's table, in micrometres, narrow enough for an 80-column terminal: the paper's
    Table II first, then each run's (a) and (b) rows. The JSON keeps the figures in mm."""
    table = Table(title="Tip tracking and RCM error (µm), both tools. Table II: the paper's real UR3. "
                        "Kind (a): from the commanded joints; (b): MuJoCo's servos")
    table.add_column("controller")
    table.add_column("path")
    table.add_column("kind", justify="center")
    for col in ("track\nmax µm", "track\nRMSE µm", "RCM\nmax µm", "RCM\nRMSE µm", "guard\nstops"):
        table.add_column(col, justify="right")
    short = {"teleoperation": "teleop"}
    for shape, ref in PAPER_TABLE_II.items():
        table.add_row("Table II", short.get(shape, shape), "a", um(ref.get("tracking_max")),
                      um(ref.get("tracking_rmse")),
                      um(ref["rcm_max"]), um(ref["rcm_rmse"]), "")
    for r in runs:
        for kind in ("kinematic", "sim"):
            e = getattr(r, kind)
            table.add_row(r.controller, short.get(r.path, r.path), "a" if kind == "kinematic" else "b",
                          um(e.tracking_max), um(e.tracking_rmse), um(e.rcm_max), um(e.rcm_rmse),
                          str(r.guard_stops) if kind == "kinematic" else "")
    return table


def run_all(out_dir: Path, cfg: RoboScopeConfig = DEFAULT, teleop_seconds: float = 60.0, speed: float = 0.01,
            controllers: list[str] | None = None, console=None) -> dict:
    console = console or Console()
    controllers = controllers or controller_names()
    specs = [PathSpec("cone", speed=speed), PathSpec("pyramid", speed=speed)]
    runs: list[Run] = []
    t0 = time.perf_counter()
    with Progress(console=console, transient=True) as bar:
        for ctl in controllers:
            for spec in specs:
                task = bar.add_task(f"{ctl}: truncated {spec.shape}", total=None)
                runs.append(run_path(ctl, spec, cfg, progress=lambda t=task: bar.advance(t)))
                bar.update(task, visible=False)
            task = bar.add_task(f"{ctl}: teleoperation {teleop_seconds:.0f} s",
                                total=int(teleop_seconds * cfg.control.rate_hz))
            runs.append(run_teleop(ctl, cfg, teleop_seconds, progress=lambda t=task: bar.advance(t)))
            bar.update(task, visible=False)

    console.print(results_table(runs))

    ok = check_targets(runs, DEFAULT_CONTROLLER)
    for k, v in ok.items():
        console.print(f"  {'[green]met[/]' if v else '[red]MISSED[/]'}  {DEFAULT_CONTROLLER}: {k}")
    results = {
        "what": "tip tracking and RCM error, mm; both tools trace the path at once (mirrored)",
        "rate_hz": cfg.control.rate_hz,
        "path_speed_m_s": speed,
        "paths": {s.shape: asdict(s) for s in specs},
        "left_path_centre_m": LEFT_CENTRE.tolist(),
        "teleop_seconds": teleop_seconds,
        "paper_table_ii": PAPER_TABLE_II,
        "targets": TARGETS,
        "runs": [
            {"controller": r.controller, "path": r.path, "ticks": r.ticks, "guard_stops": r.guard_stops,
             "kinematic": asdict(r.kinematic), "sim": asdict(r.sim)}
            for r in runs
        ],
        "default_controller_targets_met": ok,
        "wall_time_s": time.perf_counter() - t0,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "rcm_bench.json").write_text(json.dumps(stamp(results), indent=2))
    plot(runs, out_dir / "rcm_bench.png")
    console.print(f"wrote {out_dir / 'rcm_bench.json'} and {out_dir / 'rcm_bench.png'}")
    return results
