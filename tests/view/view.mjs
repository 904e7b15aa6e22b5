// The live view in a real browser: Debian's Chromium (headless, WebGL2 on SwiftShader, through
// playwright-core from tests/webxr) opens the view of a running `unibidex sim --realtime --view`
// session (the simulated cell, then the kinematic follower drawn as the model's link capsules)
// and checks that the canvas is drawn, that the pixels where each arm is drawn change
// when that arm moves (and a patch no arm reaches does not), and reports the page's frame rate.
// With the simulated cell's cameras (shown in the view without --record), each camera's
// thumbnail appears with its name and age, is not blank, and changes as the arms move; the
// kinematic follower has no camera and shows none.
//
// Run: node tests/view/view.mjs   (env UNIBIDEX_BIN, default target/debug/unibidex;
//                                  CHROMIUM, default /usr/bin/chromium; needs
//                                  `npm ci` in tests/webxr)
import { spawn } from 'node:child_process';
import { createRequire } from 'node:module';
import path from 'node:path';
import { BIN, CHROMIUM, SWIFTSHADER_FLAGS as FLAGS, Checks, sleep, until as untilMs, root } from '../webxr/harness.mjs';

const require = createRequire(path.join(root, 'tests', 'webxr', 'package.json'));
const { chromium } = require('playwright-core');
const checks = new Checks();
const check = (name, ok, detail) => checks.check(name, ok, detail);
const until = (what, fn, timeoutMs = 15000, everyMs = 100) => untilMs(what, fn, timeoutMs, everyMs);

const t0 = Date.now();
const browser = await chromium.launch({ executablePath: CHROMIUM, args: FLAGS });

/** One session with the view: `extra` arguments to `sim`, the bodies that must be there and the
 *  labels of each arm's wrist point. */
async function viewCase(name, extra, bodies, wrists, cameras = []) {
  console.log(`-- ${name}`);
  const sim = spawn(BIN, ['sim', '--realtime', '--json', '--duration', '120', '--view',
    '--view-bind', '127.0.0.1', '--view-port', '0', ...extra], { stdio: ['pipe', 'pipe', 'pipe'] });
  let stdout = '';
  let stderr = '';
  sim.stdout.on('data', (d) => { stdout += d; });
  sim.stderr.on('data', (d) => { stderr += d; });
  const exited = new Promise((r) => sim.on('exit', (code, signal) => r({ code, signal })));
  let page;
  try {
    const url = await until('the view address on stderr', () => {
      const m = stderr.match(/view: (http:\/\/127\.0\.0\.1:\d+\/)/);
      return m && m[1];
    });
    console.log(`view at ${url}`);
    page = await browser.newPage({ viewport: { width: 960, height: 600 } });
    const errors = [];
    page.on('pageerror', (e) => errors.push(String(e)));
    await page.goto(url);
    await until('the scene and live updates', () =>
      page.evaluate(() => window.unibidexView && window.unibidexView.ready && window.unibidexView.updates > 5));
    const info = await page.evaluate((bodies) => ({
      renderer: window.unibidexView.renderer,
      bodies: window.unibidexView.bodies,
      found: bodies.filter((l) => window.unibidexView.bodyScreen(l)),
    }), bodies);
    check('the page draws with WebGL2', info.renderer === 'webgl2', info.renderer);
    const timeline = await page.evaluate(() => ({
      shown: getComputedStyle(document.getElementById('timeline')).display !== 'none',
      playback: window.unibidexView.playback,
    }));
    check('the live view shows no timeline', !timeline.shown && timeline.playback === null);
    check(`the scene has ${bodies.join(', ')}`, info.found.length === bodies.length,
      `${info.bodies.length} cell bodies; found ${info.found.join(', ')}`);
    await page.evaluate(() => window.unibidexView.setView('operator'));
    await sleep(500);
    // The cameras' thumbnails while the scripted arms are away from where they end: early in
    // the session and just after each arm's move below (the script ends after about 28 s, at
    // its start pose; on a slow runner the camera checks further down may come after that).
    const snaps = [];
    const snapCams = async () => {
      if (!cameras.length) return;
      const got = await page.evaluate((names) => names.map((n) => ({
        px: window.unibidexView.cameraPixels(n, 40, 30),
        seq: window.unibidexView.cameras[n] ? window.unibidexView.cameras[n].seq : null,
      })), cameras);
      const snap = {};
      cameras.forEach((n, i) => { if (got[i].px && got[i].seq != null) snap[n] = got[i]; });
      snaps.push(snap);
    };
    await until('a first frame of every camera', async () => {
      await snapCams();
      return cameras.every((n) => snaps[snaps.length - 1][n]);
    }, 30000).catch(() => null);

    // Not blank: many colours, and most pixels differ from the background.
    const stats = await page.evaluate(() => {
      const c = document.getElementById('view');
      const w = c.clientWidth, h = c.clientHeight;
      const px = window.unibidexView.readPixels(0, 0, w, h);
      const colours = new Set();
      let nonBg = 0;
      const bg = [px[0], px[1], px[2]];
      for (let i = 0; i < px.length; i += 4 * 7) {
        colours.add((px[i] << 16) | (px[i + 1] << 8) | px[i + 2]);
        if (Math.abs(px[i] - bg[0]) + Math.abs(px[i + 1] - bg[1]) + Math.abs(px[i + 2] - bg[2]) > 30) nonBg++;
      }
      return { colours: colours.size, nonBg: nonBg / (px.length / (4 * 7)) };
    });
    check('the canvas is not blank', stats.colours > 50 && stats.nonBg > 0.1,
      `${stats.colours} colours, ${(100 * stats.nonBg).toFixed(0)} % of pixels not background`);

    // Per arm: the patch around its wrist, before and after the arm moved.
    const patch = (label) => page.evaluate((label) => {
      const v = window.unibidexView;
      const p = v.bodyScreen(label);
      const arm = label.startsWith('left') ? 0 : 1;
      return { p, tool: v.state.arms[arm].tool.slice(0, 3), tick: v.lastTick };
    }, label);
    const read = (x, y, s) => page.evaluate(([x, y, s]) => window.unibidexView.readPixels(x, y, s, s), [x, y, s]);
    const changed = (a, b) => {
      let n = 0;
      for (let i = 0; i < a.length; i += 4) {
        if (Math.abs(a[i] - b[i]) + Math.abs(a[i + 1] - b[i + 1]) + Math.abs(a[i + 2] - b[i + 2]) > 24) n++;
      }
      return n / (a.length / 4);
    };
    const S = 48;
    const quiet = [960 - S - 4, 4]; // top-right corner: background, no arm reaches it from this view
    for (const label of wrists) {
      const before = await patch(label);
      const x = Math.round(before.p.x - S / 2), y = Math.round(before.p.y - S / 2);
      const a = await read(x, y, S);
      const qa = await read(quiet[0], quiet[1], S);
      const moved = await until(`${label} to move 3 cm`, async () => {
        const now = await patch(label);
        const d = Math.hypot(...now.tool.map((v, i) => v - before.tool[i]));
        return d > 0.03 && { d, now };
      }, 20000);
      // A software renderer on a loaded runner may not have drawn the newest state yet: read
      // again, a few times, while the arm goes on moving.
      let f = 0, fq = 0;
      for (let k = 0; k < 6; k++) {
        if (k) await sleep(300);
        f = changed(a, await read(x, y, S));
        fq = changed(qa, await read(quiet[0], quiet[1], S));
        if (f > 0.05) break;
      }
      await snapCams();
      check(`the pixels where the ${label.split(' ')[0]} arm is drawn change when it moves`, f > 0.05,
        `${(100 * f).toFixed(0)} % of a ${S}×${S} patch at (${x}, ${y}) around ${label} changed after the tool moved ${(100 * moved.d).toFixed(1)} cm (ticks ${before.tick} → ${moved.now.tick})`);
      check('a patch no arm reaches stays the same meanwhile', fq < 0.01, `${(100 * fq).toFixed(1)} % changed`);
    }

    // Camera thumbnails: named, with their age, not blank, changing as the scene changes, and
    // at most 10 new frames a second each.
    if (cameras.length === 0) {
      await sleep(2500); // past the page's second look at /cameras.json
      const shown = await page.evaluate(() => document.querySelectorAll('#cams figure').length);
      check('no camera, no thumbnail', shown === 0, `${shown} shown`);
    } else {
      // null while a new frame's image is still loading: ask again.
      const camPixels = (n) => until(`the ${n} thumbnail's pixels`,
        () => page.evaluate((n) => window.unibidexView.cameraPixels(n), n), 5000, 50);
      const camInfo = () => page.evaluate(() => JSON.parse(JSON.stringify(window.unibidexView.cameras)));
      const first = await until('every camera thumbnail', async () => {
        const c = await camInfo();
        // Shown, and fresh (the page may have been busy with the checks above for a while).
        return cameras.every((n) => c[n] && c[n].seq != null && c[n].width > 0 && c[n].served_age_s != null && c[n].served_age_s < 1) && c;
      }, 30000).catch(() => null);
      check(`the thumbnails of ${cameras.join(', ')} appear`, !!first, first ? cameras.map((n) => `${n} ${first[n].width}×${first[n].height}`).join(', ') : 'not all shown');
      if (first) {
        const captions = await page.evaluate(() => [...document.querySelectorAll('#cams figcaption')].map((f) => f.textContent));
        check('each thumbnail is named, with its age', cameras.every((n) => captions.some((c) => c.startsWith(n) && /\d+ (ms|s)$/.test(c))), captions.join(' | '));
        const ages = cameras.map((n) => first[n].served_age_s);
        check('the frames are fresh (under 1 s old when served)', ages.every((a) => a != null && a >= 0 && a < 1),
          `${ages.map((a) => `${(1000 * a).toFixed(0)} ms`).join(', ')} (shown: ${cameras.map((n) => `${(1000 * first[n].age_s).toFixed(0)} ms`).join(', ')})`);
        const before = {};
        for (const n of cameras) before[n] = { px: await camPixels(n), seq: first[n].seq, updates: first[n].updates };
        for (const n of cameras) {
          const px = before[n].px;
          const colours = new Set();
          let lum = 0, lum2 = 0;
          for (let i = 0; i < px.length; i += 4) {
            colours.add(((px[i] >> 3) << 10) | ((px[i + 1] >> 3) << 5) | (px[i + 2] >> 3));
            const l = 0.3 * px[i] + 0.59 * px[i + 1] + 0.11 * px[i + 2];
            lum += l; lum2 += l * l;
          }
          const np = px.length / 4, sd = Math.sqrt(Math.max(0, lum2 / np - (lum / np) ** 2));
          check(`the ${n} thumbnail is not blank`, colours.size > 20 && sd > 5, `${colours.size} colours, luminance sd ${sd.toFixed(1)}`);
        }
        const atT1 = await camInfo();
        const t1 = Date.now();
        await sleep(3000);
        const later = await camInfo();
        const secs = (Date.now() - t1) / 1000;
        for (const n of cameras) {
          const px = await camPixels(n);
          const f = changed(before[n].px, px);
          const small = await page.evaluate((n) => window.unibidexView.cameraPixels(n, 40, 30), n);
          const fEarly = small ? Math.max(0, ...snaps.map((sn) => (sn[n] ? changed(sn[n].px, small) : 0))) : 0;
          const rate = (later[n].updates - atT1[n].updates) / secs;
          check(`the ${n} thumbnail changes as the arms move`, later[n].seq > before[n].seq && Math.max(f, fEarly) > 0.002,
            `frame ${before[n].seq} → ${later[n].seq}, ${(100 * f).toFixed(1)} % of its pixels changed in ${secs.toFixed(1)} s, ` +
            `${(100 * fEarly).toFixed(1)} % against the frames taken while the arms moved (${snaps.map((sn) => (sn[n] ? sn[n].seq : '-')).join(', ')})`);
          check(`the ${n} thumbnail updates at most 10 times a second`, rate > 0.3 && rate <= 11, `${rate.toFixed(1)} new frames/s`);
        }
      }
    }

    // The nearest Q_ref pair is drawn as ghost arms, and each tool's estimated force is known.
    const ghost = await until('the Q_ref ghost', () => page.evaluate(() => {
      const v = window.unibidexView;
      return v.ghost.shown && { index: v.ghost.index, hud: document.getElementById('qref').textContent, forces: v.forces };
    }), 10000).catch(() => null);
    check('the nearest Q_ref pair is drawn as ghost arms, with the pull in the HUD',
      !!ghost && /^#\d+ .* pull L \d/.test(ghost.hud), ghost ? `pair ${ghost.index}: "${ghost.hud}"` : 'never shown');
    check('each tool has a force estimate', !!ghost && ghost.forces.every((f) => typeof f === 'number' && Number.isFinite(f)),
      ghost ? `${ghost.forces.map((f) => (f == null ? 'none' : f.toFixed(2) + ' N')).join(', ')} in free motion` : '');

    // The HUD's latency line, from /status.json.
    const lat = await until('the latency line', () => page.evaluate(() => {
      const t = document.getElementById('latency').textContent;
      const st = window.unibidexView.status;
      return st && st.latency_ns.step.count > 0 && /^step \d/.test(t) && { t, n: st.latency_ns.step.count };
    }), 10000).catch(() => null);
    check('the HUD shows the session\'s latency', !!lat, lat ? `"${lat.t}" after ${lat.n} steps` : 'not shown');

    await sleep(2000);
    const rate = await page.evaluate(() => ({ fps: window.unibidexView.fps, ups: window.unibidexView.updatesPerS }));
    check('the page reports its frame rate (it renders continuously)', rate.fps > 1,
      `${rate.fps.toFixed(1)} frames/s, ${rate.ups.toFixed(1)} state updates/s (960×600, SwiftShader)`);
    check('no script errors', errors.length === 0, errors.join('; '));
    console.log(`VIEW_FPS ${name} ${rate.fps.toFixed(1)}`);
  } catch (e) {
    check(`${name}`, false, String(e && e.stack || e));
  } finally {
    if (page) await page.close();
    sim.kill('SIGINT');
    const end = await exited;
    check('the session stops cleanly on SIGINT', end.code === 130, `exit ${end.code ?? end.signal}`);
    try {
      const s = JSON.parse(stdout.trim().split('\n').pop());
      const l = s.loop.tick_lateness_ns;
      console.log(`tick lateness with one viewer: p50 ${(l.p50 / 1e3).toFixed(1)} µs, p99 ${(l.p99 / 1e3).toFixed(1)} µs, max ${(l.max / 1e3).toFixed(1)} µs; ${s.ticks} ticks`);
    } catch (e) {
      check('the session prints its summary', false, String(e));
    }
  }
}

try {
  await viewCase('the simulated cell', [], ['table', 'left link 6', 'right link 6', 'left finger 0', 'right finger 0'],
    ['left link 6', 'right link 6'], ['scene', 'wrist_left', 'wrist_right']);
  await viewCase('a follower without cell geometry (the model\'s capsules)', ['--follower', 'kinematic'],
    ['left chain 8', 'right chain 8'], ['left chain 8', 'right chain 8']);
} finally {
  await browser.close();
}
console.log(`view test: ${checks.failed ? 'FAILED' : 'passed'} in ${((Date.now() - t0) / 1000).toFixed(1)} s`);
process.exit(checks.failed ? 1 : 0);
