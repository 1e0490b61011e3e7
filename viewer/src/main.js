// shardmesh viewer: plays a frame sequence of .glb surfaces (docs/viewer.md).
//
// Query parameters (all optional; the figures script uses them for fixed cameras):
//   index=frames.json  frame=<frame number>  fps=12  play=1
//   color=piece|owner|velocity|material  boundary=0|1  interior=0|1  particles=0|1
//   space=world|rest  apart=auto|<distance>  (interior lifted above the boundary, Fig. 4c)
//   dir=x,y,z (camera direction, fitted to the frame)  cam=x,y,z target=x,y,z (absolute)
//   fit=first|current  fov=30  zoom=1  ui=0 (no panel)  bg=rrggbb  edges=1 (triangle edges)
// The page reports its state in window.shardmeshViewer (see `state` below).
import * as THREE from 'three';
import { OrbitControls } from 'three/examples/jsm/controls/OrbitControls.js';
import { FrameCache, fetchIndex, loadFrame } from './frames.js';
import { hashId, labelPieces, labelsFromPieces, ownerCentroids, paletteColor } from './pieces.js';
import './style.css';

const q = new URLSearchParams(location.search);
const flag = (k, d) => (q.has(k) ? q.get(k) !== '0' && q.get(k) !== 'false' : d);
const vec = (k) => {
  if (!q.has(k)) return null;
  const v = q.get(k).split(',').map(Number);
  return v.length === 3 && v.every(Number.isFinite) ? new THREE.Vector3(...v) : null;
};

/** What the page shows, for people (the stats panel) and for tests (window.shardmeshViewer). */
const state = {
  ready: false,          // index read, a frame shown and drawn
  error: null,           // message of the last failure, or null
  live: false,           // the server follows a running simulation
  frameCount: 0,         // frames in the index
  position: 0,           // index of the shown frame in the index (0-based)
  frame: null,           // frame number of the shown frame (the file's extras)
  topologyVersion: null,
  vertices: 0,
  triangles: 0,          // boundary + interior triangles of the shown frame
  boundaryTriangles: 0,
  interiorTriangles: 0,
  pieces: 0,             // pieces of the shown frame (the file's piece ids, else triangle components)
  particles: 0,          // points drawn for particles
  particleSource: 'none',  // 'file' (particles_NNNNNN.bin) or 'owners' (owner centroids)
  boundaryVisible: flag('boundary', true),
  interiorVisible: flag('interior', true),
  particlesVisible: flag('particles', false),
  colorBy: ['piece', 'owner', 'velocity', 'material'].includes(q.get('color')) ? q.get('color') : 'piece',
  space: q.get('space') === 'rest' ? 'rest' : 'world',
  playing: false,
  fps: Math.min(120, Math.max(1, Number(q.get('fps')) || 12)),
  renders: 0,            // frames drawn so far (grows after every change)
  pending: false,        // a draw is queued (the canvas is about to change)
  loadMs: 0,             // fetching + parsing the shown frame's .glb (0 when it came from the cache)
  showMs: 0,             // pieces, colours and geometry of the shown frame
};
window.shardmeshViewer = state;

const $ = (id) => document.getElementById(id);
if (!flag('ui', true)) document.body.classList.add('bare');

// --- three.js scene -----------------------------------------------------------------------
const container = $('view');
const renderer = new THREE.WebGLRenderer({ antialias: true, preserveDrawingBuffer: true });
renderer.setPixelRatio(window.devicePixelRatio || 1);
renderer.setSize(window.innerWidth, window.innerHeight);
container.appendChild(renderer.domElement);
const bg = /^[0-9a-fA-F]{6}$/.test(q.get('bg') || '') ? `#${q.get('bg')}` : '#1d1f24';
const scene = new THREE.Scene();
scene.background = new THREE.Color(bg);
const camera = new THREE.PerspectiveCamera(Number(q.get('fov')) || 30, window.innerWidth / window.innerHeight, 1e-4, 1e5);
scene.add(camera);
scene.add(new THREE.HemisphereLight(0xffffff, 0x50505a, 1.1));
const key = new THREE.DirectionalLight(0xffffff, 1.6);
key.position.set(0.6, 1.0, 0.8);
camera.add(key);  // the key light follows the camera, so every side is lit when orbiting
const controls = new OrbitControls(camera, renderer.domElement);
controls.addEventListener('change', () => requestRender());

const boundaryMat = new THREE.MeshStandardMaterial({ color: 0xbfbfbf, roughness: 0.8, metalness: 0, side: THREE.DoubleSide });
const interiorMat = new THREE.MeshStandardMaterial({ color: 0xd0553f, roughness: 0.8, metalness: 0, side: THREE.DoubleSide });
const edgeMat = new THREE.LineBasicMaterial({ color: 0x222222, transparent: true, opacity: 0.55 });
const pointsMat = new THREE.PointsMaterial({ size: 1, sizeAttenuation: true, vertexColors: true });
const boundaryMesh = new THREE.Mesh(new THREE.BufferGeometry(), boundaryMat);
const interiorMesh = new THREE.Mesh(new THREE.BufferGeometry(), interiorMat);
const points = new THREE.Points(new THREE.BufferGeometry(), pointsMat);
scene.add(boundaryMesh, interiorMesh, points);

let renderQueued = false;
function requestRender() {
  if (renderQueued) return;
  renderQueued = state.pending = true;
  requestAnimationFrame(() => {
    renderer.render(scene, camera);
    state.renders += 1;
    renderQueued = state.pending = false;
  });
}
window.addEventListener('resize', () => {
  camera.aspect = window.innerWidth / window.innerHeight;
  camera.updateProjectionMatrix();
  renderer.setSize(window.innerWidth, window.innerHeight);
  requestRender();
});

// --- one frame on screen -------------------------------------------------------------------
let shown = null;       // FrameData on screen
let shownLabels = null; // labelPieces() of it

function applyMaterials() {
  const colored = state.colorBy !== 'material';
  boundaryMat.vertexColors = colored;
  interiorMat.vertexColors = colored;
  boundaryMat.color.set(colored ? 0xffffff : 0xbfbfbf);
  interiorMat.color.set(colored ? 0xffa090 : 0xd0553f);  // fracture faces: a red tint of the piece colour
  boundaryMat.needsUpdate = interiorMat.needsUpdate = true;
  boundaryMesh.visible = state.boundaryVisible;
  interiorMesh.visible = state.interiorVisible;
  points.visible = state.particlesVisible && state.particles > 0;
}

// Speed |v| per vertex as colour, from dark blue (still) to yellow (the frame's fastest 1%).
function speedColors(f, col) {
  const n = f.numVertices;
  const speed = new Float32Array(n);
  for (let v = 0; v < n; ++v) speed[v] = Math.hypot(f.velocity[3 * v], f.velocity[3 * v + 1], f.velocity[3 * v + 2]);
  const sorted = Float32Array.from(speed).sort();
  const top = sorted[Math.floor(0.99 * (n - 1))] || 1;
  for (let v = 0; v < n; ++v) {
    const s = Math.min(1, speed[v] / top);
    col[3 * v] = 0.1 + 0.9 * s;
    col[3 * v + 1] = 0.15 + 0.75 * s * s;
    col[3 * v + 2] = 0.5 * (1 - s);
  }
  return col;
}

function vertexColors(f, labels) {
  const n = f.numVertices;
  const col = new Float32Array(3 * n);
  if (state.colorBy === 'velocity' && f.velocity && f.velocity.length === 3 * n) return speedColors(f, col);
  for (let v = 0; v < n; ++v) {
    const k = state.colorBy === 'owner' && f.owner ? hashId(f.owner[v]) % 4096 : Math.max(0, labels.label[v]);
    const c = paletteColor(k);
    col[3 * v] = c[0];
    col[3 * v + 1] = c[1];
    col[3 * v + 2] = c[2];
  }
  return col;
}

function bboxOf(pos, labels) {
  const b = new THREE.Box3();
  const p = new THREE.Vector3();
  for (let v = 0; v < pos.length / 3; ++v) {
    if (labels && labels.label[v] < 0) continue;
    b.expandByPoint(p.set(pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]));
  }
  return b;
}

/** The box between the 1st and 99th percentile of the used vertices on each axis: what the
 *  camera frames, so that a few far-flung chips do not shrink the picture. */
function robustBox(pos, labels) {
  const n = pos.length / 3;
  const axes = [[], [], []];
  const step = Math.max(1, Math.floor(n / 200000));  // enough samples for a stable percentile
  for (let v = 0; v < n; v += step) {
    if (labels && labels.label[v] < 0) continue;
    for (let c = 0; c < 3; ++c) axes[c].push(pos[3 * v + c]);
  }
  const b = new THREE.Box3();
  if (!axes[0].length) return b;
  const lo = [], hi = [];
  for (let c = 0; c < 3; ++c) {
    const a = Float32Array.from(axes[c]).sort();
    lo.push(a[Math.floor(0.01 * (a.length - 1))]);
    hi.push(a[Math.ceil(0.99 * (a.length - 1))]);
  }
  b.min.set(...lo);
  b.max.set(...hi);
  return b;
}

function buildPoints(f, labels, pos) {
  let pts, colors;
  if (f.particles && state.space === 'world') {
    pts = f.particles;
    colors = new Float32Array(pts.length).fill(0.9);
    state.particleSource = 'file';
  } else if (f.owner) {
    const oc = ownerCentroids(pos, f.owner, labels);
    pts = oc.points;
    colors = new Float32Array(pts.length);
    for (let i = 0; i < oc.owners.length; ++i) {
      const c = state.colorBy === 'owner' ? paletteColor(hashId(oc.owners[i]) % 4096)
        : state.colorBy === 'piece' ? paletteColor(oc.piece[i]) : [0.92, 0.92, 0.92];
      colors.set(c, 3 * i);
    }
    state.particleSource = 'owners';
  } else {
    pts = new Float32Array(0);
    colors = pts;
    state.particleSource = 'none';
  }
  const g = new THREE.BufferGeometry();
  g.setAttribute('position', new THREE.BufferAttribute(pts, 3));
  g.setAttribute('color', new THREE.BufferAttribute(colors, 3));
  points.geometry.dispose();
  points.geometry = g;
  state.particles = pts.length / 3;
  const box = robustBox(pts, null);
  const diag = box.isEmpty() ? 1 : box.getSize(new THREE.Vector3()).length();
  pointsMat.size = Math.max(1e-6, (1.2 * diag) / Math.cbrt(Math.max(1, state.particles)) / 1.7);
}

function showFrame(f) {
  const t0 = performance.now();
  const labels = f.piece && f.piece.length === f.numVertices && f.piece.some((p) => p >= 0)
    ? labelsFromPieces(f.numVertices, [f.boundary, f.interior], f.piece)
    : labelPieces(f.numVertices, [f.boundary, f.interior]);
  shown = f;
  shownLabels = labels;
  const rest = state.space === 'rest' && f.rest;
  const pos = rest ? f.rest : f.position;
  const position = new THREE.BufferAttribute(pos, 3);
  const color = new THREE.BufferAttribute(vertexColors(f, labels), 3);
  const normal = !rest && f.normal ? new THREE.BufferAttribute(f.normal, 3) : null;
  for (const [mesh, idx] of [[boundaryMesh, f.boundary], [interiorMesh, f.interior]]) {
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', position);
    g.setAttribute('color', color);
    g.setIndex(new THREE.BufferAttribute(idx, 1));
    if (normal) g.setAttribute('normal', normal); else g.computeVertexNormals();
    mesh.geometry.dispose();
    mesh.geometry = g;
    if (flag('edges', false)) {
      for (const c of [...mesh.children]) { c.geometry.dispose(); mesh.remove(c); }
      mesh.add(new THREE.LineSegments(new THREE.WireframeGeometry(g), edgeMat));
    }
  }
  buildPoints(f, labels, pos);
  const box = robustBox(pos, labels);
  const apart = q.get('apart');
  interiorMesh.position.set(0, 0, 0);
  if (apart && !box.isEmpty()) interiorMesh.position.copy(apartOffset(box));
  Object.assign(state, {
    frame: f.frame, topologyVersion: f.topologyVersion, vertices: f.numVertices, triangles: f.triangles,
    boundaryTriangles: f.boundaryTriangles, interiorTriangles: f.interiorTriangles, pieces: labels.count,
  });
  if (!cameraPlaced || q.get('fit') === 'current') {
    const b = box.clone();
    if (apart) b.union(box.clone().translate(interiorMesh.position));
    placeCamera(b);
  }
  applyMaterials();
  updatePanel();
  requestRender();
  state.showMs = performance.now() - t0;
}

function recolor() {
  if (!shown) return;
  const color = new THREE.BufferAttribute(vertexColors(shown, shownLabels), 3);
  boundaryMesh.geometry.setAttribute('color', color);
  interiorMesh.geometry.setAttribute('color', color);
  buildPoints(shown, shownLabels, boundaryMesh.geometry.attributes.position.array);
  applyMaterials();
  updatePanel();
  requestRender();
}

/** apart=: where the interior mesh goes, above the boundary on screen (the camera's up
 *  direction across the view), by the given distance or 1.15 times the box's largest side. */
function apartOffset(box) {
  const size = box.getSize(new THREE.Vector3());
  const dist = Number(q.get('apart')) || 1.15 * Math.max(size.x, size.y, size.z);
  const d = (vec('dir') || new THREE.Vector3(1, 0.7, 1.4)).normalize();
  const up = new THREE.Vector3(0, 1, 0);
  up.addScaledVector(d, -up.dot(d));
  if (up.lengthSq() < 1e-8) up.set(0, 0, -1);
  return up.normalize().multiplyScalar(dist);
}

let cameraPlaced = false;
function placeCamera(box) {
  const cam = vec('cam'), target = vec('target');
  if (cam && target) {
    camera.position.copy(cam);
    controls.target.copy(target);
  } else {
    if (box.isEmpty()) return;
    const c = box.getCenter(new THREE.Vector3());
    const r = 0.5 * box.getSize(new THREE.Vector3()).length() || 1;
    const dir = (vec('dir') || new THREE.Vector3(1, 0.7, 1.4)).normalize();
    const dist = r / Math.sin(THREE.MathUtils.degToRad(camera.fov) / 2) / (Number(q.get('zoom')) || 1);
    controls.target.copy(target || c);
    camera.position.copy(c).addScaledVector(dir, dist);
    camera.near = dist / 100;
    camera.far = dist * 100;
    camera.updateProjectionMatrix();
  }
  controls.update();
  cameraPlaced = true;
}

// --- the sequence --------------------------------------------------------------------------
let index = { frames: [] };
const cache = new FrameCache();
let wanted = -1;  // position the user asked for last (later loads win)

function entryKey(e) { return `${e.url}#${e.bytes ?? ''}#${e.mtime ?? ''}`; }
function getFrame(pos) {
  const e = index.frames[pos];
  return cache.get(entryKey(e), async () => {
    const t0 = performance.now();
    const f = await loadFrame(e, location.href);
    f.loadMs = performance.now() - t0;
    return f;
  });
}

async function goTo(pos) {
  if (!index.frames.length) return;
  pos = Math.max(0, Math.min(index.frames.length - 1, pos));
  wanted = pos;
  state.position = pos;
  $('scrub').value = String(pos);
  try {
    const f = await getFrame(pos);
    if (wanted !== pos) return;
    state.loadMs = f.loadMs;
    showFrame(f);
    for (let k = 1; k <= 3 && pos + k < index.frames.length; ++k) getFrame(pos + k).catch(() => {});
    setStatus(null);
  } catch (e) {
    fail(e);
  }
}

function setStatus(msg) {
  const s = $('status');
  s.classList.toggle('error', !!state.error);
  s.textContent = state.error || msg || `${index.frames.length} frames${state.live ? ', live' : ''}`;
}
function fail(e) {
  state.error = String(e?.message || e);
  console.error(state.error);
  setStatus();
}

function updatePanel() {
  $('st-frame').textContent = state.frame === null ? '-' : `${state.frame} (${state.position + 1}/${index.frames.length})`;
  $('st-triangles').textContent = state.triangles.toLocaleString('en-US');
  $('st-split').textContent = `${state.boundaryTriangles.toLocaleString('en-US')} / ${state.interiorTriangles.toLocaleString('en-US')}`;
  $('st-vertices').textContent = state.vertices.toLocaleString('en-US');
  $('st-pieces').textContent = String(state.pieces);
  $('st-topo').textContent = state.topologyVersion === null ? '-' : String(state.topologyVersion);
  $('play').textContent = state.playing ? 'Pause' : 'Play';
}

let timer = null;
function setPlaying(on) {
  state.playing = on;
  clearTimeout(timer);
  updatePanel();
  if (on) tick();
}
async function tick() {
  if (!state.playing) return;
  const t0 = performance.now();
  const last = index.frames.length - 1;
  let next = state.position + 1;
  if (next > last) next = state.live ? last : 0;  // live: wait at the newest frame
  if (next !== state.position) await goTo(next);
  if (!state.playing) return;
  timer = setTimeout(tick, Math.max(0, 1000 / state.fps - (performance.now() - t0)));
}

async function refreshIndex() {
  const old = index.frames.length;
  const atEnd = state.position >= old - 1;
  index = await fetchIndex(q.get('index') || 'frames.json');
  state.live = !!index.live;
  state.frameCount = index.frames.length;
  $('scrub').max = String(Math.max(0, index.frames.length - 1));
  if (index.frames.length !== old) {
    setStatus();
    if (state.live && atEnd && old > 0) await goTo(index.frames.length - 1);  // follow the run
  }
}

async function start() {
  try {
    await refreshIndex();
    if (!index.frames.length && !state.live) throw new Error('the index lists no frames');
    let pos = 0;
    if (q.has('frame')) {
      const want = Number(q.get('frame'));
      pos = index.frames.findIndex((e) => e.frame === want);
      if (pos < 0) throw new Error(`frame ${want} is not in the index`);
    } else if (state.live) {
      pos = Math.max(0, index.frames.length - 1);
    }
    if (index.frames.length && q.get('fit') !== 'current') {
      // fit=first (default): the camera frames the sequence's first frame, whichever is shown,
      // so that pictures of different frames or runs of one scene share a camera.
      const f0 = await getFrame(0);
      const pos0 = state.space === 'rest' && f0.rest ? f0.rest : f0.position;
      const box0 = robustBox(pos0, labelPieces(f0.numVertices, [f0.boundary, f0.interior]));
      if (q.get('apart') && !box0.isEmpty()) box0.union(box0.clone().translate(apartOffset(box0)));
      placeCamera(box0);
    }
    if (index.frames.length) await goTo(pos);
    if (state.live) {
      const poll = async () => {
        try { await refreshIndex(); } catch (e) { fail(e); }
        setTimeout(poll, 700);
      };
      setTimeout(poll, 700);
      if (!index.frames.length) {  // wait for the first frame of a run that has not written one
        await new Promise((res) => {
          const w = () => (index.frames.length ? res() : setTimeout(w, 200));
          w();
        });
        await goTo(index.frames.length - 1);
      }
    }
    if (flag('play', false)) setPlaying(true);
    // ready once the first frame has been drawn
    const r0 = state.renders;
    await new Promise((res) => {
      const w = () => (state.renders > r0 || shown ? res() : requestAnimationFrame(w));
      w();
    });
    await new Promise((res) => requestAnimationFrame(() => requestAnimationFrame(res)));
    state.ready = !state.error;
  } catch (e) {
    fail(e);
  }
}

// --- controls ------------------------------------------------------------------------------
$('fps').value = String(state.fps);
$('show-boundary').checked = state.boundaryVisible;
$('show-interior').checked = state.interiorVisible;
$('show-particles').checked = state.particlesVisible;
for (const r of document.querySelectorAll('input[name=color]')) r.checked = r.value === state.colorBy;

$('play').addEventListener('click', () => setPlaying(!state.playing));
$('prev').addEventListener('click', () => { setPlaying(false); goTo(state.position - 1); });
$('next').addEventListener('click', () => { setPlaying(false); goTo(state.position + 1); });
$('scrub').addEventListener('input', (e) => { setPlaying(false); goTo(Number(e.target.value)); });
$('fps').addEventListener('change', (e) => {
  state.fps = Math.min(120, Math.max(1, Number(e.target.value) || 12));
  e.target.value = String(state.fps);
});
for (const [id, k] of [['show-boundary', 'boundaryVisible'], ['show-interior', 'interiorVisible'], ['show-particles', 'particlesVisible']]) {
  $(id).addEventListener('change', (e) => {
    state[k] = e.target.checked;
    applyMaterials();
    requestRender();
  });
}
for (const r of document.querySelectorAll('input[name=color]')) {
  r.addEventListener('change', (e) => {
    if (!e.target.checked) return;
    state.colorBy = e.target.value;
    recolor();
  });
}
window.addEventListener('keydown', (e) => {
  if (e.target instanceof HTMLInputElement && e.target.type === 'number') return;
  if (e.key === ' ') { e.preventDefault(); setPlaying(!state.playing); }
  if (e.key === 'ArrowRight') { setPlaying(false); goTo(state.position + 1); }
  if (e.key === 'ArrowLeft') { setPlaying(false); goTo(state.position - 1); }
});

start();
