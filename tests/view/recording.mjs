// The view of a recorded session in a real browser: records a short `unibidex sim --record`,
// serves its raw log with `unibidex view LOG.mcap`, and in Debian's Chromium (headless, WebGL2 on
// SwiftShader, through playwright-core from tests/webxr) checks that the timeline is shown with
// the session's range and episodes, that scrubbing (the range input) shows the state the server
// holds for that time and changes the pixels where the arm is drawn, and that play, speed and
// pause move and stop the clock, and that the logged camera frames (`/camera/scene`) are shown
// as a thumbnail at the timeline's time: named, with its age, not blank, and changing with the
// scrub.
//
// Run: node tests/view/recording.mjs   (env UNIBIDEX_BIN, default target/debug/unibidex;
//                                       CHROMIUM, default /usr/bin/chromium; needs
//                                       `npm ci` in tests/webxr)
import { spawn, spawnSync } from 'node:child_process';
import { createRequire } from 'node:module';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { BIN, CHROMIUM, SWIFTSHADER_FLAGS as FLAGS, Checks, sleep, until as untilMs, root } from '../webxr/harness.mjs';

const require = createRequire(path.join(root, 'tests', 'webxr', 'package.json'));
const { chromium } = require('playwright-core');
const checks = new Checks();
const check = (name, ok, detail) => checks.check(name, ok, detail);
const until = (what, fn, timeoutMs = 15000, everyMs = 100) => untilMs(what, fn, timeoutMs, everyMs);

const t0 = Date.now();
const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'unibidex-view-recording-'));
const env = { ...process.env, RUST_LOG: 'warn', NO_COLOR: '1', UNIBIDEX_NO_RT: '1' };
const rec = spawnSync(BIN, ['sim', '--duration', '10', '--cameras', 'scene', '--record', dir], { env, encoding: 'utf8' });
check('sim --record writes a session', rec.status === 0, rec.status === 0 ? '' : rec.stderr);
const raw = path.join(dir, 'raw');
const log = fs.existsSync(raw) && fs.readdirSync(raw).find((f) => f.endsWith('.mcap'));
if (!log) {
  console.log(`view recording test: FAILED (no raw log in ${raw})`);
  process.exit(1);
}

const view = spawn(BIN, ['view', path.join(raw, log), '--bind', '127.0.0.1', '--port', '0'], { env, stdio: ['pipe', 'pipe', 'pipe'] });
let stderr = '';
view.stderr.on('data', (d) => { stderr += d; });
const exited = new Promise((r) => view.on('exit', (code, signal) => r({ code, signal })));
const browser = await chromium.launch({ executablePath: CHROMIUM, args: FLAGS });
let page;
try {
  const url = await until('the view address on stderr', () => {
    const m = stderr.match(/view: (http:\/\/127\.0\.0\.1:\d+\/)/);
    return m && m[1];
  }, 30000);
  console.log(`recording ${log} at ${url}`);
  page = await browser.newPage({ viewport: { width: 960, height: 600 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(String(e)));
  await page.goto(url);
  await until('the scene and the first state', () =>
    page.evaluate(() => window.unibidexView && window.unibidexView.ready && window.unibidexView.playback && window.unibidexView.state));
  const tl = await page.evaluate(() => {
    const p = window.unibidexView.playback;
    const box = document.getElementById('timeline');
    return {
      start: p.timeline.start_s, end: p.timeline.end_s, episodes: p.timeline.episodes.length,
      marks: document.querySelectorAll('#episodes .ep').length,
      shown: getComputedStyle(box).display !== 'none',
      scrub: { min: Number(document.getElementById('scrub').min), max: Number(document.getElementById('scrub').max) },
    };
  });
  check('the timeline is shown for a recording', tl.shown);
  check('its range is the session\'s', tl.start < 0.1 && Math.abs(tl.end - 10) < 0.1 && tl.scrub.min === tl.start && tl.scrub.max === tl.end,
    `${tl.start.toFixed(2)}–${tl.end.toFixed(2)} s`);
  check('the episodes are marked on it', tl.episodes > 0 && tl.marks === tl.episodes, `${tl.marks} marks`);
  await page.evaluate(() => window.unibidexView.setView('operator'));

  // Two times at which the left tool is far apart (asked of the server directly).
  const toolAt = (t) => page.evaluate(async (t) => (await (await fetch(`/state?t=${t}`)).json()), t);
  let ta = tl.start + 0.3, tb = null, best = 0;
  const a0 = await toolAt(ta);
  for (let t = tl.start + 0.5; t <= tl.end; t += 0.25) {
    const s = await toolAt(t);
    const d = Math.hypot(...s.arms[0].tool.slice(0, 3).map((v, i) => v - a0.arms[0].tool[i]));
    if (d > best) { best = d; tb = t; }
  }
  check('the recorded left tool moves', best > 0.03, `${(100 * best).toFixed(1)} cm between ${ta.toFixed(2)} s and ${tb.toFixed(2)} s`);

  // Scrub with the range input (as a person drags it) and wait for the state drawn at that time.
  const scrubTo = async (t) => {
    await page.evaluate((t) => {
      const s = document.getElementById('scrub');
      s.value = String(t);
      s.dispatchEvent(new Event('input', { bubbles: true }));
    }, t);
    return until(`the state at ${t.toFixed(2)} s`, () => page.evaluate((t) => {
      const v = window.unibidexView;
      const s = v.state;
      return v.playback.settled && s && Math.abs(s.t - t) < 1 / 60 + 0.01 && s.t <= t + 1e-3 &&
        { tick: s.tick, t: s.t, tool: s.arms[0].tool.slice(0, 3), q: s.arms[0].q };
    }, t));
  };
  const S = 48;
  const read = (x, y) => page.evaluate(([x, y, s]) => window.unibidexView.readPixels(x, y, s, s), [x, y, S]);
  const changed = (a, b) => {
    let n = 0;
    for (let i = 0; i < a.length; i += 4) {
      if (Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]) > 24) n++;
    }
    return n / (a.length / 4);
  };
  const sa = await scrubTo(ta);
  const server = await toolAt(ta);
  check('scrubbing shows the state the server holds for that time', sa.tick === server.tick &&
    sa.q.every((q, i) => q === server.arms[0].q[i]), `tick ${sa.tick} at ${sa.t.toFixed(3)} s`);
  await sleep(300);
  // The simulated cell's log holds its geometry and body poses: the cell is drawn as it was.
  const cell = await page.evaluate(() => ({ bodies: window.unibidexView.bodies, wrist: window.unibidexView.bodyScreen('left link 6') }));
  check('the recording draws the logged cell (its bodies, posed)', cell.bodies.includes('table') && cell.bodies.includes('left gripper') && !!cell.wrist && cell.wrist.visible,
    `${cell.bodies.length} bodies`);
  const wrist = cell.wrist || await page.evaluate(() => window.unibidexView.bodyScreen('left chain 8'));
  const x = Math.round(wrist.x - S / 2), y = Math.round(wrist.y - S / 2);
  const pa = await read(x, y);
  const quiet = [960 - S - 4, 4];
  const qa = await read(...quiet);
  const sb = await scrubTo(tb);
  await sleep(300);
  const pb = await read(x, y);
  const qb = await read(...quiet);
  const f = changed(pa, pb), fq = changed(qa, qb);
  check('scrubbing changes the pixels where the left arm is drawn', f > 0.05,
    `${(100 * f).toFixed(0)} % of a ${S}×${S} patch at (${x}, ${y}) changed (tick ${sa.tick} → ${sb.tick})`);
  check('a patch no arm reaches stays the same', fq < 0.01, `${(100 * fq).toFixed(1)} % changed`);
  // The logged scene camera at the two times: the thumbnail follows the timeline.
  const camAt = async (t) => {
    await scrubTo(t);
    const c = await until(`the scene camera's frame at ${t.toFixed(2)} s`, () => page.evaluate(async (t) => {
      const v = window.unibidexView;
      const c = v.cameras.scene;
      if (!c || c.seq == null) return null;
      const r = await fetch(`/camera/scene.jpg?t=${t}`, { method: 'HEAD' }).catch(() => null);
      const want = r && Number(r.headers.get('X-Frame-Seq'));
      return c.seq === want && { seq: c.seq, age: c.age_s, caption: document.querySelector('#cams figcaption').textContent };
    }, t), 10000);
    return { ...c, px: await page.evaluate(() => window.unibidexView.cameraPixels('scene')) };
  };
  const ca = await camAt(ta);
  const cb = await camAt(tb);
  let colours = new Set();
  for (let i = 0; i < ca.px.length; i += 4) colours.add(((ca.px[i] >> 3) << 10) | ((ca.px[i + 1] >> 3) << 5) | (ca.px[i + 2] >> 3));
  check('the logged scene camera is shown at the timeline\'s time, named, with its age', ca.caption.startsWith('scene') && ca.age >= 0 && ca.age < 0.2,
    `frame ${ca.seq} at ${ta.toFixed(2)} s, "${ca.caption}"`);
  check('its thumbnail is not blank', colours.size > 20, `${colours.size} colours`);
  const fc = changed(ca.px, cb.px);
  check('scrubbing changes the camera thumbnail', cb.seq > ca.seq && fc > 0.002,
    `frame ${ca.seq} → ${cb.seq}, ${(100 * fc).toFixed(1)} % of its pixels changed`);
  await scrubTo(tb);
  const clock = await page.evaluate(() => document.getElementById('time').textContent);
  const shownAt = `0:${(tb - tl.start).toFixed(2).padStart(5, '0')} /`;
  check('the time display follows the scrub', clock.startsWith(shownAt), clock);

  // Play at 4×: the clock and the drawn state advance; pause stops them.
  await scrubTo(tl.start);
  await page.selectOption('#speed', '4');
  await page.click('#play');
  const clockNow = () => page.evaluate(() => {
    const v = window.unibidexView;
    return { t: v.playback.t, stamp: v.playback.stamp, playing: v.playback.playing, speed: v.playback.speed, tick: v.state.tick, answers: v.playback.answers };
  });
  // Clock readings taken at drawn frames (a slow software renderer draws a few a second).
  const afterFrame = async (since) => {
    await until('a drawn frame', async () => (await clockNow()).stamp > since, 20000, 20);
    return clockNow();
  };
  await sleep(200);
  const c1 = await afterFrame((await clockNow()).stamp);
  await sleep(1000);
  const c2 = await afterFrame(c1.stamp);
  const pageS = (c2.stamp - c1.stamp) / 1000;
  const rate = (c2.t - c1.t) / Math.max(1e-9, pageS);
  check('play at 4× advances the clock 4 s per second of page time, and the drawn state with it',
    c2.playing && c2.speed === 4 && pageS > 0.5 && Math.abs(rate - 4) < 1e-3 && c2.tick > c1.tick,
    `${(c2.t - c1.t).toFixed(2)} s of session in ${pageS.toFixed(2)} s; tick ${c1.tick} → ${c2.tick}, ${c2.answers - c1.answers} answers`);
  await page.click('#play'); // pause
  const p1 = await page.evaluate(() => ({ t: window.unibidexView.playback.t, playing: window.unibidexView.playback.playing }));
  await sleep(500);
  const p2 = await page.evaluate(() => window.unibidexView.playback.t);
  check('pause stops the clock', !p1.playing && p2 === p1.t, `${p1.t.toFixed(3)} s → ${p2.toFixed(3)} s`);
  // Keys: → steps one frame forward, Shift+← one second back, space plays.
  await page.evaluate(() => document.activeElement && document.activeElement.blur());
  await page.keyboard.press('ArrowRight');
  const k1 = await page.evaluate(() => window.unibidexView.playback.t);
  await page.keyboard.press('Shift+ArrowLeft');
  const k2 = await page.evaluate(() => window.unibidexView.playback.t);
  const frameS = (tl.end - tl.start) / (await page.evaluate(() => window.unibidexView.playback.timeline.frames - 1));
  check('→ steps one frame, Shift+← one second', Math.abs(k1 - p2 - frameS) < 1e-6 && Math.abs(k1 - k2 - 1) < 1e-6,
    `${p2.toFixed(3)} → ${k1.toFixed(3)} → ${k2.toFixed(3)} s`);
  // Play runs to the end and stops there.
  await page.click('#play');
  await until('the end of the recording', () => page.evaluate(() => !window.unibidexView.playback.playing), 10000);
  const atEnd = await page.evaluate(() => ({ t: window.unibidexView.playback.t, end: window.unibidexView.playback.timeline.end_s, label: document.getElementById('play').textContent }));
  check('playing stops at the end', atEnd.t === atEnd.end && atEnd.label === 'play', `${atEnd.t.toFixed(2)} s`);
  const fps = await page.evaluate(() => window.unibidexView.fps);
  console.log(`VIEW_FPS recording ${fps.toFixed(1)}`);
  check('no script errors', errors.length === 0, errors.join('; '));
} catch (e) {
  check('the recording', false, String(e && e.stack || e));
} finally {
  if (page) await page.close();
  await browser.close();
  view.kill('SIGINT');
  const end = await exited;
  check('view stops on SIGINT', end.code === 130, `exit ${end.code ?? end.signal}`);
  fs.rmSync(dir, { recursive: true, force: true });
}
console.log(`view recording test: ${checks.failed ? 'FAILED' : 'passed'} in ${((Date.now() - t0) / 1000).toFixed(1)} s`);
process.exit(checks.failed ? 1 : 0);
