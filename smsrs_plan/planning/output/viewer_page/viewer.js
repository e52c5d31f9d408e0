// smsrs-plan's plan.html: the satellite (plotly.js gl3d) and the plan's curves on one time
// cursor. The data (positions in metres in the inertial frame, angles in degrees) is the JSON
// of smsrs_plan/planning/output/viewer.py page_data; window.smsrsPlan is what a test reads.
(function () {
  "use strict";
  const errors = [];
  window.addEventListener("error", (ev) => errors.push(String(ev.message)));
  function nest(flat, shape) {
    if (shape.length === 1) return flat;
    const step = flat.length / shape[0];
    return Array.from({ length: shape[0] }, (_, i) => nest(flat.slice(i * step, (i + 1) * step), shape.slice(1)));
  }
  function unpack(v) { // viewer.py _packed: little-endian float32, base64
    if (v === null || typeof v !== "object" || v.f32 === undefined) return v;
    const bytes = Uint8Array.from(atob(v.f32), (c) => c.charCodeAt(0));
    return nest(Array.from(new Float32Array(bytes.buffer)), v.shape);
  }
  const D = JSON.parse(document.getElementById("smsrs-plan-data").textContent);
  for (const key of ["positions_m", "rotations", "base_position_m", "base_rotation", "q_deg", "qd_deg_s"]) D[key] = unpack(D[key]);
  const N = D.t_s.length;
  const M = D.modules.names.length;
  const SIDE = { base: "#737373", a: "#1f77b4", b: "#ff7f0e" }; // as configuration.png
  const AXIS = ["#d62728", "#2ca02c", "#1f77b4"]; // x, y, z
  const CORNERS = [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1],
                   [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]];
  const TRI = { i: [0, 0, 4, 4, 0, 0, 3, 3, 0, 0, 1, 1],
                j: [1, 2, 5, 6, 1, 5, 2, 6, 3, 7, 2, 6],
                k: [2, 3, 6, 7, 5, 4, 6, 7, 7, 4, 6, 5] };
  const EDGES = [[0, 1], [1, 2], [2, 3], [3, 0], [4, 5], [5, 6], [6, 7], [7, 4],
                 [0, 4], [1, 5], [2, 6], [3, 7]];
  const BASE_AXIS_M = 1.0; // the base frame's axes, as in the film
  const sceneDiv = document.getElementById("scene");
  const chartDiv = document.getElementById("charts");

  // --- geometry ---------------------------------------------------------------------------
  function corners(p, R, edge) {
    const h = edge / 2;
    return CORNERS.map((c) => [0, 1, 2].map(
      (r) => p[r] + h * (R[r][0] * c[0] + R[r][1] * c[1] + R[r][2] * c[2])));
  }
  function cube(k, m) { return corners(D.positions_m[k][m], D.rotations[k][m], D.modules.edges_m[m]); }
  function xyz(points) {
    return { x: points.map((p) => (p === null ? null : p[0])),
             y: points.map((p) => (p === null ? null : p[1])),
             z: points.map((p) => (p === null ? null : p[2])) };
  }
  function edgePoints(k) {
    const out = [];
    for (let m = 0; m < M; m++) {
      const c = cube(k, m);
      for (const [a, b] of EDGES) out.push(c[a], c[b], null);
    }
    return out;
  }
  function frameAxis(p, R, a, length) {
    return [p, [0, 1, 2].map((r) => p[r] + length * R[r][a])];
  }
  function pairPoints(k) {
    const [i, j] = D.clearance.pair[k];
    return [D.positions_m[k][i], D.positions_m[k][j]];
  }

  // --- the 3D scene -------------------------------------------------------------------------
  const idx = { modules: [...Array(M).keys()], edges: M, labels: M + 1, base: [M + 2, M + 3, M + 4],
                pair: M + 5 };
  function dynamicTraces(k) {
    const traces = [];
    for (let m = 0; m < M; m++) traces.push(xyz(cube(k, m)));
    traces.push(xyz(edgePoints(k)));
    traces.push(xyz(D.positions_m[k]));
    for (let a = 0; a < 3; a++) traces.push(xyz(frameAxis(D.base_position_m[k], D.base_rotation[k], a, BASE_AXIS_M)));
    traces.push(xyz(pairPoints(k)));
    return traces;
  }
  function ghost(k, name) { // every module of sample k in one mesh
    const x = [], y = [], z = [], i = [], j = [], kk = [];
    for (let m = 0; m < M; m++) {
      const c = cube(k, m), o = 8 * m;
      for (const p of c) { x.push(p[0]); y.push(p[1]); z.push(p[2]); }
      for (let t = 0; t < 12; t++) { i.push(o + TRI.i[t]); j.push(o + TRI.j[t]); kk.push(o + TRI.k[t]); }
    }
    return { type: "mesh3d", name: `${name} configuration`, x, y, z, i, j, k: kk, opacity: 0.25,
             color: name === "start" ? "#9467bd" : "#17becf", flatshading: true, visible: false,
             hoverinfo: "name", showlegend: true, meta: name };
  }
  function targetTraces() {
    const names = Object.keys(D.targets), out = [];
    if (!names.length) return out;
    if (D.position_only) {
      const pts = names.map((n) => [0, 1, 2].map((r) => D.targets[n][r][3]));
      out.push({ type: "scatter3d", mode: "markers", name: "position targets", ...xyz(pts),
                 marker: { symbol: "x", size: 6, color: "#000" }, meta: "targets", text: names,
                 hoverinfo: "text" });
      return out;
    }
    for (let a = 0; a < 3; a++) {
      const pts = [];
      for (const n of names) {
        const T = D.targets[n], p = [T[0][3], T[1][3], T[2][3]];
        pts.push(...frameAxis(p, T.map((row) => row.slice(0, 3)), a, 0.5), null);
      }
      out.push({ type: "scatter3d", mode: "lines", name: "target frames", ...xyz(pts),
                 line: { color: AXIS[a], width: 5, dash: "dash" }, meta: "targets",
                 hoverinfo: "name", showlegend: a === 0, legendgroup: "targets" });
    }
    return out;
  }
  function sceneRange() {
    const lo = [Infinity, Infinity, Infinity], hi = [-Infinity, -Infinity, -Infinity];
    const grow = (p, r) => { for (let c = 0; c < 3; c++) { lo[c] = Math.min(lo[c], p[c] - r); hi[c] = Math.max(hi[c], p[c] + r); } };
    const r = Math.max(...D.modules.edges_m);
    for (let k = 0; k < N; k++) {
      for (let m = 0; m < M; m++) grow(D.positions_m[k][m], r);
      grow(D.base_position_m[k], BASE_AXIS_M);
    }
    grow([0, 0, 0], BASE_AXIS_M);
    for (const n of Object.keys(D.targets)) grow([0, 1, 2].map((c) => D.targets[n][c][3]), 0.5);
    const half = 0.52 * Math.max(...[0, 1, 2].map((c) => hi[c] - lo[c]));
    return [0, 1, 2].map((c) => [(lo[c] + hi[c]) / 2 - half, (lo[c] + hi[c]) / 2 + half]);
  }
  function buildScene() {
    const dyn = dynamicTraces(0), data = [];
    for (let m = 0; m < M; m++) {
      data.push({ type: "mesh3d", ...dyn[m], ...TRI, color: SIDE[D.modules.sides[m]], flatshading: true,
                  opacity: 1, name: D.modules.names[m], hoverinfo: "name", showlegend: false,
                  meta: "module", lighting: { ambient: 0.55, diffuse: 0.7, specular: 0.1 } });
    }
    data.push({ type: "scatter3d", mode: "lines", ...dyn[M], line: { color: "#262626", width: 2 },
                hoverinfo: "skip", showlegend: false, name: "edges" });
    data.push({ type: "scatter3d", mode: "text", ...dyn[M + 1], text: D.modules.names,
                textfont: { size: 11, color: "#111" }, hoverinfo: "skip", showlegend: false, name: "names" });
    for (let a = 0; a < 3; a++) {
      data.push({ type: "scatter3d", mode: "lines", ...dyn[M + 2 + a], name: "base frame",
                  line: { color: AXIS[a], width: 6 }, hoverinfo: "name", showlegend: a === 0,
                  legendgroup: "base" });
    }
    data.push({ type: "scatter3d", mode: "lines+markers", ...dyn[M + 5], name: "closest moving pair",
                line: { color: "#e00000", width: 6 }, marker: { size: 3, color: "#e00000" },
                hoverinfo: "name" });
    for (let a = 0; a < 3; a++) {
      data.push({ type: "scatter3d", mode: "lines", ...xyz(frameAxis([0, 0, 0], [[1, 0, 0], [0, 1, 0], [0, 0, 1]], a, BASE_AXIS_M)),
                  name: "inertial frame", line: { color: AXIS[a], width: 3, dash: "dash" },
                  hoverinfo: "name", showlegend: a === 0, legendgroup: "inertial" });
    }
    data.push(ghost(0, "start"), ghost(N - 1, "goal"), ...targetTraces());
    const [rx, ry, rz] = sceneRange();
    const axis = (title, range) => ({ title: { text: title }, range, autorange: false });
    const layout = {
      uirevision: "keep", margin: { l: 0, r: 0, t: 0, b: 0 }, showlegend: true,
      legend: { x: 0, y: 1, bgcolor: "rgba(255,255,255,0.7)", font: { size: 11 } },
      scene: { aspectmode: "cube", xaxis: axis("x (m)", rx), yaxis: axis("y (m)", ry),
               zaxis: axis("z (m)", rz), camera: { eye: { x: 1.15, y: -1.25, z: 0.75 } } },
    };
    return Plotly.newPlot(sceneDiv, data, layout, { displaylogo: false, responsive: true });
  }

  // --- the curves --------------------------------------------------------------------------
  function unique(values) { return [...new Set(values.map((v) => +v.toFixed(6)))]; }
  function column(rows, j) { return rows.map((r) => r[j]); }
  function limitLines(values, axis, name) {
    const t = [D.t_s[0], D.t_s[N - 1]];
    return unique(values).map((v, n) => ({ type: "scatter", mode: "lines", x: t, y: [v, v], yaxis: axis,
      line: { color: "#888", width: 1, dash: "dash" }, name, hoverinfo: "name+y", showlegend: n === 0,
      legendgroup: name }));
  }
  function panels() {
    const t = D.t_s, out = [];
    const joints = (rows, axis, unit) => D.joint_names.map((name, j) => ({
      type: "scatter", mode: "lines", x: t, y: column(rows, j), yaxis: axis, name, showlegend: false,
      line: { width: 1.2 }, hovertemplate: `${name} %{y:.2f} ${unit} at %{x:.2f} s<extra></extra>` }));
    out.push({ title: "joint angle (deg)", traces: (a) => [...joints(D.q_deg, a, "deg"),
      ...limitLines([...D.limits.q_min_deg, ...D.limits.q_max_deg], a, "joint limits")] });
    out.push({ title: "joint rate (deg/s)", traces: (a) => [...joints(D.qd_deg_s, a, "deg/s"),
      ...limitLines([...D.limits.velocity_max_deg_s, ...D.limits.velocity_max_deg_s.map((v) => -v)], a, "rate limits")] });
    const c = D.clearance, mm = (v) => v.map((x) => 1000 * x);
    const pairName = (k) => c.pair[k].map((m) => D.modules.names[m]).join("-");
    out.push({ title: "clearance (mm)", traces: (a) => {
      const tr = [{ type: "scatter", mode: "lines", x: t, y: mm(c.moving_m), yaxis: a, name: "moving pairs (closest)",
                    line: { color: "#1f77b4", width: 2 }, text: t.map((_, k) => pairName(k)),
                    hovertemplate: "%{text}: %{y:.1f} mm at %{x:.2f} s<extra></extra>" },
                  { type: "scatter", mode: "lines", x: t, y: mm(c.all_m), yaxis: a, name: "all pairs",
                    line: { color: "#aaa", width: 1 }, hovertemplate: "all pairs %{y:.1f} mm<extra></extra>" }];
      const level = (v, name, color, dash) => ({ type: "scatter", mode: "lines", x: [t[0], t[N - 1]],
        y: [1000 * v, 1000 * v], yaxis: a, name, line: { color, width: 1.5, dash }, hoverinfo: "name+y" });
      if (c.certified_bound_m !== null) tr.push(level(c.certified_bound_m, "certified lower bound", "#2ca02c", "dash"));
      tr.push(level(c.margin_m, "margin", "#d62728", "dot"));
      return tr;
    } });
    const att = D.attitude;
    out.push({ title: "base attitude (deg)", traces: (a) => {
      const tr = [{ type: "scatter", mode: "lines", x: t, y: att.excursion_deg, yaxis: a,
                    name: "base turn from its start attitude", line: { color: "#9467bd", width: 2 },
                    hovertemplate: "turn %{y:.3f} deg at %{x:.2f} s<extra></extra>" }];
      if (att.to_goal_deg) tr.push({ type: "scatter", mode: "lines", x: t, y: att.to_goal_deg, yaxis: a,
        name: "angle to the goal attitude", line: { color: "#111", width: 1.5, dash: "dash" } });
      if (att.band_deg !== null) tr.push({ type: "scatter", mode: "lines", x: [t[0], t[N - 1]],
        y: [att.band_deg, att.band_deg], yaxis: a, name: "attitude band", line: { color: "#d62728", dash: "dash" } });
      return tr;
    } });
    const w = D.wheels;
    if (w) {
      const perAxis = (rows, a, what, capacity) => { // capacity: one value, or one per axis
        const caps = capacity === null || capacity === undefined ? [] : [].concat(capacity);
        return [...[0, 1, 2].map((c3) => ({ type: "scatter", mode: "lines", x: t, y: column(rows, c3),
          yaxis: a, name: `${what} ${"xyz"[c3]}`, line: { color: AXIS[c3], width: 1.5 } })),
          ...(caps.length ? limitLines([...caps, ...caps.map((v) => -v)], a, `${what} capacity`) : [])];
      };
      out.push({ title: "wheel momentum (N m s)", traces: (a) => perAxis(w.momentum_N_m_s, a, "momentum", w.momentum_capacity_N_m_s) });
      if (w.torque_N_m) out.push({ title: "wheel torque (N m)", traces: (a) => perAxis(w.torque_N_m, a, "torque", w.torque_capacity_N_m) });
    }
    return out;
  }
  function buildCharts() {
    const list = panels(), n = list.length, gap = 0.035, h = (1 - gap * (n - 1)) / n;
    const data = [], layout = {
      margin: { l: 64, r: 10, t: 44, b: 36 }, hovermode: "closest", showlegend: true,
      legend: { orientation: "h", x: 0, y: 1.0, yanchor: "bottom", font: { size: 10 } },
      xaxis: { title: { text: "t (s)" }, range: [D.t_s[0], D.t_s[N - 1]], anchor: `y${n === 1 ? "" : n}` },
      shapes: [{ type: "line", xref: "x", yref: "paper", x0: 0, x1: 0, y0: 0, y1: 1,
                 line: { color: "#e00000", width: 1.5 } }],
    };
    list.forEach((panel, r) => {
      const name = r === 0 ? "y" : `y${r + 1}`, key = r === 0 ? "yaxis" : `yaxis${r + 1}`;
      const top = 1 - r * (h + gap);
      layout[key] = { domain: [top - h, top], title: { text: panel.title, font: { size: 11 } }, zeroline: false };
      data.push(...panel.traces(name));
    });
    chartDiv.dataset.panels = list.map((p) => p.title).join("|");
    return Plotly.newPlot(chartDiv, data, layout, { displaylogo: false, responsive: true });
  }

  // --- the cursor ---------------------------------------------------------------------------
  const slider = document.getElementById("slider"), playButton = document.getElementById("play");
  const speed = document.getElementById("speed"), timeText = document.getElementById("time");
  const stateText = document.getElementById("state");
  let current = 0, drawn = -1, busy = null, playing = false, playT = 0, lastFrame = null;
  function sampleAt(t) { // the last sample at or before t
    let lo = 0, hi = N - 1;
    while (lo < hi) { const mid = (lo + hi + 1) >> 1; if (D.t_s[mid] <= t + 1e-9) lo = mid; else hi = mid - 1; }
    return lo;
  }
  function readouts(k) {
    const c = D.clearance, [i, j] = c.pair[k];
    timeText.textContent = `t = ${D.t_s[k].toFixed(2)} s of ${D.t_s[N - 1].toFixed(2)} s`;
    stateText.textContent = `closest moving pair ${D.modules.names[i]}-${D.modules.names[j]} ` +
      `${(1000 * c.moving_m[k]).toFixed(1)} mm; base turned ${D.attitude.excursion_deg[k].toFixed(2)} deg`;
  }
  function draw() { // one drawing at a time; the newest sample wins
    if (busy) return busy;
    const k = current;
    const dyn = dynamicTraces(k), ids = [...idx.modules, idx.edges, idx.labels, ...idx.base, idx.pair];
    busy = Promise.all([
      Plotly.restyle(sceneDiv, { x: dyn.map((d) => d.x), y: dyn.map((d) => d.y), z: dyn.map((d) => d.z) }, ids),
      Plotly.relayout(chartDiv, { "shapes[0].x0": D.t_s[k], "shapes[0].x1": D.t_s[k] }),
    ]).then(() => {
      drawn = k;
      busy = null;
      if (current !== drawn) return draw();
      return k;
    });
    return busy;
  }
  function setSample(k) {
    current = Math.max(0, Math.min(N - 1, Math.round(k)));
    slider.value = String(current);
    readouts(current);
    return draw();
  }
  function tick(now) {
    if (!playing) return;
    if (lastFrame !== null) playT += ((now - lastFrame) / 1000) * Number(speed.value);
    lastFrame = now;
    const k = sampleAt(playT);
    if (k !== current) setSample(k);
    if (k >= N - 1) { setPlaying(false); return; }
    requestAnimationFrame(tick);
  }
  function setPlaying(on) {
    playing = on;
    playButton.innerHTML = on ? "&#10074;&#10074; pause" : "&#9654; play";
    if (on) {
      if (current >= N - 1) setSample(0);
      playT = D.t_s[current];
      lastFrame = null;
      requestAnimationFrame(tick);
    }
  }
  function controls() {
    slider.max = String(N - 1);
    for (const s of [0.1, 0.25, 0.5, 1, 2, 4, 8]) {
      const o = document.createElement("option");
      o.value = String(s);
      o.textContent = s === 1 ? "real time" : `x${s}`;
      o.selected = s === 1;
      speed.appendChild(o);
    }
    slider.addEventListener("input", () => { setPlaying(false); setSample(Number(slider.value)); });
    playButton.addEventListener("click", () => setPlaying(!playing));
    document.addEventListener("keydown", (ev) => {
      if (ev.target instanceof HTMLSelectElement) return;
      if (ev.key === " ") { ev.preventDefault(); setPlaying(!playing); }
      if (ev.key === "ArrowRight" && ev.target !== slider) setSample(current + 1);
      if (ev.key === "ArrowLeft" && ev.target !== slider) setSample(current - 1);
    });
    const toggle = (id, meta) => document.getElementById(id).addEventListener("change", (ev) => {
      const ids = sceneDiv.data.map((tr, n) => (tr.meta === meta ? n : -1)).filter((n) => n >= 0);
      if (ids.length) Plotly.restyle(sceneDiv, { visible: ev.target.checked }, ids);
    });
    toggle("show-start", "start");
    toggle("show-goal", "goal");
    toggle("show-targets", "targets");
    document.getElementById("show-labels").addEventListener("change", (ev) =>
      Plotly.restyle(sceneDiv, { visible: ev.target.checked }, [idx.labels]));
  }
  function summary() {
    const c = D.clearance, x = D.texts;
    const bound = c.certified_bound_m === null ? "" : `certified clearance bound ${(1000 * c.certified_bound_m).toFixed(1)} mm, `;
    document.getElementById("summary").textContent =
      `${M} modules, ${N} samples; ${x.certified ? "certified collision-free" : "NOT certified"}: ` +
      `${bound}margin ${(1000 * c.margin_m).toFixed(1)} mm; base attitude ${x.base_attitude}, ` +
      `largest turn ${Math.max(...D.attitude.excursion_deg).toFixed(2)} deg. Drag to turn, scroll to zoom; click a curve to move the cursor.`;
  }

  // --- what a test reads -------------------------------------------------------------------
  function moduleCentres() { // read back from the drawn scene: the mean of each cube's corners
    return idx.modules.map((m) => {
      const tr = sceneDiv.data[m], mean = (a) => a.reduce((s, v) => s + v, 0) / a.length;
      return [mean(tr.x), mean(tr.y), mean(tr.z)];
    });
  }
  function moduleMeshCount() { // module meshes in the WebGL scene (plotly's scene objects)
    const sc = sceneDiv._fullLayout.scene._scene;
    return Object.values(sc.traces).filter((t) => t.data.meta === "module" && t.data.visible === true &&
      sc.glplot.objects.indexOf(t.mesh) >= 0).length;
  }
  window.smsrsPlan = { data: D, errors, setSample, sample: () => drawn, moduleCentres, moduleMeshCount,
                       ready: null, panels: () => chartDiv.dataset.panels.split("|") };
  summary();
  controls();
  readouts(0);
  window.smsrsPlan.ready = Promise.all([buildScene(), buildCharts()]).then(() => {
    chartDiv.on("plotly_click", (ev) => { // plotly's own events exist once the plot does
      if (ev.points && ev.points.length) { setPlaying(false); setSample(sampleAt(ev.points[0].x)); }
    });
    drawn = 0;
    return setSample(0);
  });
})();
