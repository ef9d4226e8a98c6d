"""The off-site console's parts without a browser: the message schemas, the rate limit, the browser's
keyboard (watchdog, drops, the emergency stop, acks) and the hub's roles and lock."""

import asyncio
import json

import numpy as np
import pytest

from roboscope_gym.remote import protocol as P
from roboscope_gym.remote.device import WebKeyboard
from roboscope_gym.remote.hub import ROLES, Hub, to_json
from roboscope_gym.remote.settings import new_tokens
from roboscope_gym.teleop.device import NEXT


class Clock:
    def __init__(self, t: float = 100.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


# --- messages ----------------------------------------------------------------------------------------


@pytest.mark.parametrize("text", [
    '{"type": "hb", "t": 1.5}',
    '{"type": "key", "key": "w", "down": true, "t": 3.0, "id": 7}',
    '{"type": "key", "key": "lctrl", "down": false, "t": 3.0, "id": 8}',
    '{"type": "speed", "tool": 1, "value": 0.3}',
    '{"type": "episode", "event": "rerecord"}',
    '{"type": "estop"}', '{"type": "take_lock"}',
    '{"type": "view", "azimuth": 120, "elevation": -20, "distance": 1.0}',
    '{"type": "latency", "rtt": 1.2, "fps": 25}',
])
def test_valid_messages_parse(text):
    assert P.parse(text).type == json.loads(text)["type"]


@pytest.mark.parametrize("text, why", [
    ("{bad", "json"),
    ('{"type": "teleport", "x": 1}', "type"),
    ('{"type": "key", "key": "z", "down": true, "t": 1, "id": 1}', "key"),  # not a Table I key
    ('{"type": "key", "key": "w", "down": true, "t": 1, "id": 1, "extra": 0}', "extra"),
    ('{"type": "speed", "tool": 2, "value": 0.5}', "tool"),
    ('{"type": "speed", "tool": 0, "value": NaN}', "value"),
    ('{"type": "speed", "tool": 0, "value": 5}', "value"),
    ('{"type": "hb", "t": -1}', "t"),
    ('[1, 2, 3]', "not an object"),
    ('{"type": "view", "azimuth": 0, "elevation": 120, "distance": 1}', "elevation"),
])
def test_malformed_messages_are_refused_with_a_reason(text, why):
    with pytest.raises(P.BadMessage) as e:
        P.parse(text)
    assert str(e.value)


def test_oversized_and_binary_messages_are_refused():
    with pytest.raises(P.BadMessage, match="at most"):
        P.parse('{"type": "hb", "t": 1, "pad": "' + "x" * 2000 + '"}')
    with pytest.raises(P.BadMessage, match="binary"):
        P.parse(b"\x00\x01")


def test_rate_limit_allows_bursts_then_the_rate():
    clock = Clock(0.0)
    rl = P.RateLimit(rate=10.0, burst=5.0, clock=clock)
    assert [rl.allow() for _ in range(7)] == [True] * 5 + [False] * 2
    clock.t = 0.25  # 2.5 tokens back
    assert [rl.allow() for _ in range(3)] == [True, True, False]
    assert rl.dropped == 3
    with pytest.raises(ValueError):
        P.RateLimit(rate=0)


def test_frame_header_round_trip():
    h = P.frame_header(P.TWIN, 1234.5, 2**32 + 3)
    assert len(h) == P.FRAME_HEADER_BYTES == 13
    assert P.read_frame_header(h) == (P.TWIN, 1234.5, 3)


# --- the browser's keyboard ------------------------------------------------------------------------


def test_keys_of_the_driver_only_move_the_tool():
    clock = Clock()
    kb = WebKeyboard(0.1, clock)
    kb.set_driver(1)
    assert not kb.key(2, "w", True, 1)  # another page: not heard
    assert kb.key(1, "w", True, 1)
    inp = kb.poll()
    assert inp.action[0] == 1.0 and inp.hold == "" and inp.sample_time == clock.t
    assert kb.key(1, "d", True, 2) and kb.key(1, "w", False, 3)
    inp = kb.poll()
    assert inp.action[0] == 0.0 and inp.action[1] == 1.0


def test_stale_input_releases_every_key_so_motion_needs_a_fresh_key_down():
    clock = Clock()
    kb = WebKeyboard(0.1, clock)
    kb.set_driver(1)
    kb.key(1, "w", True, 1)
    assert kb.poll().action[0] == 1.0
    clock.t += 0.15  # no message for 150 ms (> 100 ms)
    inp = kb.poll()
    assert kb.stale and inp.action[0] == 0.0 and clock.t - inp.sample_time > 0.1  # the loop's watchdog stops the tools
    kb.heartbeat(1)  # the page is back, the key still held there: it does not move on its own
    assert kb.poll().action[0] == 0.0 and not kb.stale
    kb.key(1, "w", True, 2)  # fresh key-down
    assert kb.poll().action[0] == 1.0


def test_a_dropped_driver_stops_the_tools_at_the_next_poll_with_the_reason():
    clock = Clock()
    kb = WebKeyboard(0.1, clock)
    kb.set_driver(1)
    kb.key(1, "i", True, 1)
    assert kb.poll().action[5] == 1.0
    kb.drop(2, "not the driver")  # another page's drop changes nothing
    assert kb.poll().action[5] == 1.0
    kb.drop(1, "the operator's connection dropped")
    inp = kb.poll()
    assert inp.hold == "the operator's connection dropped" and not inp.action.any()
    assert kb.poll().hold == ""  # reported once; the input stays stale (-inf) until a driver speaks


def test_emergency_stop_holds_until_released_and_ignores_key_downs_meanwhile():
    clock = Clock()
    kb = WebKeyboard(0.1, clock)
    kb.set_driver(1)
    kb.key(1, "w", True, 1)
    kb.hold("emergency stop pressed by the supervisor")
    inp = kb.poll()
    assert inp.hold.startswith("emergency stop") and not inp.action.any()
    assert not kb.key(1, "s", True, 2)
    assert kb.poll().hold
    kb.hold("")
    assert kb.poll().hold == "" and not kb.poll().action.any()
    kb.key(1, "s", True, 3)
    assert kb.poll().action[0] == -1.0


def test_acks_carry_the_key_and_the_time_its_command_went_out():
    clock = Clock()
    kb = WebKeyboard(0.1, clock)
    called = []
    kb.on_ack = lambda: called.append(1)
    kb.set_driver(4)
    kb.key(4, "w", True, 11)
    kb.key(4, "w", True, 12)  # a repeat of a held key: no event, no ack
    clock.t += 0.003
    kb.poll()
    kb.commanded(clock.t + 0.001)
    assert list(kb.acks) == [(4, 11, 100.0, pytest.approx(100.004))] and called == [1]
    kb.commanded(clock.t + 0.009)  # nothing new taken: nothing more
    assert len(kb.acks) == 1 and called == [1]


def test_speed_and_episode_events_reach_the_loop_input():
    kb = WebKeyboard(0.1, Clock())
    kb.set_driver(1)
    assert kb.speed(1, 1, 0.3) and not kb.speed(2, 0, 0.9)
    kb.episode_event("next")
    inp = kb.poll()
    assert inp.speed_set == (None, 0.3) and inp.events == (NEXT,)


# --- the hub: roles, lock, emergency stop --------------------------------------------------------


class FakePage:
    def __init__(self):
        self.sent: list = []

    async def text(self, t):
        self.sent.append(json.loads(t))

    async def binary(self, b):
        self.sent.append(b)


def _hub():
    kb = WebKeyboard(0.1)
    return Hub(kb, new_tokens(), {"task": "t"}), kb


def _join(hub, role):
    f = FakePage()
    return hub.join(role, f.text, f.binary), f


def _outbox(page):
    return [json.loads(m) for m in page.outbox]


def test_tokens_are_per_role_random_and_compared_exactly():
    hub, _ = _hub()
    assert len(set(hub.tokens.values())) == len(ROLES)
    for role, token in hub.tokens.items():
        assert hub.role_for(token) == role and len(token) >= 32
    assert hub.role_for(None) is None and hub.role_for("") is None
    assert hub.role_for(hub.tokens["operator"] + "x") is None and hub.role_for(hub.tokens["operator"][:-1]) is None
    with pytest.raises(ValueError, match="missing"):
        Hub(WebKeyboard(), {"operator": "x"}, {})


def test_origins_are_the_pages_own_or_allowed_ones():
    hub = Hub(WebKeyboard(), new_tokens(), {}, allowed_origins=("https://trainer.example.org",))
    assert hub.origin_ok("http://127.0.0.1:8765", "127.0.0.1:8765")
    assert hub.origin_ok("https://trainer.example.org", "127.0.0.1:8765")
    assert not hub.origin_ok("http://evil.example", "127.0.0.1:8765")
    assert not hub.origin_ok(None, "127.0.0.1:8765") and not hub.origin_ok("null", "127.0.0.1:8765")
    assert not hub.origin_ok("file://127.0.0.1:8765", "127.0.0.1:8765")


def test_one_operator_drives_a_second_is_refused():
    async def go():
        hub, kb = _hub()
        op, _ = _join(hub, "operator")
        assert kb.driver == op.id and hub.status()["lock"] == "operator"
        assert "one operator at a time" in hub.admit("operator")
        obs, _ = _join(hub, "observer")
        hub.receive(obs, '{"type": "key", "key": "w", "down": true, "t": 1, "id": 1}')  # an observer cannot drive
        assert obs.bad == 1 and not kb.poll().action.any()
        hub.receive(op, '{"type": "key", "key": "w", "down": true, "t": 1, "id": 1}')
        assert kb.poll().action[0] == 1.0
        hub.leave(op)
        assert kb.driver is None and hub.admit("operator") == ""
        assert "connection dropped" in kb.poll().hold

    asyncio.run(go())


def test_the_supervisor_takes_the_lock_back_and_hands_it_back():
    async def go():
        hub, kb = _hub()
        op, _ = _join(hub, "operator")
        sup, _ = _join(hub, "supervisor")
        hub.receive(op, '{"type": "key", "key": "w", "down": true, "t": 1, "id": 1}')
        assert kb.poll().action[0] == 1.0
        hub.receive(op, '{"type": "take_lock"}')  # not the operator's to take
        assert kb.driver == op.id and op.bad == 1
        assert any("only the supervisor" in m.get("text", "") for m in _outbox(op))
        hub.receive(sup, '{"type": "take_lock"}')
        assert kb.driver == sup.id and hub.status()["lock"] == "supervisor"
        assert not kb.poll().action.any()  # the operator's held key was released
        hub.receive(op, '{"type": "key", "key": "s", "down": true, "t": 2, "id": 2}')
        assert not kb.poll().action.any()
        assert any("supervisor holds the lock" in m.get("text", "") for m in _outbox(op))
        hub.receive(sup, '{"type": "key", "key": "i", "down": true, "t": 2, "id": 3}')
        assert kb.poll().action[5] == 1.0
        hub.receive(sup, '{"type": "hand_back"}')
        assert kb.driver == op.id and not kb.poll().action.any()
        hub.receive(sup, '{"type": "take_lock"}')
        hub.leave(sup)  # the supervisor's page drops while it holds the lock: the operator does not get it back
        assert kb.driver is None and hub.status()["lock"] == "supervisor"
        hub.receive(op, '{"type": "key", "key": "w", "down": true, "t": 3, "id": 4}')
        assert not kb.poll().action.any()
        sup2, _ = _join(hub, "supervisor")
        hub.receive(sup2, '{"type": "hand_back"}')
        assert kb.driver == op.id

    asyncio.run(go())


def test_only_the_supervisor_releases_the_emergency_stop():
    async def go():
        hub, kb = _hub()
        op, _ = _join(hub, "operator")
        sup, _ = _join(hub, "supervisor")
        hub.receive(op, '{"type": "estop"}')
        assert hub.status()["estop"] == "operator" and kb.poll().hold.startswith("emergency stop pressed by the operator")
        hub.receive(op, '{"type": "release_estop"}')
        assert hub.status()["estop"] == "operator" and kb.held
        hub.receive(sup, '{"type": "release_estop"}')
        assert hub.status()["estop"] == "" and kb.poll().hold == ""

    asyncio.run(go())


def test_bad_and_flooding_messages_are_dropped_never_raised():
    async def go():
        hub, kb = _hub()
        op, _ = _join(hub, "operator")
        for i in range(2000):  # a bounded flood: garbage, unknown kinds, over the rate limit
            hub.receive(op, ["{bad", '{"type": "nope"}', b"\x00" * 10, '{"type": "hb", "t": 1}', None][i % 5])
        assert op.bad >= 1600 and op.limiter.dropped > 0 and hub.dropped_total == op.bad
        assert hub.status()["pages"]["operator"] == 1

    asyncio.run(go())


def test_a_pages_outbox_is_bounded_and_frames_keep_only_the_newest():
    async def go():
        hub, _ = _hub()
        obs, _ = _join(hub, "observer")
        for i in range(1000):
            hub.notice_all(f"n{i}")
        assert len(obs.outbox) == 256
        for i in range(5):
            hub.offer_frame(P.ENDOSCOPE, bytes([i]), 1.0)
        assert obs.frames[P.ENDOSCOPE][-1] == 4 and len(obs.frames) == 1

    asyncio.run(go())


def test_scores_and_scorecards_go_to_the_roles_that_see_them():
    async def go():
        hub, _ = _hub()
        pages = {r: _join(hub, r)[0] for r in ROLES}
        hub.add_score({"episode": 0, "score": 12.0})
        hub.set_scorecard({"type": "scorecard", "lines": [["t", [1, 2, 3]]], "assessment": {}})
        for role, page in pages.items():
            kinds = [m["type"] for m in _outbox(page)]
            assert ("scorecard" in kinds) == (role != "observer"), role
            assert ("scores" in kinds) == (role != "observer"), role

    asyncio.run(go())


def test_status_is_json_with_numpy_values():
    hub, _ = _hub()
    hub.set_overlay({"rcm_error_mm": np.array([0.1, 0.2]), "speeds": (0.5, 0.5)}, "running")
    s = json.loads(to_json(hub.status()))
    assert s["phase"] == "running" and s["overlay"]["rcm_error_mm"] == [0.1, 0.2]


# --- part 5 of issue 26: a session that survives its supervisor ----------------------------------


def test_esc_ends_the_attempt_and_only_the_supervisor_ends_the_session():
    from roboscope_gym.teleop.device import END, STOP

    async def go():
        hub, kb = _hub()
        op, _ = _join(hub, "operator")
        sup, _ = _join(hub, "supervisor")
        hub.receive(op, '{"type": "key", "key": "escape", "down": true, "t": 1, "id": 1}')
        hub.receive(op, '{"type": "key", "key": "escape", "down": false, "t": 2, "id": 2}')
        assert kb.poll().events == (END,)  # the trainee's Esc ends the attempt, not the session
        hub.receive(op, '{"type": "episode", "event": "stop"}')  # nor may its page send the session's stop
        assert kb.poll().events == ()
        assert any("only the supervisor ends the session" in m.get("text", "") for m in _outbox(op))
        hub.receive(op, '{"type": "episode", "event": "end"}')
        assert kb.poll().events == (END,)
        hub.receive(sup, '{"type": "episode", "event": "stop"}')
        assert kb.poll().events == (STOP,)

    asyncio.run(go())


def test_the_estop_and_the_takeover_are_interventions_with_who_did_them():
    async def go():
        hub, kb = _hub()
        op, _ = _join(hub, "operator")
        sup, _ = _join(hub, "supervisor")
        assert kb.interventions == ()
        hub.receive(sup, '{"type": "take_lock"}')
        assert kb.interventions == (("takeover", "supervisor"),)
        hub.receive(op, '{"type": "estop"}')
        assert kb.interventions == (("estop", "operator"), ("takeover", "supervisor"))
        assert kb.poll().hold.startswith("emergency stop")
        hub.receive(sup, '{"type": "release_estop"}')
        hub.receive(sup, '{"type": "hand_back"}')
        assert kb.interventions == () and kb.driver == op.id

    asyncio.run(go())


def test_watchdog_trips_are_counted_with_their_gap_and_drops_or_a_new_driver_are_not():
    clock = Clock()
    kb = WebKeyboard(0.1, clock)
    kb.set_driver(1)
    kb.poll()  # nobody has spoken yet: stale, but no trip (the input was never fresh)
    assert kb.link()["trips"] == 0
    kb.key(1, "w", True, 1)
    kb.poll()
    clock.t += 0.104  # "input 104 ms old": the loop's watchdog stops the tools
    assert kb.poll().action[0] == 0.0 and kb.stale
    open_trip = kb.link()
    assert open_trip["trips"] == 1 and open_trip["longest_ms"] == pytest.approx(104.0)
    clock.t += 0.02
    kb.heartbeat(1)  # the next message closes it: a 124 ms gap, with a key held when it tripped
    assert list(kb.trips) == [(pytest.approx(100.104), pytest.approx(0.124), True)]
    kb.poll()
    clock.t += 0.05
    kb.heartbeat(1)
    assert kb.poll().action[0] == 0.0  # safety first: the held key was released, a fresh key-down moves again
    assert kb.link()["trips"] == 1 and kb.link()["last_s"] == pytest.approx(0.07)
    kb.set_driver(2)  # the supervisor takes the lock: its first silence is no trip
    clock.t += 0.5
    kb.poll()
    kb.heartbeat(2)
    kb.poll()
    kb.drop(2, "the supervisor's connection dropped")  # a drop is reported as one, not as a trip
    clock.t += 0.5
    kb.poll()
    kb.poll()
    assert len(kb.trips) == 1
    clock.t += 11.0
    assert kb.link() == {"trips": 0, "window_s": 10.0, "longest_ms": 0.0, "last_s": None}


def test_status_carries_the_link_for_the_degraded_link_banner():
    clock = Clock()
    kb = WebKeyboard(0.1, clock)
    hub = Hub(kb, new_tokens(), {})
    kb.set_driver(1)
    kb.heartbeat(1)
    kb.poll()
    clock.t += 0.2
    kb.poll()
    s = json.loads(to_json(hub.status()))
    assert s["link"]["trips"] == 1 and s["link"]["longest_ms"] == pytest.approx(200.0)


def _dataset_with_episodes(root, n):
    from roboscope_gym.dataset.durability import EPISODE_META

    (root / "meta").mkdir(parents=True)
    (root / "meta" / "info.json").write_text("{}")
    (root / EPISODE_META).write_text("".join(json.dumps({"episode_index": k}) + "\n" for k in range(n)))
    return root


def test_a_note_on_a_saved_attempt_is_appended_and_shown_and_others_are_refused(tmp_path):
    from roboscope_gym.dataset.durability import EPISODE_META, read_notes

    root = _dataset_with_episodes(tmp_path / "ds", 1)
    before = (root / EPISODE_META).read_bytes()

    async def go():
        hub = Hub(WebKeyboard(0.1), new_tokens(), {}, notes_root=root)
        ins, _ = _join(hub, "instructor")
        op, _ = _join(hub, "operator")
        obs, _ = _join(hub, "observer")
        hub.add_score({"attempt": 1, "episode": 0})
        hub.receive(ins, '{"type": "note", "episode": 0, "text": "  steady hands; the e-stop was mine  "}')
        hub.receive(ins, '{"type": "note", "episode": 3, "text": "no such attempt"}')
        hub.receive(op, '{"type": "note", "episode": 0, "text": "the trainee may not"}')
        hub.receive(obs, '{"type": "note", "episode": 0, "text": "nor an observer"}')
        for _ in range(200):  # the append runs in a worker thread
            await asyncio.sleep(0.01)
            if hub.scores[0]["notes"]:
                break
        assert [n["text"] for n in hub.scores[0]["notes"]] == ["steady hands; the e-stop was mine"]
        assert op.bad == 1 and obs.bad == 1
        texts = [m.get("text", "") for m in _outbox(ins)]
        assert any("no saved attempt has the episode index 3" in t for t in texts)
        assert any("note kept on attempt 1" in t for t in texts)
        scores = [m for m in _outbox(op) if m["type"] == "scores"]
        assert scores[-1]["episodes"][0]["notes"][0]["by"] == "instructor"  # the trainee sees it

    asyncio.run(go())
    notes = read_notes(root)
    assert list(notes) == [0] and notes[0][0]["text"] == "steady hands; the e-stop was mine"
    assert (root / EPISODE_META).read_bytes() == before  # the saved episodes' lines are never touched


def test_note_messages_are_bounded():
    P.parse('{"type": "note", "episode": 0, "text": "' + "x" * P.MAX_NOTE_CHARS + '"}')
    for bad in ('{"type": "note", "episode": 0, "text": ""}', '{"type": "note", "episode": -1, "text": "x"}',
                '{"type": "note", "episode": 0, "text": "' + "x" * (P.MAX_NOTE_CHARS + 1) + '"}'):
        with pytest.raises(P.BadMessage):
            P.parse(bad)


def test_the_remote_page_gets_the_task_figures_in_words_and_units():
    """The console's Task panel printed the metrics' names raw (`transfers_done 0 transfers_total 12`);
    the window sends them as the on-site window shows them (`teleop.window.metric_text`)."""
    from types import SimpleNamespace

    from roboscope_gym.remote.hub import RemoteWindow

    sent = []
    hub = SimpleNamespace(from_thread=lambda fn, *a: fn(*a), set_overlay=lambda o, phase: sent.append((o, phase)))
    env = SimpleNamespace(runtime=SimpleNamespace(speeds=(0.5, 0.5)))
    RemoteWindow(hub, env, None, None).show({}, {"countdown": "0:59 left", "metrics": {
        "transfers_done": 1.0, "peak_floor_force_N": 2.25, "path_length_m": 0.0123}})
    (overlay, phase), = sent
    assert phase == "running"
    assert overlay["metrics_text"] == "transfers done 1   peak floor force 2.2 N   path length 12.3 mm"
