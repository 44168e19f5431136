// ppcdm view: the page's script. Plain DOM and canvas, no library, nothing fetched from
// elsewhere. Messages from the view's WebSocket (/ws): snapshot, tick, status, event, daemon.
"use strict";

const HISTORY_S = 60;
const PATH_S = 30;
const MAX_EVENTS = 50;
const COMMAND_TEXT = {
  arm: "Arm the rig? The drives are enabled and the cables pretension, then the law runs (ACTIVE).",
  stop: "Stop safely? Tensions ramp to the pretension and the drives are disabled.",
  reset: "Reset the latched fault? Refused while its cause persists; then Arm to run again.",
};

const view = {
  config: {}, status: null, daemon: { up: false, why: "connecting" }, ticks: [], events: [],
  last: null, delays: [], dirty: false, socketUp: false, ws: null,
  playback: null, dragging: false,
};
window.ppcdmView = view; // read by the browser tests and handy in the console

const $ = (id) => document.getElementById(id);
const fmt = (v, digits) => (v === null || v === undefined || !Number.isFinite(v) ? "–" : v.toFixed(digits));

function clockTime(wall) {
  const d = new Date(wall * 1000);
  return d.toLocaleTimeString("en-GB", { hour12: false }) + "." + String(d.getMilliseconds()).padStart(3, "0");
}

function percentile(values, p) {
  if (!values.length) return NaN;
  const s = [...values].sort((a, b) => a - b);
  return s[Math.min(s.length - 1, Math.floor((p / 100) * s.length))];
}

// --- messages ------------------------------------------------------------------------------
function handle(msg) {
  switch (msg.type) {
    case "snapshot":
      view.config = msg.config || {};
      view.daemon = msg.daemon;
      view.status = msg.status;
      view.ticks = msg.ticks || [];
      view.events = (msg.events || []).slice(-MAX_EVENTS);
      view.last = view.ticks.length ? view.ticks[view.ticks.length - 1] : null;
      renderConfig(); renderDaemon(); renderStatus(); renderEvents(); renderTick();
      break;
    case "tick": {
      if (!view.config.playback) {
        view.delays.push(Date.now() / 1000 - msg.wall_s);
        if (view.delays.length > 1000) view.delays.shift();
      }
      view.ticks.push(msg);
      view.last = msg;
      trimTicks();
      renderTick();
      break;
    }
    case "status": view.status = msg.doc; renderStatus(); break;
    case "event":
      view.events.push(msg);
      if (view.events.length > MAX_EVENTS) view.events.shift();
      renderEvents(); renderState();
      break;
    case "daemon": view.daemon = msg; renderDaemon(); break;
    case "playback": view.playback = msg; renderPlayback(); break;
  }
  view.dirty = true;
}

function trimTicks() {
  const newest = view.ticks[view.ticks.length - 1].wall_s;
  while (view.ticks.length && view.ticks[0].wall_s < newest - HISTORY_S) view.ticks.shift();
}

function connect() {
  const ws = new WebSocket(`ws://${location.host}/ws`);
  view.ws = ws;
  ws.onopen = () => { view.socketUp = true; renderDaemon(); };
  ws.onmessage = (e) => handle(JSON.parse(e.data));
  ws.onclose = () => {
    view.socketUp = false;
    renderDaemon();
    setTimeout(connect, 1000);
  };
}

// --- the numbers ----------------------------------------------------------------------------
function currentState() {
  if (view.last) return view.last.state;
  return view.status ? view.status.state : "…";
}

function renderState() {
  const state = currentState();
  const el = $("state");
  el.textContent = state;
  el.className = "state " + state;
  const s = view.status || {};
  const last = lastTransition(state);
  $("cause").textContent = last ? last.cause : s.cause || "";
  $("armed").textContent = s.armed === undefined ? "…" : s.armed ? "armed" : "disarmed";
  const latched = $("latched");
  latched.textContent = s.latched ? `LATCHED: ${s.latch_cause}` : "no fault latched";
  latched.className = s.latched ? "latched" : "";
}

function lastTransition(state) {
  for (let i = view.events.length - 1; i >= 0; i--) {
    const e = view.events[i];
    if (e.kind === "transition") return e.target === state ? e : null;
  }
  return null;
}

// the page's "now": the wall clock live, the position's time in a recording
function nowWall() {
  if (view.config.playback) return view.last ? view.last.wall_s : NaN;
  return Date.now() / 1000;
}

function renderTimeInState() {
  const t = lastTransition(currentState());
  $("in-state").textContent = t ? `${fmt(nowWall() - t.wall_s, 1)} s` : "since start";
  if (view.config.playback) {
    $("delay").textContent = "– (a recording)";
    return;
  }
  const d = view.delays.slice(-250);
  $("delay").textContent = d.length
    ? `p50 ${fmt(percentile(d, 50) * 1000, 0)} ms, p99 ${fmt(percentile(d, 99) * 1000, 0)} ms`
    : "–";
}

function renderTick() {
  renderState();
  const t = view.last;
  if (!t) return;
  $("theta-x").textContent = fmt(t.theta_deg[0], 3);
  $("theta-y").textContent = fmt(t.theta_deg[1], 3);
  $("roll").textContent = fmt(t.roll_deg, 2);
  $("pitch").textContent = fmt(t.pitch_deg, 2);
  $("hoist").textContent = fmt(t.hoist_m, 3);
  renderTensions(t);
  const rows = [1, 2, 3].map((i) =>
    `<tr><td>${["I", "II", "III"][i - 1]}</td><td>${fmt(t.length_m[i - 1], 3)} m</td>` +
    `<td>${fmt(t.speed_m_s[i - 1], 3)} m/s</td><td>${fmt(t.speed_cmd_m_s[i - 1], 3)} m/s</td></tr>`);
  $("cables").tBodies[0].innerHTML = rows.join("");
}

function bar(label, value, scaleMax, marks, target, outside, text) {
  const row = document.createElement("div");
  row.className = "bar-row";
  const name = document.createElement("span");
  name.textContent = label;
  const b = document.createElement("div");
  b.className = "bar";
  const fill = document.createElement("div");
  fill.className = "fill" + (outside ? " out" : "");
  fill.style.width = `${Math.max(0, Math.min(100, (100 * (value || 0)) / scaleMax))}%`;
  b.appendChild(fill);
  for (const [v, cls] of marks) {
    const m = document.createElement("div");
    m.className = "mark " + (cls || "");
    m.style.left = `${(100 * v) / scaleMax}%`;
    b.appendChild(m);
  }
  if (Number.isFinite(target)) {
    const m = document.createElement("div");
    m.className = "target";
    m.style.left = `${(100 * target) / scaleMax}%`;
    b.appendChild(m);
  }
  const val = document.createElement("span");
  val.textContent = text;
  row.append(name, b, val);
  return row;
}

function renderTensions(t) {
  const c = view.config;
  if (!c.t_max_n) return;
  const box = $("tensions");
  box.replaceChildren();
  const top = c.t_max_n * 1.1;
  t.tension_n.forEach((v, i) => {
    const out = Number.isFinite(v) && (v < c.t_min_n || v > c.t_max_n);
    box.appendChild(bar(`T${["I", "II", "III"][i]}`, v, top, [[c.t_min_n], [c.t_max_n]],
      t.target_n[i], out, `${fmt(v, 1)} N`));
  });
  const w = c.weight_n;
  box.appendChild(bar("lifting", t.lift_n, w * 1.3, [[w, "weight"]], NaN, false,
    `${fmt(t.lift_n, 1)} N (${fmt((100 * t.lift_n) / w, 0)}% m·g)`));
  const lim = $("theta-limit");
  lim.textContent = `limits ±${c.max_swing_deg}° (supervisor: HOLD beyond)`;
}

function renderConfig() {
  const c = view.config;
  $("rig").textContent = c.rig_name || "";
  $("law").textContent = c.law ? `law ${c.law} ·` : "";
  $("run-id").textContent = c.run_id || "–";
  $("commands").hidden = !!c.read_only;
  $("playback").hidden = !c.playback;
  if (c.playback) {
    const sel = $("pb-speed");
    sel.replaceChildren(...c.speeds.map((x) => new Option(`${x}×`, String(x), x === 1, x === 1)));
    $("pb-notes").textContent = (c.notes || []).join("; ");
  }
}

function renderPlayback() {
  const p = view.playback;
  $("pb-play").textContent = p.playing ? "Pause" : "Play";
  if (!view.dragging) $("pb-slider").value = String(Math.round((1000 * p.position_s) / (p.duration_s || 1)));
  $("pb-time").textContent = `${fmt(p.position_s, 1)} / ${fmt(p.duration_s, 1)} s`;
  $("pb-speed").value = String(p.speed);
}

function sendControl(msg) {
  if (view.ws && view.ws.readyState === WebSocket.OPEN) view.ws.send(JSON.stringify(msg));
}

function setUpPlayback() {
  $("pb-play").addEventListener("click", () => sendControl({ type: view.playback && view.playback.playing ? "pause" : "play" }));
  $("pb-speed").addEventListener("change", (e) => sendControl({ type: "speed", speed: Number(e.target.value) }));
  const slider = $("pb-slider");
  slider.addEventListener("input", () => { view.dragging = true; });
  slider.addEventListener("change", () => {
    view.dragging = false;
    const d = view.playback ? view.playback.duration_s : 0;
    sendControl({ type: "seek", position_s: (Number(slider.value) / 1000) * d });
  });
}

function renderDaemon() {
  const b = $("banner");
  if (!view.socketUp) {
    b.textContent = "The view's server does not answer: reconnecting…";
    b.hidden = false;
  } else if (!view.daemon.up) {
    b.textContent = `Daemon not running — ${view.daemon.why} (retrying every second)`;
    b.hidden = false;
  } else {
    b.hidden = true;
  }
}

function renderStatus() {
  renderState();
  const s = view.status;
  if (!s || !s.latency_us) return;
  const h = s.health || {};
  if (view.config.playback) h.bus_healthy = undefined;
  if (s.run_id) $("run-id").textContent = s.run_id; // the hello may predate the recording
  const kv = [
    ["rate", `${fmt(s.rate_hz, 0)} Hz, ${s.ticks} ticks`],
    ["overruns", `${s.overruns} (${s.skipped_cycles} cycles skipped)`],
    ["wake-up", `p50 ${fmt(s.latency_us.p50, 0)} µs · p99 ${fmt(s.latency_us.p99, 0)} µs · max ${fmt(s.latency_us.max, 0)} µs`],
    ["tick time", `p50 ${fmt(s.compute_us.p50, 0)} µs · p99 ${fmt(s.compute_us.p99, 0)} µs · max ${fmt(s.compute_us.max, 0)} µs`],
    ["HAL errors", `read ${h.hal_read_errors} · write ${h.hal_write_errors}`],
    ["recording", `${h.recording}, ${s.recorded} rows, ${s.dropped} dropped`],
    ["uptime", `${fmt(s.uptime_s, 0)} s`],
  ];
  $("loop").innerHTML = kv.map(([k, v]) => `<dt>${k}</dt><dd>${v}</dd>`).join("");
  const bus = h.bus || {};
  const summary = $("bus-summary");
  summary.textContent = h.bus_healthy ? "bus healthy" : "BUS NOT HEALTHY";
  summary.className = h.bus_healthy ? "good" : "bad";
  if (view.config.playback) {
    summary.textContent = "bus health is not recorded";
    summary.className = "muted";
  }
  if (bus.another_master) summary.textContent += ` · ${bus.another_master}`;
  if (bus.frames) summary.textContent += " · " + Object.entries(bus.frames).map(([k, v]) => `${k.replace(/_/g, " ")} ${v}`).join(", ");
  const body = $("nodes").tBodies[0];
  body.replaceChildren();
  for (const [id, n] of Object.entries(bus.nodes || {})) {
    const tr = document.createElement("tr");
    const extra = [n.emcy, n.fault].filter((x) => x).join("; ");
    for (const text of [id, n.kind || "?", n.nmt || "?",
      n.heartbeat_age_ms === null || n.heartbeat_age_ms === undefined ? "–" : `${fmt(n.heartbeat_age_ms, 0)} ms`, extra]) {
      const td = document.createElement("td");
      td.textContent = text;
      tr.appendChild(td);
    }
    if (extra) tr.className = "bad";
    body.appendChild(tr);
  }
}

function eventText(e) {
  switch (e.kind) {
    case "transition": return `${e.source} → ${e.target}: ${e.cause}`;
    case "command": return `${e.command} by ${e.user}: ${e.ok ? "done" : "refused"} — ${e.message}`;
    case "reload": return `reload ${e.ok ? "validated" : "refused"}: ${e.message}`;
    case "latch": return `latched (${e.state}): ${e.cause}`;
    case "recorded": return e.message;
    default: return `${e.kind}: ${JSON.stringify(e)}`;
  }
}

function renderEvents() {
  const list = $("events");
  list.replaceChildren();
  for (const e of [...view.events].reverse()) {
    const li = document.createElement("li");
    li.dataset.kind = e.kind;
    if (e.kind === "transition" && ["FAULT", "SAFE"].includes(e.target)) li.className = "to-bad";
    else if (e.kind === "transition" && e.target === "HOLD") li.className = "to-warn";
    else if (e.ok === false) li.className = "to-bad";
    const time = document.createElement("time");
    time.textContent = e.wall_s ? clockTime(e.wall_s) : "";
    li.append(time, document.createTextNode(eventText(e)));
    list.appendChild(li);
  }
}

// --- the drawings ---------------------------------------------------------------------------
function drawTheta() {
  const cv = $("theta-chart");
  const g = cv.getContext("2d");
  const W = cv.width, H = cv.height, L = 56, R = 10, T = 10, B = 24;
  g.clearRect(0, 0, W, H);
  const ticks = view.ticks;
  const now = ticks.length ? ticks[ticks.length - 1].wall_s : Date.now() / 1000;
  let span = 0.2;
  for (const t of ticks) for (const v of t.theta_deg) if (v !== null) span = Math.max(span, Math.abs(v) * 1.25);
  const limit = view.config.max_swing_deg;
  const x = (w) => L + ((w - (now - HISTORY_S)) / HISTORY_S) * (W - L - R);
  const y = (v) => T + ((span - v) / (2 * span)) * (H - T - B);
  g.strokeStyle = "#d5d9e0"; g.fillStyle = "#667085"; g.font = "11px system-ui"; g.lineWidth = 1;
  for (let k = -2; k <= 2; k++) {
    const v = (k * span) / 2;
    g.beginPath(); g.moveTo(L, y(v)); g.lineTo(W - R, y(v)); g.stroke();
    g.fillText(`${v.toFixed(span < 1 ? 2 : 1)}°`, 4, y(v) + 4);
  }
  for (let s = 0; s <= HISTORY_S; s += 10) g.fillText(`-${HISTORY_S - s} s`, x(now - HISTORY_S + s) - 12, H - 6);
  if (limit && limit <= span) {
    g.strokeStyle = "#c62828"; g.setLineDash([6, 4]);
    for (const v of [limit, -limit]) { g.beginPath(); g.moveTo(L, y(v)); g.lineTo(W - R, y(v)); g.stroke(); }
    g.setLineDash([]);
  }
  [["#1f6feb", 0], ["#d9480f", 1]].forEach(([colour, k]) => {
    g.strokeStyle = colour; g.lineWidth = 1.5; g.beginPath();
    let pen = false;
    for (const t of ticks) {
      const v = t.theta_deg[k];
      if (v === null) { pen = false; continue; }
      if (pen) g.lineTo(x(t.wall_s), y(v)); else g.moveTo(x(t.wall_s), y(v));
      pen = true;
    }
    g.stroke();
  });
}

function drawPath() {
  const cv = $("path");
  const g = cv.getContext("2d");
  const W = cv.width, H = cv.height, M = 30;
  g.clearRect(0, 0, W, H);
  const ticks = view.ticks;
  if (!ticks.length) return;
  const newest = ticks[ticks.length - 1].wall_s;
  const pts = ticks.filter((t) => t.wall_s >= newest - PATH_S && t.deck_cm[0] !== null).map((t) => t.deck_cm);
  if (!pts.length) return;
  let x0 = Infinity, x1 = -Infinity, y0 = Infinity, y1 = -Infinity;
  for (const [px, py] of pts) { x0 = Math.min(x0, px); x1 = Math.max(x1, px); y0 = Math.min(y0, py); y1 = Math.max(y1, py); }
  const cx = (x0 + x1) / 2, cy = (y0 + y1) / 2;
  const half = Math.max(0.25, (x1 - x0) / 2, (y1 - y0) / 2) * 1.15;
  const scale = (Math.min(W, H) / 2 - M) / half;
  // x_d along x_S to the right, y_d along y_S up
  const X = (v) => W / 2 + (v - cx) * scale, Y = (v) => H / 2 - (v - cy) * scale;
  g.strokeStyle = "#d5d9e0"; g.lineWidth = 1;
  g.strokeRect(X(cx - half), Y(cy + half), 2 * half * scale, 2 * half * scale);
  g.fillStyle = "#667085"; g.font = "11px system-ui";
  g.fillText(`${(cx - half).toFixed(2)} cm`, X(cx - half), H - 6);
  g.fillText(`${(cx + half).toFixed(2)}`, X(cx + half) - 30, H - 6);
  g.fillText(`y ${(cy + half).toFixed(2)}`, 2, Y(cy + half) + 10);
  g.strokeStyle = "#1f6feb"; g.lineWidth = 1; g.beginPath();
  pts.forEach(([px, py], i) => (i ? g.lineTo(X(px), Y(py)) : g.moveTo(X(px), Y(py))));
  g.stroke();
  g.setLineDash([5, 3]); g.strokeStyle = "#667085";
  g.strokeRect(X(x0), Y(y1), (x1 - x0) * scale, (y1 - y0) * scale);
  g.setLineDash([2, 3]); g.strokeStyle = "#1c2330"; g.beginPath();
  g.ellipse(X(cx), Y(cy), Math.max(0.5, ((x1 - x0) / 2) * scale), Math.max(0.5, ((y1 - y0) / 2) * scale), 0, 0, 2 * Math.PI);
  g.stroke(); g.setLineDash([]);
  const [lx, ly] = pts[pts.length - 1];
  g.fillStyle = "#d9480f"; g.beginPath(); g.arc(X(lx), Y(ly), 4, 0, 2 * Math.PI); g.fill();
  const space = (Math.PI / 4) * (x1 - x0) * (y1 - y0);
  $("swing-space").textContent =
    `swing space S = π/4·Δx·Δy = ${space.toPrecision(3)} cm² (Δx ${(x1 - x0).toFixed(2)} cm, Δy ${(y1 - y0).toFixed(2)} cm; ` +
    `payload at x ${lx.toFixed(1)}, y ${ly.toFixed(1)} cm from the crane base)`;
}

function frame() {
  if (view.dirty) {
    view.dirty = false;
    drawTheta();
    drawPath();
  }
  requestAnimationFrame(frame);
}

// --- commands -------------------------------------------------------------------------------
function takeToken() {
  const m = location.hash.match(/token=([A-Za-z0-9_-]+)/);
  if (m) {
    sessionStorage.setItem("ppcdm-token", m[1]);
    history.replaceState(null, "", location.pathname); // out of the address bar and history
  }
  $("token").value = sessionStorage.getItem("ppcdm-token") || "";
  $("token-form").addEventListener("submit", (e) => e.preventDefault());
  $("token").addEventListener("change", (e) => sessionStorage.setItem("ppcdm-token", e.target.value.trim()));
}

let pending = null;

function ask(command) {
  pending = command;
  $("confirm-text").textContent = COMMAND_TEXT[command];
  $("confirm-yes").textContent = command[0].toUpperCase() + command.slice(1);
  $("confirm").hidden = false;
}

async function send(command) {
  const out = $("cmd-outcome");
  out.className = "outcome";
  out.textContent = `${command}: waiting for the daemon…`;
  try {
    const resp = await fetch(`/api/command/${command}`, {
      method: "POST",
      headers: { "Content-Type": "application/json", "X-PPCDM-Token": $("token").value.trim() },
      body: "{}",
      credentials: "omit",
    });
    const answer = await resp.json();
    out.className = "outcome " + (answer.ok ? "ok" : "refused");
    out.textContent = `${command}: ${answer.ok ? "done" : "refused"} — ${answer.message}`;
  } catch (err) {
    out.className = "outcome refused";
    out.textContent = `${command}: the view's server does not answer (${err})`;
  }
}

function setUpCommands() {
  for (const b of document.querySelectorAll("[data-command]")) b.addEventListener("click", () => ask(b.dataset.command));
  $("confirm-yes").addEventListener("click", () => { $("confirm").hidden = true; if (pending) send(pending); pending = null; });
  $("confirm-no").addEventListener("click", () => { $("confirm").hidden = true; pending = null; });
}

takeToken();
setUpCommands();
setUpPlayback();
connect();
setInterval(renderTimeInState, 200);
requestAnimationFrame(frame);
