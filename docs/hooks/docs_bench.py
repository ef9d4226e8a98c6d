"""The benchmarks page, generated at docs build time from results/*.json (what `roboscope bench ...`
writes: each file records the machine, the date and the commit it was measured on).

results/ is git-ignored: a checkout has none until the benchmarks are run, so a missing file is
said so on the page, with the command that makes it, and the build goes on. The build does not
run the benchmarks: they time this machine, and a docs build (in CI, beside the tests) is the
wrong moment to time anything.
"""

from __future__ import annotations

import json
from pathlib import Path

from docs_figures import um  # errors in µm as `roboscope bench rcm` prints them


def _get(d, *keys):
    for k in keys:
        if not isinstance(d, dict) or k not in d:
            return None
        d = d[k]
    return d


def _n(x, fmt: str = ".3g", unit: str = "") -> str:
    if x is None:
        return "—"
    if isinstance(x, bool):
        return "yes" if x else "no"
    try:
        return f"{x:{fmt}}{unit}"
    except (TypeError, ValueError):
        return str(x)


def _table(head: list[str], rows: list[list[str]]) -> str:
    return "\n".join(["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                     + ["| " + " | ".join(r) + " |" for r in rows])


def _rcm(d: dict) -> str:
    rows = [[r["controller"], r["path"], {"kinematic": "a", "sim": "b"}[k], um(r[k].get("tracking_max")),
             um(r[k].get("tracking_rmse")), um(r[k]["rcm_max"]), um(r[k]["rcm_rmse"])]
            for r in d.get("runs", []) for k in ("kinematic", "sim")]
    met = _get(d, "default_controller_targets_met") or {}
    return (_table(["controller", "path", "kind", "tracking max µm", "tracking RMSE µm", "RCM max µm", "RCM RMSE µm"], rows)
            + f"\n\nThe default controller's targets: {sum(met.values())} of {len(met)} met. These figures are "
              "deterministic; the [digital twin](twin.md#accuracy-the-papers-table-ii) page quotes the same run "
              "from `docs/figures.json`.")


def _tick(d: dict) -> str:
    rows = []
    for r in d.get("runs", []):
        rows.append([f"**tick, {r.get('controller')}**", _n(_get(r, "tick", "median_us"), ".1f"), _n(_get(r, "tick", "p99_us"), ".1f")])
        rows += [[f"&nbsp;&nbsp;{k}", _n(v.get("median_us"), ".1f"), _n(v.get("p99_us"), ".1f")]
                 for k, v in (r.get("parts") or {}).items()]
    t = _get(d, "targets_us") or {}
    return (_table(["what", "median µs", "p99 µs"], rows)
            + f"\n\nTargets: median ≤ {_n(t.get('median'), 'g')} µs, p99 ≤ {_n(t.get('p99'), 'g')} µs "
              f"(met: median {_n(_get(d, 'met', 'median'))}, p99 {_n(_get(d, 'met', 'p99'))}); the UR e-Series period is 2000 µs, "
              "the CB3's 8000 µs.")


def _teleop(d: dict) -> str:
    lat, rec = d.get("latency") or {}, d.get("recording") or {}
    row = lambda name, s, f=".3f": [name, _n(_get(s, "median"), f), _n(_get(s, "p99"), f), _n(_get(s, "max"), f)]  # noqa: E731
    rows = [row(f"input → joint command ({_n(_get(lat, 'latency_ms', 'n'), 'd')} key changes)", lat.get("latency_ms"), ".2f"),
            row("loop jitter, teleoperation only", lat.get("jitter_ms")),
            row("tick compute", lat.get("tick_ms")),
            row("loop jitter while recording the 240 x 320 endoscope", _get(rec, "loop", "jitter_ms")),
            row("frame interval while recording", rec.get("frame_interval_ms"), ".2f")]
    return (_table(["figure (ms)", "median", "p99", "max"], rows)
            + f"\n\nControl period {_n(lat.get('period_ms'), 'g')} ms. Recording: {_n(rec.get('frames'), 'd')} frames, "
              f"{_n(_get(rec, 'loop', 'overruns'), 'd')} loop overruns, {_n(rec.get('dropped_video_frames'), 'd')} video frames "
              f"dropped; encoding ({rec.get('vcodec', '—')}) {_n(_get(rec, 'encode', 'cpu_ms_per_frame'), '.1f')} ms CPU a "
              f"frame; the whole session {_n(rec.get('cpu_per_frame_ms'), '.1f')} ms CPU a frame.")


def _standin(d: dict) -> str:
    rows = []
    for backend, runs in (d.get("runs") or {}).items():
        for i, s in enumerate(runs):
            rows.append([backend, str(i + 1), _n(_get(s, "jitter_ms", "median"), ".3f"), _n(_get(s, "jitter_ms", "p99"), ".3f"),
                         _n(_get(s, "tick_ms", "median"), ".3f"), _n(s.get("overruns"), "d"),
                         ", ".join(f"{k} x{v}" for k, v in (s.get("stops") or {}).items()) or "none",
                         _n(_get(s, "divergence_mrad", "max"), ".3f")])
    return (f"Task {d.get('task', '—')}, {_n(d.get('seconds'), 'g')} s a round.\n\n"
            + _table(["backend", "round", "jitter median ms", "jitter p99 ms", "tick median ms", "overruns", "stops",
                      "twin divergence max mrad"], rows))


def _guard(d: dict) -> str:
    s = d.get("summary") or {}
    g = s.get("goals") or {}
    return _table(["figure", "measured", "goal"], [
        ["the shaft's largest distance from its port axis (mm)", _n(None if s.get("rcm_max_m") is None else s["rcm_max_m"] * 1e3, ".2f"),
         f"≤ {_n(None if g.get('rcm_max_m') is None else g['rcm_max_m'] * 1e3, 'g')}"],
        ["a joint past its limit, at most (mrad; < 0: inside)",
         _n(None if s.get("joint_past_limit_max_rad") is None else s["joint_past_limit_max_rad"] * 1e3, ".1f"),
         f"≤ {_n(None if g.get('joint_past_limit_max_rad') is None else g['joint_past_limit_max_rad'] * 1e3, 'g')}"],
        ["largest force on a tool (N)", _n(s.get("force_max_N"), ".1f"), f"limit {_n(g.get('force_limit_N'), 'g')}, reported"],
        ["physics steps over the force limit / all", f"{_n(s.get('ticks_over_force_limit'), 'd')} / {_n(s.get('physics_steps', s.get('ticks')), 'd')}", ""],
        ["of those unreported", _n(s.get("unreported_over_limit"), "d"), "0"],
        ["physics steps past the measured RCM stop (0.8 mm)", _n(s.get("steps_past_rcm_stop"), "d"), ""],
        ["of those unreported", _n(s.get("unreported_past_rcm_stop"), "d"), "0"],
    ]) + f"\n\n{_n(d.get('steps'), 'd')} steps per task and action pattern. Goals met: **{_n(s.get('met'))}**."


def _env(d: dict) -> str:
    rows = [[(r.get("env") or "").split("/")[-1], r.get("actions", ""), "endoscope" if "cameras" in str(r.get("kwargs")) or "pixels" in str(r.get("kwargs")) else "state",
             _n(r.get("steps_per_s"), ".0f"), _n(r.get("physics_ratio"), ".2f")] for r in d.get("single", [])]
    out = _table(["env", "actions", "obs", "steps/s", "x physics"], rows)
    for sc in ([d["scaling"]] if isinstance(d.get("scaling"), dict) else d.get("scaling") or []):
        rows = [[c.get("label", k), _n(c.get("steps_per_s"), ".0f"), _n(c.get("ratio_vs_one_process"), ".2f")]
                for k, c in (sc.get("configs") or {}).items()]
        out += (f"\n\n{(sc.get('env') or '').split('/')[-1]} {sc.get('kwargs') or ''}: 8 envs, {_n(sc.get('rounds'), 'd')} rounds\n\n"
                + _table(["configuration", "env steps/s", "x one process"], rows))
    return out


def _ray(d: dict) -> str:
    rows = [[c, _n(s.get("wall_s"), ".1f"), _n(s.get("episodes_per_s"), ".2f"), _n(s.get("speedup_end_to_end"), ".2f"),
             _n(s.get("speedup_steady"), ".2f")] for c, s in (d.get("summary") or {}).items()]
    return (f"Expert {d.get('task', '—')}, {_n(d.get('episodes'), 'd')} episodes a run, {_n(d.get('rounds'), 'd')} rounds, "
            f"ray.init {_n(d.get('ray_init_s'), '.1f')} s (not counted).\n\n"
            + _table(["", "wall s", "episodes/s", "x one process", "x steady"], rows))


def _serve(d: dict) -> str:
    lat = d.get("latency") or {}
    rows = [[k, _n(v.get("median_ms"), ".1f"), _n(v.get("p99_ms"), ".1f"), _n(v.get("n"), "d")] for k, v in lat.items()]
    return (f"Client {d.get('client', '—')}, {_n(d.get('seconds'), '.0f')} s, endoscope {_n(d.get('fps'), '.1f')} fps. "
            f"Key-down to motion within 10 ms + one round trip: **{_n(_get(d, 'goal', 'input_motion_met'))}**.\n\n"
            + _table(["latency", "median ms", "p99 ms", "samples"], rows))


def _assist(d: dict) -> str:
    rows = []
    for level, v in (d.get("levels") or {}).items():
        for cond, s in (v.get("summary") or {}).items():
            if isinstance(s, dict):
                rows.append([level, cond, _n(_get(s, "success", "rate") if isinstance(s.get("success"), dict) else s.get("success"), ".0%"),
                             _n(_get(s, "time_s", "mean") if isinstance(s.get("time_s"), dict) else s.get("time_s"), ".2f")])
    return (f"Task {d.get('env_id', '—')}, policy {d.get('policy', '—')}.\n\n"
            + _table(["level", "condition", "success", "time s"], rows))


def _mjwarp(d: dict) -> str:
    rows = [[_n(r.get("nworld"), "d"), _n(r.get("ms_per_batched_step"), ".2f"), _n(r.get("world_steps_per_s"), ".0f")]
            for r in d.get("batched", [])]
    return (f"Device {d.get('device', '—')}; MuJoCo's mj_step on one core: {_n(d.get('cpu_mj_step_ms'), '.4f')} ms a step.\n\n"
            + _table(["worlds", "ms a batched step", "world-steps/s"], rows))


#: (file pattern under results/, title, the command that writes it, renderer)
SECTIONS = [
    ("rcm_bench.json", "RCM accuracy (the paper's Table II)", "uv run roboscope bench rcm", _rcm),
    ("tick_bench.json", "Control tick", "uv run roboscope bench tick", _tick),
    ("env_bench.json", "Environment steps per second", "uv run roboscope bench env", _env),
    ("teleop_bench.json", "Teleoperation loop and recording (125 Hz)", "uv run roboscope bench teleop", _teleop),
    ("teleop_bench_500hz.json", "Teleoperation loop and recording (500 Hz, e-Series)", "uv run roboscope bench teleop --rate 500", _teleop),
    ("standin_bench.json", "The loop against the ur_rtde stand-in", "uv run roboscope bench standin", _standin),
    ("guard.json", "The safety guard under adversarial actions", "uv run roboscope bench guard", _guard),
    ("serve_latency_python.json", "Off-site console over loopback: websocket client", "uv run roboscope bench serve --client python", _serve),
    ("serve_latency_browser.json", "Off-site console over loopback: Chromium", "uv run roboscope bench serve --client browser", _serve),
    ("ray_bench.json", "Evaluation over Ray workers", "uv run roboscope bench ray", _ray),
    ("assist_*.json", "Learned assistance on synthetic trainees", "uv run roboscope bench assist --policy ...", _assist),
    ("mjwarp_bench.json", "Batched physics (MuJoCo Warp)", "uv run roboscope bench mjwarp --device cuda", _mjwarp),
]


def _provenance(d: dict) -> str:
    m = d.get("machine")
    if isinstance(m, dict):
        machine = ", ".join(str(m[k]) for k in ("processor", "cpus", "platform") if m.get(k) is not None)
        if m.get("cpus") is not None:
            machine = machine.replace(f", {m['cpus']},", f", {m['cpus']} CPUs,")
    else:
        machine = m or "not recorded"
    return (f"Measured on **{machine}**, {d.get('date') or 'date not recorded'}, commit "
            f"`{d.get('commit') or 'not recorded'}`.")


def page(results: Path) -> str:
    """The page's Markdown, from the JSON files in `results` (which may not exist)."""
    L = ["# Benchmarks", "",
         "Generated when the docs are built, from the JSON files that `roboscope bench ...` writes into `results/` "
         "(git-ignored: each machine has its own). Each section names the machine, date and commit of its file; "
         "run the command beside a missing one to fill it in, then rebuild (`uv run mkdocs build`).",
         "The figures that do not depend on the machine (the RCM table, the reach, the experts' success) are also quoted "
         "on the other pages from `docs/figures.json`, which a test holds to the commands.", ""]
    count_at = len(L)
    found = 0
    for pattern, title, command, render in SECTIONS:
        files = sorted(results.glob(pattern)) if results.is_dir() else []
        files = [f for f in files if not f.name.endswith(".partial.json")]
        L += [f"## {title}", ""]
        if not files:
            L += ['!!! warning "Not measured here"', "",
                  f"    `results/{pattern}` is missing: run `{command}`, then rebuild the docs.", ""]
            continue
        for f in files:
            try:
                d = json.loads(f.read_text())
                body = render(d)
            except (OSError, ValueError, TypeError, KeyError, AttributeError) as e:
                L += ['!!! failure "Unreadable"', "", f"    `results/{f.name}` could not be read ({type(e).__name__}: {e}).", ""]
                continue
            found += 1
            L += [f"`results/{f.name}` (`{command}`). {_provenance(d)}", "", body, ""]
    L.insert(count_at, f"*{found} result file{'s' if found != 1 else ''} found in `results/` at build time.*\n")
    return "\n".join(L)
