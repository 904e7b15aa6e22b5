// What the browser tests share (tests/webxr/*.mjs, tests/view/*.mjs): the binary and browser
// under test, Chromium's flags for WebGL on SwiftShader, checks that count their failures, and
// small waiting helpers.
import net from 'node:net';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const here = path.dirname(fileURLToPath(import.meta.url));
/** The repository's root. */
export const root = path.resolve(here, '..', '..');
/** The unibidex binary under test (env UNIBIDEX_BIN, default target/debug/unibidex). */
export const BIN = path.resolve(root, process.env.UNIBIDEX_BIN || 'target/debug/unibidex');
/** Debian's Chromium (env CHROMIUM). */
export const CHROMIUM = process.env.CHROMIUM || '/usr/bin/chromium';
/** Headless Chromium with WebGL drawn by SwiftShader (no GPU on these machines). */
export const SWIFTSHADER_FLAGS = ['--headless', '--no-sandbox', '--use-angle=swiftshader',
  '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist', '--disable-background-networking',
  '--disable-component-update', '--disable-sync', '--no-first-run'];

/** Named checks, printed as they are made; `failed` counts the ones that did not hold. */
export class Checks {
  constructor() {
    this.passed = 0;
    this.failed = 0;
  }

  check(name, ok, detail = '') {
    if (ok) this.passed++; else this.failed++;
    console.log(`${ok ? 'ok  ' : 'FAIL'} ${name}${detail ? ' — ' + detail : ''}`);
    return ok;
  }
}

export const sleep = (ms) => new Promise((r) => setTimeout(r, ms));

/** Polls `fn` every `everyMs` until it returns something truthy (returned), or throws after
 *  `timeoutMs`, naming `what`. */
export async function until(what, fn, timeoutMs = 10000, everyMs = 100) {
  const t0 = Date.now();
  while (Date.now() - t0 < timeoutMs) {
    const v = await fn();
    if (v) return v;
    await sleep(everyMs);
  }
  throw new Error(`timed out waiting for ${what}`);
}

/** A TCP port free on the loopback interface just now. */
export function freePort() {
  return new Promise((resolve, reject) => {
    const srv = net.createServer();
    srv.once('error', reject);
    srv.listen(0, '127.0.0.1', () => {
      const { port } = srv.address();
      srv.close(() => resolve(port));
    });
  });
}
