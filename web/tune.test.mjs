// The tuning page in a real browser: Debian's Chromium driven by Playwright (playwright-core,
// no browser download). Starts `madrc tune --port 0`, moves the K0 slider, waits for the plot to
// redraw, and checks that the rms error the page shows equals `madrc simulate` of the scenario
// the page downloads; a bad value shows the library's message beside its field and keeps the
// last good plot; the certify button shows the proof's verdict over the scenario's box (the
// paper's box: its counterexample, as `madrc certify` finds it). Writes a screenshot to target/tune-page.png (docs/tune-page.png is one).
//
//   node web/tune.test.mjs        (MADRC_BIN names the binary; default target/release/madrc)
import { chromium } from "playwright-core";
import { spawn, spawnSync, execFileSync } from "node:child_process";
import { mkdtempSync, readFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join, dirname } from "node:path";
import { fileURLToPath } from "node:url";
import assert from "node:assert/strict";

const root = join(dirname(fileURLToPath(import.meta.url)), "..");
const bin = process.env.MADRC_BIN || join(root, "target", "release", "madrc");
const chromiumPath = process.env.CHROMIUM || "/usr/bin/chromium";

function start(args) {
  const server = spawn(bin, ["tune", "--port", "0", ...args], { stdio: ["ignore", "pipe", "inherit"] });
  const url = new Promise((resolve, reject) => {
    let out = "";
    server.stdout.on("data", (d) => {
      out += d;
      const m = out.match(/http:\/\/127\.0\.0\.1:\d+\//);
      if (m) resolve(m[0]);
    });
    server.on("exit", (c) => reject(new Error(`madrc tune exited ${c}`)));
    setTimeout(() => reject(new Error("no URL from madrc tune")), 20000);
  });
  return [server, url];
}
const [server, urlPromise] = start([]);
const url = await urlPromise;
const [boxServer, boxUrlPromise] = start([join(root, "scenarios", "paper-uncertain.toml")]);
const boxUrl = await boxUrlPromise;

const browser = await chromium.launch({
  executablePath: chromiumPath,
  headless: true,
  args: ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
    "--disable-background-networking", "--disable-component-update", "--disable-sync"],
});
let failed = false;
try {
  const page = await browser.newPage({ acceptDownloads: true, viewport: { width: 1400, height: 1000 } });
  page.on("pageerror", (e) => { console.error("page error:", e); failed = true; });
  await page.goto(url);
  await page.waitForSelector('#status[data-updates="1"]', { timeout: 20000 });
  const first = await page.textContent("#m-rms_error");

  // Move the K0 slider; time from the input event to the redraw.
  const before = Number(await page.getAttribute("#status", "data-updates"));
  const t0 = Date.now();
  await page.$eval("#s-k0", (el) => { el.value = "560"; el.dispatchEvent(new Event("input")); });
  await page.waitForFunction((n) => Number(document.getElementById("status").dataset.updates) > n, before);
  await page.waitForFunction(() => !document.getElementById("status").textContent.includes("loading"));
  const elapsed = Date.now() - t0;
  // The page's own measure: from the input event to the end of the redraw.
  const latency = await page.getAttribute("#status", "data-latency");
  const shown = await page.textContent("#m-rms_error");
  assert.notEqual(shown, first, "moving K0 changed the rms error");

  // The page's scenario, downloaded, through the command line.
  const [download] = await Promise.all([page.waitForEvent("download"), page.click("#download")]);
  const dir = mkdtempSync(join(tmpdir(), "madrc-tune-"));
  const toml = join(dir, "tuned.toml");
  await download.saveAs(toml);
  assert.match(readFileSync(toml, "utf8"), /k0 = /);
  execFileSync(bin, ["simulate", toml, "--out", join(dir, "out")], { stdio: "ignore" });
  const summary = JSON.parse(readFileSync(join(dir, "out", "summary.json"), "utf8"));
  assert.equal(shown, Number(summary.rms_error).toPrecision(6), "the page's rms error is the CLI's");

  // Certify: the built-in paper scenario has no [uncertainty] box, and the page says so.
  await page.click("#certify");
  await page.waitForFunction(() => document.getElementById("certified").dataset.verdict !== "");
  assert.equal(await page.getAttribute("#certified", "data-verdict"), "error");
  assert.match(await page.textContent("#certified"), /\[uncertainty\]/);

  // A bad value: the message beside the field, the last good plot kept.
  await page.fill("#n-k0", "-1");
  await page.press("#n-k0", "Enter");
  await page.waitForFunction(() => document.getElementById("err-k0").textContent.length > 0);
  assert.match(await page.textContent("#err-k0"), /controller\.k0/);
  assert.equal(await page.textContent("#m-rms_error"), shown);

  // The paper's box with the paper's gains: the proof finds the unstable corner, and its plant
  // is the command line's counterexample.
  const boxPage = await browser.newPage({ viewport: { width: 1400, height: 1000 } });
  boxPage.on("pageerror", (e) => { console.error("page error:", e); failed = true; });
  await boxPage.goto(boxUrl);
  await boxPage.waitForSelector('#status[data-updates="1"]', { timeout: 20000 });
  await boxPage.click("#certify");
  await boxPage.waitForFunction(() => document.getElementById("certified").dataset.verdict !== "", null, { timeout: 60000 });
  assert.equal(await boxPage.getAttribute("#certified", "data-verdict"), "counterexample");
  // Exit 1: a counterexample.
  const run = spawnSync(bin, ["certify", join(root, "scenarios", "paper-uncertain.toml"), "--json",
    "--margin-steps", "0", "--out", join(dir, "certify")], { encoding: "utf8" });
  assert.equal(run.status, 1);
  const cli = JSON.parse(run.stdout);
  const seen = await boxPage.textContent("#certified");
  assert.match(seen, new RegExp(cli.counterexample.spectral_radius.toPrecision(6).replace(".", "\\.")));
  await boxPage.close();

  await page.screenshot({ path: join(root, "target", "tune-page.png"), fullPage: false });
  console.log(`tune page: rms_error ${shown} m equals madrc simulate of the downloaded scenario; redraw ${latency} ms after the slider moved (in the page; ${elapsed} ms seen through Playwright)`);
} catch (e) {
  console.error(e);
  failed = true;
} finally {
  await browser.close();
  server.kill();
  boxServer.kill();
}
process.exit(failed ? 1 : 0);
