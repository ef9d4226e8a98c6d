"""The console's hub: who is connected in which role, who holds the lock, the emergency stop, and
what each page is sent.

Roles (each has its own random token, in the URL `roboscope serve` prints):

- **operator**: the trainee. One at a time: a second operator page is refused. It drives while it
  holds the lock (it gets it on connecting, unless the supervisor holds it) and may press the
  emergency stop.
- **supervisor**: on site, beside the trainer. It may take the lock back at any moment (and drive
  itself, or just hold the tools), hand it back, press and release the emergency stop (only the
  supervisor can release it) and end, re-record or stop episodes.
- **observer**: watches (video, twin, status); sends nothing that acts.
- **instructor**: watches, with the scorecards and the session's scores; it acts on nothing but
  may leave a note on each saved attempt (kept beside the dataset, `durability.append_note`,
  shown by `roboscope report`). The supervisor may leave notes too.

Esc ends the attempt in progress (the trainee's or the supervisor's), never the session: only the
supervisor's Stop session (or Ctrl-C at the server) ends it.

The hub runs on the server's event loop. The teleoperation loop runs in its own thread: it reaches
the hub only through `RemoteWindow` (frames and overlay, as the on-site window gets them) and
`WebKeyboard` (keys, as the on-site keyboard gives them), whose hand-overs are thread-safe.

Every page has an outbox of bounded size and one slot per picture kind: a slow page gets fewer
frames, never a growing queue.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import json
import logging
import secrets
import time
from collections import deque
from collections.abc import Awaitable, Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from urllib.parse import urlsplit

import numpy as np

from roboscope_gym.assessment.questionnaires import INSTRUMENTS, QuestionnaireError, response
from roboscope_gym.dataset.durability import RecordingError, append_note, append_questionnaire
from roboscope_gym.remote import protocol as P
from roboscope_gym.remote.device import WebKeyboard
from roboscope_gym.remote.frames import FrameEncoder, TwinCamera, TwinRenderer
from roboscope_gym.remote.settings import ROLES
from roboscope_gym.serialize import jsonable
from roboscope_gym.teleop.device import ESTOP_REASON
from roboscope_gym.teleop.window import guidance_line, metric_text

log = logging.getLogger("roboscope.remote")

#: pages per role at once (the operator's one is the lock; the rest bound the server's work)
ROLE_LIMITS = {"operator": 1, "supervisor": 2, "observer": 8, "instructor": 4}
#: roles that see the scorecard and the session's scores
SCORE_ROLES = ("operator", "supervisor", "instructor")
#: messages each role may send (any other is dropped and logged)
ALLOWED = {
    "operator": {"hb", "key", "blur", "speed", "episode", "estop", "ping", "view", "latency"},
    "supervisor": {"hb", "key", "blur", "speed", "episode", "estop", "release_estop", "take_lock", "hand_back", "ping",
                   "view", "latency", "note"},
    "observer": {"hb", "ping", "view", "latency"},
    "instructor": {"hb", "ping", "view", "latency", "note"},
}
#: episode events each role may send (the operator ends attempts; only the supervisor ends the session)
EPISODE_EVENTS_OF = {"operator": {"next", "rerecord", "end"}, "supervisor": {"next", "rerecord", "end", "stop"}}
#: status messages per second to every page
STATUS_HZ = 10.0
#: a page's outbox (text messages not yet sent); beyond it the oldest are dropped
OUTBOX = 256
#: `Hub.supervisor_lock` when the supervisor page that took the lock has gone
SUPERVISOR_GONE = -1


@dataclass(eq=False)
class Page:
    """One connected page."""

    id: int
    role: str
    send_text: Callable[[str], Awaitable[None]]
    send_bytes: Callable[[bytes], Awaitable[None]]
    limiter: P.RateLimit = field(default_factory=P.RateLimit)
    camera: TwinCamera = field(default_factory=TwinCamera)
    outbox: deque = field(default_factory=lambda: deque(maxlen=OUTBOX))
    frames: dict = field(default_factory=dict)  # kind -> the newest frame not yet sent
    status: str | None = None  # the newest status not yet sent
    wake: asyncio.Event = field(default_factory=asyncio.Event)
    bad: int = 0  # messages dropped as malformed, not allowed or over the rate limit
    logged_at: float = 0.0
    latency: dict = field(default_factory=dict)  # what the page measured (a `latency` message)
    #: notes are written to disk: at most one a second on average, five at once
    note_limiter: P.RateLimit = field(default_factory=lambda: P.RateLimit(rate=1.0, burst=5.0))
    connected_at: float = field(default_factory=time.monotonic)
    frames_sent: int = 0
    closed: bool = False

    def push(self, text: str) -> None:
        self.outbox.append(text)
        self.wake.set()


class Hub:
    def __init__(self, device: WebKeyboard, tokens: dict[str, str], about: dict, allowed_origins: tuple[str, ...] = (),
                 notes_root=None, questionnaires: tuple[str, ...] = ()):
        missing = set(ROLES) - set(tokens)
        if missing:
            raise ValueError(f"the console needs a token for every role; missing: {', '.join(sorted(missing))}")
        self.device = device
        self.tokens = dict(tokens)
        self.about = dict(about)  # task, backend, keys, speed range, watchdog ms: the pages' `hello`
        self.allowed_origins = tuple(allowed_origins)
        #: the dataset the session records into: notes on its attempts are appended there (None: no notes)
        self.notes_root = notes_root
        #: the questionnaires the operator's page asks at the session's end (`ask_questionnaires`)
        self.questionnaires = tuple(questionnaires)
        #: once asked: {"pending": [names], "done": {name: "answered" | "skipped"}, "episodes": [...]}
        self.survey: dict | None = None
        self.pages: dict[int, Page] = {}
        self._ids = itertools.count(1)
        self.operator: int | None = None  # the operator's page
        #: the supervisor page that took the lock (SUPERVISOR_GONE: it left, the lock still taken)
        self.supervisor_lock: int | None = None
        self.estop_by = ""  # who pressed the emergency stop ("" when it is off)
        self.overlay: dict = {}
        self.scores: list[dict] = []
        self.scorecard: dict | None = None
        self.session_state = "starting"  # starting, running, over, failed
        #: the episode's phase while the session runs: "starting", "ready" (waiting for Start),
        #: "running", "scorecard" (the card after an episode)
        self.phase = "starting"
        self.session_message = ""
        self.loop_stats: dict = {}
        self.dropped_total = 0
        self._seq = itertools.count()
        self.loop: asyncio.AbstractEventLoop | None = None
        self.encoder: FrameEncoder | None = None
        self.twin: TwinRenderer | None = None
        self._cameras: dict[int, TwinCamera] = {}  # copied for the twin's thread
        self.device.on_ack = self._acks_ready

    # --- admission -----------------------------------------------------------------------------

    def role_for(self, token: str | None) -> str | None:
        """The role whose token this is, or None (compared in constant time)."""
        if not token:
            return None
        found = None
        for role, t in self.tokens.items():
            if secrets.compare_digest(token.encode(), t.encode()):
                found = role
        return found

    def origin_ok(self, origin: str | None, host: str | None) -> bool:
        """A websocket's Origin: the page's own (the Host it asked for) or one of `allowed_origins`
        (a reverse proxy's public address). Pages of other sites are refused; so is no Origin."""
        if not origin:
            return False
        if origin in self.allowed_origins:
            return True

        parts = urlsplit(origin)
        return parts.scheme in ("http", "https") and bool(host) and parts.netloc == host

    def admit(self, role: str) -> str:
        """"" when a page of `role` may join now, else why not."""
        if role == "operator" and self.operator is not None:
            return "another operator is connected: one operator at a time (the supervisor can take the lock back)"
        n = sum(1 for p in self.pages.values() if p.role == role)
        if n >= ROLE_LIMITS[role]:
            return f"{ROLE_LIMITS[role]} {role} page(s) are connected already (the most this console takes)"
        return ""

    def join(self, role: str, send_text, send_bytes) -> Page:
        page = Page(next(self._ids), role, send_text, send_bytes)
        self.pages[page.id] = page
        self._cameras[page.id] = page.camera
        if role == "operator":
            self.operator = page.id
            if self.supervisor_lock is None:
                self._drive(page.id)
        page.push(to_json({"type": "hello", "role": role, "page": page.id, **self.about}))
        if role == "operator" and self.survey is not None and self.survey["pending"]:
            page.push(self._survey_message())
        if role in SCORE_ROLES:
            page.push(to_json({"type": "scores", "episodes": self.scores}))
            if self.scorecard is not None:
                page.push(to_json(self.scorecard))
        self.notice_all(f"{role} connected (page {page.id})", roles=("supervisor",))
        self._status_now()
        log.info("page %d joined as %s", page.id, role)
        return page

    def leave(self, page: Page) -> None:
        page.closed = True
        page.wake.set()
        self.pages.pop(page.id, None)
        self._cameras.pop(page.id, None)
        if self.device.driver == page.id:
            self.device.drop(page.id, f"the {page.role}'s connection dropped")
            self._drive(None)
            self.notice_all(f"the {page.role}'s connection dropped: both tools stopped",
                            roles=("supervisor", "operator"))
        if page.id == self.operator:
            self.operator = None
        if page.id == self.supervisor_lock:
            # the supervisor who took the lock left: it stays taken (nobody drives) until a
            # supervisor hands it back; it never falls back to the operator by itself
            self.supervisor_lock = SUPERVISOR_GONE
        log.info("page %d (%s) left", page.id, page.role)
        self._status_now()

    def _drive(self, page_id: int | None) -> None:
        self.device.set_driver(page_id)

    # --- messages from pages -------------------------------------------------------------------

    def _drop(self, page: Page, why: str) -> None:
        page.bad += 1
        self.dropped_total += 1
        now = time.monotonic()
        if now - page.logged_at > 1.0:  # at most one line a second per page: a flood does not flood the log
            log.warning("page %d (%s): message dropped: %s (%d dropped on this page so far)", page.id, page.role, why,
                        page.bad)
            page.logged_at = now

    def receive(self, page: Page, raw) -> None:
        """One message of `page`: rate-limited, checked, then acted on; anything wrong is dropped
        and logged, nothing raises."""
        if not page.limiter.allow():
            self._drop(page, "over the rate limit")
            return
        try:
            msg = P.parse(raw)
        except P.BadMessage as e:
            self._drop(page, str(e))
            return
        kind = msg.type
        if kind not in ALLOWED[page.role]:
            self._drop(page, f"{kind!r} is not for the {page.role}")
            if kind in ("release_estop", "take_lock", "hand_back"):
                page.push(to_json({"type": "notice", "level": "warn",
                                  "text": "only the supervisor can " + {"release_estop": "release the emergency stop",
                                                                        "take_lock": "take the lock",
                                                                        "hand_back": "hand the lock back"}[kind]}))
            return
        self.device.heartbeat(page.id)  # any message of the driver counts as its heartbeat
        try:
            self._act(page, msg)
        except Exception as e:  # a message never takes the server down
            log.exception("page %d: message %r failed", page.id, kind)
            self._drop(page, f"{kind} failed: {e}")

    def _act(self, page: Page, msg) -> None:
        kind = msg.type
        dev = self.device
        if kind == "ping":
            page.push(to_json({"type": "pong", "t": msg.t, "server": P.server_ms()}))
        elif kind == "key":
            if not dev.key(page.id, msg.key, msg.down, msg.id) and msg.down:
                why = ("the emergency stop is on" if dev.held else
                       "the supervisor holds the lock" if self.supervisor_lock is not None else "you do not hold the "
                                                                                                "lock")
                page.push(to_json({"type": "notice", "level": "warn", "text": f"key ignored: {why}"}))
        elif kind == "blur":
            dev.blur(page.id)
        elif kind == "speed":
            dev.speed(page.id, msg.tool, msg.value)
        elif kind == "episode":
            if msg.event not in EPISODE_EVENTS_OF.get(page.role, ()):
                page.push(to_json({"type": "notice", "level": "warn", "text": "only the supervisor ends the session "
                                   "(Esc or End attempt ends this attempt)"}))
            elif page.role == "supervisor" or dev.driver == page.id:
                dev.episode_event(msg.event)
        elif kind == "note":
            self._note(page, msg.episode, msg.text)
        elif kind == "estop":
            if not self.estop_by:
                self.estop_by = page.role
                dev.hold(f"{ESTOP_REASON} pressed by the {page.role}", by=page.role)
                self.notice_all(f"EMERGENCY STOP pressed by the {page.role}: both tools held until the supervisor "
                                "releases it", level="stop")
        elif kind == "release_estop":
            if self.estop_by:
                self.estop_by = ""
                dev.hold("")
                self.notice_all("the supervisor released the emergency stop: press a key again to move", level="info")
        elif kind == "take_lock":
            if self.supervisor_lock != page.id:
                self.supervisor_lock = page.id
                dev.take_over(page.role)
                self._drive(page.id)
                self.notice_all("the supervisor took the lock: the operator's keys are not heard", level="warn")
        elif kind == "hand_back":
            if self.supervisor_lock is not None:
                self.supervisor_lock = None
                dev.take_over("")
                self._drive(self.operator)
                self.notice_all("the supervisor handed the lock back to the operator" if self.operator is not None
                                else "the supervisor released the lock (no operator is connected)", level="info")
        elif kind == "view":
            page.camera = TwinCamera(msg.azimuth, msg.elevation, msg.distance)
            self._cameras[page.id] = page.camera
        elif kind == "latency":
            page.latency = msg.model_dump(exclude={"type"}, exclude_none=True)
        if kind in ("estop", "release_estop", "take_lock", "hand_back"):
            self._status_now()  # everyone sees a change of who may move the tools at once

    # --- to pages ------------------------------------------------------------------------------

    def notice_all(self, text: str, level: str = "info", roles: tuple[str, ...] = ROLES) -> None:
        self._push_to(roles, to_json({"type": "notice", "level": level, "text": text}))

    def _push_to(self, roles: tuple[str, ...], text: str) -> None:
        for p in list(self.pages.values()):
            if p.role in roles:
                p.push(text)

    def status(self) -> dict:
        dev = self.device
        lock = ("supervisor" if self.supervisor_lock is not None else
                "operator" if dev.driver is not None and dev.driver == self.operator else "nobody")
        return {
            "type": "status", "server": P.server_ms(), "session": self.session_state, "phase": self.phase,
            "message": self.session_message,
            "overlay": self.overlay, "lock": lock, "driver": dev.driver, "estop": self.estop_by,
            "stale": bool(dev.stale), "held": dev.held, "link": dev.link(),
            "pages": {r: sum(1 for p in self.pages.values() if p.role == r) for r in ROLES},
            "loop": self.loop_stats, "dropped": self.dropped_total,
            "operator_latency": (self.pages[self.operator].latency if self.operator in self.pages else {}),
            "questionnaire": (None if self.survey is None else
                              {"pending": list(self.survey["pending"]), "done": dict(self.survey["done"])}),
        }

    def _status_now(self) -> None:
        text = to_json(self.status())
        for p in self.pages.values():
            p.status = text
            p.wake.set()

    async def status_task(self) -> None:
        while True:
            await asyncio.sleep(1.0 / STATUS_HZ)
            self._status_now()

    def _acks_ready(self) -> None:
        """From the loop's thread: acknowledged keys are waiting (sent on the event loop)."""
        if self.loop is not None:
            self.loop.call_soon_threadsafe(self._send_acks)

    def _send_acks(self) -> None:
        acks = self.device.acks
        while acks:
            conn, event_id, received, moved = acks.popleft()
            p = self.pages.get(conn)
            if p is not None:
                p.push(to_json({"type": "ack", "id": event_id, "received": P.server_ms(received),
                               "moved": P.server_ms(moved)}))

    def offer_frame(self, kind: int, jpeg: bytes, captured_s: float, page_ids=None) -> None:
        """On the event loop: the newest frame of `kind` for every page (or `page_ids`)."""
        data = P.frame_header(kind, P.server_ms(captured_s), next(self._seq)) + jpeg
        targets = self.pages.values() if page_ids is None else [self.pages[i] for i in page_ids if i in self.pages]
        for p in targets:
            p.frames[kind] = data
            p.wake.set()

    def frame_from_thread(self, kind: int, jpeg: bytes, captured_s: float, page_ids=None) -> None:
        self.from_thread(self.offer_frame, kind, jpeg, captured_s, page_ids)

    def cameras(self) -> dict[int, TwinCamera]:
        return dict(self._cameras)

    def from_thread(self, fn, *args) -> None:
        """Run `fn(*args)` on the event loop (from the session's thread)."""
        if self.loop is not None and not self.loop.is_closed():
            with contextlib.suppress(RuntimeError):  # the event loop closed meanwhile (the server is stopping)
                self.loop.call_soon_threadsafe(fn, *args)

    async def pump(self, page: Page) -> None:
        """Send `page` what it is due, as fast as it takes it: text first, then the newest frames."""
        while not page.closed:
            await page.wake.wait()
            page.wake.clear()
            while page.outbox:
                await page.send_text(page.outbox.popleft())
            if page.status is not None:
                text, page.status = page.status, None
                await page.send_text(text)
            for kind in (P.ENDOSCOPE, P.TWIN):
                data = page.frames.pop(kind, None)
                if data is not None:
                    await page.send_bytes(data)
                    page.frames_sent += 1

    # --- what the session's thread hands over (through RemoteWindow) -----------------------------

    def set_overlay(self, overlay: dict, phase: str) -> None:
        self.overlay, self.phase = overlay, phase

    def set_scorecard(self, card: dict) -> None:
        self.scorecard = card
        self._push_to(SCORE_ROLES, to_json(card))

    def add_score(self, episode: dict) -> None:
        self.scores.append({"notes": [], **episode})
        self._push_scores()

    def _push_scores(self) -> None:
        self._push_to(SCORE_ROLES, to_json({"type": "scores", "episodes": self.scores}))

    # --- notes on saved attempts -----------------------------------------------------------------

    def _note(self, page: Page, episode: int, text: str) -> None:
        """A note of `page` on the saved attempt whose dataset index is `episode`: appended to the
        dataset's notes file in a worker thread (an fsync'd append; the saved episodes are never
        touched), then shown with the scores."""
        def tell(text: str, level: str = "warn") -> None:
            page.push(to_json({"type": "notice", "level": level, "text": text}))

        row = next((r for r in self.scores if r.get("episode") == episode), None)
        text = text.strip()
        if self.notes_root is None:
            return tell("this console keeps no notes (it records into no dataset)")
        if row is None:
            return tell(f"no saved attempt has the episode index {episode}: a note goes on a saved attempt")
        if not text:
            return tell("an empty note is not kept")
        if not page.note_limiter.allow():
            self._drop(page, "notes over their rate limit")
            return tell("too many notes at once: wait a second and send it again")
        note = {"episode_index": episode, "text": text, "by": page.role,
                "written_at": datetime.now(UTC).isoformat(timespec="seconds")}
        loop = asyncio.get_running_loop()
        fut = loop.run_in_executor(None, append_note, self.notes_root, note)

        def done(f) -> None:
            e = f.exception()
            if e is not None:
                log.warning("a note on episode %d was not kept: %s", episode, e)
                tell(f"the note was not kept: {e}" if isinstance(e, RecordingError | OSError)
                     else f"the note was not kept ({type(e).__name__}: {e})", "stop")
                return
            row["notes"] = [*row.get("notes", []), note]
            self._push_scores()
            tell(f"note kept on attempt {row.get('attempt', episode)}", "info")

        fut.add_done_callback(done)

    # --- the questionnaires at the session's end ---------------------------------------------------

    def ask_questionnaires(self, episodes: list[int]) -> None:
        """On the event loop, once the session is over: the operator's page shows the questionnaires
        (`self.questionnaires`) about the session's saved `episodes`; none when no episode was saved."""
        if not self.questionnaires or self.survey is not None:
            return
        if not episodes:
            self.notice_all("no episode was saved in this session: the questionnaires are not asked")
            return
        self.survey = {"pending": list(self.questionnaires), "done": {}, "episodes": list(episodes), "storing": set()}
        self._push_to(("operator",), self._survey_message())
        self.notice_all(f"the operator's page asks the questionnaires now ({', '.join(self.questionnaires)})",
                        roles=("supervisor", "instructor"))
        self._status_now()

    def _survey_message(self) -> str:
        assert self.survey is not None
        return to_json({"type": "questionnaire", "forms": [INSTRUMENTS[n].form() for n in self.survey["pending"]],
                        "episodes": self.survey["episodes"]})

    async def answer_questionnaire(self, body) -> tuple[int, dict]:
        """The operator page's answer (``{"instrument": "sus", "answers": {...}}``, or ``{"instrument":
        "sus", "skipped": true}``): checked, stored with the dataset in a worker thread (an fsync'd
        append), then the next one asked. Returns (HTTP status, JSON body): 422 with the item and
        what it allows for a bad sheet (nothing stored), 409 for a questionnaire not asked or
        already answered, 503 when it could not be stored (the answers are still pending)."""
        if not isinstance(body, dict) or not isinstance(body.get("instrument"), str):
            return 400, {"error": 'send {"instrument": "sus", "answers": {"1": 3, ...}} or {"instrument": "sus", '
                                  '"skipped": true}'}
        name = body["instrument"]
        survey = self.survey
        if survey is not None and name in survey["storing"]:
            return 409, {"error": f"the {name} answers sent a moment ago are being stored"}
        if survey is None or name not in survey["pending"]:
            why = ("no questionnaire is asked now (they come at the session's end)" if survey is None else
                   f"{name} is already {survey['done'][name]}" if name in survey["done"] else
                   f"{name} is not asked in this session (asked: {', '.join(self.questionnaires) or 'none'})")
            return 409, {"error": why}
        skipped = body.get("skipped") is True
        try:
            record = response(name, None if skipped else body.get("answers"), trainee=str(self.about.get("trainee")),
                              episodes=survey["episodes"], mode="remote", by="operator",
                              task=self.about.get("task"))
        except QuestionnaireError as e:
            return 422, {"error": str(e)}
        if self.notes_root is None:
            return 503, {"error": "this console records into no dataset: the answers cannot be kept"}
        loop = asyncio.get_running_loop()
        survey["storing"].add(name)  # a second post meanwhile is refused, not stored twice
        try:
            await loop.run_in_executor(None, append_questionnaire, self.notes_root, record)
        except (RecordingError, OSError) as e:
            log.warning("the %s answers were not kept: %s", name, e)
            return 503, {"error": f"the answers were not kept: {e}; send them again"}
        finally:
            survey["storing"].discard(name)
        survey["pending"].remove(name)
        survey["done"][name] = record["status"]
        score = record["score"]
        said = ("skipped" if score is None else f"answered (SUS {score['sus']:.1f})" if name == "sus" else
                f"answered (Raw TLX {score['raw_tlx']:.1f})")
        self.notice_all(f"{INSTRUMENTS[name].title}: {said}", roles=("supervisor", "instructor"))
        self._status_now()
        return 200, {"ok": True, "status": record["status"], "score": score, "pending": list(survey["pending"])}

    def set_session(self, state: str, message: str = "") -> None:
        self.session_state, self.session_message = state, message
        self._status_now()


def to_json(obj) -> str:
    return json.dumps(jsonable(obj), separators=(",", ":"), allow_nan=False)


class RemoteWindow:
    """What the recorder draws on (its ``window``), for the console: the endoscope image goes to
    the JPEG encoder, the scene to the twin renderer, the overlay and the scorecard to the hub.
    Called from the session's thread in the loop's slack: it only hands references over."""

    def __init__(self, hub: Hub, env, encoder: FrameEncoder | None, twin: TwinRenderer | None) -> None:
        self.hub, self.env, self.encoder, self.twin = hub, env, encoder, twin
        self.quit_requested = False
        self._card = None

    def show(self, images: dict, overlay: dict | None = None) -> None:
        o = dict(overlay or {})
        captured = float(o.pop("captured_s", 0.0) or time.perf_counter())
        if self.encoder is not None and images:
            first = images.get("endoscope")
            self.encoder.offer(first if first is not None else next(iter(images.values())), captured)
        if self.twin is not None:
            self.twin.offer(self.env.scene_state(), captured)
        o.pop("help", None)
        o["speeds"] = list(self.env.runtime.speeds)
        if o.get("metrics"):  # the task's figures in words and units, as the on-site window shows them
            o["metrics_text"] = "   ".join(metric_text(k, v) for k, v in o["metrics"].items())
        if "rcm_error_mm" in o:
            o["rcm_error_mm"] = [float(x) for x in np.asarray(o["rcm_error_mm"]).ravel()]
        if o.get("guidance"):  # what is next and with which tool, in the on-site window's colours
            o["guidance"], rgb = guidance_line(str(o["guidance"]))
            o["guidance_rgb"] = list(rgb)
        # the recorder's overlay has a countdown only while an episode runs; before it, it waits for Start
        phase = "running" if "countdown" in o else "ready"
        self._card = None if phase == "running" else self._card
        self.hub.from_thread(self.hub.set_overlay, jsonable(o), phase)

    def show_scorecard(self, images: dict, card) -> None:
        if card is not self._card:
            self._card = card
            self.hub.from_thread(self.hub.set_scorecard, {
                "type": "scorecard", "lines": [[text, list(color)] for text, color in card.lines()],
                "assessment": card.assessment()})
        self.hub.from_thread(self.hub.set_overlay, {**self.hub.overlay, "status": "episode over: scorecard"},
                             "scorecard")
