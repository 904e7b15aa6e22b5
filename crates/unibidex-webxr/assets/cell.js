// The simulated cell inside the immersive session: the live view's scene (`/cell/scene.json`:
// every body's mesh, the static meshes) and state stream (`/cell/ws`: every body's pose), served
// on this page's own origin by the session (`sim --input vr`, `eval --operator vr`), drawn with
// plain WebGL around the operator. Without a cell (`vr serve`) `/cell/scene.json` is 404 and
// nothing is drawn.
'use strict';

// The cell's world frame (x forward, y left, z up, table top at z = 0) in the XR `local-floor`
// frame (x right, y up, z toward the operator): the operator stands behind the arms' bases and
// faces the way the arms face, as at the real cell; the table top is CELL_TABLE_Y above the
// floor and the bases CELL_AHEAD in front of the operator. Column-major.
const CELL_TABLE_Y = 0.75;
const CELL_AHEAD = 0.25;
const CELL_FROM_WORLD = new Float32Array([
  0, 0, -1, 0,
  -1, 0, 0, 0,
  0, 1, 0, 0,
  0, CELL_TABLE_Y, -CELL_AHEAD, 1,
]);

function cellMul(out, a, b) {
  for (let c = 0; c < 4; c++) {
    for (let r = 0; r < 4; r++) {
      let s = 0;
      for (let k = 0; k < 4; k++) s += a[k * 4 + r] * b[c * 4 + k];
      out[c * 4 + r] = s;
    }
  }
  return out;
}

/** `[x, y, z, qx, qy, qz, qw]` as a column-major matrix. */
function cellPoseMatrix(out, p, o) {
  const [x, y, z, qx, qy, qz, qw] = [p[o], p[o + 1], p[o + 2], p[o + 3], p[o + 4], p[o + 5], p[o + 6]];
  out[0] = 1 - 2 * (qy * qy + qz * qz); out[1] = 2 * (qx * qy + qz * qw); out[2] = 2 * (qx * qz - qy * qw); out[3] = 0;
  out[4] = 2 * (qx * qy - qz * qw); out[5] = 1 - 2 * (qx * qx + qz * qz); out[6] = 2 * (qy * qz + qx * qw); out[7] = 0;
  out[8] = 2 * (qx * qz + qy * qw); out[9] = 2 * (qy * qz - qx * qw); out[10] = 1 - 2 * (qx * qx + qy * qy); out[11] = 0;
  out[12] = x; out[13] = y; out[14] = z; out[15] = 1;
  return out;
}

/** A mesh as flat-shaded triangles (positions and face normals interleaved). */
function cellUpload(gl, mesh) {
  const p = mesh.positions;
  const ix = mesh.indices;
  const data = new Float32Array(ix.length * 6);
  for (let t = 0; t + 2 < ix.length; t += 3) {
    const a = ix[t] * 3, b = ix[t + 1] * 3, c = ix[t + 2] * 3;
    const ux = p[b] - p[a], uy = p[b + 1] - p[a + 1], uz = p[b + 2] - p[a + 2];
    const vx = p[c] - p[a], vy = p[c + 1] - p[a + 1], vz = p[c + 2] - p[a + 2];
    let nx = uy * vz - uz * vy, ny = uz * vx - ux * vz, nz = ux * vy - uy * vx;
    const len = Math.hypot(nx, ny, nz) || 1;
    nx /= len; ny /= len; nz /= len;
    [a, b, c].forEach((v, k) => {
      const o = (t + k) * 6;
      data[o] = p[v]; data[o + 1] = p[v + 1]; data[o + 2] = p[v + 2];
      data[o + 3] = nx; data[o + 4] = ny; data[o + 5] = nz;
    });
  }
  const buf = gl.createBuffer();
  gl.bindBuffer(gl.ARRAY_BUFFER, buf);
  gl.bufferData(gl.ARRAY_BUFFER, data, gl.STATIC_DRAW);
  return { buf, count: ix.length, color: mesh.color.map((v) => v / 255) };
}

/** The cell renderer for the session's GL context; it fetches the scene and follows the state. */
function makeCell(gl) {
  const vs = 'attribute vec3 p; attribute vec3 n; uniform mat4 P; uniform mat4 V; uniform mat4 M;' +
    'varying float shade; void main(){ vec3 wn = normalize((M*vec4(n,0.0)).xyz);' +
    'shade = 0.45 + 0.55*abs(dot(wn, normalize(vec3(0.3,0.9,0.4))));' +
    'gl_Position = P*V*M*vec4(p,1.0); }';
  const fs = 'precision mediump float; uniform vec3 color; uniform float flat_; varying float shade;' +
    'void main(){ gl_FragColor = vec4(color*mix(shade,1.0,flat_), 1.0); }';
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
  const cell = {
    gl, prog,
    a: { p: gl.getAttribLocation(prog, 'p'), n: gl.getAttribLocation(prog, 'n') },
    u: ['P', 'V', 'M', 'color', 'flat_'].reduce((o, k) => { o[k] = gl.getUniformLocation(prog, k); return o; }, {}),
    bodies: [], // { mesh, kind, arm }
    statics: [],
    poses: null,
    ws: null,
    scene: false,
    updates: 0,
    frames: 0,
    probe: null, // set by `probeArms()`: the next frame counts the arms' pixels in the first view
    lastProbe: null,
    closed: false,
    m: new Float32Array(16),
    w: new Float32Array(16),
  };
  cellLoad(cell);
  return cell;
}

async function cellLoad(cell) {
  if (cell.closed) return;
  let scene = null;
  try {
    const r = await fetch('/cell/scene.json', { cache: 'no-store' });
    if (r.ok) scene = await r.json();
  } catch (e) { /* no cell yet */ }
  if (!scene) { setTimeout(() => cellLoad(cell), 1000); return; }
  const gl = cell.gl;
  cell.bodies = scene.bodies.map((b) => ({ mesh: cellUpload(gl, b.mesh), kind: b.kind, arm: b.arm }));
  cell.statics = scene.statics.map((m) => cellUpload(gl, m));
  cell.poses = null;
  cell.scene = true;
  const proto = location.protocol === 'https:' ? 'wss:' : 'ws:';
  const ws = new WebSocket(proto + '//' + location.host + '/cell/ws?hz=60');
  cell.ws = ws;
  ws.onmessage = (ev) => {
    try {
      const m = JSON.parse(ev.data);
      if (m.poses) { cell.poses = m.poses; cell.updates++; }
    } catch (e) { /* not a state message */ }
  };
  // A new scene (the next evaluation subtask) closes the stream: load it again.
  ws.onclose = () => { cell.scene = false; setTimeout(() => cellLoad(cell), 300); };
}

function cellDrawMesh(cell, mesh, model, color) {
  const gl = cell.gl;
  gl.bindBuffer(gl.ARRAY_BUFFER, mesh.buf);
  gl.enableVertexAttribArray(cell.a.p);
  gl.vertexAttribPointer(cell.a.p, 3, gl.FLOAT, false, 24, 0);
  if (cell.a.n >= 0) {
    gl.enableVertexAttribArray(cell.a.n);
    gl.vertexAttribPointer(cell.a.n, 3, gl.FLOAT, false, 24, 12);
  }
  gl.uniformMatrix4fv(cell.u.M, false, model);
  gl.uniform3fv(cell.u.color, color || mesh.color);
  gl.drawArrays(gl.TRIANGLES, 0, mesh.count);
}

/** Draws the cell into one view; `arms` (probe pass): arm links white, everything else black. */
function cellDrawView(cell, view, armsOnly) {
  const gl = cell.gl;
  gl.uniformMatrix4fv(cell.u.P, false, view.projectionMatrix);
  gl.uniformMatrix4fv(cell.u.V, false, view.transform.inverse.matrix);
  gl.uniform1f(cell.u.flat_, armsOnly ? 1 : 0);
  const black = [0, 0, 0], white = [1, 1, 1];
  for (const s of cell.statics) cellDrawMesh(cell, s, CELL_FROM_WORLD, armsOnly ? black : null);
  if (!cell.poses) return;
  cell.bodies.forEach((b, i) => {
    if (cell.poses.length < (i + 1) * 7) return;
    cellMul(cell.m, CELL_FROM_WORLD, cellPoseMatrix(cell.w, cell.poses, i * 7));
    const isArm = b.kind === 'link' || b.kind === 'gripper';
    cellDrawMesh(cell, b.mesh, cell.m, armsOnly ? (isArm ? white : black) : null);
  });
}

/** Draws the cell in every view of the frame (after the clear, before the status display). */
function drawCell(cell, layer, pose) {
  if (!cell.scene) return;
  const gl = cell.gl;
  gl.useProgram(cell.prog);
  gl.enable(gl.DEPTH_TEST);
  gl.disable(gl.BLEND);
  if (cell.probe && cell.poses) {
    const view = pose.views[0];
    const vp = layer.getViewport(view);
    gl.viewport(vp.x, vp.y, vp.width, vp.height);
    gl.clearColor(0, 0, 0, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
    cellDrawView(cell, view, true);
    const px = new Uint8Array(vp.width * vp.height * 4);
    gl.readPixels(vp.x, vp.y, vp.width, vp.height, gl.RGBA, gl.UNSIGNED_BYTE, px);
    let arm = 0;
    for (let k = 0; k < px.length; k += 4) if (px[k] > 128 && px[k + 1] > 128) arm++;
    cell.lastProbe = { armPixels: arm, pixels: vp.width * vp.height, updates: cell.updates };
    cell.probe(cell.lastProbe);
    cell.probe = null;
    gl.clearColor(0.08, 0.09, 0.11, 1);
    gl.clear(gl.COLOR_BUFFER_BIT | gl.DEPTH_BUFFER_BIT);
  }
  for (const view of pose.views) {
    const vp = layer.getViewport(view);
    gl.viewport(vp.x, vp.y, vp.width, vp.height);
    cellDrawView(cell, view, false);
  }
  gl.disable(gl.DEPTH_TEST);
  gl.disableVertexAttribArray(cell.a.p);
  if (cell.a.n >= 0) gl.disableVertexAttribArray(cell.a.n);
  cell.frames++;
}

/** Resolves with the arms' pixel count in the next frame's first view (for tests). */
function probeArms(cell) {
  return new Promise((resolve) => { cell.probe = resolve; });
}

/** Stops following the cell (the immersive session ended). */
function cellStop(cell) {
  cell.closed = true;
  if (cell.ws) { cell.ws.onclose = null; cell.ws.close(); }
}
