"""The instructor's report (`roboscope report`): the library's numbers on the page, the page in a
real headless browser (Debian's Chromium through Playwright: drawn, no error, no network request),
the terminal summary, and bad inputs (a message, a non-zero exit, nothing written)."""

from __future__ import annotations

import json
import re
import os
import shutil
import sys
import types
from html.parser import HTMLParser
from pathlib import Path

import pytest
from dataclasses import replace
from conftest import CHROMIUM, playwright_or_skip

from roboscope_gym.assessment import report as R
from roboscope_gym.assessment import scores as S
from roboscope_gym.assessment.episode import load_episodes
from roboscope_gym.teleop.devices.policy import expert_device
from roboscope_gym.recording.session import SessionConfig, make_env, record_session

pytestmark = pytest.mark.xdist_group("report")

CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


class StandIn:
    """A stand-in for the learned scorer (`roboscope_gym.assessment.scorer`): its interface only."""

    card = {"synthetic": True, "training data": "stand-in", "LOSO accuracy": 0.5}

    def predict(self, episodes):
        out = []
        for e in episodes:
            level = "expert" if e.success else "novice"
            probs = {"novice": 0.1, "intermediate": 0.2, "expert": 0.7} if e.success else \
                {"novice": 0.8, "intermediate": 0.15, "expert": 0.05}
            out.append({"level": level, "score": probs["expert"], "probs": probs})
        return out


@pytest.fixture(scope="session")
def datasets(tmp_path_factory) -> list[Path]:
    """TissuePress by the scripted expert: two finished episodes of "alice", one of "bob" cut at
    4 s (not finished: score 0, fail). 48 x 64 camera, about 20 s in all."""
    base = tmp_path_factory.mktemp("report")
    roots = []
    for who, n, cap, seed in (("alice", 2, 10.0, 0), ("bob", 1, 4.0, 5)):
        cfg = SessionConfig(task="tissue_press", root=base / who, episodes=n, device="expert", realtime=False,
                            episode_time_s=cap, image_size=(48, 64), trainee=who, seed=seed, vcodec="h264")
        env = make_env(cfg)
        record_session(cfg, expert_device(env), env=env)
        env.close()
        roots.append(cfg.root)
    return roots


@pytest.fixture(scope="session")
def page(datasets, tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("page") / "report.html"
    R.write_html(R.build_report(datasets, scorer=StandIn()), out)
    return out


def expected(datasets) -> dict[str, dict[str, str]]:
    """Each episode's normalised score and time as `score_episode` gives them, rounded as shown."""
    ref = S.load_reference("tissue_press")
    out = {}
    for root in datasets:
        for ep in load_episodes(root):
            s = S.score_episode(ep, ref)
            out[ep.key] = {"norm": f"{s.normalised:.1f}", "time": f"{s.time_s:.2f}", "raw": f"{s.raw:.1f}",
                           "verdict": "pass" if s.passed else "fail"}
    return out


class Cells(HTMLParser):
    """The page's table cells that carry a number: (class, data-episode) -> text."""

    def __init__(self):
        super().__init__()
        self.cells, self._open, self.ids = {}, None, []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if "id" in a:
            self.ids.append(a["id"])
        if tag == "td" and "data-episode" in a:
            self._open = (tuple((a.get("class") or "").split()), a["data-episode"], a.get("data-value"))
            self.cells[self._open[:2]] = ""

    def handle_data(self, data):
        if self._open:
            self.cells[self._open[:2]] += data

    def handle_endtag(self, tag):
        if tag == "td" and self._open:
            assert self._open[2] is None or self.cells[self._open[:2]].startswith(self._open[2])
            self._open = None


def _cell(cells: Cells, cls: str, key: str) -> str:
    return next(v for (c, k), v in cells.cells.items() if cls in c and k == key)


def test_the_librarys_numbers_are_on_the_page(datasets, page):
    want = expected(datasets)
    assert {k: v["verdict"] for k, v in want.items()} == {"alice#0": "pass", "alice#1": "pass", "bob#0": "fail"}
    text = page.read_text()
    p = Cells()
    p.feed(text)
    for key, w in want.items():
        assert _cell(p, "norm", key) == w["norm"], key
        assert _cell(p, "time", key) == w["time"], key
        assert _cell(p, "raw", key) == w["raw"], key
        assert _cell(p, "verdict", key).startswith(w["verdict"]), key
        assert _cell(p, "scorer", key) in ("expert (0.70)", "novice (0.05)")
    for slug in ("alice--tissue_press", "bob--tissue_press"):
        for kind in ("progress", "paths", "signals", "timeline"):
            assert f"plot-{kind}-{slug}" in p.ids
    assert "plot-class-tissue_press" in p.ids and "class-tissue_press" in p.ids
    assert 'data-synthetic="tissue_press"' in text  # the shipped reference is of scripted experts
    assert "Synthetic training data" in text  # the stand-in's card says synthetic
    # self-contained: plotly.js inline, nothing loaded from elsewhere
    assert "<script src" not in text and "<link" not in text and len(text) > 3_000_000


def test_a_task_without_a_reference_shows_raw_scores_and_says_why(datasets, tmp_path, monkeypatch):
    from roboscope_gym.tasks import REGISTRY

    monkeypatch.setitem(REGISTRY, "tissue_press", replace(REGISTRY["tissue_press"], reference="not_made_yet.json"))
    rep = R.build_report(datasets[:1])
    assert rep.refs == {"tissue_press": None} and "no expert reference for tissue_press" in rep.ref_notes["tissue_press"]
    text = R.render_html(rep)
    assert 'data-noref="tissue_press"' in text and "no scorer given" in text
    p = Cells()
    p.feed(text)
    assert _cell(p, "norm", "alice#0") == "n/a" and _cell(p, "verdict", "alice#0") == "no reference"
    raw, _ = S.raw_score(load_episodes(datasets[0])[0])
    assert _cell(p, "raw", "alice#0") == f"{raw:.1f}"


@pytest.mark.browser
def test_the_page_in_a_real_browser_draws_every_plot_with_no_error_and_no_network(datasets, page, tmp_path):
    pw = playwright_or_skip("the report's browser test")
    want = expected(datasets)
    errors, requests = [], []

    def route(r):
        requests.append(r.request.url)
        if r.request.url.startswith("file://"):
            r.continue_()
        else:
            r.abort()

    with pw.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path=str(CHROMIUM),
                                                   args=CHROMIUM_ARGS, headless=True,
                                                   viewport={"width": 1280, "height": 2000})
        try:
            tab = ctx.new_page()
            tab.on("console", lambda m: errors.append(f"console {m.type}: {m.text}") if m.type == "error" else None)
            tab.on("pageerror", lambda e: errors.append(f"page error: {e}"))
            tab.route("**/*", route)
            tab.goto(page.as_uri())
            drawn = "() => [...document.querySelectorAll('.plotly-graph-div')].every(d => d.querySelector('.main-svg'))"
            tab.wait_for_function(drawn, timeout=60_000)
            tab.wait_for_timeout(500)  # WebGL's first frame
            plots = tab.evaluate("""() => [...document.querySelectorAll('.plotly-graph-div')].map(d => ({
                id: d.id, svg: !!d.querySelector('.main-svg'), traces: d.querySelectorAll('.trace, .scatterlayer path').length,
                gl: !!d.querySelector('.gl-container canvas, canvas'), h: d.getBoundingClientRect().height}))""")
            shown = tab.evaluate("""() => Object.fromEntries([...document.querySelectorAll('td[data-episode]')]
                .map(td => [td.className.split(' ').pop() + '|' + td.dataset.episode, td.textContent]))""")
            shot = tmp_path / "report.png"
            tab.screenshot(path=str(shot), full_page=True)
        finally:
            ctx.close()
    if os.environ.get("ROBOSCOPE_ARTEFACTS"):
        dest = Path(os.environ["ROBOSCOPE_ARTEFACTS"])
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy(shot, dest / "report.png")
    assert not errors, errors
    assert [u for u in requests if not u.startswith("file://")] == []
    assert len(plots) == 9, [q["id"] for q in plots]  # 4 per trainee and the class view
    for q in plots:
        assert q["svg"] and q["h"] > 100, q
        if q["id"].startswith("plot-paths-"):
            assert q["gl"], q  # the 3-D paths drawn by WebGL
    for key, w in want.items():
        assert shown[f"norm|{key}"] == w["norm"] and shown[f"time|{key}"] == w["time"], key
    assert shot.stat().st_size > 10_000


# --- the command line ------------------------------------------------------------------------------


def _run(*args):
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    return CliRunner().invoke(app, ["report", *map(str, args)])


def test_text_prints_the_trainee_table(datasets):
    r = _run(*datasets, datasets[0], "--text")  # a dataset named twice counts once
    assert r.exit_code == 0, r.output
    lines = r.output.splitlines()
    alice = next(x for x in lines if "alice" in x)
    bob = next(x for x in lines if "bob" in x)
    want = expected(datasets)
    assert "tissue_press" in alice and "2/2" in alice and want["alice#1"]["norm"] in alice and "pass" in alice
    assert "0/1" in bob and "fail" in bob and "4.00 / 8.8 s" in bob
    assert "reference is synthetic (scripted experts, 8 episodes)" in r.output and "no scorer given" in r.output


def test_the_cli_writes_the_page_with_a_scorer(datasets, tmp_path, monkeypatch):
    mod = types.ModuleType("roboscope_gym.assessment.scorer")
    mod.load_scorer = lambda path: StandIn()
    monkeypatch.setitem(sys.modules, "roboscope_gym.assessment.scorer", mod)
    (tmp_path / "scorer.bin").write_bytes(b"stand-in")
    out = tmp_path / "r.html"
    r = _run(*datasets, "--trainee", "alice", "--scorer", tmp_path / "scorer.bin", "--out", out)
    assert r.exit_code == 0, r.output
    text = out.read_text()
    assert "expert (0.70)" in text and 'data-trainee="alice"' in text and 'data-trainee="bob"' not in text
    assert [p.name for p in tmp_path.iterdir() if p.name.endswith(".tmp")] == []


def _older(root: Path, dest: Path) -> Path:
    """A copy of `root` as recorded before the assessment features existed."""
    shutil.copytree(root, dest)
    info = json.loads((dest / "meta/info.json").read_text())
    info["features"] = {k: v for k, v in info["features"].items() if not k.startswith("assess.")}
    (dest / "meta/info.json").write_text(json.dumps(info))
    return dest


def _without_frames(root: Path, dest: Path, episode: int) -> Path:
    """A copy of `root` whose frames of `episode` are gone (an empty or truncated episode)."""
    import pyarrow.compute as pc
    import pyarrow.parquet as pq

    shutil.copytree(root, dest)
    for f in dest.glob("data/*/*.parquet"):
        t = pq.read_table(f)
        pq.write_table(t.filter(pc.not_equal(t["episode_index"], episode)), f)
    return dest


def _truncated_file(root: Path, dest: Path) -> Path:
    shutil.copytree(root, dest)
    f = sorted(dest.glob("data/*/*.parquet"))[0]
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    return dest


BAD = {
    "not a dataset": (lambda root, tmp: (tmp / "photos").mkdir() or tmp / "photos", [], "is not a"),
    "older recording": (lambda root, tmp: _older(root, tmp / "old"), [], "recorded before the recorder stored"),
    "empty episode": (lambda root, tmp: _without_frames(root, tmp / "cut", 1), [], "holds 0 frames"),
    "truncated file": (lambda root, tmp: _truncated_file(root, tmp / "trunc"), [], "is missing or damaged"),
    "unknown trainee": (lambda root, tmp: root, ["--trainee", "nobody"], "no episode of trainee 'nobody'"),
    "unknown task": (lambda root, tmp: root, ["--task", "juggling"], "unknown task 'juggling'"),
    "missing reference": (lambda root, tmp: root, ["--reference", "nowhere.json"], "no such file or folder"),
    "missing scorer": (lambda root, tmp: root, ["--scorer", "nowhere.bin"], "no such file or folder"),
}


@pytest.mark.parametrize("case", list(BAD))
def test_bad_input_is_one_message_a_failure_and_nothing_written(case, datasets, tmp_path):
    make, args, says = BAD[case]
    folder = make(datasets[0], tmp_path)
    outdir = tmp_path / "out"
    outdir.mkdir()
    new, old = outdir / "new.html", outdir / "old.html"
    old.write_text("the report of last week")
    for out in (new, old):
        r = _run(folder, *args, "--out", out)
        assert r.exit_code != 0, r.output
        assert "Traceback" not in r.output and r.exception is None or isinstance(r.exception, SystemExit), r.output
        msg = [x for x in r.output.splitlines() if x.strip()]
        assert msg and msg[0].startswith("error: ") and says in " ".join(msg), r.output
    assert sorted(p.name for p in outdir.iterdir()) == ["old.html"]  # no new file, no temporary file
    assert old.read_text() == "the report of last week"


def test_no_output_asked_for_and_a_folder_as_out_are_refused(datasets, tmp_path):
    r = _run(datasets[0])
    assert r.exit_code == 2 and "--out report.html" in r.output
    r = _run(datasets[0], "--out", tmp_path)
    assert r.exit_code == 2 and "is a folder" in r.output
    r = _run(datasets[0], "--out", tmp_path / "missing" / "r.html")
    assert r.exit_code == 2 and "does not exist" in r.output and not (tmp_path / "missing").exists()


def test_an_instructors_note_is_shown_under_its_attempt(datasets, tmp_path):
    """A note on a saved attempt (`durability.append_note`, what the remote console's instructor
    writes) is a line under that attempt's row in the trainee's table, as text."""
    from roboscope_gym.dataset.durability import append_note

    root = tmp_path / "alice"
    shutil.copytree(datasets[0], root)
    append_note(root, {"episode_index": 1, "text": "steady <i>grip</i>; watch the depth", "by": "instructor",
                       "written_at": "2026-01-02T03:04:05+00:00"})
    text = R.render_html(R.build_report([root]))
    rows = re.findall(r"<tr[^>]*>.*?</tr>", text[text.index('id="scores-alice--tissue_press"'):], re.S)
    keys = [re.search(r'data-(?:episode|note-for)="([^"]+)"', r) for r in rows]
    notes = [r for r in rows if 'class="note"' in r]
    assert len(notes) == 1 and "steady &lt;i&gt;grip&lt;/i&gt;; watch the depth" in notes[0]
    assert "instructor, 2026-01-02 03:04" in notes[0]
    i = rows.index(notes[0])
    assert keys[i][1] == keys[i - 1][1] == "alice#1"  # right under the attempt it is about
