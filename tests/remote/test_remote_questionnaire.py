"""The questionnaires on the remote console: asked on the operator's page once the session is over,
answered with a POST that the server checks (the item and what it allows, for a bad sheet) and
stores with the dataset; through FastAPI's TestClient here, and once end to end in Chromium against
a real uvicorn server on loopback."""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

from roboscope_gym.dataset.durability import EPISODE_META, read_questionnaires
from roboscope_gym.remote.app import create_app
from roboscope_gym.remote.device import WebKeyboard
from roboscope_gym.remote.hub import Hub
from roboscope_gym.remote.settings import new_tokens

NEUTRAL = {str(k): 3 for k in range(1, 11)}


def _dataset(root, n):
    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text("{}")
    (root / EPISODE_META).write_text("".join(json.dumps({"episode_index": k, "seed": k}) + "\n" for k in range(n)))
    return root


async def _nothing(_):
    return None


def _client(tmp_path, questionnaires=("sus", "tlx")):
    root = _dataset(tmp_path / "ds", 2)
    hub = Hub(WebKeyboard(0.1), new_tokens(), {"task": "peg_transfer", "trainee": "ana"}, notes_root=root,
              questionnaires=questionnaires)
    return hub, TestClient(create_app(hub)), root


def _post(client, hub, role, body):
    return client.post(f"/api/questionnaire?token={hub.tokens[role]}", json=body)


def _messages(page, kind):
    return [json.loads(m) for m in page.outbox if json.loads(m)["type"] == kind]


def test_the_operator_answers_at_the_session_end_and_the_server_checks_and_stores(tmp_path):
    hub, client, root = _client(tmp_path)
    r = _post(client, hub, "operator", {"instrument": "sus", "answers": NEUTRAL})
    assert r.status_code == 409 and "session's end" in r.json()["error"]  # not asked while the session runs
    early = hub.join("operator", _nothing, _nothing)
    hub.ask_questionnaires([0, 1])
    (asked,) = _messages(early, "questionnaire")
    assert [f["id"] for f in asked["forms"]] == ["sus", "tlx"] and asked["episodes"] == [0, 1]
    assert len(asked["forms"][0]["items"]) == 10 and asked["forms"][1]["items"][3]["low_label"] == "perfect"
    hub.leave(early)
    late = hub.join("operator", _nothing, _nothing)  # a page that comes (back) later is asked too
    assert [f["id"] for f in _messages(late, "questionnaire")[0]["forms"]] == ["sus", "tlx"]
    assert _messages(hub.join("observer", _nothing, _nothing), "questionnaire") == []

    r = _post(client, hub, "supervisor", {"instrument": "sus", "answers": NEUTRAL})
    assert r.status_code == 403 and "only the operator" in r.json()["error"]
    r = _post(client, hub, "operator", {"instrument": "sus", "answers": {**NEUTRAL, "7": 9}})
    assert r.status_code == 422 and "item 7" in r.json()["error"] and "1 (strongly disagree) to 5" in r.json()["error"]
    r = _post(client, hub, "operator", {"instrument": "sus", "answers": {k: v for k, v in NEUTRAL.items() if k != "4"}})
    assert r.status_code == 422 and "item 4" in r.json()["error"] and "not answered" in r.json()["error"]
    assert read_questionnaires(root) == ([], [])  # nothing stored for a bad sheet
    assert client.post(f"/api/questionnaire?token={hub.tokens['operator']}", content=b"{no").status_code == 400
    assert client.post("/api/questionnaire", json={"instrument": "sus"}).status_code == 403  # no token

    r = _post(client, hub, "operator", {"instrument": "sus", "answers": NEUTRAL})
    assert r.status_code == 200 and r.json()["score"] == {"sus": 50.0} and r.json()["pending"] == ["tlx"]
    r = _post(client, hub, "operator", {"instrument": "sus", "answers": NEUTRAL})
    assert r.status_code == 409 and "already answered" in r.json()["error"]
    r = _post(client, hub, "operator", {"instrument": "tlx", "skipped": True})
    assert r.status_code == 200 and r.json()["status"] == "skipped" and r.json()["pending"] == []
    records, problems = read_questionnaires(root)
    assert not problems and [(x["instrument"], x["status"], x["mode"], x["by"], x["trainee"], x["episodes"])
                             for x in records] == [("sus", "answered", "remote", "operator", "ana", [0, 1]),
                                                   ("tlx", "skipped", "remote", "operator", "ana", [0, 1])]
    assert records[1]["answers"] is None
    assert hub.status()["questionnaire"] == {"pending": [], "done": {"sus": "answered", "tlx": "skipped"}}


def test_nothing_is_asked_without_questionnaires_or_without_a_saved_episode(tmp_path):
    hub, client, _ = _client(tmp_path, questionnaires=())
    hub.ask_questionnaires([0])
    assert hub.survey is None and hub.status()["questionnaire"] is None
    hub, client, _ = _client(tmp_path / "b", questionnaires=("tlx",))
    page = hub.join("operator", _nothing, _nothing)
    hub.ask_questionnaires([])
    assert hub.survey is None and _messages(page, "questionnaire") == []
    r = _post(client, hub, "operator", {"instrument": "tlx", "skipped": True})
    assert r.status_code == 409


@pytest.mark.browser
@pytest.mark.slow
@pytest.mark.xdist_group("remote_browser")
def test_the_operators_page_shows_the_form_at_the_session_end_in_chromium():
    """A real console (uvicorn on loopback): the operator starts the one attempt, which ends at its
    time limit; the session is over and the page shows SUS (radio buttons), then NASA-TLX (ranges);
    a sheet with an item left out is refused naming it, the rest is sent and stored."""
    from conftest import CHROMIUM, playwright_or_skip

    from roboscope_gym.remote.serve import RemoteConsole, ServeConfig

    pw = playwright_or_skip("the console's questionnaire")
    tmp = Path(tempfile.mkdtemp(prefix="roboscope-survey-"))
    # the screenshots for a person to look at: kept where ROBOSCOPE_ARTEFACTS points
    shots = Path(os.environ.get("ROBOSCOPE_ARTEFACTS") or tmp)
    shots.mkdir(parents=True, exist_ok=True)
    cfg = ServeConfig(task="peg_transfer", port=0, root=tmp / "session", trainee="remote-ana", episodes=1,
                      episode_time_s=1.0, image_size=(120, 160), twin_size=(120, 160), twin_fps=2.0, scorecard_s=0.0,
                      questionnaires=("sus", "tlx"))
    rc = RemoteConsole(cfg).start()
    try:
        with pw.sync_playwright() as p:
            b = p.chromium.launch(executable_path=str(CHROMIUM), args=["--headless=new", "--no-sandbox",
                                                                       "--disable-gpu", "--disable-dev-shm-usage"])
            tab = b.new_context(viewport={"width": 1200, "height": 900}).new_page()
            errors: list[str] = []
            tab.on("pageerror", lambda e: errors.append(str(e)))
            tab.goto(rc.urls["operator"])

            def wait(expr, timeout=120.0):
                t_end = time.monotonic() + timeout
                while not tab.evaluate(expr):
                    assert time.monotonic() < t_end, f"the page never reached {expr!r}"
                    time.sleep(0.05)

            wait("window.roboscope.status && window.roboscope.status.phase === 'ready' && "
                 "window.roboscope.status.driver === window.roboscope.page")
            tab.click("#start")
            wait("!document.getElementById('survey').classList.contains('hidden')")
            assert tab.inner_text("#survey-title") == "System Usability Scale (SUS)"
            assert tab.locator("#survey input[type=radio]").count() == 50
            for k in range(1, 10):  # item 10 left out
                tab.check(f"#survey input[name='q-{k}'][value='{4 if k % 2 else 2}']")
            tab.click("#survey-send")
            wait("document.getElementById('survey-error').textContent.includes('item 10')")
            assert "not answered" in tab.inner_text("#survey-error")
            assert tab.locator("#survey fieldset.missing").get_attribute("data-item") == "10"
            tab.screenshot(path=str(shots / "remote-sus-missing-item.png"), full_page=True)
            tab.check("#survey input[name='q-10'][value='2']")
            tab.click("#survey-send")
            wait("document.getElementById('survey-title').textContent.includes('NASA')")
            ranges = tab.locator("#survey input[type=range]")
            assert ranges.count() == 6
            for k in range(6):
                ranges.nth(k).focus()
                for _ in range(k):
                    tab.keyboard.press("ArrowRight")  # 50, 55, 60, ...
                if k == 0:
                    tab.keyboard.press("ArrowLeft")
                    tab.keyboard.press("ArrowRight")  # moved back to 50: set
            tab.screenshot(path=str(shots / "remote-tlx.png"), full_page=True)
            tab.click("#survey-send")
            wait("!document.getElementById('survey-done').classList.contains('hidden')")
            tab.screenshot(path=str(shots / "remote-done.png"))
            assert errors == []
            b.close()
        records, problems = read_questionnaires(cfg.root)
        assert not problems
        sus, tlx = records
        assert sus["score"] == {"sus": 75.0} and sus["trainee"] == "remote-ana" and sus["episodes"] == [0]
        assert tlx["answers"] == {"mental": 50, "physical": 55, "temporal": 60, "performance": 65, "effort": 70,
                                  "frustration": 75}
        assert rc.questionnaires_left() == []
    finally:
        rc.stop()
        shutil.rmtree(tmp, ignore_errors=True)
