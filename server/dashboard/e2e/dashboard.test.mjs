// End to end: `krok serve --demo` on a temp database, Debian's chromium driven by
// playwright-core. Signs in with the demo's printed key as a newcomer would: the session list's
// columns, the demo session's report (staircase segments against the simulator's true walked
// length) and height chart legend, saved as docs/dashboard.png (and the list as
// docs/dashboard-sessions.png). Then signs in to another tenant, saves the MSFT site1/F1 floor plan, uploads a real site1/F1 log, checks the drawn
// track/checkpoints/plan and the report table, switches system and strategy, follows a live
// session, opens the site view (every stored track of site1/F1 on its plan: drawn, panned,
// zoomed, windowed; saved as docs/dashboard-site.png), and saves docs/dashboard.png.
// Run: KROK_BIN=target/debug/krok node --test dashboard.test.mjs  (see .ci/dashboard.sh)

import { test } from "node:test";
import assert from "node:assert/strict";
import { spawn, spawnSync } from "node:child_process";
import { existsSync, mkdtempSync, readFileSync, readdirSync, rmSync } from "node:fs";
import { createServer as createHttpServer } from "node:http";
import { createServer } from "node:net";
import { tmpdir } from "node:os";
import { dirname, join, resolve } from "node:path";
import { fileURLToPath } from "node:url";
import { chromium } from "playwright-core";

const ROOT = resolve(dirname(fileURLToPath(import.meta.url)), "../../..");
const BIN = resolve(ROOT, process.env.KROK_BIN ?? "target/debug/krok");
// The real logs are third-party data, read from KROK_DATA_DIR (default ../shared/data
// beside the workspace), never committed.
const DATA = resolve(process.env.KROK_DATA_DIR || join(ROOT, "../shared/data"));
if (!existsSync(DATA)) throw new Error(`no real-data directory at ${DATA}: set KROK_DATA_DIR`);
const FLOOR = join(DATA, "msft-indoor/site1/F1");
// A log as stored there (`.txt` or `.txt.gz`).
const stored = (rel) => [rel, `${rel}.gz`].map((r) => join(DATA, r)).find((p) => existsSync(p)) ?? join(DATA, rel);
const ADMIN = "krok_e2e_admin_key_00000000000000000000000000000000000000000000";

const freePort = () =>
  new Promise((ok, err) => {
    const s = createServer().listen(0, "127.0.0.1", () => {
      const { port } = s.address();
      s.close(() => ok(port));
    });
    s.on("error", err);
  });

async function waitHealthy(base, proc) {
  for (let i = 0; i < 150; i++) {
    if (proc.exitCode !== null) throw new Error(`krok serve exited with ${proc.exitCode}`);
    try {
      if ((await fetch(`${base}/healthz`)).ok) return;
    } catch {}
    await new Promise((r) => setTimeout(r, 200));
  }
  throw new Error("krok serve did not become healthy");
}

async function call(base, key, method, path, body) {
  const r = await fetch(base + path, {
    method,
    headers: { Authorization: `Bearer ${key}`, "content-type": "application/json" },
    body: body === undefined ? undefined : JSON.stringify(body),
  });
  const text = await r.text();
  assert.ok(r.ok, `${method} ${path}: ${r.status} ${text}`);
  return text ? JSON.parse(text) : null;
}

const polylinePoints = (page) => page.$eval("#map polyline.track", (e) => e.getAttribute("points"));

test("dashboard: plan, upload, track, report, switchers, live, screenshot", { timeout: 240_000 }, async () => {
  const tmp = mkdtempSync(join(tmpdir(), "krok-e2e-"));
  const port = await freePort();
  const base = `http://127.0.0.1:${port}`;
  // A local tile server for `--tile-url`: one tiny light-grey PNG for every tile, requests counted.
  const tileHits = [];
  const png = Buffer.from("iVBORw0KGgoAAAANSUhEUgAAAAEAAAABCAIAAACQd1PeAAAADElEQVR4nGN49+EVAAWYAsndbo4cAAAAAElFTkSuQmCC", "base64");
  const tileServer = createHttpServer((req, res) => {
    tileHits.push(req.url);
    res.writeHead(200, { "content-type": "image/png" }).end(png);
  });
  await new Promise((r) => tileServer.listen(0, "127.0.0.1", r));
  const tileUrl = `http://127.0.0.1:${tileServer.address().port}/{z}/{x}/{y}.png`;
  const proc = spawn(BIN, ["serve", "--demo", "--addr", `127.0.0.1:${port}`, "--db", `sqlite://${join(tmp, "krok.db")}`, "--tile-url", tileUrl], {
    env: { ...process.env, KROK_ADMIN_KEY: ADMIN, RUST_LOG: "warn" },
    stdio: ["ignore", "pipe", "inherit"],
  });
  // The demo's key and session, as `krok serve --demo` prints them.
  let out = "";
  proc.stdout.on("data", (b) => {
    out += b;
    process.stdout.write(b);
  });
  let ctx;
  try {
    await waitHealthy(base, proc);
    for (let i = 0; i < 300 && !/demo session \S+/.test(out); i++) await new Promise((r) => setTimeout(r, 100));
    const demoKey = /demo tenant key \(shown only now\): (\S+)/.exec(out)?.[1];
    const demoId = /demo session (\S+)/.exec(out)?.[1];
    assert.ok(demoKey && demoId, `demo key and session printed: ${out}`);
    const tenant = await call(base, ADMIN, "POST", "/v1/tenants", { name: "e2e" });
    const { key } = await call(base, ADMIN, "POST", "/v1/keys", { tenant_id: tenant.id });

    ctx = await chromium.launchPersistentContext(join(tmp, "chromium-profile"), {
      executablePath: process.env.CHROMIUM ?? "/usr/bin/chromium",
      headless: true,
      args: ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"],
      viewport: { width: 1280, height: 1500 },
    });
    const page = ctx.pages()[0] ?? (await ctx.newPage());
    const pageErrors = [];
    page.on("pageerror", (e) => pageErrors.push(String(e)));

    // Sign in (a wrong key first: the server's problem detail is shown).
    await page.goto(`${base}/`);
    await page.fill("#key", "krok_wrong");
    await page.click("#signin-form button");
    await page.waitForFunction(() => document.querySelector("#signin-error").textContent.includes("401"));

    // ---- The newcomer's first page: the demo tenant, its simulated FEL walk. ----
    await page.fill("#key", demoKey);
    await page.click("#signin-form button");
    await page.waitForSelector(`tr.session-row[data-id="${demoId}"]`);
    const heads = await page.$$eval("#session-table thead th", (ths) => ths.map((t) => t.textContent));
    for (const h of ["walker", "start (log clock)", "duration", "steps", "distance walked", "error median / end (m)"]) assert.ok(heads.includes(h), `list column ${h}: ${heads}`);
    const cell = (col) => page.textContent(`tr.session-row[data-id="${demoId}"] td[data-col=${col}]`);
    assert.equal(await cell("walker"), "demo walker");
    const listSteps = Number(await cell("steps"));
    assert.ok(listSteps >= 300 && listSteps <= 330, `steps ${listSteps}`);
    assert.match(await cell("distance"), /^\d+\.\d m$/);
    assert.match(await cell("duration"), /^\d:\d\d$/);
    assert.match(await cell("start"), /^2017-05-04 \d\d:\d\d:\d\d UTC$/);
    assert.match(await cell("error"), /^\d+\.\d\d \/ \d+\.\d\d$/);
    await page.screenshot({ path: join(ROOT, "docs/dashboard-sessions.png"), clip: { x: 0, y: 0, width: 1280, height: 240 } });

    // The simulator's own truth for the same walk (`krok serve --demo` simulates fel, seed 1):
    // true step lengths summed between checkpoint times.
    const sim = join(tmp, "fel");
    const r = spawnSync(BIN, ["simulate", "--scenario", "fel", "--out", sim], { stdio: ["ignore", "ignore", "inherit"] });
    assert.equal(r.status, 0, "krok simulate");
    const simFile = (suffix) => readFileSync(join(sim, readdirSync(sim).find((f) => f.endsWith(suffix))), "utf8").trim().split("\n").slice(1).map((l) => l.split(","));
    const cpT = simFile("-checkpoints.csv").map((f) => BigInt(f[0]));
    const truthSteps = simFile("-truth.csv").map((f) => [BigInt(f[0]), Number(f[7])]);
    const walkedBetween = (a, b) => truthSteps.filter(([t]) => t > cpT[a] && t <= cpT[b]).reduce((s, [, l]) => s + l, 0);

    await page.click(`tr.session-row[data-id="${demoId}"]`);
    await page.waitForSelector("#segments tbody tr", { timeout: 60_000 });
    const segHeads = await page.$$eval("#segments thead th", (ths) => ths.map((t) => t.textContent));
    for (const h of ["truth walked (m)", "straight line (m)", "walked / straight", "dist. err (%)"]) assert.ok(segHeads.includes(h), `report column ${h}: ${segHeads}`);
    assert.ok(!segHeads.includes("truth m"), "no column calls the straight line the truth");
    const rows = await page.$$eval("#segments tbody tr", (trs) => trs.map((tr) => ({
      isStraight: tr.dataset.straight, basis: tr.dataset.basis,
      ...Object.fromEntries([...tr.querySelectorAll("td")].map((td) => [td.dataset.col, td.textContent])),
    })));
    assert.equal(rows.length, cpT.length - 1);
    const stairs = rows.filter((g) => Number(g.straight) < 2);
    assert.equal(stairs.length, 2, `two staircase segments: ${JSON.stringify(rows)}`);
    for (const g of rows) {
      const truth = Number(g["truth-walked"]), measured = Number(g.measured);
      // The simulator's true walked length (within a step: a checkpoint may fall inside one).
      assert.ok(Math.abs(truth - walkedBetween(Number(g.from), Number(g.to))) < 0.8, `truth walked ${JSON.stringify(g)}`);
      assert.equal(g.basis, "walked");
      assert.ok(Math.abs(Number(g["dist-err"]) - (100 * (measured - truth)) / truth) < 0.2, `error against the walked truth: ${JSON.stringify(g)}`);
    }
    for (const g of stairs) {
      // Not straight (the ratio tells), and no thousands of per cent against the 1.2 m line.
      assert.equal(g.isStraight, "false");
      assert.ok(Number(g.ratio) > 10, `walked / straight ${g.ratio}`);
      assert.ok(Math.abs(Number(g["dist-err"])) < 200, `staircase error ${g["dist-err"]}`);
    }
    // The height chart: one metre axis, a legend naming each line, the log's floor names.
    await page.waitForSelector("#height .legend .legend-item");
    const legend = await page.$$eval("#height .legend .legend-label", (ts) => ts.map((t) => t.textContent));
    assert.deepEqual(legend.map((l) => l.split(" (")[0]), ["estimated height", "estimated floor", "true floor"]);
    assert.ok(await page.$("#height polyline.height-line") && await page.$("#height path.floor-line"), "height and floor lines");
    assert.equal((await page.$$("#height > circle.true-floor")).length, cpT.length - 1, "a true floor at each scored checkpoint");
    const floorLabels = await page.$$eval("#height text.floor-label", (ts) => ts.map((t) => t.textContent));
    assert.deepEqual(floorLabels, ["floor 4", "floor 5", "floor 6", "floor 7"], "the walk's floors, not F0–F7");
    await page.screenshot({ path: join(ROOT, "docs/dashboard.png"), fullPage: true });

    // ---- Another tenant, and the rest of the dashboard. ----
    await page.click("#signout");
    await page.waitForSelector("#signin:not([hidden])");
    await page.fill("#key", key);
    await page.click("#signin-form button");
    await page.waitForSelector("#sessions:not([hidden])");

    // The floor plan of site1/F1, in the waypoints' frame via floor_info.json's size.
    const info = JSON.parse(readFileSync(join(FLOOR, "floor_info.json"), "utf8")).map_info;
    await page.click("#tabs [data-tab=sites]");
    await page.fill("#plan-form [name=site]", "site1");
    await page.fill("#plan-form [name=floor]", "F1");
    await page.setInputFiles("#plan-form [name=file]", join(FLOOR, "geojson_map.json"));
    await page.setInputFiles("#plan-form [name=info]", join(FLOOR, "floor_info.json"));
    await page.click("#plan-form button");
    await page.waitForFunction(() => document.querySelector("#sites-status").textContent.includes("saved"));
    const floors0 = await call(base, key, "GET", "/v1/sites/site1/floors");
    assert.deepEqual([floors0.items[0].width_m, floors0.items[0].height_m], [info.width, info.height]);

    // Upload a real site1/F1 log from the page.
    const log = readdirSync(join(FLOOR, "path_data_files")).filter((f) => /\.txt(\.gz)?$/.test(f)).sort()[0];
    await page.click("#tabs [data-tab=upload]");
    await page.setInputFiles("#upload-form [name=file]", join(FLOOR, "path_data_files", log));
    await page.fill("#upload-form [name=device]", "oppo");
    await page.fill("#upload-form [name=site]", "site1");
    await page.fill("#upload-form [name=floor]", "F1");
    await page.click("#upload-form button");
    await page.waitForSelector("#session:not([hidden])");
    await page.waitForSelector("#map polyline.track", { timeout: 60_000 });
    assert.equal(await page.$eval("#upload-progress", (e) => e.value), 100);

    // The drawing: a long polyline, the checkpoints, the floor plan.
    const before = await polylinePoints(page);
    assert.ok(before.split(" ").length >= 40, `polyline has ${before.split(" ").length} points`);
    await page.waitForSelector("#map circle.checkpoint");
    assert.ok((await page.$$("#map circle.checkpoint")).length >= 2, "checkpoint markers");
    assert.ok((await page.$$("#map line.checkpoint-error")).length >= 2, "checkpoint error lines");
    assert.ok((await page.$$("#map .plan path.plan-ring")).length > 10, "floor-plan outlines");
    // The track lies on the plan: its points are inside the plan's metric extent.
    const inside = await page.$eval("#map polyline.track", (e) =>
      e.getAttribute("points").split(" ").every((p) => {
        const [x, y] = p.split(",").map(Number);
        return x > -5 && x < 245 && -y > -5 && -y < 181;
      }));
    assert.ok(inside, "track inside the floor plan");

    // The per-segment report.
    await page.waitForSelector("#segments tbody tr");
    assert.ok((await page.$$("#segments tbody tr")).length >= 1, "segment rows");
    assert.equal(await page.$$eval("#segments tbody tr:first-child td", (t) => t.length), 16);
    // MSFT knows only the waypoints: a segment the track did not walk straight has no
    // distance error (the straight line is no truth for it); a straight one is scored on it.
    const msftRows = await page.$$eval("#segments tbody tr", (trs) => trs.map((tr) => ({ straight: tr.dataset.straight, basis: tr.dataset.basis,
      walked: tr.querySelector("td[data-col=truth-walked]").textContent, err: tr.querySelector("td[data-col=dist-err]").textContent })));
    assert.ok(msftRows.every((g) => g.walked === "—" && g.basis !== "walked"), JSON.stringify(msftRows));
    assert.ok(msftRows.some((g) => g.straight === "false"), `a segment not walked straight: ${JSON.stringify(msftRows)}`);
    for (const g of msftRows) {
      if (g.straight === "false") assert.equal(g.err, "—", `no percentage on a segment not straight: ${JSON.stringify(g)}`);
      else if (g.basis === "straight") assert.match(g.err, /^[+-]\d+\.\d$/);
    }
    assert.ok(await page.$("#height polyline.height-line, #height path.floor-line, #height text.empty"), "height chart");
    if (process.env.KROK_E2E_SHOTS) await page.screenshot({ path: join(process.env.KROK_E2E_SHOTS, "msft.png"), fullPage: true });

    // System a instead of b: another track (or the server's error, shown).
    await page.selectOption("#system", "a");
    await page.waitForFunction(
      (old) => document.querySelector("#track-error").textContent !== "" ||
        document.querySelector("#map polyline.track")?.getAttribute("points") !== old,
      before, { timeout: 60_000 });

    // Strategies: checkpoint corrections change the track; wifi (no radio maps on this server)
    // is refused, and the page shows the server's problem detail.
    await page.selectOption("#system", "b");
    await page.waitForFunction((old) => document.querySelector("#map polyline.track")?.getAttribute("points") === old, before, { timeout: 60_000 });
    await page.selectOption("#strategy", "checkpoints");
    await page.waitForFunction(
      (old) => { const p = document.querySelector("#map polyline.track")?.getAttribute("points"); return p && p !== old; },
      before, { timeout: 60_000 });
    assert.equal(await page.textContent("#track-error"), "");
    assert.match(await page.textContent("#report-summary"), /strategy checkpoints/);
    await page.selectOption("#strategy", "wifi");
    await page.waitForFunction(() => document.querySelector("#track-error").textContent.startsWith("422: "), null, { timeout: 60_000 });
    assert.equal(await page.$("#map polyline.track"), null, "no track drawn for a refused strategy");
    await page.selectOption("#strategy", "pdr");
    await page.waitForFunction((old) => document.querySelector("#map polyline.track")?.getAttribute("points") === old, before, { timeout: 60_000 });
    // Every other strategy overlaid on the chosen one: checkpoints, gnss… drawn; wifi named
    // in the legend as refused.
    await page.check("#overlay");
    await page.waitForFunction(() => document.querySelectorAll("#map polyline.overlay").length >= 4, null, { timeout: 60_000 });
    const overlaid = await page.$$eval("#map polyline.overlay", (ls) => ls.map((l) => l.dataset.strategy));
    assert.ok(overlaid.includes("checkpoints") && overlaid.includes("gnss"), `overlays: ${overlaid}`);
    assert.ok(!overlaid.includes("pdr"), "the chosen strategy is the track itself");
    assert.match(await page.textContent("#overlay-legend"), /wifi \(422/);
    assert.ok(await page.$("#map polyline.track"), "the chosen track stays drawn");
    await page.uncheck("#overlay");
    await page.waitForFunction(() => document.querySelectorAll("#map polyline.overlay").length === 0, null, { timeout: 60_000 });
    // A radio map of the site, built through the API from this session's scans: its
    // fingerprints are drawn, and wifi now corrects instead of being refused.
    const thisId = (await page.textContent("#session-title")).split(" ")[0];
    const built = await call(base, key, "POST", "/v1/sites/site1/radiomap/build", { sessions: [thisId] });
    assert.ok(built.fingerprints > 5, `radio map of ${built.fingerprints} fingerprints`);
    await page.selectOption("#strategy", "wifi");
    await page.waitForFunction((n) => document.querySelectorAll("#map circle.radiomap-point").length === n, built.fingerprints, { timeout: 60_000 });
    await page.waitForFunction(() => /strategy wifi/.test(document.querySelector("#report-summary").textContent), null, { timeout: 60_000 });
    assert.equal(await page.textContent("#track-error"), "");
    if (process.env.KROK_E2E_SHOTS) await page.screenshot({ path: join(process.env.KROK_E2E_SHOTS, "msft-wifi.png"), fullPage: true });
    await page.selectOption("#strategy", "pdr");
    // Back to the server's default system (live sessions have no accelerometer for b).
    await page.selectOption("#system", "");

    // Evaluations: create one of the uploaded session from the page and poll it to the end
    // (a server without the endpoints says so instead).
    const msftId = (await page.textContent("#session-title")).split(" ")[0];
    await page.click("#tabs [data-tab=evaluations]");
    await page.waitForFunction(() => !document.querySelector("#eval-unavailable").hidden || !document.querySelector("#eval-ui").hidden);
    const hasEvaluations = await page.isVisible("#eval-ui");
    console.log(`evaluations on this server: ${hasEvaluations}`);
    if (hasEvaluations) {
      await page.fill("#eval-form [name=body]", JSON.stringify({ sessions: [msftId], strategies: ["pdr"], systems: ["b"] }));
      await page.click("#eval-form button");
      await page.waitForFunction(() => /: (done|failed) /.test(document.querySelector("#eval-status").textContent), null, { timeout: 120_000 });
      assert.match(await page.textContent("#eval-status"), /: done 1\/1/);
      await page.waitForFunction(() => document.querySelector("#eval-detail").textContent.length > 20);
      // Its plots (error CDF, error against distance, the track against the truth).
      await page.waitForFunction(() => document.querySelectorAll("#eval-plots img.eval-plot").length >= 3, null, { timeout: 60_000 });
      // The images load after they are inserted (CI once counted 2 of 3 still loading):
      // wait for them, then say how many rendered and whether any failed.
      await page.waitForFunction(() => [...document.querySelectorAll("#eval-plots img.eval-plot")].every((i) => i.complete), null, { timeout: 60_000 }).catch(() => {});
      const loaded = await page.$$eval("#eval-plots img.eval-plot", (is) => is.filter((i) => i.complete && i.naturalWidth > 0).length);
      assert.ok(loaded >= 3, `${loaded} plots rendered`);
      assert.ok((await page.$$("#eval-list li.eval-item")).length >= 1, "evaluation listed");
    }

    // An IPIN log (barometer): height over time and the floor switcher from the track's floors.
    const ipin = await call(base, key, "POST", "/v1/sessions", { device: "ipin-phone" });
    const up = await fetch(`${base}/v1/sessions/${ipin.id}/log`, {
      method: "POST", headers: { Authorization: `Bearer ${key}`, "content-type": "application/octet-stream" },
      body: readFileSync(stored("ipin2023/logs/IPIN2023_T3_TrainingTrial04_repetition03.txt")),
    });
    assert.equal(up.status, 200, await up.text());
    await page.click("#tabs [data-tab=sessions]");
    await page.click(`tr.session-row[data-id="${ipin.id}"]`);
    await page.waitForSelector("#height polyline.height-line", { timeout: 60_000 });
    // No plan for this session: a metric grid.
    assert.ok((await page.$$("#map .grid line.grid-line")).length > 4, "metric grid");
    const floors = await page.$$eval("#track-floor option", (os) => os.map((o) => o.value).filter((v) => v !== ""));
    assert.ok(floors.length >= 1, "the track's floors are offered");
    await page.selectOption("#track-floor", floors[0]);
    await page.waitForSelector("#map polyline.track");
    // Its GNSS fixes, as the report judged them (used / rejected with the reason on hover).
    const rep = await call(base, key, "GET", `/v1/sessions/${ipin.id}/report`);
    const placed = (rep.gnss_fixes ?? []).filter((g) => Number.isFinite(g.east_m) && Number.isFinite(g.north_m));
    assert.equal((await page.$$("#map .gnss rect")).length, placed.length);
    if (placed.some((g) => !g.used)) {
      const tip = await page.textContent("#map .gnss rect.gnss-rejected title");
      assert.match(tip, /^GNSS fix rejected: [a-z ]+/);
    }
    if (process.env.KROK_E2E_SHOTS) await page.screenshot({ path: join(process.env.KROK_E2E_SHOTS, "ipin.png"), fullPage: true });

    // The sessions list: paged by the server's cursor, filtered by device.
    await page.click("#tabs [data-tab=sessions]");
    await page.fill("#filter [name=limit]", "1");
    await page.click("#filter button");
    await page.waitForFunction(() => document.querySelector("#page-info").textContent.startsWith("page 1, 1 "));
    const first = await page.getAttribute("tr.session-row", "data-id");
    await page.click("#next-page");
    await page.waitForFunction(() => document.querySelector("#page-info").textContent.startsWith("page 2, 1 "));
    assert.notEqual(await page.getAttribute("tr.session-row", "data-id"), first, "page 2 is another session");
    await page.click("#prev-page");
    await page.waitForFunction((id) => document.querySelector("tr.session-row")?.dataset.id === id, first);
    await page.fill("#filter [name=limit]", "20");
    await page.fill("#filter [name=device]", "ipin-phone");
    await page.click("#filter button");
    await page.waitForFunction((id) => [...document.querySelectorAll("tr.session-row")].map((r) => r.dataset.id).join() === id, ipin.id);
    await page.fill("#filter [name=device]", "");
    await page.click("#filter button");
    await page.waitForFunction(() => document.querySelectorAll("tr.session-row").length === 2);

    // Live: a session fed by batches while the page watches it.
    const live = await call(base, key, "POST", "/v1/sessions", { device: "live-phone", start_lat: 49.2, start_lon: 16.6 });
    await page.click("#tabs [data-tab=sessions]");
    await page.click(`tr.session-row[data-id="${live.id}"]`);
    await page.waitForFunction(() => document.querySelector("#track-error").textContent.includes("409"));
    await page.waitForFunction(() => document.querySelector("#live-status").textContent.includes("rev 0"));
    const t0 = 1700000000;
    await call(base, key, "POST", `/v1/sessions/${live.id}/batches`, {
      seq: 1,
      steps: Array.from({ length: 20 }, (_, i) => ({ t: t0 + 0.5 * (i + 1) })),
      azimuth: Array.from({ length: 52 }, (_, i) => ({ t: t0 + 0.2 * i, azimuth_deg: 41.5 })),
    });
    await page.waitForSelector("#map polyline.track", { timeout: 20_000 });
    assert.ok((await polylinePoints(page)).split(" ").length >= 20, "live track drawn");
    // It has a latitude/longitude and no floor plan: map tiles under it, fetched by the page.
    await page.waitForSelector("#map image.tile", { state: "attached" });
    await page.waitForFunction(() => document.querySelectorAll("#map image.tile").length >= 1);
    for (let i = 0; i < 50 && !tileHits.length; i++) await new Promise((r) => setTimeout(r, 100));
    if (process.env.KROK_E2E_SHOTS) await page.screenshot({ path: join(process.env.KROK_E2E_SHOTS, "live.png"), fullPage: true });
    assert.ok(tileHits.some((u) => /^\/\d+\/\d+\/\d+\.png$/.test(u)), `tiles fetched: ${tileHits.join(" ")}`);

    // ---- The site view: every stored track of site1/F1 on its plan; pan, zoom, a window. ----
    // A second walk of the floor, uploaded through the API.
    const second = readdirSync(join(FLOOR, "path_data_files")).filter((f) => /\.txt(\.gz)?$/.test(f)).sort()[1];
    const s2 = await call(base, key, "POST", "/v1/sessions", { device: "pixel", site: "site1", floor: "F1" });
    const up2 = await fetch(`${base}/v1/sessions/${s2.id}/log?name=${encodeURIComponent(second)}`, {
      method: "POST",
      headers: { Authorization: `Bearer ${key}`, "content-type": /\.gz$/.test(second) ? "application/gzip" : "text/plain" },
      body: readFileSync(join(FLOOR, "path_data_files", second)),
    });
    assert.ok(up2.ok, `second upload: ${up2.status} ${await up2.text()}`);
    await page.click("#tabs [data-tab=site]");
    await page.fill("#site-form [name=site]", "site1");
    await page.fill("#site-form [name=floor]", "F1");
    // An upload's track is stored by the server's background loop a moment after the upload
    // answers: the view shows what the table holds when it loads, so load it again until both are.
    const msftLine = `#site-map polyline.site-track[data-session="${msftId}"]`;
    const s2Line = `#site-map polyline.site-track[data-session="${s2.id}"]`;
    for (let i = 0; i < 30; i++) {
      await page.click("#site-form button[type=submit]");
      await page.waitForFunction(() => !document.querySelector("#site-status").textContent.includes("loading"));
      if ((await page.$(msftLine)) && (await page.$(s2Line))) break;
      await new Promise((r) => setTimeout(r, 1000));
    }
    await page.waitForSelector(msftLine, { timeout: 5_000 });
    await page.waitForSelector(s2Line, { timeout: 5_000 });
    assert.ok((await page.$$("#site-map .plan path.plan-ring")).length > 10, "the floor's plan under the tracks");
    const sitePts = (await page.getAttribute(msftLine, "points")).split(" ");
    assert.ok(sitePts.length >= 10, `site track has ${sitePts.length} points`);
    assert.ok(sitePts.every((p) => {
      const [x, y] = p.split(",").map(Number);
      return x > -5 && x < 245 && -y > -5 && -y < 181;
    }), "the stored track lies on the plan");
    // The tracks drawn are the ones the API stores for the floor.
    const storedList = await call(base, key, "GET", "/v1/tracks?site=site1&floor=F1");
    const drawnIds = await page.$$eval("#site-map polyline.site-track", (ls) => ls.map((l) => l.dataset.session).sort());
    assert.deepEqual(drawnIds, storedList.items.filter((t) => t.points.length).map((t) => t.session_id).sort());
    // Zoom in with the wheel, pan by dragging, back with Fit.
    const fit = await page.getAttribute("#site-map", "viewBox");
    const vb = async () => (await page.getAttribute("#site-map", "viewBox")).split(" ").map(Number);
    await page.hover("#site-map");
    await page.mouse.wheel(0, -300);
    await page.waitForFunction((f) => document.querySelector("#site-map").getAttribute("viewBox") !== f, fit);
    const zoomed = await vb();
    assert.ok(zoomed[2] < Number(fit.split(" ")[2]), `zoomed in: ${fit} → ${zoomed}`);
    const bb = await page.$eval("#site-map", (e) => { const r = e.getBoundingClientRect(); return { x: r.x, y: r.y }; });
    await page.mouse.move(bb.x + 60, bb.y + 60);
    await page.mouse.down();
    await page.mouse.move(bb.x + 160, bb.y + 100, { steps: 5 });
    await page.mouse.up();
    const panned = await vb();
    assert.ok(panned[0] < zoomed[0] && panned[1] < zoomed[1] && panned[2] === zoomed[2], `panned: ${zoomed} → ${panned}`);
    if (process.env.KROK_E2E_SHOTS) await page.screenshot({ path: join(process.env.KROK_E2E_SHOTS, "site.png"), fullPage: true });
    await page.click("#site-fit");
    assert.equal(await page.getAttribute("#site-map", "viewBox"), fit);
    const siteBox = await page.$eval("#site", (e) => { const r = e.getBoundingClientRect(); return { x: r.x, y: r.y, width: r.width, height: r.height }; });
    await page.screenshot({ path: join(ROOT, "docs/dashboard-site.png"), clip: siteBox });
    // A time window in which nobody walked: nothing drawn.
    await page.fill("#site-form [name=from]", "2000-01-01T00:00:00");
    await page.fill("#site-form [name=to]", "2000-01-02T00:00:00");
    await page.click("#site-form button[type=submit]");
    await page.waitForFunction(() => document.querySelector("#site-status").textContent.startsWith("0 tracks"));
    assert.equal(await page.$("#site-map polyline.site-track"), null);
    // Without the window again; a track's legend entry opens its session.
    await page.fill("#site-form [name=from]", "");
    await page.fill("#site-form [name=to]", "");
    await page.click("#site-form button[type=submit]");
    await page.waitForSelector(msftLine);
    await page.click(`#site-legend li[data-session="${msftId}"]`);
    await page.waitForFunction((id) => document.querySelector("#session-title").textContent.startsWith(id) && !document.querySelector("#session").hidden, msftId);
    await page.waitForSelector("#map polyline.track", { timeout: 60_000 });
    assert.deepEqual(pageErrors, []);
  } finally {
    await ctx?.close();
    tileServer.close();
    proc.kill("SIGTERM");
    await new Promise((r) => (proc.exitCode !== null ? r() : proc.on("exit", r)));
    rmSync(tmp, { recursive: true, force: true });
  }
});
