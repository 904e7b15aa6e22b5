// End-to-end test of the VR path in a real browser: Debian's Chromium (headless, through
// playwright-core) with Meta's IWER emulating a Quest 3 and its Touch Plus controllers, against
// `unibidex vr serve` (and, when available, `unibidex sim --input vr`: the arms follow the
// controllers; vibration only in contact).
//
// Run: node tests/webxr/e2e.mjs   (env UNIBIDEX_BIN, default target/debug/unibidex;
//                                  CHROMIUM, default /usr/bin/chromium)
import { spawn, execFile } from 'node:child_process';
import { readFileSync, writeFileSync, existsSync, mkdtempSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import path from 'node:path';
import { fileURLToPath } from 'node:url';
import { chromium } from 'playwright-core';
import { sleep, until as untilMs, freePort } from './harness.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '..', '..');
const BIN = path.resolve(root, process.env.UNIBIDEX_BIN || 'target/debug/unibidex');
const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
const require = createRequire(import.meta.url);
const IWER_JS = readFileSync(require.resolve('iwer/build/iwer.min.js'), 'utf8');
const FLAGS = ['--headless', '--no-sandbox', '--disable-gpu', '--disable-background-networking',
  '--disable-component-update', '--disable-sync', '--no-first-run'];

let passed = 0;
let failed = 0;
const results = [];
function check(name, ok, detail = '') {
  if (ok) passed++; else failed++;
  results.push(`${ok ? 'ok  ' : 'FAIL'} ${name}${detail ? ' — ' + detail : ''}`);
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${name}${detail ? ' — ' + detail : ''}`);
}
const until = (what, fn, timeoutMs = 8000, everyMs = 50) => untilMs(what, fn, timeoutMs, everyMs);

function run(args) {
  return new Promise((resolve) => {
    execFile(BIN, args, { timeout: 10000 }, (err, stdout, stderr) => {
      resolve({ code: err ? (err.code ?? 1) : 0, stdout, stderr });
    });
  });
}

/** Starts a unibidex process that prints JSON lines; collects them. */
function startJson(args) {
  const child = spawn(BIN, args, { stdio: ['ignore', 'pipe', 'pipe'] });
  const p = { child, events: [], latest: {}, stderr: '' };
  let buf = '';
  child.stdout.on('data', (d) => {
    buf += d.toString();
    let i;
    while ((i = buf.indexOf('\n')) >= 0) {
      const line = buf.slice(0, i).trim();
      buf = buf.slice(i + 1);
      if (!line.startsWith('{')) continue;
      try {
        const ev = JSON.parse(line);
        p.events.push(ev);
        p.latest[ev.event || 'line'] = ev;
      } catch (e) { /* not JSON */ }
    }
  });
  child.stderr.on('data', (d) => { p.stderr += d.toString(); });
  return p;
}

async function newXrPage(browser) {
  const context = await browser.newContext();
  await context.addInitScript({ content: IWER_JS });
  await context.addInitScript({
    content: `
      window.__iwer = new IWER.XRDevice(IWER.metaQuest3);
      window.__iwer.installRuntime({ forceInstall: true });
    `,
  });
  const page = await context.newPage();
  page.on('pageerror', (e) => console.log('page error:', e.message));
  return { context, page };
}

/** The last pulse IWER recorded on a controller's haptic actuator (read from its own state). */
async function lastPulse(page, hand) {
  return page.evaluate((hand) => {
    const src = [...window.unibidex.xr.inputSources].find((s) => s.handedness === hand);
    const act = src && src.gamepad && src.gamepad.hapticActuators[0];
    if (!act) return null;
    for (const sym of Object.getOwnPropertySymbols(act)) {
      const v = act[sym];
      if (v && 'lastPulse' in v) return v.lastPulse;
    }
    return null;
  }, hand);
}

async function testServe(browser) {
  const cfgDir = mkdtempSync(path.join(tmpdir(), 'unibidex-e2e-'));
  const srv = startJson(['vr', 'serve', '--http', '--port', '0', '--control-port', '0',
    '--json', '--every', '0.2', '--config-dir', cfgDir, '--accept-emulated-position']);
  try {
    const listening = await until('listening event', () => srv.latest.listening, 10000);
    const url = listening.urls[0];
    const controlPort = listening.control.split(':').pop();
    const base = url.split('/?')[0];
    check('server prints a pairing URL with a token', /token=[0-9a-f]{24}$/.test(url), url);

    // Operator page: pairs, enters the immersive session.
    const a = await newXrPage(browser);
    await a.page.goto(url);
    await a.page.waitForSelector('body[data-state="paired"]', { timeout: 10000 });
    check('page pairs with the one-time token', true);
    await a.page.waitForSelector('#enter:not([disabled])', { timeout: 5000 });
    await a.page.click('#enter');
    const mode = await until('immersive session', () => a.page.evaluate(() => window.unibidex.xr && window.unibidex.mode));
    check('page enters an immersive session (local-floor)', mode === 'immersive-ar' || mode === 'immersive-vr', mode);

    const stats0 = await until('streaming', () => {
      const s = srv.latest.stats;
      return s && s.connected && s.frames > 30 && s.right.tracked && s.left.tracked ? s : null;
    }, 10000);
    check('server receives pose frames every XR frame', stats0.rate_hz > 20,
      `${stats0.rate_hz.toFixed(1)} Hz, ${stats0.frames} frames`);

    // Move the emulated controllers; the server must see the same motion.
    await a.page.evaluate(() => {
      window.__iwer.controllers.right.position.set(0.30, 1.20, -0.40);
      window.__iwer.controllers.left.position.set(-0.30, 1.10, -0.45);
    });
    await sleep(600);
    const p1 = srv.latest.stats;
    await a.page.evaluate(() => {
      window.__iwer.controllers.right.position.set(0.50, 1.35, -0.30);
      window.__iwer.controllers.left.position.set(-0.20, 0.95, -0.55);
    });
    const p2 = await until('moved pose', () => {
      const s = srv.latest.stats;
      return s && s.frames > p1.frames && Math.abs(s.right.pos[0] - p1.right.pos[0]) > 0.1 ? s : null;
    });
    const dr = p2.right.pos.map((v, i) => v - p1.right.pos[i]);
    const dl = p2.left.pos.map((v, i) => v - p1.left.pos[i]);
    const near = (d, e) => d.every((v, i) => Math.abs(v - e[i]) < 0.01);
    check('right controller motion reaches the server', near(dr, [0.20, 0.15, 0.10]),
      `Δ = ${dr.map((v) => v.toFixed(3)).join(', ')} (expected 0.200, 0.150, 0.100)`);
    check('left controller motion reaches the server', near(dl, [0.10, -0.15, -0.10]),
      `Δ = ${dl.map((v) => v.toFixed(3)).join(', ')} (expected 0.100, -0.150, -0.100)`);
    check('grip pose is near the controller origin (a few cm)',
      Math.hypot(p2.right.pos[0] - 0.50, p2.right.pos[1] - 1.35, p2.right.pos[2] + 0.30) < 0.08,
      `grip ${p2.right.pos.map((v) => v.toFixed(3)).join(', ')}`);

    // Squeeze engages, trigger closes the gripper.
    await a.page.evaluate(() => {
      window.__iwer.controllers.right.updateButtonValue('squeeze', 1);
      window.__iwer.controllers.right.updateButtonValue('trigger', 1);
    });
    const eng = await until('engaged', () => (srv.latest.stats && srv.latest.stats.right.engaged ? srv.latest.stats : null));
    check('squeeze engages the arm, trigger drives the gripper', eng.right.engaged && eng.right.gripper > 0.99 && !eng.left.engaged,
      `right engaged=${eng.right.engaged} gripper=${eng.right.gripper}`);
    const hud = await until('status in the headset', () => a.page.evaluate(() => window.unibidex.status.engaged[1]));
    check('status display gets the engaged state', hud === true);
    await a.page.evaluate(() => {
      window.__iwer.controllers.right.updateButtonValue('squeeze', 0);
      window.__iwer.controllers.right.updateButtonValue('trigger', 0);
    });

    // Pose age and jitter are measured.
    const st = srv.latest.stats;
    check('pose age and jitter measured', st.age_ms.n > 10 && st.age_ms.mean >= 0 && st.interval_ms.n > 10,
      `age ${st.age_ms.mean.toFixed(2)} ms (p95 ${st.age_ms.p95.toFixed(2)}), interval ${st.interval_ms.mean.toFixed(2)} ± ${st.interval_ms.std.toFixed(2)} ms`);

    // Haptics: `unibidex vr buzz` → server → page → the emulated controller's actuator.
    const before = await lastPulse(a.page, 'right');
    const buzz = await run(['vr', 'buzz', '--hand', 'right', '--intensity', '0.7', '--ms', '120',
      '--control-port', controlPort]);
    const pulse = await until('pulse on the actuator', async () => {
      const p = await lastPulse(a.page, 'right');
      return p && p !== before && (!before || p.startTime !== before.startTime) ? p : null;
    }, 3000);
    check('`vr buzz` exits 0 with the page acknowledgement', buzz.code === 0 && /"played":true/.test(buzz.stdout),
      buzz.stdout.trim() || buzz.stderr.trim());
    check('vibration reaches the emulated haptic actuator', Math.abs(pulse.value - 0.7) < 1e-6 && pulse.duration === 120,
      `pulse(${pulse.value}, ${pulse.duration})`);
    const leftPulse = await lastPulse(a.page, 'left');
    check('the other controller did not vibrate', leftPulse === null, JSON.stringify(leftPulse));

    // A page without the token is refused.
    const b = await newXrPage(browser);
    await b.page.goto(base + '/');
    await b.page.waitForSelector('body[data-state="refused"]', { timeout: 8000 });
    const bText = await b.page.textContent('#status');
    check('page without a token is refused', /no valid pairing token/i.test(bText), bText);

    // A second operator with the same (used) link is refused with a clear message.
    const c = await newXrPage(browser);
    await c.page.goto(url);
    await c.page.waitForSelector('body[data-state="refused"]', { timeout: 8000 });
    const cText = await c.page.textContent('#status');
    check('second page is refused (one operator at a time)', /Another operator is in control/.test(cText), cText);
    // The server reports its counters periodically: wait for the report that counts both refusals.
    const still = await until('stats counting both refusals', async () => {
      const st = srv.latest.stats;
      return st && st.refused >= 2 ? st : null;
    }, 5000).catch(() => srv.latest.stats);
    check('the operator in control keeps streaming', still.connected && still.refused >= 2, `refused ${still.refused}`);

    // Tracking loss: a disconnected controller becomes a dropout, never a zero pose.
    const beforeLoss = srv.latest.stats.left.pos.slice();
    await a.page.evaluate(() => { window.__iwer.controllers.left.connected = false; });
    const lost = await until('dropout', () => (srv.latest.stats && !srv.latest.stats.left.tracked ? srv.latest.stats : null));
    check('lost controller → dropout with the last pose kept',
      !lost.left.tracked && lost.left.dropouts >= 1 && near(lost.left.pos, beforeLoss) && lost.right.tracked,
      `left pos ${lost.left.pos.map((v) => v.toFixed(3)).join(', ')}`);
    await a.page.evaluate(() => { window.__iwer.controllers.left.connected = true; });

    // Reconnection with backoff: the server drops the socket (takeover would revoke it, so we
    // close it from the page side), the page reconnects with its session key.
    await a.page.evaluate(() => window.unibidex.ws.close());
    await until('reconnected', () => a.page.evaluate(() => window.unibidex.paired), 8000);
    await until('frames after reconnection', () => srv.latest.stats.connections >= 2 && srv.latest.stats.connected, 8000);
    check('page reconnects after the WebSocket drops', srv.latest.stats.connections >= 2,
      `connections ${srv.latest.stats.connections}`);

    // Takeover only through the server.
    const tk = await run(['vr', 'takeover', '--control-port', controlPort]);
    await a.page.waitForSelector('body[data-refusal="taken_over"]', { timeout: 5000 });
    check('takeover from the server revokes the operator', tk.code === 0, tk.stdout.split('\n')[1] || '');
    const stats = srv.latest.stats;
    check('no malformed or out-of-order frames from the real page',
      stats.dropped.malformed === 0 && stats.dropped.out_of_order === 0 && stats.dropped.oversized === 0,
      JSON.stringify(stats.dropped));

    for (const x of [a, b, c]) await x.context.close();
    return { rate: stats0.rate_hz, age: st.age_ms, interval: st.interval_ms };
  } finally {
    srv.child.kill('SIGTERM');
    rmSync(cfgDir, { recursive: true, force: true });
  }
}

async function testDesktop(browser) {
  // The same page without a headset: virtual controllers driven by the keyboard.
  const srv = startJson(['vr', 'serve', '--http', '--port', '0', '--control-port', '0',
    '--json', '--every', '0.2', '--accept-emulated-position']);
  try {
    const listening = await until('listening event', () => srv.latest.listening, 10000);
    const context = await browser.newContext();
    // Chromium headless has a WebXR object but no immersive support: the page offers the fallback.
    await context.addInitScript({ content: 'Object.defineProperty(navigator, "xr", { value: undefined });' });
    const page = await context.newPage();
    await page.goto(listening.urls[0]);
    await page.waitForSelector('body[data-state="paired"]', { timeout: 10000 });
    await page.click('#desktop');
    const s0 = await until('desktop frames', () => (srv.latest.stats && srv.latest.stats.mode === 'desktop' && srv.latest.stats.right.tracked ? srv.latest.stats : null));
    await page.keyboard.down('Space');
    await page.keyboard.down('ArrowRight');
    await sleep(400);
    await page.keyboard.up('ArrowRight');
    const s1 = await until('engaged via keyboard', () => (srv.latest.stats.right.engaged ? srv.latest.stats : null));
    await page.keyboard.up('Space');
    check('desktop fallback streams virtual controllers (keys move and engage)',
      s1.right.pos[0] > s0.right.pos[0] + 0.02 && s1.right.engaged,
      `x ${s0.right.pos[0].toFixed(3)} → ${s1.right.pos[0].toFixed(3)}`);
    await context.close();
  } finally {
    srv.child.kill('SIGTERM');
  }
}

async function simAvailable() {
  const r = await run(['sim', '--help']);
  return r.code === 0 && /--input/.test(r.stdout) && /--trace/.test(r.stdout) && /--realtime/.test(r.stdout) &&
    /--config/.test(r.stdout);
}

async function testSim(browser) {
  // `unibidex sim --input vr --realtime --trace FILE`: the simulated arms follow the controllers.
  const dir = mkdtempSync(path.join(tmpdir(), 'unibidex-e2e-sim-'));
  const trace = path.join(dir, 'trace.jsonl');
  const port = await freePort();
  const token = 'e2esimtoken' + Math.floor(Math.random() * 1e9);
  const cfgFile = path.join(dir, 'vr.toml');
  writeFileSync(cfgFile, [
    '[vr]', 'transport = "http"', `port = ${port}`, `token = "${token}"`,
    `config_dir = "${dir}"`, '[vr.controls]', 'emulated_position_is_lost = false', '',
  ].join('\n'));
  const sim = spawn(BIN, ['sim', '--input', 'vr', '--realtime', '--duration', '14', '--trace', trace,
    '--config', cfgFile], { stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '';
  sim.stdout.on('data', (d) => { out += d.toString(); });
  sim.stderr.on('data', (d) => { out += d.toString(); });
  try {
    // The cell is not drawn here: SwiftShader draws it at a few frames a second, too slow for the
    // timing of these checks (tests/webxr/cell.mjs tests it).
    const url = `http://localhost:${port}/?token=${token}&cell=0`;
    const a = await newXrPage(browser);
    await until('sim server', async () => {
      try { await a.page.goto(url); return true; } catch (e) { return false; }
    }, 30000, 300);
    await a.page.waitForSelector('body[data-state="paired"]', { timeout: 10000 });
    await a.page.click('#enter');
    await until('session', () => a.page.evaluate(() => !!window.unibidex.xr));
    await a.page.evaluate(() => {
      window.__iwer.controllers.right.position.set(0.25, 1.1, -0.35);
      window.__iwer.controllers.left.position.set(-0.25, 1.1, -0.35);
    });
    await sleep(500);
    await a.page.evaluate(() => {
      window.__iwer.controllers.right.updateButtonValue('squeeze', 1);
      window.__iwer.controllers.left.updateButtonValue('squeeze', 1);
    });
    await sleep(1500);
    const tMove = await a.page.evaluate(() => performance.now());
    // Move both controllers 10 cm up, slowly, while engaged.
    for (let k = 1; k <= 20; k++) {
      await a.page.evaluate((dy) => {
        window.__iwer.controllers.right.position.set(0.25, 1.1 + dy, -0.35);
        window.__iwer.controllers.left.position.set(-0.25, 1.1 + dy, -0.35);
      }, 0.005 * k);
      await sleep(100);
    }
    await sleep(3000);
    await a.context.close();
    await until('sim exit', () => sim.exitCode !== null, 30000, 200);
    const lines = readFileSync(trace, 'utf8').trim().split('\n').filter(Boolean).map((l) => JSON.parse(l));
    const engaged = lines.filter((r) => r.engaged_arms && r.engaged_arms[0] && r.engaged_arms[1]);
    check('sim --input vr engages both arms from the squeeze', engaged.length > 100,
      `${engaged.length} of ${lines.length} ticks engaged`);
    const first = engaged[0];
    const last = engaged[engaged.length - 1];
    const d = (arm) => last.tool[arm].position.map((v, i) => v - first.tool[arm].position[i]);
    const dR = d('right');
    const dL = d('left');
    const fmt = (v) => v.map((x) => x.toFixed(3)).join(', ');
    const ok = (v) => Math.abs(Math.hypot(...v) - 0.10) < 0.03 && Math.abs(v[2] - 0.10) < 0.03;
    check('simulated arms follow the controllers (10 cm up → tool z +10 cm)', ok(dR) && ok(dL),
      `Δtool right (${fmt(dR)}) m, left (${fmt(dL)}) m; move started at page t=${tMove.toFixed(0)} ms`);
  } catch (e) {
    check('sim --input vr run', false, (e.stack || String(e)) + '\n' + out.slice(-2000));
  } finally {
    if (sim.exitCode === null) sim.kill('SIGTERM');
    rmSync(dir, { recursive: true, force: true });
  }
}

/** Records every vibration the page plays (pulse or playEffect) in window.__pulses. */
async function recordVibrations(page) {
  await page.evaluate(() => {
    window.__pulses = [];
    const patched = new Set();
    const patch = (obj, name, kind) => {
      const proto = obj && Object.getPrototypeOf(obj);
      if (!proto || typeof proto[name] !== 'function' || patched.has(proto)) return;
      patched.add(proto);
      const orig = proto[name];
      proto[name] = function (...args) {
        const value = kind === 'pulse' ? args[0] : (args[1] && args[1].strongMagnitude);
        const ms = kind === 'pulse' ? args[1] : (args[1] && args[1].duration);
        const src = [...window.unibidex.xr.inputSources].find((s) => s.gamepad &&
          (s.gamepad.hapticActuators[0] === this || s.gamepad.vibrationActuator === this));
        window.__pulses.push({ t: performance.now(), hand: src ? src.handedness : '?', value, ms, kind });
        return orig.apply(this, args);
      };
    };
    for (const s of window.unibidex.xr.inputSources) {
      if (!s.gamepad) continue;
      patch(s.gamepad.hapticActuators && s.gamepad.hapticActuators[0], 'pulse', 'pulse');
      patch(s.gamepad.vibrationActuator, 'playEffect', 'effect');
    }
  });
}

async function testContact(browser) {
  // `unibidex sim --input vr`: free motion in the air never vibrates; pressing the right tool
  // onto the table does, with the contact in the trace, and at most 20 pulses a second.
  const dir = mkdtempSync(path.join(tmpdir(), 'unibidex-e2e-contact-'));
  const trace = path.join(dir, 'trace.jsonl');
  const port = await freePort();
  const token = 'e2econtact' + Math.floor(Math.random() * 1e9);
  const cfgFile = path.join(dir, 'vr.toml');
  writeFileSync(cfgFile, [
    '[vr]', 'transport = "http"', `port = ${port}`, `token = "${token}"`,
    `config_dir = "${dir}"`, '[vr.controls]', 'emulated_position_is_lost = false', '',
  ].join('\n'));
  const sim = spawn(BIN, ['sim', '--input', 'vr', '--realtime', '--duration', '22', '--trace', trace,
    '--config', cfgFile], { stdio: ['ignore', 'pipe', 'pipe'] });
  let out = '';
  sim.stdout.on('data', (d) => { out += d.toString(); });
  sim.stderr.on('data', (d) => { out += d.toString(); });
  const X = 0.25, Y = 1.1, Z = -0.35;
  try {
    // The cell is not drawn here: SwiftShader draws it at a few frames a second, too slow for the
    // timing of these checks (tests/webxr/cell.mjs tests it).
    const url = `http://localhost:${port}/?token=${token}&cell=0`;
    const a = await newXrPage(browser);
    await until('sim server', async () => {
      try { await a.page.goto(url); return true; } catch (e) { return false; }
    }, 30000, 300);
    await a.page.waitForSelector('body[data-state="paired"]', { timeout: 10000 });
    await a.page.click('#enter');
    await until('session', () => a.page.evaluate(() => !!window.unibidex.xr));
    const put = (dx, dy, dz) => a.page.evaluate(([dx, dy, dz, X, Y, Z]) => {
      window.__iwer.controllers.right.position.set(X + dx, Y + dy, Z + dz);
      window.__iwer.controllers.left.position.set(-X, Y, Z);
    }, [dx, dy, dz, X, Y, Z]);
    await put(0, 0, 0);
    await sleep(500);
    await recordVibrations(a.page);
    await a.page.evaluate(() => {
      window.__iwer.controllers.right.updateButtonValue('squeeze', 1);
      window.__iwer.controllers.left.updateButtonValue('squeeze', 1);
    });
    await sleep(1500);
    // Free motion: 12 cm sideways and back, then 8 cm up and back, at up to about 0.3 m/s.
    const tFree0 = await a.page.evaluate(() => performance.now());
    for (const [axis, d] of [[0, 0.12], [1, 0.08]]) {
      for (const k of [...Array(13).keys(), ...[...Array(12).keys()].reverse()]) {
        const v = [0, 0, 0];
        v[axis] = (d * k) / 12;
        await put(...v);
        await sleep(40);
      }
    }
    await sleep(800);
    const tFree1 = await a.page.evaluate(() => performance.now());
    const nonzero = (p) => p.value > 0;
    const free = await a.page.evaluate(([t0, t1]) => window.__pulses.filter((p) => p.t >= t0 && p.t <= t1),
      [tFree0, tFree1]);
    check('no vibration in free motion (engaged, moving in the air)', free.filter(nonzero).length === 0,
      `${free.filter(nonzero).length} vibrations: ${JSON.stringify(free.slice(0, 3))}`);
    // The press: lower the right controller 5 mm every 100 ms until the page vibrates (the
    // tool meets the table about 0.2 m down), then hold 2 s.
    const tPress0 = await a.page.evaluate(() => performance.now());
    let dy = 0;
    let first = null;
    while (dy < 0.32 && !first) {
      dy += 0.005;
      await put(0, -dy, 0);
      await sleep(100);
      first = await a.page.evaluate((t0) => window.__pulses.find((p) => p.t >= t0 && p.value > 0) || null,
        tPress0);
    }
    await sleep(2000);
    const tPress1 = await a.page.evaluate(() => performance.now());
    const press = await a.page.evaluate(([t0, t1]) => window.__pulses.filter((p) => p.t >= t0 && p.t <= t1),
      [tPress0, tPress1]);
    const right = press.filter((p) => p.hand === 'right' && p.value > 0);
    check('vibration on the pressing hand during the press', right.length > 0 && first !== null,
      `${right.length} pulses, first at ${first ? (100 * dy).toFixed(1) : '-'} cm down, intensities ` +
      right.slice(0, 5).map((p) => p.value.toFixed(2)).join(' '));
    check('the other hand, in free air, does not vibrate',
      press.filter((p) => p.hand === 'left' && p.value > 0).length === 0);
    // Rate limit: the server sends at most one pulse per 50 ms to a hand (its unit test checks
    // the spacing; here messages arrive in bursts when the page's main thread is busy, so only
    // the count is checked).
    const held = (tPress1 - (first ? first.t : tPress1)) / 1000;
    check('vibration is rate-limited (at most 20 pulses a second)', right.length <= 20 * held + 2,
      `${right.length} pulses in ${held.toFixed(2)} s`);
    await a.page.evaluate(() => {
      window.__iwer.controllers.right.updateButtonValue('squeeze', 0);
      window.__iwer.controllers.left.updateButtonValue('squeeze', 0);
    });
    await a.context.close();
    await until('sim exit', () => sim.exitCode !== null, 40000, 200);
    const lines = readFileSync(trace, 'utf8').trim().split('\n').filter(Boolean).map((l) => JSON.parse(l));
    const contactR = lines.filter((r) => r.contact && r.contact[1]).length;
    const contactL = lines.filter((r) => r.contact && r.contact[0]).length;
    check('the trace shows the right arm in contact, the left never', contactR > 50 && contactL === 0,
      `contact ticks right ${contactR}, left ${contactL} of ${lines.length}`);
  } catch (e) {
    check('sim --input vr contact run', false, (e.stack || String(e)) + '\n' + out.slice(-2000));
  } finally {
    if (sim.exitCode === null) sim.kill('SIGTERM');
    rmSync(dir, { recursive: true, force: true });
  }
}

async function main() {
  if (!existsSync(BIN)) {
    console.error(`unibidex binary not found at ${BIN} (build it: cargo build -p unibidex-cli)`);
    process.exit(2);
  }
  const browser = await chromium.launch({ executablePath: CHROMIUM, args: FLAGS });
  try {
    const m = await testServe(browser);
    console.log(`measured: pose rate ${m.rate.toFixed(1)} Hz, pose age ${m.age.mean.toFixed(2)} ms ` +
      `(p95 ${m.age.p95.toFixed(2)}), arrival interval ${m.interval.mean.toFixed(2)} ± ${m.interval.std.toFixed(2)} ms`);
    await testDesktop(browser);
    if (await simAvailable()) {
      await testSim(browser);
      await testContact(browser);
    } else console.log('skip: `unibidex sim --input vr --realtime --trace` is not available in this build');
  } catch (e) {
    check('end-to-end run', false, e.stack || String(e));
  } finally {
    await browser.close();
  }
  console.log(`${passed} passed, ${failed} failed`);
  process.exit(failed === 0 ? 0 : 1);
}

main();
