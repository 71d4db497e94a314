// The seg2reg web page: one panorama in, POST /layout out (JSON, overlay PNG and plan SVG at once;
// the GLB mesh and the HorizonNet JSON when their download is clicked). No library, no CDN.
"use strict";

const MEDIA_TYPES = {
  json: "application/json",
  overlay: "image/png",
  plan: "image/svg+xml",
  glb: "model/gltf-binary",
};

const $ = (id) => document.getElementById(id);
let chosen = null;
const urls = [];

function setStatus(text, failed = false) {
  $("status").textContent = text;
  $("status").classList.toggle("failed", failed);
}

function requestBody(format) {
  const body = new FormData();
  body.append("image", chosen, chosen.name);
  body.append("camera_height", $("camera-height").value);
  if (format) body.append("format", format);
  return body;
}

async function post(accept, format = null) {
  const headers = { Accept: accept };
  const key = $("api-key").value;
  if (key) headers["X-API-Key"] = key;
  const response = await fetch("/layout", { method: "POST", body: requestBody(format), headers });
  if (!response.ok) {
    let message = `${response.status} ${response.statusText}`;
    try {
      const error = (await response.json()).error;
      message = `${error.code}: ${error.message}`;
    } catch (ignored) { /* a body that is not the error schema: keep the status line */ }
    throw new Error(message);
  }
  return response.blob();
}

function objectUrl(blob) {
  const url = URL.createObjectURL(blob);
  urls.push(url);
  return url;
}

function showNumbers(layout) {
  $("area").textContent = `${layout.area_m2.toFixed(2)} m²`;
  $("height").textContent = `${layout.layout_height.toFixed(2)} m`;
  $("corners").textContent = String(layout.num_corners);
  $("agreement").textContent = layout.plane_agreement === null ? "n/a" : layout.plane_agreement.toFixed(2);
  $("warnings").replaceChildren(...layout.warnings.map((warning) => {
    const item = document.createElement("li");
    item.textContent = warning.message;
    item.dataset.code = warning.code;
    return item;
  }));
}

async function reconstruct(event) {
  if (event) event.preventDefault();
  if (!chosen) return;
  urls.splice(0).forEach((url) => URL.revokeObjectURL(url));
  $("run").disabled = true;
  setStatus(`Reconstructing ${chosen.name} …`);
  try {
    const [json, overlay, plan] = await Promise.all([
      post(MEDIA_TYPES.json), post(MEDIA_TYPES.overlay), post(MEDIA_TYPES.plan),
    ]);
    showNumbers(JSON.parse(await json.text()));
    $("overlay").src = objectUrl(overlay);
    $("plan").src = objectUrl(plan);
    $("download-json").href = objectUrl(json);
    $("download-overlay").href = $("overlay").src;
    $("download-plan").href = $("plan").src;
    $("results").hidden = false;
    setStatus(`${chosen.name}: done`);
  } catch (error) {
    $("results").hidden = true;
    setStatus(`${chosen.name}: ${error.message}`, true);
  } finally {
    $("run").disabled = false;
  }
}

async function download(event) {
  event.preventDefault();
  const link = event.currentTarget;
  const format = link.dataset.format;
  try {
    const blob = format === "glb" ? await post(MEDIA_TYPES.glb) : await post(MEDIA_TYPES.json, format);
    const save = document.createElement("a");
    save.href = objectUrl(blob);
    save.download = `${chosen.name.replace(/\.[^.]*$/, "")}${format === "glb" ? ".glb" : ".horizonnet.json"}`;
    save.click();
  } catch (error) {
    setStatus(`${chosen.name}: ${error.message}`, true);
  }
}

function choose(file) {
  chosen = file || null;
  $("run").disabled = !chosen;
  if (chosen) reconstruct(null);
}

window.addEventListener("DOMContentLoaded", () => {
  $("request").addEventListener("submit", reconstruct);
  $("file").addEventListener("change", () => choose($("file").files[0]));
  const drop = $("drop");
  drop.addEventListener("dragover", (event) => { event.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (event) => {
    event.preventDefault();
    drop.classList.remove("over");
    choose(event.dataTransfer.files[0]);
  });
  $("download-mesh").addEventListener("click", download);
  $("download-horizonnet").addEventListener("click", download);
});
