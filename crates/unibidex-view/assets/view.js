// The unibidex live view: draws the cell from /scene.json once, then poses it from the state
// stream on /ws. Read-only: the page sends nothing but its connection.
// On a recorded session (`unibidex view LOG.mcap`, where /timeline.json exists) the page shows a
// timeline and keeps the clock itself: it sends the session time it wants (seconds, as text) on
// /ws and draws the state the server answers, one request in flight at a time.
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.search);
const hz = Math.min(60, Math.max(1, Number(params.get('hz')) || 30));

const canvas = $('view');
// `?aa=0` turns multisampling off (cheaper on a software renderer).
const renderer = new THREE.WebGLRenderer({ canvas, antialias: params.get('aa') !== '0', preserveDrawingBuffer: true });
renderer.setPixelRatio(Math.min(window.devicePixelRatio || 1, 2));
const scene = new THREE.Scene();
const camera = new THREE.PerspectiveCamera(50, 1, 0.02, 50);
camera.up.set(0, 0, 1); // the cell's world frame: z up
const controls = new OrbitControls(camera, canvas);
controls.enableDamping = true;
controls.screenSpacePanning = true;

scene.add(new THREE.HemisphereLight(0xf4f6fa, 0x5a5e66, 1.6));
const sun = new THREE.DirectionalLight(0xffffff, 1.6);
sun.position.set(1.5, 1.0, 3.0);
scene.add(sun);

const api = {
  ready: false, fps: 0, updates: 0, updatesPerS: 0, frames: 0, lastTick: -1, state: null,
  bodies: [], error: null, ghost: { index: null, shown: false }, forces: [null, null],
};
window.unibidexView = api;

const rgb = (c) => new THREE.Color(c[0] / 255, c[1] / 255, c[2] / 255);

function geometry(m) {
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.Float32BufferAttribute(m.positions, 3));
  g.setIndex(m.indices);
  const flat = g.toNonIndexed(); // flat shading: one normal per face
  flat.computeVertexNormals();
  return flat;
}

const bodies = []; // { obj, kind, arm, material }
const chains = {}; // per arm, for followers without cell geometry: { segs, joints }
// Capsule segments between the chain's points: the base, joint origins 1-7, then the tool.
const CHAIN_SEGMENTS = [[0, 1], [1, 2], [2, 3], [3, 4], [4, 5], [5, 7], [7, 8]];
const yAxis = new THREE.Vector3(0, 1, 0);
function drawChain(c, chain) {
  const pts = c.base.concat(chain);
  const P = (i) => new THREE.Vector3(pts[3 * i], pts[3 * i + 1], pts[3 * i + 2]);
  c.joints.forEach((j, i) => { j.position.copy(P(i)); j.visible = true; });
  CHAIN_SEGMENTS.forEach(([a, b], k) => {
    const pa = P(a), pb = P(b);
    const dir = pb.clone().sub(pa);
    const len = dir.length();
    const seg = c.segs[k];
    seg.visible = len > 1e-6;
    if (!seg.visible) return;
    seg.position.copy(pa).add(pb).multiplyScalar(0.5);
    seg.quaternion.setFromUnitVectors(yAxis, dir.divideScalar(len));
    seg.scale.set(1, len, 1);
  });
}
const armMaterials = { left: [], right: [] };
const pose = (obj, a, k) => {
  if (a[k] == null || a[k + 6] == null) return;
  obj.position.set(a[k], a[k + 1], a[k + 2]);
  obj.quaternion.set(a[k + 3], a[k + 4], a[k + 5], a[k + 6]);
};

// Per arm: the measured tool frame, the target (a frame and a ghost sphere), the line between.
const markers = {};
for (const arm of ['left', 'right']) {
  const tool = new THREE.AxesHelper(0.06);
  const target = new THREE.Group();
  target.add(new THREE.AxesHelper(0.1));
  const ghost = new THREE.Mesh(
    new THREE.SphereGeometry(0.018, 16, 12),
    new THREE.MeshBasicMaterial({ color: 0x22c4ff, transparent: true, opacity: 0.45, depthWrite: false }),
  );
  target.add(ghost);
  const lineGeom = new THREE.BufferGeometry().setFromPoints([new THREE.Vector3(), new THREE.Vector3()]);
  const line = new THREE.Line(lineGeom, new THREE.LineBasicMaterial({ color: 0x22c4ff }));
  for (const o of [tool, target, line]) { o.visible = false; scene.add(o); }
  markers[arm] = { tool, target, ghost, line };
}

// Per arm: the nearest Q_ref pair's half as a ghost capsule chain (built with the scene), and
// the estimated external force at the tool as an arrow (hidden below FORCE_SHOWN_N).
const FORCE_SHOWN_N = 2.0;
const FORCE_M_PER_N = 0.012; // arrow length per newton, capped at FORCE_MAX_M
const FORCE_MAX_M = 0.35;
const ghosts = {};
const arrows = {};
for (const arm of ['left', 'right']) {
  const arrow = new THREE.ArrowHelper(new THREE.Vector3(0, 0, -1), new THREE.Vector3(), 0.1, 0xff8a00, 0.04, 0.025);
  arrow.visible = false;
  scene.add(arrow);
  arrows[arm] = arrow;
}
function capsuleChain(r, material, base) {
  const segs = CHAIN_SEGMENTS.map(() => {
    const c = new THREE.Mesh(new THREE.CylinderGeometry(r, r, 1, 20, 1, true), material);
    c.visible = false;
    scene.add(c);
    return c;
  });
  const joints = Array.from({ length: 9 }, () => {
    const j = new THREE.Mesh(new THREE.SphereGeometry(r, 20, 12), material);
    j.visible = false;
    scene.add(j);
    return j;
  });
  return { segs, joints, base };
}
function hideChain(c) {
  for (const o of c.segs.concat(c.joints)) o.visible = false;
}

let desc = null;
let lookAt = new THREE.Vector3(0.35, 0, 0.05);
function views() {
  const b = desc ? desc.bases : { left: [0, 0.3, 0], right: [0, -0.3, 0] };
  const cx = 0.5 * (b.left[0] + b.right[0]);
  const cy = 0.5 * (b.left[1] + b.right[1]);
  const cz = 0.5 * (b.left[2] + b.right[2]);
  return {
    // Behind the two bases, at a standing operator's eye height, looking over the arms to the table.
    operator: { eye: [cx - 1.05, cy, cz + 0.85], at: [cx + 0.45, cy, cz] },
    overview: { eye: [cx + 1.55, cy + 1.25, cz + 1.15], at: [cx + 0.35, cy, cz + 0.05] },
  };
}
function setView(name) {
  const v = views()[name];
  if (!v) return false;
  camera.position.set(...v.eye);
  lookAt = new THREE.Vector3(...v.at);
  controls.target.copy(lookAt);
  camera.lookAt(lookAt);
  controls.update();
  return true;
}
api.setView = setView;
$('operator').onclick = () => setView('operator');
$('overview').onclick = () => setView('overview');

function build(d) {
  desc = d;
  scene.background = rgb(d.background);
  if (d.title) $('title').textContent = `unibidex · ${d.title} · read-only`;
  for (const b of d.bodies) {
    const material = new THREE.MeshLambertMaterial({ color: rgb(b.mesh.color), flatShading: true });
    const obj = new THREE.Mesh(geometry(b.mesh), material);
    obj.visible = false; // until the first pose arrives
    scene.add(obj);
    bodies.push({ obj, kind: b.kind, arm: b.arm, label: b.label, material });
    if (b.arm && (b.kind === 'link' || b.kind === 'gripper')) armMaterials[b.arm].push(material);
  }
  for (const s of d.statics) {
    scene.add(new THREE.Mesh(geometry(s), new THREE.MeshLambertMaterial({ color: rgb(s.color), flatShading: true })));
  }
  if (d.bodies.length === 0) {
    // A follower without cell geometry (real arms, the kinematic cell): each arm is the robot
    // model's capsule chain at its measured joints (joint origins 1-7 and the tool), with the
    // link radius the inter-arm distance uses; a pedestal marks each base.
    const r = d.link_radius_m || 0.05;
    for (const arm of ['left', 'right']) {
      const m = new THREE.Mesh(new THREE.CylinderGeometry(0.09, 0.09, 0.04, 24), new THREE.MeshLambertMaterial({ color: 0x5a5e66 }));
      m.rotation.x = Math.PI / 2;
      m.position.set(d.bases[arm][0], d.bases[arm][1], d.bases[arm][2] - 0.02);
      scene.add(m);
      const material = new THREE.MeshLambertMaterial({ color: 0xd0d2d6, flatShading: true });
      armMaterials[arm].push(material);
      chains[arm] = capsuleChain(r, material, d.bases[arm].slice(0, 3));
    }
    const grid = new THREE.GridHelper(2, 20, 0x7a828c, 0xa4acb6);
    grid.rotation.x = Math.PI / 2; // in the bases' plane (z up)
    grid.position.set(0.4, 0.5 * (d.bases.left[1] + d.bases.right[1]), d.bases.left[2]);
    scene.add(grid);
    $('status').textContent = 'no cell geometry for this follower: arms drawn as the model\'s link capsules';
  }
  if (d.qref && d.qref.length) {
    // Translucent, drawn after the arms, never hiding them.
    const material = new THREE.MeshBasicMaterial({ color: 0x9b6bff, transparent: true, opacity: 0.22, depthWrite: false });
    for (const arm of ['left', 'right']) ghosts[arm] = capsuleChain(0.8 * (d.link_radius_m || 0.05), material, d.bases[arm].slice(0, 3));
  }
  api.bodies = d.bodies.map((b) => b.label);
  setView('overview');
}

function badge(text, cls) { return `<span class="badge ${cls}">${text}</span>`; }
const mm = (m) => (m == null ? '–' : `${(m * 1000).toFixed(1)} mm`);
const deg = (r) => (r == null ? '–' : `${(r * 180 / Math.PI).toFixed(2)}°`);

const warnColor = new THREE.Color(0xff2a1a);
function apply(s) {
  api.state = s;
  api.lastTick = s.tick;
  const p = s.poses;
  for (let i = 0; i < bodies.length && 7 * i + 6 < p.length; i++) {
    pose(bodies[i].obj, p, 7 * i);
    bodies[i].obj.visible = true;
  }
  if (s.chain) {
    ['left', 'right'].forEach((arm, i) => { if (chains[arm]) drawChain(chains[arm], s.chain[i]); });
  }
  ['left', 'right'].forEach((arm, i) => {
    const a = s.arms[i];
    const m = markers[arm];
    // A tick with a follower offline has no tool or target pose (null): hide the markers.
    const known = [a.tool, a.target].every((v) => v && v.every((x) => x != null));
    if (known) {
      pose(m.tool, a.tool, 0);
      pose(m.target, a.target, 0);
      m.line.geometry.setFromPoints([m.tool.position, m.target.position]);
    }
    m.tool.visible = known;
    m.target.visible = known;
    m.line.visible = known;
    const bad = Math.min(1, (a.err_m || 0) / 0.02);
    const c = new THREE.Color(0x22c4ff).lerp(new THREE.Color(0xff3020), bad);
    m.line.material.color.copy(c);
    m.ghost.material.color.copy(c);
    m.ghost.material.opacity = a.engaged ? 0.5 : 0.18;
    $(`err-${arm}`).textContent = a.engaged ? `${mm(a.err_m)} · ${deg(a.err_rad)}` : 'not engaged';
    $(`grip-${arm}`).textContent = a.gripper == null ? '–' : `${((1 - a.gripper) * 100).toFixed(0)} % open`;
  });
  // The nearest Q_ref pair as ghost arms, and how far the null-space term pulls each arm.
  const ghost = s.qref != null && desc && desc.qref ? desc.qref[s.qref] : null;
  ['left', 'right'].forEach((arm) => {
    if (!ghosts[arm]) return;
    if (ghost) drawChain(ghosts[arm], ghost.chain[arm].flat()); else hideChain(ghosts[arm]);
  });
  api.ghost = { index: s.qref, shown: !!(ghost && ghosts.left) };
  const rad = (r) => (r == null ? '–' : `${r.toFixed(2)} rad`);
  $('qref').textContent = ghost
    ? `#${s.qref} ${ghost.name} · pull L ${rad(s.arms[0].pull)} · R ${rad(s.arms[1].pull)}`
    : s.qref != null ? `#${s.qref}` : '–';
  // The estimated external force at each tool.
  const forces = ['left', 'right'].map((arm, i) => {
    const a = s.arms[i];
    const f = a.force;
    const arrow = arrows[arm];
    const known = f && f.every((x) => x != null) && a.tool && a.tool.every((x) => x != null);
    const n = known ? Math.hypot(f[0], f[1], f[2]) : null;
    arrow.visible = n != null && n >= FORCE_SHOWN_N;
    if (arrow.visible) {
      const dir = new THREE.Vector3(f[0], f[1], f[2]).divideScalar(n);
      const len = Math.min(FORCE_MAX_M, FORCE_M_PER_N * n);
      // The arrow ends at the tool, pointing the way the force pushes it.
      arrow.position.set(a.tool[0], a.tool[1], a.tool[2]).addScaledVector(dir, -len);
      arrow.setDirection(dir);
      arrow.setLength(len, Math.min(0.04, 0.3 * len), Math.min(0.025, 0.2 * len));
    }
    return n;
  });
  api.forces = forces;
  const newton = (n) => (n == null ? '–' : `${n.toFixed(1)} N`);
  $('force').textContent = `L ${newton(forces[0])} · R ${newton(forces[1])}`;
  // Inter-arm distance: orange below the slow-down distance, red at the stop distance.
  const d = s.inter_arm_m;
  const slow = desc ? desc.inter_arm_slow_m : 0.1;
  const stop = desc ? desc.inter_arm_stop_m : 0.02;
  const k = d == null ? 0 : Math.min(1, Math.max(0, (slow - d) / Math.max(1e-6, slow - stop)));
  const cls = d == null ? '' : d <= stop * 1.25 ? 'bad' : d < slow ? 'warn' : 'on';
  $('dist').innerHTML = d == null ? '–' : badge(`${(d * 1000).toFixed(0)} mm`, cls) + `<span class="k">stop ${(stop * 1000).toFixed(0)} mm</span>`;
  for (const arm of ['left', 'right']) {
    for (const mat of armMaterials[arm]) mat.emissive.copy(warnColor).multiplyScalar(0.85 * k);
  }
  const hits = s.arms.some((a) => a.hits.some((h) => h > 0));
  $('badges').innerHTML =
    badge('L ' + (s.arms[0].engaged ? 'engaged' : 'idle'), s.arms[0].engaged ? 'on' : '') +
    badge('R ' + (s.arms[1].engaged ? 'engaged' : 'idle'), s.arms[1].engaged ? 'on' : '') +
    (s.watchdog ? badge('WATCHDOG', 'bad') : badge(`watchdog ok · ${s.trips} trips`, s.trips ? 'warn' : '')) +
    (s.recording ? badge('REC', 'bad') : '') +
    (hits ? badge('limit', 'warn') : '');
  $('clock').textContent = `t ${s.t == null ? '–' : s.t.toFixed(2)} s · tick ${s.tick} · ${s.viewers} viewer${s.viewers === 1 ? '' : 's'}${s.ended ? ' · ended' : ''}`;
}

let pending = null;
function connect() {
  const ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws?hz=${hz}`);
  ws.onopen = () => { $('status').textContent = `live · ${hz} Hz updates`; };
  ws.onmessage = (ev) => {
    try { pending = JSON.parse(ev.data); api.updates++; } catch (e) { api.error = String(e); }
  };
  ws.onclose = () => {
    const ended = api.state && api.state.ended;
    $('status').textContent = ended ? 'the session has ended' : 'disconnected: retrying…';
    if (!ended) setTimeout(connect, 1000);
  };
}

function resize() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.floor(w * renderer.getPixelRatio()) || canvas.height !== Math.floor(h * renderer.getPixelRatio())) {
    renderer.setSize(w, h, false);
    camera.aspect = w / Math.max(1, h);
    camera.updateProjectionMatrix();
  }
}

let windowStart = performance.now(), windowFrames = 0, windowUpdates = 0;
function frame(now) {
  requestAnimationFrame(frame);
  resize();
  tickPlayback(now);
  if (pending) { apply(pending); pending = null; }
  controls.update();
  renderer.render(scene, camera);
  api.frames++;
  windowFrames++;
  if (now - windowStart >= 1000) {
    api.fps = (1000 * windowFrames) / (now - windowStart);
    api.updatesPerS = (1000 * (api.updates - windowUpdates)) / (now - windowStart);
    windowUpdates = api.updates;
    windowFrames = 0;
    windowStart = now;
    $('fps').textContent = `${api.fps.toFixed(0)} fps · ${api.updatesPerS.toFixed(0)} updates/s`;
  }
}

// For tests and tools: where a body is on the screen (CSS pixels), and the canvas's pixels.
api.bodyScreen = (label) => {
  // A cell body by its label, or a point of a capsule chain: `left chain 6`.
  const c = /^(left|right) chain (\d)$/.exec(label); // 0: the base, 1-7: joints, 8: the tool
  const b = c ? (chains[c[1]] && { obj: chains[c[1]].joints[Number(c[2])] }) : bodies.find((x) => x.label === label);
  if (!b || !b.obj) return null;
  const v = new THREE.Vector3().setFromMatrixPosition(b.obj.matrixWorld).project(camera);
  return { x: (v.x + 1) * 0.5 * canvas.clientWidth, y: (1 - v.y) * 0.5 * canvas.clientHeight, visible: b.obj.visible };
};
api.readPixels = (x, y, w, h) => {
  // (x, y): top-left corner in CSS pixels.
  const gl = renderer.getContext();
  const r = renderer.getPixelRatio();
  const px = Math.round(x * r), py = Math.round(canvas.height - (y + h) * r);
  const pw = Math.round(w * r), ph = Math.round(h * r);
  const out = new Uint8Array(pw * ph * 4);
  gl.readPixels(px, py, pw, ph, gl.RGBA, gl.UNSIGNED_BYTE, out);
  return Array.from(out);
};

// The timeline of a recorded session: the clock is the page's; the server answers times.
const play = {
  timeline: null, t: 0, playing: false, speed: 1, ws: null, inFlight: false, sent: null, lastNow: null, answers: 0,
  stamp: 0, // the page time (ms) the clock was last advanced at
};
api.playback = null;
const fmt = (t) => {
  const m = Math.floor(t / 60), s = t - 60 * m;
  return `${m}:${s.toFixed(2).padStart(5, '0')}`;
};
function showTime() {
  const tl = play.timeline;
  $('time').textContent = `${fmt(play.t - tl.start_s)} / ${fmt(tl.end_s - tl.start_s)} · ${play.speed}×`;
  $('scrub').value = String(play.t);
  $('play').textContent = play.playing ? 'pause' : 'play';
}
function seek(t) {
  const tl = play.timeline;
  play.t = Math.min(tl.end_s, Math.max(tl.start_s, Number(t) || 0));
  showTime();
}
function setPlaying(on) {
  if (on && play.t >= play.timeline.end_s) play.t = play.timeline.start_s; // play again from the start
  play.playing = on;
  play.lastNow = performance.now(); // the clock runs from the click, not from the next frame
  showTime();
}
function setSpeed(x) {
  play.speed = Math.min(4, Math.max(0.25, Number(x) || 1));
  $('speed').value = String(play.speed);
  showTime();
}
// Called once per animation frame: advance the clock, ask for the state at it.
function tickPlayback(now) {
  if (!play.timeline) return;
  if (play.playing) {
    if (play.lastNow != null) {
      play.t += (Math.max(0, now - play.lastNow) / 1000) * play.speed;
      play.stamp = now;
      if (play.t >= play.timeline.end_s) { play.t = play.timeline.end_s; play.playing = false; }
      showTime();
    }
    play.lastNow = now;
  }
  if (play.ws && play.ws.readyState === WebSocket.OPEN && !play.inFlight && play.sent !== play.t) {
    play.inFlight = true;
    play.sent = play.t;
    play.ws.send(String(play.t));
  }
}
function connectPlayback() {
  const ws = new WebSocket(`${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}/ws`);
  play.ws = ws;
  play.inFlight = true; // the server sends the first frame unasked
  play.sent = null;
  ws.onopen = () => { $('status').textContent = `recording ${play.timeline.source} · ${play.timeline.note}`; };
  ws.onmessage = (ev) => {
    try { pending = JSON.parse(ev.data); api.updates++; play.answers++; } catch (e) { api.error = String(e); }
    play.inFlight = false;
  };
  ws.onclose = () => {
    play.ws = null;
    $('status').textContent = 'disconnected from the recording\'s server: retrying…';
    setTimeout(connectPlayback, 1000);
  };
}
function startPlayback(tl) {
  play.timeline = tl;
  play.t = tl.start_s;
  const scrub = $('scrub');
  scrub.min = String(tl.start_s);
  scrub.max = String(tl.end_s);
  scrub.step = 'any';
  scrub.oninput = () => seek(scrub.value);
  $('play').onclick = () => setPlaying(!play.playing);
  $('speed').onchange = () => setSpeed($('speed').value);
  const span = Math.max(1e-9, tl.end_s - tl.start_s);
  const eps = $('episodes');
  for (const e of tl.episodes) {
    const d = document.createElement('div');
    d.className = `ep ${e.outcome}`;
    d.style.left = `${(100 * (e.start_s - tl.start_s)) / span}%`;
    d.style.width = `${Math.max(0.3, (100 * (e.end_s - e.start_s)) / span)}%`;
    d.title = `${e.task || 'episode'} (${e.outcome}) ${fmt(e.start_s - tl.start_s)}–${fmt(e.end_s - tl.start_s)}`;
    eps.appendChild(d);
  }
  // Keys: space plays or pauses, ←/→ step one frame, with Shift one second.
  const frameS = tl.frames > 1 ? span / (tl.frames - 1) : 0.1;
  window.addEventListener('keydown', (ev) => {
    if (ev.target && ev.target.tagName === 'SELECT') return;
    if (ev.key === ' ') { setPlaying(!play.playing); ev.preventDefault(); }
    else if (ev.key === 'ArrowLeft' || ev.key === 'ArrowRight') {
      const step = (ev.shiftKey ? 1 : frameS) * (ev.key === 'ArrowLeft' ? -1 : 1);
      play.playing = false;
      seek(play.t + step);
      ev.preventDefault();
    }
  });
  $('timeline').classList.add('shown');
  if (desc && desc.title) $('title').textContent = `unibidex · ${desc.title} · read-only`;
  document.title = 'unibidex · recording';
  api.playback = {
    timeline: tl, seek, play: () => setPlaying(true), pause: () => setPlaying(false), setSpeed,
    get t() { return play.t; }, get playing() { return play.playing; }, get speed() { return play.speed; },
    get answers() { return play.answers; }, get stamp() { return play.stamp; }, get settled() { return !play.inFlight && play.sent === play.t; },
  };
  showTime();
  connectPlayback();
}


// Camera thumbnails: /cameras.json lists the cameras, /camera/<name>.jpg serves each one's
// newest frame (on a recording, the frame at the timeline's time, `?t=`). One request in flight
// per camera, at most 10 a second (the server's `max_hz`) and no more often than the page draws,
// with the frame's ETag so an unchanged
// frame costs a 304: a slow link gets fewer frames, never a queue.
const cams = new Map(); // name -> { img, cap, etag, seq, age, ageAt, updates, url, loop }
api.cameras = {};
let camHz = 10;
function camAge(c) {
  if (c.age == null) return null;
  // Live: the frame keeps ageing between answers; a recording's frame age is at the timeline's time.
  return play.timeline ? c.age : c.age + (performance.now() - c.ageAt) / 1000;
}
function showCamAge(name, c) {
  const a = camAge(c);
  c.ageEl.textContent = a == null ? 'no frame yet' : a < 1 ? `${(a * 1000).toFixed(0)} ms` : `${a.toFixed(1)} s`;
  c.ageEl.classList.toggle('stale', a != null && a > 1);
  // age_s: as shown (growing between answers); served_age_s: the frame's age when it was served.
  api.cameras[name] = { seq: c.seq, age_s: a, served_age_s: c.age, updates: c.updates, width: c.img.naturalWidth, height: c.img.naturalHeight };
}
async function pollCamera(name, c) {
  for (;;) {
    const t0 = performance.now();
    const q = play.timeline ? `?t=${play.t}` : '';
    try {
      const r = await fetch(`/camera/${encodeURIComponent(name)}.jpg${q}`, { cache: 'no-store', headers: c.etag ? { 'If-None-Match': c.etag } : {} });
      const age = Number(r.headers.get('X-Frame-Age-S'));
      if (r.status === 200) {
        const url = URL.createObjectURL(await r.blob());
        c.img.src = url;
        await c.img.decode().catch(() => {});
        if (c.url) URL.revokeObjectURL(c.url);
        c.url = url;
        c.etag = r.headers.get('ETag');
        c.seq = Number(r.headers.get('X-Frame-Seq'));
        c.updates++;
      }
      if (r.status === 200 || r.status === 304) { c.age = Number.isFinite(age) ? age : null; c.ageAt = performance.now(); }
    } catch (e) { /* the server is gone or restarting: try again */ }
    showCamAge(name, c);
    if (api.state && api.state.ended && !play.timeline) return;
    // No more often than the page draws (a page on a slow machine asks less), and at most camHz.
    const every = Math.max(1000 / camHz, api.fps > 0 ? 1000 / api.fps : 0);
    await new Promise((res) => setTimeout(res, Math.max(0, every - (performance.now() - t0))));
  }
}
async function refreshCameras() {
  try {
    const l = await fetch('/cameras.json', { cache: 'no-store' }).then((r) => (r.ok ? r.json() : null));
    if (l) {
      camHz = Math.min(10, Math.max(1, Number(l.max_hz) || 10));
      for (const cam of l.cameras) {
        if (cams.has(cam.name)) continue;
        const fig = document.createElement('figure');
        const img = document.createElement('img');
        img.alt = cam.name;
        img.dataset.camera = cam.name;
        const cap = document.createElement('figcaption');
        const nameEl = document.createElement('span');
        nameEl.textContent = cam.name;
        const ageEl = document.createElement('span');
        ageEl.textContent = 'no frame yet';
        cap.append(nameEl, ageEl);
        fig.append(img, cap);
        $('cams').appendChild(fig);
        const c = { img, ageEl, etag: null, seq: null, age: null, ageAt: 0, updates: 0, url: null };
        cams.set(cam.name, c);
        showCamAge(cam.name, c);
        pollCamera(cam.name, c);
      }
    }
  } catch (e) { /* retried below */ }
  // Cameras may start after the page: look again now and then.
  if (!(api.state && api.state.ended)) setTimeout(refreshCameras, 2000);
}
// The session's latency (live only): /status.json once a second, into the HUD.
api.status = null;
async function pollStatus() {
  if (play.timeline) return;
  try {
    const st = await fetch('/status.json', { cache: 'no-store' }).then((r) => (r.ok ? r.json() : null));
    if (st) {
      api.status = st;
      const us = (ns) => (ns == null ? '–' : ns >= 1e6 ? `${(ns / 1e6).toFixed(1)} ms` : `${(ns / 1e3).toFixed(1)} µs`);
      const l = st.latency_ns, late = st.tick_lateness_ns;
      $('latency').textContent = `step ${us(l.step.p99)} · age ${us(l.sample_age.count ? l.sample_age.p99 : null)}` +
        (late.ticks ? ` · late ${us(late.p99)}` : '') + (st.limiter && (st.limiter.arms.left.held + st.limiter.arms.right.held) ? ` · held ${st.limiter.arms.left.held + st.limiter.arms.right.held}` : '');
      if (st.ended) return;
    }
  } catch (e) { /* retried */ }
  setTimeout(pollStatus, 1000);
}

// For tests and tools: a camera thumbnail's pixels, drawn at w×h (RGBA bytes), or null.
api.cameraPixels = (name, w = 160, h = 120) => {
  const c = cams.get(name);
  if (!c || !c.img.naturalWidth) return null;
  const cv = document.createElement('canvas');
  cv.width = w; cv.height = h;
  const g = cv.getContext('2d');
  g.drawImage(c.img, 0, 0, w, h);
  return Array.from(g.getImageData(0, 0, w, h).data);
};
setInterval(() => { for (const [name, c] of cams) showCamAge(name, c); }, 250);

fetch('/scene.json')
  .then((r) => { if (!r.ok) throw new Error(`scene: HTTP ${r.status}`); return r.json(); })
  .then(async (d) => {
    build(d);
    api.renderer = renderer.getContext() instanceof WebGL2RenderingContext ? 'webgl2' : 'webgl';
    // A live server has no timeline (404): the page is the live view, unchanged.
    const tl = await fetch('/timeline.json').then((r) => (r.ok ? r.json() : null)).catch(() => null);
    api.ready = true;
    if (tl) startPlayback(tl); else connect();
    refreshCameras();
    pollStatus();
    requestAnimationFrame(frame);
  })
  .catch((e) => { api.error = String(e); $('status').textContent = `cannot load the scene: ${e}`; });
