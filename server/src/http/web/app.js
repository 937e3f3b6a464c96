/* Cartomatic live object map.
 * Reads the fusion server's REST API (floor plan, objects, robots, health) and its server-sent event
 * stream, and draws a 2-D map (canvas), a sortable object table and a details panel.
 * Rendering is demand-driven: data changes only mark things dirty. The canvas redraws on
 * requestAnimationFrame (at once for pan/zoom/hover, at most ~7/s for data) and the table and header
 * at most 4 times a second, so hundreds of updates per second cost little. */
'use strict';
(() => {
  // ------------------------------------------------------------------ constants & helpers
  /** Class name -> [r, g, b] (0..255), from GET /api/v1/classes: the server's class list and
   *  the one palette it shares with the MCAP scene (loadClasses). */
  const CLASS_RGB = {};
  const GREY = [150, 150, 150];
  const STATUS_RANK = { tentative: 0, ambiguous: 1, resolved: 2 };
  const ROBOT_COLORS = ['#5ad1e6', '#ff8bd0', '#b6e35a', '#ffb454', '#9d8cff', '#5ae6a8', '#ff7a6b'];
  const OFFLINE = '#6b7480', ACCENT = '#4ea1ff', BG = '#0a0d11', LIGHT_OUTLINE = '#c3c9d1';
  const MIN_SCALE = 2, MAX_SCALE = 2000;   // px per metre
  const LABEL_MIN_SCALE = 34;               // px/m from which object labels are drawn

  const $ = (id) => document.getElementById(id);
  const el = (tag, cls, text) => {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text != null) e.textContent = String(text);
    return e;
  };
  const setText = (e, t) => {   // only when it differs: a no-op write still dirties layout
    if (typeof e === 'string') e = $(e);
    if (e.textContent !== String(t)) e.textContent = String(t);
  };
  const clamp = (v, lo, hi) => Math.min(hi, Math.max(lo, v));
  const fin = (v) => typeof v === 'number' && Number.isFinite(v);
  const isPt = (p) => Array.isArray(p) && fin(p[0]) && fin(p[1]);
  const rgb = (c, a = 1) => `rgba(${c[0]},${c[1]},${c[2]},${a})`;
  const classRgb = (cls) => (cls && CLASS_RGB[cls]) || GREY;
  const f2 = (v) => (fin(v) ? v.toFixed(2) : '—');
  /** A small colour square for a class (black_chair gets a light outline on the dark theme). */
  const swatch = (cls) => {
    const s = el('span', 'swatch' + (cls === 'black_chair' ? ' outline' : ''));
    s.style.background = rgb(classRgb(cls));
    return s;
  };
  const yawOf = (q) => (Array.isArray(q) && q.length === 4 && q.every(fin)
    ? Math.atan2(2 * (q[3] * q[2] + q[0] * q[1]), 1 - 2 * (q[1] * q[1] + q[2] * q[2])) : 0);
  const robotColor = (id) => ROBOT_COLORS[[...String(id)].reduce((h, ch) => (h * 31 + ch.charCodeAt(0)) >>> 0, 0) % 7];
  // Timestamps are ns since the epoch: beyond 2^53, so only ~µs-exact as JS numbers (fine for display).
  const fmtClock = (ns) => {
    if (!fin(ns) || ns <= 0) return '—';
    const d = new Date(ns / 1e6);
    return `${d.toLocaleTimeString([], { hour12: false })}.${String(d.getMilliseconds()).padStart(3, '0')}`;
  };
  const fmtSeen = (ns) => {
    if (!fin(ns) || ns <= 0) return '—';
    const d = new Date(ns / 1e6), s = (Date.now() - ns / 1e6) / 1000;
    const ago = s < 1 ? 'just now' : s < 90 ? `${Math.round(s)} s ago` : s < 5400 ? `${Math.round(s / 60)} min ago`
      : `${(s / 3600).toFixed(1)} h ago`;
    const day = d.toDateString() === new Date().toDateString() ? '' : `${d.toLocaleDateString()} `;
    return `${day}${fmtClock(ns)} (${ago})`;
  };
  /** Runs fn at most once every `ms` ms (leading and trailing edge). */
  const throttle = (fn, ms) => {
    let last = -Infinity, timer = 0;
    return () => {
      if (!timer) timer = setTimeout(() => { timer = 0; last = performance.now(); fn(); }, Math.max(0, last + ms - performance.now()));
    };
  };

  // ------------------------------------------------------------------ state
  const S = {
    floor: null,
    objects: new Map(),      // id -> FusedObject (+ _t: performance.now() of its last event update)
    removedAt: new Map(),    // id -> time of a `removed` event (guards a list fetched meanwhile)
    robots: [], trails: new Map(),   // robot_id -> [[x, y], ...], oldest first
    selected: null, hover: null, detail: null, detailState: '',
    view: { cx: 0, cy: 0, scale: 40 }, userMoved: false,
    events: 0, showTrails: true, showLabels: true,
    sort: { key: 'id', dir: 1 }, filterText: '', filterStatus: 'all',
  };

  // ------------------------------------------------------------------ status, notices, fetch
  const notices = new Map();
  function setNotice(key, msg) {
    if (msg) notices.set(key, msg); else notices.delete(key);
    $('notice').hidden = notices.size === 0;
    setText('notice', [...notices.values()].join('  ·  '));
  }
  const setDot = (id, cls) => { $(id).className = `dot ${cls}`; };
  function setConn(state) {
    setText('conn-state', state);
    setDot('conn-dot', state === 'live' ? 'dot-ok' : state === 'reconnecting' ? 'dot-warn' : 'dot-unknown');
  }
  async function getJSON(url, opts = {}) {
    const r = await fetch(url, { headers: { Accept: 'application/json' }, cache: 'no-store', signal: opts.signal });
    if (!r.ok && !opts.anyStatus) throw Object.assign(new Error(`HTTP ${r.status}`), { status: r.status });
    return r.json();
  }
  const backoff = (n) => Math.min(500 * 2 ** n, 15000);
  const errText = (e) => (e instanceof TypeError ? 'server unreachable' : (e && e.message) || 'error');
  const retryNotice = (key, label, e, ms) => setNotice(key, `${label}: ${errText(e)}, retrying in ${Math.ceil(ms / 1000)} s`);

  // ------------------------------------------------------------------ canvas & view
  const canvas = $('map'), ctx = canvas.getContext('2d'), wrap = $('map-wrap'), tooltip = $('tooltip');
  let cssW = 1, cssH = 1, dpr = 1;
  function resize() {
    const r = canvas.getBoundingClientRect();
    dpr = window.devicePixelRatio || 1;
    cssW = Math.max(1, r.width); cssH = Math.max(1, r.height);
    const w = Math.round(cssW * dpr), h = Math.round(cssH * dpr);
    if (canvas.width !== w || canvas.height !== h) { canvas.width = w; canvas.height = h; }
    if (!S.userMoved) fitView();
    requestDraw();
  }
  const sx = (x) => cssW / 2 + (x - S.view.cx) * S.view.scale;
  const sy = (y) => cssH / 2 - (y - S.view.cy) * S.view.scale;   // map y is up, canvas y is down
  const toWorld = (px, py) => [S.view.cx + (px - cssW / 2) / S.view.scale, S.view.cy - (py - cssH / 2) / S.view.scale];

  /** [x0, y0, x1, y1]: the walls' bounding box, else the arena, else the objects. */
  function mapBounds() {
    const f = S.floor || {}, b = [Infinity, Infinity, -Infinity, -Infinity];
    const grow = (x, y, m = 0) => {
      b[0] = Math.min(b[0], x - m); b[1] = Math.min(b[1], y - m); b[2] = Math.max(b[2], x + m); b[3] = Math.max(b[3], y + m);
    };
    const walls = Array.isArray(f.walls) ? f.walls.filter((w) => w && isPt(w.from) && isPt(w.to)) : [];
    const t = (w) => (fin(w.thickness) ? w.thickness / 2 : 0);
    if (walls.length) walls.forEach((w) => { grow(w.from[0], w.from[1], t(w)); grow(w.to[0], w.to[1], t(w)); });
    else if (f.arena && isPt(f.arena.min) && isPt(f.arena.max)) { grow(...f.arena.min.slice(0, 2)); grow(...f.arena.max.slice(0, 2)); }
    else for (const o of S.objects.values()) if (isPt(o.position)) grow(o.position[0], o.position[1], 0.5);
    return b[0] <= b[2] ? b : [-5, -5, 5, 5];
  }
  function fitView() {
    const [x0, y0, x1, y1] = mapBounds(), pad = 36;
    const k = Math.min((cssW - 2 * pad) / Math.max(x1 - x0, 1), (cssH - 2 * pad) / Math.max(y1 - y0, 1));
    S.view.scale = clamp(k, MIN_SCALE, MAX_SCALE);
    S.view.cx = (x0 + x1) / 2; S.view.cy = (y0 + y1) / 2;
  }
  function zoomAt(px, py, factor) {
    const [wx, wy] = toWorld(px, py);
    S.view.scale = clamp(S.view.scale * factor, MIN_SCALE, MAX_SCALE);
    S.view.cx = wx - (px - cssW / 2) / S.view.scale;   // keep the point under the cursor fixed
    S.view.cy = wy + (py - cssH / 2) / S.view.scale;
    S.userMoved = true;
    requestDraw();
  }

  // ------------------------------------------------------------------ drawing
  let drawTimer = 0, drawFrame = 0, lastDraw = -Infinity;
  /** Interaction redraws on the next frame; data updates (`fromData`) at most every 150 ms. */
  function requestDraw(fromData) {
    if (drawFrame) return;
    const wait = fromData ? lastDraw + 150 - performance.now() : 0;
    if (wait > 0) { if (!drawTimer) drawTimer = setTimeout(() => { drawTimer = 0; requestDraw(); }, wait); return; }
    clearTimeout(drawTimer); drawTimer = 0;
    drawFrame = requestAnimationFrame(draw);
  }
  function draw() {
    drawFrame = 0;
    lastDraw = performance.now();
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.fillStyle = BG; ctx.fillRect(0, 0, cssW, cssH);
    drawGrid(); drawFloor();
    if (S.showTrails) drawTrails();
    drawObjects(); drawRobots(); drawScaleBar();
  }
  const line = (x0, y0, x1, y1, color, w) => {
    ctx.beginPath(); ctx.moveTo(x0, y0); ctx.lineTo(x1, y1);
    ctx.strokeStyle = color; ctx.lineWidth = w; ctx.stroke();
  };
  const haloText = (t, x, y, fill) => {   // text with a dark halo, legible over anything
    ctx.lineJoin = 'round'; ctx.lineWidth = 3; ctx.strokeStyle = 'rgba(10,13,17,.85)'; ctx.fillStyle = fill;
    ctx.strokeText(t, x, y); ctx.fillText(t, x, y);
  };

  function drawGrid() {
    const [x0, y0] = toWorld(0, cssH), [x1, y1] = toWorld(cssW, 0);
    // 1 m grid, every 5th line stronger; coarser only when lines would be closer than 9 px
    const step = [1, 2, 5, 10, 20, 50, 100, 200].find((s) => s * S.view.scale >= 9) || 500;
    for (const major of [false, true]) {
      ctx.beginPath();
      for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
        if ((Math.round(x / step) % 5 === 0) !== major) continue;
        const p = Math.round(sx(x)) + 0.5; ctx.moveTo(p, 0); ctx.lineTo(p, cssH);
      }
      for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
        if ((Math.round(y / step) % 5 === 0) !== major) continue;
        const p = Math.round(sy(y)) + 0.5; ctx.moveTo(0, p); ctx.lineTo(cssW, p);
      }
      ctx.lineWidth = 1; ctx.strokeStyle = major ? 'rgba(150,170,200,0.11)' : 'rgba(150,170,200,0.055)'; ctx.stroke();
    }
    const ox = sx(0), oy = sy(0);   // origin frame: x red, y green
    line(ox, oy, ox + 22, oy, 'rgba(240,90,90,.7)', 2);
    line(ox, oy, ox, oy - 22, 'rgba(90,220,120,.7)', 2);
  }

  function drawFloor() {
    const f = S.floor;
    if (!f) return;
    if (f.arena && isPt(f.arena.min) && isPt(f.arena.max)) {
      const [ax, ay] = [sx(f.arena.min[0]), sy(f.arena.max[1])];
      const [aw, ah] = [(f.arena.max[0] - f.arena.min[0]) * S.view.scale, (f.arena.max[1] - f.arena.min[1]) * S.view.scale];
      ctx.fillStyle = 'rgba(120,150,190,0.035)'; ctx.fillRect(ax, ay, aw, ah);
      ctx.setLineDash([6, 4]); ctx.lineWidth = 1; ctx.strokeStyle = 'rgba(120,150,190,0.45)'; ctx.strokeRect(ax, ay, aw, ah);
      ctx.setLineDash([]);
    }
    ctx.lineCap = 'square';
    for (const w of Array.isArray(f.walls) ? f.walls : []) {
      if (!w || !isPt(w.from) || !isPt(w.to)) continue;
      line(sx(w.from[0]), sy(w.from[1]), sx(w.to[0]), sy(w.to[1]), '#a9b4c2',
        Math.max(1.5, (fin(w.thickness) ? w.thickness : 0.05) * S.view.scale));
    }
    ctx.lineCap = 'butt';
  }

  function drawTrails() {
    ctx.lineWidth = 2; ctx.lineJoin = 'round';
    for (const r of S.robots) {
      const pts = S.trails.get(r.robot_id);
      if (!pts || pts.length < 2) continue;
      ctx.strokeStyle = r.online ? robotColor(r.robot_id) : OFFLINE;
      const n = pts.length, per = Math.ceil(n / 12);   // 12 alpha steps: old = faint, recent = strong
      for (let c = 0; c * per < n - 1; c++) {
        ctx.globalAlpha = 0.06 + (0.6 * (c + 1) * per) / n;
        ctx.beginPath();
        for (let i = c * per; i <= Math.min(n - 1, (c + 1) * per); i++) ctx.lineTo(sx(pts[i][0]), sy(pts[i][1]));
        ctx.stroke();
      }
    }
    ctx.globalAlpha = 1;
  }

  /** Footprint diameter (m). size is descending and size[0] is often the height: use the middle extent. */
  const footprint = (o) => {
    const s = Array.isArray(o.size) ? o.size : [];
    return clamp(fin(s[1]) ? s[1] : fin(s[0]) ? s[0] : 0.3, 0.15, 1.0);
  };
  const radiusPx = (o) => Math.max(3, (footprint(o) * S.view.scale) / 2);
  function shapePath(cls, x, y, r) {   // boxes and chairs: rounded squares; the rest: circles
    ctx.beginPath();
    if (!cls || !/_(box|chair)$/.test(cls)) { ctx.arc(x, y, r, 0, Math.PI * 2); return; }
    const k = Math.min(r * 0.35, 6);
    ctx.moveTo(x - r + k, y - r);
    ctx.arcTo(x + r, y - r, x + r, y + r, k); ctx.arcTo(x + r, y + r, x - r, y + r, k);
    ctx.arcTo(x - r, y + r, x - r, y - r, k); ctx.arcTo(x - r, y - r, x + r, y - r, k);
    ctx.closePath();
  }
  const ring = (x, y, r, color, w) => {
    ctx.beginPath(); ctx.arc(x, y, r, 0, Math.PI * 2); ctx.lineWidth = w; ctx.strokeStyle = color; ctx.stroke();
  };

  function drawObjects() {
    const labels = [], wantLabels = S.showLabels && S.view.scale >= LABEL_MIN_SCALE;
    let sel = null, hov = null;
    for (const o of S.objects.values()) {
      if (!isPt(o.position)) continue;
      const x = sx(o.position[0]), y = sy(o.position[1]), r = radiusPx(o);
      if (x < -r - 60 || y < -r - 30 || x > cssW + r + 60 || y > cssH + r + 30) continue;   // off-screen
      if (o.id === S.selected) sel = [o, x, y, r];
      if (o.id === S.hover) hov = [x, y, r];
      const c = classRgb(o.class), outline = o.class === 'black_chair' ? LIGHT_OUTLINE : null;
      shapePath(o.class, x, y, r);
      if (o.status === 'resolved') {          // solid
        ctx.fillStyle = rgb(c); ctx.fill();
        ctx.lineWidth = 1; ctx.strokeStyle = outline || 'rgba(0,0,0,.55)'; ctx.stroke();
      } else if (o.status === 'ambiguous') {  // semi-transparent with a "?"
        ctx.fillStyle = rgb(c, 0.38); ctx.fill();
        ctx.lineWidth = 1.2; ctx.strokeStyle = outline || rgb(c, 0.95); ctx.stroke();
        if (r >= 5) {
          ctx.fillStyle = '#fff'; ctx.font = `700 ${Math.round(clamp(r * 1.2, 8, 18))}px system-ui, sans-serif`;
          ctx.textAlign = 'center'; ctx.textBaseline = 'middle'; ctx.fillText('?', x, y + 0.5);
        }
      } else {                                // tentative: hollow, dashed
        ctx.fillStyle = rgb(c, 0.07); ctx.fill();
        ctx.setLineDash([3, 2.5]); ctx.lineWidth = 1.5; ctx.strokeStyle = outline || rgb(c, 0.95); ctx.stroke();
        ctx.setLineDash([]);
      }
      if (wantLabels) labels.push([`${o.class || '?'} ${f2(o.confidence)}`, x, y + r + 3]);
    }
    // Labels after all shapes; a label overlapping one already placed is skipped (occupancy grid).
    ctx.font = '11px system-ui, sans-serif'; ctx.textAlign = 'center'; ctx.textBaseline = 'top';
    const used = new Set(), CW = 8, CH = 7;
    for (const [t, x, y] of labels) {
      const hw = t.length * 3.1, c0 = Math.floor((x - hw) / CW), c1 = Math.floor((x + hw) / CW);
      const r0 = Math.floor(y / CH), r1 = Math.floor((y + 12) / CH), cells = [];
      for (let r = r0; r <= r1; r++) for (let c = c0; c <= c1; c++) cells.push(r * 65536 + c);
      if (cells.some((k) => used.has(k))) continue;
      cells.forEach((k) => used.add(k));
      haloText(t, x, y, '#c9d1db');
    }
    if (hov && S.hover !== S.selected) ring(hov[0], hov[1], hov[2] + 3, 'rgba(255,255,255,.55)', 1.5);
    if (sel) {
      const [o, x, y, r] = sel;
      covEllipse(o);
      ring(x, y, r + 4, ACCENT, 2);
      for (const [dx, dy] of [[1, 0], [-1, 0], [0, 1], [0, -1]]) {   // reticle ticks
        line(x + dx * (r + 7), y + dy * (r + 7), x + dx * (r + 15), y + dy * (r + 15), '#fff', 2);
      }
    }
  }
  /** 2-sigma ellipse of the x-y block of the position covariance (eigen-decomposition of 2x2). */
  function covEllipse(o) {
    const C = o.position_covariance;
    if (!Array.isArray(C) || !Array.isArray(C[0]) || !Array.isArray(C[1])) return;
    const a = C[0][0], b = C[0][1], c = C[1][1];
    if (![a, b, c].every(fin)) return;
    const m = (a + c) / 2, d = Math.hypot((a - c) / 2, b), k = 2 * S.view.scale;
    const r1 = k * Math.sqrt(Math.max(m + d, 0)), r2 = k * Math.sqrt(Math.max(m - d, 0));
    if (r1 < 2) return;
    ctx.beginPath();
    ctx.ellipse(sx(o.position[0]), sy(o.position[1]), r1, Math.max(r2, 0.5), -0.5 * Math.atan2(2 * b, a - c), 0, Math.PI * 2);
    ctx.setLineDash([4, 3]); ctx.lineWidth = 1; ctx.strokeStyle = 'rgba(78,161,255,.8)'; ctx.stroke(); ctx.setLineDash([]);
  }

  function drawRobots() {
    ctx.font = '600 11px ui-monospace, Menlo, Consolas, monospace'; ctx.textAlign = 'left'; ctx.textBaseline = 'bottom';
    for (const r of S.robots) {
      const p = r.pose && r.pose.position;
      if (!isPt(p)) continue;
      const x = sx(p[0]), y = sy(p[1]), L = Math.max(0.35 * S.view.scale, 9);
      const color = r.online ? robotColor(r.robot_id) : OFFLINE;
      ctx.save();
      ctx.translate(x, y); ctx.rotate(-yawOf(r.pose.orientation));   // minus: canvas y is flipped
      ctx.beginPath();
      ctx.moveTo(L, 0); ctx.lineTo(-L * 0.6, L * 0.55); ctx.lineTo(-L * 0.3, 0); ctx.lineTo(-L * 0.6, -L * 0.55); ctx.closePath();
      ctx.fillStyle = color; ctx.fill();
      ctx.lineWidth = 1.5; ctx.strokeStyle = 'rgba(0,0,0,.7)'; ctx.stroke();
      ctx.restore();
      haloText(r.online ? r.robot_id : `${r.robot_id} (offline)`, x + L * 0.7 + 2, y - L * 0.5, color);
    }
  }

  function drawScaleBar() {
    const target = 110 / S.view.scale, p = 10 ** Math.floor(Math.log10(target));   // ~110 px long
    const m = [5, 2, 1].map((k) => k * p).find((v) => v <= target) || p;
    const w = m * S.view.scale, x = 14, y = cssH - 14;
    ctx.beginPath(); ctx.moveTo(x, y - 5); ctx.lineTo(x, y); ctx.lineTo(x + w, y); ctx.lineTo(x + w, y - 5);
    ctx.strokeStyle = '#c9d1db'; ctx.lineWidth = 1.5; ctx.stroke();
    ctx.font = '11px system-ui, sans-serif'; ctx.textAlign = 'center'; ctx.textBaseline = 'bottom';
    haloText(m >= 1 ? `${+m.toFixed(0)} m` : `${+(m * 100).toFixed(0)} cm`, x + w / 2, y - 3, '#c9d1db');
  }

  // ------------------------------------------------------------------ map interaction
  const local = (e) => { const r = canvas.getBoundingClientRect(); return [e.clientX - r.left, e.clientY - r.top]; };
  function hitTest(px, py) {
    let best = null, bestD = Infinity;
    for (const o of S.objects.values()) {
      if (!isPt(o.position)) continue;
      const dx = sx(o.position[0]) - px, dy = sy(o.position[1]) - py, r = radiusPx(o) + 4, d2 = dx * dx + dy * dy;
      if (d2 <= r * r && d2 < bestD) { best = o; bestD = d2; }
    }
    return best;
  }
  function showTooltip(o, px, py) {
    const head = el('div', 'tt-class');
    head.append(swatch(o.class), el('span', null, o.class || 'unresolved'), el('span', `badge badge-${o.status}`, o.status));
    tooltip.replaceChildren(el('div', 'tt-id', o.id), head,
      el('div', 'muted', `confidence ${f2(o.confidence)} · ${o.observations ?? 0} obs`));
    tooltip.hidden = false;
    const tw = tooltip.offsetWidth, th = tooltip.offsetHeight;
    tooltip.style.left = `${Math.min(px + 14, cssW - tw - 6)}px`;
    tooltip.style.top = `${py + 14 + th > cssH ? py - th - 10 : py + 14}px`;
  }
  function setHover(o, px, py) {
    if (o) showTooltip(o, px, py); else tooltip.hidden = true;
    canvas.classList.toggle('hovering', !!o);
    const id = o ? o.id : null;
    if (id !== S.hover) { S.hover = id; requestDraw(); }
  }

  let drag = null, lastPointer = null;
  canvas.addEventListener('pointerdown', (e) => {
    if (e.button !== 0) return;
    canvas.setPointerCapture(e.pointerId);
    drag = { x: e.clientX, y: e.clientY, cx: S.view.cx, cy: S.view.cy, moved: false };
  });
  canvas.addEventListener('pointermove', (e) => {
    const [px, py] = (lastPointer = local(e)), [wx, wy] = toWorld(px, py);
    setText('cursor-pos', `x ${wx.toFixed(2)}  y ${wy.toFixed(2)} m`);
    if (!drag) { setHover(hitTest(px, py), px, py); return; }
    const dx = e.clientX - drag.x, dy = e.clientY - drag.y;
    if (!drag.moved && Math.hypot(dx, dy) > 3) { drag.moved = true; canvas.classList.add('dragging'); setHover(null); }
    if (!drag.moved) return;
    S.view.cx = drag.cx - dx / S.view.scale; S.view.cy = drag.cy + dy / S.view.scale; S.userMoved = true;
    requestDraw();
  });
  canvas.addEventListener('pointerup', (e) => {
    if (drag && !drag.moved) { const o = hitTest(...local(e)); select(o ? o.id : null, { scroll: true }); }   // a click
    drag = null; canvas.classList.remove('dragging');
  });
  canvas.addEventListener('pointerleave', () => { if (!drag) { setHover(null); lastPointer = null; setText('cursor-pos', ''); } });
  canvas.addEventListener('wheel', (e) => {
    e.preventDefault();
    zoomAt(...local(e), Math.exp(-e.deltaY * (e.deltaMode === 1 ? 0.05 : 0.0015)));
  }, { passive: false });
  const fitNow = () => { S.userMoved = false; fitView(); requestDraw(); };
  $('btn-fit').addEventListener('click', fitNow);
  $('btn-zoom-in').addEventListener('click', () => zoomAt(cssW / 2, cssH / 2, 1.4));
  $('btn-zoom-out').addEventListener('click', () => zoomAt(cssW / 2, cssH / 2, 1 / 1.4));
  $('chk-trails').addEventListener('change', (e) => { S.showTrails = e.target.checked; requestDraw(); });
  $('chk-labels').addEventListener('change', (e) => { S.showLabels = e.target.checked; requestDraw(); });
  document.addEventListener('keydown', (e) => {
    if (e.target instanceof HTMLInputElement || e.target instanceof HTMLSelectElement) return;
    if (e.key === 'f' || e.key === 'F') fitNow();
    else if (e.key === 'Escape') select(null);
  });

  // ------------------------------------------------------------------ objects table
  const tbody = $('objects-body');
  const rows = new Map();   // id -> { tr, td: [6 cells], v: [last values] }
  const nRobots = (o) => (Array.isArray(o.robots) ? o.robots.length : 0);
  const CMP = {
    id: () => 0,
    class: (a, b) => (a.class || '\uffff').localeCompare(b.class || '\uffff'),   // unresolved last
    status: (a, b) => (STATUS_RANK[a.status] ?? -1) - (STATUS_RANK[b.status] ?? -1),
    confidence: (a, b) => (a.confidence || 0) - (b.confidence || 0),
    observations: (a, b) => (a.observations || 0) - (b.observations || 0),
    robots: (a, b) => nRobots(a) - nRobots(b),
  };
  function makeRow(id) {
    const tr = el('tr', 'object-row'), td = Array.from({ length: 6 }, (_, i) => el('td', i >= 3 ? 'r' : null, i ? null : id));
    tr.dataset.id = id;
    tr.append(...td);
    return { tr, td, v: [] };
  }
  /** Writes only the cells whose value changed: every event touches a row. */
  function fillRow(row, o) {
    const vals = [o.id, o.class || null, o.status, f2(o.confidence), String(o.observations ?? 0), String(nRobots(o))];
    for (let i = 1; i < 6; i++) {
      if (row.v[i] === vals[i]) continue;
      row.v[i] = vals[i];
      const td = row.td[i];
      if (i === 1) {
        const cls = el('span', `cls${o.class ? '' : ' unres'}`);
        cls.append(swatch(o.class), el('span', null, o.class || '—'));
        td.replaceChildren(cls);
      } else if (i === 2) td.replaceChildren(el('span', `badge badge-${o.status}`, o.status));
      else td.textContent = vals[i];
      if (i === 3) td.classList.toggle('conf-low', !(o.confidence >= 0.5));
    }
  }
  function visibleObjects() {
    const q = S.filterText, st = S.filterStatus, list = [];
    for (const o of S.objects.values()) {
      if (st !== 'all' && o.status !== st) continue;
      if (q && !o.id.toLowerCase().includes(q) && !(o.class || '?').toLowerCase().includes(q)) continue;
      list.push(o);
    }
    const cmp = CMP[S.sort.key] || CMP.id, dir = S.sort.dir;
    return list.sort((a, b) => dir * (cmp(a, b) || (a.id < b.id ? -1 : a.id > b.id ? 1 : 0)));
  }
  function renderTable() {
    const list = visibleObjects();
    const trs = list.map((o) => {
      let row = rows.get(o.id);
      if (!row) rows.set(o.id, (row = makeRow(o.id)));
      fillRow(row, o);
      row.tr.classList.toggle('selected', o.id === S.selected);
      return row.tr;
    });
    for (const id of rows.keys()) if (!S.objects.has(id)) rows.delete(id);
    // Minimal DOM moves: drop rows no longer shown, then insert/move only the misplaced ones.
    const keep = new Set(trs), kids = tbody.children;
    for (const tr of [...kids]) if (!keep.has(tr)) tr.remove();
    for (let i = 0; i < trs.length; i++) if (kids[i] !== trs[i]) tbody.insertBefore(trs[i], kids[i] || null);
    const empty = $('table-empty');
    if (empty.hidden !== list.length > 0) empty.hidden = list.length > 0;
    setText(empty, S.objects.size ? 'No object matches the filter.' : 'No objects yet.');
    setText('shown-count', list.length === S.objects.size ? list.length : `${list.length} of ${S.objects.size}`);
  }
  function renderCounts() {
    const n = { resolved: 0, ambiguous: 0, tentative: 0 };
    for (const o of S.objects.values()) if (o.status in n) n[o.status]++;
    setText('count-objects', S.objects.size);
    for (const k of Object.keys(n)) setText(`count-${k}`, n[k]);
    setText('event-count', S.events);
  }
  let detailDirty = false;
  const scheduleUi = throttle(() => {
    renderTable();
    renderCounts();
    if (detailDirty) { detailDirty = false; renderDetails(); }
  }, 250);

  tbody.addEventListener('click', (e) => {
    const tr = e.target.closest('tr.object-row');
    if (tr) select(tr.dataset.id, { reveal: true });
  });
  const headers = [...document.querySelectorAll('#objects-table th[data-key]')];
  function updateSortHeaders() {
    for (const th of headers) {
      const on = th.dataset.key === S.sort.key;
      th.classList.toggle('sort-asc', on && S.sort.dir > 0);
      th.classList.toggle('sort-desc', on && S.sort.dir < 0);
      th.setAttribute('aria-sort', on ? (S.sort.dir > 0 ? 'ascending' : 'descending') : 'none');
    }
  }
  for (const th of headers) {
    th.addEventListener('click', () => {
      const k = th.dataset.key;
      if (S.sort.key === k) S.sort.dir = -S.sort.dir;
      else S.sort = { key: k, dir: k === 'id' || k === 'class' ? 1 : -1 };   // numbers: highest first
      updateSortHeaders();
      scheduleUi();
    });
  }
  $('filter-text').addEventListener('input', (e) => { S.filterText = e.target.value.trim().toLowerCase(); scheduleUi(); });
  $('filter-status').addEventListener('change', (e) => { S.filterStatus = e.target.value; scheduleUi(); });

  // ------------------------------------------------------------------ selection & details
  let detailAbort = null;
  function select(id, opts = {}) {
    if (id !== S.selected) { S.detail = null; S.detailState = ''; }
    const fetchIt = id && id !== S.selected;
    S.selected = id || null;
    if (fetchIt) fetchDetail();
    renderDetails();
    for (const row of rows.values()) row.tr.classList.toggle('selected', row.tr.dataset.id === S.selected);
    const o = id && S.objects.get(id);
    if (o && opts.reveal && isPt(o.position)) {   // pan to the object when it is off-screen
      const x = sx(o.position[0]), y = sy(o.position[1]);
      if (x < 30 || y < 30 || x > cssW - 30 || y > cssH - 30) { [S.view.cx, S.view.cy] = o.position; S.userMoved = true; }
    }
    const row = o && opts.scroll && rows.get(id);
    if (row && row.tr.isConnected) row.tr.scrollIntoView({ block: 'nearest' });
    requestDraw();
  }
  async function fetchDetail() {
    const id = S.selected;
    if (!id) return;
    if (detailAbort) detailAbort.abort();
    const ac = (detailAbort = new AbortController());
    if (!S.detail) { S.detailState = 'loading…'; renderDetails(); }
    try {
      const d = await getJSON(`/api/v1/objects/${encodeURIComponent(id)}`, { signal: ac.signal });
      if (S.selected !== id) return;
      S.detail = d; S.detailState = '';
    } catch (e) {
      if (ac.signal.aborted || S.selected !== id) return;
      S.detailState = e.status === 404 ? '(object not found)' : `(unavailable: ${errText(e)})`;
    }
    renderDetails();
  }
  const scheduleDetailFetch = throttle(fetchDetail, 1500);

  function renderDetails() {
    const id = S.selected, o = (id && (S.objects.get(id) || S.detail)) || null;
    $('btn-close').hidden = !id;
    $('details-body').hidden = !o;
    $('details-empty').hidden = !!o;
    setText('details-empty', id ? `${id} is no longer in the map (merged or deleted).`
      : 'Select an object on the map or in the table.');
    if (!o) return;
    $('det-swatch').replaceWith(Object.assign(swatch(o.class), { id: 'det-swatch' }));
    setText('det-class', o.class || 'unresolved');
    $('det-status').className = `badge badge-${o.status}`;
    setText('det-status', o.status);

    const dl = $('det-fields'), kv = (k, v, cls) => dl.append(el('dt', null, k), el('dd', cls, v));
    const p = Array.isArray(o.position) ? o.position : [], C = Array.isArray(o.position_covariance) ? o.position_covariance : [];
    const sd = [0, 1, 2].map((i) => (C[i] && fin(C[i][i]) ? (Math.sqrt(Math.max(C[i][i], 0)) * 100).toFixed(1) : '—'));
    dl.replaceChildren();
    kv('id', o.id, 'mono');
    kv('confidence', f2(o.confidence));
    kv('position', `${f2(p[0])}, ${f2(p[1])}, ${f2(p[2])} m`);
    kv('± (1σ)', `${sd.join(', ')} cm`);
    kv('size', Array.isArray(o.size) ? `${o.size.map(f2).join(' × ')} m` : '—');
    kv('observations', o.observations ?? 0);
    kv('robots', nRobots(o) ? o.robots.join(', ') : '—', 'mono');
    kv('first seen', fmtSeen(o.first_seen_ns));
    kv('last seen', fmtSeen(o.last_seen_ns));

    const bars = $('det-candidates'), cands = Array.isArray(o.candidates) ? o.candidates.slice(0, 5) : [];
    bars.replaceChildren(...(cands.length ? [] : [el('div', 'muted', 'no candidates')]));
    for (const k of cands) {
      const name = el('span', 'bar-name'), track = el('div', 'bar-track'), fill = el('div', 'bar-fill'), row = el('div', 'bar-row');
      name.append(swatch(k.class), el('span', null, k.class));
      fill.style.width = `${clamp((k.probability || 0) * 100, 0, 100)}%`;
      fill.style.background = rgb(k.class === 'black_chair' ? [110, 110, 110] : classRgb(k.class));
      track.append(fill);
      row.append(name, track, el('span', 'r num', f2(k.probability)));
      bars.append(row);
    }

    setText('det-obs-state', S.detailState);
    const body = $('det-observations');
    const recent = S.detail && S.detail.id === o.id && Array.isArray(S.detail.recent_observations) ? S.detail.recent_observations : [];
    body.replaceChildren();
    for (const ob of recent.slice(-8).reverse()) {   // oldest first on the wire: newest first here
      const tr = el('tr'), cand = el('td');
      tr.title = `${ob.classifier || ''} ${ob.model_id || ''} · ${ob.point_count ?? '?'} points`;
      for (const k of (Array.isArray(ob.candidates) ? ob.candidates : []).slice(0, 3)) {
        const s = el('span', 'cand');
        s.append(el('b', null, k.class), el('span', 'sc', f2(k.score)));
        cand.append(s);
      }
      tr.append(el('td', 'mono', ob.robot_id), el('td', 'r', ob.frame_seq), el('td', null, fmtClock(ob.stamp_ns)), cand);
      body.append(tr);
    }
    if (!recent.length) body.appendChild(el('tr')).append(Object.assign(el('td', 'muted', S.detailState ? '' : 'none'), { colSpan: 4 }));
  }
  $('btn-close').addEventListener('click', () => select(null));
  setInterval(() => { if (S.selected) { detailDirty = true; scheduleUi(); } }, 1000);   // keeps "… ago" fresh

  // ------------------------------------------------------------------ data: objects
  const changed = () => { requestDraw(true); scheduleUi(); };
  function upsert(o) {
    o._t = performance.now();
    S.objects.set(o.id, o);
    if (o.id === S.selected) { detailDirty = true; scheduleDetailFetch(); }
    if (o.id === S.hover && lastPointer && !tooltip.hidden) showTooltip(o, ...lastPointer);
    changed();
  }
  function removeObject(id) {
    S.removedAt.set(id, performance.now());
    if (!S.objects.delete(id)) return;
    if (id === S.hover) setHover(null);
    if (id === S.selected) detailDirty = true;
    changed();
  }
  /** Replaces the map with a fetched list, keeping what events changed after the request left. */
  function applyList(list, started) {
    const next = new Map();
    for (const o of list) {
      if (!o || typeof o.id !== 'string') continue;
      const mine = S.objects.get(o.id);
      if (mine && mine._t > started) next.set(o.id, mine);
      else if (!((S.removedAt.get(o.id) || 0) > started)) next.set(o.id, Object.assign(o, { _t: 0 }));
    }
    for (const [id, mine] of S.objects) if (!next.has(id) && mine._t > started) next.set(id, mine);
    S.objects = next; S.removedAt.clear();
    if (!S.userMoved && !S.floor) fitView();
    if (S.selected) detailDirty = true;
    changed();
  }
  let objLoading = false, objAgain = false, objFails = 0;
  async function loadObjects() {
    if (objLoading) { objAgain = true; return; }   // coalesce bursts of `lagged` events and reconnects
    objLoading = true;
    const started = performance.now();
    try {
      const j = await getJSON('/api/v1/objects');
      applyList(Array.isArray(j.objects) ? j.objects : [], started);
      objFails = 0; setNotice('objects', null);
    } catch (e) {
      const ms = backoff(objFails++);
      retryNotice('objects', 'objects', e, ms);
      setTimeout(loadObjects, ms);
      objAgain = false;
    }
    objLoading = false;
    if (objAgain) { objAgain = false; loadObjects(); }
  }

  // ------------------------------------------------------------------ data: event stream
  let esFails = 0;
  const countEvent = () => { S.events++; scheduleUi(); };
  function openStream() {
    if (typeof EventSource === 'undefined') { setConn('unsupported'); return; }
    const es = new EventSource('/api/v1/events');
    es.onopen = () => { esFails = 0; setConn('live'); loadObjects(); };   // resync: events may have been missed
    es.addEventListener('object', (e) => {
      countEvent();
      let o = null;
      try { o = JSON.parse(e.data); } catch (_) { return; }
      if (o && typeof o.id === 'string') upsert(o);
    });
    es.addEventListener('removed', (e) => {
      countEvent();
      let id;
      try { id = JSON.parse(e.data); } catch (_) { id = String(e.data).trim(); }
      if (id && typeof id === 'object') id = id.id;   // {"id": "..."} as well as a bare "..."
      if (typeof id === 'string' && id) removeObject(id);
    });
    es.addEventListener('lagged', () => { countEvent(); loadObjects(); });
    es.onerror = () => {
      setConn('reconnecting');
      if (es.readyState === EventSource.CLOSED) { es.close(); setTimeout(openStream, backoff(esFails++)); }   // browser gave up
    };
  }

  // ------------------------------------------------------------------ data: floor plan, robots, health
  let floorFails = 0;
  async function loadFloor() {
    try {
      S.floor = await getJSON('/api/v1/floorplan');
      setNotice('floorplan', null);
      if (!S.userMoved) fitView();
      requestDraw();
    } catch (e) {
      const ms = backoff(floorFails++);
      retryNotice('floorplan', 'floor plan', e, ms);
      setTimeout(loadFloor, ms);
    }
  }

  let robotFails = 0;
  async function pollRobots() {
    try {
      const j = await getJSON('/api/v1/robots');
      S.robots = (Array.isArray(j.robots) ? j.robots : []).filter((r) => r && typeof r.robot_id === 'string')
        .sort((a, b) => (a.robot_id < b.robot_id ? -1 : 1));
      for (const r of S.robots) {   // trails: last 300 positions, a new point once moved >= 2 cm
        const p = r.pose && r.pose.position;
        if (!isPt(p)) continue;
        if (!S.trails.has(r.robot_id)) S.trails.set(r.robot_id, []);
        const t = S.trails.get(r.robot_id), last = t[t.length - 1];
        if (!last || Math.hypot(p[0] - last[0], p[1] - last[1]) >= 0.02) t.push([p[0], p[1]]);
        if (t.length > 300) t.splice(0, t.length - 300);
      }
      renderRobots(); requestDraw();
      robotFails = 0; setNotice('robots', null);
    } catch (e) { robotFails++; setNotice('robots', `robots: ${errText(e)}`); }
    setTimeout(pollRobots, robotFails ? backoff(robotFails) : 1000);
  }
  function renderRobots() {
    setText('robots-online', S.robots.filter((r) => r.online).length);
    setText('robots-total', S.robots.length);
    $('robot-list').replaceChildren(...S.robots.slice(0, 8).map((r) => {
      const it = el('div', `robot-item${r.online ? '' : ' offline'}`), dot = el('span', 'dot'), st = r.status || {};
      dot.style.background = r.online ? robotColor(r.robot_id) : OFFLINE;
      const info = [r.online ? 'online' : 'offline', fin(st.frame_rate_hz) ? `${st.frame_rate_hz.toFixed(1)} Hz` : '',
        `${r.observations ?? 0} obs`, st.frames_dropped > 0 ? `${st.frames_dropped} dropped` : ''];
      it.append(dot, el('span', 'rid', r.robot_id), el('span', 'muted', info.filter(Boolean).join(' · ')));
      return it;
    }));
  }

  let healthFails = 0;
  async function pollHealth() {
    try {
      const h = await getJSON('/api/v1/health', { anyStatus: true });   // 503 with a JSON body while starting
      const status = typeof h.status === 'string' ? h.status : 'unknown';
      setText('health-text', fin(h.objects) ? `${status} · ${h.objects} obj` : status);
      $('health-text').parentElement.title = `Server health: ${status}${fin(h.uptime_s) ? ` · up ${Math.round(h.uptime_s)} s` : ''}`;
      setDot('health-dot', status === 'ok' ? 'dot-ok' : 'dot-warn');
      healthFails = 0;
    } catch (e) { healthFails++; setText('health-text', 'unreachable'); setDot('health-dot', 'dot-bad'); }
    setTimeout(pollHealth, healthFails ? backoff(healthFails) : 3000);
  }

  // ------------------------------------------------------------------ start
  /** The class list and colours; the legend lists them in the server's order. */
  async function loadClasses() {
    let names = [];
    try {
      const body = await getJSON('/api/v1/classes');
      for (const c of body.classes || []) {
        const m = /^#([0-9a-f]{2})([0-9a-f]{2})([0-9a-f]{2})$/i.exec(c.colour || '');
        if (!m || typeof c.name !== 'string') continue;
        CLASS_RGB[c.name] = [1, 2, 3].map((i) => parseInt(m[i], 16));
        names.push(c.name);
      }
    } catch (e) { names = []; }
    const legend = $('legend-classes');
    legend.textContent = '';
    for (const c of [...names, null]) {
      const s = el('span');
      s.append(swatch(c), el('span', c ? null : 'muted', c || 'unresolved'));
      legend.append(s);
    }
    changed();
  }
  if (wrap.clientWidth < 1000) $('legend').open = false;   // keep small maps uncluttered
  new ResizeObserver(resize).observe(wrap);
  window.addEventListener('resize', resize);
  const watchDpr = () => matchMedia(`(resolution: ${window.devicePixelRatio}dppx)`)
    .addEventListener('change', () => { resize(); watchDpr(); }, { once: true });   // moved to another screen
  watchDpr();
  updateSortHeaders();
  resize();
  setConn('connecting');
  renderTable(); renderCounts(); renderDetails();
  loadClasses(); loadFloor(); loadObjects(); pollRobots(); pollHealth(); openStream();
})();
