// A screenshot of a page as a person would see it, through headless Chromium's DevTools
// protocol (over the `ws` package): opens URL, waits until the page's canvas has been drawn
// and the loading text is gone (at most --timeout-s), optionally turns the mouse wheel at a
// point (--wheel X,Y,DELTA: a person zooming a view out), lets it settle, and writes a PNG.
//   node screenshot.mjs CHROMIUM URL OUT.png [--width 1600 --height 1000 --timeout-s 90 --settle-s 8 --wheel 400,400,600]
import { spawn } from "node:child_process";
import { mkdtempSync, writeFileSync } from "node:fs";
import { tmpdir } from "node:os";
import { join } from "node:path";
import WebSocket from "ws";

const [chromium, url, out, ...rest] = process.argv.slice(2);
const opt = (name, dflt) => {
  const i = rest.indexOf(name);
  return i >= 0 ? Number(rest[i + 1]) : dflt;
};
const width = opt("--width", 1600);
const height = opt("--height", 1000);
const timeoutS = opt("--timeout-s", 90);
const settleS = opt("--settle-s", 8);
const port = 9300 + Math.floor(Math.random() * 500);
const profile = mkdtempSync(join(tmpdir(), "kokone-chromium-"));
const browser = spawn(chromium, [
  "--headless=new", "--no-sandbox", "--disable-gpu", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
  "--disable-quic", "--no-first-run", "--disable-background-networking", "--disable-component-update",
  "--disable-sync", `--user-data-dir=${profile}`, `--window-size=${width},${height}`,
  `--remote-debugging-port=${port}`, "about:blank",
], { stdio: "ignore" });
const sleep = (ms) => new Promise((r) => setTimeout(r, ms));
const fail = (why) => { process.stderr.write(`screenshot: ${why}\n`); browser.kill(); process.exit(1); };

let target;
for (let i = 0; i < 100 && !target; i++) {
  await sleep(100);
  try {
    const list = await (await fetch(`http://127.0.0.1:${port}/json/list`)).json();
    target = list.find((t) => t.type === "page");
  } catch { /* not up yet */ }
}
if (!target) fail("Chromium's DevTools did not come up");
const ws = new WebSocket(target.webSocketDebuggerUrl, { perMessageDeflate: false });
await new Promise((r, j) => { ws.once("open", r); ws.once("error", j); });
let id = 0;
const pending = new Map();
ws.on("message", (raw) => {
  const m = JSON.parse(raw.toString());
  if (m.id && pending.has(m.id)) { pending.get(m.id)(m); pending.delete(m.id); }
});
const send = (method, params = {}) => new Promise((r) => { const n = ++id; pending.set(n, r); ws.send(JSON.stringify({ id: n, method, params })); });
await send("Emulation.setDeviceMetricsOverride", { width, height, deviceScaleFactor: 1, mobile: false });
await send("Page.navigate", { url });
const started = Date.now();
let ready = false;
while (Date.now() - started < timeoutS * 1000) {
  await sleep(1000);
  const r = await send("Runtime.evaluate", {
    expression: "(() => { const c = document.querySelector('canvas'); const t = document.body ? document.body.innerText : ''; return !!c && c.width > 0 && !/Loading/.test(t); })()",
    returnByValue: true,
  });
  if (r.result && r.result.result && r.result.result.value === true) { ready = true; break; }
}
if (!ready) fail(`the page did not finish loading in ${timeoutS} s`);
await sleep(settleS * 1000);
const wheel = rest.indexOf("--wheel");
if (wheel >= 0) {
  const [x, y, deltaY] = rest[wheel + 1].split(",").map(Number);
  await send("Input.dispatchMouseEvent", { type: "mouseMoved", x, y });
  for (let i = 0; i < 4; i++) {
    await send("Input.dispatchMouseEvent", { type: "mouseWheel", x, y, deltaX: 0, deltaY: deltaY / 4 });
    await sleep(200);
  }
  await sleep(3000);
}
const shot = await send("Page.captureScreenshot", { format: "png" });
writeFileSync(out, Buffer.from(shot.result.data, "base64"));
process.stderr.write(`screenshot: ${out} after ${((Date.now() - started) / 1000).toFixed(1)} s\n`);
ws.close();
browser.kill();
process.exit(0);
