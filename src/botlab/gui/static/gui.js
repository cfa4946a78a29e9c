// botgui in the browser: draws the frames the botlab GUI server sends and sends the
// operator's requests back. Frames are binary (see botlab/gui/protocol.py): "BLG1", a uint32
// header length, the JSON header, then little-endian arrays the header's "blobs" list names.
// World frame: x right, y up on screen, metres; theta counter-clockwise.
(function () {
  "use strict";

  const COLORS = {TRUE_POSE: "#ff9900", ODOMETRY: "#e02020", SLAM_POSE: "#3050e0"};
  const BODY = {TRUE_POSE: "#888888", ODOMETRY: "#e02020", SLAM_POSE: "#f0d000"};
  // Layer colours, each its own (the legend on the canvas names them).
  const LAYER = {laser: "#00d000", ray: "rgba(0,200,0,0.35)", particle: "#a020f0", path: "#228b22",
                 frontier: "#e000e0", goal: "#00ffff", collision: "#ff0000", stuck: "#ff8000"};
  const PLOT_WINDOW_S = 20;
  // The plots: one quantity (and unit) each, solid commanded / estimated, dashed measured.
  const PLOTS = [
    {id: "plot-v", title: "linear speed", unit: "m/s", symmetric: true, floor: 0.05, series: [
      ["cmd_v", "#1f5fbf", [], "cmd", "MBOT_MOTOR_COMMAND"], ["meas_v", "#1f5fbf", [4, 3], "measured", "MBOT_WHEEL_SPEEDS"]]},
    {id: "plot-w", title: "angular speed", unit: "rad/s", symmetric: true, floor: 0.2, series: [
      ["cmd_w", "#c03030", [], "cmd", "MBOT_MOTOR_COMMAND"], ["meas_w", "#c03030", [4, 3], "measured", "MBOT_WHEEL_SPEEDS"]]},
    {id: "plot-error", title: "pose error vs TRUE_POSE", unit: "m", symmetric: false, floor: 0.01, series: [
      ["err_SLAM_POSE", COLORS.SLAM_POSE, [], "SLAM", "SLAM_POSE + TRUE_POSE"],
      ["err_ODOMETRY", COLORS.ODOMETRY, [], "odometry", "ODOMETRY + TRUE_POSE"]]},
  ];
  const $ = (id) => document.getElementById(id);
  const canvas = $("canvas");
  const ctx = canvas.getContext("2d");

  // ----- state ---------------------------------------------------------------------------
  const S = {
    hello: null, connected: false,
    map: null, mapImage: null, distance: null, distanceImage: null, frontiers: null,
    rays: null, particles: null, path: null,
    traces: {}, poses: {}, exploration: {states: {}, last: null, available: false},
    command: null, wheels: null, poseError: null, replay: null, clock: null, alerts: [],
    series: {}, bbox: null, goal: null,
  };
  const view = {scale: 40, cx: 0, cy: 0, touched: false, follow: false};
  const frameTimes = [];
  let dirty = true;

  // For tests and tools: counters and coordinate helpers.
  const api = window.botgui = {
    frames: 0, replies: [], state: S, view: view,
    frameMs: 0, renderMs: 0,  // smoothed time the page spends per frame and per drawing
    fps: () => rate(),
    colors: LAYER,
    // The view fitted to the data now (what Fit view does), and each plot's drawn axes.
    fit: () => fitView(),
    plotAxes: {},
    worldToClient: (x, y) => {
      const r = canvas.getBoundingClientRect();
      const [sx, sy] = toScreen(x, y);
      return [r.left + sx, r.top + sy];
    },
    ready: false,
  };

  // Frames kept unapplied while the view is held (for comparing two renders of one state).
  let held = null;
  api.hold = (on) => {
    if (on) { held = held || []; return; }
    const queue = held || [];
    held = null;
    queue.forEach(onFrame);
  };

  // ----- connection ----------------------------------------------------------------------
  const token = new URLSearchParams(location.search).get("token");
  let ws = null;
  let nextId = 1;

  function connect() {
    const proto = location.protocol === "https:" ? "wss:" : "ws:";
    const q = token ? "?token=" + encodeURIComponent(token) : "";
    ws = new WebSocket(proto + "//" + location.host + "/ws" + q);
    ws.binaryType = "arraybuffer";
    ws.onopen = () => { S.connected = true; };
    ws.onclose = () => {
      S.connected = false; api.ready = false;
      $("status-rate").textContent = "disconnected: retrying";
      setTimeout(connect, 1000);
    };
    ws.onmessage = (ev) => {
      if (typeof ev.data === "string") onText(JSON.parse(ev.data));
      else if (held) held.push(ev.data);
      else onFrame(ev.data);
    };
  }

  function send(obj) {
    if (!ws || ws.readyState !== WebSocket.OPEN) { showMessage("not connected", true); return null; }
    obj.id = nextId++;
    ws.send(JSON.stringify(obj));
    return obj.id;
  }

  function onText(msg) {
    if (msg.type === "hello") {
      S.hello = msg;
      if ($("show-distances").checked) send({type: "layers", distance: true});
      setupTraces(msg.trace_channels);
      setupExploration(msg.exploration_states);
      $("drive-section").style.opacity = msg.can_drive ? 1 : 0.4;
      $("replay").hidden = !msg.replay;
      updateExplorationButtons();
      if (msg.replay) updateReplay(msg.replay);
      $("speed").max = msg.robot.max_forward_speed;
      api.ready = true;
    } else if (msg.type === "reply") {
      api.replies.push(msg);
      if (api.replies.length > 50) api.replies.shift();
      if (!msg.ok || msg.message) showMessage(msg.message, !msg.ok);
    }
  }

  function showMessage(text, error) {
    const el = $("message");
    el.textContent = text;
    el.className = error ? "error" : "";
  }

  // ----- frames --------------------------------------------------------------------------
  const TYPED = {f4: Float32Array, i1: Int8Array, u1: Uint8Array, i4: Int32Array};

  function onFrame(buf) {
    const t0 = performance.now();
    const dv = new DataView(buf);
    if (buf.byteLength < 8 || dv.getUint32(0) !== 0x424c4731) return;  // "BLG1"
    const n = dv.getUint32(4, true);
    const header = JSON.parse(new TextDecoder().decode(new Uint8Array(buf, 8, n)));
    const base = 8 + n;
    const blobs = {};
    for (const b of header.blobs) blobs[b.name] = new TYPED[b.dtype](buf, base + b.offset, b.count);
    if (header.reset) resetView();
    applyLayers(header.layers, blobs);
    applyTraces(header.traces, blobs);
    applySeries(header.series, blobs);
    S.poses = header.poses || {};
    S.exploration = header.exploration || S.exploration;
    S.command = header.command; S.wheels = header.wheels; S.poseError = header.pose_error;
    S.clock = header.clock || null;
    S.alerts = header.alerts || [];
    if (header.replay) updateReplay(header.replay);
    drawPlots();
    updateExplorationList();
    updateExplorationButtons();
    updateAlerts();
    updateStatusPoses();
    api.frames++;
    api.seq = header.seq;
    const now = performance.now();
    frameTimes.push(now);
    while (frameTimes.length && frameTimes[0] < now - 2000) frameTimes.shift();
    // Without a map, fit what there is (poses, laser returns, particles) until the operator
    // moves the view.
    if (view.follow) follow();
    else if (!S.map && !view.touched) fitView();
    dirty = true;
    api.frameMs = 0.9 * api.frameMs + 0.1 * (performance.now() - t0);
  }

  function rate() {
    if (frameTimes.length < 2) return 0;
    const span = (frameTimes[frameTimes.length - 1] - frameTimes[0]) / 1000;
    return span > 0 ? (frameTimes.length - 1) / span : 0;
  }

  function resetView() {
    S.map = S.mapImage = S.distance = S.distanceImage = S.frontiers = null;
    S.rays = S.particles = S.path = null;
    for (const ch in S.traces) S.traces[ch].n = 0;
    S.series = {}; S.bbox = null;
  }

  function applyLayers(layers, blobs) {
    if (!layers) return;
    if ("map" in layers) {
      S.map = layers.map ? {meta: layers.map, cells: copy(blobs["map.cells"], Int8Array)} : null;
      S.mapImage = S.map ? mapImage(S.map) : null;
      // Keep fitting the growing map until the operator zooms or pans.
      if (S.map && !view.touched) fitMap();
    }
    if ("distance" in layers) {
      S.distance = layers.distance ? {meta: layers.distance, d: copy(blobs["distance.distance"], Uint8Array)} : null;
      S.distanceImage = S.distance ? distanceImage(S.distance) : null;
    }
    if ("frontiers" in layers) {
      const f = layers.frontiers;
      S.frontiers = f && f.available ? copy(blobs["frontiers.points"], Float32Array) : null;
      $("show-frontiers").disabled = !(f && f.available);
    }
    if ("lidar" in layers) S.rays = layers.lidar ? copy(blobs["lidar.rays"], Float32Array) : null;
    if ("particles" in layers) S.particles = layers.particles ? copy(blobs["particles.particles"], Float32Array) : null;
    if ("path" in layers) S.path = layers.path ? copy(blobs["path.path"], Float32Array) : null;
  }

  function copy(arr, T) { return arr ? new T(arr) : new T(0); }

  function applyTraces(traces, blobs) {
    if (!traces) return;
    for (const ch in traces) {
      const t = S.traces[ch] || (S.traces[ch] = {pts: new Float32Array(4096), n: 0, show: true});
      const pts = blobs["trace." + ch];
      if (traces[ch].reset) t.n = 0;
      if (t.n * 2 + pts.length > t.pts.length) {
        let size = t.pts.length;
        while (t.n * 2 + pts.length > size) size *= 2;
        const grown = new Float32Array(size);
        grown.set(t.pts.subarray(0, t.n * 2));
        t.pts = grown;
      }
      t.pts.set(pts, t.n * 2);
      t.n += pts.length / 2;
      S.bbox = growBox(S.bbox, pts, 2);
    }
  }

  // The plot series: (t, value) pairs, t in s from the server's time origin (clock.t0).
  function applySeries(series, blobs) {
    if (!series) return;
    for (const name in series) {
      const pts = blobs["series." + name];
      let s = S.series[name];
      if (!s || series[name].reset) s = S.series[name] = [];
      for (let i = 0; i < pts.length; i += 2) s.push(pts[i], pts[i + 1]);
      // Keep what the window shows (and a little more).
      if (s.length > 40000) s.splice(0, s.length - 20000);
    }
  }

  // Bounding box [x0, y0, x1, y1] of box and the points (x, y at every stride-th value).
  function growBox(box, pts, stride) {
    for (let i = 0; i + 1 < pts.length; i += stride) {
      const x = pts[i], y = pts[i + 1];
      if (!isFinite(x) || !isFinite(y)) continue;
      if (!box) box = [x, y, x, y];
      else { if (x < box[0]) box[0] = x; if (y < box[1]) box[1] = y; if (x > box[2]) box[2] = x; if (y > box[3]) box[3] = y; }
    }
    return box;
  }

  // ----- images of the grid layers -------------------------------------------------------
  function mapImage(map) {
    const {width: w, height: h} = map.meta;
    const c = document.createElement("canvas");
    c.width = w; c.height = h;
    const g = c.getContext("2d");
    const img = g.createImageData(w, h);
    const px = img.data, cells = map.cells;
    for (let i = 0; i < w * h; i++) {
      // grey = 127 - log-odds: free light, occupied dark, unknown mid-grey (as the lab).
      const v = Math.max(0, Math.min(255, 127 - cells[i]));
      px[4 * i] = px[4 * i + 1] = px[4 * i + 2] = v;
      px[4 * i + 3] = 255;
    }
    g.putImageData(img, 0, 0);
    return c;
  }

  function distanceImage(dist) {
    const m = dist.meta, w = m.width, h = m.height, d = dist.d;
    const c = document.createElement("canvas");
    c.width = w; c.height = h;
    const g = c.getContext("2d");
    const img = g.createImageData(w, h);
    const px = img.data;
    for (let i = 0; i < w * h; i++) {
      const metres = d[i] * m.meters_per_cell;
      if (d[i] === 0) continue;
      if (metres <= m.robot_radius) {   // where the robot's centre cannot go
        px[4 * i] = 230; px[4 * i + 1] = 30; px[4 * i + 2] = 30; px[4 * i + 3] = 150;
      } else {
        const t = Math.min(1, (metres - m.robot_radius) / Math.max(1e-6, m.max_distance - m.robot_radius));
        px[4 * i] = 40 + 200 * (1 - t); px[4 * i + 1] = 120 + 100 * t; px[4 * i + 2] = 230 * t;
        px[4 * i + 3] = 140 * (1 - t) + 20;
      }
    }
    g.putImageData(img, 0, 0);
    return c;
  }

  // ----- view ----------------------------------------------------------------------------
  function toScreen(x, y) {
    return [canvas.width / 2 / dpr() + (x - view.cx) * view.scale,
            canvas.height / 2 / dpr() - (y - view.cy) * view.scale];
  }
  function toWorld(sx, sy) {
    return [view.cx + (sx - canvas.width / 2 / dpr()) / view.scale,
            view.cy - (sy - canvas.height / 2 / dpr()) / view.scale];
  }
  function dpr() { return window.devicePixelRatio || 1; }

  function fitBox(x0, y0, x1, y1) {
    const w = Math.max(0.5, x1 - x0), h = Math.max(0.5, y1 - y0);
    const r = canvas.getBoundingClientRect();
    view.scale = Math.max(2, Math.min(2000, Math.min(r.width / w, r.height / h) * 0.85));
    view.cx = (x0 + x1) / 2; view.cy = (y0 + y1) / 2;
    dirty = true;
  }

  // Fit the map; without one, everything drawn: pose traces, laser returns, particles.
  function fitView() {
    if (S.map) { fitMap(); return; }
    let box = S.bbox ? S.bbox.slice() : null;
    if (S.rays) {
      const ends = new Float32Array(S.rays.length / 2);
      for (let i = 0, j = 0; i < S.rays.length; i += 4, j += 2) { ends[j] = S.rays[i + 2]; ends[j + 1] = S.rays[i + 3]; }
      box = growBox(box, ends, 2);
    }
    if (S.particles) box = growBox(box, S.particles, 4);
    for (const ch in S.poses) box = growBox(box, [S.poses[ch][1], S.poses[ch][2]], 2);
    if (box) fitBox(box[0], box[1], box[2], box[3]);
  }

  function fitMap() {
    // Fit the known part of the map (a SLAM grid is mostly unknown at first), with a margin.
    if (!S.map) return;
    const m = S.map.meta, c = S.map.cells;
    let x0 = m.width, x1 = -1, y0 = m.height, y1 = -1;
    for (let y = 0; y < m.height; y++) {
      const row = y * m.width;
      for (let x = 0; x < m.width; x++) {
        if (c[row + x] !== 0) { if (x < x0) x0 = x; if (x > x1) x1 = x; if (y < y0) y0 = y; if (y > y1) y1 = y; }
      }
    }
    if (x1 < 0) { x0 = 0; x1 = m.width - 1; y0 = 0; y1 = m.height - 1; }
    const mpc = m.meters_per_cell;
    fitBox(m.origin_x + x0 * mpc, m.origin_y + y0 * mpc, m.origin_x + (x1 + 1) * mpc, m.origin_y + (y1 + 1) * mpc);
  }

  function robotPose() {
    for (const ch of ["SLAM_POSE", "TRUE_POSE", "ODOMETRY"]) if (S.poses[ch]) return S.poses[ch];
    return null;
  }

  function follow() {
    const p = robotPose();
    if (p) { view.cx = p[1]; view.cy = p[2]; }
  }

  function resize() {
    const k = dpr();
    for (const c of [canvas, ...PLOTS.map((p) => $(p.id))]) {
      const r = c.getBoundingClientRect();
      c.width = Math.max(1, Math.round(r.width * k));
      c.height = Math.max(1, Math.round(r.height * k));
    }
    dirty = true;
    drawPlots();
  }

  // ----- drawing -------------------------------------------------------------------------
  function draw() {
    if (dirty) {
      dirty = false;
      const t0 = performance.now();
      render();
      api.renderMs = 0.9 * api.renderMs + 0.1 * (performance.now() - t0);
    }
    requestAnimationFrame(draw);
  }

  function worldTransform() {
    const k = dpr(), s = view.scale * k;
    ctx.setTransform(s, 0, 0, -s, canvas.width / 2 - view.cx * s, canvas.height / 2 + view.cy * s);
  }

  function render() {
    const k = dpr();
    ctx.setTransform(1, 0, 0, 1, 0, 0);
    ctx.fillStyle = "#808080";
    ctx.fillRect(0, 0, canvas.width, canvas.height);
    ctx.imageSmoothingEnabled = false;
    const show = (id) => $(id).checked;
    if (S.mapImage && show("show-map")) drawGrid(S.mapImage, S.map.meta);
    if (S.distanceImage && show("show-distances")) drawGrid(S.distanceImage, S.distance.meta);
    ctx.setTransform(k, 0, 0, k, 0, 0);
    if (show("show-grid")) drawMetricGrid();
    if (show("show-axes")) drawAxes(0, 0, 0, 0.5, "map");
    if (S.frontiers && show("show-frontiers")) drawFrontiers();
    if (S.path && show("show-path")) drawPath();
    drawTraces();
    if (S.rays && show("show-laser")) drawRays(show("show-rays"));
    // Particles above the map and the traces, below the robots (drawn see-through).
    if (S.particles && show("show-particles")) drawParticles();
    drawRobots();
    const p = robotPose();
    if (p && show("show-axes")) drawAxes(p[1], p[2], p[3], 0.15, "");
    drawGoal();
    drawScaleBar();
    if (show("show-legend")) drawLegend();
  }

  // Grid lines every 1-2-5 metres, about 60 px or more apart, labelled along the edges.
  function drawMetricGrid() {
    const target = 60 / view.scale, p = Math.pow(10, Math.floor(Math.log10(target)));
    const step = [1, 2, 5, 10].map((k) => k * p).find((v) => v >= target);
    const w = canvas.width / dpr(), h = canvas.height / dpr();
    const [x0, y1] = toWorld(0, 0), [x1, y0] = toWorld(w, h);
    ctx.strokeStyle = "rgba(0,40,160,0.28)"; ctx.lineWidth = 1; ctx.fillStyle = "rgba(0,30,120,0.85)";
    ctx.font = "10px sans-serif";
    ctx.beginPath();
    const label = (v) => (Math.abs(v) < 1e-9 ? "0" : +v.toFixed(3)) + " m";
    for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) {
      const [sx] = toScreen(x, 0); ctx.moveTo(sx, 0); ctx.lineTo(sx, h);
    }
    for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) {
      const [, sy] = toScreen(0, y); ctx.moveTo(0, sy); ctx.lineTo(w, sy);
    }
    ctx.stroke();
    for (let x = Math.ceil(x0 / step) * step; x <= x1; x += step) ctx.fillText(label(x), toScreen(x, 0)[0] + 2, h - 34);
    for (let y = Math.ceil(y0 / step) * step; y <= y1; y += step) ctx.fillText(label(y), w - 44, toScreen(0, y)[1] - 2);
  }

  // A frame's axes: x red, y green, ``len`` metres (at least 24 px), at pose (x, y, th).
  function drawAxes(x, y, th, len, name) {
    const [sx, sy] = toScreen(x, y), L = Math.max(24, len * view.scale);
    const arrow = (dx, dy, color, text) => {
      const ex = sx + dx * L, ey = sy - dy * L;
      ctx.strokeStyle = color; ctx.fillStyle = color; ctx.lineWidth = 2;
      ctx.beginPath(); ctx.moveTo(sx, sy); ctx.lineTo(ex, ey); ctx.stroke();
      const a = Math.atan2(ey - sy, ex - sx);
      ctx.beginPath(); ctx.moveTo(ex, ey);
      ctx.lineTo(ex - 7 * Math.cos(a - 0.4), ey - 7 * Math.sin(a - 0.4));
      ctx.lineTo(ex - 7 * Math.cos(a + 0.4), ey - 7 * Math.sin(a + 0.4)); ctx.fill();
      if (text) { ctx.font = "bold 11px sans-serif"; ctx.fillText(text, ex + 3, ey - 3); }
    };
    arrow(Math.cos(th), Math.sin(th), "#e00000", name ? "x" : "");
    arrow(-Math.sin(th), Math.cos(th), "#00a000", name ? "y" : "");
    if (name) { ctx.fillStyle = "#000"; ctx.font = "11px sans-serif"; ctx.fillText(name, sx + 4, sy + 13); }
  }

  // The legend (top right): each thing drawn now, in its colour.
  function drawLegend() {
    const show = (id) => $(id).checked;
    const rows = [];
    if (S.rays && show("show-laser")) rows.push(["dot", LAYER.laser, `laser returns (${S.rays.length / 4})`]);
    if (S.particles && show("show-particles")) rows.push(["dot", LAYER.particle, `particles (${S.particles.length / 4}, size = weight)`]);
    if (S.path && S.path.length >= 6 && show("show-path")) rows.push(["line", LAYER.path, `path (${S.path.length / 3} poses)`]);
    if (S.frontiers && S.frontiers.length && show("show-frontiers")) rows.push(["box", LAYER.frontier, "frontier cells"]);
    for (const ch of ["TRUE_POSE", "ODOMETRY", "SLAM_POSE"]) {
      const t = S.traces[ch];
      if (S.poses[ch] && (!t || t.show)) rows.push(["robot", COLORS[ch], ch]);
    }
    if (S.goal) rows.push(["x", LAYER.goal, "goal"]);
    for (const a of S.alerts) rows.push(["ring", LAYER[a.kind] || LAYER.collision, a.kind]);
    if (!rows.length) return;
    const w = canvas.width / dpr(), bw = 210, bh = 8 + 15 * rows.length;
    ctx.fillStyle = "rgba(255,255,255,0.88)"; ctx.fillRect(w - bw - 8, 8, bw, bh);
    ctx.strokeStyle = "#999"; ctx.lineWidth = 1; ctx.strokeRect(w - bw - 8 + 0.5, 8.5, bw, bh);
    ctx.font = "11px sans-serif";
    rows.forEach(([kind, color, text], i) => {
      const x = w - bw, y = 20 + 15 * i;
      ctx.fillStyle = color; ctx.strokeStyle = color; ctx.lineWidth = 2;
      if (kind === "dot") ctx.fillRect(x + 4, y - 5, 5, 5);
      else if (kind === "box") ctx.fillRect(x + 2, y - 7, 8, 8);
      else if (kind === "line") { ctx.beginPath(); ctx.moveTo(x, y - 3); ctx.lineTo(x + 12, y - 3); ctx.stroke(); }
      else if (kind === "robot") { ctx.beginPath(); ctx.moveTo(x + 12, y - 3); ctx.lineTo(x + 1, y + 1); ctx.lineTo(x + 1, y - 8); ctx.closePath(); ctx.stroke(); }
      else if (kind === "x") { ctx.beginPath(); ctx.moveTo(x + 1, y - 8); ctx.lineTo(x + 10, y + 1); ctx.moveTo(x + 10, y - 8); ctx.lineTo(x + 1, y + 1); ctx.stroke(); }
      else if (kind === "ring") { ctx.beginPath(); ctx.arc(x + 6, y - 3, 5, 0, 2 * Math.PI); ctx.stroke(); }
      ctx.fillStyle = "#111"; ctx.fillText(text, x + 18, y);
    });
  }

  function drawGrid(image, m) {
    worldTransform();
    // The image's row 0 is y = origin_y: the flipped transform puts it at the bottom.
    ctx.drawImage(image, m.origin_x, m.origin_y, m.width * m.meters_per_cell, m.height * m.meters_per_cell);
  }

  function drawFrontiers() {
    const f = S.frontiers, cell = Math.max(2, (S.map ? S.map.meta.meters_per_cell : 0.05) * view.scale);
    ctx.fillStyle = "#e000e0";
    ctx.beginPath();
    for (let i = 0; i < f.length; i += 2) {
      const [sx, sy] = toScreen(f[i], f[i + 1]);
      ctx.rect(sx - cell / 2, sy - cell / 2, cell, cell);
    }
    ctx.fill();
  }

  function drawPath() {
    const p = S.path;
    if (p.length < 3) return;
    ctx.strokeStyle = "#228b22"; ctx.fillStyle = "#228b22"; ctx.lineWidth = 2;
    ctx.beginPath();
    for (let i = 0; i < p.length; i += 3) {
      const [sx, sy] = toScreen(p[i], p[i + 1]);
      if (i === 0) ctx.moveTo(sx, sy); else ctx.lineTo(sx, sy);
    }
    ctx.stroke();
    ctx.beginPath();
    for (let i = 0; i < p.length; i += 3) {
      const [sx, sy] = toScreen(p[i], p[i + 1]);
      ctx.rect(sx - 2.5, sy - 2.5, 5, 5);
    }
    ctx.fill();
  }

  function drawTraces() {
    for (const ch in S.traces) {
      const t = S.traces[ch];
      if (!t.show || t.n < 1) continue;
      ctx.strokeStyle = COLORS[ch] || "#00aaaa"; ctx.lineWidth = 1.5;
      ctx.beginPath();
      for (let i = 0; i < t.n; i++) {
        const [sx, sy] = toScreen(t.pts[2 * i], t.pts[2 * i + 1]);
        if (i === 0) ctx.moveTo(sx, sy); else ctx.lineTo(sx, sy);
      }
      const p = S.poses[ch];
      if (p) { const [sx, sy] = toScreen(p[1], p[2]); ctx.lineTo(sx, sy); }
      ctx.stroke();
    }
  }

  // Particles in their own colour; weight (relative to the heaviest) as size and opacity,
  // drawn in four weight classes, light first so that the heavy ones stay on top.
  function drawParticles() {
    const p = S.particles;
    let wmax = 0;
    for (let i = 3; i < p.length; i += 4) if (p[i] > wmax) wmax = p[i];
    const classes = [[], [], [], []];
    for (let i = 0; i < p.length; i += 4) {
      const rel = wmax > 0 ? p[i + 3] / wmax : 1;
      classes[Math.min(3, Math.floor(Math.sqrt(Math.max(0, rel)) * 4))].push(i);
    }
    classes.forEach((idx, k) => {
      if (!idx.length) return;
      const size = 2 + k, alpha = 0.45 + 0.18 * k;
      ctx.fillStyle = LAYER.particle; ctx.globalAlpha = alpha;
      ctx.beginPath();
      for (const i of idx) {
        const [sx, sy] = toScreen(p[i], p[i + 1]);
        ctx.rect(sx - size / 2, sy - size / 2, size, size);
      }
      ctx.fill();
    });
    ctx.globalAlpha = 1;
  }

  // The laser: a point at each return; the rays themselves when asked (faint).
  function drawRays(lines) {
    const r = S.rays;
    if (lines) {
      ctx.strokeStyle = LAYER.ray; ctx.lineWidth = 1;
      ctx.beginPath();
      for (let i = 0; i < r.length; i += 4) {
        const [x0, y0] = toScreen(r[i], r[i + 1]);
        const [x1, y1] = toScreen(r[i + 2], r[i + 3]);
        ctx.moveTo(x0, y0); ctx.lineTo(x1, y1);
      }
      ctx.stroke();
    }
    ctx.fillStyle = LAYER.laser;
    ctx.beginPath();
    for (let i = 0; i < r.length; i += 4) {
      const [x1, y1] = toScreen(r[i + 2], r[i + 3]);
      ctx.rect(x1 - 1.5, y1 - 1.5, 3, 3);
    }
    ctx.fill();
  }

  function drawRobots() {
    const radius = S.hello ? S.hello.robot.radius : 0.1;
    for (const ch of ["TRUE_POSE", "ODOMETRY", "SLAM_POSE"]) {
      const p = S.poses[ch], t = S.traces[ch];
      if (!p || (t && !t.show)) continue;
      const [sx, sy] = toScreen(p[1], p[2]);
      const r = Math.max(6, radius * view.scale), th = p[3];
      ctx.save();
      ctx.translate(sx, sy); ctx.rotate(-th);
      ctx.beginPath();
      ctx.moveTo(r, 0); ctx.lineTo(-0.7 * r, 0.6 * r); ctx.lineTo(-0.7 * r, -0.6 * r); ctx.closePath();
      // See-through bodies: the particles under them stay visible.
      ctx.fillStyle = BODY[ch]; ctx.strokeStyle = COLORS[ch]; ctx.lineWidth = 2;
      ctx.globalAlpha = 0.15; ctx.fill(); ctx.globalAlpha = 1; ctx.stroke();
      ctx.restore();
    }
    for (const a of S.alerts) {
      const p = S.poses[a.pose];
      if (!p) continue;
      const [sx, sy] = toScreen(p[1], p[2]);
      ctx.strokeStyle = LAYER[a.kind] || LAYER.collision; ctx.lineWidth = 3;
      ctx.beginPath(); ctx.arc(sx, sy, Math.max(10, radius * view.scale * 1.4), 0, 2 * Math.PI); ctx.stroke();
    }
  }

  function drawGoal() {
    if (!S.goal) return;
    const [sx, sy] = toScreen(S.goal[0], S.goal[1]);
    ctx.strokeStyle = "#00ffff"; ctx.lineWidth = 2;
    ctx.beginPath();
    ctx.moveTo(sx - 7, sy - 7); ctx.lineTo(sx + 7, sy + 7);
    ctx.moveTo(sx + 7, sy - 7); ctx.lineTo(sx - 7, sy + 7);
    ctx.stroke();
  }

  function drawScaleBar() {
    // The longest 1-2-5 length under about 120 px.
    const target = 120 / view.scale;
    const p = Math.pow(10, Math.floor(Math.log10(target)));
    const len = [5, 2, 1].map((k) => k * p).find((v) => v <= target) || p;
    const px = len * view.scale, h = canvas.height / dpr();
    ctx.fillStyle = "rgba(255,255,255,0.85)";
    ctx.fillRect(10, h - 28, px + 12, 20);
    ctx.fillStyle = "#000";
    ctx.fillRect(16, h - 16, px, 4);
    ctx.font = "11px sans-serif";
    ctx.fillText(len >= 1 ? len + " m" : Math.round(len * 100) + " cm", 18, h - 19);
  }

  // ----- traces, exploration, status -----------------------------------------------------
  function setupTraces(channels) {
    const box = $("traces");
    box.textContent = "";
    for (const ch of channels) {
      const label = document.createElement("label");
      const input = document.createElement("input");
      input.type = "checkbox"; input.checked = true; input.id = "trace-" + ch;
      input.addEventListener("change", () => {
        (S.traces[ch] || (S.traces[ch] = {pts: new Float32Array(4096), n: 0, show: true})).show = input.checked;
        dirty = true;
      });
      const sw = document.createElement("span");
      sw.className = "swatch"; sw.style.background = COLORS[ch] || "#0aa";
      label.append(input, " ", sw, ch);
      label.style.color = COLORS[ch];
      box.append(label);
    }
  }

  function setupExploration(states) {
    const list = $("exploration");
    list.textContent = "";
    states.forEach((name, i) => {
      const li = document.createElement("li");
      li.id = "state-" + i; li.textContent = name;
      list.append(li);
    });
  }

  function updateExplorationList() {
    const states = (S.exploration && S.exploration.states) || {};
    for (const li of $("exploration").children) {
      const i = li.id.slice(6);
      li.className = i in states ? "s" + states[i] : "";
    }
  }

  function updateExplorationButtons() {
    const ok = !!(S.hello && S.hello.can_drive && S.exploration && S.exploration.available);
    for (const id of ["explore-start", "explore-stop", "explore-reset"]) $(id).disabled = !ok;
    $("explore-note").hidden = ok;
    $("explore-note").textContent = S.hello && !S.hello.can_drive ? "replaying a log: nothing is sent"
      : "no exploration node on the bus (no EXPLORATION_STATUS)";
  }

  function updateAlerts() {
    const el = $("alerts");
    el.hidden = !S.alerts.length;
    el.textContent = S.alerts.map((a) => a.message).join(" \u00b7 ");
  }

  function fmtPose(p) {
    return p ? `(${p[1].toFixed(2)}, ${p[2].toFixed(2)}, ${p[3].toFixed(2)})` : "-";
  }

  function updateStatusPoses() {
    $("status-poses").textContent =
      `odom ${fmtPose(S.poses.ODOMETRY)}  slam ${fmtPose(S.poses.SLAM_POSE)}  true ${fmtPose(S.poses.TRUE_POSE)}`;
    $("status-rate").textContent = rate().toFixed(1) + " updates/s";
    const r = S.replay, c = S.clock;
    $("status-time").textContent = r ? `t ${r.t.toFixed(1)} / ${r.duration.toFixed(1)} s ${r.speed}x`
      : c && c.utime !== null ? `t ${((c.utime - c.t0) / 1e6).toFixed(1)} s` : "t -";
  }

  function updateMouse(sx, sy) {
    const [x, y] = toWorld(sx, sy);
    $("status-mouse").textContent = `(${x.toFixed(2)}, ${y.toFixed(2)}) m`;
    if (!S.map) { $("status-cell").textContent = "no map"; return; }
    const m = S.map.meta;
    const cx = Math.trunc((x - m.origin_x) / m.meters_per_cell);
    const cy = Math.trunc((y - m.origin_y) / m.meters_per_cell);
    const inside = x >= m.origin_x && y >= m.origin_y && cx < m.width && cy < m.height;
    $("status-cell").textContent = inside
      ? `cell (${cx}, ${cy}) log-odds ${S.map.cells[cy * m.width + cx]}` : "outside the map";
  }

  // ----- plots ---------------------------------------------------------------------------
  // A 1-2-2.5-5 step giving about n (at least 2) intervals over span.
  function niceStep(span, n) {
    const raw = span / n, p = Math.pow(10, Math.floor(Math.log10(raw)));
    const step = [1, 2, 2.5, 5, 10].map((k) => k * p).find((v) => v >= raw);
    return span / step < 2 ? step / 2 : step;
  }

  function drawPlots() {
    const c = S.clock, now = c && c.utime !== null ? (c.utime - c.t0) / 1e6 : null;
    for (const spec of PLOTS) drawPlot($(spec.id), spec, now);
  }

  // One plot: the last PLOT_WINDOW_S seconds to the newest stamp; y axis with ticks in the
  // quantity's unit, x axis in seconds before now, a legend; a line breaks where samples
  // are missing (a gap of over 0.5 s and 5 typical sample spacings).
  function drawPlot(c, spec, now) {
    const k = dpr(), g = c.getContext("2d"), w = c.width / k, h = c.height / k;
    g.setTransform(k, 0, 0, k, 0, 0);
    g.clearRect(0, 0, w, h);
    const L = 40, R = 14, T = 16, B = 16, pw = w - L - R, ph = h - T - B;
    g.font = "10px sans-serif"; g.fillStyle = "#222"; g.textBaseline = "alphabetic";
    g.fillText(`${spec.title} (${spec.unit})`, 3, 11);
    const have = spec.series.filter(([name]) => S.series[name] && S.series[name].length >= 2);
    const axes = {title: spec.title, unit: spec.unit, xticks: [], yticks: [], lines: 0, segments: 0};
    api.plotAxes[spec.id] = axes;
    g.strokeStyle = "#888"; g.lineWidth = 1;
    g.strokeRect(L + 0.5, T + 0.5, pw, ph);
    if (!have.length || now === null) {
      g.fillStyle = "#777"; g.textAlign = "center";
      const lines = ["no data on the bus", ...new Set(spec.series.map((s) => s[4]))];
      lines.forEach((text, i) => g.fillText(text, L + pw / 2, T + ph / 2 - 6 * (lines.length - 1) + 12 * i + 3, pw - 4));
      g.textAlign = "left";
      axes.empty = true;
      return;
    }
    const t0 = now - PLOT_WINDOW_S;
    let vmax = spec.floor;
    for (const [name] of have) {
      const s = S.series[name];
      for (let i = 0; i < s.length; i += 2) if (s[i] >= t0) vmax = Math.max(vmax, Math.abs(s[i + 1]));
    }
    const hi = vmax * 1.05;
    const ylo = spec.symmetric ? -hi : 0;
    const X = (t) => L + (t - t0) / PLOT_WINDOW_S * pw, Y = (v) => T + ph - (v - ylo) / (hi - ylo) * ph;
    // y ticks
    const ys = niceStep(hi - ylo, 4);
    g.fillStyle = "#444"; g.textAlign = "right"; g.strokeStyle = "#e4e4e4";
    for (let v = Math.ceil(ylo / ys) * ys; v <= hi + 1e-12; v += ys) {
      const y = Y(v);
      g.beginPath(); g.moveTo(L, y); g.lineTo(L + pw, y); g.stroke();
      const text = +v.toPrecision(3) + "";
      g.fillText(text, L - 3, y + 3);
      axes.yticks.push(+v.toPrecision(3));
    }
    // x ticks: seconds before now
    g.textAlign = "center";
    for (let dt = 0; dt <= PLOT_WINDOW_S; dt += 5) {
      const x = X(now - dt);
      g.beginPath(); g.moveTo(x, T); g.lineTo(x, T + ph); g.stroke();
      g.fillText(dt === 0 ? "now" : `-${dt} s`, x, h - 4);
      axes.xticks.push(dt === 0 ? 0 : -dt);
    }
    g.textAlign = "left";
    if (spec.symmetric) { g.strokeStyle = "#aaa"; g.beginPath(); g.moveTo(L, Y(0)); g.lineTo(L + pw, Y(0)); g.stroke(); }
    g.save(); g.beginPath(); g.rect(L, T, pw, ph); g.clip();
    for (const [name, color, dash] of have) {
      const s = S.series[name];
      let first = 0;
      while (first < s.length && s[first] < t0 - 1) first += 2;
      const gaps = [];
      for (let i = first + 2; i < s.length; i += 2) gaps.push(s[i] - s[i - 2]);
      gaps.sort((a, b) => a - b);
      const typical = gaps.length ? gaps[Math.floor(gaps.length / 2)] : 0.1;
      const gapLimit = Math.max(0.5, 5 * typical);
      g.strokeStyle = color; g.setLineDash(dash); g.lineWidth = 1.5;
      g.beginPath();
      let segments = 0;
      for (let i = first; i < s.length; i += 2) {
        const x = X(s[i]), y = Y(s[i + 1]);
        if (i === first || s[i] - s[i - 2] > gapLimit) { g.moveTo(x, y); segments++; } else g.lineTo(x, y);
      }
      g.stroke();
      axes.lines++; axes.segments += segments;
    }
    g.restore();
    g.setLineDash([]);
    // The legend, inside the plot's top left corner.
    let lw = 8;
    for (const [, , , label] of spec.series) lw += g.measureText(label).width + 24;
    g.fillStyle = "rgba(255,255,255,0.85)"; g.fillRect(L + 2, T + 2, lw, 13);
    let lx = L + 6;
    for (const [, color, dash, label] of spec.series) {
      g.strokeStyle = color; g.setLineDash(dash); g.lineWidth = 1.5;
      g.beginPath(); g.moveTo(lx, T + 9); g.lineTo(lx + 14, T + 9); g.stroke(); g.setLineDash([]);
      g.fillStyle = "#222"; g.fillText(label, lx + 17, T + 12);
      lx += g.measureText(label).width + 24;
    }
    axes.legend = spec.series.map((x) => x[3]);
  }

  // ----- replay --------------------------------------------------------------------------
  let seeking = false, seekPending = null, seekTimer = null;

  function updateReplay(r) {
    S.replay = r;
    $("replay-play").textContent = r.playing ? "Pause" : "Play";
    // Every page shows the server's speed, whoever set it and whenever the page opened.
    const sel = $("replay-speed"), value = String(r.speed);
    if (![...sel.options].some((o) => o.value === value)) sel.add(new Option(value + "x", value));
    if (document.activeElement !== sel) sel.value = value;
    const slider = $("replay-time");
    slider.max = r.duration.toFixed(2);
    if (!seeking) slider.value = r.t.toFixed(2);
    $("replay-label").textContent = `${r.t.toFixed(1)} / ${r.duration.toFixed(1)} s  ${r.file}`;
  }

  function flushSeek() {
    seekTimer = null;
    if (seekPending !== null) { send({type: "replay", action: "seek", t: seekPending}); seekPending = null; }
  }

  // ----- input ---------------------------------------------------------------------------
  const keys = new Set();
  const DRIVE_KEYS = {ArrowUp: [1, 0], w: [1, 0], W: [1, 0], ArrowDown: [-1, 0], s: [-1, 0], S: [-1, 0],
                      ArrowLeft: [0, 1], a: [0, 1], A: [0, 1], ArrowRight: [0, -1], d: [0, -1], D: [0, -1]};
  let driving = false;

  function typing(e) {
    const t = e.target;
    return t && (t.tagName === "INPUT" && t.type === "text" || t.tagName === "TEXTAREA" || t.tagName === "SELECT");
  }

  function driveState() {
    let f = 0, t = 0;
    for (const k of keys) { const d = DRIVE_KEYS[k]; if (d) { f += d[0]; t += d[1]; } }
    return [Math.max(-1, Math.min(1, f)), Math.max(-1, Math.min(1, t))];
  }

  function sendDrive() {
    const [f, t] = driveState();
    send({type: "drive", forward: f, turn: t, speed: parseFloat($("speed").value),
          trim: parseFloat($("trim").value) / 100});
  }

  function stopAll() {
    keys.clear(); driving = false;
    send({type: "stop"});
  }

  document.addEventListener("keydown", (e) => {
    if (typing(e)) return;
    if (e.key === " " || e.key === "Escape" || e.key === "x") { e.preventDefault(); stopAll(); return; }
    if (e.key in DRIVE_KEYS) {
      e.preventDefault();
      if (!keys.has(e.key)) { keys.add(e.key); driving = true; sendDrive(); }
    }
  });
  document.addEventListener("keyup", (e) => {
    if (!(e.key in DRIVE_KEYS) || !keys.has(e.key)) return;
    keys.delete(e.key);
    sendDrive();  // the remaining keys, or zero speeds when none
    if (!keys.size) driving = false;
  });
  window.addEventListener("blur", () => { if (driving) { keys.clear(); driving = false; sendDrive(); } });
  // The velocity controller stops the wheels when commands stop coming: repeat while held.
  setInterval(() => { if (driving) sendDrive(); }, 100);

  let drag = null;
  canvas.addEventListener("mousedown", (e) => {
    drag = {x: e.offsetX, y: e.offsetY, cx: view.cx, cy: view.cy, moved: false};
    canvas.focus();
  });
  canvas.addEventListener("mousemove", (e) => {
    updateMouse(e.offsetX, e.offsetY);
    if (!drag) return;
    const dx = e.offsetX - drag.x, dy = e.offsetY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 4) drag.moved = true;
    if (drag.moved) {
      $("follow").checked = view.follow = false;
      view.touched = true;
      view.cx = drag.cx - dx / view.scale; view.cy = drag.cy + dy / view.scale;
      dirty = true;
    }
  });
  window.addEventListener("mouseup", (e) => {
    if (!drag) return;
    const wasClick = !drag.moved && e.target === canvas;
    drag = null;
    if (!wasClick) return;
    const [x, y] = toWorld(e.offsetX, e.offsetY);
    S.goal = [x, y];
    dirty = true;
    if (e.shiftKey || e.ctrlKey) send({type: "odometry_goal", x: x, y: y});
    else send({type: "goal", x: x, y: y});
  });
  canvas.addEventListener("wheel", (e) => {
    e.preventDefault();
    const [wx, wy] = toWorld(e.offsetX, e.offsetY);
    view.scale = Math.max(2, Math.min(2000, view.scale * Math.pow(1.0015, -e.deltaY)));
    view.touched = true;
    // Keep the point under the cursor where it is.
    const [nx, ny] = toWorld(e.offsetX, e.offsetY);
    view.cx += wx - nx; view.cy += wy - ny;
    dirty = true;
  }, {passive: false});

  for (const id of ["show-map", "show-laser", "show-rays", "show-particles", "show-path", "show-distances",
                    "show-frontiers", "show-grid", "show-axes", "show-legend"]) {
    $(id).addEventListener("change", () => { dirty = true; });
  }
  // The distance layer is as large as the map: the server sends it only to pages that draw it.
  $("show-distances").addEventListener("change", (e) => send({type: "layers", distance: e.target.checked}));
  $("follow").addEventListener("change", (e) => { view.follow = e.target.checked; if (view.follow) follow(); dirty = true; });
  $("fit").addEventListener("click", () => { view.touched = false; fitView(); });
  for (const id of ["speed", "trim"]) {
    const el = $(id), out = $(id + "-out");
    el.addEventListener("input", () => { out.textContent = id === "speed" ? (+el.value).toFixed(2) : el.value; });
    el.addEventListener("change", () => el.blur());  // so that the arrow keys drive, not slide
  }
  $("stop").addEventListener("click", stopAll);
  $("clear-traces").addEventListener("click", () => {
    for (const ch in S.traces) S.traces[ch].n = 0;
    dirty = true;
  });
  $("explore-start").addEventListener("click", () => send({type: "exploration", command: "start"}));
  $("explore-stop").addEventListener("click", () => send({type: "exploration", command: "stop"}));
  $("explore-reset").addEventListener("click", () => send({type: "exploration", command: "reset"}));
  $("save-map").addEventListener("click", () => send({type: "save_map", name: $("map-name").value.trim()}));
  $("replay-play").addEventListener("click", () =>
    send({type: "replay", action: S.replay && S.replay.playing ? "pause" : "play"}));
  $("replay-speed").addEventListener("change", (e) => {
    send({type: "replay", action: "speed", speed: parseFloat(e.target.value)});
    e.target.blur();
  });
  const slider = $("replay-time");
  slider.addEventListener("input", () => {
    seeking = true;
    seekPending = parseFloat(slider.value);
    if (!seekTimer) seekTimer = setTimeout(flushSeek, 100);
  });
  slider.addEventListener("change", () => { seeking = false; flushSeek(); slider.blur(); });

  window.addEventListener("resize", resize);
  resize();
  connect();
  requestAnimationFrame(draw);
})();
