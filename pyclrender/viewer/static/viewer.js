// The viewer's page: controls send {"type": "set", ...} over a WebSocket; the server answers
// each change with a "frame" message (JSON: timings, the id of the last change it applied) and
// the image as a binary JPEG right after it. The socket reconnects by itself when dropped.
"use strict";
const viewer = {
  ws: null, id: 0, frames: 0, lastFrame: null, pendingMeta: null, retry: 250,
  state: { env: 0, rotation: 0, exposure: 0, yaw: 0, pitch: 0, zoom: 1 },
};
window.viewer = viewer;          // for the tests and the console
const $ = (id) => document.getElementById(id);
const canvas = $("view"), ctx2d = canvas.getContext("2d");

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

function connect() {
  const ws = new WebSocket((location.protocol === "https:" ? "wss://" : "ws://") + location.host + "/ws");
  ws.binaryType = "blob";
  viewer.ws = ws;
  ws.onopen = () => {
    viewer.retry = 250;
    status("connected");
    // a new connection starts from the server's defaults: send everything this page has set
    viewer.id += 1;
    ws.send(JSON.stringify(Object.assign({ type: "set", id: viewer.id }, viewer.state)));
  };
  ws.onmessage = async (ev) => {
    if (typeof ev.data === "string") {
      const msg = JSON.parse(ev.data);
      if (msg.type === "hello") {
        const sel = $("env");
        sel.replaceChildren(...msg.envs.map((name, i) => new Option(name, i)));
        sel.value = String(viewer.state.env);
        $("device").textContent = msg.device;
        $("transfer").textContent = msg.transfer;
        canvas.width = msg.width; canvas.height = msg.height;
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
      $("fps").textContent = (1000 / meta.frame_ms).toFixed(0);
      $("camera-ms").textContent = meta.camera_ms.toFixed(0);
    }
  };
  ws.onclose = () => {
    if (viewer.ws !== ws) return;
    status("connection lost; reconnecting…", true);
    setTimeout(connect, viewer.retry);
    viewer.retry = Math.min(4000, viewer.retry * 2);
  };
}

$("env").addEventListener("change", (e) => send({ env: Number(e.target.value) }));
$("rotation").addEventListener("input", (e) => {
  $("rotation-out").textContent = e.target.value + "°";
  send({ rotation: Number(e.target.value) });
});
$("exposure").addEventListener("input", (e) => {
  $("exposure-out").textContent = Number(e.target.value).toFixed(1);
  send({ exposure: Number(e.target.value) });
});
$("reset").addEventListener("click", () => send({ yaw: 0, pitch: 0, zoom: 1 }));

let drag = null;
canvas.addEventListener("pointerdown", (e) => {
  drag = { x: e.clientX, y: e.clientY, yaw: viewer.state.yaw, pitch: viewer.state.pitch };
  canvas.setPointerCapture(e.pointerId);
  canvas.classList.add("dragging");
});
canvas.addEventListener("pointermove", (e) => {
  if (!drag) return;
  const pitch = Math.max(-89, Math.min(89, drag.pitch + 0.4 * (e.clientY - drag.y)));
  send({ yaw: drag.yaw - 0.4 * (e.clientX - drag.x), pitch: pitch });
});
const endDrag = () => { drag = null; canvas.classList.remove("dragging"); };
canvas.addEventListener("pointerup", endDrag);
canvas.addEventListener("pointercancel", endDrag);
canvas.addEventListener("wheel", (e) => {
  e.preventDefault();
  const zoom = Math.max(0.25, Math.min(8, viewer.state.zoom * Math.exp(-0.001 * e.deltaY)));
  send({ zoom: zoom });
}, { passive: false });

viewer.send = send;
connect();
