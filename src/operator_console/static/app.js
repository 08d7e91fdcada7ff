// The operator station's page: live frames and camera images from the web console over one
// WebSocket, requests back. Every request is one JSON object with an op (operator_console/web.py);
// the server checks it and turns deflections into speeds by the operator core, so this page holds
// no limits: it gets its settings (periods, the stale threshold) in the first frame.
"use strict";

const state = { settings: null, frame: null, frameAt: null, pending: [], view: { scale: 40, cx: 0, cy: 0 },
                keys: new Set(), turboKey: false, stick: null, jogKeys: new Set(), jogButtons: new Set(),
                moving: false, jogging: false, socket: null, pad: null, padSuspended: false, estopPressed: false,
                camera: { bitmap: null, times: [] }, stale: "waiting for the station", rumble: 0 };
// Figures the tests and the benchmarks read (times on the page's clock, epoch in milliseconds).
const metrics = { loadedAt: performance.now(), firstFrameAt: null, frames: 0, frameTimes: [], driveSent: 0,
                  lastDriveSentAt: null, closed: false, camera: { frames: 0, glassMs: [], lastStampNs: null },
                  staleChanges: [], rumble: [], drives: [] };
window.excavator = { state, metrics };

const $ = (id) => document.getElementById(id);
const epochMs = () => performance.timeOrigin + performance.now();

// -- canvases, sharp on high-DPI screens: the backing store at devicePixelRatio, drawn in CSS pixels --
function sharp(canvas) {
  const ratio = window.devicePixelRatio || 1, rect = canvas.getBoundingClientRect();
  canvas.width = Math.round(rect.width * ratio);
  canvas.height = Math.round(rect.height * ratio);
  const ctx = canvas.getContext("2d");
  ctx.setTransform(ratio, 0, 0, ratio, 0, 0);
  return { canvas, ctx, width: rect.width, height: rect.height };
}
let map, arm, camera;
function layout() { map = sharp($("map")); arm = sharp($("arm")); camera = sharp($("camera")); render(); drawCamera(); }

// -- connection -------------------------------------------------------------------------------------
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

function send(message) {
  if (state.socket && state.socket.readyState === WebSocket.OPEN) {
    state.socket.send(JSON.stringify(message));
    return true;
  }
  return false;
}

function connect() {
  if (!TOKEN) {
    locked("This address carries no access token.");
    return;
  }
  const scheme = location.protocol === "https:" ? "wss" : "ws";
  const socket = new WebSocket(`${scheme}://${location.host}/ws?token=${encodeURIComponent(TOKEN)}`);
  socket.binaryType = "arraybuffer";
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
    if (typeof event.data !== "string") { onImage(event.data); return; }
    const data = JSON.parse(event.data);
    if (data.settings) { state.settings = data.settings; return; }
    if (data.notice) { $("notice").textContent = data.notice; return; }
    const now = performance.now();
    if (metrics.firstFrameAt === null) metrics.firstFrameAt = now;
    metrics.frames += 1;
    metrics.frameTimes.push(now);
    if (metrics.frameTimes.length > 60) metrics.frameTimes.shift();
    state.frame = data;
    state.frameAt = now;
    render();
  };
}

// -- the camera: each frame that came through, its age and rate -----------------------------------------
function onImage(buffer) {
  const length = new DataView(buffer).getUint32(0);
  const head = JSON.parse(new TextDecoder().decode(new Uint8Array(buffer, 4, length)));
  createImageBitmap(new Blob([new Uint8Array(buffer, 4 + length)], { type: "image/jpeg" })).then((bitmap) => {
    if (state.camera.bitmap) state.camera.bitmap.close();
    state.camera.bitmap = bitmap;
    drawCamera();
    const shown = epochMs(), times = state.camera.times;
    metrics.camera.frames += 1;
    metrics.camera.lastStampNs = head.stamp_ns;
    metrics.camera.glassMs.push(shown - head.stamp_ns / 1e6);      // machine's stamp to on screen
    if (metrics.camera.glassMs.length > 2000) metrics.camera.glassMs.shift();
    times.push(shown);
    if (times.length > 30) times.shift();
    if (times.length > 1) $("camera-fps").textContent = `${((times.length - 1) * 1000 / (times[times.length - 1] - times[0])).toFixed(1)} frames/s`;
  }, () => { $("notice").textContent = "a camera frame could not be decoded"; });
}
function drawCamera() {
  if (!camera) return;
  const { ctx, width, height } = camera;
  if (state.camera.bitmap) ctx.drawImage(state.camera.bitmap, 0, 0, width, height);
  else { ctx.fillStyle = "#333"; ctx.fillRect(0, 0, width, height); }
}

// -- ages and staleness: the machine's stamps, carried forward by the time since the frame came ----------
function ages(now) {
  const out = {};
  const since = state.frameAt === null ? 0 : now - state.frameAt;
  for (const [view, age] of Object.entries(state.frame ? state.frame.ages_ms : {})) out[view] = age === null ? null : age + since;
  return out;
}
function staleReason(now) {
  if (!state.frame || !state.settings) return "waiting for the station";
  const a = ages(now), limit = state.settings.stale_after_ms;
  if (a.pose === null) return "no data from the machine yet";
  if (a.pose > limit) return `no data from the machine for ${(a.pose / 1000).toFixed(1)} s`;
  if (a.camera !== null && a.camera > limit) return `no camera frames from the machine for ${(a.camera / 1000).toFixed(1)} s`;
  return null;
}
function showAge(id, panel, age, none) {
  const el = $(id), limit = state.settings ? state.settings.stale_after_ms : 500;
  el.textContent = age === null || age === undefined ? none : age < 1000 ? `${age.toFixed(0)} ms old` : `${(age / 1000).toFixed(1)} s old`;
  const old = age !== null && age !== undefined && age > limit;
  el.classList.toggle("old", old);
  $(panel).classList.toggle("stale", old);
}
function watch() {
  const now = performance.now(), a = ages(now);
  showAge("age-pose", "map-panel", a.pose, "no pose");
  showAge("age-camera", "camera-panel", a.camera, "no frames");
  showAge("age-machine", "machine-panel", a.machine, "no status");
  showAge("age-arm", "arm-panel", a.arm, "no joint states");
  const reason = staleReason(now);
  if (reason !== state.stale) {
    metrics.staleChanges.push({ at: epochMs(), stale: reason !== null, reason });
    state.stale = reason;
    if (reason !== null) controlTick();          // stop at once, not at the next tick
  }
  const banner = $("stale-banner");
  banner.hidden = reason === null || !state.frame;
  if (reason !== null) banner.textContent = `${reason}: what the station shows is stale, and driving is stopped`;
  requestAnimationFrame(watch);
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
  const c = map.ctx;
  c.beginPath();
  c.setLineDash(dash || []);
  points.forEach(([x, y], i) => { const [px, py] = toScreen(x, y); i ? c.lineTo(px, py) : c.moveTo(px, py); });
  c.strokeStyle = colour; c.lineWidth = width; c.stroke();
  c.setLineDash([]);
}
function dot(x, y, r, colour, hollow) {
  const c = map.ctx, [px, py] = toScreen(x, y);
  c.beginPath(); c.arc(px, py, r, 0, 2 * Math.PI);
  if (hollow) { c.strokeStyle = colour; c.lineWidth = 2; c.stroke(); }
  else { c.fillStyle = colour; c.fill(); }
}
function scaleBar() {
  const c = map.ctx, metres = [0.5, 1, 2, 5, 10, 20, 50].find((m) => m * state.view.scale >= 60) || 50;
  const px = metres * state.view.scale, x = 12, y = map.height - 14;
  c.strokeStyle = "#222"; c.lineWidth = 2;
  c.beginPath(); c.moveTo(x, y - 5); c.lineTo(x, y); c.lineTo(x + px, y); c.lineTo(x + px, y - 5); c.stroke();
  c.fillStyle = "#222"; c.font = "12px system-ui, sans-serif"; c.fillText(`${metres} m`, x + px / 2 - 10, y - 6);
}
function drawMap(f) {
  const c = map.ctx;
  c.clearRect(0, 0, map.width, map.height);
  const [x0, y1] = toWorld(0, 0), [x1, y0] = toWorld(map.width, map.height);
  for (let x = Math.ceil(x0); x <= x1; x++) line([[x, y0], [x, y1]], "#e2ddd2", 1);       // 1 m grid
  for (let y = Math.ceil(y0); y <= y1; y++) line([[x0, y], [x1, y]], "#e2ddd2", 1);
  if (f) {
    const [a, b, cc, d] = f.workspace;
    line([[a, cc], [b, cc], [b, d], [a, d], [a, cc]], "#888", 2, [6, 4]);
    line(f.planned, "#2e8b57", 2);
    line(f.trail, "#555", 2);
    (f.waypoints || []).forEach(([x, y]) => dot(x, y, 6, "#1f6fd1"));
    if (f.reference) dot(f.reference[0], f.reference[1], 5, "#d12f1f");
    if (f.pose) {
      const [x, y, th] = f.pose, [px, py] = toScreen(x, y), s = 14;
      c.save(); c.translate(px, py); c.rotate(-th);
      c.beginPath(); c.moveTo(s, 0); c.lineTo(-s * 0.6, s * 0.6); c.lineTo(-s * 0.6, -s * 0.6);
      c.closePath(); c.fillStyle = "#e67e22"; c.fill(); c.restore();
    }
  }
  state.pending.forEach(([x, y], i) => { dot(x, y, 7, "#1f6fd1", true); const [px, py] = toScreen(x, y);
    c.fillStyle = "#1f6fd1"; c.fillText(String(i + 1), px + 9, py - 9); });
  scaleBar();
}
$("map").addEventListener("click", (event) => {
  const rect = $("map").getBoundingClientRect();
  const [x, y] = toWorld(event.clientX - rect.left, event.clientY - rect.top);
  state.pending.push([Math.round(x * 100) / 100, Math.round(y * 100) / 100]);
  updatePending(); render();
});
$("map").addEventListener("wheel", (event) => {
  event.preventDefault();
  state.view.scale = Math.min(400, Math.max(5, state.view.scale * (event.deltaY < 0 ? 1.2 : 1 / 1.2)));
  render();
});
let panFrom = null;
$("map").addEventListener("contextmenu", (event) => event.preventDefault());
$("map").addEventListener("mousedown", (event) => { if (event.button === 2) panFrom = [event.clientX, event.clientY]; });
window.addEventListener("mouseup", () => { panFrom = null; });
$("map").addEventListener("mousemove", (event) => {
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

// -- inputs: a gamepad with its enable button held, the stick, or held keys ------------------------------
// The gamepad (standard mapping, teleop_twist_joy's convention): LB (button 4) held is the deadman,
// RB (5) turbo; the left stick drives, the right stick moves boom and stick, the triggers the bucket;
// B (1) engages the e-stop. A pad that disconnects, a window that loses focus or is hidden stop at once.
const PAD = { enable: 4, turbo: 5, estop: 1, deadzone: 0.12 };
const dead = (v) => (Math.abs(v) < PAD.deadzone ? 0 : v);
const KEYS = { KeyW: [1, 0], ArrowUp: [1, 0], KeyS: [-1, 0], ArrowDown: [-1, 0],
               KeyA: [0, 1], ArrowLeft: [0, 1], KeyD: [0, -1], ArrowRight: [0, -1] };
const JOG_KEYS = { KeyR: [0, 1], KeyF: [0, -1], KeyT: [1, 1], KeyG: [1, -1], KeyY: [2, 1], KeyH: [2, -1] };
function gamepad() {
  if (state.pad === null || state.padSuspended) return null;
  const pad = (navigator.getGamepads ? navigator.getGamepads() : [])[state.pad];
  return pad && pad.connected ? pad : null;
}
function wanted() {
  const zero = { forward: 0, turn: 0, axes: [0, 0, 0], turbo: false };
  if (state.stale !== null) return zero;
  const pad = gamepad();
  if (pad) {
    const pressed = (i) => Boolean(pad.buttons[i] && pad.buttons[i].pressed);
    if (pressed(PAD.estop) && !state.estopPressed) sendEstop();
    state.estopPressed = pressed(PAD.estop);
    if (pressed(PAD.enable)) {
      const trigger = (i) => (pad.buttons[i] ? pad.buttons[i].value : 0);
      return { forward: -dead(pad.axes[1] || 0), turn: -dead(pad.axes[0] || 0),
               axes: [-dead(pad.axes[3] || 0), dead(pad.axes[2] || 0), dead(trigger(7) - trigger(6))], turbo: pressed(PAD.turbo) };
    }
  }
  const out = { ...zero, axes: [0, 0, 0], turbo: state.turboKey };
  if (state.stick) { out.forward = state.stick.forward; out.turn = state.stick.turn; }
  else state.keys.forEach((k) => { out.forward += KEYS[k][0]; out.turn += KEYS[k][1]; });
  out.forward = Math.sign(out.forward) * Math.min(1, Math.abs(out.forward));
  out.turn = Math.sign(out.turn) * Math.min(1, Math.abs(out.turn));
  [...state.jogKeys].map((k) => JOG_KEYS[k]).concat([...state.jogButtons]).forEach(([j, sign]) => { out.axes[j] += sign; });
  out.axes = out.axes.map((a) => Math.sign(a));
  return out;
}
function rumble(pad, strength) {
  const actuator = pad && pad.vibrationActuator;
  if (!actuator || (strength === 0 && state.rumble === 0)) return;
  const period = state.settings ? state.settings.request_period_ms : 50;
  if (strength > 0) actuator.playEffect("dual-rumble", { startDelay: 0, duration: 2 * period,
                                                         strongMagnitude: strength, weakMagnitude: strength });
  else actuator.reset();
  if (strength !== state.rumble) metrics.rumble.push({ at: epochMs(), strength });
  state.rumble = strength;
}
// Every request period: the held inputs as one drive and one jog request (a zero once after motion).
function controlTick() {
  const w = wanted(), moving = w.forward !== 0 || w.turn !== 0, jogging = w.axes.some((a) => a !== 0);
  if (moving || state.moving) {
    if (send({ op: "drive", forward: w.forward, turn: w.turn, turbo: w.turbo })) {
      metrics.driveSent += 1; metrics.lastDriveSentAt = performance.now();
      metrics.drives.push({ at: epochMs(), forward: w.forward });
      if (metrics.drives.length > 2000) metrics.drives.shift();
    }
  }
  if (jogging || state.jogging) send({ op: "jog", axes: w.axes, turbo: w.turbo });
  state.moving = moving; state.jogging = jogging;
  $("drive-state").textContent = state.stale !== null ? "stopped: the view is stale" : moving
    ? `driving ${w.forward.toFixed(2)} forward, ${w.turn.toFixed(2)} turn${w.turbo ? " (turbo)" : ""}` : "stopped";
  const pad = state.pad === null ? null : (navigator.getGamepads ? navigator.getGamepads() : [])[state.pad];
  rumble(pad, state.frame && state.stale === null ? state.frame.contact.rumble : 0);
}
function stopInputs() {
  state.keys.clear(); state.stick = null; state.jogKeys.clear(); state.jogButtons.clear(); state.turboKey = false;
  knob.style.left = "42px"; knob.style.top = "42px";
  controlTick();
}
let tick = null;
function startTicks() {
  if (tick !== null) clearInterval(tick);
  tick = setInterval(controlTick, state.settings ? state.settings.request_period_ms : 50);
}
window.addEventListener("gamepadconnected", (event) => {
  state.pad = event.gamepad.index; state.padSuspended = false;
  $("pad-state").textContent = `gamepad: ${event.gamepad.id.slice(0, 30)} (hold LB to drive)`;
});
window.addEventListener("gamepaddisconnected", (event) => {
  if (event.gamepad.index !== state.pad) return;
  state.pad = null;
  $("pad-state").textContent = "gamepad disconnected: stopped";
  controlTick();                                   // a zero request at once
});
document.querySelectorAll(".jog button").forEach((button) => {
  const joint = [Number(button.dataset.joint), Number(button.dataset.sign)];
  const stop = () => { state.jogButtons.delete(joint); button.classList.remove("held"); controlTick(); };
  button.addEventListener("pointerdown", () => { state.jogButtons.add(joint); button.classList.add("held"); controlTick(); });
  button.addEventListener("pointerup", stop);
  button.addEventListener("pointerleave", stop);
});
document.addEventListener("keydown", (event) => {
  if (event.code === "Space") { event.preventDefault(); if (!event.repeat) sendEstop(); return; }
  if (event.key === "Shift") state.turboKey = true;
  if (KEYS[event.code]) { event.preventDefault(); if (!state.keys.has(event.code)) { state.keys.add(event.code); controlTick(); } }
  if (JOG_KEYS[event.code] && !state.jogKeys.has(event.code)) { state.jogKeys.add(event.code); controlTick(); }
});
document.addEventListener("keyup", (event) => {
  if (event.key === "Shift") state.turboKey = false;
  if (KEYS[event.code]) { state.keys.delete(event.code); controlTick(); }
  if (JOG_KEYS[event.code]) { state.jogKeys.delete(event.code); controlTick(); }
});
window.addEventListener("blur", () => { state.padSuspended = true; stopInputs(); });
window.addEventListener("focus", () => { state.padSuspended = false; });
document.addEventListener("visibilitychange", () => {
  state.padSuspended = document.hidden;
  if (document.hidden) stopInputs();
});
const stick = $("stick"), knob = $("knob");
function stickAt(event) {
  const rect = stick.getBoundingClientRect(), r = rect.width / 2;
  const dx = Math.max(-1, Math.min(1, (event.clientX - rect.left - r) / r));
  const dy = Math.max(-1, Math.min(1, (event.clientY - rect.top - r) / r));
  knob.style.left = `${42 + dx * 42}px`; knob.style.top = `${42 + dy * 42}px`;
  state.stick = { forward: -dy, turn: -dx };
}
stick.addEventListener("pointerdown", (event) => { stick.setPointerCapture(event.pointerId); stickAt(event); controlTick(); });
stick.addEventListener("pointermove", (event) => { if (state.stick) stickAt(event); });
stick.addEventListener("pointerup", () => { state.stick = null; knob.style.left = "42px"; knob.style.top = "42px"; controlTick(); });

// -- panels ----------------------------------------------------------------------------------------
const finite = (x) => x !== undefined && x !== null && Number.isFinite(Number(x));
function list(id, entries) {
  $(id).innerHTML = entries.map(([k, v]) => `<dt>${k}</dt><dd>${v === undefined ? "-" : v}</dd>`).join("");
}
function drawArm(a) {
  const { ctx, width, height } = arm;
  ctx.clearRect(0, 0, width, height);
  const s = 12, ox = 70, oy = 60, p = (q) => [ox + q[0] * s, oy - q[1] * s];
  ctx.strokeStyle = "#8b6f47"; ctx.lineWidth = 1;
  ctx.beginPath(); ctx.moveTo(0, oy + 1.5 * s); ctx.lineTo(width, oy + 1.5 * s); ctx.stroke();
  if (!a) return;
  ctx.strokeStyle = "#e6a117"; ctx.lineWidth = 5; ctx.beginPath(); ctx.moveTo(ox, oy);
  [a.O2, a.O3, a.O4].forEach((q) => ctx.lineTo(...p(q))); ctx.stroke(); ctx.lineWidth = 1;
}
function render() {
  if (!map) return;
  const f = state.frame;
  drawMap(f);
  if (!f) return;
  if (state.settings && tick === null) startTicks();
  const times = metrics.frameTimes;
  if (times.length > 1) $("fps").textContent = `${((times.length - 1) * 1000 / (times[times.length - 1] - times[0])).toFixed(1)} frames/s`;
  const c = f.control;
  $("control").textContent = c.holder === c.you ? "you have control" : "watching";
  $("control").className = c.holder === c.you ? "badge ok" : "badge";
  const m = f.machine, estop = m.state === "estop";
  $("estop").className = estop ? "estop engaged" : "estop";
  $("round-trip").textContent = finite(m.command_age_ms) ? `${Number(m.command_age_ms).toFixed(0)} ms` : "-";
  list("machine", [["state", m.state], ["pose", f.pose && `${f.pose[0].toFixed(2)}, ${f.pose[1].toFixed(2)} m, ${(f.pose[2] * 180 / Math.PI).toFixed(0)} deg`],
                   ["speed", `${f.speed[0].toFixed(2)} m/s`], ["command", finite(m.v_ref_m_s) ? `${Number(m.v_ref_m_s).toFixed(2)} m/s` : undefined],
                   ["round trip", finite(m.command_age_ms) ? `${m.command_age_ms} ms` : undefined]]);
  const s = f.mission;
  list("mission", [["state", s.state], ["progress", finite(s.progress) ? `${(s.progress * 100).toFixed(0)} %` : undefined],
                   ["error", finite(s.position_error_m) ? `${(s.position_error_m * 1000).toFixed(1)} mm` : undefined],
                   ["message", s.message], ["driving", s.driving === "1" ? "yes" : "no"]]);
  $("arm-state").textContent = f.arm_status.state || "";
  $("contact").textContent = f.contact.force_n > 0 ? `bucket in the soil: ${(f.contact.force_n / 1000).toFixed(1)} kN` : "bucket out of the soil";
  drawArm(f.arm);
  $("links").querySelector("tbody").innerHTML = Object.entries(f.links).map(([name, l]) => {
    const loss = l.sent > 0 ? (100 * l.dropped / l.sent).toFixed(1) : "-";
    return `<tr><td>${name}</td><td>${l.message}</td><td>${l.delay_p50_ms || "-"}</td><td>${loss}</td></tr>`;
  }).join("");
}

window.addEventListener("resize", layout);
layout();
updatePending();
connect();
requestAnimationFrame(watch);
