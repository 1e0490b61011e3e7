// Frame sequences as `shardmesh view` serves them, read with three.js's GLTFLoader.
//
// GET <index> (default /frames.json) answers
//   {"dir": "...", "live": bool, "frames": [{"frame": 0, "url": "frames/frame_000000.glb",
//    "bytes": 1234, "particles": "frames/particles_000000.bin"?}, ...]}   (ascending frame)
// Each .glb holds two nodes/meshes `boundary` and `interior` (docs/output-formats.md) sharing
// one vertex set with POSITION, NORMAL, _OWNER (float particle id) and _REST (rest position).
import { GLTFLoader } from 'three/examples/jsm/loaders/GLTFLoader.js';

/** Fetches and parses the frame index. Throws an Error naming the URL on failure. */
export async function fetchIndex(url) {
  const r = await fetch(url, { cache: 'no-store' });
  if (!r.ok) throw new Error(`${url}: HTTP ${r.status}`);
  const j = await r.json();
  if (!Array.isArray(j.frames)) throw new Error(`${url}: no "frames" array`);
  return j;
}

/**
 * One frame, flattened:
 *   position  #V x 3 Float32Array (world), normal #V x 3, rest #V x 3, owner #V Int32Array,
 *   boundary  #Tb x 3 Uint32Array (vertex ids), interior #Ti x 3 Uint32Array,
 *   frame, topologyVersion (from scenes[0].extras), particles: #P x 3 Float32Array | null.
 */
export class FrameData {
  get numVertices() { return this.position.length / 3; }
  get boundaryTriangles() { return this.boundary.length / 3; }
  get interiorTriangles() { return this.interior.length / 3; }
  get triangles() { return this.boundaryTriangles + this.interiorTriangles; }
}

const loader = new GLTFLoader();

function toArray(attr, Type) {
  // GLTFLoader may hand out interleaved or offset views; copy into a plain packed array.
  const n = attr.count * attr.itemSize;
  const out = new Type(n);
  if (!attr.isInterleavedBufferAttribute && attr.array.length === n) {
    out.set(attr.array);
    return out;
  }
  for (let i = 0; i < attr.count; ++i)
    for (let c = 0; c < attr.itemSize; ++c) out[i * attr.itemSize + c] = attr.getComponent(i, c);
  return out;
}

/** Parses one .glb (ArrayBuffer) into a FrameData. `name` is used in error messages. */
export function parseGlb(buffer, name) {
  return new Promise((resolve, reject) => {
    loader.parse(buffer, '', (gltf) => {
      try {
        const f = new FrameData();
        const extras = gltf.scene.userData || {};
        f.frame = Number.isFinite(extras.frame) ? extras.frame : null;
        f.topologyVersion = Number.isFinite(extras.topology_version) ? extras.topology_version : null;
        let geo = null;
        f.boundary = new Uint32Array(0);
        f.interior = new Uint32Array(0);
        gltf.scene.traverse((o) => {
          if (!o.isMesh) return;
          const which = o.name === 'interior' || o.material?.name === 'interior' ? 'interior' : 'boundary';
          if (!o.geometry.index) throw new Error(`${name}: mesh ${o.name} has no indices`);
          f[which] = toArray(o.geometry.index, Uint32Array);
          geo = geo || o.geometry;
        });
        if (geo) {
          const a = geo.attributes;
          if (!a.position) throw new Error(`${name}: no POSITION`);
          f.position = toArray(a.position, Float32Array);
          f.normal = a.normal ? toArray(a.normal, Float32Array) : null;
          f.rest = a._rest ? toArray(a._rest, Float32Array) : null;
          f.owner = a._owner ? toArray(a._owner, Int32Array) : null;
          f.piece = a._piece ? toArray(a._piece, Int32Array) : null;  // the server's piece ids
          f.velocity = a._velocity ? toArray(a._velocity, Float32Array) : null;  // with --velocity
        } else {
          f.position = new Float32Array(0);
          f.normal = f.rest = null;
          f.owner = f.piece = f.velocity = null;
        }
        f.particles = null;
        resolve(f);
      } catch (e) {
        reject(e);
      }
    }, (err) => reject(new Error(`${name}: ${err?.message || err}`)));
  });
}

/** Fetches one frame entry of the index (and its particles file, when listed). */
export async function loadFrame(entry, base) {
  const url = new URL(entry.url, base).href;
  const r = await fetch(url);
  if (!r.ok) throw new Error(`${entry.url}: HTTP ${r.status}`);
  const f = await parseGlb(await r.arrayBuffer(), entry.url);
  if (f.frame === null) f.frame = entry.frame;
  if (entry.particles) {
    const p = await fetch(new URL(entry.particles, base).href);
    if (!p.ok) throw new Error(`${entry.particles}: HTTP ${p.status}`);
    const buf = await p.arrayBuffer();
    if (buf.byteLength % 12 !== 0) throw new Error(`${entry.particles}: ${buf.byteLength} bytes, not #P x 3 float32`);
    f.particles = new Float32Array(buf);
  }
  return f;
}

/** Keeps parsed frames by index position; drops the oldest beyond `capacity`. */
export class FrameCache {
  constructor(capacity = 96) {
    this.capacity = capacity;
    this.map = new Map();  // key -> Promise<FrameData>
  }
  get(key, load) {
    let p = this.map.get(key);
    if (p) {
      this.map.delete(key);
      this.map.set(key, p);
      return p;
    }
    p = load();
    p.catch(() => this.map.delete(key));
    this.map.set(key, p);
    while (this.map.size > this.capacity) this.map.delete(this.map.keys().next().value);
    return p;
  }
  clear() { this.map.clear(); }
}
