// botgui in the browser: draws the frames the botlab GUI server sends and sends the
// operator's requests back. Frames are binary (see botlab/gui/protocol.py): "BLG1", a uint32
// header length, the JSON header, then little-endian arrays the header's "blobs" list names.
// World frame: x right, y up on screen, metres; theta counter-clockwise.
(function () {
  "use strict";

  const COLORS = {TRUE_POSE: "#ff9900", ODOMETRY: "#e02020", SLAM_POSE: "#3050e0"};
  const BODY = {TRUE_POSE: "#888888", ODOMETRY: "#e02020", SLAM_POSE: "#f0d000"};
  const PLOT_WINDOW_S = 20;
  const $ = (id) => document.getElementById(id);
  const canvas = $("canvas");
  const ctx = canvas.getContext("2d");

  // ----- state ---------------------------------------------------------------------------
  const S = {
    hello: null, connected: false,
    map: null, mapImage: null, distance: null, distanceImage: null, frontiers: null,
    rays: null, particles: null, path: null,
    traces: {}, poses: {}, exploration: {states: {}, last: null},
    command: null, wheels: null, poseError: null, replay: null,
    goal: null,
  };
  const view = {scale: 40, cx: 0, cy: 0, touched: false, follow: false};
  const plots = {v: [], w: [], mv: [], mw: [], eSlam: [], eOdom: []};
  const lastSample = {command: null, wheels: null, error: null};
  const frameTimes = [];
  let dirty = true;

  // For tests and tools: counters and coordinate helpers.
  const api = window.botgui = {
    frames: 0, replies: [], state: S, view: view,
    frameMs: 0, renderMs: 0,  // smoothed time the page spends per frame and per drawing
    fps: () => rate(),
    worldToClient: (x, y) => {
      const r = canvas.getBoundingClientRect();
      const [sx, sy] = toScreen(x, y);
      return [r.left + sx, r.top + sy];
    },
    ready: false,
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
    S.poses = header.poses || {};
    S.exploration = header.exploration || S.exploration;
    S.command = header.command; S.wheels = header.wheels; S.poseError = header.pose_error;
    if (header.replay) updateReplay(header.replay);
    samplePlots();
    updateExplorationList();
    updateStatusPoses();
    api.frames++;
    api.seq = header.seq;
    const now = performance.now();
    frameTimes.push(now);
    while (frameTimes.length && frameTimes[0] < now - 2000) frameTimes.shift();
    // Without a map to fit, keep the robot in view until the operator moves the view.
    if (view.follow || (!S.map && !view.touched)) follow();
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
    for (const k in plots) plots[k].length = 0;
    lastSample.command = lastSample.wheels = lastSample.error = null;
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
    }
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
    const w = Math.max(1, (x1 - x0 + 1) * mpc), h = Math.max(1, (y1 - y0 + 1) * mpc);
    const r = canvas.getBoundingClientRect();
    view.scale = Math.max(2, Math.min(r.width / w, r.height / h) * 0.85);
    view.cx = m.origin_x + (x0 + x1 + 1) / 2 * mpc; view.cy = m.origin_y + (y0 + y1 + 1) / 2 * mpc;
    dirty = true;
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
    const r = canvas.getBoundingClientRect();
    const k = dpr();
    canvas.width = Math.max(1, Math.round(r.width * k));
    canvas.height = Math.max(1, Math.round(r.height * k));
    dirty = true;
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
    if (S.frontiers && show("show-frontiers")) drawFrontiers();
    if (S.path && show("show-path")) drawPath();
    drawTraces();
    if (S.rays && show("show-laser")) drawRays();
    if (S.particles && show("show-particles")) drawParticles();
    drawRobots();
    drawGoal();
    drawScaleBar();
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

  function drawParticles() {
    const p = S.particles;
    ctx.fillStyle = "rgba(220,0,0,0.7)";
    ctx.beginPath();
    for (let i = 0; i < p.length; i += 4) {
      const [sx, sy] = toScreen(p[i], p[i + 1]);
      ctx.rect(sx - 1, sy - 1, 2, 2);
    }
    ctx.fill();
  }

  function drawRays() {
    const r = S.rays;
    ctx.strokeStyle = "rgba(0,200,0,0.5)"; ctx.lineWidth = 1;
    ctx.beginPath();
    for (let i = 0; i < r.length; i += 4) {
      const [x0, y0] = toScreen(r[i], r[i + 1]);
      const [x1, y1] = toScreen(r[i + 2], r[i + 3]);
      ctx.moveTo(x0, y0); ctx.lineTo(x1, y1);
    }
    ctx.stroke();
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
      ctx.fillStyle = BODY[ch]; ctx.strokeStyle = COLORS[ch]; ctx.lineWidth = 2;
      ctx.fill(); ctx.stroke();
      ctx.restore();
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

  function fmtPose(p) {
    return p ? `(${p[1].toFixed(2)}, ${p[2].toFixed(2)}, ${p[3].toFixed(2)})` : "-";
  }

  function updateStatusPoses() {
    $("status-poses").textContent =
      `odom ${fmtPose(S.poses.ODOMETRY)}  slam ${fmtPose(S.poses.SLAM_POSE)}  true ${fmtPose(S.poses.TRUE_POSE)}`;
    $("status-rate").textContent = rate().toFixed(1) + " updates/s";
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
  function push(series, t, v) {
    series.push([t, v]);
    while (series.length && series[0][0] < t - PLOT_WINDOW_S) series.shift();
  }

  function samplePlots() {
    if (S.command && S.command[0] !== lastSample.command) {
      lastSample.command = S.command[0];
      push(plots.v, S.command[0] / 1e6, S.command[1]); push(plots.w, S.command[0] / 1e6, S.command[2]);
    }
    if (S.wheels && S.wheels[0] !== lastSample.wheels) {
      lastSample.wheels = S.wheels[0];
      push(plots.mv, S.wheels[0] / 1e6, S.wheels[1]); push(plots.mw, S.wheels[0] / 1e6, S.wheels[2]);
    }
    const e = S.poseError;
    if (e && e.utime !== lastSample.error) {
      lastSample.error = e.utime;
      if ("SLAM_POSE" in e) push(plots.eSlam, e.utime / 1e6, e.SLAM_POSE);
      if ("ODOMETRY" in e) push(plots.eOdom, e.utime / 1e6, e.ODOMETRY);
    }
    drawPlot($("plot-speed"), [[plots.v, "#1f5fbf", []], [plots.mv, "#1f5fbf", [4, 3]],
                               [plots.w, "#c03030", []], [plots.mw, "#c03030", [4, 3]]], true);
    drawPlot($("plot-error"), [[plots.eSlam, COLORS.SLAM_POSE, []], [plots.eOdom, COLORS.ODOMETRY, []]], false);
  }

  function drawPlot(c, series, symmetric) {
    const g = c.getContext("2d"), w = c.width, h = c.height;
    g.clearRect(0, 0, w, h);
    let tmax = -Infinity, vmax = 1e-3;
    for (const [s] of series) for (const [t, v] of s) { tmax = Math.max(tmax, t); vmax = Math.max(vmax, Math.abs(v)); }
    if (!isFinite(tmax)) return;
    const y0 = symmetric ? h / 2 : h - 2, ky = symmetric ? (h / 2 - 4) / vmax : (h - 6) / vmax;
    g.strokeStyle = "#ccc"; g.setLineDash([]);
    g.beginPath(); g.moveTo(0, y0); g.lineTo(w, y0); g.stroke();
    for (const [s, color, dash] of series) {
      if (s.length < 2) continue;
      g.strokeStyle = color; g.setLineDash(dash); g.lineWidth = 1.5;
      g.beginPath();
      s.forEach(([t, v], i) => {
        const x = w - (tmax - t) / PLOT_WINDOW_S * w, y = y0 - v * ky;
        if (i === 0) g.moveTo(x, y); else g.lineTo(x, y);
      });
      g.stroke();
    }
    g.setLineDash([]); g.fillStyle = "#555"; g.font = "10px sans-serif";
    g.fillText("±" + vmax.toPrecision(2), 3, 10);
  }

  // ----- replay --------------------------------------------------------------------------
  let seeking = false, seekPending = null, seekTimer = null;

  function updateReplay(r) {
    S.replay = r;
    $("replay-play").textContent = r.playing ? "Pause" : "Play";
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

  for (const id of ["show-map", "show-laser", "show-particles", "show-path", "show-distances", "show-frontiers"]) {
    $(id).addEventListener("change", () => { dirty = true; });
  }
  // The distance layer is as large as the map: the server sends it only to pages that draw it.
  $("show-distances").addEventListener("change", (e) => send({type: "layers", distance: e.target.checked}));
  $("follow").addEventListener("change", (e) => { view.follow = e.target.checked; if (view.follow) follow(); dirty = true; });
  $("fit").addEventListener("click", () => { view.touched = false; fitMap(); });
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
  $("replay-speed").addEventListener("change", (e) =>
    send({type: "replay", action: "speed", speed: parseFloat(e.target.value)}));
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
