// The simulated cell inside the headset, in a real browser: Debian's Chromium (headless, WebGL on
// SwiftShader) with Meta's IWER emulating a Quest 3, against `unibidex sim --input vr` and
// `unibidex eval --operator vr`. The page enters immersive-vr, draws the cell's bodies from the
// session's scene and state stream (`/cell/`) every XR frame (the rate is printed), and the arms
// cover pixels of the XR framebuffer; in the evaluation the staged subtask is drawn and its row
// lands in the results file.
//
// Run: node tests/webxr/cell.mjs   (env UNIBIDEX_BIN, default target/debug/unibidex;
//                                   CHROMIUM, default /usr/bin/chromium)
import { spawn } from 'node:child_process';
import { readFileSync, writeFileSync, existsSync, mkdtempSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { chromium } from 'playwright-core';
import { BIN, CHROMIUM, SWIFTSHADER_FLAGS as FLAGS, Checks, sleep, until, freePort } from './harness.mjs';

const require = createRequire(import.meta.url);
const IWER_JS = readFileSync(require.resolve('iwer/build/iwer.min.js'), 'utf8');
const checks = new Checks();
const check = (name, ok, detail) => checks.check(name, ok, detail);

async function vrConfig(dir) {
  const port = await freePort();
  const token = 'celltoken' + Math.floor(Math.random() * 1e9);
  const file = path.join(dir, 'vr.toml');
  writeFileSync(file, [
    '[vr]', 'transport = "http"', `port = ${port}`, `token = "${token}"`,
    `config_dir = "${dir}"`, '[vr.controls]', 'emulated_position_is_lost = false', '',
  ].join('\n'));
  return { file, url: `http://localhost:${port}/?token=${token}` };
}

function start(args) {
  const child = spawn(BIN, args, { stdio: ['ignore', 'pipe', 'pipe'] });
  const p = { child, out: '' };
  child.stdout.on('data', (d) => { p.out += d.toString(); });
  child.stderr.on('data', (d) => { p.out += d.toString(); });
  return p;
}

/** Opens the page with IWER's Quest 3, pairs and enters the immersive session. */
async function enter(browser, url) {
  const context = await browser.newContext();
  await context.addInitScript({ content: IWER_JS });
  await context.addInitScript({
    content: `window.__iwer = new IWER.XRDevice(IWER.metaQuest3);
      window.__iwer.installRuntime({ forceInstall: true });`,
  });
  const page = await context.newPage();
  page.on('pageerror', (e) => console.log('page error:', e.message));
  await until('the session\'s page server', async () => {
    try { await page.goto(url); return true; } catch (e) { return false; }
  }, 60000, 300);
  await page.waitForSelector('body[data-state="paired"]', { timeout: 15000 });
  // An evaluation offers the cell once its first subtask is staged (after the task's Q_ref set).
  await until('the cell offered', () => page.evaluate(() => window.unibidex.cellAvailable), 90000, 200);
  await page.click('#enter');
  await until('immersive session', () => page.evaluate(() => !!window.unibidex.xr));
  return { context, page };
}

const cellStatus = (page) => page.evaluate(() => {
  const c = window.unibidex.cell;
  return c && { scene: c.scene, bodies: c.bodies.length, statics: c.statics.length,
    updates: c.updates, frames: c.frames, mode: window.unibidex.mode };
});
const probe = (page) => page.evaluate(() => probeArms(window.unibidex.cell));

async function testSim(browser) {
  const dir = mkdtempSync(path.join(tmpdir(), 'unibidex-cell-'));
  const cfg = await vrConfig(dir);
  const sim = start(['sim', '--input', 'vr', '--realtime', '--duration', '15', '--config', cfg.file]);
  try {
    const { context, page } = await enter(browser, cfg.url);
    const st = await until('the cell drawn', async () => {
      const s = await cellStatus(page);
      return s && s.scene && s.updates > 10 && s.frames > 10 && s;
    }, 15000);
    check('sim --input vr: the page enters immersive-vr', st.mode === 'immersive-vr', st.mode);
    check('the cell\'s scene is loaded from the session', st.bodies > 10 && st.statics > 0,
      `${st.bodies} bodies, ${st.statics} static meshes`);
    const fps0 = st.frames;
    const t0 = Date.now();
    await sleep(2000);
    const fps = ((await cellStatus(page)).frames - fps0) / ((Date.now() - t0) / 1000);
    check('the cell is drawn every XR frame', fps > 1, `${fps.toFixed(1)} frames/s`);
    const p = await probe(page);
    check('the arms cover pixels of the XR framebuffer', p.armPixels > 0.005 * p.pixels,
      `${p.armPixels} of ${p.pixels} pixels`);
    await context.close();
  } finally {
    sim.child.kill('SIGTERM');
    await until('sim exit', () => sim.child.exitCode !== null || sim.child.signalCode !== null, 20000, 200)
      .catch(() => {});
    rmSync(dir, { recursive: true, force: true });
  }
}

async function testEval(browser) {
  const dir = mkdtempSync(path.join(tmpdir(), 'unibidex-cell-eval-'));
  const cfg = await vrConfig(dir);
  const results = path.join(dir, 'results.jsonl');
  const ev = start(['eval', '--operator', 'vr', '--controller', 'unibidex', '--participant', 'vr-1',
    '--subtask', 'towel-folding', '--time-limit-scale', '0.6', '--results', results, '--config', cfg.file]);
  try {
    const { context, page } = await enter(browser, cfg.url);
    const st = await until('the subtask\'s cell drawn', async () => {
      const s = await cellStatus(page);
      return s && s.scene && s.updates > 5 && s;
    }, 20000);
    check('eval --operator vr: the page draws the staged subtask', st.mode === 'immersive-vr' && st.bodies > 10,
      `${st.mode}, ${st.bodies} bodies`);
    const p = await probe(page);
    check('eval --operator vr: the arms are in view', p.armPixels > 0.005 * p.pixels, `${p.armPixels} pixels`);
    await until('eval exit', () => ev.child.exitCode !== null, 90000, 200);
    check('eval --operator vr exits cleanly', ev.child.exitCode === 0, ev.out.slice(-400));
    const rows = existsSync(results)
      ? readFileSync(results, 'utf8').trim().split('\n').filter(Boolean).map((l) => JSON.parse(l)) : [];
    check('eval --operator vr files the subtask\'s row', rows.length === 1 && rows[0].subtask === 'towel-folding' &&
      rows[0].modality === 'vr' && rows[0].participant === 'vr-1', JSON.stringify(rows[0] || null));
    await context.close();
  } finally {
    if (ev.child.exitCode === null) ev.child.kill('SIGTERM');
    rmSync(dir, { recursive: true, force: true });
  }
}

const browser = await chromium.launch({ executablePath: CHROMIUM, args: FLAGS });
try {
  await testSim(browser);
  await testEval(browser);
} catch (e) {
  check('cell test ran to the end', false, e.message);
} finally {
  await browser.close();
}
if (checks.failed) {
  console.log(`${checks.failed} check(s) failed`);
  process.exit(1);
}
console.log('all cell checks passed');
