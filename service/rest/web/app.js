// The seg2reg page: one panorama in, one POST /layout (JSON) out, then the editor (editor.js). Every
// export posts the edited layout to POST /layout/export, which renders it with predict's writers.
// With ?review=<name> the panorama and its layout come from the review queue (seg2reg serve
// --review DIR) and "Save label" writes <stem>.edited.json beside the image there.
"use strict";

import { Editor } from "./editor.js";
import * as geometry from "./geometry.js";

const $ = (id) => document.getElementById(id);
const SUFFIXES = {
  json: ".edited.json", plan: ".plan.svg", overlay: ".overlay.png", mesh: ".glb",
  horizonnet: ".horizonnet.json", label_cor: ".label_cor.txt",
};
const KEY_STORE = "seg2reg-api-key"; // shared with review.js
const review = new URLSearchParams(window.location.search).get("review");
let image = null; // the panorama as a Blob, with .name
let editor = null;

function setStatus(text, failed = false) {
  $("status").textContent = text;
  $("status").classList.toggle("failed", failed);
}

function headers(extra = {}) {
  const key = $("api-key").value || sessionStorage.getItem(KEY_STORE) || "";
  return key ? { ...extra, "X-API-Key": key } : extra;
}

async function checked(response) {
  if (response.ok) return response;
  let message = `${response.status} ${response.statusText}`;
  try {
    const error = (await response.json()).error;
    message = `${error.code}: ${error.message}`;
  } catch (ignored) { /* not the error schema: keep the status line */ }
  throw new Error(message);
}

const stem = () => image.name.replace(/\.[^.]*$/, "");
const fixed = (value, digits) => (value === null || value === undefined ? "n/a" : Number(value).toFixed(digits));

function showPrediction(layout) {
  $("confidence").textContent = fixed(layout.confidence, 2);
  $("confidence").classList.toggle("low", typeof layout.confidence === "number" && layout.confidence < 0.7);
  $("agreement").textContent = fixed(layout.plane_agreement, 2);
  $("warnings").replaceChildren(...(layout.warnings || []).map((warning) => {
    const item = document.createElement("li");
    item.textContent = warning.message;
    item.dataset.code = warning.code;
    return item;
  }));
}

function showEdit(current) {
  const { polygon, ceiling } = current.state;
  $("area").textContent = `${geometry.area(polygon).toFixed(2)} m²`;
  $("corners").textContent = String(polygon.length);
  if (document.activeElement !== $("ceiling-height")) $("ceiling-height").value = ceiling.toFixed(2);
  $("walls").replaceChildren(...geometry.wallLengths(polygon).map((length, i) => {
    const item = document.createElement("li");
    item.textContent = `wall ${i + 1}: ${length.toFixed(2)} m`;
    if (current.doubtful(i)) item.classList.add("doubtful");
    return item;
  }));
  const problems = current.problems();
  $("problems").replaceChildren(...problems.map((text) => {
    const item = document.createElement("li");
    item.textContent = text;
    return item;
  }));
  $("undo").disabled = !current.past.length;
  $("redo").disabled = !current.future.length;
  $("delete").disabled = current.selected === null || polygon.length <= 3;
  document.querySelectorAll("#downloads button").forEach((button) => { button.disabled = problems.length > 0; });
}

async function imageSize(url) {
  const probe = new Image();
  probe.src = url;
  await probe.decode();
  return [probe.naturalWidth, probe.naturalHeight];
}

async function open(layout) {
  const url = URL.createObjectURL(image);
  const [width, height] = await imageSize(url);
  editor = editor || new Editor($("pano"), $("plan"), showEdit);
  editor.snap = $("snap").checked;
  showPrediction(layout);
  editor.load(layout, url, width, height);
  $("results").hidden = false;
  window.seg2reg.editor = editor;
}

async function reconstruct(event) {
  if (event) event.preventDefault();
  if (!image) return;
  $("run").disabled = true;
  setStatus(`Reconstructing ${image.name} …`);
  try {
    const body = new FormData();
    body.append("image", image, image.name);
    body.append("camera_height", $("camera-height").value);
    const response = await checked(await fetch("/layout", { method: "POST", body, headers: headers({ Accept: "application/json" }) }));
    await open(await response.json());
    setStatus(`${image.name}: done`);
  } catch (error) {
    $("results").hidden = true;
    setStatus(`${image.name}: ${error.message}`, true);
  } finally {
    $("run").disabled = false;
  }
}

function saveBlob(blob, name) {
  const link = document.createElement("a");
  link.href = URL.createObjectURL(blob);
  link.download = name;
  link.click();
  setTimeout(() => URL.revokeObjectURL(link.href), 60000);
}

async function exportAs(format) {
  const body = new FormData();
  body.append("layout", JSON.stringify(editor.document()));
  body.append("format", format);
  if (format !== "json" && format !== "plan") body.append("image", image, image.name);
  const response = await checked(await fetch("/layout/export", { method: "POST", body, headers: headers() }));
  return response.blob();
}

async function download(format) {
  try {
    saveBlob(await exportAs(format), stem() + SUFFIXES[format]);
    setStatus(`${image.name}: exported ${stem()}${SUFFIXES[format]}`);
  } catch (error) {
    setStatus(`${image.name}: ${error.message}`, true);
  }
}

async function save() {
  if (!review) return download("json");
  try {
    const url = `/review/api/items/${encodeURIComponent(review)}/edited`;
    const init = { method: "POST", body: JSON.stringify(editor.document()), headers: headers({ "Content-Type": "application/json" }) };
    const saved = await (await checked(await fetch(url, init))).json();
    setStatus(`${image.name}: saved ${saved.saved}`);
  } catch (error) {
    setStatus(`${image.name}: ${error.message}`, true);
  }
}

async function openReview(name) {
  for (const id of ["drop", "camera-label", "run"]) $(id).hidden = true;
  $("review-link").hidden = false;
  setStatus(`Opening ${name} …`);
  try {
    const base = `/review/api/items/${encodeURIComponent(name)}`;
    const [picture, layout] = await Promise.all([
      fetch(`${base}/image`, { headers: headers() }).then(checked), fetch(`${base}/layout`, { headers: headers() }).then(checked),
    ]);
    image = new File([await picture.blob()], name, { type: picture.headers.get("content-type") });
    await open(await layout.json());
    setStatus(`${name}: opened from the review queue`);
  } catch (error) {
    setStatus(`${name}: ${error.message}`, true);
  }
}

function choose(file) {
  image = file || null;
  $("run").disabled = !image;
  if (image) reconstruct(null);
}

function onKey(event) {
  if (!editor || event.target.tagName === "INPUT") return;
  const key = event.key.toLowerCase();
  if ((event.ctrlKey || event.metaKey) && (key === "y" || (key === "z" && event.shiftKey))) editor.redo();
  else if ((event.ctrlKey || event.metaKey) && key === "z") editor.undo();
  else if (key === "delete" || key === "backspace") { if (editor.deleteSelected()) event.preventDefault(); return; }
  else return;
  event.preventDefault();
}

function wire() {
  $("request").addEventListener("submit", reconstruct);
  $("api-key").addEventListener("change", () => sessionStorage.setItem(KEY_STORE, $("api-key").value));
  $("file").addEventListener("change", () => choose($("file").files[0]));
  const drop = $("drop");
  drop.addEventListener("dragover", (event) => { event.preventDefault(); drop.classList.add("over"); });
  drop.addEventListener("dragleave", () => drop.classList.remove("over"));
  drop.addEventListener("drop", (event) => {
    event.preventDefault();
    drop.classList.remove("over");
    choose(event.dataTransfer.files[0]);
  });
  $("undo").addEventListener("click", () => editor.undo());
  $("redo").addEventListener("click", () => editor.redo());
  $("delete").addEventListener("click", () => editor.deleteSelected());
  $("snap").addEventListener("change", () => { if (editor) editor.snap = $("snap").checked; });
  $("ceiling-height").addEventListener("change", () => editor.setCeiling(Number($("ceiling-height").value)));
  $("save").addEventListener("click", save);
  document.querySelectorAll("#downloads button[data-format]").forEach((button) => {
    button.addEventListener("click", () => download(button.dataset.format));
  });
  document.addEventListener("keydown", onKey);
}

window.seg2reg = { geometry, editor: null, exportAs };
wire();
if (review) openReview(review);
