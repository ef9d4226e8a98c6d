"""One page per task, in the form of Gymnasium's environment pages, generated from the live objects
at docs build time; and an animation of each task's scripted expert, cached in build/docs-cache.

Everything a page says about a task comes through `task_facts(name)`: the one place that reads task
metadata (the task's registered spec, the env made by `gym.make`, the task class, and the task
folder's own README.md: the hand-written facts, what each observation element means, its unit,
what each reward term is, which a test holds to the code's names). What every task shares is in
docs/tasks.md ("Common to every task").

    uv run python docs/hooks/docs_tasks.py --stills     # re-render the README's task pictures
"""

from __future__ import annotations

import hashlib
import inspect
import re
import sys
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
DOCS = ROOT / "docs"
CACHE = ROOT / "build" / "docs-cache"
#: the README's pictures of the tasks (committed: the README is read where no docs build runs)
STILLS = DOCS / "images" / "tasks"

#: the animations: frame size (height, width), frames at most, frame rate (fps)
ANIM_SIZE = (180, 240)
ANIM_FRAMES = 48
ANIM_FPS = 12
ANIM_SEED = 0


def task_names() -> list[str]:
    """Every task, in the registry's order."""
    from roboscope_gym.tasks import REGISTRY

    return list(REGISTRY)


@cache
def task_facts(name: str) -> dict:
    """What a task page shows of task `name`, read from the live objects: its Gymnasium id, kind and
    env class; its instruction (`task_description`), module and class docstrings; the action's and
    the observation's names and spaces; the step (`dt`), the cut-off (s) and `max_episode_steps`;
    the task's constructor arguments (name, default, annotation) and the env's; the reward terms
    (the keys of ``info["reward_terms"]``) and metrics (``info["metrics"]``) of a step; its
    version history (the spec's `versions`). The one function that reads task metadata."""
    import gymnasium as gym
    import numpy as np

    import roboscope_gym  # noqa: F401  (registers the envs)
    from roboscope_gym.tasks import task_class, task_spec

    spec = task_spec(name)
    cls = task_class(name)
    env = gym.make(spec.gym_id)
    try:
        u = env.unwrapped
        env.reset(seed=0)
        _, _, _, _, info = env.step(np.zeros(env.action_space.shape, dtype=env.action_space.dtype))

        def space(s) -> dict:
            if isinstance(s, gym.spaces.Dict):
                return {k: space(v) for k, v in s.spaces.items()}
            return {"type": type(s).__name__, "shape": tuple(s.shape), "dtype": str(s.dtype),
                    "low": float(np.min(s.low)), "high": float(np.max(s.high))}

        def params(fn, skip=()) -> list[dict]:
            return [{"name": p.name, "default": p.default, "annotation": p.annotation}
                    for p in inspect.signature(fn).parameters.values()
                    if p.name not in skip and p.kind not in (p.VAR_POSITIONAL, p.VAR_KEYWORD)]

        return {
            "name": name,
            "gym_id": spec.gym_id,
            "kind": spec.kind,
            "env_class": f"{type(u).__module__}.{type(u).__qualname__}",
            "task_class": f"{cls.__module__}.{cls.__qualname__}",
            "instruction": u.task_description,
            "module_doc": inspect.getdoc(sys.modules[cls.__module__]) or "",
            "class_doc": cls.__doc__ and inspect.getdoc(cls) or "",
            "action_names": tuple(u.action_names),
            "action_space": space(env.action_space),
            "observation_space": space(env.observation_space),
            "observation_names": {k: tuple(v) for k, v in u.observation_names.items()},
            "dt": float(u.dt),
            "render_fps": u.metadata["render_fps"],
            "max_episode_steps": int(u.max_episode_steps),
            "cutoff_s": float(cls.cutoff_time),
            "arguments": params(cls),
            "env_arguments": params(type(u).__init__, skip=("self", "task", "task_kwargs")),
            "reward_terms": tuple(info["reward_terms"]),
            "metrics": tuple(info["metrics"]),
            "info_keys": tuple(info),
            "versions": [{"version": v, "date": d, "change": c} for v, d, c in spec.versions],
            "readme": task_readme(name),
        }
    finally:
        env.close()


# --- the expert's animation ----------------------------------------------------------------------


def _source_key() -> str:
    """A hash of the package's sources and of this file: an animation is re-rendered only when one
    of them changed (or the animation's settings did)."""
    h = hashlib.sha256(repr((ANIM_SIZE, ANIM_FRAMES, ANIM_FPS, ANIM_SEED)).encode())
    for p in sorted((ROOT / "roboscope_gym").rglob("*.py")) + [Path(__file__)]:
        h.update(p.relative_to(ROOT).as_posix().encode())
        h.update(p.read_bytes())
    return h.hexdigest()[:16]


def expert_frames(name: str, size: tuple[int, int] = ANIM_SIZE, frames: int = ANIM_FRAMES,
                  seed: int = ANIM_SEED) -> tuple[list, dict]:
    """The task's scripted expert over one seeded episode, driven as `roboscope eval` drives it
    (`expert_device`): about `frames` endoscope images evenly over the episode, and its outcome."""
    import gymnasium as gym

    from roboscope_gym.teleop.devices.policy import expert_device

    env = gym.make(task_facts(name)["gym_id"], render_mode="rgb_array", image_size=size)
    try:
        agent = expert_device(env.unwrapped)
        obs, _ = env.reset(seed=seed)
        agent.reset()
        states, done, steps = [env.unwrapped.scene_state()], False, 0
        while not done:
            obs, _, term, trunc, info = env.step(agent.policy(obs))
            done, steps = term or trunc, steps + 1
            states.append(env.unwrapped.scene_state())
        pick = sorted({round(k * (len(states) - 1) / (frames - 1)) for k in range(frames)})
        cam = env.unwrapped.cameras[0]
        images = [env.unwrapped.render_scene(states[k])[cam] for k in pick]
        return images, {"steps": steps, "time_s": float(info["time"]), "success": bool(info["is_success"])}
    finally:
        env.close()


def animation(name: str) -> tuple[Path, dict]:
    """The expert's animated WebP (cached by `_source_key`) and the outcome of its episode."""
    import json

    from PIL import Image

    CACHE.mkdir(parents=True, exist_ok=True)
    key = _source_key()
    path, meta = CACHE / f"{name}-{key}.webp", CACHE / f"{name}-{key}.json"
    if path.is_file() and meta.is_file():
        return path, json.loads(meta.read_text())
    for old in CACHE.glob(f"{name}-*"):
        old.unlink()
    images, outcome = expert_frames(name)
    pil = [Image.fromarray(a) for a in images]
    pil[0].save(path, save_all=True, append_images=pil[1:], duration=round(1000 / ANIM_FPS), loop=0,
                quality=70, method=4)
    outcome = {**outcome, "frames": len(pil), "seconds_shown": len(pil) / ANIM_FPS}
    meta.write_text(json.dumps(outcome))
    return path, outcome


def stills() -> None:
    """The README's picture of each task: the endoscope at the middle of the expert's episode."""
    from PIL import Image

    STILLS.mkdir(parents=True, exist_ok=True)
    for name in task_names():
        images, _ = expert_frames(name, size=(180, 240), frames=3)
        out = STILLS / f"{name}.png"
        Image.fromarray(images[1]).save(out, optimize=True)
        print(f"wrote {out.relative_to(ROOT)} ({out.stat().st_size / 1024:.0f} kB)")


# --- the hand-written meanings, units and rules: each task's README.md, docs/tasks.md's common part --


@cache
def _tasks_md_sections() -> dict[str, str]:
    """docs/tasks.md's sections by their heading."""
    text = (DOCS / "tasks.md").read_text()
    parts = re.split(r"^## ", text, flags=re.M)[1:]
    return {p.splitlines()[0]: p for p in parts}


def task_readme(name: str) -> str:
    """Task `name`'s own page, its folder's README.md, without the heading's "# " ('' where it has
    none): its elements' meanings and units, its rules (the bullets Reward, Success, Metrics, Options)."""
    from roboscope_gym.tasks import task_spec

    path = task_spec(name).folder / "README.md"
    return path.read_text().removeprefix("# ") if path.is_file() else ""


def tasks_table() -> str:
    """docs/tasks.md's table of the tasks (its ``<!-- tasks-table -->``): each task's page, id,
    cut-off and where it comes from (its README's "Comes from:" line)."""
    L = ["| task | Gymnasium id | cut-off (s) | comes from |", "|---|---|---|---|"]
    for name in task_names():
        f = task_facts(name)
        src = re.search(r"^Comes from: (.*?)\.?$", f["readme"], flags=re.M)
        origin = src.group(1).replace("](../", "](") if src else ""
        L.append(f"| [`{name}`](tasks/{name}.md) | `{f['gym_id']}` | {f['cutoff_s']:g} | {origin} |")
    return "\n".join(L)


def meanings(section: str) -> dict[str, tuple[str, str]]:
    """name -> (meaning, unit) from a section's tables (rows ``| index | `a`, `b` | meaning | unit |``)."""
    out = {}
    for line in section.splitlines():
        if not line.lstrip().startswith("|"):
            continue
        # split on the cells' bars, not on a bar inside `code`
        cells = [c.strip() for c in re.split(r"\|(?=(?:[^`]*`[^`]*`)*[^`]*$)", line.strip().strip("|"))]
        col = next((i for i, c in enumerate(cells[:2]) if "`" in c), None)
        if col is None or col + 1 >= len(cells):
            continue
        meaning = cells[col + 1]
        unit = cells[col + 2] if col + 2 < len(cells) else ""
        for n in re.findall(r"`([^`]+)`", cells[col]):
            out.setdefault(n, (meaning, unit))
        if col == 0 and "`" in meaning:  # | `key` | what it is: `a`, `b` | unit |: the names in a key
            what = re.sub(r"`[^`]+`,?", "", meaning).strip(" :,")
            for n in re.findall(r"`([^`]+)`", meaning):
                out.setdefault(n, (what or f"in `{cells[0].strip('`')}`", unit))
    return out


def rules(section: str) -> dict[str, str]:
    """The section's bullets by label: Reward, Success, Metrics, Options (a bullet may hold two)."""
    bullets, cur = [], None
    for line in section.splitlines():
        if line.startswith("- "):
            cur = [line[2:]]
            bullets.append(cur)
        elif cur is not None and line.startswith("  "):
            cur.append(line.strip())
        else:
            cur = None
    out: dict[str, str] = {}
    label = re.compile(r"(?:^|(?<=\. ))(Reward|Success|Metrics|Options)\b[^:]*:")
    for b in bullets:
        text = " ".join(b)
        cuts = [m.start() for m in label.finditer(text)] + [len(text)]
        for a, z in zip(cuts, cuts[1:]):
            m = label.match(text, a)
            if m:
                out[m.group(1)] = text[a:z].strip()
    return out


def _agent_pos_meaning(n: str) -> tuple[str, str]:
    if n.endswith(".vel"):
        return "joint velocity (MuJoCo's)", "rad/s"
    if ".tip_vel." in n:
        return "tip velocity over the last step (world)", "m/s"
    if n.endswith(".jaw"):
        return "jaw opening (per jaw)", "rad"
    return "joint angle (UR's joint name)", "rad"


# --- the page ------------------------------------------------------------------------------------


def _fmt_default(v) -> str:
    if v is inspect.Parameter.empty:
        return "required"
    text = repr(v)
    return f"`{type(v).__name__}()` (the defaults)" if len(text) > 60 else f"`{text}`"


def _adds(text: str, names) -> bool:
    """Whether a docs/tasks.md rule says more than the list of `names` the page already shows."""
    rest = re.sub(r"`[^`]*`", "", text.split(":", 1)[-1])
    return len(re.findall(r"[A-Za-z]{2,}", rest)) > 2


def _fmt_annotation(a) -> str:
    if a is inspect.Parameter.empty:
        return ""
    return f"`{a if isinstance(a, str) else getattr(a, '__name__', repr(a))}`".replace("|", "\\|")


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def _space_line(s: dict) -> str:
    return f"`{s['type']}({s['low']:g}, {s['high']:g}, {s['shape']}, {s['dtype']})`"


#: the task README's section of its pictures in the trainee's window (`scripts/window_shots.py`)
WINDOW_SECTION = "In the trainee's window"


def window_pictures(name: str) -> list[str]:
    """The README's section `WINDOW_SECTION` for the task page: its text, and its pictures (at the
    README's paths, docs/images/tasks/<name>_start.png and _mid.png) from the page's folder."""
    from roboscope_gym.tasks import task_spec

    text = (task_spec(name).folder / "README.md").read_text()
    m = re.search(rf"^## {re.escape(WINDOW_SECTION)}\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    if m is None:
        return []
    body = re.sub(r"\]\((?:\.\./)+docs/images/", "](../images/", m.group(1).strip())
    return [f"## {WINDOW_SECTION}", "", body, ""]


def page(name: str, figures: dict, anim_src: str | None, outcome: dict | None) -> str:
    """The Markdown of task `name`'s page."""
    f = task_facts(name)
    sec = f["readme"]
    common = _tasks_md_sections().get("Common to every task", "")
    mean = {**meanings(common), **meanings(sec)}
    rule = rules(sec)
    short = f["gym_id"].split("/", 1)[1]
    L = [f"# {short.rsplit('-', 1)[0]}", ""]
    if anim_src:
        L += [f'<figure markdown="span">![the scripted expert on {short}]({anim_src}){{ width="320" }}'
              f"<figcaption>The scripted expert, seed {ANIM_SEED}"
              + (f": {'success' if outcome['success'] else 'no success'} after {outcome['time_s']:.1f} s "
                 f"of simulated time, shown in {outcome['seconds_shown']:.0f} s (endoscope)" if outcome else "")
              + "</figcaption></figure>", ""]
    obs_space = f["observation_space"]
    L += ["| | |", "|---|---|",
          f"| Action space | {_space_line(f['action_space'])} |",
          f"| Observation space | `Dict` of {', '.join(f'`{k}`' for k in obs_space)} (below) |",
          f"| import | `gym.make(\"{f['gym_id']}\")` |",
          f"| step | {f['dt']:g} s ({f['render_fps']} Hz) |",
          f"| cut-off | {f['cutoff_s']:g} s = `max_episode_steps` {f['max_episode_steps']} |",
          f"| environment | `{f['env_class']}` (kind: {f['kind']}) |",
          f"| task | `{f['task_class']}` |",
          "",
          "## Description", "",
          f"*{f['instruction']}* (the task's instruction, `env.unwrapped.task_description`)", ""]
    for para in sec.split("\n\n")[1:]:  # the paragraphs between the heading and the first table or list
        para = para.strip()
        if not para or para.startswith(("|", "- ")):
            break
        L += [para, ""]
    L += window_pictures(name)
    if f["module_doc"]:
        L += ['??? note "From the task\'s code (its module docstring)"', ""]
        L += ["    " + ln if ln else "" for ln in f["module_doc"].splitlines()] + [""]
    if f["class_doc"]:
        L += [f["class_doc"], ""]

    L += ["## Action space", "",
          f"{len(f['action_names'])} numbers in [-1, 1], rates scaled by each tool's speed setting "
          "(see [the shared action](../twin.md#the-shared-action)).", "",
          "| index | name | meaning |", "|---|---|---|"]
    for i, n in enumerate(f["action_names"]):
        L.append(f"| {i} | `{n}` | {_cell(mean.get(n, ('', ''))[0])} |")
    L += ["", "## Observation space", "",
          "`obs_type=\"state\"` (the default); `pixels`, `pixels_agent_pos` and `pixels_agent_pos_state` add "
          "the cameras' images (see [the tasks' common page](../tasks.md#common-to-every-task)).", ""]
    for key, s in obs_space.items():
        names = f["observation_names"].get(key)
        if key == "observation" and names is None:  # the goal env: agent_pos, then environment_state
            names = f["observation_names"].get("agent_pos", ()) + f["observation_names"].get("environment_state", ())
        if key in ("achieved_goal", "desired_goal") and names is None:
            names = f["observation_names"].get("environment_state") if key == "achieved_goal" else None
        head = f"### `{key}`: {_space_line(s)}" if "type" in s else f"### `{key}`"
        L += [head, ""]
        if key in mean and not names:
            L += [_cell(mean[key][0]) + (f" ({mean[key][1]})" if mean[key][1] else ""), ""]
        if names:
            L += ["| index | name | meaning | unit |", "|---|---|---|---|"]
            for i, n in enumerate(names):
                generic = re.sub(r"^obj\d+\.", "obj<k>.", n)
                m, u = mean.get(n) or mean.get(generic) or (_agent_pos_meaning(n) if key in ("agent_pos", "observation")
                                                            and i < len(f["observation_names"].get("agent_pos", ()))
                                                            else ("", ""))
                L.append(f"| {i} | `{n}` | {_cell(m)} | {_cell(u)} |")
            L.append("")
    L += ["## Rewards", "",
          "The reward is the sum of its terms, each step's in `info[\"reward_terms\"]`: "
          + ", ".join(f"`{t}`" for t in f["reward_terms"]) + ".", ""]
    if "Reward" in rule:
        L += [rule["Reward"], ""]
    L += ["## Episode end", "",
          f"- **Termination**: the task has ended (`Task.done`); `info[\"is_success\"]` says whether it succeeded.",
          f"- **Truncation**: at the cut-off, {f['cutoff_s']:g} s ({f['max_episode_steps']} steps of "
          f"{f['dt']:g} s; `gym.make`'s `TimeLimit`, at any `env_rate_hz`); on a measured safety stop "
          "(`info[\"safety_stop\"]`, unless `safety_stop=\"penalty\"`); when the simulation becomes unstable "
          "(`info[\"instability\"]`).", ""]
    if "Success" in rule:
        L += [re.sub(r"^Success:", "- **Success**:", rule["Success"]), ""]
    L += ["## Metrics", "",
          "`info[\"metrics\"]` every step: " + ", ".join(f"`{m}`" for m in f["metrics"]) + ".", ""]
    if "Metrics" in rule and _adds(rule["Metrics"], f["metrics"]):
        L += [rule["Metrics"], ""]
    L += ["## Arguments", "",
          f"The task's own, through `gym.make(\"{f['gym_id']}\", task_kwargs={{...}})` "
          f"(`roboscope eval --task-kwargs '{{...}}'`, `roboscope record --task-kwargs`):", ""]
    if f["arguments"]:
        L += ["| argument | default | type |", "|---|---|---|"]
        L += [f"| `{a['name']}` | {_fmt_default(a['default'])} | {_fmt_annotation(a['annotation'])} |" for a in f["arguments"]]
    else:
        L.append("none.")
    L.append("")
    if "Options" in rule and _adds(rule["Options"], [a["name"] for a in f["arguments"]]):
        L += [rule["Options"], ""]
    L += ["The environment's, common to every task (`gym.make(id, name=value)`; what each does: "
          "[environments](../environments.md)):", "",
          "| argument | default |", "|---|---|"]
    L += [f"| `{a['name']}` | {_fmt_default(a['default'])} |" for a in f["env_arguments"]]
    L += ["", "## The scripted expert", ""]
    ex = figures.get("experts", {})
    row = ex.get("tasks", {}).get(name)
    if row:
        args = ex["args"]
        cmd = ex["command"].format(task=name, **args)
        means = ", ".join(f"`{k}` {v:.4g}" for k, v in row["mean"].items())
        L += [f"`{cmd}`: success {row['success_rate']:.0%} over seeds {args['seed']}-{args['seed'] + args['episodes'] - 1}; "
              f"means: {means}" + (f"; safety stops: {row['safety_stops']}" if row["safety_stops"] else "") + ".",
              "(docs/figures.json; a test re-runs the command and compares.)", ""]
    L += ["## Version history", ""]
    if f["versions"]:
        L += [f"- **{v['version']}** ({v['date']}): {v['change']}" for v in f["versions"]]
    else:
        L.append("- v0: the first version.")
    L.append("")
    return "\n".join(L)


if __name__ == "__main__":
    if sys.argv[1:] == ["--stills"]:
        stills()
    else:
        sys.exit("usage: python docs/hooks/docs_tasks.py --stills")
