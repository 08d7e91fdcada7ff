// The operator station's page: live frames from the web console over a WebSocket, requests back.
// Every request is one JSON object with an op (see operator_console/web.py); the server checks it.
"use strict";

const DRIVE = { v: 0.3, omega: 0.8, jog: 0.2, periodMs: 50 };   // what a held key asks for, and how often
const state = { frame: null, pending: [], view: { scale: 40, cx: 0, cy: 0 }, drive: { v: 0, omega: 0 },
                keys: new Set(), stick: null, socket: null, jogKeys: new Set(), jogButtons: new Set(),
                jog: [0, 0, 0] };
// Figures the tests and the bench read: when the page loaded, frames, requests sent.
const metrics = { loadedAt: performance.now(), firstFrameAt: null, frames: 0, frameTimes: [], driveSent: 0,
                  lastDriveSentAt: null, closed: false };
window.excavator = { state, metrics };

const $ = (id) => document.getElementById(id);
const map = $("map"), mapCtx = map.getContext("2d"), arm = $("arm"), armCtx = arm.getContext("2d");

function send(message) {
  if (state.socket && state.socket.readyState === WebSocket.OPEN) {
    state.socket.send(JSON.stringify(message));
    return true;
  }
  return false;
}

// The station's token: from this page's address (?token=..., as the station printed it), kept for
// this tab's reloads and taken out of the address bar (screenshots, shoulders, history).
function stationToken() {
  const params = new URLSearchParams(location.search);
  const token = params.get("token");
  if (token) {
    sessionStorage.setItem("station-token", token);
    params.delete("token");
    history.replaceState(null, "", location.pathname + (params.toString() ? `?${params}` : ""));
  }
  return sessionStorage.getItem("station-token");
}
const TOKEN = stationToken();

function locked(text) {
  $("locked").hidden = false;
  $("locked-reason").textContent = text;
}

function connect() {
  if (!TOKEN) {
    locked("This address carries no access token.");
    return;
  }
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const socket = new WebSocket(`${scheme}://${location.host}/ws?token=${encodeURIComponent(TOKEN)}`);
  let opened = false;
  state.socket = socket;
  socket.onopen = () => {
    opened = true; $("locked").hidden = true;
    $("connection").textContent = "connected"; $("connection").className = "badge ok";
  };
  socket.onclose = (event) => {
    metrics.closed = true;
    $("connection").textContent = `disconnected${event.reason ? ": " + event.reason : ""}`;
    $("connection").className = "badge bad";
    // A handshake refused by the station never opens: most likely a token of an earlier start.
    if (!opened) locked("The station refused this page's token (it makes a new one at every start), or it is not running.");
    setTimeout(connect, opened ? 1000 : 3000);
  };
  socket.onmessage = (event) => {
    const data = JSON.parse(event.data);
    if (data.notice) { $("notice").textContent = data.notice; return; }
    const now = performance.now();
    if (metrics.firstFrameAt === null) metrics.firstFrameAt = now;
    metrics.frames += 1;
    metrics.frameTimes.push(now);
    if (metrics.frameTimes.length > 60) metrics.frameTimes.shift();
    state.frame = data;
    render();
  };
}

// -- map -------------------------------------------------------------------------------------------
function toScreen(x, y) {
  const v = state.view;
  return [map.width / 2 + (x - v.cx) * v.scale, map.height / 2 - (y - v.cy) * v.scale];
}
function toWorld(px, py) {
  const v = state.view;
  return [v.cx + (px - map.width / 2) / v.scale, v.cy - (py - map.height / 2) / v.scale];
}
function line(points, colour, width, dash) {
  if (!points || points.length < 2) return;
  mapCtx.beginPath();
  mapCtx.setLineDash(dash || []);
  points.forEach(([x, y], i) => { const [px, py] = toScreen(x, y); i ? mapCtx.lineTo(px, py) : mapCtx.moveTo(px, py); });
  mapCtx.strokeStyle = colour; mapCtx.lineWidth = width; mapCtx.stroke();
  mapCtx.setLineDash([]);
}
function dot(x, y, r, colour, hollow) {
  const [px, py] = toScreen(x, y);
  mapCtx.beginPath(); mapCtx.arc(px, py, r, 0, 2 * Math.PI);
  if (hollow) { mapCtx.strokeStyle = colour; mapCtx.lineWidth = 2; mapCtx.stroke(); }
  else { mapCtx.fillStyle = colour; mapCtx.fill(); }
}
function drawMap(f) {
  mapCtx.clearRect(0, 0, map.width, map.height);
  mapCtx.strokeStyle = "#ddd"; mapCtx.lineWidth = 1;     // 1 m grid
  const [x0, y1] = toWorld(0, 0), [x1, y0] = toWorld(map.width, map.height);
  for (let x = Math.ceil(x0); x <= x1; x++) line([[x, y0], [x, y1]], "#e2ddd2", 1);
  for (let y = Math.ceil(y0); y <= y1; y++) line([[x0, y], [x1, y]], "#e2ddd2", 1);
  if (f) {
    const [a, b, c, d] = f.workspace;
    line([[a, c], [b, c], [b, d], [a, d], [a, c]], "#888", 2, [6, 4]);
    line(f.planned, "#2e8b57", 2);
    line(f.trail, "#555", 2);
    (f.waypoints || []).forEach(([x, y]) => dot(x, y, 6, "#1f6fd1"));
    if (f.reference) dot(f.reference[0], f.reference[1], 5, "#d12f1f");
    if (f.pose) {
      const [x, y, th] = f.pose, [px, py] = toScreen(x, y), s = 14;
      mapCtx.save(); mapCtx.translate(px, py); mapCtx.rotate(-th);
      mapCtx.beginPath(); mapCtx.moveTo(s, 0); mapCtx.lineTo(-s * 0.6, s * 0.6); mapCtx.lineTo(-s * 0.6, -s * 0.6);
      mapCtx.closePath(); mapCtx.fillStyle = "#e67e22"; mapCtx.fill(); mapCtx.restore();
    }
  }
  state.pending.forEach(([x, y], i) => { dot(x, y, 7, "#1f6fd1", true); const [px, py] = toScreen(x, y);
    mapCtx.fillStyle = "#1f6fd1"; mapCtx.fillText(String(i + 1), px + 9, py - 9); });
}
map.addEventListener("click", (event) => {
  const rect = map.getBoundingClientRect();
  const [x, y] = toWorld(event.clientX - rect.left, event.clientY - rect.top);
  state.pending.push([Math.round(x * 100) / 100, Math.round(y * 100) / 100]);
  updatePending(); render();
});
map.addEventListener("wheel", (event) => {
  event.preventDefault();
  state.view.scale = Math.min(400, Math.max(5, state.view.scale * (event.deltaY < 0 ? 1.2 : 1 / 1.2)));
  render();
});
let panFrom = null;
map.addEventListener("contextmenu", (event) => event.preventDefault());
map.addEventListener("mousedown", (event) => { if (event.button === 2) panFrom = [event.clientX, event.clientY]; });
window.addEventListener("mouseup", () => { panFrom = null; });
map.addEventListener("mousemove", (event) => {
  if (!panFrom) return;
  state.view.cx -= (event.clientX - panFrom[0]) / state.view.scale;
  state.view.cy += (event.clientY - panFrom[1]) / state.view.scale;
  panFrom = [event.clientX, event.clientY]; render();
});
function updatePending() {
  $("pending").textContent = state.pending.length ? `${state.pending.length} waypoint(s) placed` : "no waypoints placed";
  $("send").disabled = state.pending.length === 0;
}
$("send").onclick = () => { if (send({ op: "mission", waypoints: state.pending })) { state.pending = []; updatePending(); } };
$("cancel").onclick = () => send({ op: "cancel" });
$("clear").onclick = () => { state.pending = []; updatePending(); render(); };

// -- e-stop, control, arm ----------------------------------------------------------------------------
// An e-stop that cannot be sent says so at once (the connection is down; the page reconnects).
function sendEstop() {
  if (!send({ op: "estop" })) $("notice").textContent = "E-STOP NOT SENT: not connected to the console server";
}
$("estop").onclick = sendEstop;
$("release").onclick = () => { if (confirm("Release the e-stop? The machine may move again.")) send({ op: "release", confirm: true }); };
$("take-control").onclick = () => send({ op: "take_control" });
$("dig").onclick = () => send({ op: "dig" });

// -- driving: held keys or the stick; releasing either (or leaving the page) sends a stop ----------------
const KEYS = { KeyW: [1, 0], ArrowUp: [1, 0], KeyS: [-1, 0], ArrowDown: [-1, 0],
               KeyA: [0, 1], ArrowLeft: [0, 1], KeyD: [0, -1], ArrowRight: [0, -1] };
function wanted() {
  if (state.stick) return state.stick;
  let v = 0, w = 0;
  state.keys.forEach((k) => { v += KEYS[k][0]; w += KEYS[k][1]; });
  return { v: Math.sign(v) * DRIVE.v, omega: Math.sign(w) * DRIVE.omega };
}
const JOG_KEYS = { KeyR: [0, 1], KeyF: [0, -1], KeyT: [1, 1], KeyG: [1, -1], KeyY: [2, 1], KeyH: [2, -1] };
function wantedJog() {
  const rates = [0, 0, 0];
  [...state.jogKeys].map((k) => JOG_KEYS[k]).concat([...state.jogButtons]).forEach(([j, sign]) => { rates[j] += sign; });
  return rates.map((r) => Math.sign(r) * DRIVE.jog);
}
function jogTick() {
  const rates = wantedJog(), moving = rates.some((r) => r !== 0), wasMoving = state.jog.some((r) => r !== 0);
  if (moving || wasMoving) send({ op: "jog", rates });
  state.jog = rates;
}
setInterval(jogTick, DRIVE.periodMs);
document.querySelectorAll(".jog button").forEach((button) => {
  const joint = [Number(button.dataset.joint), Number(button.dataset.sign)];
  const stop = () => { state.jogButtons.delete(joint); button.classList.remove("held"); jogTick(); };
  button.addEventListener("pointerdown", () => { state.jogButtons.add(joint); button.classList.add("held"); jogTick(); });
  button.addEventListener("pointerup", stop);
  button.addEventListener("pointerleave", stop);
});
function driveTick() {
  const { v, omega } = wanted();
  const moving = v !== 0 || omega !== 0, wasMoving = state.drive.v !== 0 || state.drive.omega !== 0;
  if (moving || wasMoving) {
    if (send({ op: "drive", v, omega })) { metrics.driveSent += 1; metrics.lastDriveSentAt = performance.now(); }
  }
  state.drive = { v, omega };
  $("drive-state").textContent = moving ? `driving ${v.toFixed(2)} m/s, ${omega.toFixed(2)} rad/s` : "stopped";
}
setInterval(driveTick, DRIVE.periodMs);
document.addEventListener("keydown", (event) => {
  if (event.code === "Space") { event.preventDefault(); if (!event.repeat) sendEstop(); return; }
  if (KEYS[event.code]) { event.preventDefault(); if (!state.keys.has(event.code)) { state.keys.add(event.code); driveTick(); } }
  if (JOG_KEYS[event.code] && !state.jogKeys.has(event.code)) { state.jogKeys.add(event.code); jogTick(); }
});
document.addEventListener("keyup", (event) => {
  if (KEYS[event.code]) { state.keys.delete(event.code); driveTick(); }
  if (JOG_KEYS[event.code]) { state.jogKeys.delete(event.code); jogTick(); }
});
window.addEventListener("blur", () => {
  state.keys.clear(); state.stick = null; state.jogKeys.clear(); state.jogButtons.clear(); driveTick(); jogTick();
});
const stick = $("stick"), knob = $("knob");
function stickAt(event) {
  const rect = stick.getBoundingClientRect(), r = rect.width / 2;
  const dx = Math.max(-1, Math.min(1, (event.clientX - rect.left - r) / r));
  const dy = Math.max(-1, Math.min(1, (event.clientY - rect.top - r) / r));
  knob.style.left = `${50 + dx * 50}px`; knob.style.top = `${50 + dy * 50}px`;
  state.stick = { v: -dy * DRIVE.v, omega: -dx * DRIVE.omega };
}
stick.addEventListener("pointerdown", (event) => { stick.setPointerCapture(event.pointerId); stickAt(event); driveTick(); });
stick.addEventListener("pointermove", (event) => { if (state.stick) stickAt(event); });
stick.addEventListener("pointerup", () => { state.stick = null; knob.style.left = "50px"; knob.style.top = "50px"; driveTick(); });

// -- panels ----------------------------------------------------------------------------------------
const finite = (x) => x !== undefined && x !== null && Number.isFinite(Number(x));
function list(id, entries) {
  $(id).innerHTML = entries.map(([k, v]) => `<dt>${k}</dt><dd>${v === undefined ? "-" : v}</dd>`).join("");
}
function drawArm(a) {
  armCtx.clearRect(0, 0, arm.width, arm.height);
  const s = 18, ox = 60, oy = 130, p = (q) => [ox + q[0] * s, oy - q[1] * s];
  armCtx.strokeStyle = "#8b6f47"; armCtx.beginPath(); armCtx.moveTo(0, oy + 1.5 * s); armCtx.lineTo(arm.width, oy + 1.5 * s); armCtx.stroke();
  if (!a) return;
  armCtx.strokeStyle = "#e6a117"; armCtx.lineWidth = 6; armCtx.beginPath(); armCtx.moveTo(ox, oy);
  [a.O2, a.O3, a.O4].forEach((q) => armCtx.lineTo(...p(q))); armCtx.stroke(); armCtx.lineWidth = 1;
}
function render() {
  const f = state.frame;
  drawMap(f);
  if (!f) return;
  const times = metrics.frameTimes;
  if (times.length > 1) $("fps").textContent = `${((times.length - 1) * 1000 / (times[times.length - 1] - times[0])).toFixed(1)} frames/s`;
  const c = f.control;
  $("control").textContent = c.holder === c.you ? "you have control" : "watching";
  $("control").className = c.holder === c.you ? "badge ok" : "badge";
  const m = f.machine, estop = m.state === "estop";
  $("estop").className = estop ? "estop engaged" : "estop";
  list("machine", [["state", m.state], ["pose", f.pose && `${f.pose[0].toFixed(2)}, ${f.pose[1].toFixed(2)} m, ${(f.pose[2] * 180 / Math.PI).toFixed(0)} deg`],
                   ["speed", `${f.speed[0].toFixed(2)} m/s`]]);
  const s = f.mission;
  list("mission", [["state", s.state], ["progress", finite(s.progress) ? `${(s.progress * 100).toFixed(0)} %` : undefined],
                   ["error", finite(s.position_error_m) ? `${(s.position_error_m * 1000).toFixed(1)} mm` : undefined],
                   ["message", s.message],
                   ["driving", s.driving === "1" ? "yes" : "no"]]);
  $("arm-state").textContent = f.arm_status.state || "";
  drawArm(f.arm);
  $("links").querySelector("tbody").innerHTML = Object.entries(f.links).map(([name, l]) => {
    const loss = l.sent > 0 ? (100 * l.dropped / l.sent).toFixed(1) : "-";
    return `<tr><td>${name}</td><td>${l.message}</td><td>${l.delay_p50_ms || "-"}</td><td>${loss}</td></tr>`;
  }).join("");
}

render();
connect();
