"""The console's web application (FastAPI on uvicorn): one page, its script and style, a read-only
state endpoint and the websocket.

Every request and every websocket carries a role's token (``?token=``, or ``Authorization: Bearer``);
without a valid one the answer is 403 and nothing else, and the connection is closed. The websocket
also checks its Origin (the page's own, or one given with ``--allow-origin``: a reverse proxy's
public address). Responses
forbid framing, sniffing, caching and referrers (the token is in the URL). What a slow or flooding
client meets before it gets here is in `guard.py`.
"""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
from importlib import resources

from fastapi import FastAPI, Request, WebSocket
from fastapi.responses import HTMLResponse, JSONResponse, PlainTextResponse, Response
from starlette.websockets import WebSocketDisconnect

from roboscope_gym.remote.hub import Hub, to_json

log = logging.getLogger("roboscope.remote")

FORBIDDEN = ("403 Forbidden: this console needs its session token. Open the URL that `roboscope serve` printed "
             "(it ends in ?token=...); a token from an earlier run of the server is no longer valid.")
#: roles whose messages take the server's direct lane (`guard.FairWebSocketsProtocol`)
DIRECT_ROLES = ("supervisor",)
#: the page's files, served from the package
STATIC = {"console.js": "text/javascript", "console.css": "text/css"}


def _static(name: str) -> str:
    return resources.files("roboscope_gym.remote").joinpath("static", name).read_text(encoding="utf-8")


def token_of(params, headers) -> str | None:
    token = params.get("token")
    if token:
        return token
    auth = headers.get("authorization", "")
    return auth[7:].strip() if auth.lower().startswith("bearer ") else None


def create_app(hub: Hub) -> FastAPI:
    app = FastAPI(docs_url=None, redoc_url=None, openapi_url=None, title="RoboScope console")
    pages = {name: _static(name) for name in ("console.html", *STATIC)}

    @app.middleware("http")
    async def check_token(request: Request, call_next):
        role = hub.role_for(token_of(request.query_params, request.headers))
        if role is None:
            log.warning("HTTP %s %s refused: no valid token (from %s)", request.method, request.url.path,
                        request.client.host if request.client else "?")
            # and the connection closed: without a token a client holds one only while it sends its
            # headers, which the server bounds (guard.py), never past its answer
            response: Response = PlainTextResponse(FORBIDDEN, status_code=403, headers={"Connection": "close"})
        else:
            request.state.role = role
            response = await call_next(request)
        h = response.headers
        h["X-Content-Type-Options"] = "nosniff"
        h["X-Frame-Options"] = "DENY"
        h["Referrer-Policy"] = "no-referrer"
        h["Cache-Control"] = "no-store"
        h["Content-Security-Policy"] = ("default-src 'self'; img-src 'self' blob: data:; connect-src 'self' ws: wss:; "
                                        "frame-ancestors 'none'; base-uri 'none'; form-action 'none'")
        return response

    @app.get("/")
    async def page(request: Request) -> HTMLResponse:
        # the page asks for its script and style with its own token (tokens are URL-safe base64)
        token = token_of(request.query_params, request.headers)
        assert token is not None, "check_token lets no request without a valid token through"
        return HTMLResponse(pages["console.html"].replace("__TOKEN__", token))

    @app.get("/static/{name}")
    async def static(name: str) -> Response:
        if name not in STATIC:
            return PlainTextResponse("404 Not Found", status_code=404)
        return Response(pages[name], media_type=STATIC[name])

    @app.get("/api/state")
    async def state(request: Request) -> JSONResponse:
        """The console's state as the pages see it (for a monitor or a script)."""
        s = hub.status()
        s["role"] = request.state.role
        return JSONResponse(_json_safe(s))

    @app.post("/api/questionnaire")
    async def questionnaire(request: Request) -> JSONResponse:
        """The operator's answers to a questionnaire at the session's end (`Hub.answer_questionnaire`)."""
        if request.state.role != "operator":
            return JSONResponse({"error": "only the operator (the trainee) answers the questionnaires"},
                                status_code=403)
        try:
            body = await request.json()
        except ValueError:
            return JSONResponse({"error": "the body is not JSON"}, status_code=400)
        code, out = await hub.answer_questionnaire(body)
        return JSONResponse(out, status_code=code)

    @app.websocket("/ws")
    async def socket(ws: WebSocket) -> None:
        role = hub.role_for(token_of(ws.query_params, ws.headers))
        peer = ws.client.host if ws.client else "?"
        if role is None:
            log.warning("websocket from %s refused: no valid token", peer)
            await ws.close(code=1008)  # before accept: uvicorn answers the handshake with 403
            return
        if not hub.origin_ok(ws.headers.get("origin"), ws.headers.get("host")):
            log.warning("websocket from %s refused: origin %r is not this console's (host %r)", peer,
                        ws.headers.get("origin"), ws.headers.get("host"))
            await ws.close(code=1008)
            return
        await ws.accept()
        why = hub.admit(role)
        if why:
            log.info("a %s page from %s refused: %s", role, peer, why)
            await ws.send_json({"type": "refused", "text": why})
            await ws.close(code=4409, reason="refused")
            return
        page = hub.join(role, ws.send_text, ws.send_bytes)
        direct = ws.scope.get("extensions", {}).get("roboscope.direct")
        if role in DIRECT_ROLES and direct is not None:
            # the supervisor's messages (its e-stop) go to the hub as soon as they are read, never
            # queued behind another page's (guard.FairWebSocketsProtocol); the loop below then only
            # sees the socket close
            direct["set"](lambda raw: hub.receive(page, raw))
        sender = asyncio.create_task(_pump(hub, page))
        try:
            while True:
                msg = await ws.receive()
                if msg["type"] == "websocket.disconnect":
                    break
                hub.receive(page, msg.get("text") if msg.get("text") is not None else (msg.get("bytes") or b""))
        except WebSocketDisconnect:
            pass
        except Exception:  # one page's failure is logged, the server goes on
            log.exception("page %d (%s): the websocket failed", page.id, role)
        finally:
            hub.leave(page)
            sender.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):  # the sender's end, however it came
                await sender

    return app


async def _pump(hub: Hub, page) -> None:
    # the page went away while a message was being sent: its receive side ends it
    with contextlib.suppress(WebSocketDisconnect, RuntimeError, OSError):
        await hub.pump(page)


def _json_safe(obj):
    return json.loads(to_json(obj))
