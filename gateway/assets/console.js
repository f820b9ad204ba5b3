// firefield operator console: one WebSocket per robot, everything drawn client side.
// Contract: /work/main/gateway/PROTOCOL.md. No build step, no dependencies.
'use strict';
(() => {
  const $ = (id) => document.getElementById(id);
  const TOKEN_KEY = 'firefield.token';
  const HEAT_MIN_W = 50;             // below this a cell shows no heat tint
  const FIRE_ADD_W = 50000;          // shift+click fire power
  const REPLY_TIMEOUT_MS = 15000;
  const DEFAULT_GEOM = { width: 200, height: 200, resolution_m: 0.1, origin_x_m: -10, origin_y_m: -10 };
  const TERMINAL = new Set(['reached', 'cancelled', 'canceled', 'aborted', 'failed', 'no_path']);

  const fin = (v) => typeof v === 'number' && Number.isFinite(v);
  const isObj = (v) => v !== null && typeof v === 'object' && !Array.isArray(v);
  const setText = (id, t) => { const e = $(id); if (e && e.textContent !== t) e.textContent = t; };

  // ---------------------------------------------------------------- token
  let token = null;
  try {
    const h = location.hash.replace(/^#/, '');
    if (h) {
      const p = new URLSearchParams(h);
      if (p.has('token')) {
        const t = p.get('token');
        p.delete('token');
        const rest = p.toString();
        history.replaceState(null, '', location.pathname + location.search + (rest ? '#' + rest : ''));
        if (t) { token = t; try { sessionStorage.setItem(TOKEN_KEY, t); } catch (e) { /* private mode */ } }
      }
    }
    if (!token) token = sessionStorage.getItem(TOKEN_KEY) || null;
  } catch (e) { /* storage unavailable: run without */ }

  function apiFetch(path) {
    const headers = token ? { Authorization: 'Bearer ' + token } : {};
    return fetch(path, { headers, cache: 'no-store' });
  }

  // ---------------------------------------------------------------- state
  const emptyState = () => ({
    robot_id: null, services: null, pose: null, goal: null, path: null,
    status: null, fires: null, config: null, grid: null,
  });
  let state = emptyState();
  let ws = null;
  let robotId = new URLSearchParams(location.search).get('robot') || null;
  let role = null;
  // Decoded grid: {meta, occ: Uint8Array, heat: Float32Array|null, heatMax, stamp, canvas}
  let grid = null;
  // The whole fleet, from the stream's `fleet` messages: {robots: [...], fires: [...]}.
  let fleet = null;
  let pickerIds = [];                // robot ids the picker lists, in the gateway's order
  let pendingGoal = null;            // {x_m, y_m, request_id, goal_id|null}: shown before the server's goal
  const cancelledGoals = new Set();  // goal ids cancelled from here: not drawn any more
  const pending = new Map();         // request_id -> {kind, timer, ...}
  const sessionTag = Math.random().toString(36).slice(2, 7) + Date.now().toString(36).slice(-4);
  let reqSeq = 0;
  let note = '';                     // connection / discovery note (top bar and banner)

  const canvas = $('map');
  const ctx = canvas.getContext('2d');

  // ---------------------------------------------------------------- colours
  // Inferno-like ramp (dark purple → red → orange → yellow), interpolated into a 256-entry LUT.
  const RAMP = [[0, 0, 4], [40, 11, 84], [101, 21, 110], [159, 42, 99],
    [212, 72, 66], [245, 125, 21], [250, 193, 39], [252, 255, 164]];
  const LUT = new Uint8Array(256 * 3);
  for (let i = 0; i < 256; i++) {
    const t = (i / 255) * (RAMP.length - 1);
    const k = Math.min(RAMP.length - 2, Math.floor(t));
    const f = t - k;
    for (let c = 0; c < 3; c++) LUT[i * 3 + c] = Math.round(RAMP[k][c] + (RAMP[k + 1][c] - RAMP[k][c]) * f);
  }
  const lutCss = (t) => {
    const k = Math.round(Math.max(0, Math.min(1, t)) * 255) * 3;
    return `rgb(${LUT[k]},${LUT[k + 1]},${LUT[k + 2]})`;
  };

  function qDanger() {
    const f = state.fires;
    return isObj(f) && fin(f.q_danger_w_m2) && f.q_danger_w_m2 > 0 ? f.q_danger_w_m2 : null;
  }
  // Colour scale top: max(q_danger, grid's max flux); 2.5 kW/m² if nothing is known yet.
  function heatScaleMax() {
    const m = Math.max(qDanger() || 0, grid && fin(grid.heatMax) ? grid.heatMax : 0);
    return m > 0 ? m : 2500;
  }
  // Flux → ramp position 0..1. Piecewise linear with q_danger pinned at 70 % of the ramp (orange),
  // so the limit keeps its colour even when the peak near a fire is many times q_danger.
  const DANGER_T = 0.7;
  function heatScale() {
    const qmax = heatScaleMax(), qd = qDanger();
    const split = qd && qmax > qd * 1.05;
    return (q) => {
      if (!(q > 0)) return 0;
      if (!split) return Math.min(1, q / qmax);
      return q <= qd ? DANGER_T * q / qd : Math.min(1, DANGER_T + (1 - DANGER_T) * (q - qd) / (qmax - qd));
    };
  }

  const fmtKw = (w) => {
    const k = w / 1000;
    if (k === 0) return '0';
    if (Math.abs(k) >= 10) return k.toFixed(0);
    if (Math.abs(k) >= 1) return k.toFixed(1).replace(/\.0$/, '');
    return k.toFixed(2).replace(/0$/, '');
  };
  const fmtPower = (w) => (fin(w) ? (w >= 100000 ? (w / 1000).toFixed(0) : (w / 1000).toFixed(1)) : '?');

  // ---------------------------------------------------------------- grid decoding
  function b64bytes(s) {
    const bin = atob(s);
    const out = new Uint8Array(bin.length);
    for (let i = 0; i < bin.length; i++) out[i] = bin.charCodeAt(i);
    return out;
  }

  function validGeom(g) {
    return isObj(g) && fin(g.width) && g.width > 0 && fin(g.height) && g.height > 0 &&
      fin(g.resolution_m) && g.resolution_m > 0 && fin(g.origin_x_m) && fin(g.origin_y_m);
  }

  function onGrid(g, raw) {
    if (!validGeom(g) || typeof g.occupancy_b64 !== 'string') return;
    const w = g.width | 0, h = g.height | 0, n = w * h;
    const occ = b64bytes(g.occupancy_b64);
    if (occ.length < n) return;
    let heat = null;
    let heatMax = fin(g.heat_flux_max_w_m2) ? g.heat_flux_max_w_m2 : null;
    if (typeof g.heat_flux_b64 === 'string') {
      const b = b64bytes(g.heat_flux_b64);
      if (b.length >= n * 4) {
        const dv = new DataView(b.buffer, b.byteOffset, b.byteLength);
        heat = new Float32Array(n);
        let m = 0;
        for (let i = 0; i < n; i++) {
          const q = dv.getFloat32(i * 4, true);
          heat[i] = q;
          if (q > m && q < Infinity) m = q;
        }
        if (heatMax === null) heatMax = m;
      }
    }
    // stamp_ns (~1.7e18) exceeds 2^53: take its digits from the raw frame so gridStamp is exact.
    const mm = /"stamp_ns"\s*:\s*(-?\d+)\s*[,}]/.exec(raw);
    const stamp = mm ? mm[1] : (g.stamp_ns == null ? '' : String(g.stamp_ns));
    const meta = {
      width: w, height: h, resolution_m: g.resolution_m,
      origin_x_m: g.origin_x_m, origin_y_m: g.origin_y_m, stamp_ns: g.stamp_ns,
    };
    const prev = grid;
    grid = { meta, occ, heat, heatMax, stamp, canvas: prev && prev.canvas };
    state.grid = Object.assign({}, isObj(state.grid) ? state.grid : {}, meta,
      { heat_flux_max_w_m2: heatMax, age_s: 0 });
    renderGridImage();
  }

  // A window of changed cells of both layers, on the grid held (the one stamped base_stamp_ns;
  // one connection sends every grid in order, so any other base is ignored: it cannot be ours).
  function onGridUpdate(u, raw) {
    if (!grid || !isObj(u)) return;
    const mb = /"base_stamp_ns"\s*:\s*(\d+)\s*[,}]/.exec(raw);
    const ms = /"stamp_ns"\s*:\s*(\d+)\s*[,}]/.exec(raw);
    if (!mb || !ms || mb[1] !== grid.stamp) return;
    const { width: w, height: h } = grid.meta;
    const c0 = u.col, r0 = u.row, ww = u.window_width, wh = u.window_height;
    const whole = (x) => Number.isInteger(x) && x >= 0;
    if (![c0, r0, ww, wh].every(whole) || c0 + ww > w || r0 + wh > h) return;
    const n = ww * wh;
    if (n > 0) {
      if (typeof u.occupancy_b64 !== 'string') return;
      const occ = b64bytes(u.occupancy_b64);
      if (occ.length < n) return;
      let heat = null;
      if (grid.heat) {
        if (typeof u.heat_flux_b64 !== 'string') return;
        const b = b64bytes(u.heat_flux_b64);
        if (b.length < n * 4) return;
        heat = new DataView(b.buffer, b.byteOffset, b.byteLength);
      }
      for (let r = 0; r < wh; r++) {
        const dst = (r0 + r) * w + c0;
        grid.occ.set(occ.subarray(r * ww, (r + 1) * ww), dst);
        if (!heat) continue;
        for (let c = 0; c < ww; c++) grid.heat[dst + c] = heat.getFloat32((r * ww + c) * 4, true);
      }
    }
    if (fin(u.heat_flux_max_w_m2)) grid.heatMax = u.heat_flux_max_w_m2;
    grid.stamp = ms[1];
    grid.meta = Object.assign({}, grid.meta, { stamp_ns: u.stamp_ns });
    state.grid = Object.assign({}, isObj(state.grid) ? state.grid : {}, grid.meta,
      { heat_flux_max_w_m2: grid.heatMax, age_s: 0 });
    renderGridImage();
  }

  // Paint the grid at one pixel per cell into the offscreen canvas. Row 0 is the lowest y,
  // so it goes to the bottom image row (map y up = screen up).
  function renderGridImage() {
    if (!grid) return;
    const { width: w, height: h } = grid.meta;
    if (!grid.canvas || grid.canvas.width !== w || grid.canvas.height !== h) {
      grid.canvas = document.createElement('canvas');
      grid.canvas.width = w;
      grid.canvas.height = h;
    }
    const gctx = grid.canvas.getContext('2d');
    const img = gctx.createImageData(w, h);
    const d = img.data;
    const occ = grid.occ, heat = grid.heat;
    const tOf = heatScale();
    for (let r = 0; r < h; r++) {
      const src = r * w, dst = (h - 1 - r) * w;
      for (let c = 0; c < w; c++) {
        const i = src + c, o = (dst + c) * 4;
        const v = occ[i];
        let R, G, B;
        if (v === 255) { R = 74; G = 86; B = 110; }            // unknown: blue-grey
        else { R = G = B = 240 - v * (240 / 254); }           // free 240 → lethal 0
        if (heat) {
          const q = heat[i];
          if (q > HEAT_MIN_W) {
            const t = tOf(q);
            const k = Math.round(t * 255) * 3;
            const a = Math.min(0.92, 0.1 + 0.9 * Math.sqrt(t)); // more flux, more opaque
            R += (LUT[k] - R) * a; G += (LUT[k + 1] - G) * a; B += (LUT[k + 2] - B) * a;
          }
        }
        d[o] = R; d[o + 1] = G; d[o + 2] = B; d[o + 3] = 255;  // clamped array rounds
      }
    }
    gctx.putImageData(img, 0, 0);
  }

  // ---------------------------------------------------------------- view transform
  // The whole grid is fitted, centred, into the canvas with square cells. All coordinates here
  // are CSS pixels relative to the canvas's top-left corner.
  function currentView() {
    const g = grid ? grid.meta : (validGeom(state.grid) ? state.grid : DEFAULT_GEOM);
    const W = canvas.clientWidth || 1, H = canvas.clientHeight || 1;
    const wm = g.width * g.resolution_m, hm = g.height * g.resolution_m;
    const pad = 14;
    const s = Math.max(1e-9, Math.min((W - 2 * pad) / wm, (H - 2 * pad) / hm));
    return { g, W, H, wm, hm, s, ox: (W - wm * s) / 2, oy: (H - hm * s) / 2 };
  }
  function worldToClient(x, y, v = currentView()) {
    return { x: v.ox + (x - v.g.origin_x_m) * v.s, y: v.oy + (v.hm - (y - v.g.origin_y_m)) * v.s };
  }
  function clientToWorld(x, y, v = currentView()) {
    return { x_m: v.g.origin_x_m + (x - v.ox) / v.s, y_m: v.g.origin_y_m + v.hm - (y - v.oy) / v.s };
  }

  // ---------------------------------------------------------------- drawing
  let redrawQueued = false;
  function scheduleRedraw() {
    if (redrawQueued) return;
    redrawQueued = true;
    requestAnimationFrame(draw);
    setTimeout(draw, 250);  // rAF does not run in background tabs; keep the hooks current anyway
  }

  function outlinedText(text, x, y) {
    ctx.lineWidth = 3;
    ctx.strokeStyle = 'rgba(0,0,0,0.85)';
    ctx.strokeText(text, x, y);
    ctx.fillStyle = '#fff';
    ctx.fillText(text, x, y);
  }

  function draw() {
    if (!redrawQueued) return;
    redrawQueued = false;
    const dpr = window.devicePixelRatio || 1;
    const v = currentView();
    const bw = Math.max(1, Math.round(v.W * dpr)), bh = Math.max(1, Math.round(v.H * dpr));
    if (canvas.width !== bw) canvas.width = bw;
    if (canvas.height !== bh) canvas.height = bh;
    ctx.setTransform(dpr, 0, 0, dpr, 0, 0);
    ctx.clearRect(0, 0, v.W, v.H);
    ctx.imageSmoothingEnabled = false;

    if (grid && grid.canvas) {
      ctx.drawImage(grid.canvas, v.ox, v.oy, v.wm * v.s, v.hm * v.s);
    } else {
      ctx.fillStyle = '#141b25';
      ctx.fillRect(v.ox, v.oy, v.wm * v.s, v.hm * v.s);
    }
    ctx.strokeStyle = '#3a4a60';
    ctx.lineWidth = 1;
    ctx.strokeRect(v.ox - 0.5, v.oy - 0.5, v.wm * v.s + 1, v.hm * v.s + 1);

    drawFires(v);
    const fleetFiresDrawn = drawFleetFires(v);
    const pathPoints = drawPath(v);
    drawGoals(v);
    const othersDrawn = drawOthers(v);
    const robotDrawn = drawRobot(v);
    drawScaleBar(v);
    if (!ws || ws.readyState !== WebSocket.OPEN) {   // stale picture while disconnected
      ctx.fillStyle = 'rgba(6,8,11,0.45)';
      ctx.fillRect(0, 0, v.W, v.H);
    }

    // test hooks (contract)
    canvas.dataset.pathPoints = String(pathPoints);
    canvas.dataset.gridStamp = grid && grid.canvas ? grid.stamp : '';
    canvas.dataset.robotDrawn = robotDrawn ? '1' : '0';
    canvas.dataset.othersDrawn = String(othersDrawn);
    canvas.dataset.fleetFiresDrawn = String(fleetFiresDrawn);
    drawLegend();
  }

  function drawFires(v) {
    const f = state.fires;
    const list = isObj(f) && Array.isArray(f.fires) ? f.fires : [];
    ctx.font = 'bold 12px system-ui, sans-serif';
    ctx.textAlign = 'left';
    ctx.textBaseline = 'middle';
    for (const fire of list) {
      if (!isObj(fire) || !fin(fire.x_m) || !fin(fire.y_m)) continue;
      const p = worldToClient(fire.x_m, fire.y_m, v);
      const op = fire.source === 'operator';
      if (fin(fire.safe_distance_m) && fire.safe_distance_m > 0) {
        const rr = fire.safe_distance_m * v.s;
        ctx.setLineDash([6, 5]);
        ctx.beginPath(); ctx.arc(p.x, p.y, rr, 0, 2 * Math.PI);
        ctx.lineWidth = 3.5; ctx.strokeStyle = 'rgba(0,0,0,0.8)'; ctx.stroke();
        ctx.lineWidth = 1.6; ctx.strokeStyle = op ? '#8fd3ff' : '#ffe14d'; ctx.stroke();
        ctx.setLineDash([]);
      }
      const r = Math.max(3, (fin(fire.radius_m) ? fire.radius_m : 0) * v.s);
      ctx.beginPath(); ctx.arc(p.x, p.y, r, 0, 2 * Math.PI);
      ctx.fillStyle = op ? 'rgba(255,90,40,0.75)' : 'rgba(255,50,20,0.9)';
      ctx.fill();
      ctx.lineWidth = 1.5; ctx.strokeStyle = op ? '#4db8ff' : '#fff'; ctx.stroke();
      outlinedText(`fire ${fire.id == null ? '?' : fire.id} · ${fmtPower(fire.power_w)} kW`, p.x + r + 5, p.y);
    }
  }

  // The other robots of the fleet, each at its pose: a cyan arrow with its id.
  function otherRobots() {
    const list = isObj(fleet) && Array.isArray(fleet.robots) ? fleet.robots : [];
    return list.filter((r) => isObj(r) && typeof r.robot_id === 'string' && r.robot_id !== robotId);
  }

  function drawOthers(v) {
    let n = 0;
    const L = Math.max(8, Math.min(26, 0.28 * v.s));
    ctx.font = 'bold 12px system-ui, sans-serif';
    ctx.textAlign = 'left';
    ctx.textBaseline = 'middle';
    for (const r of otherRobots()) {
      const p = r.pose;
      if (!isObj(p) || !fin(p.x_m) || !fin(p.y_m)) continue;
      const c = worldToClient(p.x_m, p.y_m, v);
      ctx.save();
      ctx.translate(c.x, c.y);
      ctx.rotate(-(fin(p.yaw_rad) ? p.yaw_rad : 0));
      ctx.beginPath();
      ctx.moveTo(L, 0); ctx.lineTo(-0.7 * L, 0.6 * L); ctx.lineTo(-0.7 * L, -0.6 * L);
      ctx.closePath();
      ctx.lineJoin = 'round';
      ctx.lineWidth = 3.5; ctx.strokeStyle = '#000'; ctx.stroke();
      ctx.fillStyle = '#35e0ff'; ctx.fill();
      ctx.lineWidth = 1.2; ctx.strokeStyle = '#fff'; ctx.stroke();
      ctx.restore();
      const st = typeof r.state === 'string' && r.state ? ` · ${r.state}` : '';
      outlinedText(`${r.robot_id}${st}`, c.x + L + 4, c.y);
      n++;
    }
    return n;
  }

  // A fleet fire the selected robot's own fire map already holds is drawn as its own fire: the
  // fleet map says which robots hold each fire (seen_by), and whose estimate it is (robot_id,
  // fire_id: that robot's id of it).
  function fleetOnlyFires() {
    const list = isObj(fleet) && Array.isArray(fleet.fires) ? fleet.fires : [];
    const own = isObj(state.fires) && Array.isArray(state.fires.fires) ? state.fires.fires : [];
    const ownIds = new Set(own.filter(isObj).map((f) => f.id));
    return list.filter((f) => {
      if (!isObj(f)) return false;
      const seenBy = Array.isArray(f.seen_by) ? f.seen_by : [];
      const listed = seenBy.includes(robotId) || (f.robot_id === robotId && ownIds.has(f.fire_id));
      return !listed;
    });
  }

  function drawFleetFires(v) {
    let n = 0;
    ctx.font = '12px system-ui, sans-serif';
    ctx.textAlign = 'left';
    ctx.textBaseline = 'middle';
    for (const fire of fleetOnlyFires()) {
      if (!fin(fire.x_m) || !fin(fire.y_m)) continue;
      const p = worldToClient(fire.x_m, fire.y_m, v);
      const r = Math.max(5, (fin(fire.radius_m) ? fire.radius_m : 0) * v.s);
      ctx.setLineDash([4, 3]);
      ctx.beginPath(); ctx.arc(p.x, p.y, r, 0, 2 * Math.PI);
      ctx.fillStyle = 'rgba(255,154,61,0.25)';
      ctx.fill();
      ctx.lineWidth = 3.5; ctx.strokeStyle = 'rgba(0,0,0,0.8)'; ctx.stroke();
      ctx.lineWidth = 1.8; ctx.strokeStyle = '#ff9a3d'; ctx.stroke();
      ctx.setLineDash([]);
      const by = typeof fire.robot_id === 'string' ? fire.robot_id : '?';
      outlinedText(`fleet fire ${fire.id ?? '?'} · ${fmtPower(fire.power_w)} kW · seen by ${by}`, p.x + r + 5, p.y);
      n++;
    }
    return n;
  }

  function drawPath(v) {
    const p = state.path;
    if (!isObj(p) || !Array.isArray(p.poses) || p.poses.length === 0) return 0;
    const pts = [];
    for (const q of p.poses) {
      if (Array.isArray(q) && fin(q[0]) && fin(q[1])) pts.push(worldToClient(q[0], q[1], v));
    }
    if (!pts.length) return 0;
    ctx.lineJoin = 'round'; ctx.lineCap = 'round';
    ctx.beginPath();
    ctx.moveTo(pts[0].x, pts[0].y);
    for (let i = 1; i < pts.length; i++) ctx.lineTo(pts[i].x, pts[i].y);
    if (pts.length === 1) ctx.lineTo(pts[0].x + 0.01, pts[0].y);
    ctx.lineWidth = 6; ctx.strokeStyle = 'rgba(0,0,0,0.75)'; ctx.stroke();
    ctx.lineWidth = 3; ctx.strokeStyle = '#19c2ff'; ctx.stroke();
    return pts.length;
  }

  function drawFlag(p, colour, dashed) {
    const c = 7;
    ctx.setLineDash(dashed ? [3, 3] : []);
    ctx.lineCap = 'round';
    for (const [w, col] of [[5, 'rgba(0,0,0,0.85)'], [2.2, colour]]) {
      ctx.lineWidth = w; ctx.strokeStyle = col;
      ctx.beginPath();
      ctx.moveTo(p.x - c, p.y - c); ctx.lineTo(p.x + c, p.y + c);
      ctx.moveTo(p.x + c, p.y - c); ctx.lineTo(p.x - c, p.y + c);
      ctx.moveTo(p.x, p.y); ctx.lineTo(p.x, p.y - 26);
      ctx.stroke();
    }
    ctx.setLineDash([]);
    ctx.beginPath();
    ctx.moveTo(p.x, p.y - 26); ctx.lineTo(p.x + 15, p.y - 21); ctx.lineTo(p.x, p.y - 16); ctx.closePath();
    ctx.fillStyle = dashed ? 'rgba(255,255,255,0.35)' : colour;
    ctx.fill();
    ctx.lineWidth = 1.2; ctx.strokeStyle = dashed ? colour : '#000'; ctx.stroke();
  }

  function drawGoals(v) {
    const g = state.goal;
    if (isObj(g) && fin(g.x_m) && fin(g.y_m) && !cancelledGoals.has(g.goal_id)) {
      const st = state.status;
      const done = isObj(st) && st.goal_id === g.goal_id && TERMINAL.has(st.state);
      ctx.globalAlpha = done ? 0.45 : 1;
      drawFlag(worldToClient(g.x_m, g.y_m, v), '#3ddc84', false);
      ctx.globalAlpha = 1;
    }
    if (pendingGoal) drawFlag(worldToClient(pendingGoal.x_m, pendingGoal.y_m, v), '#ffc53d', true);
  }

  function drawRobot(v) {
    const p = state.pose;
    if (!isObj(p) || !fin(p.x_m) || !fin(p.y_m)) return false;
    const c = worldToClient(p.x_m, p.y_m, v);
    const yaw = fin(p.yaw_rad) ? p.yaw_rad : 0;
    const L = Math.max(11, Math.min(36, 0.35 * v.s));
    ctx.save();
    ctx.translate(c.x, c.y);
    ctx.rotate(-yaw);   // map yaw is counter-clockwise with y up; the screen's y points down
    ctx.beginPath();
    ctx.moveTo(L, 0); ctx.lineTo(-0.7 * L, 0.6 * L); ctx.lineTo(-0.35 * L, 0); ctx.lineTo(-0.7 * L, -0.6 * L);
    ctx.closePath();
    ctx.lineJoin = 'round';
    ctx.lineWidth = 4; ctx.strokeStyle = '#000'; ctx.stroke();
    ctx.fillStyle = '#ff2bd6'; ctx.fill();
    ctx.lineWidth = 1.5; ctx.strokeStyle = '#fff'; ctx.stroke();
    ctx.restore();
    return true;
  }

  function drawScaleBar(v) {
    // a "nice" length near 100 px
    const target = 100 / v.s;
    const pow = Math.pow(10, Math.floor(Math.log10(target)));
    const len = [1, 2, 5, 10].map((k) => k * pow).find((l) => l >= target * 0.7) || pow;
    const px = len * v.s, x = v.W - px - 16, y = v.H - 16;
    ctx.lineWidth = 4; ctx.strokeStyle = '#000';
    ctx.beginPath(); ctx.moveTo(x, y); ctx.lineTo(x + px, y); ctx.stroke();
    ctx.lineWidth = 2; ctx.strokeStyle = '#fff'; ctx.stroke();
    ctx.font = '11px system-ui, sans-serif';
    ctx.textAlign = 'center'; ctx.textBaseline = 'bottom';
    outlinedText(`${+len.toPrecision(3)} m`, x + px / 2, y - 4);
  }

  let legendKey = '';
  function drawLegend() {
    const c = $('legend');
    const W = c.clientWidth || 280, H = 44, dpr = window.devicePixelRatio || 1;
    const qmax = heatScaleMax(), qd = qDanger();
    const key = [W, dpr, qmax, qd].join('|');
    if (key === legendKey) return;
    legendKey = key;
    c.width = Math.round(W * dpr); c.height = Math.round(H * dpr);
    const g = c.getContext('2d');
    g.setTransform(dpr, 0, 0, dpr, 0, 0);
    const x0 = 10, x1 = W - 10, y0 = 4, bh = 14;
    const grad = g.createLinearGradient(x0, 0, x1, 0);
    for (let i = 0; i <= 16; i++) grad.addColorStop(i / 16, lutCss(i / 16));
    g.fillStyle = grad;
    g.fillRect(x0, y0, x1 - x0, bh);
    g.strokeStyle = '#56657a'; g.strokeRect(x0 - 0.5, y0 - 0.5, x1 - x0 + 1, bh + 1);
    // ticks: 0, q_danger, max, q_danger/2 in priority order, skipping ones too close to another
    const ticks = [], tOf = heatScale();
    for (const t of qd ? [0, qd, qmax, qd / 2] : [0, qmax, qmax / 2]) {
      const x = x0 + (x1 - x0) * tOf(t);
      if (ticks.every((o) => Math.abs(o.x - x) > 30)) ticks.push({ t, x });
    }
    g.font = '11px system-ui, sans-serif';
    g.textBaseline = 'top';
    for (const { t, x } of ticks) {
      const danger = qd && t === qd;
      g.strokeStyle = danger ? '#ff4d4f' : '#e9eef5';
      g.lineWidth = danger ? 2 : 1;
      g.beginPath(); g.moveTo(x, y0 - 2); g.lineTo(x, y0 + bh + 4); g.stroke();
      g.fillStyle = danger ? '#ff8a8c' : '#e9eef5';
      g.textAlign = x < x0 + 12 ? 'left' : x > x1 - 12 ? 'right' : 'center';
      g.fillText(fmtKw(t), x, y0 + bh + 6);
    }
  }

  // ---------------------------------------------------------------- panels
  function updateStatus() {
    const st = state.status;
    const s = isObj(st) && typeof st.state === 'string' && st.state !== '' ? st.state : 'idle';
    const el = $('status');
    if (el.textContent !== s) el.textContent = s;
    el.dataset.state = s;
    setText('status-message', isObj(st) && typeof st.message === 'string' ? st.message : '');
  }

  function updatePath() {
    const p = isObj(state.path) ? state.path : null;
    setText('path-length', p && fin(p.length_m) ? p.length_m.toFixed(1) : '—');
    setText('path-peak', p && fin(p.max_heat_flux_w_m2) ? (p.max_heat_flux_w_m2 / 1000).toFixed(2) : '—');
    setText('path-dose', p && fin(p.heat_dose_j_m2) ? (p.heat_dose_j_m2 / 1000).toFixed(1) : '—');
    setText('path-goal', p && p.goal_id != null ? String(p.goal_id) : '—');
  }

  function updateGoal() {
    const g = state.goal;
    if (isObj(g) && fin(g.x_m) && fin(g.y_m)) {
      const gone = cancelledGoals.has(g.goal_id) ? ' (cancelled)' : '';
      setText('goal-current', `${g.goal_id ?? '?'} → (${g.x_m.toFixed(2)}, ${g.y_m.toFixed(2)})${gone}`);
      // the server's goal with the accepted id replaces the pending marker
      if (pendingGoal && pendingGoal.goal_id != null && pendingGoal.goal_id === g.goal_id) pendingGoal = null;
    } else setText('goal-current', '—');
  }

  // The slider follows the server unless the user is on it (or just let go of it).
  let sliderBusy = false;
  let sliderHoldUntil = 0;
  function updateConfig() {
    const c = state.config;
    if (!isObj(c)) { setText('config-info', '—'); return; }
    if (fin(c.caution) && !sliderBusy && Date.now() > sliderHoldUntil) {
      $('caution').value = String(c.caution);
      setText('caution-value', Number($('caution').value).toFixed(1));
    }
    const parts = [];
    if (fin(c.beta)) parts.push(`β ${+c.beta.toPrecision(3)}`);
    if (fin(c.h_robot_m)) parts.push(`h ${c.h_robot_m.toFixed(2)} m`);
    if (fin(c.robot_radius_m)) parts.push(`r ${c.robot_radius_m.toFixed(2)} m`);
    setText('config-info', parts.join(' · ') || '—');
  }

  function updateFires() {
    const f = state.fires;
    const qd = qDanger();
    setText('q-danger', qd ? `${(qd / 1000).toFixed(2)} kW/m²` +
      (fin(f.caution) ? ` at caution ${f.caution.toFixed(1)}` : '') : '—');
    const ul = $('fires');
    ul.replaceChildren();
    const list = isObj(f) && Array.isArray(f.fires) ? f.fires.filter(isObj) : [];
    if (!list.length) {
      const li = document.createElement('li');
      li.className = 'none'; li.textContent = 'none';
      ul.append(li);
    }
    for (const fire of list) {
      const li = document.createElement('li');
      li.className = fire.source === 'operator' ? 'op' : 'obs';
      const d = document.createElement('span');
      d.className = 'desc';
      const pos = fin(fire.x_m) && fin(fire.y_m) ? ` (${fire.x_m.toFixed(1)}, ${fire.y_m.toFixed(1)})` : '';
      d.textContent = `#${fire.id ?? '?'} ${fmtPower(fire.power_w)} kW · ${fire.source || '?'}${pos}`;
      const b = document.createElement('button');
      b.textContent = 'clear';
      b.title = `remove fire ${fire.id}`;
      b.disabled = role === 'viewer' || fire.id == null;
      b.addEventListener('click', () => command('fire_clear', { fire_id: fire.id }, { fire_id: fire.id }));
      li.append(d, b);
      ul.append(li);
    }
  }

  function updateFleet() {
    const ul = $('fleet');
    ul.replaceChildren();
    const add = (cls, text) => {
      const li = document.createElement('li');
      li.className = cls; li.textContent = text;
      ul.append(li);
    };
    for (const r of otherRobots()) {
      const p = r.pose;
      const pos = isObj(p) && fin(p.x_m) && fin(p.y_m) ? ` (${p.x_m.toFixed(1)}, ${p.y_m.toFixed(1)})` : ' (no pose)';
      add('robot', `${r.robot_id}${pos}${typeof r.state === 'string' ? ' · ' + r.state : ''}`);
    }
    for (const f of fleetOnlyFires()) {
      const pos = fin(f.x_m) && fin(f.y_m) ? ` (${f.x_m.toFixed(1)}, ${f.y_m.toFixed(1)})` : '';
      add('fire', `fire ${f.id ?? '?'} ${fmtPower(f.power_w)} kW${pos} · seen by ${f.robot_id ?? '?'}`);
    }
    if (!ul.children.length) add('none', 'no other robot');
  }

  // The picker lists every robot the gateway knows (and the one shown, even before it is).
  const picker = $('robot-picker');
  function updatePicker(ids) {
    if (Array.isArray(ids)) pickerIds = ids.filter((id) => typeof id === 'string' && id);
    const all = pickerIds.slice();
    if (robotId && !all.includes(robotId)) all.unshift(robotId);
    const have = Array.from(picker.options, (o) => o.value);
    if (have.length !== all.length || have.some((id, i) => id !== all[i])) {
      picker.replaceChildren(...all.map((id) => {
        const o = document.createElement('option');
        o.value = id; o.textContent = id;
        return o;
      }));
    }
    if (robotId && picker.value !== robotId) picker.value = robotId;
    picker.disabled = all.length === 0;
  }

  function robotIdsOf(j) {
    const list = isObj(j) && Array.isArray(j.robots) ? j.robots : [];
    return list.filter((x) => isObj(x) && typeof x.robot_id === 'string' && x.robot_id).map((x) => x.robot_id);
  }

  // Every couple of seconds, whatever the stream does (it may be down, or for a robot gone).
  async function refreshRobots() {
    try {
      const r = await apiFetch('/api/v1/robots');
      if (r.ok) updatePicker(robotIdsOf(await r.json()));
    } catch (e) { /* gateway unreachable: the connection's own note says so */ }
  }

  // Show robot `id` instead: a new stream, the URL's ?robot=, nothing kept of the last robot.
  function switchRobot(id) {
    if (typeof id !== 'string' || !id || id === robotId) return;
    robotId = id;
    try {
      const q = new URLSearchParams(location.search);
      q.set('robot', id);
      history.replaceState(null, '', `${location.pathname}?${q.toString()}${location.hash}`);
    } catch (e) { /* an opaque origin: the URL stays */ }
    const old = ws;
    ws = null;                       // its close and late frames are ignored from here on
    if (old) { try { old.close(1000, 'switching robot'); } catch (e) { /* already closed */ } }
    clearTimeout(reconnectTimer);
    failAllPending(`switched to robot ${id} before the reply`);
    state = emptyState();
    state.robot_id = id;
    grid = null;
    pendingGoal = null;
    cancelledGoals.clear();
    sliderHoldUntil = 0;
    role = null;
    setText('goal-id', '—');
    showMessage('', '', '');
    setConnected(false);
    updateAll();
    updateRole();
    updatePicker();
    backoffMs = 500;
    setNote('connecting…');
    connect();
    scheduleRedraw();
  }
  picker.addEventListener('change', () => switchRobot(picker.value));

  const SERVICE_ORDER = ['perception', 'field', 'planner', 'sim', 'gateway', 'recorder'];
  function updateServices() {
    const s = state.services;
    const box = $('services');
    box.replaceChildren();
    if (!isObj(s) || !Object.keys(s).length) {
      const n = document.createElement('span');
      n.className = 'none'; n.textContent = '—';
      box.append(n);
      return;
    }
    const rank = (k) => { const i = SERVICE_ORDER.indexOf(k); return i < 0 ? 99 : i; };
    const names = Object.keys(s).sort((a, b) => rank(a) - rank(b) || a.localeCompare(b));
    for (const name of names) {
      const b = document.createElement('span');
      b.className = 'badge ' + (s[name] ? 'on' : 'off');
      b.textContent = name;
      b.title = `${name}: ${s[name] ? 'alive' : 'not seen'}`;
      box.append(b);
    }
  }

  function updateRole() {
    const el = $('role');
    el.textContent = role ? role : '';
    el.className = 'field' + (role === 'viewer' ? ' viewer' : '');
    const ro = role === 'viewer';
    for (const id of ['stop', 'cancel', 'caution']) $(id).disabled = ro;
    el.title = ro ? 'viewer token: read-only' : '';
  }

  // Status-line note plus the map banner (the banner also says when the map is missing).
  function setNote(t) { note = t; updateBanner(); }
  function updateBanner() {
    setText('conn-note', note);
    const b = $('banner');
    const open = ws && ws.readyState === WebSocket.OPEN;
    const t = note || (open && !grid ? 'waiting for a map…' : '');
    b.textContent = t;
    b.hidden = !t;
  }

  let messageTimer = null;
  function showMessage(kind, text, cls) {
    setText('message-kind', kind || '');
    setText('message', text || '');
    $('message-box').className = text ? cls : 'empty';
    clearTimeout(messageTimer);
    // successes fade after a while; errors stay until replaced
    if (text && cls !== 'error') messageTimer = setTimeout(() => showMessage('', '', ''), 8000);
  }

  function updateAll() {
    updateStatus(); updatePath(); updateGoal(); updateConfig(); updateFires(); updateServices();
    updateFleet();
    setText('robot-id', state.robot_id || robotId || '—');
  }

  // ---------------------------------------------------------------- commands
  function command(kind, fields, ctxInfo) {
    if (role === 'viewer') { showMessage(kind, 'read-only: this token is a viewer', 'error'); return null; }
    if (!ws || ws.readyState !== WebSocket.OPEN) { showMessage(kind, 'not connected to the gateway', 'error'); return null; }
    const request_id = `${sessionTag}-${++reqSeq}`;
    ws.send(JSON.stringify(Object.assign({ type: kind, request_id }, fields)));
    const entry = Object.assign({ kind, request_id }, ctxInfo || {});
    entry.timer = setTimeout(() => {
      if (pending.delete(request_id)) commandFailed(entry, 'no reply from the gateway');
    }, REPLY_TIMEOUT_MS);
    pending.set(request_id, entry);
    return request_id;
  }

  function onReply(m) {
    const e = pending.get(m.request_id);
    if (!e) return;
    pending.delete(m.request_id);
    clearTimeout(e.timer);
    const status = Number(m.status);
    const body = isObj(m.body) ? m.body : {};
    if (status >= 200 && status < 300) commandOk(e, body);
    else commandFailed(e, typeof body.error === 'string' && body.error ? body.error : `failed (${m.status})`);
  }

  const OK_TEXT = {
    cancel: (e, b) => `goal ${b.goal_id ?? ''} cancelled`,
    stop: () => 'stop sent: the robot holds until a new goal',
    config: (e) => `caution set to ${Number(e.caution).toFixed(1)}`,
    fire_add: (e, b) => (b.fire_id != null ? `fire ${b.fire_id} added` : 'fire sent (no id yet)'),
    fire_clear: (e, b) => `fire ${b.fire_id ?? e.fire_id} cleared`,
  };
  function commandOk(e, body) {
    if (e.kind === 'goal') {
      setText('goal-id', `${body.goal_id ?? '?'} accepted`);
      if (pendingGoal && pendingGoal.request_id === e.request_id) {
        const pg = pendingGoal;
        pg.goal_id = body.goal_id ?? null;
        if (isObj(state.goal) && state.goal.goal_id === body.goal_id) pendingGoal = null;
        // if the goal never shows up on the goal key, drop the marker after a while
        setTimeout(() => { if (pendingGoal === pg) { pendingGoal = null; scheduleRedraw(); } }, 10000);
      }
      showMessage('goal', `goal ${body.goal_id ?? ''} accepted`, 'ok');
    } else {
      if (e.kind === 'cancel' && body.goal_id != null) {
        cancelledGoals.add(body.goal_id);
        setText('goal-id', `${body.goal_id} cancelled`);
        updateGoal();
      }
      showMessage(e.kind.replace(/_.*/, ''), (OK_TEXT[e.kind] || (() => 'done'))(e, body), 'ok');
    }
    scheduleRedraw();
  }

  function commandFailed(e, error) {
    if (e.kind === 'goal') {
      if (pendingGoal && pendingGoal.request_id === e.request_id) pendingGoal = null;
      setText('goal-id', 'refused');
    }
    if (e.kind === 'config') { sliderHoldUntil = 0; updateConfig(); }
    showMessage(e.kind.replace(/_.*/, ''), error, 'error');
    scheduleRedraw();
  }

  function failAllPending(reason) {
    for (const e of pending.values()) { clearTimeout(e.timer); commandFailed(e, reason); }
    pending.clear();
  }

  // ---------------------------------------------------------------- messages
  const PIECES = ['pose', 'path', 'status', 'fires', 'config', 'goal', 'services'];

  function dispatch(m, raw) {
    switch (m.type) {
      case 'hello':
        role = typeof m.role === 'string' ? m.role : null;
        if (typeof m.robot_id === 'string') setText('robot-id', m.robot_id);
        updateRole();
        updateFires();
        break;
      case 'state': {
        const prevQd = qDanger();
        state = Object.assign(emptyState(), isObj(m.state) ? m.state : {});
        if (grid) state.grid = Object.assign({}, isObj(state.grid) ? state.grid : {}, grid.meta);
        if (!state.robot_id) state.robot_id = robotId;
        updateAll();
        if (qDanger() !== prevQd) renderGridImage();
        break;
      }
      case 'grid':
        if (isObj(m.grid)) onGrid(m.grid, raw);
        break;
      case 'grid_update':
        onGridUpdate(m.grid_update, raw);
        break;
      case 'reply':
        onReply(m);
        break;
      case 'fleet':
        if (!isObj(m.fleet)) return;
        fleet = m.fleet;
        updatePicker(robotIdsOf(m.fleet));
        updateFleet();
        break;
      default: {
        if (!PIECES.includes(m.type) || !(m.type in m)) return;   // unknown: ignore
        const prevQd = qDanger();
        state[m.type] = m[m.type] === undefined ? null : m[m.type];
        if (m.type === 'status') updateStatus();
        else if (m.type === 'path') updatePath();
        else if (m.type === 'goal') updateGoal();
        else if (m.type === 'config') updateConfig();
        else if (m.type === 'services') updateServices();
        else if (m.type === 'fires') {
          updateFires();
          updateFleet();
          if (qDanger() !== prevQd) renderGridImage();   // the colour scale moved
        }
      }
    }
  }

  function onFrame(text) {
    if (typeof text !== 'string') return;
    let m;
    try { m = JSON.parse(text); } catch (e) { return; }
    if (!isObj(m) || typeof m.type !== 'string') return;
    try { dispatch(m, text); } catch (e) { console.warn('firefield: message', m.type, e); }
    if (m.type !== 'reply' && m.type !== 'hello') updateBanner();
    scheduleRedraw();
  }

  // ---------------------------------------------------------------- connection
  let backoffMs = 500;
  let reconnectTimer = null;

  function setConnected(up) {
    const el = $('connection');
    el.textContent = up ? 'connected' : 'disconnected';
    el.className = 'conn ' + (up ? 'up' : 'down');
  }

  function connect() {
    clearTimeout(reconnectTimer);
    setText('robot-id', robotId);
    const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
    let url = `${proto}//${location.host}/api/v1/robots/${encodeURIComponent(robotId)}/stream?grid_hz=2&grid_updates=true`;
    if (token) url += '&access_token=' + encodeURIComponent(token);
    let sock;
    try { sock = new WebSocket(url); } catch (e) { scheduleReconnect(); return; }
    ws = sock;
    let opened = false;
    sock.onopen = () => {
      if (ws !== sock) return;
      opened = true;
      backoffMs = 500;
      setConnected(true);
      setNote('');
    };
    sock.onmessage = (ev) => { if (ws === sock) onFrame(ev.data); };
    sock.onerror = () => { /* onclose follows */ };
    sock.onclose = (ev) => {
      if (ws !== sock) return;
      ws = null;
      setConnected(false);
      setNote('disconnected — reconnecting');
      failAllPending('connection lost before the reply');
      if (ev.reason) showMessage('gateway', ev.reason, 'error');
      // A refused upgrade (401, 404) is invisible to WebSocket code: ask HTTP once why.
      if (!opened) probeThenReconnect(); else scheduleReconnect();
      scheduleRedraw();
    };
  }

  function scheduleReconnect() {
    setNote('disconnected — reconnecting');
    clearTimeout(reconnectTimer);
    reconnectTimer = setTimeout(connect, backoffMs);
    backoffMs = Math.min(5000, backoffMs * 2);
  }

  async function probeThenReconnect() {
    try {
      const r = await apiFetch(`/api/v1/robots/${encodeURIComponent(robotId)}/state`);
      if (r.status === 401) { askToken(); return; }
      if (r.status === 404) showMessage('robot', `unknown robot “${robotId}”`, 'error');
    } catch (e) { /* gateway down: just retry */ }
    scheduleReconnect();
  }

  function askToken() {
    ws = null;
    clearTimeout(reconnectTimer);
    setConnected(false);
    try { sessionStorage.removeItem(TOKEN_KEY); } catch (e) { /* ignore */ }
    setText('token-hint', token ? 'That token was refused (401). Enter another.' : 'The gateway asks for a token (401).');
    $('token-box').hidden = false;
    $('token-input').focus();
    setNote('token required');
  }

  $('token-form').addEventListener('submit', (ev) => {
    ev.preventDefault();
    const t = $('token-input').value.trim();
    if (!t) return;
    token = t;
    try { sessionStorage.setItem(TOKEN_KEY, t); } catch (e) { /* ignore */ }
    $('token-input').value = '';
    $('token-box').hidden = true;
    backoffMs = 500;
    start();
  });

  // Pick the robot: ?robot=ID, else the first robot the gateway knows (retrying every second).
  async function findRobot() {
    try {
      const r = await apiFetch('/api/v1/robots');
      if (r.status === 401) { askToken(); return; }
      if (!r.ok) throw new Error(`HTTP ${r.status}`);
      const j = await r.json();
      const robots = robotIdsOf(j);
      if (!robots.length) { setNote('waiting for a robot…'); setTimeout(findRobot, 1000); return; }
      robotId = robots[0];
      updatePicker(robots);
      setNote('');
      connect();
    } catch (e) {
      setNote('gateway unreachable — retrying');
      setTimeout(findRobot, 1000);
    }
  }

  function start() {
    if (robotId) { setNote('connecting…'); connect(); } else findRobot();
  }

  // ---------------------------------------------------------------- input
  function eventPos(ev) {
    const r = canvas.getBoundingClientRect();
    return { x: ev.clientX - r.left, y: ev.clientY - r.top };
  }

  canvas.addEventListener('click', (ev) => {
    const p = eventPos(ev);
    const w = clientToWorld(p.x, p.y);
    if (!fin(w.x_m) || !fin(w.y_m)) return;
    const x_m = +w.x_m.toFixed(3), y_m = +w.y_m.toFixed(3);
    if (ev.shiftKey) {
      command('fire_add', { x_m, y_m, power_w: FIRE_ADD_W });
      return;
    }
    const id = command('goal', { x_m, y_m });
    if (id) {
      pendingGoal = { x_m, y_m, request_id: id, goal_id: null };
      setText('goal-id', `sent (${x_m.toFixed(2)}, ${y_m.toFixed(2)})…`);
      scheduleRedraw();
    }
  });

  // Cursor readout: position, occupancy and flux of the cell under the pointer.
  canvas.addEventListener('mousemove', (ev) => {
    const p = eventPos(ev);
    const w = clientToWorld(p.x, p.y);
    let t = `x ${w.x_m.toFixed(2)}  y ${w.y_m.toFixed(2)} m`;
    if (grid) {
      const g = grid.meta;
      const c = Math.floor((w.x_m - g.origin_x_m) / g.resolution_m);
      const r = Math.floor((w.y_m - g.origin_y_m) / g.resolution_m);
      if (c >= 0 && r >= 0 && c < g.width && r < g.height) {
        const i = r * g.width + c;
        const o = grid.occ[i];
        t += o === 255 ? ' · unknown' : ` · occ ${Math.round((o / 254) * 100)}%`;
        if (grid.heat) t += ` · ${(grid.heat[i] / 1000).toFixed(2)} kW/m²`;
      } else t += ' · outside the map';
    }
    setText('cursor', t);
  });
  canvas.addEventListener('mouseleave', () => setText('cursor', ''));

  $('stop').addEventListener('click', () => command('stop', {}));
  $('cancel').addEventListener('click', () => command('cancel', {}));

  const slider = $('caution');
  slider.addEventListener('pointerdown', () => { sliderBusy = true; });
  window.addEventListener('pointerup', () => { setTimeout(() => { sliderBusy = false; }, 0); });
  slider.addEventListener('input', () => {
    sliderBusy = true;
    setText('caution-value', Number(slider.value).toFixed(1));
  });
  slider.addEventListener('change', () => {
    sliderBusy = false;
    const v = Math.round(Number(slider.value) * 10) / 10;
    setText('caution-value', v.toFixed(1));
    // keep the user's value for a moment so an older config message does not snap it back
    sliderHoldUntil = Date.now() + 2000;
    setTimeout(updateConfig, 2100);
    if (!command('config', { caution: v }, { caution: v })) { sliderHoldUntil = 0; updateConfig(); }
  });

  if (window.ResizeObserver) new ResizeObserver(scheduleRedraw).observe($('map-wrap'));
  window.addEventListener('resize', scheduleRedraw);

  // ---------------------------------------------------------------- test hooks / debugging
  window.firefield = {
    worldToClient: (x_m, y_m) => worldToClient(x_m, y_m),
    clientToWorld: (x, y) => clientToWorld(x, y),
    get state() { return state; },
    get fleet() { return fleet; },
    get robotId() { return robotId; },
    get ws() { return ws; },
    // For tests: a frame as if the server sent it, and the grid held.
    receive: (text) => onFrame(text),
    get grid() { return grid ? { width: grid.meta.width, height: grid.meta.height, stamp: grid.stamp } : null; },
    cell: (i) => (grid ? { occupancy: grid.occ[i], heat_flux_w_m2: grid.heat ? grid.heat[i] : null } : null),
  };

  setConnected(false);
  updateAll();
  updatePicker();
  updateBanner();
  redrawQueued = true;
  draw();
  start();
  setInterval(refreshRobots, 2000);
})();
