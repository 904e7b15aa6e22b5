// unibidex WebXR page: pairs with the server, streams both controllers' grip poses every XR
// frame (binary format documented in the unibidex-webxr crate, module `protocol`), plays
// vibrations, shows a status display in the headset, and offers desktop virtual controllers.
'use strict';

const FRAME_LEN = 112;
const HANDS = ['left', 'right'];
const params = new URLSearchParams(location.search);
const urlToken = params.get('token');
const SESSION_KEY = 'unibidex-session';

const state = {
  ws: null,
  paired: false,
  refused: null,
  triedToken: false,
  backoff: 500,
  seq: 0,
  mode: 'none',
  controls: '',
  status: { engaged: [false, false], recording: false, quality: 'poor', rate_hz: 0, age_ms: null },
  xr: null,
  refSpace: null,
  hud: null,
  xrMode: null,
  hudDirty: true,
  desktop: null,
  skipped: 0,
  lastBuzz: { left: null, right: null },
  cell: null,
  cellAvailable: false,
};
let sessionKey = sessionStorage.getItem(SESSION_KEY);
const frameBuf = new ArrayBuffer(FRAME_LEN);
const frameView = new DataView(frameBuf);

const $ = (id) => document.getElementById(id);

// ---------------------------------------------------------------- connection

function wsUrl() {
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  let q = '';
  if (sessionKey) q = 'session=' + encodeURIComponent(sessionKey);
  else if (urlToken) { q = 'token=' + encodeURIComponent(urlToken); state.triedToken = true; }
  return proto + '//' + location.host + '/ws?' + q;
}

function send(obj) {
  if (state.ws && state.ws.readyState === WebSocket.OPEN) state.ws.send(JSON.stringify(obj));
}

function connect() {
  let ws;
  try {
    ws = new WebSocket(wsUrl());
  } catch (e) {
    scheduleReconnect();
    return;
  }
  ws.binaryType = 'arraybuffer';
  state.ws = ws;
  ws.onopen = () => send({ t: 'hello', mode: state.mode, ua: navigator.userAgent });
  ws.onmessage = (ev) => {
    if (typeof ev.data !== 'string') return;
    let m;
    try { m = JSON.parse(ev.data); } catch (e) { return; }
    onMessage(m);
  };
  ws.onclose = () => {
    if (state.ws === ws) state.ws = null;
    state.paired = false;
    render();
    if (!state.refused) scheduleReconnect();
  };
  ws.onerror = () => {};
}

function scheduleReconnect() {
  const delay = state.backoff * (0.75 + Math.random() * 0.5);
  state.backoff = Math.min(state.backoff * 2, 8000);
  setTimeout(connect, delay);
}

function onMessage(m) {
  switch (m.t) {
    case 'welcome':
      sessionKey = m.session;
      sessionStorage.setItem(SESSION_KEY, sessionKey);
      // Drop the one-time token from the address bar: it is used up.
      if (urlToken) history.replaceState(null, '', location.pathname);
      state.paired = true;
      state.refused = null;
      state.backoff = 500;
      state.seq = 0;
      state.controls = m.controls || '';
      break;
    case 'refused':
      if (m.code === 'token' && sessionKey && urlToken && !state.triedToken) {
        // Our session key is no longer valid (server restarted): pair again with the URL token.
        sessionKey = null;
        sessionStorage.removeItem(SESSION_KEY);
        break;
      }
      state.refused = m;
      if (m.code === 'taken_over') { sessionKey = null; sessionStorage.removeItem(SESSION_KEY); }
      break;
    case 'ping':
      send({ t: 'pong', s: m.s, c: performance.now() });
      return;
    case 'buzz':
      playBuzz(m);
      return;
    case 'status':
      state.status = m;
      break;
    default:
      return;
  }
  state.hudDirty = true;
  render();
}

// ---------------------------------------------------------------- haptics

function inputSource(hand) {
  if (!state.xr) return null;
  for (const s of state.xr.inputSources) if (s.handedness === hand) return s;
  return null;
}

function playBuzz(m) {
  let ok = false;
  const src = inputSource(m.hand);
  const gp = src && src.gamepad;
  const intensity = Math.max(0, Math.min(1, Number(m.intensity) || 0));
  const ms = Math.max(0, Number(m.ms) || 0);
  if (gp) {
    const act = gp.hapticActuators && gp.hapticActuators[0];
    try {
      if (act && typeof act.pulse === 'function') {
        const p = act.pulse(intensity, ms);
        if (p && p.catch) p.catch(() => {});
        ok = true;
      } else if (gp.vibrationActuator && typeof gp.vibrationActuator.playEffect === 'function') {
        const p = gp.vibrationActuator.playEffect('dual-rumble',
          { duration: ms, strongMagnitude: intensity, weakMagnitude: intensity });
        if (p && p.catch) p.catch(() => {});
        ok = true;
      }
    } catch (e) {
      ok = false;
    }
  }
  if (!gp && state.desktop) state.desktop.flash[m.hand] = performance.now() + ms;
  state.lastBuzz[m.hand] = { intensity, ms, ok };
  send({ t: 'haptic_ack', hand: m.hand, id: m.id, ok });
}

// ---------------------------------------------------------------- frames

function writeHand(off, present, tracked, emulated, pos, quat, buttons, trigger, squeeze, sx, sy) {
  const v = frameView;
  v.setUint8(off, (present ? 1 : 0) | (present && tracked ? 2 : 0) | (emulated ? 4 : 0));
  v.setUint8(off + 1, 0);
  v.setUint16(off + 2, buttons, true);
  for (let i = 0; i < 3; i++) v.setFloat32(off + 4 + 4 * i, tracked ? pos[i] : 0, true);
  for (let i = 0; i < 4; i++) v.setFloat32(off + 16 + 4 * i, tracked ? quat[i] : 0, true);
  v.setFloat32(off + 32, trigger, true);
  v.setFloat32(off + 36, squeeze, true);
  v.setFloat32(off + 40, sx, true);
  v.setFloat32(off + 44, sy, true);
}

function sendFrame(t, desktop) {
  const ws = state.ws;
  if (!state.paired || !ws || ws.readyState !== WebSocket.OPEN) return;
  // Never queue poses behind a slow link: a late pose is worse than a missing one.
  if (ws.bufferedAmount > 8 * FRAME_LEN) { state.skipped++; return; }
  state.seq = (state.seq + 1) >>> 0;
  frameView.setUint8(0, 1);
  frameView.setUint8(1, 1);
  frameView.setUint16(2, desktop ? 1 : 0, true);
  frameView.setUint32(4, state.seq, true);
  frameView.setFloat64(8, t, true);
  ws.send(frameBuf);
}

function gamepadBits(gp) {
  let bits = 0;
  if (!gp) return bits;
  for (let i = 0; i < Math.min(16, gp.buttons.length); i++) {
    if (gp.buttons[i] && gp.buttons[i].pressed) bits |= 1 << i;
  }
  return bits;
}

function analog(gp, i) {
  const b = gp && gp.buttons[i];
  return b ? b.value : 0;
}

function axis(gp, i) {
  return gp && gp.axes.length > i ? gp.axes[i] : 0;
}

function onXRFrame(t, frame) {
  const session = frame.session;
  session.requestAnimationFrame(onXRFrame);
  const viewer = frame.getViewerPose(state.refSpace);
  const pending = { left: null, right: null };
  for (const src of session.inputSources) {
    if (src.handedness === 'left' || src.handedness === 'right') pending[src.handedness] = src;
  }
  HANDS.forEach((hand, k) => {
    const src = pending[hand];
    const off = 16 + 48 * k;
    if (!src) { writeHand(off, false, false, false, null, null, 0, 0, 0, 0, 0); return; }
    const pose = src.gripSpace ? frame.getPose(src.gripSpace, state.refSpace) : null;
    // `emulatedPosition` (IMU-only dead reckoning after optical tracking was lost) is sent as
    // its own flag; the server decides whether it counts as a dropout.
    const tracked = !!pose;
    const emulated = !!pose && pose.emulatedPosition;
    const gp = src.gamepad;
    const p = pose && pose.transform.position;
    const o = pose && pose.transform.orientation;
    writeHand(off, true, tracked, emulated, p ? [p.x, p.y, p.z] : null, o ? [o.x, o.y, o.z, o.w] : null,
      gamepadBits(gp), analog(gp, 0), analog(gp, 1), axis(gp, 2), axis(gp, 3));
  });
  sendFrame(t, false);
  drawXR(frame, viewer);
}

// ---------------------------------------------------------------- immersive session

async function pickMode() {
  if (!navigator.xr) return null;
  // With a simulated cell to show, an opaque world; else passthrough where the headset has it.
  const modes = state.cellAvailable ? ['immersive-vr', 'immersive-ar'] : ['immersive-ar', 'immersive-vr'];
  for (const mode of modes) {
    try {
      if (await navigator.xr.isSessionSupported(mode)) return mode;
    } catch (e) { /* not supported */ }
  }
  return null;
}

async function enterXR() {
  const mode = await pickMode();
  if (!mode) { startDesktop(); return; }
  let session;
  try {
    session = await navigator.xr.requestSession(mode, { requiredFeatures: ['local-floor'] });
  } catch (e) {
    if (mode === 'immersive-ar') {
      session = await navigator.xr.requestSession('immersive-vr', { requiredFeatures: ['local-floor'] });
    } else {
      throw e;
    }
  }
  const canvas = document.createElement('canvas');
  const gl = canvas.getContext('webgl', { xrCompatible: true, alpha: true, antialias: false });
  if (gl.makeXRCompatible) await gl.makeXRCompatible();
  session.updateRenderState({ baseLayer: new XRWebGLLayer(session, gl) });
  state.refSpace = await session.requestReferenceSpace('local-floor');
  if (session.supportedFrameRates && session.updateTargetFrameRate) {
    const best = Math.max(...session.supportedFrameRates);
    if (best > 0) session.updateTargetFrameRate(Math.min(best, 120)).catch(() => {});
  }
  state.xr = session;
  state.mode = session.environmentBlendMode && session.environmentBlendMode !== 'opaque'
    ? 'immersive-ar' : mode;
  state.hud = makeHud(gl);
  state.cell = params.get('cell') !== '0' && typeof makeCell === 'function' ? makeCell(gl) : null;
  state.hudDirty = true;
  send({ t: 'mode', mode: state.mode });
  session.addEventListener('end', () => {
    state.xr = null;
    state.hud = null;
    if (state.cell) { cellStop(state.cell); state.cell = null; }
    state.mode = 'none';
    send({ t: 'mode', mode: 'none' });
    render();
  });
  session.requestAnimationFrame(onXRFrame);
  render();
}

// ---------------------------------------------------------------- headset status display

function makeHud(gl) {
  const vs = 'attribute vec2 a; uniform mat4 P; uniform mat4 M; varying vec2 uv;' +
    'void main(){ uv = vec2(a.x*0.5+0.5, 0.5-a.y*0.5); gl_Position = P*M*vec4(a,0.0,1.0); }';
  const fs = 'precision mediump float; uniform sampler2D tex; varying vec2 uv;' +
    'void main(){ gl_FragColor = texture2D(tex, uv); }';
  const compile = (type, src) => {
    const s = gl.createShader(type);
    gl.shaderSource(s, src);
    gl.compileShader(s);
    return s;
  };
  const prog = gl.createProgram();
  gl.attachShader(prog, compile(gl.VERTEX_SHADER, vs));
  gl.attachShader(prog, compile(gl.FRAGMENT_SHADER, fs));
  gl.linkProgram(prog);
  const buf = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, buf);
  gl.bufferData(gl.ARRAY_BUFFER, new Float32Array([-1, -1, 1, -1, -1, 1, 1, 1]), gl.STATIC_DRAW);
  const tex = gl.createTexture();
  const text = document.createElement('canvas');
  text.width = 512;
  text.height = 192;
  return {
    gl, prog, buf, tex, text,
    a: gl.getAttribLocation(prog, 'a'),
    P: gl.getUniformLocation(prog, 'P'),
    M: gl.getUniformLocation(prog, 'M'),
    model: new Float32Array(16),
    mv: new Float32Array(16),
  };
}

function hudLines() {
  const s = state.status;
  if (state.refused) return ['NOT CONNECTED', state.refused.reason.slice(0, 40), ''];
  if (!state.paired) return ['connecting…', '', ''];
  const e = s.engaged || [false, false];
  const age = s.age_ms == null ? '–' : s.age_ms.toFixed(0) + ' ms';
  return [
    'L ' + (e[0] ? 'ENGAGED' : 'free') + '   R ' + (e[1] ? 'ENGAGED' : 'free'),
    s.recording ? '● REC' : 'not recording',
    'link ' + s.quality + '  ' + (s.rate_hz || 0).toFixed(0) + ' Hz  ' + age,
  ];
}

function updateHudTexture(h) {
  const c = h.text.getContext('2d');
  c.clearRect(0, 0, h.text.width, h.text.height);
  c.fillStyle = 'rgba(10,12,16,0.75)';
  c.fillRect(0, 0, h.text.width, h.text.height);
  c.font = '34px sans-serif';
  const lines = hudLines();
  const colors = ['#e8e8e8', state.status.recording ? '#ff5555' : '#aaaaaa',
    { good: '#4ade80', fair: '#facc15', poor: '#f87171' }[state.status.quality] || '#e8e8e8'];
  lines.forEach((l, i) => { c.fillStyle = colors[i]; c.fillText(l, 20, 50 + 56 * i); });
  const gl = h.gl;
  gl.bindTexture(gl.TEXTURE_2D, h.tex);
  gl.texImage2D(gl.TEXTURE_2D, 0, gl.RGBA, gl.RGBA, gl.UNSIGNED_BYTE, h.text);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_MIN_FILTER, gl.LINEAR);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_S, gl.CLAMP_TO_EDGE);
  gl.texParameteri(gl.TEXTURE_2D, gl.TEXTURE_WRAP_T, gl.CLAMP_TO_EDGE);
}

function mul(out, a, b) {
  // Column-major 4x4: out = a * b.
  for (let c = 0; c < 4; c++) {
    for (let r = 0; r < 4; r++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      out[c * 4 + r] = s;
    }
  }
  return out;
}

function drawXR(frame, pose) {
  const session = frame.session;
  const layer = session.renderState.baseLayer;
  const h = state.hud;
  if (!layer || !h) return;
  const gl = h.gl;
  gl.bindFramebuffer(gl.FRAMEBUFFER, layer.framebuffer);
  const ar = state.mode === 'immersive-ar';
  gl.clearColor(0.08, 0.09, 0.11, ar ? 0 : 1);
  gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  if (!pose) return;
  if (state.cell) drawCell(state.cell, layer, pose);
  if (state.hudDirty) { updateHudTexture(h); state.hudDirty = false; }
  // Head-locked panel 1 m ahead, 0.3 m below eye level, 0.5 × 0.1875 m.
  const local = new Float32Array([0.25, 0, 0, 0, 0, 0.09375, 0, 0, 0, 0, 1, 0, 0, -0.3, -1, 1]);
  mul(h.model, pose.transform.matrix, local);
  gl.useProgram(h.prog);
  gl.enable(gl.BLEND);
  gl.blendFunc(gl.SRC_ALPHA, gl.ONE_MINUS_SRC_ALPHA);
  gl.bindBuffer(gl.ARRAY_BUFFER, h.buf);
  gl.enableVertexAttribArray(h.a);
  gl.vertexAttribPointer(h.a, 2, gl.FLOAT, false, 0, 0);
  gl.bindTexture(gl.TEXTURE_2D, h.tex);
  for (const view of pose.views) {
    const vp = layer.getViewport(view);
    gl.viewport(vp.x, vp.y, vp.width, vp.height);
    mul(h.mv, view.transform.inverse.matrix, h.model);
    gl.uniformMatrix4fv(h.P, false, view.projectionMatrix);
    gl.uniformMatrix4fv(h.M, false, h.mv);
    gl.drawArrays(gl.TRIANGLE_STRIP, 0, 4);
  }
}

// ---------------------------------------------------------------- desktop fallback

function startDesktop() {
  if (state.desktop) return;
  $('desk').style.display = 'block';
  const canvas = $('deskcanvas');
  const d = {
    canvas,
    sel: 1,
    hands: [
      { pos: [-0.25, 1.0, -0.4], squeeze: false, trigger: false },
      { pos: [0.25, 1.0, -0.4], squeeze: false, trigger: false },
    ],
    keys: {},
    drag: null,
    flash: { left: 0, right: 0 },
  };
  state.desktop = d;
  state.mode = 'desktop';
  send({ t: 'mode', mode: 'desktop' });
  const toCanvas = (p) => [canvas.width / 2 + p[0] * 500, canvas.height / 2 + (p[2] + 0.4) * 500];
  canvas.addEventListener('pointerdown', (ev) => {
    const r = canvas.getBoundingClientRect();
    const x = (ev.clientX - r.left) * canvas.width / r.width;
    const y = (ev.clientY - r.top) * canvas.height / r.height;
    d.hands.forEach((h, i) => {
      const c = toCanvas(h.pos);
      if (Math.hypot(c[0] - x, c[1] - y) < 30) { d.drag = i; d.sel = i; }
    });
    canvas.setPointerCapture(ev.pointerId);
  });
  canvas.addEventListener('pointermove', (ev) => {
    if (d.drag == null) return;
    const r = canvas.getBoundingClientRect();
    const x = (ev.clientX - r.left) * canvas.width / r.width;
    const y = (ev.clientY - r.top) * canvas.height / r.height;
    const h = d.hands[d.drag];
    h.pos[0] = (x - canvas.width / 2) / 500;
    h.pos[2] = (y - canvas.height / 2) / 500 - 0.4;
  });
  canvas.addEventListener('pointerup', () => { d.drag = null; });
  canvas.addEventListener('wheel', (ev) => {
    ev.preventDefault();
    const h = d.hands[d.sel];
    h.pos[1] = Math.max(0, Math.min(2.5, h.pos[1] - ev.deltaY * 0.0005));
  }, { passive: false });
  window.addEventListener('keydown', (ev) => {
    d.keys[ev.code] = true;
    if (ev.code === 'Digit1') d.sel = 0;
    if (ev.code === 'Digit2') d.sel = 1;
    if (ev.code === 'Space' || ev.code.startsWith('Arrow') || ev.code.startsWith('Page')) ev.preventDefault();
  });
  window.addEventListener('keyup', (ev) => { d.keys[ev.code] = false; });
  const tick = (t) => {
    requestAnimationFrame(tick);
    desktopFrame(d, t);
  };
  requestAnimationFrame(tick);
  render();
}

function desktopFrame(d, t) {
  const k = d.keys;
  const h = d.hands[d.sel];
  const step = 0.004;
  if (k.ArrowLeft) h.pos[0] -= step;
  if (k.ArrowRight) h.pos[0] += step;
  if (k.ArrowUp) h.pos[2] -= step;
  if (k.ArrowDown) h.pos[2] += step;
  if (k.PageUp) h.pos[1] += step;
  if (k.PageDown) h.pos[1] -= step;
  d.hands.forEach((hand, i) => {
    const selected = i === d.sel;
    const squeeze = selected && k.Space ? 1 : 0;
    const trigger = selected && k.KeyT ? 1 : 0;
    let bits = 0;
    if (squeeze) bits |= 2;
    if (trigger) bits |= 1;
    if (i === 1 && k.KeyR) bits |= 1 << 4;
    if (i === 1 && k.KeyB) bits |= 1 << 5;
    if (k.KeyE) bits |= 1 << 3;
    hand.squeeze = !!squeeze;
    // Grip frame pointing forward (−z), palm inward: identity orientation.
    writeHand(16 + 48 * i, true, true, false, hand.pos, [0, 0, 0, 1], bits, trigger, squeeze, 0, 0);
  });
  sendFrame(t, true);
  const c = d.canvas.getContext('2d');
  c.clearRect(0, 0, d.canvas.width, d.canvas.height);
  c.strokeStyle = '#333';
  c.beginPath();
  c.moveTo(d.canvas.width / 2, 0); c.lineTo(d.canvas.width / 2, d.canvas.height);
  c.moveTo(0, d.canvas.height / 2); c.lineTo(d.canvas.width, d.canvas.height / 2);
  c.stroke();
  const now = performance.now();
  d.hands.forEach((hand, i) => {
    const x = d.canvas.width / 2 + hand.pos[0] * 500;
    const y = d.canvas.height / 2 + (hand.pos[2] + 0.4) * 500;
    const r = 10 + hand.pos[1] * 10;
    const engaged = state.status.engaged && state.status.engaged[i];
    c.fillStyle = d.flash[HANDS[i]] > now ? '#facc15' : engaged ? '#4ade80' : '#60a5fa';
    c.beginPath(); c.arc(x, y, r, 0, 2 * Math.PI); c.fill();
    if (i === d.sel) { c.strokeStyle = '#fff'; c.stroke(); }
    c.fillStyle = '#fff';
    c.fillText((i ? 'R' : 'L') + ' y=' + hand.pos[1].toFixed(2), x + r + 4, y + 4);
  });
}

// ---------------------------------------------------------------- page status

function render() {
  const s = state.status;
  let text;
  let st;
  if (state.refused) {
    st = 'refused';
    text = 'Refused: ' + state.refused.reason;
  } else if (state.paired) {
    st = 'paired';
    const e = s.engaged || [false, false];
    text = 'Paired (' + (state.mode === 'none' ? 'not in VR yet' : state.mode) + ')\n' +
      'engaged: L ' + (e[0] ? 'yes' : 'no') + ', R ' + (e[1] ? 'yes' : 'no') +
      ' · ' + (s.recording ? 'RECORDING' : 'not recording') +
      ' · link ' + s.quality + ' ' + (s.rate_hz || 0).toFixed(0) + ' Hz' +
      (s.age_ms == null ? '' : ', pose age ' + s.age_ms.toFixed(0) + ' ms');
  } else if (!sessionKey && !urlToken) {
    st = 'connecting';
    text = 'No pairing token: open the URL printed by the unibidex server (or scan its QR code).';
  } else {
    st = 'connecting';
    text = 'Connecting to the server…';
  }
  document.body.dataset.state = st;
  if (state.refused) document.body.dataset.refusal = state.refused.code;
  $('status').textContent = text;
  $('controls').textContent = state.controls ? 'Controls: ' + state.controls : '';
  $('enter').disabled = !state.paired || !!state.xr || !state.xrMode;
  $('desktop').disabled = !!state.refused || !!state.desktop;
}

async function init() {
  const mode = await pickMode();
  state.xrMode = mode;
  const enter = $('enter');
  if (mode) {
    enter.textContent = mode === 'immersive-ar' ? 'Enter AR (passthrough)' : 'Enter VR';
    enter.addEventListener('click', () => enterXR().catch((e) => {
      $('status').textContent = 'Could not start the immersive session: ' + e.message;
    }));
  } else {
    enter.textContent = 'No headset: WebXR unavailable';
  }
  $('desktop').addEventListener('click', startDesktop);
  render();
  connect();
}

window.unibidex = state;
// A session with a simulated cell serves it under /cell/ (see cell.js), possibly only once its
// first scene is staged: ask until it is there. `cell=0` in the page's URL never draws it (and
// keeps passthrough where the headset has it).
function probeCell() {
  if (params.get('cell') === '0') return;
  fetch('/cell/scene.json', { method: 'HEAD', cache: 'no-store' })
    .then((r) => { state.cellAvailable = r.ok; })
    .catch(() => {})
    .finally(() => { if (!state.cellAvailable) setTimeout(probeCell, 2000); });
}
probeCell();
init();
