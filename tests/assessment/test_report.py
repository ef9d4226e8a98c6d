"""The instructor's report (`roboscope report`): the library's numbers on the page, the page in a
real headless browser (Debian's Chromium through Playwright: drawn, no error, no network request),
the terminal summary, and bad inputs (a message, a non-zero exit, nothing written)."""

from __future__ import annotations

import json
import re
import os
import shutil
from html.parser import HTMLParser
from pathlib import Path

import pytest
from dataclasses import replace

import numpy as np
from conftest import CHROMIUM, playwright_or_skip

from roboscope_gym.assessment import findings as F
from roboscope_gym.assessment import report as R
from roboscope_gym.assessment import scores as S
from roboscope_gym.assessment.episode import load_episodes
from roboscope_gym.assessment.synthetic import sample_subject, synthetic_device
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
    """TissuePress, 48 x 64 camera in H.264, about 20 s in all: two finished episodes of "alice", a
    synthetic trainee of expert level (a stand-in for a person: her own attempts), one of "bob" driven
    by the scripted expert and cut at 4 s (not finished: score 0, fail; not bob's own)."""
    base = tmp_path_factory.mktemp("report")
    roots = []
    for who, n, cap, seed in (("alice", 2, 10.0, 0), ("bob", 1, 4.0, 5)):
        cfg = SessionConfig(task="tissue_press", root=base / who, episodes=n, device="expert", realtime=False,
                            episode_time_s=cap, image_size=(48, 64), trainee=who, seed=seed, vcodec="h264")
        env = make_env(cfg)
        device = synthetic_device(env, sample_subject("expert", 1)) if who == "alice" else expert_device(env)
        record_session(replace(cfg, device=device.name), device, env=env)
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
            # the trainees' sections are closed: only the class view's figure is drawn
            tab.wait_for_function("() => !!document.querySelector('#plot-class-tissue_press .main-svg')",
                                  timeout=60_000)
            closed = tab.evaluate("""() => [...document.querySelectorAll('details.group')].map(d => d.open)""")
            assert closed == [False, False]
            assert tab.evaluate("() => document.querySelectorAll('.main-svg').length") > 0
            assert not tab.evaluate("() => !!document.querySelector('#plot-paths-alice--tissue_press .main-svg')")
            tab.click("button[data-all=open]")
            tab.wait_for_function(drawn, timeout=60_000)
            tab.wait_for_timeout(500)  # WebGL's first frame
            plots = tab.evaluate("""() => [...document.querySelectorAll('.plotly-graph-div')].map(d => ({
                id: d.id, svg: !!d.querySelector('.main-svg'), traces: d.querySelectorAll('.trace, .scatterlayer path').length,
                gl: !!d.querySelector('.gl-container canvas, canvas'), h: d.getBoundingClientRect().height}))""")
            shown = tab.evaluate("""() => Object.fromEntries([...document.querySelectorAll('td[data-episode]')]
                .map(td => [td.className.split(' ').pop() + '|' + td.dataset.episode, td.textContent]))""")
            # the attempt's video, from the dataset, plays in the page (offline: file:// only)
            video = tab.evaluate("""async () => { const v = document.querySelector('#group-alice--tissue_press video');
                await v.play(); await new Promise(r => setTimeout(r, 700));
                return {ready: v.readyState, t: v.currentTime, d: v.duration, w: v.videoWidth, src: v.src}; }""")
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
    assert video["ready"] >= 2 and video["t"] > 0.1 and video["w"] == 64, video
    assert video["d"] == pytest.approx(float(want["alice#1"]["time"]), abs=0.05), video
    assert "/report_files/alice--tissue_press-2-endoscope.mp4" in video["src"]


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
    # bob's one attempt was driven by the scripted expert: shown, not counted (changed: it counted as his)
    assert "0/0" in bob and "fail (not counted)" in bob and "4.00 / 8.8 s" in bob
    assert "not counted: attempts driven by the scripted expert" in r.output
    assert "reference is synthetic (scripted experts, 8 episodes)" in r.output and "no scorer given" in r.output


def test_the_cli_writes_the_page_with_a_scorer(datasets, tmp_path, monkeypatch):
    monkeypatch.setattr(R, "load_scorer", lambda path: StandIn())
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


def _with_info(root: Path, dest: Path, **kw) -> Path:
    shutil.copytree(root, dest)
    info = json.loads((dest / "meta/info.json").read_text())
    (dest / "meta/info.json").write_text(json.dumps({**info, **kw}))
    return dest


BAD = {
    "fps 0": (lambda root, tmp: _with_info(root, tmp / "fps0", fps=0), [], "fps 0 is not a frame rate"),
    "fps a string": (lambda root, tmp: _with_info(root, tmp / "fpss", fps="25"), [], "fps '25' is not a frame rate"),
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


def _tree(top: Path) -> dict[str, bytes]:
    return {str(p.relative_to(top)): p.read_bytes() for p in sorted(top.rglob("*")) if p.is_file()}


def test_no_command_writes_inside_a_dataset_it_reads(datasets, tmp_path):
    """`report DS --out DS/meta/info.json` overwrote the dataset's info.json with the page and
    exited 0. Every command that reads a dataset and writes an output refuses an output inside
    it (checked before anything is read), and the dataset is byte for byte the same."""
    from typer.testing import CliRunner

    from roboscope_gym.cli import app

    root = shutil.copytree(datasets[0], tmp_path / "alice")
    before = _tree(root)
    runs = {
        "report over info.json": ["report", root, "--out", root / "meta" / "info.json"],
        "report into the dataset": ["report", root, "--out", root / "report.html"],
        "report, second dataset": ["report", datasets[1], root, "--out", root / "meta" / "r.html"],
        "replay's plot": ["replay", "--root", root, "--out", root / "plots"],
        "score reference": ["score", "reference", "--task", "tissue_press", "--data", root, "--out", root / "meta" / "ref.json"],
        "score train": ["score", "train", root, "--out", root / "scorer"],
        "score eval": ["score", "eval", root, "--out", root / "meta"],
    }
    for name, args in runs.items():
        r = CliRunner().invoke(app, [str(a) for a in args])
        assert r.exit_code == 2 and "is inside the dataset" in r.output and "nothing was written" in r.output, \
            (name, r.output)
    assert _tree(root) == before


def test_text_escapes_control_characters_from_the_dataset(datasets, tmp_path):
    """A trainee's name with ANSI escape sequences (clear the screen, red) was printed raw by
    `report --text`; and square brackets were read as rich markup. Both are shown as text."""
    root = shutil.copytree(datasets[0], tmp_path / "alice")
    meta = root / "meta/roboscope_episodes.jsonl"
    lines = [json.loads(x) for x in meta.read_text().splitlines()]
    name = "\x1b[2J\x1b[31mmallory[/]\x07\u202e"
    meta.write_text("".join(json.dumps({**x, "trainee": name}) + "\n" for x in lines))
    r = _run(root, "--text")
    assert r.exit_code == 0 and r.exception is None, r.output
    assert not any(c in r.output for c in "\x1b\x07\u202e"), repr(r.output)
    row = next(x for x in r.output.splitlines() if "mallory" in x)
    assert "\\x1b[2J\\x1b[31mmallory[/]\\x07\\u202e" in row, row


def test_json_lines_that_are_not_objects_are_skipped(datasets, tmp_path):
    """JSON lines that are not objects (a list, a number, null) in meta/roboscope_episodes.jsonl
    gave a traceback (TypeError); they are skipped, the episodes reported."""
    root = shutil.copytree(datasets[0], tmp_path / "alice")
    meta = root / "meta/roboscope_episodes.jsonl"
    meta.write_text(meta.read_text() + '[1, 2]\n3\nnull\n"x"\n')
    r = _run(root, "--text")
    assert r.exit_code == 0 and r.exception is None, r.output
    assert "2/2" in next(x for x in r.output.splitlines() if "alice" in x), r.output


# --- what the verdicts mean, who drove, the videos, a class of twelve --------------------------------


class Rows(HTMLParser):
    """Every table row of the page as (the row's attributes, [(cell attributes, cell text)])."""

    def __init__(self):
        super().__init__()
        self.rows, self._row, self._cell = [], None, None

    def handle_starttag(self, tag, attrs):
        if tag == "tr":
            self._row = (dict(attrs), [])
            self.rows.append(self._row)
        elif tag in ("td", "th") and self._row is not None:
            self._cell = [dict(attrs), ""]
            self._row[1].append(self._cell)

    def handle_data(self, data):
        if self._cell is not None:
            self._cell[1] += data

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self._cell = None


def _rows(text: str) -> list[tuple[dict, list]]:
    p = Rows()
    p.feed(text)
    return p.rows


def test_units_agree_with_the_names(page):
    """A metric shown in mm is named in mm (`rcm_error_rms_m` was shown in mm under its name in m)."""
    rows = [r for r in _rows(page.read_text()) if "data-metric" in r[0]]
    assert rows
    suffix = {"mm": ("_mm",), "mm/s": ("_mm_s",), "s": ("_s",), "N": ("_N",)}
    seen = set()
    for attrs, cells in rows:
        shown, unit = cells[0][1], next(t for a, t in cells if "unit" in (a.get("class") or "").split())
        base = shown.split(".")[0]
        seen.add(unit)
        assert not base.endswith(("_m", "_m_s")), (shown, unit)
        if unit in suffix:
            assert base.endswith(suffix[unit]), (shown, unit)
        if attrs["data-metric"].startswith("rcm_error_rms_m"):
            assert shown.startswith("rcm_error_rms_mm") and unit == "mm"
    assert {"mm", "mm/s", "s", "N"} <= seen


def test_attempts_not_the_trainees_own_are_labelled_and_left_out(datasets, page, tmp_path):
    rep = R.build_report(datasets)
    bob = next(g for g in rep.groups if g.trainee == "bob")
    assert bob.attempts[0].not_own == ["driven by the scripted expert"]
    assert bob.own == [] and bob.best is None and bob.passes == 0 and bob.pass_rate is None
    text = page.read_text()
    row = next(r for r in _rows(text) if r[0].get("data-episode") == "bob#0")
    assert row[0]["class"] == "notown"
    cells = {(a.get("class") or "").split()[-1]: t for a, t in row[1] if a.get("class")}
    assert cells["counted"] == "no: driven by the scripted expert"
    assert cells["device"] == "expert / onsite" and cells["outcome"] == "presses held 0 of 3"
    assert cells["completion"] == "0" and cells["ended"] == "time ran out"
    # the class view counts the trainee's own attempts only
    klass = {r[0]["data-trainee"]: r for r in _rows(text) if r[0].get("data-task") and "data-episode" not in r[0]
             and r[0].get("data-trainee")}
    bob_cells = {(a.get("class") or "").split()[-1]: t for a, t in klass["bob"][1] if a.get("class")}
    assert bob_cells["attempts"] == "0" and bob_cells["notcounted"] == "1" and bob_cells["best"] == "n/a"
    alice_cells = {(a.get("class") or "").split()[-1]: t for a, t in klass["alice"][1] if a.get("class")}
    assert alice_cells["attempts"] == "2" and alice_cells["passrate"] == "2 (100 %)"
    # a supervisor's takeover (a field of the remote console's recordings; older lines have none)
    copy = tmp_path / "alice"
    shutil.copytree(datasets[0], copy)
    meta = copy / "meta" / "roboscope_episodes.jsonl"
    lines = [json.loads(x) for x in meta.read_text().splitlines()]
    assert all(x.get("interventions") is None for x in lines)  # none recorded (the field is null)
    lines[1]["interventions"] = [{"kind": "takeover", "t_s": 2.0}]
    meta.write_text("".join(json.dumps(x) + "\n" for x in lines))
    g = R.build_report([copy]).groups[0]
    assert [a.own for a in g.attempts] == [True, False] and g.passes == 1 and g.best.number == 1
    assert g.attempts[1].not_own == ["the supervisor took over at 2.0 s"]
    assert g.proficiency == F.proficiency_progress([True])
    lines[1]["interventions"] = "takeover"
    meta.write_text("".join(json.dumps(x) + "\n" for x in lines))
    with pytest.raises(R.AssessmentError, match="'interventions' must be a list"):
        R.build_report([copy])


def test_the_focus_areas_say_what_cost_most_first(datasets):
    rep = R.build_report(datasets)
    alice = next(g for g in rep.groups if g.trainee == "alice")
    found = [a.score.findings for a in alice.own]
    assert alice.focus == F.focus_areas(found)
    text = R.render_html(rep)
    box = text[text.index('id="focus-alice--tissue_press"'):]
    box = box[: box.index("</div>")]
    for f in alice.focus:
        assert R.html.escape(R._cap(f.line()), quote=True) in box
    bob = text[text.index('id="focus-bob--tissue_press"'):]
    assert "No attempt of the trainee" in bob[: bob.index("</div>")]
    # an unfinished attempt's findings start with the task not finished, in the task's words
    first = next(g for g in rep.groups if g.trainee == "bob").attempts[0].findings[0]
    assert first.kind == "outcome" and first.text.startswith("presses held 0 of 3, time ran out")


def test_the_attempts_videos_are_written_beside_the_page(datasets, page):
    import av

    from roboscope_gym.dataset.durability import episode_videos
    from roboscope_gym.dataset.video import write_segment

    folder = R.videos_folder(page)
    assert folder == page.with_name("report_files")
    names = sorted(p.name for p in folder.iterdir())
    assert names == ["alice--tissue_press-1-endoscope.mp4", "alice--tissue_press-2-endoscope.mp4",
                     "bob--tissue_press-1-endoscope.mp4"]
    text = page.read_text()
    for ep in [*load_episodes(datasets[0]), *load_episodes(datasets[1])]:
        n = {"alice#0": 1, "alice#1": 2, "bob#0": 1}[ep.key]
        name = f"{ep.trainee}--tissue_press-{n}-endoscope.mp4"
        assert f'src="report_files/{name}" data-episode="{ep.key}"' in text
        with av.open(str(folder / name)) as c:
            s = c.streams.video[0]
            assert s.codec_context.name == "h264" and sum(1 for _ in c.decode(s)) == ep.frames
    # a stretch of a file (a dataset whose episodes share one file) is cut and encoded again
    (src, start, end), = episode_videos(datasets[0], 0).values()
    assert start == 0.0 and end == pytest.approx(load_episodes(datasets[0])[0].duration_s)
    cut = page.parent / "cut.mp4"
    assert write_segment(src, 1.0, 2.0, cut) == "cut"
    with av.open(str(cut)) as c:
        s = c.streams.video[0]
        assert sum(1 for _ in c.decode(s)) == 25 and float(s.duration * s.time_base) == pytest.approx(1.0)
    with pytest.raises(ValueError, match="no frame between"):
        write_segment(src, 100.0, 101.0, page.parent / "none.mp4")
    # a folder of that name with other files in it is not the report's to replace
    other = page.parent / "mine.html"
    (page.parent / "mine_files").mkdir()
    (page.parent / "mine_files" / "notes.txt").write_text("mine")
    r = _run(datasets[0], "--out", other)
    assert r.exit_code != 0 and "error: " in r.output and "holds more than a report's videos" in r.output, r.output
    assert not other.exists() and sorted(p.name for p in (page.parent / "mine_files").iterdir()) == ["notes.txt"]


def _class_of(n: int) -> R.Report:
    """A class of `n` synthetic trainees (in memory: no dataset), 2 attempts each at target_touch,
    from brisk and finished to slow and not finished."""
    from testing_helpers import synthetic

    eps = []
    for k in range(n):
        for j in range(2):
            done = k % 3 != 2
            ep = synthetic("target_touch", n=900 + 60 * k, speed=0.012, success=done,
                           end_reason="done" if done else "time", task_metrics={"targets_touched": 4.0 if done else 2.0})
            ep.trainee, ep.index, ep.device, ep.mode = f"trainee-{k:02d}", 2 * k + j, "keyboard", "onsite"
            ep.recorded_at = f"2026-12-2{j}T10:{k:02d}:00+00:00"
            eps.append(ep)
    return R.report_from_episodes(eps)


def test_a_class_of_twelve_is_one_table_with_its_pass_rate_and_percentiles():
    rep = _class_of(12)
    text = R.render_html(rep)
    rows = [r for r in _rows(text) if r[0].get("data-task") == "target_touch" and "data-episode" not in r[0]
            and r[0].get("data-trainee")]
    assert len(rows) == 12
    bests = [R.shown_score(g.best) for g in rep.groups]
    for attrs, cells in rows:
        g = next(x for x in rep.groups if x.trainee == attrs["data-trainee"])
        c = {(a.get("class") or "").split()[-1]: (a, t) for a, t in cells if a.get("class")}
        assert c["percentile"][1] == R.fmt(R.percentile_rank(R.shown_score(g.best), bests), 0)
        assert c["passrate"][1] == f"{g.passes} ({R._pct(g.pass_rate)})"
    # sorted by the best score, highest first
    shown = [float(next(t for a, t in cells if "best" in (a.get("class") or ""))) for _, cells in rows]
    assert shown == sorted(shown, reverse=True)
    summary = text[text.index('class="class-summary"'):]
    summary = summary[: summary.index("</p>")]
    passes = sum(g.passes for g in rep.groups)
    assert "12 trainee(s)</b>, 24 own attempts" in summary and f"passed {passes} (" in summary
    p10, p50, p90 = np.percentile(bests, [10, 50, 90])
    assert f"10th percentile {R.fmt(p10)}, median {R.fmt(p50)}, 90th {R.fmt(p90)}" in summary
    # every trainee's section folded: no <details ... open>
    assert text.count('<details class="group"') == 12 and "<details class=\"group\" open" not in text


@pytest.mark.browser
def test_a_class_of_twelve_stays_usable_in_a_browser(tmp_path):
    """The page of 12 trainees: a few screens with every section closed, the class table sorts on a
    click, a trainee's link opens their section and draws its figures, no error."""
    pw = playwright_or_skip("the class view's browser test")
    out = tmp_path / "class.html"
    R.write_html(_class_of(12), out)
    errors = []
    with pw.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path=str(CHROMIUM),
                                                   args=CHROMIUM_ARGS, headless=True,
                                                   viewport={"width": 1280, "height": 1000})
        try:
            tab = ctx.new_page()
            tab.on("pageerror", lambda e: errors.append(str(e)))
            tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            tab.goto(out.as_uri())
            tab.wait_for_function("() => !!document.querySelector('#plot-class-target_touch .main-svg')",
                                  timeout=60_000)
            height = tab.evaluate("() => document.body.scrollHeight")
            order = ("() => [...document.querySelectorAll('#class-target_touch tbody tr')].map(r => "
                     "[r.dataset.trainee, parseFloat(r.querySelector('td.percentile').dataset.value)])")
            first = tab.evaluate(order)
            tab.click("#class-target_touch th:has-text('percentile')")  # highest first, then lowest first
            desc = tab.evaluate(order)
            tab.click("#class-target_touch th:has-text('percentile')")
            asc = tab.evaluate(order)
            tab.click("#class-target_touch th:has-text('trainee')")
            names = tab.evaluate(order)
            tab.click("#class-target_touch a[href='#group-trainee-05--target_touch']")
            tab.wait_for_function("() => !!document.querySelector('#plot-paths-trainee-05--target_touch .main-svg')",
                                  timeout=60_000)
            opened = tab.evaluate("() => [...document.querySelectorAll('details.group')].filter(d => d.open)"
                                  ".map(d => d.id)")
            tab.screenshot(path=str(tmp_path / "class.png"))
        finally:
            ctx.close()
    assert not errors, errors
    assert height < 5000, height  # about four screens (every trainee's section open: some fifty)
    assert len(first) == 12 and sorted(asc) == sorted(first) == sorted(desc) and asc != first
    assert [v for _, v in asc] == sorted(v for _, v in first)
    assert [v for _, v in desc] == sorted((v for _, v in first), reverse=True)
    assert [n for n, _ in names] == sorted((n for n, _ in first), reverse=True)
    assert opened == ["group-trainee-05--target_touch"]
    if os.environ.get("ROBOSCOPE_ARTEFACTS"):
        dest = Path(os.environ["ROBOSCOPE_ARTEFACTS"])
        dest.mkdir(parents=True, exist_ok=True)
        shutil.copy(tmp_path / "class.png", dest / "report-class.png")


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


def _with_questionnaires(datasets, tmp_path) -> list[Path]:
    """Copies of the two datasets with questionnaires: alice SUS 77.5 and a TLX, bob SUS 50 then a
    skipped TLX and a line cut off by a kill."""
    from roboscope_gym.assessment.questionnaires import response
    from roboscope_gym.dataset.durability import QUESTIONNAIRES, append_questionnaire

    roots = []
    for src in datasets:
        root = tmp_path / src.name
        shutil.copytree(src, root)
        roots.append(root)
    alice, bob = roots
    sus = dict(zip(map(str, range(1, 11)), (4, 2, 4, 1, 5, 2, 3, 3, 4, 1)))
    tlx = {"mental": 70, "physical": 20, "temporal": 55, "performance": 30, "effort": 65, "frustration": 40}
    append_questionnaire(alice, response("sus", sus, trainee="alice", episodes=[0, 1], mode="onsite"))
    append_questionnaire(alice, response("tlx", tlx, trainee="alice", episodes=[0, 1], mode="onsite"))
    append_questionnaire(bob, response("sus", {str(k): 3 for k in range(1, 11)}, trainee="bob", episodes=[0],
                                       mode="remote"))
    append_questionnaire(bob, response("tlx", None, trainee="bob", episodes=[0], mode="remote"))
    with open(bob / QUESTIONNAIRES, "a", encoding="utf-8") as f:
        f.write('{"instrument": "sus", "ans')
    return roots


def test_the_questionnaire_section_shows_sus_and_raw_tlx_and_is_absent_without_answers(datasets, tmp_path):
    roots = _with_questionnaires(datasets, tmp_path)
    rep = R.build_report(roots)
    text = R.render_html(rep)
    section = text[text.index('<section id="questionnaires"'):]
    section = section[: section.index("</section>")]
    # class: SUS mean of 77.5 and 50, median the same (n = 2), "good" (nearest Bangor et al.'s 71.4)
    assert "mean 63.8, median 63.8, n = 2 (range 50.0–77.5)" in section and "<b>good</b>" in section
    assert "Raw NASA-TLX" in section and "mean 46.7, n = 1" in section  # (70+20+55+30+65+40) / 6
    assert "1 questionnaire(s) skipped" in section
    rows = {a["data-trainee"]: cells for a, cells in _rows(section) if a.get("data-trainee")}
    alice = {(a.get("class") or "").split()[-1]: t for a, t in rows["alice"] if a.get("class")}
    assert alice["sus"] == "77.5" and alice["band"] == "good" and alice["rawtlx"] == "46.7"
    assert alice["tlx-performance"] == "30" and alice["tlx-mental"] == "70"
    bob = {(a.get("class") or "").split()[-1]: t for a, t in rows["bob"] if a.get("class")}
    assert bob["sus"] == "50.0" and bob["band"] == "OK" and bob["rawtlx"] == "–"
    assert 'id="plot-sus"' in section and 'id="plot-tlx"' in section
    assert len(rep.questionnaire_problems) == 1 and "line 3" in rep.questionnaire_problems[0]
    assert 'class="warnnote questionnaire-problem"' in section
    assert 'href="#questionnaires"' in text
    _, said = R.text_tables(rep)  # the terminal's summary says them too
    assert "questionnaires: SUS mean 63.8, median 63.8, n = 2 (good, Bangor et al. 2009)" in said
    assert "questionnaires: Raw NASA-TLX mean 46.7, n = 1" in said and any("line 3" in x for x in said)
    # the trainee filter keeps only that trainee's answers
    only = R.render_html(R.build_report(roots, trainee="bob"))
    assert "n = 1 (range 50.0–50.0)" in only and "alice" not in only.split('id="questionnaires"')[1][:4000]
    # without questionnaires: no section, no link
    plain = R.render_html(R.build_report(datasets))
    assert 'id="questionnaires"' not in plain and 'href="#questionnaires"' not in plain


@pytest.mark.browser
def test_the_questionnaire_section_draws_in_a_browser(datasets, tmp_path):
    pw = playwright_or_skip("the report's questionnaire section")
    out = tmp_path / "study.html"
    R.write_html(R.build_report(_with_questionnaires(datasets, tmp_path)), out)
    # the screenshot for a person to look at: kept where ROBOSCOPE_ARTEFACTS points (as the class view's)
    shots = Path(os.environ.get("ROBOSCOPE_ARTEFACTS") or tmp_path)
    shots.mkdir(parents=True, exist_ok=True)
    errors = []
    with pw.sync_playwright() as p:
        ctx = p.chromium.launch_persistent_context(str(tmp_path / "profile"), executable_path=str(CHROMIUM),
                                                   args=CHROMIUM_ARGS, headless=True,
                                                   viewport={"width": 1280, "height": 1000})
        try:
            tab = ctx.new_page()
            tab.on("pageerror", lambda e: errors.append(str(e)))
            tab.on("console", lambda m: errors.append(m.text) if m.type == "error" else None)
            tab.goto(out.as_uri() + "#questionnaires")
            tab.wait_for_function("() => !!document.querySelector('#plot-tlx .main-svg') && "
                                  "!!document.querySelector('#plot-sus .main-svg')", timeout=60_000)
            bars = tab.evaluate("() => document.querySelectorAll('#plot-tlx .bars .point').length")
            tab.locator("#questionnaires").screenshot(path=str(shots / "report-questionnaires.png"))
        finally:
            ctx.close()
    assert not errors, errors
    assert bars == 6
