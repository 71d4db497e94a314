// The review queue page: GET /review/api/items (lowest confidence first), one row per panorama,
// each opening the editor at /?review=<name>. The API key, when the service has one, is kept for
// the session and shared with the editor page.
"use strict";

const KEY_STORE = "seg2reg-api-key"; // shared with app.js

const fixed = (value, digits) => (typeof value === "number" ? value.toFixed(digits) : "n/a");

function row(item) {
  const tr = document.createElement("tr");
  const link = document.createElement("a");
  link.href = `/?review=${encodeURIComponent(item.name)}`;
  link.textContent = item.name;
  const cells = [link, fixed(item.confidence, 2), fixed(item.plane_agreement, 2), fixed(item.area_m2, 2),
    item.num_corners ?? "n/a", item.problem || item.warnings.join(", "), item.edited ? "yes" : ""];
  for (const content of cells) {
    const td = document.createElement("td");
    td.append(content);
    tr.append(td);
  }
  tr.dataset.name = item.name;
  return tr;
}

async function load() {
  const status = document.getElementById("status");
  try {
    const key = sessionStorage.getItem(KEY_STORE);
    const response = await fetch("/review/api/items", { headers: key ? { "X-API-Key": key } : {}, cache: "no-store" });
    if (response.status === 401) throw new Error("this service needs its API key: enter it above");
    if (!response.ok) throw new Error(`${response.status} ${response.statusText}`);
    const { items } = await response.json();
    document.querySelector("#queue tbody").replaceChildren(...items.map(row));
    status.textContent = `${items.length} panoramas`;
    status.classList.remove("failed");
  } catch (error) {
    status.textContent = `the queue could not be read: ${error.message}`;
    status.classList.add("failed");
  }
}

const keyField = document.getElementById("api-key");
keyField.value = sessionStorage.getItem(KEY_STORE) || "";
keyField.addEventListener("change", () => {
  sessionStorage.setItem(KEY_STORE, keyField.value);
  load();
});
document.getElementById("key-form").addEventListener("submit", (event) => event.preventDefault());
load();
