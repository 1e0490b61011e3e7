// Pieces and colours of one frame. Files that carry the server's piece ids (`_PIECE`,
// docs/output-formats.md) are coloured by them: the same ids in every tool, stable across
// frames. For files without them the page computes pieces from the triangles: a connected
// component of the frame's triangles (boundary and interior together) through shared vertex
// ids. Surfaces from shardmesh keep fragments apart by giving each side of a crack its own
// vertices, so those are the fragments the viewer shows.

/**
 * labelsFromPieces(numVertices, indexArrays, piece) -> {label: Int32Array #V (-1 = unused
 * vertex or no id), count}: the file's piece ids on the vertices some triangle uses.
 */
export function labelsFromPieces(numVertices, indexArrays, piece) {
  const label = new Int32Array(numVertices).fill(-1);
  for (const idx of indexArrays)
    for (let t = 0; t < idx.length; ++t) label[idx[t]] = piece[idx[t]];
  const ids = new Set();
  for (let v = 0; v < numVertices; ++v) if (label[v] >= 0) ids.add(label[v]);
  return { label, count: ids.size };
}

/**
 * labelPieces(numVertices, indexArrays) -> {label: Int32Array #V (-1 = unused vertex), count}
 * Piece ids are numbered by their smallest vertex id, so a piece keeps its id (and colour)
 * from frame to frame while vertex ids stay (new cracks append vertices).
 */
export function labelPieces(numVertices, indexArrays) {
  const parent = new Int32Array(numVertices);
  for (let i = 0; i < numVertices; ++i) parent[i] = i;
  const find = (x) => {
    while (parent[x] !== x) {
      parent[x] = parent[parent[x]];
      x = parent[x];
    }
    return x;
  };
  const unite = (a, b) => {
    a = find(a);
    b = find(b);
    if (a === b) return;
    if (a < b) parent[b] = a; else parent[a] = b;  // the smaller id is the root
  };
  const used = new Uint8Array(numVertices);
  for (const idx of indexArrays) {
    for (let t = 0; t < idx.length; t += 3) {
      const a = idx[t], b = idx[t + 1], c = idx[t + 2];
      used[a] = used[b] = used[c] = 1;
      unite(a, b);
      unite(a, c);
    }
  }
  const label = new Int32Array(numVertices).fill(-1);
  const rootId = new Int32Array(numVertices).fill(-1);
  let count = 0;
  for (let v = 0; v < numVertices; ++v) {  // roots are minimal ids: ascending v numbers them in order
    if (!used[v]) continue;
    const r = find(v);
    if (rootId[r] < 0) rootId[r] = count++;
    label[v] = rootId[r];
  }
  return { label, count };
}

/** A well-spread colour for integer k (golden-ratio hues), as [r, g, b] in 0..1. */
export function paletteColor(k) {
  const h = (k * 0.618033988749895 + 0.11) % 1;
  const s = 0.55 + 0.25 * ((k * 7) % 3) / 2;
  const l = 0.52 + 0.12 * ((k * 5) % 2);
  return hslToRgb(h, s, l);
}

function hslToRgb(h, s, l) {
  const f = (n) => {
    const k = (n + h * 12) % 12;
    const a = s * Math.min(l, 1 - l);
    return l - a * Math.max(-1, Math.min(k - 3, 9 - k, 1));
  };
  return [f(0), f(8), f(4)];
}

/** Particle ids mixed so that neighbouring particles get unrelated colours. */
export function hashId(i) {
  let x = (i + 0x9e3779b9) >>> 0;
  x = Math.imul(x ^ (x >>> 16), 0x85ebca6b) >>> 0;
  x = Math.imul(x ^ (x >>> 13), 0xc2b2ae35) >>> 0;
  return (x ^ (x >>> 16)) >>> 0;
}

/**
 * ownerCentroids(position, owner, label) -> {points: #O x 3, piece: #O, owners: #O}
 * One point per distinct owner particle, at the mean of the vertices it carries: the particle
 * positions are not in the .glb files, and this is where each particle's surface patch is.
 */
export function ownerCentroids(position, owner, label) {
  const acc = new Map();
  for (let v = 0; v < owner.length; ++v) {
    if (label && label[v] < 0) continue;
    let e = acc.get(owner[v]);
    if (!e) acc.set(owner[v], (e = [0, 0, 0, 0, label ? label[v] : 0]));
    e[0] += position[3 * v];
    e[1] += position[3 * v + 1];
    e[2] += position[3 * v + 2];
    e[3] += 1;
  }
  const n = acc.size;
  const points = new Float32Array(3 * n);
  const piece = new Int32Array(n);
  const owners = new Int32Array(n);
  let i = 0;
  for (const [o, e] of acc) {
    points[3 * i] = e[0] / e[3];
    points[3 * i + 1] = e[1] / e[3];
    points[3 * i + 2] = e[2] / e[3];
    piece[i] = e[4];
    owners[i] = o;
    ++i;
  }
  return { points, piece, owners };
}
