// RGS live console: state pushed by the runtime as Server-Sent Events, frames fetched at the
// page's own rate, crew controls with the run's token. Nothing is loaded from elsewhere.
"use strict";

const $ = (id) => document.getElementById(id);
const state = { view: null, track: [], lastLagMs: null, frames: {}, updates: 0 };
window.rgsConsole = state; // read by tests and by whoever debugs on the boat

const hashToken = new URLSearchParams(location.hash.slice(1)).get("token");
if (hashToken) {
  sessionStorage.setItem("rgs-token", hashToken);
  history.replaceState(null, "", location.pathname);
}
$("token").value = sessionStorage.getItem("rgs-token") || "";
$("client").value = localStorage.getItem("rgs-client") || "";

function text(id, v) { $(id).textContent = v; }
function fmt(v, digits) { return v === null || v === undefined ? "–" : Number(v).toFixed(digits); }

// One panel per dispenser's side: its own decision and what became of its drop, both in
// the big type (the colours of the overlay bands: style.css, `.state-*`).
function sidePanel(root, s, failSafe) {
  let el = document.getElementById("side-" + s.dispenser);
  if (!el) {
    el = document.createElement("div");
    el.id = "side-" + s.dispenser;
    for (const k of ["side-name", "side-decision", "side-outcome", "side-why", "side-detail"]) {
      const d = document.createElement("div");
      d.className = k;
      el.append(d);
    }
    root.append(el);
  }
  el.className = "side " + (failSafe && !s.deploy ? "fail-safe" : s.deploy ? "deploy" : "no-deploy");
  const [name, decision, outcome, why, detail] = el.children;
  name.textContent = s.dispenser.toUpperCase();
  decision.textContent = failSafe && !s.deploy ? "FAIL-SAFE: NO DEPLOY" : s.deploy ? "DEPLOY" : "NO DEPLOY";
  outcome.className = "side-outcome state-" + (s.state_key || "unknown");
  outcome.textContent = s.state_word ? s.state_word.toUpperCase() : "…";
  outcome.title = s.outcome ? `outcome: ${s.outcome}` : "";
  why.textContent = s.state_why ? `by ${s.state_why}` : "";
  const patches = s.deploy_patches === null || s.deploy_patches === undefined ? "" : ` · ${s.deploy_patches} of ${s.patches} deploy patches`;
  detail.textContent = `score ${fmt(s.score, 2)}${patches}`;
}

function renderDecision(v) {
  const d = v.decision;
  const box = $("decision-box");
  box.className = "card decision";
  if (!d) { text("waiting", "waiting for the first frame set"); box.classList.add("unknown"); return; }
  text("waiting", "");
  if (d.paused || v.paused) box.classList.add("held");
  const root = $("sides");
  const names = new Set(d.sides.map((s) => "side-" + s.dispenser));
  for (const el of [...root.children]) if (!names.has(el.id)) el.remove();
  for (const s of d.sides) sidePanel(root, s, d.fail_safe);
  text("score", fmt(d.score, 2));
  text("alpha", v.alpha === null ? "–" : fmt(v.alpha, 2));
  text("seq", d.seq);
  text("reason", d.reason);
  text("policy-log", (d.log || []).join("\n"));
  const late = d.late_by_ms !== null && d.late_by_ms !== undefined ? `late by ${fmt(d.late_by_ms, 0)} ms` : "";
  text("cause", [d.cause || "", late].filter(Boolean).join(" · "));
}

// One pill per RTSP camera: playing (with its frame age and time basis), or lost.
function renderStreams(streams) {
  const box = $("streams");
  box.replaceChildren(...streams.map((st) => {
    const p = document.createElement("div");
    p.className = "pill stream " + (st.state === "playing" ? "live" : "lost");
    p.dataset.camera = st.camera;
    p.dataset.state = st.state;
    const age = st.state === "playing" ? ` ${fmt(st.last_frame_age_ms, 0)} ms` : "";
    const basis = st.state === "playing" && st.capture_basis ? ` · ${st.capture_basis}` : "";
    const again = st.reconnects ? ` · ${st.reconnects} reconnects` : "";
    p.textContent = `${st.camera} ${st.state.toUpperCase()}${age}${basis}${again}`;
    p.title = [st.url, st.last_error || ""].filter(Boolean).join(": ");
    return p;
  }));
}

function renderStatus(v) {
  const s = $("status");
  s.className = "pill";
  if (v.ended) { s.classList.add("ended"); s.textContent = "ENDED: " + v.ended; }
  else if (v.paused) { s.classList.add("paused"); s.textContent = "DROPS PAUSED"; }
  else { s.classList.add("live"); s.textContent = "LIVE"; }
  const g = $("gps");
  if (v.gps) {
    g.className = "pill " + (v.gps.lost ? "lost" : "live");
    const refused = (v.gps.implausible || 0) + (v.gps.out_of_order || 0) + (v.gps.future || 0);
    const extra = [
      refused ? `${refused} fixes refused` : "",
      v.gps.foreign_datagrams ? `${v.gps.foreign_datagrams} foreign datagrams` : "",
    ].filter(Boolean).join(" · ");
    g.textContent = (v.gps.lost ? "GPS LOST" : `GPS ${fmt(v.gps.last_fix_age_ms, 0)} ms`) + (extra ? " · " + extra : "");
    if (refused) g.classList.add("warn");
    g.title = v.gps.last_refusal || "";
  }
  renderStreams(v.streams || []);
  if (v.paused) {
    text("control-state", `Drops paused from frame set ${v.paused.from_seq} by ${v.paused.client}: decisions are still made and logged.`);
  } else {
    text("control-state", "Actuation is live: deploy decisions drop devices.");
  }
  const hasToken = $("token").value.length > 0;
  $("pause").disabled = !hasToken || !!v.paused || !!v.ended;
  $("resume").disabled = !hasToken || !v.paused || !!v.ended;
}

function loadFrame(cam) {
  const f = state.frames[cam.id];
  if (f.loading || cam.seq === null || cam.seq === f.shown) return;
  f.loading = true;
  const want = cam.seq;
  const img = f.img;
  img.onload = () => {
    f.loading = false; f.shown = want; img.dataset.seq = want;
    const latest = state.view.cameras.find((c) => c.id === cam.id);
    if (latest && latest.seq !== want) loadFrame(latest);
  };
  img.onerror = () => { f.loading = false; };
  img.src = `/api/frame/${encodeURIComponent(cam.id)}?seq=${want}`;
}

function renderCameras(v) {
  const root = $("cameras");
  for (const cam of v.cameras) {
    if (!state.frames[cam.id]) {
      const div = document.createElement("div");
      div.className = "camera";
      div.id = "cam-" + cam.id;
      const label = document.createElement("div");
      label.className = "label";
      const img = document.createElement("img");
      img.alt = "camera " + cam.id;
      div.append(label, img);
      root.append(div);
      state.frames[cam.id] = { img, label, loading: false, shown: null };
    }
    const f = state.frames[cam.id];
    f.label.textContent = `${cam.id}` + (cam.seq === null ? " (no frame yet)" : ` · set ${cam.seq}`);
    loadFrame(cam);
  }
}

function rows(tbody, data) {
  tbody.replaceChildren(...data.map((cells) => {
    const tr = document.createElement("tr");
    for (const c of cells) {
      const td = document.createElement("td");
      if (c instanceof Node) td.append(c); else td.textContent = c;
      if (typeof c === "number") td.className = "num";
      tr.append(td);
    }
    return tr;
  }));
}

function renderTables(v) {
  rows($("dispensers").tBodies[0], v.dispensers.map((d) => [d.name, d.inventory_left, d.decided, d.drops, d.late, d.held, d.spacing, d.other]));
  const c = v.counters;
  rows($("counters").tBodies[0], [
    ["frame sets", c.frame_sets], ["deploy decisions", c.deploy_decisions], ["devices dropped", c.drops],
    ["fail-safe", c.fail_safe], ["late", c.late], ["over budget (plugin)", c.over_budget],
    ["held while paused", c.paused_sets], ["with a camera missing", c.missing_cameras],
  ]);
  text("fps", fmt(v.frames_per_s, 1));
  text("budget", v.budget_ms === null ? "none" : `${fmt(v.budget_ms, 0)} ms`);
  text("lag", state.lastLagMs === null ? "–" : `${fmt(state.lastLagMs, 0)} ms`);
  const st = v.stage_median_ms || {};
  const max = Math.max(1, ...Object.values(st));
  rows($("stages").tBodies[0], Object.entries(st).map(([k, ms]) => {
    const bar = document.createElement("div");
    bar.className = "bar";
    bar.style.width = `${(100 * ms) / max}%`;
    return [k, Number(ms.toFixed(2)), bar];
  }));
}

// What was dropped, not only what was decided (the colours of style.css's `.state-*`).
const STATE_COLOURS = {
  dropped: "#146e28", scheduled: "#00c8e6", late: "#ffb000", held: "#0d2b8f", spacing: "#ffffff",
  empty: "#000000", failed: "#e600c8", cancelled: "#505050", other: "#505050", "no-drop": "#8c1414",
};
function pointColour(p) {
  if (p.fail_safe) return "#777";
  if (p.state && STATE_COLOURS[p.state]) return STATE_COLOURS[p.state];
  if (p.dropped) return STATE_COLOURS.dropped;
  return p.deploy ? "#7fd18b" : STATE_COLOURS["no-drop"];
}

function drawTrack() {
  const cv = $("track"), ctx = cv.getContext("2d");
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, cv.width, cv.height);
  const pts = state.track.filter((p) => p.lat !== null && p.lon !== null);
  ctx.fillStyle = "#000"; ctx.font = "18px sans-serif";
  if (pts.length === 0) { ctx.fillText("no positions yet (no GPS fix and no EXIF GPS)", 16, 30); return; }
  const lat0 = pts.reduce((a, p) => a + p.lat, 0) / pts.length;
  const kx = Math.cos((lat0 * Math.PI) / 180);
  const xs = pts.map((p) => p.lon * kx), ys = pts.map((p) => p.lat);
  const [x0, x1, y0, y1] = [Math.min(...xs), Math.max(...xs), Math.min(...ys), Math.max(...ys)];
  const span = Math.max(x1 - x0, y1 - y0, 1e-6), pad = 20;
  const s = Math.min(cv.width - 2 * pad, cv.height - 2 * pad) / span;
  const X = (x) => pad + (x - x0) * s, Y = (y) => cv.height - pad - (y - y0) * s;
  ctx.strokeStyle = "#999"; ctx.lineWidth = 2; ctx.beginPath();
  pts.forEach((p, i) => (i ? ctx.lineTo : ctx.moveTo).call(ctx, X(xs[i]), Y(ys[i])));
  ctx.stroke();
  pts.forEach((p, i) => {
    ctx.fillStyle = pointColour(p); ctx.strokeStyle = "#000"; ctx.lineWidth = 1.5; ctx.beginPath();
    ctx.arc(X(xs[i]), Y(ys[i]), p.dropped ? 8 : 5, 0, 2 * Math.PI); ctx.fill(); ctx.stroke();
  });
  const metres = span * 111320;
  ctx.fillStyle = "#000"; ctx.fillText(`${metres.toFixed(0)} m across`, 16, 24);
}

function drawCoverage() {
  const cv = $("coverage"), ctx = cv.getContext("2d");
  ctx.fillStyle = "#fff"; ctx.fillRect(0, 0, cv.width, cv.height);
  const pts = state.track.filter((p) => p.coverage !== null && p.coverage !== undefined);
  ctx.fillStyle = "#000"; ctx.font = "16px sans-serif";
  ctx.fillText("100 %", 4, 16); ctx.fillText("0 %", 4, cv.height - 4);
  if (pts.length === 0) return;
  const s0 = pts[0].seq, s1 = Math.max(pts[pts.length - 1].seq, s0 + 1);
  const X = (q) => 50 + ((q - s0) / (s1 - s0)) * (cv.width - 60), Y = (c) => cv.height - 8 - c * (cv.height - 24);
  ctx.strokeStyle = "#c79a00"; ctx.lineWidth = 3; ctx.beginPath();
  pts.forEach((p, i) => (i ? ctx.lineTo : ctx.moveTo).call(ctx, X(p.seq), Y(p.coverage)));
  ctx.stroke();
  ctx.fillStyle = "#000"; ctx.fillText(`frame sets ${s0}–${pts[pts.length - 1].seq}`, cv.width - 220, 16);
}

function render() {
  const v = state.view;
  if (!v) return;
  text("profile", v.profile);
  renderDecision(v);
  renderStatus(v);
  renderCameras(v);
  renderTables(v);
  drawTrack();
  drawCoverage();
}

function addPoint(p) {
  if (!p) return;
  const last = state.track[state.track.length - 1];
  if (last && last.seq >= p.seq) return; // sent twice across a reconnect
  state.track.push(p);
  if (state.track.length > 500) state.track.shift();
}

function connect() {
  const es = new EventSource("/api/events");
  es.addEventListener("state", (e) => {
    const m = JSON.parse(e.data);
    state.view = m.view; state.track = m.track;
    render();
  });
  es.addEventListener("update", (e) => {
    const m = JSON.parse(e.data);
    state.view = m.view; state.updates += 1;
    if (m.view.decision && m.point && m.point.seq === m.view.decision.seq) {
      state.lastLagMs = Date.now() - m.view.decision.written_at_ms;
    }
    addPoint(m.point);
    render();
  });
  es.onerror = () => {
    const s = $("status");
    s.className = "pill ended";
    s.textContent = state.view && state.view.ended ? "ENDED: " + state.view.ended : "connection lost: retrying";
  };
}

async function sendControl(action) {
  const token = $("token").value;
  const client = $("client").value;
  sessionStorage.setItem("rgs-token", token);
  localStorage.setItem("rgs-client", client);
  const msg = $("control-msg");
  msg.textContent = `${action}: sending…`;
  try {
    const r = await fetch("/api/control", {
      method: "POST",
      headers: { "Content-Type": "application/json", Authorization: "Bearer " + token },
      body: JSON.stringify({ action, client: client || "console page" }),
    });
    const body = await r.json();
    msg.textContent = r.ok
      ? `${action} written to the decision log: applies from frame set ${body.control.from_seq}`
      : `${action} refused (${r.status}): ${body.error}`;
  } catch (err) {
    msg.textContent = `${action} not sent: ${err}`;
  }
}

$("pause").addEventListener("click", () => sendControl("pause"));
$("resume").addEventListener("click", () => sendControl("resume"));
$("token").addEventListener("input", () => state.view && renderStatus(state.view));
connect();
