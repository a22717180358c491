"""The replay page's template (HTML, CSS and JS in one string; :func:`nfair_env.replay.build_html` fills it).

Placeholders: ``%%TITLE%%`` (escaped text), ``%%META%%`` (JSON, ``</`` escaped) and
``%%BLOB%%`` (base64). Nothing is loaded from elsewhere (no CDN, no fonts, no network).

JS API (``window.nfairReplay``, for tests and scripting; lengths in the scenario's units):

* ``loaded``: a Promise resolved once the data is decoded (``ready`` is then true; ``error``
  holds a load error's message).
* ``setTime(t)``, ``setFrame(k)``, ``time()``, ``frame()``, ``play()``, ``pause()``,
  ``select(slot)``, ``fit()``, ``setView(cx, cy, px_per_unit)``, ``view()``.
* ``state(t?)``: the state drawn at time t (default: now): ``{t, frame, row, aircraft:
  [{slot, id, x, y, z, heading, u, w}], los, los_recent, conflicts}`` (pairs of slots).
* ``lastDraw``: what the last draw put on the top view: ``{t, frame, los: [{i, j, x1, y1,
  x2, y2, color}], los_recent, conflicts, aircraft}`` (CSS pixels).
* ``pixel(x, y)``: [r, g, b, a] of the top view at CSS pixel (x, y).
* ``benchmark(n)``: ``{mean, median, min}`` ms per draw (rasterised) over n draws spread over the episode; ``measureFps(s)``:
  a Promise of the frame rate over s seconds of playing.
"""

PAGE = r"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>%%TITLE%%</title>
<style>
:root { --bg:#06121a; --panel:#0b1d27; --line:#17394a; --text:#b9d6df; --dim:#6f93a0;
        --ac:#3ee07c; --los:#ff3b30; --conf:#ffb000; --ov:#ff4fd8; --sel:#ffffff; }
* { box-sizing: border-box; }
html, body { margin: 0; height: 100%; background: var(--bg); color: var(--text);
             font: 13px/1.35 system-ui, -apple-system, "Segoe UI", Roboto, sans-serif; }
#app { display: flex; flex-direction: column; height: 100vh; }
#bar { display: flex; align-items: center; gap: 10px; padding: 6px 10px; background: var(--panel);
       border-bottom: 1px solid var(--line); flex-wrap: wrap; }
#bar button { background: #123344; color: var(--text); border: 1px solid #24566b; border-radius: 4px;
              padding: 3px 12px; font: inherit; cursor: pointer; min-width: 64px; }
#bar button:hover { background: #18455a; }
#slider { flex: 1 1 300px; min-width: 200px; accent-color: var(--ac); }
#clock { font-variant-numeric: tabular-nums; min-width: 150px; }
#bar select { background: #0f2a37; color: var(--text); border: 1px solid #24566b; border-radius: 3px; font: inherit; }
#bar label { white-space: nowrap; color: var(--dim); }
#main { flex: 1; display: flex; min-height: 0; }
#views { flex: 1; display: flex; flex-direction: column; min-width: 0; }
#topwrap { flex: 1; position: relative; min-height: 0; }
#sidewrap { height: 150px; position: relative; border-top: 1px solid var(--line); }
canvas { position: absolute; left: 0; top: 0; width: 100%; height: 100%; display: block; }
#panel { width: 290px; background: var(--panel); border-left: 1px solid var(--line); padding: 10px 12px;
         overflow-y: auto; }
#panel h1 { font-size: 15px; margin: 0 0 6px; color: #e6f3f7; }
#panel h2 { font-size: 12px; margin: 12px 0 4px; color: var(--dim); text-transform: uppercase; letter-spacing: .06em; }
#panel table { border-collapse: collapse; width: 100%; }
#panel td { padding: 1px 0; vertical-align: top; }
#panel td:first-child { color: var(--dim); width: 45%; }
.sw { display: inline-block; width: 18px; height: 3px; vertical-align: middle; margin-right: 6px; }
#error { display: none; position: absolute; left: 20px; top: 20px; right: 20px; padding: 12px;
         background: #3a0d0d; color: #ffd7d7; border: 1px solid #a33; border-radius: 4px; }
</style>
</head>
<body>
<div id="app">
  <div id="bar">
    <button id="play" title="play / pause (space)">Play</button>
    <input id="slider" type="range" min="0" max="0" step="1" value="0" aria-label="time">
    <span id="clock">loading...</span>
    <label>speed <select id="speed"></select></label>
    <label>vector <select id="lead"></select></label>
    <label><input type="checkbox" id="opt-trails" checked> trails</label>
    <label><input type="checkbox" id="opt-zones" checked> zones</label>
    <label><input type="checkbox" id="opt-labels" checked> labels</label>
    <label><input type="checkbox" id="opt-vectors" checked> speed vectors</label>
    <label id="ov-wrap" style="display:none"><input type="checkbox" id="opt-overlay" checked> <span id="ov-name"></span></label>
  </div>
  <div id="main">
    <div id="views">
      <div id="topwrap"><canvas id="top"></canvas><div id="error"></div></div>
      <div id="sidewrap"><canvas id="side"></canvas></div>
    </div>
    <div id="panel">
      <h1 id="title"></h1>
      <div id="summary"></div>
      <h2>Selected aircraft</h2>
      <div id="info">Click an aircraft.</div>
      <h2>Legend</h2>
      <div id="legend"></div>
      <h2>Controls</h2>
      <div style="color:var(--dim)">Space: play/pause. Left/right: one frame. Wheel: zoom. Drag: pan.
        Double-click: fit. Click: select.</div>
    </div>
  </div>
</div>
<script type="application/json" id="nfair-meta">%%META%%</script>
<script type="application/octet-stream" id="nfair-blob">%%BLOB%%</script>
<script>
(function () {
'use strict';
var meta = JSON.parse(document.getElementById('nfair-meta').textContent);
var api = window.nfairReplay = { meta: meta, ready: false, error: null, lastDraw: null };
var N = meta.n_slots, F = meta.n_frames, Q = meta.quant, U = meta.units;
var times = meta.times, NOT_FLYING = -32768;
var A = null;                     // decoded arrays
var T = times[0];                 // current time
var playing = false, speed = 1, lead = 60, selected = -1;
var opt = { trails: true, zones: true, labels: true, vectors: true, overlay: true };
var view = { cx: 0, cy: 0, scale: 1 };
var COL = { bg: '#06121a', grid: '#12303d', text: '#b9d6df', dim: '#6f93a0', ac: '#3ee07c', los: '#ff3b30',
            conf: '#ffb000', ov: '#ff4fd8', sel: '#ffffff', zone: 'rgba(80,170,140,0.55)', trail: 'rgba(62,224,124,0.18)',
            dot: 'rgba(62,224,124,0.75)', confLine: 'rgba(255,176,0,0.75)',
            ws: '#1d4a5c' };
var topC = document.getElementById('top'), sideC = document.getElementById('side');
var topX = topC.getContext('2d'), sideX = sideC.getContext('2d');
var W = 0, H = 0, SW = 0, SH = 0, dpr = 1;
var st = null;                    // per-slot state buffers at T
var drawStats = { n: 0, ms: 0 };

function $(id) { return document.getElementById(id); }
function showError(e) { var el = $('error'); el.style.display = 'block'; el.textContent = 'Replay failed to load: ' + e; }

// ---------------------------------------------------------------- data
function b64bytes(s) {
  var bin = atob(s), n = bin.length, out = new Uint8Array(n);
  for (var i = 0; i < n; i++) out[i] = bin.charCodeAt(i);
  return out;
}
function inflate(bytes) {
  if (meta.compression !== 'deflate') return Promise.resolve(bytes.buffer);
  if (typeof DecompressionStream === 'undefined')
    return Promise.reject(new Error('this browser has no DecompressionStream; write the page with compress=False'));
  var s = new Blob([bytes]).stream().pipeThrough(new DecompressionStream('deflate'));
  return new Response(s).arrayBuffer();
}
function decode(buf) {
  var ctors = { int16: Int16Array, int32: Int32Array };
  var out = {};
  meta.arrays.forEach(function (e) {
    var C = ctors[e.dtype];
    if (!C) throw new Error('unknown dtype ' + e.dtype);
    var count = e.shape.reduce(function (a, b) { return a * b; }, 1);
    var a = new C(buf, e.offset, count);
    if (e.delta) {
      var f = e.shape[e.shape.length - 1], rows = f ? count / f : 0;
      for (var r = 0; r < rows; r++) {
        var b = r * f;
        for (var k = 1; k < f; k++) a[b + k] = a[b + k] + a[b + k - 1];   // wraps like numpy's int16/int32
      }
    }
    out[e.name] = a;
  });
  return out;
}

// ---------------------------------------------------------------- state at a time
function frameAt(t) {
  var lo = 0, hi = F - 1;
  if (t <= times[0]) return 0;
  if (t >= times[F - 1]) return F - 1;
  while (lo < hi) { var mid = (lo + hi + 1) >> 1; if (times[mid] <= t + 1e-9) lo = mid; else hi = mid - 1; }
  return lo;
}
function flightOf(s, k) { return A.flight ? A.flight[s * F + k] : s; }
function sepH(s, k) { return meta.per_flight ? meta.sep_h[Math.max(0, flightOf(s, k))] : meta.sep_h[s]; }
function sepV(s, k) { return meta.per_flight ? meta.sep_v[Math.max(0, flightOf(s, k))] : meta.sep_v[s]; }
function typeOf(s, k) {
  if (!meta.aircraft_type) return null;
  return meta.per_flight ? meta.aircraft_type[Math.max(0, flightOf(s, k))] : meta.aircraft_type[s];
}
function labelOf(s, k) {
  if (A.flight) { var f = flightOf(s, k); return f >= 0 ? 'F' + f : '-'; }
  return meta.labels ? meta.labels[s] : 'AC' + s;
}
function newState() {
  var z = function () { return new Float64Array(N); };
  return { k: 0, a: 0, vis: new Uint8Array(N), status: new Uint8Array(N), x: z(), y: z(), z: z(), h: z(), u: z(),
           w: z(), ox: z(), oy: z(), gx: z(), gy: z(), gz: z() };
}
function wrapPi(a) { a = (a + Math.PI) % (2 * Math.PI); if (a < 0) a += 2 * Math.PI; return a - Math.PI; }
function pairsOf(name, k) {
  var off = A[name + '_off'], p = A[name + '_pairs'], out = [];
  for (var m = off[k]; m < off[k + 1]; m++) out.push([p[2 * m], p[2 * m + 1]]);
  return out;
}
function computeState(t, S) {
  var k = frameAt(t), k2 = Math.min(k + 1, F - 1);
  var a = (k2 > k && times[k2] > times[k]) ? Math.max(0, Math.min(1, (t - times[k]) / (times[k2] - times[k]))) : 0;
  S.k = k; S.a = a;
  var ov = !!A.ox;
  for (var s = 0; s < N; s++) {
    var i = s * F + k, j = s * F + k2;
    if (A.x[i] === NOT_FLYING) { S.vis[s] = 0; continue; }
    S.vis[s] = 1;
    var b = (a > 0 && A.x[j] !== NOT_FLYING && flightOf(s, k) === flightOf(s, k2)) ? a : 0;
    var c = 1 - b;
    S.x[s] = Q.cx + (c * A.x[i] + b * A.x[j]) * Q.xy;
    S.y[s] = Q.cy + (c * A.y[i] + b * A.y[j]) * Q.xy;
    S.z[s] = Q.cz + (c * A.z[i] + b * A.z[j]) * Q.z;
    var h0 = A.heading[i] * Q.heading, h1 = A.heading[j] * Q.heading;
    S.h[s] = wrapPi(h0 + b * wrapPi(h1 - h0));
    S.u[s] = (c * A.u[i] + b * A.u[j]) * Q.u;
    S.w[s] = (c * A.w[i] + b * A.w[j]) * Q.w;
    S.gx[s] = Q.cx + A.gx[i] * Q.xy; S.gy[s] = Q.cy + A.gy[i] * Q.xy; S.gz[s] = Q.cz + A.gz[i] * Q.z;
    if (ov) { S.ox[s] = A.ox[i] * Q.overlay; S.oy[s] = A.oy[i] * Q.overlay; }
  }
  S.status.fill(0);
  S.conf = pairsOf('conf', k); S.los = pairsOf('los', k); S.losRecent = pairsOf('los_recent', k);
  S.conf.forEach(function (p) { S.status[p[0]] = Math.max(S.status[p[0]], 1); S.status[p[1]] = Math.max(S.status[p[1]], 1); });
  S.losRecent.forEach(function (p) { S.status[p[0]] = 2; S.status[p[1]] = 2; });
  S.los.forEach(function (p) { S.status[p[0]] = 3; S.status[p[1]] = 3; });
  return S;
}

// ---------------------------------------------------------------- geometry
function resize() {
  dpr = window.devicePixelRatio || 1;
  var r = topC.parentNode.getBoundingClientRect(), q = sideC.parentNode.getBoundingClientRect();
  W = Math.max(50, r.width); H = Math.max(50, r.height); SW = Math.max(50, q.width); SH = Math.max(30, q.height);
  topC.width = Math.round(W * dpr); topC.height = Math.round(H * dpr);
  sideC.width = Math.round(SW * dpr); sideC.height = Math.round(SH * dpr);
}
function fit() {
  var lo = meta.extent.lo, hi = meta.extent.hi, pad = Math.max.apply(null, meta.sep_h);
  var dx = (hi[0] - lo[0]) + 2 * pad, dy = (hi[1] - lo[1]) + 2 * pad;
  view.cx = (lo[0] + hi[0]) / 2; view.cy = (lo[1] + hi[1]) / 2;
  view.scale = Math.min((W - 40) / Math.max(dx, 1e-12), (H - 40) / Math.max(dy, 1e-12));
  draw();
}
function sx(x) { return W / 2 + (x - view.cx) * view.scale; }
function sy(y) { return H / 2 - (y - view.cy) * view.scale; }
var zlo = meta.extent.lo[2] - Math.max.apply(null, meta.sep_v), zhi = meta.extent.hi[2] + Math.max.apply(null, meta.sep_v);
if (!(zhi > zlo)) { zlo -= 1; zhi += 1; }
function ssx(x) { return SW / 2 + (x - view.cx) * view.scale * (SW / W); }
function ssy(z) { return SH - 16 - (z - zlo) / (zhi - zlo) * (SH - 30); }

// ---------------------------------------------------------------- formatting
function fmtTime(t) {
  if (!U.si) return 't = ' + t.toFixed(1);
  var s = Math.max(0, Math.round(t)), hh = Math.floor(s / 3600), mm = Math.floor(s / 60) % 60, ss = s % 60;
  return (hh ? hh + ':' : '') + (mm < 10 && hh ? '0' : '') + mm + ':' + (ss < 10 ? '0' : '') + ss;
}
function fmtAlt(z) { return U.si ? 'FL' + String(Math.round(z / U.alt)).padStart(3, '0') : 'z ' + z.toPrecision(3); }
function fmtSpeed(u) { return U.si ? Math.round(u / U.speed) + ' kt' : u.toPrecision(3); }
function fmtLen(d) { return U.si ? (d / U.length).toFixed(1) + ' NM' : d.toPrecision(3); }
function track(h) { var d = U.si ? 90 - h / U.angle : h / U.angle; d = ((d % 360) + 360) % 360; return Math.round(d); }
function niceStep(target, unit) {   // 1, 2 or 5 x 10^k (in flight levels when unit > 0)
  var u = unit || 1, v = Math.max(target / u, 1e-12), p = Math.pow(10, Math.floor(Math.log10(v))), m = v / p;
  return (m < 2 ? 1 : m < 5 ? 2 : 5) * p * u;
}
function niceLength(target) {
  var u = U.si ? U.length : 1, v = target / u, p = Math.pow(10, Math.floor(Math.log10(v))), m = v / p;
  var n = m < 2 ? 1 : m < 5 ? 2 : 5;
  return n * p * u;
}

// ---------------------------------------------------------------- drawing
function trailPath(ctx, s, S, toX, toY, dots, maxDots) {
  var k = S.k, f = flightOf(s, k), t0 = T - trailSeconds, m = 0;
  ctx.moveTo(toX(S.x[s]), toY(S.y[s]));
  for (var q = k - (k % trailStep); q >= 0 && m < maxDots; q -= trailStep, m++) {
    var i = s * F + q;
    if (A.x[i] === NOT_FLYING || flightOf(s, q) !== f || times[q] < t0) break;
    var px = toX(Q.cx + A.x[i] * Q.xy), py = toY(Q.cy + A.y[i] * Q.xy);
    ctx.lineTo(px, py);
    if (dots) dots.push(px, py);
  }
}
function draw() {
  if (!A) return;
  var t0 = performance.now();
  var S = computeState(T, st);
  drawTop(S);
  drawSide(S);
  updateText(S);
  drawStats.n++; drawStats.ms += performance.now() - t0;
}
function drawTop(S) {
  var c = topX, sc = view.scale;
  c.setTransform(dpr, 0, 0, dpr, 0, 0);
  c.fillStyle = COL.bg; c.fillRect(0, 0, W, H);
  // workspace outline
  var ws = meta.workspace;
  c.strokeStyle = COL.ws; c.lineWidth = 1; c.setLineDash([6, 6]);
  c.beginPath(); c.arc(sx(ws.center[0]), sy(ws.center[1]), ws.radius * sc, 0, 2 * Math.PI); c.stroke();
  c.setLineDash([]);
  // scale bar
  var L = niceLength(120 / sc), px = L * sc;
  c.strokeStyle = COL.dim; c.fillStyle = COL.dim; c.lineWidth = 1.5;
  c.beginPath(); c.moveTo(16, H - 18); c.lineTo(16 + px, H - 18); c.moveTo(16, H - 22); c.lineTo(16, H - 14);
  c.moveTo(16 + px, H - 22); c.lineTo(16 + px, H - 14); c.stroke();
  c.font = '11px system-ui, sans-serif'; c.textBaseline = 'bottom';
  c.fillText(fmtLen(L), 16, H - 24);
  var s, drawn = { t: T, frame: S.k, los: [], los_recent: [], conflicts: [], aircraft: 0 };
  // trails
  if (opt.trails) {
    // history dots (~12 per aircraft; 6 above 150 aircraft) on a faint line (up to 150 aircraft)
    var dots = [], nv = 0;
    for (s = 0; s < N; s++) nv += S.vis[s];
    var many = nv > 150, maxDots = many ? 6 : 12;
    c.strokeStyle = COL.trail; c.lineWidth = 1.2; c.beginPath();
    for (s = 0; s < N; s++) if (S.vis[s]) trailPath(c, s, S, sx, sy, dots, maxDots);
    if (!many) c.stroke();
    c.fillStyle = COL.dot; c.beginPath();   // one path: each canvas call costs more than its pixels
    for (var d = 0; d < dots.length; d += 2) c.rect(Math.round(dots[d]) - 1, Math.round(dots[d + 1]) - 1, 2, 2);  // pixel-aligned: no antialiasing
    c.fill();
  }
  // protected zones
  if (opt.zones) {
    var groups = [[], [], [], []];
    var crowd = 0;
    for (s = 0; s < N; s++) crowd += S.vis[s];
    crowd = crowd > 150;   // above 150 aircraft only the zones in conflict or LoS are drawn
    for (s = 0; s < N; s++) if (S.vis[s] && !(crowd && !S.status[s])) groups[S.status[s]].push(s);
    var styles = [COL.zone, COL.conf, COL.los, COL.los];
    for (var g = 0; g < 4; g++) {
      if (!groups[g].length) continue;
      c.beginPath();
      groups[g].forEach(function (s) {
        var r = sepH(s, S.k) * sc;
        if (r < 1.5) return;
        c.moveTo(sx(S.x[s]) + r, sy(S.y[s])); c.arc(sx(S.x[s]), sy(S.y[s]), r, 0, 2 * Math.PI);
      });
      if (g >= 2) { c.fillStyle = g === 3 ? 'rgba(255,59,48,0.22)' : 'rgba(255,59,48,0.10)'; c.fill(); }
      c.strokeStyle = styles[g]; c.lineWidth = g ? 1.3 : 0.8; c.stroke();
    }
  }
  // pair lines: predicted conflicts (amber), LoS since the previous frame (dashed red), LoS now (red)
  function pairLines(list, color, width, dash, into) {
    if (!list.length) return;
    c.strokeStyle = color; c.lineWidth = width; c.setLineDash(dash); c.beginPath();
    list.forEach(function (p) {
      var i = p[0], j = p[1];
      if (!S.vis[i] || !S.vis[j]) return;
      var x1 = sx(S.x[i]), y1 = sy(S.y[i]), x2 = sx(S.x[j]), y2 = sy(S.y[j]);
      c.moveTo(x1, y1); c.lineTo(x2, y2);
      into.push({ i: i, j: j, x1: x1, y1: y1, x2: x2, y2: y2, color: color });
    });
    c.stroke(); c.setLineDash([]);
  }
  pairLines(S.conf, COL.confLine, 1.2, [], drawn.conflicts);   // solid: dashes are slow to rasterise
  pairLines(S.losRecent, COL.los, 1.5, [3, 3], drawn.los_recent);
  pairLines(S.los, COL.los, 2.5, [], drawn.los);
  // speed vectors and overlay
  if (opt.vectors && lead > 0) {
    c.strokeStyle = 'rgba(185,214,223,0.7)'; c.lineWidth = 1; c.beginPath();
    for (s = 0; s < N; s++) if (S.vis[s]) {
      var x0 = sx(S.x[s]), y0 = sy(S.y[s]);
      c.moveTo(x0, y0);
      c.lineTo(x0 + S.u[s] * Math.cos(S.h[s]) * lead * sc, y0 - S.u[s] * Math.sin(S.h[s]) * lead * sc);
    }
    c.stroke();
  }
  if (A.ox && opt.overlay) {
    c.strokeStyle = COL.ov; c.fillStyle = COL.ov; c.lineWidth = 1.8;
    var dir = meta.overlay.kind === 'direction';
    for (s = 0; s < N; s++) if (S.vis[s]) {
      var ox = S.ox[s], oy = S.oy[s], n = Math.hypot(ox, oy);
      if (!(n > 0)) continue;
      var len = dir ? 36 : n * Math.max(lead, meta.lookahead / 5) * sc;
      if (len < 2) continue;
      var ux = ox / n, uy = -oy / n, xa = sx(S.x[s]), ya = sy(S.y[s]), xb = xa + ux * len, yb = ya + uy * len;
      c.beginPath(); c.moveTo(xa, ya); c.lineTo(xb, yb); c.stroke();
      c.beginPath(); c.moveTo(xb, yb); c.lineTo(xb - 7 * ux + 3.5 * uy, yb - 7 * uy - 3.5 * ux);
      c.lineTo(xb - 7 * ux - 3.5 * uy, yb - 7 * uy + 3.5 * ux); c.closePath(); c.fill();
    }
  }
  // aircraft
  var fills = [COL.ac, COL.conf, COL.los, COL.los, COL.sel];
  for (var g2 = 0; g2 < 5; g2++) {   // one path per colour
    c.fillStyle = fills[g2]; c.beginPath();
    for (s = 0; s < N; s++) if (S.vis[s] && (s === selected ? 4 : S.status[s]) === g2) {
      drawn.aircraft++;
      var x = sx(S.x[s]), y = sy(S.y[s]), h = S.h[s], ch = Math.cos(h), sh = Math.sin(h);
      c.moveTo(x + 8 * ch, y - 8 * sh);
      c.lineTo(x - 5 * ch - 4.5 * sh, y + 5 * sh - 4.5 * ch);
      c.lineTo(x - 2.5 * ch, y + 2.5 * sh);
      c.lineTo(x - 5 * ch + 4.5 * sh, y + 5 * sh + 4.5 * ch);
      c.closePath();
    }
    c.fill();
  }
  // labels
  var nVis = drawn.aircraft;
  if (opt.labels && nVis <= 150) {
    c.font = '11px system-ui, sans-serif'; c.textBaseline = 'alphabetic';
    for (s = 0; s < N; s++) if (S.vis[s]) {
      var lx = sx(S.x[s]) + 9, ly = sy(S.y[s]) - 9;
      c.fillStyle = s === selected ? COL.sel : S.status[s] >= 2 ? '#ff8a80' : S.status[s] === 1 ? '#ffd166' : COL.text;
      c.fillText(labelOf(s, S.k), lx, ly);
      c.fillStyle = COL.dim;
      c.fillText(U.si ? Math.round(S.z[s] / U.alt) + ' ' + Math.round(S.u[s] / U.speed / 10) : S.z[s].toPrecision(2),
                 lx, ly + 12);
    }
  }
  // selected: goal and a ring
  if (selected >= 0 && S.vis[selected]) {
    var xs = sx(S.x[selected]), ys = sy(S.y[selected]), gx = sx(S.gx[selected]), gy = sy(S.gy[selected]);
    c.strokeStyle = COL.sel; c.lineWidth = 1; c.setLineDash([2, 4]);
    c.beginPath(); c.moveTo(xs, ys); c.lineTo(gx, gy); c.stroke(); c.setLineDash([]);
    c.beginPath(); c.moveTo(gx - 5, gy - 5); c.lineTo(gx + 5, gy + 5); c.moveTo(gx - 5, gy + 5); c.lineTo(gx + 5, gy - 5);
    c.stroke();
    c.beginPath(); c.arc(xs, ys, 12, 0, 2 * Math.PI); c.stroke();
  }
  // status line
  c.font = '12px system-ui, sans-serif'; c.textBaseline = 'top'; c.fillStyle = COL.text;
  c.fillText(fmtTime(T) + '   flying ' + nVis + '   LoS ' + S.los.length + '   conflicts ' + S.conf.length, 12, 10);
  api.lastDraw = drawn;
}
function drawSide(S) {
  var c = sideX, s;
  c.setTransform(dpr, 0, 0, dpr, 0, 0);
  c.fillStyle = COL.bg; c.fillRect(0, 0, SW, SH);
  c.strokeStyle = COL.grid; c.fillStyle = COL.dim; c.lineWidth = 1; c.font = '10px system-ui, sans-serif';
  c.textBaseline = 'middle';
  var step = niceStep(Math.max((zhi - zlo) / 4, 22 * (zhi - zlo) / (SH - 30)), U.si ? 10 * U.alt : 0);   // >= 22 px apart
  var nl = 0;
  for (var z = Math.ceil(zlo / step) * step; z <= zhi && nl < 40; z += step, nl++) {
    var y = ssy(z); c.beginPath(); c.moveTo(0, y); c.lineTo(SW, y); c.stroke();
    c.fillText(fmtAlt(z), 4, y - 6);
  }
  var zs = (SH - 30) / (zhi - zlo), xs = view.scale * (SW / W);
  var strokes = ['rgba(80,170,140,0.45)', COL.conf, COL.los, COL.los], fills = [COL.ac, COL.conf, COL.los, COL.los, COL.sel];
  for (var g = 0; g < 5; g++) {   // one path per colour
    var zp = new Path2D(), pp = new Path2D(), any = false;
    for (s = 0; s < N; s++) if (S.vis[s] && (s === selected ? 4 : S.status[s]) === g) {
      any = true;
      var x = ssx(S.x[s]), y0 = ssy(S.z[s]), hw = sepH(s, S.k) * xs, hh = sepV(s, S.k) * zs;
      zp.rect(x - hw, y0 - hh, 2 * hw, 2 * hh);
      pp.rect(x - 2.5, y0 - 2.5, 5, 5);
    }
    if (!any) continue;
    if (opt.zones) { c.strokeStyle = g === 4 ? COL.sel : strokes[g]; c.lineWidth = g ? 1.2 : 0.7; c.stroke(zp); }
    c.fillStyle = fills[g]; c.fill(pp);
  }
  c.strokeStyle = COL.los; c.lineWidth = 2;
  c.beginPath();
  S.los.forEach(function (p) {
    if (!S.vis[p[0]] || !S.vis[p[1]]) return;
    c.moveTo(ssx(S.x[p[0]]), ssy(S.z[p[0]])); c.lineTo(ssx(S.x[p[1]]), ssy(S.z[p[1]]));
  });
  c.stroke();
  c.fillStyle = COL.dim; c.textBaseline = 'bottom';
  c.fillText('side view: x (as above) vs ' + (U.si ? 'flight level' : 'altitude'), SW - 230, SH - 2);
}

// ---------------------------------------------------------------- text
function row(k, v) { return '<tr><td>' + k + '</td><td>' + v + '</td></tr>'; }
function esc(s) { return String(s).replace(/[&<>]/g, function (ch) { return { '&': '&amp;', '<': '&lt;', '>': '&gt;' }[ch]; }); }
function updateText(S) {
  $('clock').textContent = fmtTime(T) + ' / ' + fmtTime(times[F - 1]) + '  (frame ' + (S.k + 1) + '/' + F + ')';
  var sl = $('slider'); if (Number(sl.value) !== S.k) sl.value = S.k;
  var info = $('info');
  if (selected < 0) { info.innerHTML = 'Click an aircraft.'; return; }
  var s = selected;
  if (!S.vis[s]) { info.innerHTML = esc(labelOf(s, S.k)) + ' (slot ' + s + '): not flying now.'; return; }
  var gd = Math.hypot(S.gx[s] - S.x[s], S.gy[s] - S.y[s], S.gz[s] - S.z[s]);
  var with_ = function (list) {
    var o = [];
    list.forEach(function (p) { if (p[0] === s) o.push(labelOf(p[1], S.k)); else if (p[1] === s) o.push(labelOf(p[0], S.k)); });
    return o.length ? esc(o.join(', ')) : '-';
  };
  var h = row('id', esc(labelOf(s, S.k))) + row('slot', s);
  if (typeOf(s, S.k)) h += row('type', esc(typeOf(s, S.k)));
  h += row(U.si ? 'flight level' : 'altitude', fmtAlt(S.z[s]));
  h += row('speed', fmtSpeed(S.u[s]));
  h += row(U.si ? 'track' : 'heading', track(S.h[s]) + ' deg');
  h += row('vertical speed', U.si ? Math.round(S.w[s] / U.vspeed) + ' fpm' : S.w[s].toPrecision(3));
  h += row('goal distance', fmtLen(gd));
  h += row('goal', fmtAlt(S.gz[s]));
  if (A.ox) h += row(esc(meta.overlay.label), meta.overlay.kind === 'direction'
    ? track(Math.atan2(S.oy[s], S.ox[s])) + ' deg' : fmtSpeed(Math.hypot(S.ox[s], S.oy[s])));
  h += row('LoS with', with_(S.los.concat(S.losRecent)));
  h += row('conflict with', with_(S.conf));
  info.innerHTML = '<table>' + h + '</table>';
}
function summary() {
  $('title').textContent = meta.title;
  var dur = times[F - 1] - times[0];
  var h = row('scenario', esc(meta.scenario)) + row('slots', N);
  if (meta.has_flight_id) h += row('flights', meta.n_flights);
  h += row('duration', fmtTime(dur) + (U.si ? '' : ''));
  h += row('frames', F + ' (every ' + meta.stride + ' of ' + meta.n_rows + ' rows)');
  h += row('lookahead', meta.lookahead + (U.si ? ' s' : ''));
  h += row('LoS pair-rows', meta.stats.los_pair_rows);
  $('summary').innerHTML = '<table>' + h + '</table>';
  var lg = '<div><span class="sw" style="background:' + COL.ac + '"></span>aircraft</div>' +
    '<div><span class="sw" style="background:' + COL.los + '"></span>loss of separation (dashed: since last frame)</div>' +
    '<div><span class="sw" style="background:' + COL.conf + '"></span>predicted conflict (' + meta.lookahead +
    (U.si ? ' s' : '') + ')</div>' +
    '<div><span class="sw" style="background:' + COL.zone + '"></span>protected zone</div>';
  if (meta.overlay) lg += '<div><span class="sw" style="background:' + COL.ov + '"></span>' + esc(meta.overlay.label) + '</div>';
  $('legend').innerHTML = lg;
}

// ---------------------------------------------------------------- controls
var trailSeconds = 0, trailStep = 1;
function setTime(t) { T = Math.max(times[0], Math.min(times[F - 1], Number(t))); draw(); }
function setFrame(k) { k = Math.max(0, Math.min(F - 1, Math.round(Number(k)))); T = times[k]; draw(); }
var lastTick = 0;
function tick(now) {
  if (!playing) return;
  var dt = lastTick ? (now - lastTick) / 1000 : 0; lastTick = now;
  var t = T + dt * speed;
  if (t >= times[F - 1]) { T = times[F - 1]; draw(); pause(); return; }
  T = t; draw(); fpsCount++;
  requestAnimationFrame(tick);
}
var fpsCount = 0;
function play() {
  if (playing) return;
  if (T >= times[F - 1]) T = times[0];
  playing = true; lastTick = 0; $('play').textContent = 'Pause'; requestAnimationFrame(tick);
}
function pause() { playing = false; $('play').textContent = 'Play'; }
function pickAt(x, y, S) {
  var best = -1, bd = 14 * 14;
  for (var s = 0; s < N; s++) if (S.vis[s]) {
    var dx = sx(S.x[s]) - x, dy = sy(S.y[s]) - y, d = dx * dx + dy * dy;
    if (d < bd) { bd = d; best = s; }
  }
  return best;
}
function setupControls() {
  var sl = $('slider'); sl.max = F - 1;
  sl.addEventListener('input', function () { pause(); setFrame(sl.value); });
  $('play').addEventListener('click', function () { if (playing) pause(); else play(); });
  var dur = Math.max(times[F - 1] - times[0], 1e-9), speeds = [1, 2, 5, 10, 20, 30, 60, 120, 300, 600, 1200];
  if (!U.si) speeds = speeds.map(function (v) { return v; });
  var pick = speeds.find(function (v) { return dur / v <= 60; }) || speeds[speeds.length - 1];
  var sel = $('speed');
  speeds.forEach(function (v) { var o = document.createElement('option'); o.value = v; o.textContent = v + 'x'; sel.appendChild(o); });
  sel.value = pick; speed = pick;
  sel.addEventListener('change', function () { speed = Number(sel.value); });
  var base = U.si ? 60 : Math.max(meta.lookahead / 5, meta.dt);
  var leads = U.si ? [[0, 'off'], [30, '30 s'], [60, '1 min'], [120, '2 min'], [300, '5 min']]
                   : [[0, 'off'], [base / 2, '0.5'], [base, '1'], [2 * base, '2'], [5 * base, '5']];
  var ls = $('lead');
  leads.forEach(function (v) { var o = document.createElement('option'); o.value = v[0]; o.textContent = v[1]; ls.appendChild(o); });
  lead = U.si ? 60 : base; ls.value = String(lead);
  ls.addEventListener('change', function () { lead = Number(ls.value); draw(); });
  trailSeconds = U.si ? 180 : Math.max(dur / 10, meta.dt);
  trailStep = Math.max(1, Math.ceil(trailSeconds / (meta.stride * meta.dt) / 12));   // ~12 history dots
  ['trails', 'zones', 'labels', 'vectors', 'overlay'].forEach(function (k) {
    var el = $('opt-' + k);
    el.addEventListener('change', function () { opt[k] = el.checked; draw(); });
  });
  if (meta.overlay) { $('ov-wrap').style.display = ''; $('ov-name').textContent = meta.overlay.label; }
  document.addEventListener('keydown', function (e) {
    if (e.target && (e.target.tagName === 'SELECT' || e.target.tagName === 'INPUT')) return;   // their own keys
    if (e.code === 'Space') { e.preventDefault(); if (playing) pause(); else play(); }
    else if (e.code === 'ArrowRight') { pause(); setFrame(frameAt(T) + 1); }
    else if (e.code === 'ArrowLeft') { pause(); setFrame(frameAt(T) - (T > times[frameAt(T)] + 1e-9 ? 0 : 1)); }
  });
  var drag = null;
  topC.addEventListener('mousedown', function (e) { drag = { x: e.offsetX, y: e.offsetY, cx: view.cx, cy: view.cy, moved: false }; });
  window.addEventListener('mouseup', function (e) {
    if (drag && !drag.moved && e.target === topC) { selected = pickAt(e.offsetX, e.offsetY, st); draw(); }
    drag = null;
  });
  topC.addEventListener('mousemove', function (e) {
    if (!drag) return;
    var dx = e.offsetX - drag.x, dy = e.offsetY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 3) drag.moved = true;
    if (drag.moved) { view.cx = drag.cx - dx / view.scale; view.cy = drag.cy + dy / view.scale; draw(); }
  });
  topC.addEventListener('wheel', function (e) {
    e.preventDefault();
    var f = Math.exp(-e.deltaY * 0.0015), wx = view.cx + (e.offsetX - W / 2) / view.scale, wy = view.cy - (e.offsetY - H / 2) / view.scale;
    view.scale *= f; view.cx = wx - (e.offsetX - W / 2) / view.scale; view.cy = wy + (e.offsetY - H / 2) / view.scale; draw();
  }, { passive: false });
  topC.addEventListener('dblclick', fit);
  window.addEventListener('resize', function () { resize(); draw(); });
}

// ---------------------------------------------------------------- API
api.setTime = setTime;
api.setFrame = setFrame;
api.time = function () { return T; };
api.frame = function () { return frameAt(T); };
api.play = play;
api.pause = pause;
api.fit = function () { fit(); };
api.setView = function (cx, cy, pxPerUnit) { view.cx = Number(cx); view.cy = Number(cy); if (pxPerUnit) view.scale = Number(pxPerUnit); draw(); };
api.view = function () { return { cx: view.cx, cy: view.cy, scale: view.scale }; };
api.select = function (s) { selected = (s === null || s === undefined) ? -1 : Number(s); draw(); };
api.state = function (t) {
  var S = computeState(t === undefined ? T : Number(t), newState()), out = [];
  for (var s = 0; s < N; s++) if (S.vis[s])
    out.push({ slot: s, id: labelOf(s, S.k), x: S.x[s], y: S.y[s], z: S.z[s], heading: S.h[s], u: S.u[s], w: S.w[s] });
  return { t: t === undefined ? T : Number(t), frame: S.k, row: meta.rows[S.k], aircraft: out, los: S.los,
           los_recent: S.losRecent, conflicts: S.conf };
};
api.pixel = function (x, y) { return Array.from(topX.getImageData(Math.round(x * dpr), Math.round(y * dpr), 1, 1).data); };
api.benchmark = function (n) {
  var keep = T, t = times[0], dt = (times[F - 1] - times[0]) / Math.max(1, n), ms = [];
  for (var i = 0; i < n; i++) {
    T = t + i * dt; var t0 = performance.now(); draw();
    topX.getImageData(0, 0, 1, 1); sideX.getImageData(0, 0, 1, 1);   // the canvas rasterises lazily: flush it
    ms.push(performance.now() - t0);
  }
  T = keep; draw();
  ms.sort(function (a, b) { return a - b; });
  return { mean: ms.reduce(function (a, b) { return a + b; }, 0) / n, median: ms[n >> 1], min: ms[0] };
};
api.measureFps = function (seconds) {
  return new Promise(function (resolve) {
    fpsCount = 0; setTime(times[0]); play();
    var t0 = performance.now();
    setTimeout(function () { var n = fpsCount, el = (performance.now() - t0) / 1000; pause(); resolve(n / el); }, seconds * 1000);
  });
};
api.drawStats = function () { return { draws: drawStats.n, ms_per_draw: drawStats.n ? drawStats.ms / drawStats.n : null }; };

api.loaded = inflate(b64bytes(document.getElementById('nfair-blob').textContent.trim()))
  .then(function (buf) {
    A = decode(buf);
    st = newState();
    resize();
    summary();
    setupControls();
    fit();
    setFrame(0);
    api.ready = true;
  })
  .catch(function (e) { api.error = String(e && e.message || e); showError(api.error); });
})();
</script>
</body>
</html>
"""
