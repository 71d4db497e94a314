// The layout editor: the panorama with its ceiling and floor lines and the floor plan, both SVG,
// drawn from one state (corners in metres, ceiling height) after every change. Drag a corner on
// either view, drag the ceiling line to change the height, click a wall to add a corner, Delete
// removes the selected one; Manhattan snapping, undo and redo.
"use strict";

import * as g from "./geometry.js";

const SVG_NS = "http://www.w3.org/2000/svg";
const SAMPLES = 1024; // azimuth steps of the drawn boundaries
const SNAP_DEG = 12; // a wall this close to the room's axes snaps onto them
const DOUBTFUL = 0.5; // a wall confidence below this is marked
const CLICK_PX = 3; // a press that moves less than this is a click
const MIN_HANDLE_PX = 9; // a corner handle's radius on screen at least: a finger can take it on a phone

function node(parent, tag, attributes = {}) {
  const element = document.createElementNS(SVG_NS, tag);
  for (const [key, value] of Object.entries(attributes)) element.setAttribute(key, String(value));
  parent.appendChild(element);
  return element;
}

const points = (line) => line.map(([x, y]) => `${x.toFixed(2)},${y.toFixed(2)}`).join(" ");

export class Editor {
  constructor(pano, plan, onChange) {
    this.pano = pano;
    this.plan = plan;
    this.onChange = onChange;
    this.snap = true;
    this.maxCeiling = Infinity; // the highest ceiling the server takes (app.js sets it from the page)
    this.past = [];
    this.future = [];
    this.drag = null;
    this.selected = null;
    for (const view of [pano, plan]) {
      view.addEventListener("pointerdown", (event) => this.press(event, view));
      view.addEventListener("pointermove", (event) => this.move(event));
      view.addEventListener("pointerup", (event) => this.release(event));
    }
  }

  load(layout, imageUrl, width, height) {
    this.source = layout;
    this.width = width;
    this.height = height;
    this.rotation = g.alignmentRotation(layout.alignment);
    this.camera = layout.camera_height;
    const walls = Array.isArray(layout.wall_confidence) && layout.wall_confidence.length === layout.floor_polygon.length
      ? layout.wall_confidence.slice() : null;
    this.state = { polygon: layout.floor_polygon.map(([x, y]) => [x, y]), ceiling: layout.layout_height, walls };
    this.past = [];
    this.future = [];
    this.selected = null;
    this.pano.setAttribute("viewBox", `0 0 ${width} ${height}`);
    this.pano.replaceChildren();
    node(this.pano, "image", { href: imageUrl, width, height, preserveAspectRatio: "none" });
    this.panoLayer = node(this.pano, "g");
    this.fitPlan();
    this.render();
  }

  // The edited layout as seg2reg's layout JSON (the prediction's other keys kept for the server).
  document() {
    return { ...this.source, floor_polygon: this.state.polygon.map((p) => p.slice()), layout_height: this.state.ceiling };
  }

  problems() {
    const found = [];
    if (!g.isSimple(this.state.polygon)) found.push("two walls cross: the floor plan is not a simple polygon");
    if (!g.containsOrigin(this.state.polygon)) found.push("the camera is outside the room");
    if (!(this.state.ceiling > this.camera)) found.push("the ceiling is below the camera");
    if (this.state.ceiling > this.maxCeiling) found.push(`the ceiling is over ${this.maxCeiling} m`);
    return found;
  }

  commit(next) {
    this.past.push(this.state);
    this.future = [];
    this.state = next;
    this.render();
  }

  undo() { this.step(this.past, this.future); }
  redo() { this.step(this.future, this.past); }

  step(from, to) {
    if (!from.length) return;
    to.push(this.state);
    this.state = from.pop();
    this.selected = null;
    this.render();
  }

  // A new ceiling height, metres: above the camera and at most maxCeiling, else refused (false).
  setCeiling(metres) {
    if (!(Number.isFinite(metres) && metres > this.camera && metres <= this.maxCeiling)) return false;
    this.commit({ ...this.state, ceiling: metres });
    return true;
  }

  insertCorner(wall, point) {
    const { polygon, walls } = this.state;
    const next = polygon.slice();
    next.splice(wall + 1, 0, point);
    const nextWalls = walls && [...walls.slice(0, wall + 1), walls[wall], ...walls.slice(wall + 1)];
    this.selected = wall + 1;
    this.commit({ ...this.state, polygon: next, walls: nextWalls });
  }

  deleteSelected() {
    const { polygon, walls } = this.state;
    const index = this.selected;
    if (index === null || polygon.length <= 3) return false;
    const n = polygon.length, before = (index + n - 1) % n;
    let nextWalls = null;
    if (walls) {
      nextWalls = walls.slice();
      nextWalls[before] = Math.min(walls[before], walls[index]);
      nextWalls.splice(index, 1);
    }
    this.selected = null;
    this.commit({ ...this.state, polygon: polygon.filter((_, i) => i !== index), walls: nextWalls });
    return true;
  }

  // --- pointer interaction -------------------------------------------------------------------

  userPoint(view, event) {
    const matrix = view.getScreenCTM().inverse();
    const p = new DOMPoint(event.clientX, event.clientY).matrixTransform(matrix);
    return [p.x, p.y];
  }

  press(event, view) {
    const target = event.target;
    const role = target.dataset.role;
    if (!role) return;
    event.preventDefault();
    view.setPointerCapture(event.pointerId);
    const matrix = view.getScreenCTM();
    this.drag = {
      role, view, index: Number(target.dataset.index), moved: false,
      startX: event.clientX, startY: event.clientY, scaleX: matrix.a, scaleY: matrix.d,
      start: this.state, axis: g.dominantAngle(this.state.polygon), at: this.userPoint(view, event),
    };
    if (role.endsWith("corner")) { this.selected = this.drag.index; this.render(); }
  }

  move(event) {
    const drag = this.drag;
    if (!drag) return;
    const dx = (event.clientX - drag.startX) / drag.scaleX, dy = (event.clientY - drag.startY) / drag.scaleY;
    if (!drag.moved && Math.hypot(event.clientX - drag.startX, event.clientY - drag.startY) < CLICK_PX) return;
    drag.moved = true;
    if (drag.role === "ceiling-line") this.dragCeiling(drag, this.userPoint(drag.view, event));
    else if (drag.role.endsWith("corner")) this.dragCorner(drag, dx, dy);
  }

  release(event) {
    const drag = this.drag;
    if (!drag) return;
    this.drag = null;
    drag.view.releasePointerCapture(event.pointerId);
    if (drag.moved) {
      if (this.state !== drag.start) { this.past.push(drag.start); this.future = []; }
      this.fitPlanIfOutside();
      this.render();
    } else if (drag.role.endsWith("line") || drag.role === "wall") {
      this.clickWall(drag);
    }
  }

  dragCorner(drag, dx, dy) {
    const { polygon, ceiling } = drag.start;
    const corner = polygon[drag.index];
    let point;
    if (drag.role === "plan-corner") {
      point = [corner[0] + dx, corner[1] - dy];
    } else {
      const planeZ = drag.role === "floor-corner" ? this.camera : this.camera - ceiling;
      const [row, col] = g.worldToPixel([corner[0], corner[1], planeZ], this.rotation, this.height, this.width);
      point = g.pixelToPlane(row + dy, col + dx, planeZ, this.rotation, this.height, this.width);
      if (!point) return;
    }
    if (this.snap) point = g.snapCorner(polygon, drag.index, point, drag.axis, SNAP_DEG);
    const next = polygon.slice();
    next[drag.index] = point;
    this.state = { ...drag.start, polygon: next };
    this.render();
  }

  // The ceiling height that puts the ceiling line through the pointer, where the pointer's azimuth
  // meets the walls.
  // The pointer off the panorama (past its top edge the rows wrap round) or a ceiling above
  // maxCeiling leaves the height where it was.
  dragCeiling(drag, [x, y]) {
    if (!(y >= 0 && y <= this.height)) return;
    const d = g.pixelToDirection(y - 0.5, x - 0.5, this.rotation, this.height, this.width);
    const horizontal = Math.hypot(d[0], d[1]);
    const hit = g.rayHit(d[0] / horizontal, d[1] / horizontal, drag.start.polygon);
    if (!(d[2] < 0) || !isFinite(hit.distance)) return;
    const ceiling = this.camera - d[2] * hit.distance / horizontal;
    if (!(ceiling <= this.maxCeiling)) return;
    this.state = { ...drag.start, ceiling };
    this.render();
  }

  // A handle's radius in the view's own units: ``base``, or MIN_HANDLE_PX on screen when larger.
  handleRadius(view, viewWidth, base) {
    const onScreen = view.clientWidth || view.getBoundingClientRect().width;
    return onScreen > 0 ? Math.max(base, MIN_HANDLE_PX * viewWidth / onScreen) : base;
  }

  clickWall(drag) {
    const [x, y] = drag.at;
    const polygon = this.state.polygon;
    if (drag.role === "wall") {
      const i = drag.index;
      this.insertCorner(i, g.nearestOnSegment([x, -y], polygon[i], polygon[(i + 1) % polygon.length]).point);
      return;
    }
    const d = g.pixelToDirection(y - 0.5, x - 0.5, this.rotation, this.height, this.width);
    const horizontal = Math.hypot(d[0], d[1]);
    const hit = g.rayHit(d[0] / horizontal, d[1] / horizontal, polygon);
    if (isFinite(hit.distance)) {
      this.insertCorner(hit.wall, [d[0] / horizontal * hit.distance, d[1] / horizontal * hit.distance]);
    }
  }

  // --- drawing -------------------------------------------------------------------------------

  render() {
    this.renderPano();
    this.renderPlan();
    this.onChange(this);
  }

  doubtful(wall) { return this.state.walls !== null && this.state.walls[wall] < DOUBTFUL; }

  boundary(layer, planeZ, role) {
    const { polygon } = this.state;
    for (const line of g.boundaryPolylines(polygon, planeZ, this.rotation, this.height, this.width, SAMPLES)) {
      let run = [line[0]];
      const flush = () => {
        if (run.length < 2) return;
        const shifted = run.map(([c, r]) => [c + 0.5, r + 0.5]);
        const wall = run[1][2];
        node(layer, "polyline", { points: points(shifted), class: `${role}${this.doubtful(wall) ? " doubtful" : ""}` });
        node(layer, "polyline", { points: points(shifted), class: "hit", "data-role": `${role}-line`, "data-index": wall });
      };
      for (let k = 1; k < line.length; k++) {
        run.push(line[k]);
        if (line[k][2] !== line[k - 1][2]) { flush(); run = [line[k]]; }
      }
      flush();
    }
  }

  renderPano() {
    const layer = this.panoLayer;
    layer.replaceChildren();
    const { polygon, ceiling } = this.state;
    const floorZ = this.camera, ceilingZ = this.camera - ceiling;
    const radius = this.handleRadius(this.pano, this.width, this.width / 200);
    this.boundary(layer, ceilingZ, "ceiling");
    this.boundary(layer, floorZ, "floor");
    const project = (x, y, z) => {
      const [row, col] = g.worldToPixel([x, y, z], this.rotation, this.height, this.width);
      return [col + 0.5, row + 0.5];
    };
    polygon.forEach(([x, y], index) => {
      const edge = [];
      for (let k = 0; k <= 8; k++) edge.push(project(x, y, ceilingZ + (floorZ - ceilingZ) * k / 8));
      if (Math.abs(edge[0][0] - edge[8][0]) < this.width / 2) node(layer, "polyline", { points: points(edge), class: "edge" });
      const selected = index === this.selected ? " selected" : "";
      for (const [role, z] of [["ceiling-corner", ceilingZ], ["floor-corner", floorZ]]) {
        const [cx, cy] = project(x, y, z);
        node(layer, "circle", { cx, cy, r: radius, class: `handle${selected}`, "data-role": role, "data-index": index });
      }
    });
  }

  fitPlan() {
    const xs = this.state.polygon.map((p) => p[0]).concat([0]), ys = this.state.polygon.map((p) => -p[1]).concat([0]);
    const low = [Math.min(...xs), Math.min(...ys)], high = [Math.max(...xs), Math.max(...ys)];
    const size = Math.max(high[0] - low[0], high[1] - low[1], 1);
    const margin = 0.15 * size;
    this.planBox = [low[0] - margin, low[1] - margin, high[0] - low[0] + 2 * margin, high[1] - low[1] + 2 * margin];
    this.planUnit = size / 60;
    this.plan.setAttribute("viewBox", this.planBox.map((v) => v.toFixed(4)).join(" "));
  }

  fitPlanIfOutside() {
    const [x0, y0, w, h] = this.planBox;
    if (this.state.polygon.some(([x, y]) => x < x0 || x > x0 + w || -y < y0 || -y > y0 + h)) this.fitPlan();
  }

  renderPlan() {
    const svg = this.plan;
    svg.replaceChildren();
    const { polygon } = this.state;
    const unit = this.planUnit, n = polygon.length;
    const screen = polygon.map(([x, y]) => [x, -y]);
    node(svg, "polygon", { points: points(screen), class: "room", id: "plan-floor" });
    const lengths = g.wallLengths(polygon);
    screen.forEach((a, i) => {
      const b = screen[(i + 1) % n];
      const doubt = this.doubtful(i) ? " doubtful" : "";
      node(svg, "line", { x1: a[0], y1: a[1], x2: b[0], y2: b[1], class: `wall${doubt}`, "stroke-width": unit / 2 });
      node(svg, "line", {
        x1: a[0], y1: a[1], x2: b[0], y2: b[1], class: "hit", "stroke-width": unit * 2, "data-role": "wall", "data-index": i,
      });
      const label = node(svg, "text", { x: (a[0] + b[0]) / 2, y: (a[1] + b[1]) / 2, "font-size": unit * 1.6, class: "length" });
      label.textContent = `${lengths[i].toFixed(2)} m`;
    });
    node(svg, "circle", { cx: 0, cy: 0, r: unit * 0.8, class: "camera" });
    const radius = this.handleRadius(svg, this.planBox[2], unit * 1.1);
    screen.forEach(([x, y], index) => {
      const selected = index === this.selected ? " selected" : "";
      node(svg, "circle", { cx: x, cy: y, r: radius, class: `handle${selected}`, "data-role": "plan-corner", "data-index": index });
    });
  }
}
