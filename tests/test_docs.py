"""The documentation: the figures it quotes are the commands' (docs/figures.json against the
functions the commands run), the README quotes them, the generated task and benchmark pages hold
what the code and results/ say, and the README stays short."""

import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "docs" / "hooks"))

import docs_bench  # noqa: E402
import docs_figures  # noqa: E402
import docs_tasks  # noqa: E402

from roboscope_gym.tasks import REGISTRY  # noqa: E402

#: the figures are deterministic; a small tolerance for another CPU's last bits (the docs quote
#: three significant figures)
REL = 1e-4


@pytest.fixture(scope="module")
def figures():
    return docs_figures.load()


def _same(expected, got, where):
    diffs = docs_figures.differences(expected, got, where, rel=REL)
    assert not diffs, ("docs/figures.json is stale; after a change that moves these on purpose, run "
                       "`uv run python docs/hooks/docs_figures.py`:\n" + "\n".join(diffs[:20]))


def test_the_rcm_table_is_bench_rcms(figures):
    """`roboscope bench rcm`'s runs (both controllers, cone, pyramid, 60 s teleoperation), as quoted."""
    _same(figures["rcm"], docs_figures.rcm_figures(**figures["rcm"]["args"]), "rcm")


def test_the_reach_is_model_reachs(figures):
    _same(figures["reach"], docs_figures.reach_figures(), "reach")


#: the test re-runs the first `EPISODES_RERUN` of each task's quoted episodes (PegTransfer, whose
#: episodes are long, about 9 s of CPU each: `LONG_EPISODES_RERUN`), row for row, and checks that the
#: quoted figures are the summary of all the quoted rows (`docs_figures.py --experts` writes them all)
LONG_EXPERTS = ("peg_transfer",)
LONG_EPISODES_RERUN = 1
EPISODES_RERUN = 2


@pytest.mark.parametrize("task", [pytest.param(t, marks=pytest.mark.slow) if t in LONG_EXPERTS else t
                                  for t in REGISTRY])
def test_the_experts_success_is_evals(figures, task):
    """`roboscope eval --task <task> --episodes 5 --seed 0`, its first episodes re-run row for row."""
    ex = figures["experts"]
    assert set(ex["tasks"]) == set(REGISTRY), "every task's expert is quoted"
    quoted = ex["tasks"][task]
    assert len(quoted["episodes"]) == ex["args"]["episodes"], "every quoted episode has its row"
    # the quoted success rate, stops and means are what the quoted rows make
    _same(quoted, docs_figures.expert_summary(task, quoted["episodes"]), f"experts.{task}")
    n = LONG_EPISODES_RERUN if task in LONG_EXPERTS else EPISODES_RERUN
    again = docs_figures.expert_figures(task, episodes=n, seed=ex["args"]["seed"])
    _same(quoted["episodes"][:n], again["episodes"], f"experts.{task}.episodes")


def test_the_readme_quotes_the_figures(figures):
    readme = (ROOT / "README.md").read_text()
    missing = [line for line in docs_figures.readme_figures(figures) if line not in readme]
    assert not missing, ("the README's headline figures differ from docs/figures.json; paste "
                         "`uv run python docs/hooks/docs_figures.py --readme`:\n" + "\n".join(missing))


def test_every_quoted_figure_resolves(figures):
    """Each ``<!-- figure: NAME -->`` of the pages is a figure of docs/figures.json (the strict docs
    build fails on one that is not; this says which, without a build)."""
    names = {m.group(1) for p in (ROOT / "docs").glob("*.md") for m in docs_figures.MARK.finditer(p.read_text())}
    assert {"rcm_table", "reach", "experts_table"} <= names
    for name in names:
        assert docs_figures.render(name, figures).strip(), name


def test_the_readme_is_short():
    assert len((ROOT / "README.md").read_text().splitlines()) <= 250


@pytest.mark.parametrize("task", list(REGISTRY))
def test_task_pages_hold_what_the_code_says(figures, task):
    """Each task's page: its id, every action and state element by name with its meaning from
    docs/tasks.md, its reward terms, metrics and arguments, its expert's figures."""
    f = docs_tasks.task_facts(task)
    assert f["gym_id"] == REGISTRY[task].gym_id
    assert len(f["action_names"]) == f["action_space"]["shape"][0]
    for key, names in f["observation_names"].items():
        if key in f["observation_space"]:
            assert len(names) == f["observation_space"][key]["shape"][0], key
    assert f["reward_terms"] and f["max_episode_steps"] == round(f["cutoff_s"] / f["dt"])
    page = docs_tasks.page(task, figures, "anim.webp", None)
    for n in f["action_names"] + f["reward_terms"] + f["metrics"] + tuple(a["name"] for a in f["arguments"]):
        assert f"`{n}`" in page, n
    state = f["observation_names"].get("environment_state", ())
    rows = [line for line in page.splitlines() if any(line.startswith(f"| {i} | `{n}` |") for i, n in enumerate(state))]
    assert len(rows) >= len(state)
    unexplained = [r for r in rows if r.split("|")[3].strip() == ""]
    assert not unexplained, f"docs/tasks.md gives no meaning for: {unexplained}"
    assert f"success {figures['experts']['tasks'][task]['success_rate']:.0%}" in page
    assert "## Version history" in page and f["versions"], "the task's spec has its version history"


def test_the_benchmarks_page_says_what_is_missing(tmp_path):
    """Without results/ every section says it is not measured and names its command; with a file,
    its figures and where, when and at which commit they were measured."""
    empty = docs_bench.page(tmp_path / "no_results")
    assert empty.count("Not measured here") == len(docs_bench.SECTIONS)
    assert "uv run roboscope bench rcm" in empty and "0 result files found" in empty
    (tmp_path / "results").mkdir()
    rcm = {**docs_figures.load()["rcm"], "default_controller_targets_met": {"a": True},
           "machine": {"processor": "a CPU", "cpus": 2, "platform": "Linux"}, "date": "2026-01-01T00:00:00+00:00",
           "commit": "abc123"}
    (tmp_path / "results" / "rcm_bench.json").write_text(json.dumps(rcm))
    (tmp_path / "results" / "tick_bench.json").write_text("{not json")
    page = docs_bench.page(tmp_path / "results")
    assert "a CPU, 2 CPUs, Linux" in page and "2026-01-01" in page and "`abc123`" in page
    assert "closed_loop" in page and "Unreadable" in page and "1 result file found" in page
    assert page.count("Not measured here") == len(docs_bench.SECTIONS) - 2


def test_the_learning_page_gives_the_readmes_recipe():
    """docs/learning.md repeats the README's lerobot-train recipe (which tests/recording/test_recording.py
    holds to the tested flags): the two must not drift apart."""
    def first(path, prefix="uv run lerobot-train"):
        lines = path.read_text().splitlines()
        i = next(k for k, line in enumerate(lines) if line.startswith(prefix))
        words = []
        for line in lines[i:]:
            words += line.rstrip("\\ ").split()
            if not line.rstrip().endswith("\\"):
                return words

    assert first(ROOT / "docs" / "learning.md") == first(ROOT / "README.md")
