// The Krok dashboard: sign in, sessions, a session's track over its floor plan, upload,
// floor plans, evaluations. Uses only the public REST API (api.js).

import { api, ApiError, clearKey, followEvents, getKey, logType, query, setKey, uploadWithProgress } from "./api.js";
import { drawHeight, drawMap, drawSite, isGeographic, OVERLAY_COLOURS, panZoom, planFrame, planShapes, SITE_COLOURS } from "./draw.js";
import { tilesFor } from "./tiles.js";

// The track endpoint takes `?strategy=` for everything but plain PDR (servers that do not
// know a strategy say so in a problem+json, which is shown).
const STRATEGIES = ["pdr", "checkpoints", "checkpoints-reset", "gnss", "wifi", "plan", "fused", "fused+checkpoints"];

const $ = (sel) => document.querySelector(sel);

// The server's dashboard options (`krok serve --tile-url`).
let serverConfig = {};
fetch("/dashboard/config.json")
  .then((r) => (r.ok ? r.json() : {}))
  .then((c) => (serverConfig = c))
  .catch(() => {});
const text = (sel, s) => ($(sel).textContent = s ?? "");
const fmt = (v, d = 2) => (v === null || v === undefined || Number.isNaN(v) ? "—" : typeof v === "number" ? v.toFixed(d) : String(v));

function showError(sel, e) {
  text(sel, e ? (e instanceof ApiError ? `${e.status}: ${e.message}` : String(e.message || e)) : "");
}

// ---- tabs and sign-in ----

function showTab(name) {
  for (const s of document.querySelectorAll("section.tab")) s.hidden = s.id !== name;
  for (const b of document.querySelectorAll("#tabs button")) b.classList.toggle("active", b.dataset.tab === name);
  if (name !== "session") stopLive();
  if (name === "sessions") loadSessions();
  if (name === "evaluations") loadEvaluations();
}

function signedIn(yes) {
  $("#signin").hidden = yes;
  $("#tabs").hidden = !yes;
  $("#signout").hidden = !yes;
  if (yes) showTab("sessions");
  else for (const s of document.querySelectorAll("section.tab")) s.hidden = true;
}

$("#signin-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  setKey($("#key").value.trim());
  try {
    await api("/v1/sessions?limit=1");
    showError("#signin-error", null);
    $("#key").value = "";
    signedIn(true);
  } catch (e) {
    clearKey();
    showError("#signin-error", e);
  }
});
$("#signout").addEventListener("click", () => {
  clearKey();
  signedIn(false);
});
for (const b of document.querySelectorAll("#tabs button")) b.addEventListener("click", () => showTab(b.dataset.tab));

// ---- sessions list: filters and cursor pages ----

const pages = { cursors: [""], index: 0, next: null };

function filterParams() {
  const f = new FormData($("#filter"));
  const secs = (v) => (v ? Math.floor(new Date(v).getTime() / 1000) : undefined);
  return { device: f.get("device"), from: secs(f.get("from")), to: secs(f.get("to")), limit: f.get("limit") || 20 };
}

async function loadSessions() {
  try {
    const page = await api(`/v1/sessions${query({ ...filterParams(), cursor: pages.cursors[pages.index] })}`);
    const tb = $("#session-table tbody");
    tb.replaceChildren();
    for (const s of page.items) {
      const tr = document.createElement("tr");
      tr.className = "session-row";
      tr.dataset.id = s.id;
      for (const [col, v] of sessionCells(s)) {
        const td = document.createElement("td");
        td.dataset.col = col;
        td.textContent = v ?? "";
        tr.appendChild(td);
      }
      tr.addEventListener("click", () => openSession(s.id));
      tb.appendChild(tr);
    }
    pages.next = page.next_cursor ?? null;
    $("#next-page").disabled = !pages.next;
    $("#prev-page").disabled = pages.index === 0;
    text("#page-info", `page ${pages.index + 1}, ${page.items.length} sessions`);
    showError("#sessions-error", null);
  } catch (e) {
    showError("#sessions-error", e);
  }
}

/** A walk's duration as h:mm:ss or m:ss. */
function duration(sec) {
  if (!Number.isFinite(sec)) return "";
  const s = Math.round(sec), h = Math.floor(s / 3600), m = Math.floor((s % 3600) / 60), r = String(s % 60).padStart(2, "0");
  return h ? `${h}:${String(m).padStart(2, "0")}:${r}` : `${m}:${r}`;
}

/** The list's cells of one session: its record, and the summary of its walk (made by the
 * server when its track was computed; a live session's may be of an older rev). */
function sessionCells(s) {
  const m = s.summary;
  // The log's clock: UTC where it maps to UTC, else seconds on the log's own clock.
  const start = m?.start_utc ? m.start_utc.replace("T", " ").replace(/\.\d+Z$|Z$/, " UTC") : m && Number.isFinite(m.start_t) ? `t ${m.start_t.toFixed(1)} s` : "";
  const err = m && m.checkpoints ? `${fmt(m.error_median_m)} / ${fmt(m.error_end_m)}` : "";
  return [
    ["created", s.created_at],
    ["id", s.id],
    ["device", s.device],
    ["site", [s.site, s.floor].filter(Boolean).join(" / ")],
    ["walker", m?.walker],
    ["start", start],
    ["duration", m ? duration(m.duration_s) : ""],
    ["steps", m?.steps],
    ["distance", m ? `${fmt(m.distance_m, 1)} m` : ""],
    ["error", err],
    ["source", `${s.source} · rev ${s.rev}${m && m.rev !== s.rev ? " (summary of rev " + m.rev + ")" : ""}`],
  ];
}

$("#filter").addEventListener("submit", (ev) => {
  ev.preventDefault();
  pages.cursors = [""];
  pages.index = 0;
  loadSessions();
});
$("#next-page").addEventListener("click", () => {
  if (!pages.next) return;
  pages.cursors[pages.index + 1] = pages.next;
  pages.index += 1;
  loadSessions();
});
$("#prev-page").addEventListener("click", () => {
  pages.index = Math.max(0, pages.index - 1);
  loadSessions();
});

// ---- one session ----

const view = { id: null, session: null, rev: -1, floors: [], planCache: new Map(), radioMap: undefined, live: null, points: [], track: null, report: null };

for (const s of STRATEGIES) {
  const o = document.createElement("option");
  o.value = o.textContent = s;
  $("#strategy").appendChild(o);
}

function trackQuery() {
  const system = $("#system").value, strategy = $("#strategy").value;
  return { system, strategy: strategy === "pdr" ? undefined : strategy };
}

async function openSession(id) {
  view.id = id;
  view.rev = -1;
  view.planCache.clear();
  view.radioMap = undefined;
  // Nothing of the previous session stays on screen while this one's track is fetched
  // (a fresh upload's track may still be computing).
  view.points = [];
  view.track = null;
  view.report = null;
  $("#map").replaceChildren();
  $("#height").replaceChildren();
  showTab("session");
  text("#session-title", id);
  try {
    view.session = await api(`/v1/sessions/${encodeURIComponent(id)}`);
    text("#session-title", `${id} · ${view.session.device ?? "?"} · ${view.session.site ?? "no site"}${view.session.floor ? " / " + view.session.floor : ""}`);
    await loadFloors();
    await refresh();
  } catch (e) {
    showError("#track-error", e);
  }
  startLive(id);
}

async function loadFloors() {
  const sel = $("#plan-floor");
  sel.replaceChildren();
  const none = document.createElement("option");
  none.value = "";
  none.textContent = "none (metric grid)";
  sel.appendChild(none);
  view.floors = [];
  if (!view.session.site) return;
  const list = await api(`/v1/sites/${encodeURIComponent(view.session.site)}/floors`);
  view.floors = list.items;
  for (const f of list.items) {
    const o = document.createElement("option");
    o.value = o.textContent = f.floor;
    sel.appendChild(o);
  }
  const want = view.session.floor && list.items.some((f) => f.floor === view.session.floor) ? view.session.floor : list.items[0]?.floor;
  sel.value = want ?? "";
}

async function currentPlan() {
  const name = $("#plan-floor").value;
  if (!name) return null;
  if (!view.planCache.has(name)) {
    const info = view.floors.find((f) => f.floor === name);
    const gj = await api(`/v1/sites/${encodeURIComponent(view.session.site)}/floors/${encodeURIComponent(name)}/plan`);
    view.planCache.set(name, planShapes(gj, info));
  }
  return view.planCache.get(name);
}

/** Fetch track and report for the chosen system/strategy and draw them. */
async function refresh() {
  if (!view.id) return;
  const id = encodeURIComponent(view.id);
  showError("#track-error", null);
  text("#track-note", "");
  const q = trackQuery();
  let tj;
  try {
    tj = await api(`/v1/sessions/${id}/track${query({ format: "json", ...q })}`);
  } catch (e) {
    view.points = [];
    view.track = null;
    $("#map").replaceChildren();
    $("#height").replaceChildren();
    showError("#track-error", e);
    return;
  }
  view.track = tj.track;
  view.points = tj.track.points;
  try {
    view.report = await api(`/v1/sessions/${id}/report${query(q)}`);
    showError("#report-error", null);
    // A server that does not know `strategy` ignores it; the report says which one ran.
    const ran = view.report.strategy ?? "pdr";
    if ((q.strategy ?? "pdr") !== ran) text("#track-note", `The server used strategy “${ran}”, not “${q.strategy}”.`);
  } catch (e) {
    view.report = null;
    showError("#report-error", e);
  }
  view.overlays = $("#overlay").checked ? await overlayTracks(id, q) : [];
  view.radioMap = await loadRadioMap();
  updateFloorSwitcher();
  await redraw();
  renderReport();
}

/** The fingerprints of the session's site's radio map (none: an empty list). */
async function loadRadioMap() {
  const site = view.session?.site;
  if (!site) return [];
  try {
    const m = await api(`/v1/sites/${encodeURIComponent(site)}/radiomap`);
    return m.fingerprints ?? [];
  } catch (e) {
    if (!(e instanceof ApiError && e.status === 404)) showError("#track-error", e);
    return [];
  }
}

/** A fingerprint's position in the track's frame (local metres as they are; WGS84 by a local
 * equirectangular mapping about the track's anchor, ample over a building). */
function fingerprintXY(pos) {
  const frame = view.track?.frame?.kind ?? view.track?.frame;
  if (pos.kind === "local") return frame === "log_local" ? [pos.east_m, pos.north_m] : null;
  const a = view.track?.anchor;
  if (!a) return null;
  const [ox, oy] = view.track.anchor_offset ?? [0, 0];
  const k = Math.PI / 180 * 6371008.8;
  return [ox + (pos.lon - a.lon_deg) * k * Math.cos(a.lat_deg * Math.PI / 180), oy + (pos.lat - a.lat_deg) * k];
}

/** The other strategies' tracks for the overlay; a strategy the server refuses is left out
 * (and named in the legend). */
async function overlayTracks(id, q) {
  const chosen = q.strategy ?? "pdr";
  const out = [];
  for (const o of $("#strategy").options) {
    const name = o.value;
    if (name === chosen) continue;
    try {
      const t = await api(`/v1/sessions/${id}/track${query({ format: "json", system: q.system, strategy: name === "pdr" ? undefined : name })}`);
      out.push({ name, points: t.track.points });
    } catch (e) {
      out.push({ name, points: [], error: `${e.status}: ${e.message}` });
    }
  }
  return out;
}

function updateFloorSwitcher() {
  const sel = $("#track-floor"), keep = sel.value;
  const floors = [...new Set(view.points.map((p) => p.floor).filter((f) => f !== null && f !== undefined))].sort((a, b) => a - b);
  sel.replaceChildren();
  const all = document.createElement("option");
  all.value = "";
  all.textContent = "all";
  sel.appendChild(all);
  for (const f of floors) {
    const o = document.createElement("option");
    o.value = String(f);
    o.textContent = `floor ${f}`;
    sel.appendChild(o);
  }
  sel.value = floors.map(String).includes(keep) ? keep : "";
}

async function redraw() {
  const tf = $("#track-floor").value;
  const pts = tf === "" ? view.points : view.points.filter((p) => String(p.floor) === tf);
  const ev = view.report?.evaluation;
  const checkpoints = (ev?.checkpoints ?? [])
    .filter((c) => tf === "" || c.truth_floor === null || c.truth_floor === undefined || String(c.truth_floor) === tf)
    .map((c) => ({ x: c.truth_east_m, y: c.truth_north_m, estX: c.est_east_m, estY: c.est_north_m, label: `checkpoint ${c.index}${c.label ? " " + c.label : ""}: error ${fmt(c.error_m)} m` }));
  // The report's GNSS fixes with whether the filter used them and why not.
  // Only fixes the server could place in the track's frame.
  const gnss = (view.report?.gnss_fixes ?? [])
    .filter((g) => Number.isFinite(g.east_m) && Number.isFinite(g.north_m))
    .map((g) => ({ x: g.east_m, y: g.north_m, used: !!g.used, reason: g.reason ? String(g.reason).replaceAll("_", " ") : null, accuracy: g.accuracy_m }));
  let plan = null;
  try {
    plan = await currentPlan();
  } catch (e) {
    showError("#track-error", e);
  }
  // Map tiles only where the track is on the Earth and no floor plan is drawn.
  const anchor = view.track?.anchor;
  const tiles = !plan && serverConfig.tile_url && anchor
    ? (v) => tilesFor(serverConfig.tile_url, anchor, view.track.anchor_offset ?? [0, 0], v)
    : null;
  const onFloor = (ps) => (tf === "" ? ps : ps.filter((p) => String(p.floor) === tf));
  const overlays = (view.overlays ?? []).map((o) => ({ name: o.name, track: onFloor(o.points).map((p) => [p.east_m, p.north_m]) }));
  const radio = (view.radioMap ?? [])
    .filter((f) => tf === "" || f.floor === null || f.floor === undefined || String(f.floor) === tf)
    .map((f) => ({ xy: fingerprintXY(f.pos), label: `radio-map fingerprint: ${Object.keys(f.rssi ?? {}).length} access points${f.floor !== null && f.floor !== undefined ? ", floor " + f.floor : ""}` }))
    .filter((f) => f.xy);
  drawMap($("#map"), { track: pts.map((p) => [p.east_m, p.north_m]), checkpoints, gnss, plan, tiles, overlays, radio });
  const legend = $("#overlay-legend");
  legend.replaceChildren();
  (view.overlays ?? []).forEach((o, i) => {
    const k = document.createElement("span");
    k.className = "k ov";
    k.style.background = OVERLAY_COLOURS[i % OVERLAY_COLOURS.length];
    legend.append(k, ` ${o.name}${o.error ? " (" + o.error + ")" : ""} `);
  });
  // True floors where the checkpoints know them (the start is the track's first point).
  const truth = (ev?.checkpoints ?? []).map((c) => ({ t: c.t, floor: c.truth_floor }));
  drawHeight($("#height"), view.points, { truth, storey: serverConfig.storey_m ?? 3.5, floorName: floorNamer() });
}

/** Floor labels in the session's own names: a session floor like `F1` names the track's
 * start floor, and the others count from it (F2 one storey up); else the log's numbers. */
function floorNamer() {
  const f0 = view.points.find((p) => p.floor !== null && p.floor !== undefined)?.floor;
  const m = /^(.*?)(-?\d+)$/.exec(view.session?.floor ?? "");
  if (m && f0 !== undefined) return (f) => (f === f0 ? view.session.floor : `${m[1]}${Number(m[2]) + f - f0}`);
  if (view.session?.floor && f0 !== undefined) return (f) => (f === f0 ? view.session.floor : `floor ${f}`);
  return (f) => `floor ${f}`;
}

function renderReport() {
  const tb = $("#segments tbody");
  tb.replaceChildren();
  const ev = view.report?.evaluation;
  if (!ev) {
    text("#report-summary", "");
    return;
  }
  text(
    "#report-summary",
    `system ${view.report.system}, strategy ${view.report.strategy ?? "pdr"}: ${ev.steps} steps, ${fmt(ev.walked_m, 1)} m walked, end error ${fmt(ev.end_error_m)} m (${fmt(ev.end_error_pct, 1)} %), ${ev.checkpoints.length} checkpoints`,
  );
  for (const s of ev.segments ?? []) {
    const tr = document.createElement("tr");
    // The distance error is the server's: against the true walked length where the log knows
    // it, against the straight line only on a straight segment, else none.
    tr.dataset.straight = String(!!s.straight);
    tr.dataset.basis = s.distance_basis ?? "";
    const pct = s.distance_error_pct === null || s.distance_error_pct === undefined ? "—" : `${s.distance_error_pct >= 0 ? "+" : ""}${fmt(s.distance_error_pct, 1)}`;
    const cells = [["from", s.from], ["to", s.to], ["steps", s.steps], ["measured", fmt(s.measured_m)], ["truth-walked", fmt(s.truth_walked_m)],
      ["straight", fmt(s.straight_m ?? s.truth_m)], ["ratio", fmt(s.walked_straight_ratio)], ["basis", s.distance_basis ?? "—"], ["dist-err", pct],
      ["az", fmt(s.measured_azimuth_deg, 1)], ["truth-az", fmt(s.truth_azimuth_deg, 1)], ["dh", fmt(s.measured_height_change_m)], ["truth-dh", fmt(s.truth_height_change_m)],
      ["end-err", fmt(s.end_error_m)], ["end-err-pct", fmt(s.end_error_pct, 1)], ["floor", s.floor_correct === null || s.floor_correct === undefined ? "—" : s.floor_correct ? "yes" : "no"]];
    for (const [col, c] of cells) {
      const td = document.createElement("td");
      td.dataset.col = col;
      td.textContent = String(c);
      tr.appendChild(td);
    }
    tb.appendChild(tr);
  }
}

for (const sel of ["#system", "#strategy", "#overlay"]) $(sel).addEventListener("change", refresh);
$("#plan-floor").addEventListener("change", redraw);
$("#track-floor").addEventListener("change", redraw);
$("#back").addEventListener("click", () => showTab("sessions"));

// ---- live updates: the session's events stream; a new rev refetches the track ----

function startLive(id) {
  stopLive();
  const ctl = new AbortController();
  view.live = ctl;
  const run = async () => {
    while (!ctl.signal.aborted) {
      try {
        text("#live-status", "following updates");
        await followEvents(`/v1/sessions/${encodeURIComponent(id)}/events`, (name, data) => {
          if (name === "deleted") {
            text("#live-status", "deleted");
            ctl.abort();
            return;
          }
          if (name !== "rev") return;
          const { rev } = JSON.parse(data);
          if (view.rev !== -1 && rev !== view.rev) refresh();
          view.rev = rev;
          text("#live-status", `following updates · rev ${rev}`);
        }, ctl.signal);
      } catch (e) {
        if (ctl.signal.aborted) return;
        text("#live-status", "not following updates");
        if (e instanceof ApiError) return; // 404 or 401: retrying will not help
      }
      await new Promise((r) => setTimeout(r, 2000)); // the stream ended: reconnect
    }
  };
  run();
}

function stopLive() {
  view.live?.abort();
  view.live = null;
}

// ---- upload ----

$("#upload-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const f = new FormData(ev.target);
  const file = f.get("file");
  const bar = $("#upload-progress");
  showError("#upload-error", null);
  try {
    const body = {};
    for (const k of ["device", "site", "floor"]) if (f.get(k)) body[k] = f.get(k);
    const s = await api("/v1/sessions", { method: "POST", json: body });
    bar.hidden = false;
    bar.value = 0;
    text("#upload-status", `uploading ${file.name}…`);
    const rep = await uploadWithProgress(`/v1/sessions/${encodeURIComponent(s.id)}/log${query({ name: file.name })}`, file, logType(file.name), (p) => (bar.value = Math.round(p * 100)));
    bar.value = 100;
    text("#upload-status", `uploaded: ${rep.format} log, ${rep.lines_read} lines, ${rep.malformed} malformed`);
    openSession(s.id);
  } catch (e) {
    showError("#upload-error", e);
    text("#upload-status", "");
  }
});

// ---- site view: every session's stored track on a floor's plan, in a time window ----

const site = { tracks: [], plan: null, info: null };

function siteParams() {
  const f = new FormData($("#site-form"));
  const secs = (v) => (v ? Math.floor(new Date(v).getTime() / 1000) : undefined);
  // A simplified line (25 cm) is plenty on a building's plan.
  return { site: f.get("site"), floor: f.get("floor"), walker: f.get("walker"), from: secs(f.get("from")), to: secs(f.get("to")), simplify: 0.25, limit: 100 };
}

/** Every page of `/v1/tracks` (at most 20 of 100 tracks). */
async function storedTracks(params) {
  const out = [];
  let cursor = "";
  for (let i = 0; i < 20; i++) {
    const page = await api(`/v1/tracks${query({ ...params, cursor })}`);
    out.push(...page.items);
    if (!page.next_cursor) break;
    cursor = page.next_cursor;
  }
  return out;
}

/** A point in the drawing's metres: a lon/lat plan's frame where the point has lon/lat (so
 * sessions started at different places line up), else the track's own east/north (MSFT
 * waypoint metres are the plan's frame already); without a plan, lon/lat about the first. */
function siteXY(info, tracks) {
  const geoPlan = info && isGeographic(info.bbox) ? planFrame(info) : null;
  const first = tracks.flatMap((t) => t.points).find((p) => Number.isFinite(p.lat) && Number.isFinite(p.lon));
  const k = (Math.PI / 180) * 6371008.8;
  return (p) => {
    const geo = Number.isFinite(p.lat) && Number.isFinite(p.lon);
    if (geoPlan && geo) return geoPlan(p.lon, p.lat);
    if (!info && first && geo) return [(p.lon - first.lon) * k * Math.cos((first.lat * Math.PI) / 180), (p.lat - first.lat) * k];
    return [p.east_m, p.north_m];
  };
}

async function loadSite() {
  const params = siteParams();
  showError("#site-error", null);
  text("#site-status", "loading…");
  try {
    const enc = encodeURIComponent;
    const floors = await api(`/v1/sites/${enc(params.site)}/floors`);
    const dl = $("#site-floors");
    dl.replaceChildren(...floors.items.map((f) => Object.assign(document.createElement("option"), { value: f.floor })));
    site.info = params.floor ? floors.items.find((f) => f.floor === params.floor) ?? null : null;
    site.plan = site.info ? planShapes(await api(`/v1/sites/${enc(params.site)}/floors/${enc(params.floor)}/plan`), site.info) : null;
    site.tracks = await storedTracks(params);
    drawSiteView();
    const stale = site.tracks.filter((t) => t.stale).length;
    text("#site-status", `${site.tracks.length} tracks${stale ? `, ${stale} being recomputed` : ""}${site.plan ? "" : params.floor ? " (no plan of this floor)" : ""}`);
  } catch (e) {
    text("#site-status", "");
    showError("#site-error", e);
  }
}

function drawSiteView() {
  const xy = siteXY(site.info, site.tracks);
  const tracks = site.tracks.map((t) => ({
    id: t.session_id,
    label: `${t.session_id}${t.device ? " · " + t.device : ""}${t.walker_id ? " · walker " + t.walker_id : ""}: ${t.points.length} of ${t.points_total} points`,
    xy: t.points.map(xy),
  }));
  drawSite($("#site-map"), { plan: site.plan, tracks });
  const ul = $("#site-legend");
  ul.replaceChildren();
  tracks.filter((t) => t.xy.length).forEach((t, i) => {
    const li = document.createElement("li");
    li.dataset.session = t.id;
    const k = document.createElement("span");
    k.className = "k";
    k.style.background = SITE_COLOURS[i % SITE_COLOURS.length];
    li.append(k, ` ${t.label}`);
    li.addEventListener("click", () => openSession(t.id));
    ul.appendChild(li);
  });
}

$("#site-form").addEventListener("submit", (ev) => {
  ev.preventDefault();
  loadSite();
});
$("#site-fit").addEventListener("click", () => {
  const svg = $("#site-map");
  if (svg.dataset.fit) svg.setAttribute("viewBox", svg.dataset.fit);
});
panZoom($("#site-map"), (target) => {
  const id = target.closest?.("[data-session]")?.dataset.session;
  if (id) openSession(id);
});
// The session's map pans and zooms too (a redraw fits the walk again).
panZoom($("#map"));

// ---- floor plans ----

$("#plan-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const f = new FormData(ev.target);
  showError("#sites-error", null);
  try {
    const path = `/v1/sites/${encodeURIComponent(f.get("site"))}/floors/${encodeURIComponent(f.get("floor"))}/plan`;
    let size = { width_m: f.get("width_m"), height_m: f.get("height_m") };
    const info = f.get("info");
    if (info && info.size && !size.width_m && !size.height_m) {
      // MSFT floor_info.json: {"map_info": {"width": …, "height": …}} in metres.
      const mi = JSON.parse(await info.text()).map_info ?? {};
      size = { width_m: mi.width, height_m: mi.height };
    }
    await api(path + query(size), {
      method: "PUT", body: f.get("file"), headers: { "Content-Type": "application/geo+json" },
    });
    text("#sites-status", `saved the plan of ${f.get("site")} / ${f.get("floor")}`);
  } catch (e) {
    showError("#sites-error", e);
  }
});

$("#floors-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  const site = new FormData(ev.target).get("site");
  try {
    const list = await api(`/v1/sites/${encodeURIComponent(site)}/floors`);
    const ul = $("#floor-list");
    ul.replaceChildren();
    for (const fl of list.items) {
      const li = document.createElement("li");
      li.textContent = `${fl.floor}: ${fl.size} bytes, updated ${fl.updated_at}${fl.width_m ? `, ${fl.width_m} × ${fl.height_m} m` : ""}`;
      ul.appendChild(li);
    }
    if (!list.items.length) text("#sites-status", `no floor plans for ${site}`);
  } catch (e) {
    showError("#sites-error", e);
  }
});

// ---- evaluations (an API other servers may not have yet) ----

async function loadEvaluations() {
  showError("#eval-error", null);
  try {
    const list = await api("/v1/evaluations");
    $("#eval-unavailable").hidden = true;
    $("#eval-ui").hidden = false;
    const ul = $("#eval-list");
    ul.replaceChildren();
    for (const e of list.items ?? list) {
      const li = document.createElement("li");
      li.className = "eval-item";
      li.textContent = `${e.created_at ?? ""} ${e.id}: ${e.status ?? ""} ${e.done ?? ""}/${e.total ?? ""}${e.error ? " — " + e.error : ""}`;
      li.addEventListener("click", () => showEvaluation(e.id));
      ul.appendChild(li);
    }
  } catch (e) {
    if (e instanceof ApiError && (e.status === 404 || e.status === 405)) {
      $("#eval-unavailable").hidden = false;
      $("#eval-ui").hidden = true;
    } else showError("#eval-error", e);
  }
}

// Bumped per call, so a slower earlier call never mixes its plots into a later one's.
let evaluationShown = 0;

async function showEvaluation(id) {
  const mine = ++evaluationShown;
  try {
    const e = await api(`/v1/evaluations/${encodeURIComponent(id)}`);
    if (mine !== evaluationShown) return;
    text("#eval-detail", e.markdown ?? `${e.status} ${e.done}/${e.total}${e.error ? "\n" + e.error : ""}`);
    // The plots need the key, so they are fetched and shown as blob images; all are
    // fetched before any is shown.
    const svgs = [];
    for (const p of e.plots ?? []) svgs.push([p, await api(p, { as: "text" })]);
    if (mine !== evaluationShown) return;
    const imgs = svgs.map(([p, svg]) => {
      const img = document.createElement("img");
      img.className = "eval-plot";
      img.alt = p.split("/").pop();
      img.src = URL.createObjectURL(new Blob([svg], { type: "image/svg+xml" }));
      return img;
    });
    $("#eval-plots").replaceChildren(...imgs);
  } catch (err) {
    showError("#eval-error", err);
  }
}

$("#eval-form").addEventListener("submit", async (ev) => {
  ev.preventDefault();
  showError("#eval-error", null);
  try {
    const body = JSON.parse(new FormData(ev.target).get("body"));
    const created = await api("/v1/evaluations", { method: "POST", json: body });
    // Poll until it is neither queued nor running.
    for (let i = 0; i < 600; i++) {
      const e = await api(`/v1/evaluations/${encodeURIComponent(created.id)}`);
      text("#eval-status", `${e.id}: ${e.status} ${e.done}/${e.total}`);
      if (!["pending", "queued", "running"].includes(e.status)) break;
      await new Promise((r) => setTimeout(r, 1000));
    }
    loadEvaluations();
    showEvaluation(created.id);
  } catch (e) {
    showError("#eval-error", e);
  }
});

signedIn(!!getKey());
