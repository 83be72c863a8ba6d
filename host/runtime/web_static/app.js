// The live view: one section per site, redrawn from the websocket's messages.
// Plain JS, no build step. Messages: see host/runtime/web.py.
"use strict";

const HISTORY_MS = 60000;
const COLOURS = ["#1565c0", "#c2185b", "#2e7d32", "#6a1b9a", "#ef6c00", "#00838f"];
const NODE_COLOURS = ["#37474f", "#1565c0", "#c2185b", "#2e7d32", "#6a1b9a", "#ef6c00",
                      "#00838f", "#8d6e63"];
// Keys below come from MQTT (site and target names, node ids): every map keyed by them
// has no prototype, so "__proto__" or "constructor" is a key like any other.
const dict = () => Object.create(null);
const sites = dict();  // name -> {layout, availability, targets: {id: state}, seen: {id: ms}, history: []}
let drawPending = false;
let connected = false;  // the websocket is up: what the page shows is live

// What each column and term means, for a reader who has not seen the code (tooltips,
// and the legend under each site's table).
const TERMS = {
  target: "The tracked node (on the robot): its id, and its colour in the arena.",
  status: "ok: an estimate from fresh readings over a full window. degraded: an estimate " +
    "to trust less, with why: 'warming up' (the first seconds, before the model's window " +
    "is full: from what it holds, with a wider interval) or a node silent longer than " +
    "--stale-after. no-estimate: why not, in words. " +
    "ended / offline: the source has ended or its host.infer stopped; the last values " +
    "are shown greyed out.",
  distance: "Estimated distance from the target to the WAP (the ring in the arena).",
  interval: "The stated interval: it should hold the true distance with the given " +
    "probability (the shaded band in the arena; --interval sets the level).",
  probability: "p(bin): the probability the estimate gives the distance bin it lies in " +
    "(one of the model's bins). The model's own score, not checked against the camera.",
  camera: "Ground truth: the distance the ceiling camera measured (replays of " +
    "recordings with camera.csv only).",
  mae: "Running MAE: the mean absolute error of the estimates against the camera so far.",
  constant: "Constant MAE: the error of a 'model' that always says the training data's " +
    "mean distance, over the same estimates: the figure to beat.",
  ages: "Node ages: seconds since each node's last reading (the target's own id first, " +
    "then the reference nodes); 'never' = not heard yet.",
};
const COLUMNS = [["target", "target"], ["status", "status"], ["distance", "distance"],
                 ["interval", "interval"], ["probability", "p(bin)"], ["camera", "camera"],
                 ["mae", "running MAE"], ["constant", "constant MAE"], ["ages", "node ages (s)"]];

// A site is live while its source runs and the page is connected; otherwise its last
// values stay, greyed out, and no target says "ok".
function siteLive(s) { return connected && s.availability === "online"; }
function endedWord(s) {
  if (!connected) return "disconnected";
  return s.availability === "ended" ? "ended" : s.availability === "online" ? "online" : "offline";
}

function siteEntry(name) {
  if (!sites[name]) sites[name] = {layout: null, availability: null, targets: dict(),
                                   seen: dict(), history: []};
  return sites[name];
}

function applyState(name, state) {
  const s = siteEntry(name);
  const now = Date.now();
  s.targets[String(state.target)] = state;
  s.seen[String(state.target)] = now;
  const rssi = dict();
  for (const st of Object.values(s.targets)) Object.assign(rssi, st.rssi_dbm || {});
  s.history.push({t: now, rssi: rssi});
  while (s.history.length && s.history[0].t < now - HISTORY_MS) s.history.shift();
}

function onMessage(msg) {
  if (msg.type === "snapshot") {
    if (msg.title) document.getElementById("title").textContent = msg.title;
    for (const [name, site] of Object.entries(msg.sites || {})) {
      const s = siteEntry(name);
      s.layout = site.layout; s.availability = site.availability;
      const now = Date.now();
      s.history = (site.history || []).map((h) => ({t: now - h.age_ms,
                                                    rssi: Object.assign(dict(), h.rssi)}));
      for (const st of Object.values(site.targets || {})) applyState(name, st);
    }
  } else if (msg.type === "state") {
    applyState(msg.site, msg.state);
  } else if (msg.type === "layout") {
    siteEntry(msg.site).layout = msg.layout;
  } else if (msg.type === "availability") {
    siteEntry(msg.site).availability = msg.value;
  } else if (msg.type === "forget") {
    delete sites[msg.site];
    const sec = document.getElementById("site-" + msg.site);
    if (sec) sec.remove();
  }
  if (!drawPending) { drawPending = true; requestAnimationFrame(drawAll); }
}

function connect() {
  const pill = document.getElementById("connection");
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  ws.onopen = () => { pill.textContent = "live"; pill.className = "pill"; connected = true; };
  ws.onmessage = (ev) => onMessage(JSON.parse(ev.data));
  ws.onclose = () => {
    const ended = Object.values(sites).length && Object.values(sites).every((s) => s.availability === "ended");
    pill.textContent = ended ? "ended; server stopped" : "disconnected, retrying";
    pill.className = "pill bad"; connected = false;
    if (!drawPending) { drawPending = true; requestAnimationFrame(drawAll); }
    setTimeout(connect, 2000);
  };
}

function fmt(v, digits, unit) { return v === null || v === undefined ? "\u2014" : v.toFixed(digits) + (unit || ""); }
function cm(v) { return v === null || v === undefined ? "\u2014" : (v * 100).toFixed(1) + " cm"; }
function el(tag, attrs, text) {
  const e = document.createElement(tag);
  for (const [k, v] of Object.entries(attrs || {})) e.setAttribute(k, v);
  if (text !== undefined) e.textContent = text;
  return e;
}

function section(name) {
  const id = "site-" + name;
  let sec = document.getElementById(id);
  if (sec) return sec;
  const empty = document.getElementById("empty");
  if (empty) empty.remove();
  sec = el("section", {id: id, class: "site", "data-site": name});
  const h = el("h2");
  h.append(el("span", {class: "name"}, "site " + name), el("span", {class: "pill avail"}, ""),
           el("small", {class: "about"}, ""));
  const mae = el("div", {class: "mae-big"});
  const panels = el("div", {class: "panels"});
  panels.append(el("canvas", {class: "arena", width: 480, height: 400}),
                el("canvas", {class: "rssi", width: 480, height: 400}));
  const table = el("table", {class: "targets"});
  const head = el("tr");
  for (const [key, label] of COLUMNS) head.append(el("th", {title: TERMS[key]}, label));
  table.append(head);
  const legend = el("dl", {class: "legend"});
  for (const [key, label] of COLUMNS) legend.append(el("dt", {}, label), el("dd", {}, TERMS[key]));
  sec.append(h, mae, panels, table, legend);
  document.getElementById("sites").append(sec);
  return sec;
}

function drawAll() {
  drawPending = false;
  for (const name of Object.keys(sites).sort()) {
    try { drawSite(name, sites[name]); } catch (err) { console.error("site", name, err); }
  }
}

function targetColour(i) { return COLOURS[i % COLOURS.length]; }

function drawSite(name, s) {
  const sec = section(name);
  const avail = sec.querySelector(".avail");
  const live = siteLive(s);
  avail.textContent = s.availability ? endedWord(s) : "unknown";
  avail.className = "pill avail" + (live ? "" : " bad");
  sec.classList.toggle("not-live", !live);
  const L = s.layout || {};
  sec.querySelector(".about").textContent = [L.session ? "recording " + L.session : null,
    L.model ? "model " + L.model : null].filter(Boolean).join(" \u00b7 ");
  const ids = Object.keys(s.targets).sort((a, b) => Number(a) - Number(b));
  const withTruth = ids.map((id) => s.targets[id]).find((st) => st.mae_count);
  const mae = sec.querySelector(".mae-big");
  mae.replaceChildren();
  if (withTruth) {
    const constant = L.constant_m ? ` (always says ${L.constant_m.toFixed(2)} m, the training mean)` : "";
    mae.append(`Target ${withTruth.target} against the camera: running MAE `,
               el("b", {title: TERMS.mae}, cm(withTruth.running_mae_m)), " \u00b7 constant baseline",
               constant, " ", el("b", {title: TERMS.constant}, cm(withTruth.running_constant_mae_m)),
               ` (same ${withTruth.mae_count} estimates; lower is better)`);
  } else {
    mae.textContent = "No ground truth in this source: no running error to show.";
  }
  drawTable(sec.querySelector("table"), name, s, ids);
  drawArena(sec.querySelector("canvas.arena"), s, ids);
  drawRssi(sec.querySelector("canvas.rssi"), s);
}

function drawTable(table, name, s, ids) {
  const now = Date.now();
  ids.forEach((id, i) => {
    const st = s.targets[id];
    s.rows = s.rows || dict();
    let row = s.rows[id];
    if (!row) {
      row = s.rows[id] = el("tr", {"data-site": name, "data-target": id});
      for (const [c] of COLUMNS) row.append(el("td", {class: c, title: TERMS[c]}));
      table.append(row);
    }
    row.setAttribute("data-t", String(st.t_s));
    const cells = row.children;
    cells[0].textContent = "\u25cf " + id; cells[0].style.color = targetColour(i);
    const silent = (now - s.seen[id]) / 1000;
    const live = siteLive(s);
    row.classList.toggle("not-live", !live);
    if (live) {
      cells[1].textContent = st.status + (st.reason ? ": " + st.reason : "") +
        (silent > 3 ? ` (no update for ${silent.toFixed(0)} s)` : "") + headingText(st.heading);
      cells[1].className = "status status-" + st.status;
    } else {  // the last values stay, greyed; the status says why they are not live
      cells[1].textContent = `${endedWord(s)} (last: ${st.status}, t = ${st.t_s.toFixed(1)} s)`;
      cells[1].className = "status status-ended";
    }
    cells[2].textContent = fmt(st.distance_m, 2, " m");
    cells[3].textContent = st.interval_low_m === null ? "\u2014"
      : `${st.interval_low_m.toFixed(2)}\u2013${st.interval_high_m.toFixed(2)} m` +
        (st.interval_level ? ` (${Math.round(st.interval_level * 100)}%)` : "");
    cells[4].textContent = fmt(st.probability, 2);
    cells[5].textContent = st.truth ? fmt(st.truth.distance_m, 2, " m") : "\u2014";
    cells[6].textContent = cm(st.running_mae_m);
    cells[7].textContent = cm(st.running_constant_mae_m);
    cells[8].textContent = Object.entries(st.node_ages_s || {})
      .map(([k, v]) => `${k}:${v === null ? "never" : v.toFixed(2)}`).join(" ");
  });
}

function pathLossText(law) {
  if (!law) return "";
  if (!law.warm || law.sigma_db === null) return "; path-loss law warming up";
  return `; path-loss law used (σ ${law.sigma_db.toFixed(1)} dB)`;
}

function headingText(h) {
  if (!h) return "";
  const p = h.pattern;
  const pattern = !p || p.peak_to_peak_db === null ? "" :
    `; pattern ${p.peak_to_peak_db.toFixed(1)} \u00b1 ${p.peak_to_peak_sd_db.toFixed(1)} dB` +
    ` p-p (${p.source}, ${p.settled ? "settled" : "settling"})` + pathLossText(p.path_loss);
  const age = h.age_s === null ? "" : ` ${h.age_s.toFixed(1)} s old`;
  return h.used ? ` \u00b7 heading ${h.source}: used${pattern}`
    : ` \u00b7 heading ${h.source || ""}${age}: not used${pattern}`;
}

function nodeAge(s, nodeId) {
  let best = null;
  for (const st of Object.values(s.targets)) {
    const ages = st.node_ages_s || {};
    const a = Object.hasOwn(ages, String(nodeId)) ? ages[String(nodeId)] : undefined;
    if (a !== undefined && a !== null && (best === null || a < best)) best = a;
  }
  return best;
}

function drawArena(cv, s, ids) {
  const ctx = cv.getContext("2d");
  const W = cv.width, H = cv.height, pad = 28;
  ctx.clearRect(0, 0, W, H);
  const L = s.layout || {};
  const wap = L.wap || {x_m: 0, y_m: 0};
  const nodes = L.nodes || [];
  const pts = [wap, ...nodes];
  for (const id of ids) {
    const t = s.targets[id].truth;
    if (t && t.x_m !== null) pts.push(t);
  }
  let minx, maxx, miny, maxy;
  if (nodes.length) {
    minx = Math.min(...pts.map((p) => p.x_m)) - 0.6; maxx = Math.max(...pts.map((p) => p.x_m)) + 0.6;
    miny = Math.min(...pts.map((p) => p.y_m)) - 0.6; maxy = Math.max(...pts.map((p) => p.y_m)) + 0.6;
    // room for the whole ring and its band (up to the model's range), so no band is cut
    const far = Math.min(L.max_distance_m || 10, Math.max(0, ...ids.map((id) =>
      s.targets[id].interval_high_m || s.targets[id].distance_m || 0)));
    minx = Math.min(minx, wap.x_m - far - 0.2); maxx = Math.max(maxx, wap.x_m + far + 0.2);
    miny = Math.min(miny, wap.y_m - far - 0.2); maxy = Math.max(maxy, wap.y_m + far + 0.2);
  } else {
    const r = Math.min(L.max_distance_m || 5, 6);
    minx = wap.x_m - r; maxx = wap.x_m + r; miny = wap.y_m - r; maxy = wap.y_m + r;
  }
  const live = siteLive(s);
  const scale = Math.min((W - 2 * pad) / (maxx - minx), (H - 2 * pad) / (maxy - miny));
  const ox = (W - scale * (maxx - minx)) / 2, oy = (H - scale * (maxy - miny)) / 2;
  const X = (x) => ox + (x - minx) * scale;
  const Y = (y) => H - oy - (y - miny) * scale;
  // 1 m grid
  ctx.strokeStyle = "#e3e6ee"; ctx.lineWidth = 1; ctx.fillStyle = "#99a"; ctx.font = "10px sans-serif";
  for (let x = Math.ceil(minx); x <= maxx; x++) {
    ctx.beginPath(); ctx.moveTo(X(x), Y(miny)); ctx.lineTo(X(x), Y(maxy)); ctx.stroke();
    ctx.fillText(x + " m", X(x) + 2, H - 4);
  }
  for (let y = Math.ceil(miny); y <= maxy; y++) {
    ctx.beginPath(); ctx.moveTo(X(minx), Y(y)); ctx.lineTo(X(maxx), Y(y)); ctx.stroke();
    ctx.fillText(y + " m", 2, Y(y) - 2);
  }
  // the arena: the outline through the reference nodes (at its corners), in angle order
  if (nodes.length >= 3) {
    const cx = nodes.reduce((a, n) => a + n.x_m, 0) / nodes.length;
    const cy = nodes.reduce((a, n) => a + n.y_m, 0) / nodes.length;
    const ring = [...nodes].sort((a, b) => Math.atan2(a.y_m - cy, a.x_m - cx) - Math.atan2(b.y_m - cy, b.x_m - cx));
    ctx.beginPath(); ring.forEach((n, k) => (k ? ctx.lineTo : ctx.moveTo).call(ctx, X(n.x_m), Y(n.y_m)));
    ctx.closePath(); ctx.strokeStyle = "#8a93a6"; ctx.lineWidth = 1.5; ctx.setLineDash([4, 3]); ctx.stroke();
    ctx.setLineDash([]); ctx.fillStyle = "#8a93a6"; ctx.font = "11px sans-serif";
    const corner = ring.reduce((a, n) => (n.y_m - n.x_m > a.y_m - a.x_m ? n : a));  // top left
    ctx.fillText("arena: reference nodes at its corners", X(corner.x_m), Y(corner.y_m) - 10);
  }
  ctx.save();
  ctx.beginPath(); ctx.rect(0, 0, W, H); ctx.clip();
  ids.forEach((id, i) => {
    const st = s.targets[id];
    if (st.distance_m === null) return;
    const c = live ? targetColour(i) : "#9e9e9e";  // not live: grey, last values only
    if (st.interval_low_m !== null && st.interval_high_m !== null) {
      ctx.beginPath();
      ctx.arc(X(wap.x_m), Y(wap.y_m), st.interval_high_m * scale, 0, 2 * Math.PI);
      ctx.arc(X(wap.x_m), Y(wap.y_m), Math.max(st.interval_low_m, 0) * scale, 0, 2 * Math.PI, true);
      ctx.globalAlpha = st.status === "ok" && live ? 0.16 : 0.08; ctx.fillStyle = c; ctx.fill("evenodd");
      ctx.globalAlpha = 1;
    }
    ctx.beginPath(); ctx.arc(X(wap.x_m), Y(wap.y_m), st.distance_m * scale, 0, 2 * Math.PI);
    ctx.strokeStyle = c; ctx.lineWidth = 2.5; ctx.setLineDash(st.status === "ok" && live ? [] : [6, 4]);
    ctx.stroke(); ctx.setLineDash([]);
    ctx.fillStyle = c; ctx.font = "bold 12px sans-serif";
    // the label where the ring is on the canvas: below-right of the WAP, else above-right
    const r = st.distance_m * scale * 0.71;
    const ly = Y(wap.y_m) + r + 14 < H - 4 ? Y(wap.y_m) + r + 14 : Y(wap.y_m) - r - 4;
    ctx.fillText(`target ${id}: ${st.distance_m.toFixed(2)} m${live ? "" : " (" + endedWord(s) + ")"}`,
                 Math.min(X(wap.x_m) + r + 4, W - 150), ly);
    const t = st.truth;
    if (t && t.x_m !== null) {
      ctx.strokeStyle = c; ctx.lineWidth = 2.5;
      const px = X(t.x_m), py = Y(t.y_m);
      ctx.beginPath(); ctx.moveTo(px - 7, py - 7); ctx.lineTo(px + 7, py + 7);
      ctx.moveTo(px - 7, py + 7); ctx.lineTo(px + 7, py - 7); ctx.stroke();
      if (t.heading_deg !== null && t.heading_deg !== undefined) drawHeading(ctx, px, py, t, c);
      ctx.font = "11px sans-serif"; ctx.fillText(`camera ${t.distance_m.toFixed(2)} m`, px + 9, py + 12);
    }
  });
  ctx.restore();
  // reference nodes and their freshness
  const stale = L.stale_after_s || 0.5, maxAge = L.max_age_s || 2.0;
  for (const n of nodes) {
    const a = nodeAge(s, n.id);
    ctx.fillStyle = !live || a === null ? "#9e9e9e" : a <= stale ? "#2e7d32" : a <= maxAge ? "#ef8f00" : "#c62828";
    ctx.fillRect(X(n.x_m) - 7, Y(n.y_m) - 7, 14, 14);
    ctx.fillStyle = "#1d2330"; ctx.font = "11px sans-serif";
    const heard = !live ? endedWord(s) : a === null ? "not heard yet" : `last read ${a.toFixed(2)} s ago`;
    ctx.fillText(`node ${n.id}: ${heard}`, X(n.x_m) - 40, Y(n.y_m) + 20);
  }
  ctx.fillStyle = "#1d2330";
  ctx.beginPath(); ctx.moveTo(X(wap.x_m), Y(wap.y_m) - 9); ctx.lineTo(X(wap.x_m) - 8, Y(wap.y_m) + 6);
  ctx.lineTo(X(wap.x_m) + 8, Y(wap.y_m) + 6); ctx.closePath(); ctx.fill();
  ctx.font = "bold 11px sans-serif"; ctx.fillText("WAP", X(wap.x_m) + 10, Y(wap.y_m) + 4);
  if (!L.wap) { ctx.fillStyle = "#667"; ctx.fillText("node positions unknown (live port): rings only", 8, 14); }
}

// The camera's heading of the robot: an arrow from the cross, counter-clockwise from +x in
// the arena frame (canvas y points down, hence the minus); dashed when it is only the
// direction of motion (no marker seen).
function drawHeading(ctx, px, py, t, colour) {
  const a = t.heading_deg * Math.PI / 180, len = 26;
  const hx = px + len * Math.cos(a), hy = py - len * Math.sin(a);
  ctx.save();
  ctx.strokeStyle = colour; ctx.fillStyle = colour; ctx.lineWidth = 2;
  ctx.setLineDash(t.heading_source === "motion" ? [4, 3] : []);
  ctx.beginPath(); ctx.moveTo(px, py); ctx.lineTo(hx, hy); ctx.stroke();
  ctx.setLineDash([]);
  ctx.beginPath(); ctx.moveTo(hx, hy);
  ctx.lineTo(hx - 8 * Math.cos(a - 0.45), hy + 8 * Math.sin(a - 0.45));
  ctx.lineTo(hx - 8 * Math.cos(a + 0.45), hy + 8 * Math.sin(a + 0.45));
  ctx.closePath(); ctx.fill();
  ctx.restore();
}

function drawRssi(cv, s) {
  const ctx = cv.getContext("2d");
  const W = cv.width, H = cv.height, left = 44, bottom = 24, top = 22;
  ctx.clearRect(0, 0, W, H);
  ctx.fillStyle = "#1d2330"; ctx.font = "bold 12px sans-serif";
  ctx.fillText("RSSI per node, last minute (dBm)", left, 14);
  const hist = s.history;
  if (!hist.length) return;
  const keys = [...new Set(hist.flatMap((h) => Object.keys(h.rssi)))].sort((a, b) => Number(a) - Number(b));
  const values = hist.flatMap((h) => Object.values(h.rssi)).filter((v) => v !== null);
  if (!values.length) return;
  const lo = Math.floor((Math.min(...values) - 3) / 10) * 10, hi = Math.ceil((Math.max(...values) + 3) / 10) * 10;
  const now = Date.now();
  const X = (t) => left + (W - left - 8) * (1 - (now - t) / HISTORY_MS);
  const Y = (v) => top + (H - top - bottom) * (hi - v) / (hi - lo);
  ctx.strokeStyle = "#e3e6ee"; ctx.fillStyle = "#99a"; ctx.font = "10px sans-serif"; ctx.lineWidth = 1;
  for (let v = lo; v <= hi; v += 10) {
    ctx.beginPath(); ctx.moveTo(left, Y(v)); ctx.lineTo(W - 8, Y(v)); ctx.stroke(); ctx.fillText(String(v), 8, Y(v) + 3);
  }
  for (let sec = 0; sec <= 60; sec += 15) ctx.fillText(`-${sec} s`, X(now - sec * 1000) - 12, H - 6);
  let lx = left + 4;  // the legend's next entry
  keys.forEach((k, i) => {
    ctx.strokeStyle = NODE_COLOURS[i % NODE_COLOURS.length]; ctx.lineWidth = 1.5; ctx.beginPath();
    let pen = false;
    for (const h of hist) {
      const v = h.rssi[k];
      if (v === null || v === undefined) { pen = false; continue; }
      if (pen) ctx.lineTo(X(h.t), Y(v)); else ctx.moveTo(X(h.t), Y(v));
      pen = true;
    }
    ctx.stroke();
    ctx.fillStyle = ctx.strokeStyle; ctx.font = "11px sans-serif";
    const label = k in s.targets ? `node ${k} (target)` : "node " + k;
    ctx.fillRect(lx, H - bottom + 2 - 30, 10, 3);
    ctx.fillText(label, lx + 13, H - bottom + 6 - 30);
    lx += 13 + ctx.measureText(label).width + 12;
  });
}

setInterval(() => { if (!drawPending) { drawPending = true; requestAnimationFrame(drawAll); } }, 1000);
connect();
