// The pictures of docs/images/, rendered by the viewer in headless Chromium at fixed cameras
// (scripts/make-figures runs this after the set-up; docs/viewer.md lists what each shows):
//   node viewer/tools/figures.mjs --shardmesh build/bin/shardmesh --out docs/images --work <scratch>
//        [--scenes scenes] [--only fig4,fig5] [--fresh]
// Runs are kept in --work (with the arguments and the binary's time) and reused when both are
// the same; --fresh runs everything again.
// Each figure runs its scene with `shardmesh sim SCENE --format glb` (or `demo`), serves the
// frames with `shardmesh view`, and screenshots the page with query parameters that fix the
// camera, colours and visible surfaces. A scene that fails to run falls back to the demo's
// fragmented block, and figures.json in --out records which source each figure came from.
import { existsSync, mkdirSync, readFileSync, readdirSync, rmSync, statSync, writeFileSync } from 'node:fs';
import { join, resolve } from 'node:path';
import { launch, run, startView, waitDrawn, waitReady } from './browser.mjs';

const opt = (k, d) => {
  const i = process.argv.indexOf(`--${k}`);
  return i >= 0 && i + 1 < process.argv.length ? process.argv[i + 1] : d;
};
const shardmesh = resolve(opt('shardmesh', 'build/bin/shardmesh'));
const out = resolve(opt('out', 'docs/images'));
const work = resolve(opt('work', 'build/figures'));
const scenes = resolve(opt('scenes', 'scenes'));
const fresh = process.argv.includes('--fresh');
const only = opt('only', '') ? new Set(opt('only', '').split(',')) : null;
const dist = resolve(opt('page', join(import.meta.dirname ?? new URL('.', import.meta.url).pathname, '..', 'dist')));
const W = 800, H = 600;
const WHITE = 'ffffff';

mkdirSync(out, { recursive: true });
mkdirSync(work, { recursive: true });
const manifestPath = join(out, 'figures.json');
const manifest = existsSync(manifestPath) ? JSON.parse(readFileSync(manifestPath, 'utf8')) : {};
const browser = await launch({ width: W, height: H });
const { page } = browser;

/** Runs a simulation (or the demo) into work/<name> once; returns {dir, frames, source}. */
const runs = new Map();
async function frames(name, args, fallbackArgs = ['--fragments', '10']) {
  if (runs.has(name)) return runs.get(name);
  const dir = join(work, name);
  const stamp = join(dir, '.figures-run.json');
  const key = JSON.stringify({ args, shardmesh, mtime: statSync(shardmesh).mtimeMs });
  if (!fresh && existsSync(stamp) && JSON.parse(readFileSync(stamp, 'utf8')).key === key) {
    const r = JSON.parse(readFileSync(stamp, 'utf8')).run;
    console.log(`  ${name}: ${r.frames.length} frames kept from an earlier run (${r.source})`);
    runs.set(name, r);
    return r;
  }
  rmSync(dir, { recursive: true, force: true });
  let source;
  const t0 = Date.now();
  try {
    if (args[0] !== 'demo' && !existsSync(args[1])) throw new Error(`${args[1]} not found`);
    await run(shardmesh, [...args, '--out', dir]);
    source = `shardmesh ${args.join(' ').replace(scenes + '/', 'scenes/')}`;
  } catch (e) {
    console.log(`  ${name}: ${String(e.message).split('\n')[0]}; using the demo's fragmented block`);
    rmSync(dir, { recursive: true, force: true });
    await run(shardmesh, ['demo', ...fallbackArgs, '--out', dir]);
    source = `fallback: shardmesh demo ${fallbackArgs.join(' ')}`;
  }
  const list = readdirSync(dir).filter((f) => /^frame_\d+\.glb$/.test(f)).map((f) => Number(f.match(/\d+/)[0])).sort((a, b) => a - b);
  if (!list.length) throw new Error(`${name}: no frames written`);
  const r = { dir, frames: list, source, seconds: (Date.now() - t0) / 1000 };
  console.log(`  ${name}: ${list.length} frames in ${r.seconds.toFixed(1)} s (${source})`);
  writeFileSync(stamp, JSON.stringify({ key, run: r }));
  runs.set(name, r);
  return r;
}
/** The frame number at fraction t (0..1) of a run. */
const at = (r, t) => r.frames[Math.min(r.frames.length - 1, Math.round(t * (r.frames.length - 1)))];

/** One screenshot of the viewer: params are the page's query parameters (src/main.js). */
async function shot(r, params, file) {
  const server = await startView(shardmesh, r.dir, { args: ['--page', dist], exitAfter: 300 });
  try {
    const q = new URLSearchParams({ ui: '0', bg: WHITE, ...params });
    await page.goto(`${server.url}?${q}`);
    await waitReady(page);
    await waitDrawn(page);
    const png = await page.locator('#view canvas').screenshot();
    const s = await page.evaluate(() => window.shardmeshViewer);
    if (file) writeFileSync(file, png);
    return { png, state: s };
  } finally {
    await server.stop();
  }
}

/** Panels side by side (or in rows of `cols`) with captions, saved as one PNG. */
async function montage(file, panels, { cols = panels.length, title = '', width = 400 } = {}) {
  const cells = panels.map((p) => `<figure><img src="data:image/png;base64,${p.png.toString('base64')}">
    <figcaption>${p.caption}</figcaption></figure>`).join('');
  await page.setViewportSize({ width: cols * (width + 8) + 8, height: 200 });
  await page.setContent(`<!doctype html><style>
    body{margin:0;background:#fff;font:14px/1.3 sans-serif;color:#222}
    h2{font-size:15px;font-weight:600;margin:8px 10px 0}
    .g{display:grid;grid-template-columns:repeat(${cols},${width}px);gap:8px;padding:8px}
    figure{margin:0} img{width:${width}px;display:block;border:1px solid #ddd}
    figcaption{padding:3px 2px 0;text-align:center}</style>
    ${title ? `<h2>${title}</h2>` : ''}<div class="g">${cells}</div>`);
  await page.evaluate(() => Promise.all([...document.images].map((i) => i.decode())));
  await page.screenshot({ path: file, fullPage: true });
  await page.setViewportSize({ width: W, height: H });
}

/** `shardmesh cases --svg` into work/cases-svg once; returns the folder. */
let caseDir = null;
async function caseSvgs() {
  if (caseDir) return caseDir;
  const dir = join(work, 'cases-svg');
  rmSync(dir, { recursive: true, force: true });
  await run(shardmesh, ['cases', '--svg', dir]);
  return (caseDir = dir);
}
/** An SVG drawing rendered by the browser at `width` CSS pixels, as PNG bytes. */
async function svgPng(svg, width) {
  await page.setViewportSize({ width, height: 200 });
  await page.setContent(`<!doctype html><style>body{margin:0;background:#fff}
    svg{display:block;width:${width}px;height:auto}</style>${svg}`);
  const png = await page.screenshot({ fullPage: true });
  await page.setViewportSize({ width: W, height: H });
  return png;
}

const figures = {
  async fig2() {  // the 11 canonical cases (F3 set 1), drawn by `shardmesh cases --svg`
    const svg = readFileSync(join(await caseSvgs(), 'cases_set1.svg'), 'utf8');
    writeFileSync(join(out, 'fig2-cases.png'), await svgPng(svg, 1200));
    return { source: 'shardmesh cases --svg (cases_set1.svg)' };
  },
  async fig3() {  // the sphere and the Armadillo
    const r = await frames('armadillo', ['sim', join(scenes, 'armadillo.json'), '--format', 'glb', '-q']);
    const panels = [];
    for (const t of [0, 0.5, 1]) {
      const f = at(r, t);
      const { png } = await shot(r, { frame: f, dir: '1.2,0.5,1', color: 'piece' });
      panels.push({ png, caption: `frame ${f}` });
    }
    await montage(join(out, 'fig3-armadillo.png'), panels, { title: 'Sphere into the Armadillo (colour: piece)' });
    return { source: r.source };
  },
  async fig4() {  // the glass plate at two frames, and its interior and boundary apart
    const r = await frames('glass-plate', ['sim', join(scenes, 'glass-plate.json'), '--format', 'glb', '-q']);
    const a = at(r, 0.5), b = at(r, 1);
    const p1 = await shot(r, { frame: a, dir: '0.3,1,0.8', color: 'material' });
    const p2 = await shot(r, { frame: b, dir: '0.3,1,0.8', color: 'material' });
    await montage(join(out, 'fig4ab-glass-plate.png'), [
      { png: p1.png, caption: `frame ${a}: ${p1.state.interiorTriangles} fracture triangles` },
      { png: p2.png, caption: `frame ${b}: ${p2.state.interiorTriangles} fracture triangles` }],
    { title: 'Projectile through a glass plate (grey: boundary, red: fracture)' });
    await shot(r, { frame: b, dir: '0,1.5,1', color: 'material', apart: 'auto', fit: 'current' }, join(out, 'fig4c-glass-plate-apart.png'));
    return { source: r.source, frames: [a, b] };
  },
  async fig5() {  // the vase: per component against per particle transformation
    const sc = join(scenes, 'vase.json');
    const rc = await frames('vase-component', ['sim', sc, '--format', 'glb', '--method', 'component', '-q'], ['--method', 'component']);
    const rp = await frames('vase-particle', ['sim', sc, '--format', 'glb', '--method', 'particle', '-q'], ['--method', 'particle']);
    const f = at(rp, 1);
    const cam = { frame: f, dir: '1,0.6,1.2', fit: 'first' };
    const a = await shot(rc, { ...cam, frame: at(rc, 1), color: 'material' });
    const b = await shot(rp, { ...cam, color: 'piece', boundary: '0', interior: '0', particles: '1' });
    const c = await shot(rp, { ...cam, color: 'material' });
    await montage(join(out, 'fig5-vase.png'), [
      { png: a.png, caption: '(a) per-component transformation' },
      { png: b.png, caption: `(b) particles by piece: ${b.state.pieces} pieces` },
      { png: c.png, caption: '(c) per-particle transformation' }], { title: `Vase dropped on a table, frame ${f}` });
    return { source: `${rc.source}; ${rp.source}` };
  },
  async fig6() {  // the plates, and their fracture in the rest configuration
    const r = await frames('plates', ['sim', join(scenes, 'plates.json'), '--format', 'glb', '-q']);
    const f = at(r, 1);
    const a = await shot(r, { frame: f, dir: '1,0.8,1.2', color: 'piece', fit: 'current' });
    const b = await shot(r, { frame: f, dir: '1,0.3,1', color: 'piece', space: 'rest', boundary: '0', fit: 'current' });
    await montage(join(out, 'fig6-plates.png'), [
      { png: a.png, caption: `(a) frame ${f}, colour by piece` },
      { png: b.png, caption: '(b) fracture surfaces in the rest configuration, by piece' }], { title: 'A stack of plates smashed by a hand' });
    return { source: r.source };
  },
  async fig7() {  // the two F3 face-topology sets: case 6 drawn, and the same run meshed with each
    const dir = await caseSvgs();
    const d1 = await svgPng(readFileSync(join(dir, 'case_6_set1.svg'), 'utf8'), 400);
    const d2 = await svgPng(readFileSync(join(dir, 'case_6_set2.svg'), 'utf8'), 400);
    const r6 = await frames('f3-six', ['demo', '--f3', 'six', '--cells', '10', '--fragments', '6', '--frames', '8']);
    const r3 = await frames('f3-three', ['demo', '--f3', 'three', '--cells', '10', '--fragments', '6', '--frames', '8']);
    const cam = { frame: at(r6, 0.3), dir: '1,0.9,1.3', color: 'material', boundary: '0', zoom: '2.5', edges: '1' };
    const a = await shot(r6, cam);
    const b = await shot(r3, cam);
    await montage(join(out, 'fig7-f3-sets.png'), [
      { png: d1, caption: 'case 6, F3 set 1' },
      { png: d2, caption: 'case 6, F3 set 2' },
      { png: a.png, caption: `set 1: ${a.state.interiorTriangles} fracture triangles` },
      { png: b.png, caption: `set 2: ${b.state.interiorTriangles} fracture triangles` }],
    { cols: 2, title: 'The two F3 face topologies: case 6, and a fractured block (fracture faces only)' });
    return { source: `shardmesh cases --svg; ${r6.source}; ${r3.source}` };
  },
  async viewer() {  // the page itself, with its panel, for the README
    const r = await frames('demo', ['demo', '--frames', '24']);
    await shot(r, { frame: at(r, 0.5), ui: '1', bg: '1d1f24', particles: '0', fit: 'current', dir: '1.4,0.7,1' }, join(out, 'viewer.png'));
    return { source: r.source };
  },
};

let failed = 0, made = 0;
try {
  for (const [name, fn] of Object.entries(figures)) {
    if (only && !only.has(name)) continue;
    const t0 = Date.now();
    console.log(`${name}:`);
    try {
      manifest[name] = { ...(await fn()), seconds: Math.round((Date.now() - t0) / 100) / 10 };
      made += 1;
    } catch (e) {
      failed += 1;
      console.log(`  ${name} FAILED: ${e.stack || e}`);
    }
  }
} finally {
  await browser.close();
}
writeFileSync(manifestPath, `${JSON.stringify(manifest, null, 2)}\n`);
console.log(`figures: ${made} made, ${failed} failed; ${manifestPath}`);
process.exit(failed ? 1 : 0);
