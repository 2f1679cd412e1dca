// SVG drawing: the floor plan, the track, checkpoints and GNSS fixes in the track's metric
// frame (x east, y north, metres), and the height/floor chart. No library: a few elements.

const NS = "http://www.w3.org/2000/svg";

export function el(name, attrs = {}, parent) {
  const e = document.createElementNS(NS, name);
  for (const [k, v] of Object.entries(attrs)) e.setAttribute(k, String(v));
  if (parent) parent.appendChild(e);
  return e;
}

export const isGeographic = (b) => b[0] >= -180 && b[2] <= 180 && b[1] >= -90 && b[3] <= 90 && b[2] - b[0] < 1 && b[3] - b[1] < 1;

/**
 * A function mapping the plan's coordinates to the track frame's metres. MSFT plans are in
 * lon/lat while their waypoints are metres from the south-west corner of the plan's bounding
 * box, scaled so the box is `width_m` × `height_m` (floor_info.json); without those sizes a
 * lon/lat plan is projected locally (equirectangular, good to ~0.5 % over a building), and a
 * plan that is not lon/lat is taken to be metres already.
 */
export function planFrame(info) {
  const b = info.bbox;
  if (!isGeographic(b)) return (x, y) => [x, y];
  const w = b[2] - b[0] || 1, h = b[3] - b[1] || 1;
  if (info.width_m && info.height_m) return (x, y) => [((x - b[0]) / w) * info.width_m, ((y - b[1]) / h) * info.height_m];
  const kx = 111320 * Math.cos((((b[1] + b[3]) / 2) * Math.PI) / 180), ky = 110574;
  return (x, y) => [(x - b[0]) * kx, (y - b[1]) * ky];
}

/** The plan's drawable parts in metres: {rings: [[x,y]...] closed, lines: [[x,y]...]}. */
export function planShapes(geojson, info) {
  const f = planFrame(info);
  const rings = [], lines = [];
  const conv = (ps) => ps.map((p) => f(p[0], p[1]));
  const geom = (g) => {
    if (!g) return;
    const c = g.coordinates;
    switch (g.type) {
      case "Polygon": c.forEach((r) => rings.push(conv(r))); break;
      case "MultiPolygon": c.forEach((p) => p.forEach((r) => rings.push(conv(r)))); break;
      case "LineString": lines.push(conv(c)); break;
      case "MultiLineString": c.forEach((l) => lines.push(conv(l))); break;
      case "GeometryCollection": g.geometries.forEach(geom); break;
      default: break; // points carry no outline worth drawing
    }
  };
  if (geojson.type === "FeatureCollection") geojson.features.forEach((ft) => geom(ft.geometry));
  else if (geojson.type === "Feature") geom(geojson.geometry);
  else geom(geojson);
  return { rings, lines };
}

const path = (ps, close) => ps.map((p, i) => `${i ? "L" : "M"}${p[0].toFixed(2)} ${(-p[1]).toFixed(2)}`).join("") + (close ? "Z" : "");

function bounds(groups) {
  let b = [Infinity, Infinity, -Infinity, -Infinity];
  for (const ps of groups) for (const [x, y] of ps) if (Number.isFinite(x) && Number.isFinite(y)) b = [Math.min(b[0], x), Math.min(b[1], y), Math.max(b[2], x), Math.max(b[3], y)];
  return Number.isFinite(b[0]) ? b : [0, 0, 10, 10];
}

// A floor plan's rings and lines, under what is drawn after it.
function drawPlan(svg, plan) {
  const g = el("g", { class: "plan" }, svg);
  for (const r of plan.rings) el("path", { d: path(r, true), class: "plan-ring" }, g);
  for (const l of plan.lines) el("path", { d: path(l, false), class: "plan-line" }, g);
}

function niceStep(span) {
  const raw = span / 10, p = 10 ** Math.floor(Math.log10(raw));
  return [1, 2, 5, 10].map((m) => m * p).find((s) => s >= raw);
}

/**
 * Draw the map. `track`: [[x,y]...]; `checkpoints`: [{x,y,estX,estY,label}]; `gnss`: [{x,y,used,reason}];
 * `plan`: planShapes() or null (then a metric grid is drawn); `tiles`: optional, see tiles.js.
 */
/** Colours of overlaid strategies (the chosen one is drawn on top in the track colour). */
export const OVERLAY_COLOURS = ["#2ca02c", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#7f7f7f"];

export function drawMap(svg, { track, checkpoints, gnss, plan, tiles, overlays = [], radio = [] }) {
  svg.replaceChildren();
  // Fit the walk, not the whole building: the plan around it is clipped by the view box.
  const walk = [track, checkpoints.map((c) => [c.x, c.y]), gnss.map((g) => [g.x, g.y])];
  const b = walk.some((g) => g.length) ? bounds(walk) : bounds(plan ? [...plan.rings, ...plan.lines] : []);
  const pad = Math.max(10, Math.max(b[2] - b[0], b[3] - b[1]) * 0.25);
  const [x0, y0, x1, y1] = [b[0] - pad, b[1] - pad, b[2] + pad, b[3] + pad];
  svg.setAttribute("viewBox", `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`);
  svg.setAttribute("preserveAspectRatio", "xMidYMid meet");

  if (tiles) {
    // Map tiles under everything (`tiles(view)` → [{href, x, y, w, h}], y = the tile's north edge).
    const g = el("g", { class: "tiles" }, svg);
    for (const t of tiles([x0, y0, x1, y1])) {
      el("image", { href: t.href, x: t.x, y: -t.y, width: t.w, height: t.h, preserveAspectRatio: "none", class: "tile" }, g);
    }
  }
  if (plan) {
    drawPlan(svg, plan);
  } else {
    const g = el("g", { class: "grid" }, svg);
    const s = niceStep(Math.max(x1 - x0, y1 - y0));
    for (let x = Math.ceil(x0 / s) * s; x <= x1; x += s) {
      el("line", { x1: x, y1: -y0, x2: x, y2: -y1, class: "grid-line" }, g);
      el("text", { x: x, y: -y0, class: "grid-label", "font-size": (x1 - x0) / 70 }, g).textContent = `${+x.toFixed(3)} m`;
    }
    for (let y = Math.ceil(y0 / s) * s; y <= y1; y += s) el("line", { x1: x0, y1: -y, x2: x1, y2: -y, class: "grid-line" }, g);
  }

  const r = Math.max(0.3, (x1 - x0) / 250);
  const rg = el("g", { class: "radiomap" }, svg);
  for (const f of radio) {
    const m = el("circle", { cx: f.xy[0], cy: -f.xy[1], r: r * 0.7, class: "radiomap-point" }, rg);
    el("title", {}, m).textContent = f.label;
  }
  overlays.forEach((o, i) => {
    if (!o.track.length) return;
    const line = el("polyline", {
      points: o.track.map((p) => `${p[0].toFixed(2)},${(-p[1]).toFixed(2)}`).join(" "),
      class: "overlay",
      "data-strategy": o.name,
      stroke: OVERLAY_COLOURS[i % OVERLAY_COLOURS.length],
    }, svg);
    el("title", {}, line).textContent = o.name;
  });
  if (track.length) {
    el("polyline", { points: track.map((p) => `${p[0].toFixed(2)},${(-p[1]).toFixed(2)}`).join(" "), class: "track" }, svg);
    const [sx, sy] = track[0], [ex, ey] = track[track.length - 1];
    el("circle", { cx: sx, cy: -sy, r, class: "track-start" }, svg);
    el("circle", { cx: ex, cy: -ey, r, class: "track-end" }, svg);
  }
  const cg = el("g", { class: "checkpoints" }, svg);
  // The error at each checkpoint: from the truth to where the track was then.
  for (const c of checkpoints) {
    if (Number.isFinite(c.estX) && Number.isFinite(c.estY)) el("line", { x1: c.x, y1: -c.y, x2: c.estX, y2: -c.estY, class: "checkpoint-error" }, cg);
  }
  for (const c of checkpoints) {
    const m = el("circle", { cx: c.x, cy: -c.y, r: r * 1.6, class: "checkpoint" }, cg);
    el("title", {}, m).textContent = c.label;
  }
  const gg = el("g", { class: "gnss" }, svg);
  for (const f of gnss) {
    const q = r * 0.6;
    const m = el("rect", { x: f.x - q, y: -f.y - q, width: 2 * q, height: 2 * q, class: f.used ? "gnss-used" : "gnss-rejected" }, gg);
    const acc = Number.isFinite(f.accuracy) ? ` (±${f.accuracy.toFixed(1)} m)` : "";
    el("title", {}, m).textContent = f.used ? `GNSS fix used${acc}` : `GNSS fix rejected: ${f.reason || "no reason given"}${acc}`;
  }
}

/**
 * Height and floors over time, on one axis in metres above the start: the barometric height
 * (`points[].up_m`), the estimated floor as a step line at (floor − start floor) × `storey`
 * (the engine's storey height), and the true floor at each checkpoint (`truth`: [{t, floor}])
 * where the log knows it. `floorName(f)` labels floor f on the right; a legend names the lines.
 */
export function drawHeight(svg, points, { truth = [], storey = 3.5, floorName = (f) => `floor ${f}` } = {}) {
  svg.replaceChildren();
  const W = 800, H = 200, L = 50, R = 70, T = 24, B = 25;
  svg.setAttribute("viewBox", `0 0 ${W} ${H}`);
  const known = (v) => v !== null && v !== undefined;
  const hs = points.filter((p) => known(p.up_m));
  const fp = points.filter((p) => known(p.floor));
  if (!points.length || (!hs.length && !fp.length)) {
    el("text", { x: W / 2, y: H / 2, class: "empty", "text-anchor": "middle" }, svg).textContent = "no barometer: no height or floor";
    return;
  }
  // Floors are counted from the start's: floor f sits (f − f0) storeys above the start.
  const f0 = fp.length ? fp[0].floor : truth.find((c) => known(c.floor))?.floor ?? 0;
  const atFloor = (f) => (f - f0) * storey;
  const tr = truth.filter((c) => known(c.floor) && Number.isFinite(c.t));
  const t0 = points[0].t, t1 = points[points.length - 1].t || t0 + 1;
  const ys = [0, ...hs.map((p) => p.up_m), ...fp.map((p) => atFloor(p.floor)), ...tr.map((c) => atFloor(c.floor))];
  const u0 = Math.min(...ys) - 1, u1 = Math.max(...ys) + 1;
  const X = (t) => L + ((Math.min(Math.max(t, t0), t1) - t0) / (t1 - t0 || 1)) * (W - L - R);
  const Y = (u) => T + (1 - (u - u0) / (u1 - u0)) * (H - T - B);
  el("line", { x1: L, y1: H - B, x2: W - R, y2: H - B, class: "axis" }, svg);
  el("line", { x1: L, y1: T, x2: L, y2: H - B, class: "axis" }, svg);
  // Metre ticks on the left, floor names on the right, both of the one scale.
  const step = niceStep(u1 - u0) * 2;
  for (let u = Math.ceil(u0 / step) * step; u <= u1; u += step) {
    el("line", { x1: L - 3, y1: Y(u), x2: L, y2: Y(u), class: "axis" }, svg);
    el("text", { x: L - 5, y: Y(u) + 4, class: "axis-label", "text-anchor": "end" }, svg).textContent = `${+u.toFixed(1)} m`;
  }
  const floors = [...fp.map((p) => p.floor), ...tr.map((c) => c.floor)];
  if (floors.length) {
    for (let f = Math.min(...floors); f <= Math.max(...floors); f++) {
      el("line", { x1: L, y1: Y(atFloor(f)), x2: W - R, y2: Y(atFloor(f)), class: "floor-grid" }, svg);
      el("text", { x: W - R + 4, y: Y(atFloor(f)) + 4, class: "axis-label floor-label" }, svg).textContent = floorName(f);
    }
  }
  el("text", { x: W - R, y: H - 5, class: "axis-label", "text-anchor": "end" }, svg).textContent = `${(t1 - t0).toFixed(0)} s`;
  if (hs.length) el("polyline", { points: hs.map((p) => `${X(p.t).toFixed(1)},${Y(p.up_m).toFixed(1)}`).join(" "), class: "height-line" }, svg);
  if (fp.length) {
    const d = fp.map((p, i) => (i ? `H${X(p.t).toFixed(1)}V${Y(atFloor(p.floor)).toFixed(1)}` : `M${X(p.t).toFixed(1)} ${Y(atFloor(p.floor)).toFixed(1)}`)).join("") + `H${X(t1).toFixed(1)}`;
    el("path", { d, class: "floor-line" }, svg);
  }
  for (const c of tr) {
    const m = el("circle", { cx: X(c.t), cy: Y(atFloor(c.floor)), r: 4, class: "true-floor" }, svg);
    el("title", {}, m).textContent = `true floor ${floorName(c.floor)} at ${(c.t - t0).toFixed(0)} s`;
  }
  // The legend: only the lines drawn.
  const items = [
    hs.length && ["height-line", "estimated height (barometer)"],
    fp.length && ["floor-line", `estimated floor (× ${storey} m storey)`],
    tr.length && ["true-floor", "true floor (checkpoints)"],
  ].filter(Boolean);
  const lg = el("g", { class: "legend" }, svg);
  let x = L + 6;
  for (const [cls, label] of items) {
    const g = el("g", { class: "legend-item", "data-line": cls }, lg);
    if (cls === "true-floor") el("circle", { cx: x + 8, cy: 11, r: 4, class: "true-floor" }, g);
    else el("line", { x1: x, y1: 11, x2: x + 16, y2: 11, class: cls }, g);
    el("text", { x: x + 21, y: 15, class: "legend-label" }, g).textContent = label;
    x += 30 + label.length * 6.2;
  }
}

/** Colours of the site view's tracks, one per session. */
export const SITE_COLOURS = ["#1565c0", "#2ca02c", "#d62728", "#9467bd", "#ff7f0e", "#8c564b", "#e377c2", "#17becf", "#7f7f7f", "#bcbd22"];

/**
 * Draw the site view: the floor plan (or a metric grid) and every session's track, fitted
 * to the tracks (the plan when there is none). `tracks`: [{id, label, xy: [[x,y]...]}].
 */
export function drawSite(svg, { plan, tracks }) {
  svg.replaceChildren();
  const drawn = tracks.filter((t) => t.xy.length);
  const b = drawn.length ? bounds(drawn.map((t) => t.xy)) : bounds(plan ? [...plan.rings, ...plan.lines] : []);
  const pad = Math.max(5, Math.max(b[2] - b[0], b[3] - b[1]) * 0.1);
  const [x0, y0, x1, y1] = [b[0] - pad, b[1] - pad, b[2] + pad, b[3] + pad];
  const box = `${x0} ${-y1} ${x1 - x0} ${y1 - y0}`;
  svg.setAttribute("viewBox", box);
  svg.dataset.fit = box;
  svg.setAttribute("preserveAspectRatio", "xMidYMid meet");
  if (plan) {
    drawPlan(svg, plan);
  } else {
    // A grid well beyond the fitted box, so panning does not leave it at once.
    const g = el("g", { class: "grid" }, svg);
    const s = niceStep(Math.max(x1 - x0, y1 - y0));
    const [gx0, gy0, gx1, gy1] = [x0 - 5 * (x1 - x0), y0 - 5 * (y1 - y0), x1 + 5 * (x1 - x0), y1 + 5 * (y1 - y0)];
    for (let x = Math.ceil(gx0 / s) * s; x <= gx1; x += s) el("line", { x1: x, y1: -gy0, x2: x, y2: -gy1, class: "grid-line" }, g);
    for (let y = Math.ceil(gy0 / s) * s; y <= gy1; y += s) el("line", { x1: gx0, y1: -y, x2: gx1, y2: -y, class: "grid-line" }, g);
  }
  const r = Math.max(0.2, (x1 - x0) / 400);
  drawn.forEach((t, i) => {
    const colour = SITE_COLOURS[i % SITE_COLOURS.length];
    const g = el("g", { class: "site-track-group", "data-session": t.id }, svg);
    const line = el("polyline", { points: t.xy.map((p) => `${p[0].toFixed(2)},${(-p[1]).toFixed(2)}`).join(" "), class: "site-track", "data-session": t.id, stroke: colour }, g);
    el("title", {}, line).textContent = t.label;
    const [sx, sy] = t.xy[0];
    el("circle", { cx: sx, cy: -sy, r, class: "site-track-start", fill: colour }, g);
  });
}

/**
 * Pan (drag) and zoom (wheel, about the pointer) an SVG by its viewBox. `onClick(target)` is
 * called for a click that was not a drag. Attach once; redrawing resets the viewBox.
 */
export function panZoom(svg, onClick) {
  let drag = null;
  const box = () => svg.getAttribute("viewBox")?.split(/[ ,]+/).map(Number);
  // SVG units per screen pixel (uniform under `meet`).
  const unit = () => 1 / (svg.getScreenCTM()?.a || 1);
  svg.addEventListener("wheel", (ev) => {
    const b = box();
    const ctm = svg.getScreenCTM();
    if (!b || !ctm) return;
    ev.preventDefault();
    const k = ev.deltaY > 0 ? 1.25 : 0.8;
    const pt = new DOMPoint(ev.clientX, ev.clientY).matrixTransform(ctm.inverse());
    svg.setAttribute("viewBox", `${pt.x - (pt.x - b[0]) * k} ${pt.y - (pt.y - b[1]) * k} ${b[2] * k} ${b[3] * k}`);
  }, { passive: false });
  svg.addEventListener("pointerdown", (ev) => {
    const b = box();
    if (!b) return;
    drag = { x: ev.clientX, y: ev.clientY, b, u: unit(), moved: false, target: ev.target };
  });
  svg.addEventListener("pointermove", (ev) => {
    if (!drag) return;
    const dx = ev.clientX - drag.x, dy = ev.clientY - drag.y;
    if (Math.abs(dx) + Math.abs(dy) > 3) drag.moved = true;
    if (!drag.moved) return;
    svg.setAttribute("viewBox", `${drag.b[0] - dx * drag.u} ${drag.b[1] - dy * drag.u} ${drag.b[2]} ${drag.b[3]}`);
  });
  const end = () => {
    if (drag && !drag.moved && onClick) onClick(drag.target);
    drag = null;
  };
  svg.addEventListener("pointerup", end);
  svg.addEventListener("pointerleave", () => (drag = null));
}
