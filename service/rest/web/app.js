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
let image = null; // the panorama as a Blob, with .name: the one the editor shows
let editor = null;
let savedState = null; // the editor's state when last loaded or saved: anything else is unsaved
let pending = null; // the file chosen last, which "Reconstruct" sends again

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
  const blocked = problems.length ? `Fix first: ${problems.join("; ")}` : "";
  document.querySelectorAll("#downloads button").forEach((button) => {
    button.disabled = problems.length > 0;
    button.title = blocked;
  });
  $("blocked").textContent = blocked;
  $("blocked").hidden = !blocked;
}

const unsaved = () => editor !== null && editor.state !== savedState;

async function imageSize(url) {
  const probe = new Image();
  probe.src = url;
  await probe.decode();
  return [probe.naturalWidth, probe.naturalHeight];
}

async function open(layout, panorama) {
  const url = URL.createObjectURL(panorama);
  const [width, height] = await imageSize(url);
  editor = editor || new Editor($("pano"), $("plan"), showEdit);
  editor.snap = $("snap").checked;
  editor.maxCeiling = Number($("ceiling-height").max);
  image = panorama;
  showPrediction(layout);
  $("results").hidden = false; // first: the handles take their size from the views on screen
  editor.load(layout, url, width, height);
  savedState = editor.state;
  window.seg2reg.editor = editor;
}

// The chosen file (else the last one) through POST /layout into the editor. A failure leaves the
// editor as it was, with the panorama it shows.
async function reconstruct(event, file = null) {
  if (event) event.preventDefault();
  const panorama = file || pending;
  if (!panorama) return;
  $("run").disabled = true;
  setStatus(`Reconstructing ${panorama.name} …`);
  try {
    const body = new FormData();
    body.append("image", panorama, panorama.name);
    const camera = $("camera-height").value.trim();
    if (camera) body.append("camera_height", camera); // empty: the service's default, 1.6 m
    const response = await checked(await fetch("/layout", { method: "POST", body, headers: headers({ Accept: "application/json" }) }));
    await open(await response.json(), panorama);
    setStatus(`${panorama.name}: done`);
  } catch (error) {
    setStatus(`${panorama.name}: ${error.message}${editor && image ? ` (the editor still shows ${image.name})` : ""}`, true);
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
    const state = editor.state;
    saveBlob(await exportAs(format), stem() + SUFFIXES[format]);
    if (format === "json") savedState = state; // the label is saved, as a download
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
    savedState = editor.state;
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
    const fresh = { headers: headers(), cache: "no-store" }; // the file as it is now, never a cached copy
    const [picture, layout] = await Promise.all([
      fetch(`${base}/image`, fresh).then(checked), fetch(`${base}/layout`, fresh).then(checked),
    ]);
    const fileName = name.split("/").pop(); // a room's subfolder is in the queue's name, not the file's
    const panorama = new File([await picture.blob()], fileName, { type: picture.headers.get("content-type") });
    await open(await layout.json(), panorama);
    setStatus(`${name}: opened from the review queue`);
  } catch (error) {
    setStatus(`${name}: ${error.message}`, true);
  }
}

function choose(file) {
  if (!file) return;
  if (unsaved() && !window.confirm(`Discard the unsaved changes to ${image.name}?`)) return;
  pending = file;
  $("run").disabled = false;
  reconstruct(null, file);
}

// The ceiling field: a height the editor takes, else a note beside it and the field back to the editor's.
function ceilingChanged() {
  if (!editor) return;
  const field = $("ceiling-height");
  const metres = Number(field.value);
  const ok = field.value.trim() !== "" && editor.setCeiling(metres);
  $("ceiling-note").textContent = ok ? "" : `not used: the ceiling must be above the camera (${editor.camera.toFixed(2)} m) and at most ${editor.maxCeiling} m`;
  $("ceiling-note").hidden = ok;
  if (!ok) field.value = editor.state.ceiling.toFixed(2);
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
  $("request").addEventListener("submit", (event) => reconstruct(event));
  $("api-key").addEventListener("change", () => {
    sessionStorage.setItem(KEY_STORE, $("api-key").value);
    if (review && !editor) openReview(review); // it may have failed for the want of this key
  });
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
  $("ceiling-height").addEventListener("change", ceilingChanged);
  $("save").addEventListener("click", save);
  document.querySelectorAll("#downloads button[data-format]").forEach((button) => {
    button.addEventListener("click", () => download(button.dataset.format));
  });
  document.addEventListener("keydown", onKey);
  window.addEventListener("resize", () => { if (editor) editor.render(); });
  window.addEventListener("beforeunload", (event) => {
    if (unsaved()) event.preventDefault(); // the browser asks before leaving unsaved edits
  });
}

window.seg2reg = { geometry, editor: null, exportAs };
wire();
if (review) openReview(review);
