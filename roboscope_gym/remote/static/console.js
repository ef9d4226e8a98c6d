// The RoboScope console page: Table I keys over the websocket, the endoscope and twin frames,
// the status panel, the lock and the emergency stop; what it measures is in window.roboscope.stats.
"use strict";
(() => {
  const $ = (id) => document.getElementById(id);
  const token = new URLSearchParams(location.search).get("token") || "";
  const HEARTBEAT_MS = 25, PING_MS = 500, REPORT_MS = 1000, KEEP = 2000;
  const stats = { rtt: [], input_motion: [], input_rtt: [], frame_age: [], frames: 0, twin_frames: 0,
                  fps: 0, offset: null, acks: 0, sent_keys: 0 };
  const R = window.roboscope = { stats, role: null, hello: null, status: null, ws: null, send: null, keysDown: new Set() };
  let ws = null, seq = 0, refused = false;
  const pendingKeys = new Map();  // key event id -> its timeStamp (ms, page clock)
  const pings = [];  // [rtt, offset] of recent pings: the offset of the shortest round trip is the best
  let KEYS = new Set();

  const push = (arr, v) => { arr.push(v); if (arr.length > KEEP) arr.splice(0, arr.length - KEEP); };
  const median = (a) => { if (!a.length) return NaN; const s = [...a].sort((x, y) => x - y); return s[Math.floor(s.length / 2)]; };
  const fmt = (v, d = 1) => (Number.isFinite(v) ? v.toFixed(d) : "\u2013");
  const clientOf = (serverMs) => serverMs - (stats.offset ?? 0);

  function send(obj) {
    if (ws && ws.readyState === WebSocket.OPEN) { ws.send(JSON.stringify(obj)); return true; }
    return false;
  }
  R.send = send;

  function banner(text, kind = "") {
    const b = $("banner");
    b.textContent = text; b.className = text ? kind : "hidden";
  }
  const plural = (n, one, many) => `${n} ${n === 1 ? one : many}`;
  function notice(text, level = "info") {
    const li = document.createElement("li");
    li.className = level; li.textContent = text;
    const ul = $("notices"); ul.prepend(li);
    while (ul.children.length > 6) ul.lastChild.remove();
  }

  // --- keys: Table I ------------------------------------------------------------------------
  function keyName(e) {
    switch (e.code) {
      case "ControlLeft": return "lctrl"; case "ControlRight": return "rctrl";
      case "AltLeft": return "lalt"; case "AltRight": return "ralt";
    }
    switch (e.key) {
      case "ArrowRight": return "right"; case "ArrowLeft": return "left"; case "Escape": return "escape";
    }
    const k = e.key && e.key.length === 1 ? e.key.toLowerCase() : null;
    return k && KEYS.has(k) ? k : null;
  }
  function onKey(e, down) {
    const t = e.target;
    if (t && (t.tagName === "TEXTAREA" || (t.tagName === "INPUT" && t.type === "text"))) return;  // typing a note
    if (t && t.closest && t.closest("#survey")) return;  // answering the questionnaire: its own keys
    if (R.role !== "operator" && R.role !== "supervisor") return;  // the roles that drive
    const name = keyName(e);
    if (!name) return;
    e.preventDefault();
    if (e.repeat) return;  // the OS's auto-repeat: a held key is one key-down
    if (down === R.keysDown.has(name)) return;
    if (down) R.keysDown.add(name); else R.keysDown.delete(name);
    const id = ++seq;
    if (send({ type: "key", key: name, down, t: e.timeStamp, id })) {
      stats.sent_keys += 1;
      if (down) pendingKeys.set(id, e.timeStamp);
      if (pendingKeys.size > 500) pendingKeys.delete(pendingKeys.keys().next().value);  // never acknowledged
    }
  }
  window.addEventListener("keydown", (e) => onKey(e, true));
  window.addEventListener("keyup", (e) => onKey(e, false));
  function releaseAll() {
    R.keysDown.clear();
    if (R.role === "operator" || R.role === "supervisor") send({ type: "blur", t: performance.now() });
  }
  window.addEventListener("blur", releaseAll);
  document.addEventListener("visibilitychange", () => { if (document.hidden) releaseAll(); });
  window.addEventListener("beforeunload", (e) => {  // Ctrl+W beside the speed keys: ask first while driving
    if (R.status && R.status.driver === R.page) { e.preventDefault(); e.returnValue = ""; }
  });

  // --- frames -------------------------------------------------------------------------------
  const canvases = [$("endoscope"), $("twin")];
  const decoding = [false, false], waiting = [null, null];
  let fpsCount = 0, fpsT = performance.now();
  function showFrame(buf) {
    const view = new DataView(buf);
    const kind = view.getUint8(0), captured = view.getFloat64(1, true);
    if (kind > 1) return;
    if (decoding[kind]) { waiting[kind] = buf; return; }  // the newest waits; older ones are dropped
    decoding[kind] = true;
    createImageBitmap(new Blob([buf.slice(13)], { type: "image/jpeg" })).then((bmp) => {
      const c = canvases[kind];
      c.getContext("2d").drawImage(bmp, 0, 0, c.width, c.height);
      bmp.close();
      requestAnimationFrame(() => {  // on screen with this paint
        if (kind === 0) {
          if (stats.offset !== null) push(stats.frame_age, performance.now() - clientOf(captured));
          stats.frames += 1; fpsCount += 1;
        } else stats.twin_frames += 1;
      });
    }).catch(() => {}).finally(() => {
      decoding[kind] = false;
      const next = waiting[kind]; waiting[kind] = null;
      if (next) showFrame(next);
    });
  }

  // --- the twin's camera --------------------------------------------------------------------
  const cam = { azimuth: 90, elevation: -31, distance: 1.22 };
  let drag = null, lastView = 0;
  function sendView() {
    const now = performance.now();
    if (now - lastView < 50) return;
    lastView = now;
    send({ type: "view", ...cam });
  }
  const twin = $("twin");
  twin.addEventListener("pointerdown", (e) => { drag = [e.clientX, e.clientY]; twin.setPointerCapture(e.pointerId); });
  twin.addEventListener("pointerup", () => { drag = null; send({ type: "view", ...cam }); });
  twin.addEventListener("pointermove", (e) => {
    if (!drag) return;
    cam.azimuth -= 0.4 * (e.clientX - drag[0]);
    cam.elevation = Math.max(-89, Math.min(89, cam.elevation - 0.4 * (e.clientY - drag[1])));
    cam.azimuth = ((cam.azimuth + 3600) % 360);
    drag = [e.clientX, e.clientY];
    sendView();
  });
  twin.addEventListener("wheel", (e) => {
    e.preventDefault();
    cam.distance = Math.max(0.2, Math.min(3, cam.distance * (e.deltaY > 0 ? 1.1 : 1 / 1.1)));
    sendView();
  }, { passive: false });

  // --- controls -----------------------------------------------------------------------------
  const click = (id, msg) => $(id).addEventListener("click", (e) => { send(msg); e.target.blur(); });
  // Start while the console waits, End attempt while one runs ("end" does nothing between attempts,
  // so a click that crosses the attempt's end does not start the next one)
  $("start").addEventListener("click", (e) => {
    send({ type: "episode", event: R.status && R.status.phase === "running" ? "end" : "next" }); e.target.blur();
  });
  click("rerecord", { type: "episode", event: "rerecord" });
  $("stop-session").addEventListener("click", (e) => {
    e.target.blur();
    if (window.confirm("Stop the whole session? The attempt in progress is saved; nobody can record on these URLs afterwards."))
      send({ type: "episode", event: "stop" });
  });
  click("take-lock", { type: "take_lock" });
  click("hand-back", { type: "hand_back" });
  click("estop", { type: "estop" });
  click("release", { type: "release_estop" });
  $("card-close").addEventListener("click", () => $("scorecard").classList.add("hidden"));
  let sliding = [false, false];
  for (const tool of [0, 1]) {
    const s = $(`speed${tool}`);
    s.addEventListener("pointerdown", () => { sliding[tool] = true; });
    s.addEventListener("pointerup", () => { sliding[tool] = false; s.blur(); });
    s.addEventListener("input", () => {
      $(`speed${tool}-v`).textContent = Number(s.value).toFixed(1);
      send({ type: "speed", tool, value: Number(s.value) });
    });
    s.addEventListener("keydown", (e) => e.preventDefault());  // keys are Table I's, not the slider's
  }

  function setupRole(hello) {
    R.role = hello.role; R.page = hello.page; R.hello = hello;
    $("role").textContent = hello.role; $("task").textContent = hello.task;
    $("watchdog").textContent = Math.round(hello.watchdog_ms);
    KEYS = new Set(hello.table.flatMap(([, a, b]) => [...a, ...b]));
    const body = $("keys").querySelector("tbody"); body.textContent = "";
    for (const [name, a, b] of hello.table) {
      const tr = document.createElement("tr");
      for (const text of [name, a.join(" / ").toUpperCase(), b.join(" / ").toUpperCase()]) {
        const td = document.createElement("td"); td.textContent = text; tr.append(td);
      }
      body.append(tr);
    }
    const tr = document.createElement("tr");
    for (const text of ["speed + / -", "LCtrl / LAlt", "RCtrl / RAlt"]) { const td = document.createElement("td"); td.textContent = text; tr.append(td); }
    body.append(tr);
    const [lo, hi, step, dflt] = hello.speed;
    for (const tool of [0, 1]) { const s = $(`speed${tool}`); s.min = lo; s.max = hi; s.step = step; s.value = dflt; }
    const drives = hello.role === "operator" || hello.role === "supervisor";
    document.querySelectorAll("button.drive").forEach((b) => b.classList.toggle("hidden", !drives));
    document.querySelectorAll("button.sup").forEach((b) => b.classList.toggle("hidden", hello.role !== "supervisor"));
    document.querySelectorAll(".sliders input").forEach((s) => { s.disabled = !drives; });
    $("scores-box").classList.toggle("hidden", !["operator", "supervisor", "instructor"].includes(hello.role));
    $("keyhelp").classList.toggle("hidden", !drives);
  }

  function renderStatus(s) {
    R.status = s;
    const o = s.overlay || {};
    const driving = s.driver === R.page;
    const lk = $("lock");
    lk.textContent = driving ? "you drive" : `lock: ${s.lock}`;
    lk.className = "badge " + (driving ? "on" : s.lock === "nobody" ? "warn" : "");
    const parts = [];
    if (o.episode) parts.push(`episode ${o.episode}`);
    if (o.time !== undefined) parts.push(`t ${fmt(o.time)} s`);
    $("state-line").textContent = parts.join("   ") || s.message || s.session;
    $("countdown").textContent = o.countdown || "";
    $("countdown").classList.toggle("paused", !!o.paused);
    const g = $("guidance");  // the task's next step: green while it says what was just done, else its tool's colour
    g.textContent = o.guidance || "";
    g.style.color = o.guidance_rgb ? `rgb(${o.guidance_rgb.join(",")})` : "";
    $("status").textContent = (o.paused || o.status || "") +
      (s.session === "over" || s.session === "failed" ? `: ${s.message}` : "");
    const q = s.questionnaire;
    if (q && R.role !== "operator" && R.role !== "observer")  // the supervisor knows when the server may stop
      $("status").textContent += `   questionnaires: ${[...Object.entries(q.done).map(([n, st]) => `${n} ${st}`),
                                                          ...q.pending.map((n) => `${n} waiting`)].join(", ")}`;
    $("start").textContent = s.phase === "running" ? "End attempt" : s.phase === "scorecard" ? "Next attempt" : "Start";
    // the operator's attempt buttons act only while it drives (the supervisor's always)
    for (const id of ["start", "rerecord"]) $(id).disabled = R.role === "operator" && !driving;
    if (o.rcm_error_mm) $("rcm").textContent = `RCM error  L ${fmt(o.rcm_error_mm[0], 3)} mm   R ${fmt(o.rcm_error_mm[1], 3)} mm`;
    if (o.speeds) for (const tool of [0, 1]) {
      if (!sliding[tool]) { $(`speed${tool}`).value = o.speeds[tool]; $(`speed${tool}-v`).textContent = Number(o.speeds[tool]).toFixed(1); }
    }
    const ul = $("safety"); ul.textContent = "";
    for (const [level, text] of (o.safety || []).slice(0, 6)) {
      const li = document.createElement("li"); li.className = level; li.textContent = text; ul.append(li);
    }
    const m = o.metrics || {};
    $("metrics").textContent = o.metrics_text
      || Object.entries(m).map(([k, v]) => `${k} ${typeof v === "number" ? +v.toPrecision(3) : v}`).join("   ") || "\u2013";
    if (o.countdown && !$("scorecard").classList.contains("hidden") && R.cardShownAt && performance.now() - R.cardShownAt > 1500)
      $("scorecard").classList.add("hidden");  // the next episode is running
    const link = s.link || {};
    const drives = R.role === "operator" || R.role === "supervisor";
    if (s.estop) banner(`EMERGENCY STOP (pressed by the ${s.estop}): both tools held, the attempt's clock paused; only the supervisor can release it`);
    else if (s.session === "failed") banner(s.message);
    else if (s.held) banner(s.held);
    else if (s.lock === "supervisor" && s.phase === "running") banner("the supervisor holds the lock: the attempt's clock is paused", "warn");
    else if (drives && link.trips > 0 && s.session === "running")
      banner(`degraded link: the input went stale ${plural(link.trips, "time", "times")} in the last ${fmt(link.window_s, 0)} s ` +
             `(longest gap ${fmt(link.longest_ms, 0)} ms; the tools stop after ${fmt(R.hello.watchdog_ms, 0)} ms): ` +
             "each time the tools stopped; press the key again to go on", "warn");
    else if (s.stale && driving && s.session === "running") banner("input stale: the tools are stopped; press a key to go on", "info");
    else banner("");
  }

  const ENDED = { next: "ended", time: "time up", done: "done", stop: "stopped", safety_stop: "safety stop",
                  hardware_stop: "hardware stop", truncated: "unstable" };
  function verdict(e) {
    if (e.counted === false) return ["not counted", "muted"];
    if (e.passed) return ["passed", "pass"];
    return e.passed === false ? ["not passed", "fail"] : ["", ""];
  }
  function renderScores(episodes) {
    // one row per saved attempt, and under it a row with its notes (and, for the instructor and the
    // supervisor, a field to add one)
    const body = $("scores").querySelector("tbody");
    const typed = new Map([...body.querySelectorAll("tr.note-row")].map((tr) => [tr.dataset.episode, tr.querySelector("input")?.value || ""]));
    body.textContent = "";
    const notes = R.role === "instructor" || R.role === "supervisor";
    for (const e of episodes) {
      const tr = document.createElement("tr");
      tr.dataset.episode = e.episode; tr.className = "attempt";
      const [word, cls] = verdict(e);
      const stops = (e.interventions || []).map((i) => (i.kind === "estop" ? "e-stop" : "takeover")).join(", ");
      const cells = [e.attempt ?? e.episode, (e.success ? "success" : ENDED[e.end_reason] || e.end_reason) + (stops ? ` (${stops})` : ""),
                     `${fmt(e.time_s ?? e.duration_s)} s`, e.score === null || e.score === undefined ? "n/a" : fmt(e.score), word];
      cells.forEach((c, i) => {
        const td = document.createElement("td"); td.textContent = c;
        if (i === 0) td.title = `dataset episode ${e.episode}`;
        if (i === 4) td.className = cls;
        tr.append(td);
      });
      body.append(tr);
      if (!(e.notes || []).length && !notes) continue;
      const row = document.createElement("tr");
      row.className = "note-row"; row.dataset.episode = e.episode;
      const td = document.createElement("td"); td.colSpan = 5;
      for (const n of e.notes || []) {
        const d = document.createElement("div"); d.className = "note"; d.textContent = `note (${n.by}): ${n.text}`; td.append(d);
      }
      if (notes) {
        const form = document.createElement("form"); form.className = "note-form";
        const input = document.createElement("input");
        input.value = typed.get(String(e.episode)) || "";
        input.type = "text"; input.maxLength = 500; input.placeholder = `a note on attempt ${cells[0]}`;
        input.setAttribute("aria-label", `note on attempt ${cells[0]}`);
        const b = document.createElement("button"); b.type = "submit"; b.textContent = "add note";
        form.append(input, b);
        form.addEventListener("submit", (ev) => {
          ev.preventDefault();
          const text = input.value.trim();
          if (text && send({ type: "note", episode: e.episode, text })) input.value = "";
        });
        td.append(form);
      }
      row.append(td);
      body.append(row);
    }
  }

  function renderCard(card) {
    const box = $("card-lines"); box.textContent = "";
    for (const [text, rgb] of card.lines) {
      const d = document.createElement("div"); d.textContent = text; d.style.color = `rgb(${rgb.join(",")})`; box.append(d);
    }
    $("scorecard").classList.remove("hidden");
    R.cardShownAt = performance.now();
    R.scorecard = card;
  }

  // --- the questionnaires at the session's end (operator) --------------------------------------
  const survey = { forms: [], episodes: [] };
  R.survey = survey;
  function renderSurvey() {
    const form = survey.forms[0];
    $("survey").classList.remove("hidden");
    if (!form) { $("survey-form").classList.add("hidden"); $("survey-done").classList.remove("hidden"); return; }
    $("survey-form").classList.remove("hidden"); $("survey-done").classList.add("hidden");
    $("survey-title").textContent = form.title;
    $("survey-intro").textContent = `The session is over (${plural(survey.episodes.length, "attempt", "attempts")} saved). ${form.instructions}`;
    $("survey-error").textContent = "";
    const box = $("survey-items"); box.textContent = "";
    form.items.forEach((item, k) => {
      const fs = document.createElement("fieldset"); fs.dataset.item = item.id;
      const lg = document.createElement("legend"); lg.textContent = `${k + 1}. ${item.text}`; fs.append(lg);
      const values = []; for (let v = item.low; v <= item.high; v += item.step) values.push(v);
      const end = (text, cls) => { const s = document.createElement("span"); s.className = cls; s.textContent = text; return s; };
      if (values.length <= 7) {  // Likert: one radio button per answer
        const row = document.createElement("div"); row.className = "likert";
        row.append(end(item.low_label, "end"));
        for (const v of values) {
          const l = document.createElement("label");
          const r = document.createElement("input"); r.type = "radio"; r.name = `q-${item.id}`; r.value = v;
          r.setAttribute("aria-label", `${v}`);
          r.addEventListener("change", () => fs.classList.remove("missing"));
          l.append(r, document.createTextNode(String(v))); row.append(l);
        }
        row.append(end(item.high_label, "end hi"));
        fs.append(row);
      } else {  // 0-100 in steps: a range, unset until it is moved
        const row = document.createElement("div"); row.className = "scale";
        const r = document.createElement("input"); r.type = "range"; r.min = item.low; r.max = item.high; r.step = item.step;
        r.value = String(item.low + Math.floor((item.high - item.low) / item.step / 2) * item.step);
        r.name = `q-${item.id}`; r.className = "unset"; r.setAttribute("aria-label", item.name || item.id);
        const out = document.createElement("output"); out.textContent = "not set";
        const set = () => { r.classList.remove("unset"); r.dataset.set = "1"; out.textContent = r.value; fs.classList.remove("missing"); };
        r.addEventListener("input", set); r.addEventListener("change", set);
        row.append(end(item.low_label, "end"), r, end(item.high_label, "end"), out);
        fs.append(row);
      }
      box.append(fs);
    });
  }
  function surveyAnswers(form) {
    const answers = {};
    for (const item of form.items) {
      const checked = document.querySelector(`#survey input[name="q-${item.id}"]:checked`);
      const range = document.querySelector(`#survey input[type=range][name="q-${item.id}"]`);
      if (checked) answers[item.id] = Number(checked.value);
      else if (range && range.dataset.set) answers[item.id] = Number(range.value);
    }
    return answers;
  }
  async function postSurvey(body) {
    $("survey-send").disabled = $("survey-skip").disabled = true;
    try {
      const r = await fetch(`/api/questionnaire?token=${encodeURIComponent(token)}`, {
        method: "POST", headers: { "Content-Type": "application/json" }, body: JSON.stringify(body) });
      const out = await r.json().catch(() => ({ error: `the server answered ${r.status}` }));
      if (!r.ok) {
        $("survey-error").textContent = out.error || `the server answered ${r.status}`;
        const m = /item (\S+) /.exec(out.error || "");
        const fs = m && document.querySelector(`#survey fieldset[data-item="${m[1]}"]`);
        if (fs) { fs.classList.add("missing"); fs.scrollIntoView({ block: "center" }); }
        return;
      }
      survey.forms = survey.forms.filter((f) => f.id !== body.instrument);
      notice(`${body.instrument}: ${out.status}`, "info");
      renderSurvey();
    } catch (e) {
      $("survey-error").textContent = `not sent (${e}): the connection may be down; try again`;
    } finally {
      $("survey-send").disabled = $("survey-skip").disabled = false;
    }
  }
  $("survey-form").addEventListener("submit", (e) => {
    e.preventDefault();
    const form = survey.forms[0];
    if (form) postSurvey({ instrument: form.id, answers: surveyAnswers(form) });
  });
  $("survey-skip").addEventListener("click", () => {
    const form = survey.forms[0];
    if (form) postSurvey({ instrument: form.id, skipped: true });
  });

  function onText(text) {
    let m;
    try { m = JSON.parse(text); } catch { return; }
    switch (m.type) {
      case "hello": setupRole(m); break;
      case "status": renderStatus(m); break;
      case "pong": {
        const now = performance.now(), rtt = now - m.t;
        push(stats.rtt, rtt);
        pings.push([rtt, m.server - (m.t + now) / 2]); if (pings.length > 20) pings.shift();
        stats.offset = pings.reduce((best, p) => (p[0] < best[0] ? p : best))[1];
        break;
      }
      case "ack": {
        const t0 = pendingKeys.get(m.id);
        if (t0 !== undefined) {
          pendingKeys.delete(m.id);
          push(stats.input_rtt, performance.now() - t0);
          if (stats.offset !== null) push(stats.input_motion, clientOf(m.moved) - t0);
          stats.acks += 1;
        }
        break;
      }
      case "notice": notice(m.text, m.level); break;
      case "scorecard": renderCard(m); break;
      case "scores": renderScores(m.episodes); break;
      case "questionnaire":
        if (R.role === "operator") { survey.forms = m.forms; survey.episodes = m.episodes; renderSurvey(); }
        break;
      case "refused":
        refused = true; banner(`refused: ${m.text}`); refusedView();
        break;
    }
  }

  function refusedView() {  // a refused page shows nothing that acts (its controls start hidden; this keeps them so)
    $("role").textContent = "refused";
    document.querySelectorAll("#controls button, .sliders, #keyhelp").forEach((b) => b.classList.add("hidden"));
  }

  function connect() {
    const proto = location.protocol === "https:" ? "wss" : "ws";
    ws = R.ws = new WebSocket(`${proto}://${location.host}/ws?token=${encodeURIComponent(token)}`);
    ws.binaryType = "arraybuffer";
    ws.onopen = () => { $("conn").textContent = "connected"; $("conn").className = "badge on"; };
    ws.onmessage = (ev) => (typeof ev.data === "string" ? onText(ev.data) : showFrame(ev.data));
    ws.onclose = (ev) => {
      $("conn").textContent = "offline"; $("conn").className = "badge off";
      R.keysDown.clear();
      if (refused || ev.code === 1008 || ev.code === 4409) {
        if (!refused) banner("the console refused this page: open the URL that `roboscope serve` printed (its token)");
        refusedView();
        return;
      }
      banner("connection lost: the tools are stopped; reconnecting\u2026");
      setTimeout(connect, 1000);
    };
  }

  setInterval(() => send({ type: "hb", t: performance.now() }), HEARTBEAT_MS);
  setInterval(() => send({ type: "ping", t: performance.now() }), PING_MS);
  setInterval(() => {
    const now = performance.now();
    stats.fps = (1000 * fpsCount) / (now - fpsT); fpsCount = 0; fpsT = now;
    const rep = { rtt: median(stats.rtt.slice(-20)), input_motion: median(stats.input_motion.slice(-50)),
                  frame_age: median(stats.frame_age.slice(-50)), fps: stats.fps };
    $("latency").textContent = `ping ${fmt(rep.rtt)} ms \u00b7 key\u2192motion ${fmt(rep.input_motion)} ms \u00b7 ` +
      `frame age ${fmt(rep.frame_age)} ms \u00b7 ${fmt(rep.fps, 0)} fps`;
    const clean = Object.fromEntries(Object.entries(rep).filter(([, v]) => Number.isFinite(v)));
    send({ type: "latency", ...clean });
  }, REPORT_MS);
  connect();
})();
