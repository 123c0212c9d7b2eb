// The animation viewer's page: the timeline and the light controls send {"type": "set", ...}
// over a WebSocket; the server answers each change with a "frame" message (JSON: the frame, the
// id of the last change it applied, timings, the frame's camera and the lights' positions) and
// the image as a binary JPEG right after it. Lights are tables of --lights FILE.toml; the page
// holds the list and sends all of it on each change. Playing follows the wall clock at the
// animation's frame rate (a slow server shows fewer frames, never a late one).
"use strict";
const viewer = {
  ws: null, id: 0, frames: 0, lastFrame: null, pendingMeta: null, retry: 250,
  frameList: [0], fps: 24, playing: false, clock: null, bounds: [[-1, -1, -1], [1, 1, 1]],
  lights: null, selected: 0, markers: [], bitmap: null,
  state: { frame: 0, exposure: 0, layer: "beauty" },
};
window.viewer = viewer;          // for the tests and the console
const $ = (id) => document.getElementById(id);
const canvas = $("view"), ctx2d = canvas.getContext("2d");
const overlay = $("overlay"), octx = overlay.getContext("2d");

const sub = (a, b) => [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
const dot = (a, b) => a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
const axpy = (s, a, b) => [s * a[0] + b[0], s * a[1] + b[1], s * a[2] + b[2]];
const extent = () => Math.hypot(...sub(viewer.bounds[1], viewer.bounds[0]));

function status(text, error) {
  $("status").textContent = text;
  $("status").className = error ? "error" : "";
}

function send(changes) {
  Object.assign(viewer.state, changes);
  viewer.id += 1;
  if (viewer.ws && viewer.ws.readyState === WebSocket.OPEN) {
    viewer.ws.send(JSON.stringify(Object.assign({ type: "set", id: viewer.id }, changes)));
  }
}
const sendLights = () => send({ lights: viewer.lights });

// -- the pinhole of the frame shown: markers and dragging ------------------------------------
function project(cam, p) {          // canvas pixels (x right, y down) and depth, or null
  const d = sub(p, cam.eye), z = dot(d, cam.forward);
  if (z <= 1e-6) return null;
  return { x: (dot(d, cam.right) / (z * cam.tan_x) + 1) / 2 * canvas.width,
           y: (1 - dot(d, cam.up) / (z * cam.tan_y)) / 2 * canvas.height, z: z };
}

function unproject(cam, x, y, z) {  // the point at depth z under canvas pixel (x, y)
  const sx = (2 * x / canvas.width - 1) * cam.tan_x * z;
  const sy = (1 - 2 * y / canvas.height) * cam.tan_y * z;
  return axpy(sy, cam.up, axpy(sx, cam.right, axpy(z, cam.forward, cam.eye)));
}

function drawOverlay() {
  octx.clearRect(0, 0, overlay.width, overlay.height);
  const meta = viewer.lastFrame;
  viewer.markers = [];
  if (!meta) return;
  const k = overlay.width / canvas.width;        // canvas pixels -> overlay (CSS) pixels
  meta.markers.forEach((m, i) => {
    const p = project(meta.camera, m.pos);
    viewer.markers.push(p);
    if (!p) return;
    const x = p.x * k, y = p.y * k;
    octx.lineWidth = 2;
    octx.strokeStyle = i === viewer.selected ? "#fdd663" : "#e8eaed";
    octx.beginPath();
    octx.arc(x, y, i === viewer.selected ? 9 : 6, 0, 2 * Math.PI);
    octx.stroke();
    if (m.kind !== "point") {       // the axis, a fifth of the scene's size long
      const q = project(meta.camera, axpy(0.2 * extent(), m.dir, m.pos));
      if (q) { octx.beginPath(); octx.moveTo(x, y); octx.lineTo(q.x * k, q.y * k); octx.stroke(); }
    }
  });
}

// -- the light panel ------------------------------------------------------------------------
const DEG = Math.PI / 180;
function toHex(c) {
  const m = Math.max(c[0], c[1], c[2]);
  const s = m > 0 ? 1 / m : 0;
  return "#" + c.map((v) => Math.round(255 * v * s).toString(16).padStart(2, "0")).join("");
}
const fromHex = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16) / 255);

function refreshPanel() {
  const list = $("light-list");
  list.replaceChildren(...viewer.lights.map((l, i) => new Option(`${i + 1}: ${l.type}`, i)));
  viewer.selected = Math.min(viewer.selected, viewer.lights.length - 1);
  const l = viewer.lights[viewer.selected];
  $("light-panel").className = "controls light" + (l ? " " + l.type : "");
  $("remove").disabled = !l;
  if (!l) { drawOverlay(); return; }
  list.value = String(viewer.selected);
  ["x", "y", "z"].forEach((a, k) => { $("pos-" + a).value = l.pos[k].toFixed(3); });
  if (l.dir) {
    const az = Math.atan2(l.dir[0], l.dir[2]) / DEG, el = Math.asin(Math.max(-1, Math.min(1, l.dir[1]))) / DEG;
    $("dir-az").value = az.toFixed(0); $("dir-az-out").textContent = az.toFixed(0) + "°";
    $("dir-el").value = el.toFixed(0); $("dir-el-out").textContent = el.toFixed(0) + "°";
  }
  if (l.type === "spot") {
    $("cone").value = l.cone; $("cone-out").textContent = l.cone.toFixed(0) + "°";
    $("falloff").value = l.falloff; $("falloff-out").textContent = l.falloff.toFixed(1) + "°";
  }
  if (l.type === "area") { $("size-w").value = l.size[0]; $("size-h").value = l.size[1]; }
  $("color").value = toHex(l.color);
  $("intensity").value = Math.max(...l.color).toPrecision(3);
  drawOverlay();
}

function edit(change) {             // change the selected light (an edited light has no keyframes)
  const l = viewer.lights[viewer.selected];
  if (!l) return;
  change(l);
  delete l.keyframes;
  sendLights();
  refreshPanel();
}

function addLight(type) {
  const lo = viewer.bounds[0], hi = viewer.bounds[1];
  const pos = [(lo[0] + hi[0]) / 2, hi[1] - 0.3 * (hi[1] - lo[1]), (lo[2] + hi[2]) / 2];
  const c = dot(sub(hi, lo), sub(hi, lo)) / 4;
  const l = { type: type, pos: pos, color: [c, c, c] };
  if (type !== "point") l.dir = [0, -1, 0];
  if (type === "spot") { l.cone = 35; l.falloff = 8.75; l.color = [2 * c, 2 * c, 2 * c]; }
  if (type === "area") { const s = 0.15 * extent(); l.size = [s, s]; l.samples = 4; }
  viewer.lights.push(l);
  viewer.selected = viewer.lights.length - 1;
  sendLights();
  refreshPanel();
}

["point", "spot", "area"].forEach((t) => $("add-" + t).addEventListener("click", () => addLight(t)));
$("remove").addEventListener("click", () => {
  viewer.lights.splice(viewer.selected, 1);
  viewer.selected = Math.max(0, viewer.selected - 1);
  sendLights();
  refreshPanel();
});
$("light-list").addEventListener("change", (e) => { viewer.selected = Number(e.target.value); refreshPanel(); });
["x", "y", "z"].forEach((a, k) => $("pos-" + a).addEventListener("input", (e) => {
  const v = Number(e.target.value);
  if (Number.isFinite(v) && e.target.value !== "") edit((l) => { l.pos[k] = v; });
}));
function setDirection() {
  const az = Number($("dir-az").value) * DEG, el = Number($("dir-el").value) * DEG;
  edit((l) => { l.dir = [Math.cos(el) * Math.sin(az), Math.sin(el), Math.cos(el) * Math.cos(az)]; });
}
$("dir-az").addEventListener("input", setDirection);
$("dir-el").addEventListener("input", setDirection);
$("cone").addEventListener("input", (e) => edit((l) => {
  l.cone = Number(e.target.value);
  l.falloff = Math.min(l.falloff, l.cone);
}));
$("falloff").addEventListener("input", (e) => edit((l) => { l.falloff = Math.min(Number(e.target.value), l.cone); }));
["w", "h"].forEach((a, k) => $("size-" + a).addEventListener("input", (e) => {
  const v = Number(e.target.value);
  if (v > 0) edit((l) => { l.size[k] = v; });
}));
function setColour() {
  const rgb = fromHex($("color").value), s = Number($("intensity").value);
  if (Number.isFinite(s) && s >= 0) edit((l) => { l.color = rgb.map((v) => v * s); });
}
$("color").addEventListener("input", setColour);
$("intensity").addEventListener("input", setColour);

// dragging a marker moves its light in the plane parallel to the image, at its depth
let drag = null;
function canvasXY(e) {
  const r = overlay.getBoundingClientRect();
  return { x: (e.clientX - r.left) * canvas.width / r.width, y: (e.clientY - r.top) * canvas.height / r.height };
}
overlay.addEventListener("pointerdown", (e) => {
  const p = canvasXY(e), k = overlay.width / canvas.width;
  let best = -1, bestD = 14;
  viewer.markers.forEach((m, i) => {
    if (!m) return;
    const d = Math.hypot(m.x - p.x, m.y - p.y) * k;
    if (d < bestD) { best = i; bestD = d; }
  });
  if (best < 0) return;
  viewer.selected = best;
  drag = { z: viewer.markers[best].z, camera: viewer.lastFrame.camera };
  overlay.setPointerCapture(e.pointerId);
  overlay.classList.add("dragging");
  refreshPanel();
});
overlay.addEventListener("pointermove", (e) => {
  if (!drag) return;
  const p = canvasXY(e);
  const pos = unproject(drag.camera, p.x, p.y, drag.z);
  edit((l) => { l.pos = pos; });
});
const endDrag = () => { drag = null; overlay.classList.remove("dragging"); };
overlay.addEventListener("pointerup", endDrag);
overlay.addEventListener("pointercancel", endDrag);
overlay.addEventListener("wheel", (e) => {
  if (!viewer.lastFrame || !viewer.lights[viewer.selected]) return;
  e.preventDefault();
  const f = viewer.lastFrame.camera.forward, step = -0.0005 * extent() * e.deltaY;
  edit((l) => { l.pos = axpy(step, f, l.pos); });
}, { passive: false });

// -- the timeline ---------------------------------------------------------------------------
function showFrame(index) {
  const i = Math.max(0, Math.min(viewer.frameList.length - 1, index));
  $("timeline").value = String(i);
  $("frame-out").textContent = String(viewer.frameList[i]);
  if (viewer.frameList[i] !== viewer.state.frame) send({ frame: viewer.frameList[i] });
}

function tick() {
  if (!viewer.playing) return;
  const f = viewer.frameList, first = f[0];
  const step = f.length > 1 ? (f[f.length - 1] - first) / (f.length - 1) : 1;
  const span = f[f.length - 1] - first + step;
  const t = first + ((performance.now() - viewer.clock.start) / 1000 * viewer.fps + viewer.clock.offset) % span;
  let i = 0;
  while (i + 1 < f.length && f[i + 1] <= t) i += 1;   // the last precomputed frame at or before t
  showFrame(i);
  requestAnimationFrame(tick);
}

function play(on) {
  viewer.playing = on;
  $("play").textContent = on ? "pause" : "play";
  if (on) {
    viewer.clock = { start: performance.now(), offset: viewer.state.frame - viewer.frameList[0] };
    requestAnimationFrame(tick);
  }
}
$("play").addEventListener("click", () => play(!viewer.playing));
$("timeline").addEventListener("input", (e) => {
  showFrame(Number(e.target.value));
  if (viewer.playing) play(true);          // playing on from the scrubbed frame
});
$("exposure").addEventListener("input", (e) => {
  $("exposure-out").textContent = Number(e.target.value).toFixed(1);
  send({ exposure: Number(e.target.value) });
});
$("layer").addEventListener("change", (e) => send({ layer: e.target.value }));

// -- the connection -------------------------------------------------------------------------
function connect() {
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  ws.binaryType = "blob";
  viewer.ws = ws;
  ws.onopen = () => {
    viewer.retry = 250;
    status("connected");
  };
  ws.onmessage = async (ev) => {
    if (typeof ev.data === "string") {
      const msg = JSON.parse(ev.data);
      if (msg.type === "hello") {
        viewer.frameList = msg.frames;
        viewer.fps = msg.fps;
        viewer.bounds = msg.bounds;
        if (viewer.lights === null) {          // a reconnected page keeps its own lights
          viewer.lights = msg.lights;
          viewer.state.frame = msg.frames[0];
        }
        $("timeline").max = String(msg.frames.length - 1);
        $("device").textContent = msg.device;
        $("transfer").textContent = msg.transfer;
        canvas.width = msg.width; canvas.height = msg.height;
        const scale = Math.max(1, Math.floor(800 / msg.width));
        canvas.style.width = (msg.width * scale) + "px";
        overlay.width = msg.width * scale; overlay.height = msg.height * scale;
        // a new connection starts from the server's defaults: send everything this page has set
        viewer.id += 1;
        ws.send(JSON.stringify(Object.assign({ type: "set", id: viewer.id, lights: viewer.lights },
                                             viewer.state)));
        refreshPanel();
      } else if (msg.type === "frame") {
        viewer.pendingMeta = msg;
      } else if (msg.type === "error") {
        status("server: " + msg.message, true);
      }
      return;
    }
    const meta = viewer.pendingMeta;
    viewer.pendingMeta = null;
    const bitmap = await createImageBitmap(ev.data);
    ctx2d.drawImage(bitmap, 0, 0, canvas.width, canvas.height);
    viewer.frames += 1;
    if (meta) {
      viewer.lastFrame = Object.assign({ shownAt: performance.now() }, meta);
      $("frame-ms").textContent = meta.frame_ms.toFixed(1);
      $("fps").textContent = (1000 / Math.max(meta.server_ms, 1e-3)).toFixed(0);
      drawOverlay();
    }
  };
  ws.onclose = () => {
    if (viewer.ws !== ws) return;
    status("connection lost; reconnecting…", true);
    setTimeout(connect, viewer.retry);
    viewer.retry = Math.min(4000, viewer.retry * 2);
  };
}

viewer.send = send;
viewer.play = play;
connect();
