// The viewer in a real browser (CTest `viewer_browser`, see CMakeLists.txt beside this file):
//   node browser_test.mjs --shardmesh build/bin/shardmesh --viewer viewer --work <scratch dir>
// 1. `shardmesh demo --frames 6` writes six .glb frames; `view` refuses bad folders.
// 2. `shardmesh view` serves them; /frames.json lists them; headless Chromium (SwiftShader
//    WebGL) loads the page, plays to a frame, scrubs, toggles the interior and boundary faces,
//    and the page's report (window.shardmeshViewer) is checked against the .glb files read
//    here independently; screenshots show a non-blank canvas, red fracture faces that go away
//    when the interior is hidden, and the bare background when both surfaces are hidden.
// 3. `view --live` on a folder not made yet follows a demo writing into it.
// Any missing piece (node, chromium, playwright-core, the built page) fails the test.
import assert from 'node:assert/strict';
import { existsSync, mkdirSync, readdirSync, readFileSync, rmSync } from 'node:fs';
import { join, resolve } from 'node:path';

const arg = (k) => {
  const i = process.argv.indexOf(`--${k}`);
  if (i < 0 || i + 1 >= process.argv.length) throw new Error(`missing --${k}`);
  return resolve(process.argv[i + 1]);
};
const shardmesh = arg('shardmesh');
const viewerDir = arg('viewer');
const work = arg('work');

let passed = 0, failed = 0;
async function check(name, fn) {
  const t0 = Date.now();
  try {
    await fn();
    passed += 1;
    console.log(`ok   ${name} (${Date.now() - t0} ms)`);
  } catch (e) {
    failed += 1;
    console.log(`FAIL ${name}: ${e.stack || e}`);
  }
}

const tools = join(viewerDir, 'tools', 'browser.mjs');
const dist = join(viewerDir, 'dist');
for (const [what, p] of [['shardmesh', shardmesh], ['viewer tools', tools], ['built viewer page (scripts/setup builds it)', join(dist, 'index.html')]]) {
  if (!existsSync(p)) {
    console.log(`FAIL ${what} missing: ${p}`);
    console.log('0 passed, 1 failed');
    process.exit(1);
  }
}
const { glbCounts, launch, pixelStats, run, startView, waitDrawn, waitReady } = await import(tools);

rmSync(work, { recursive: true, force: true });
mkdirSync(work, { recursive: true });
const demoDir = join(work, 'demo');
const BG = [0x1d, 0x1f, 0x24];  // the page's default background
const W = 800, H = 600;
// Pixels are sampled right of the control panel, which lies over the canvas's left side.
const canvasShot = (page) => page.screenshot({ clip: { x: 290, y: 0, width: W - 290, height: H } });

// Pieces of a frame by an independent union-find over the .glb index buffers.
function glbPieces(file) {
  const b = readFileSync(file);
  const len = b.readUInt32LE(12);
  const j = JSON.parse(b.subarray(20, 20 + len).toString('utf8'));
  const binStart = 20 + len + 8;
  const parent = new Map();
  const find = (x) => { while (parent.get(x) !== x) x = parent.get(x); return x; };
  for (const m of j.meshes || []) for (const p of m.primitives) {
    const acc = j.accessors[p.indices];
    assert.equal(acc.componentType, 5125, 'indices are UNSIGNED_INT');
    const bv = j.bufferViews[acc.bufferView];
    const off = binStart + (bv.byteOffset || 0) + (acc.byteOffset || 0);
    for (let t = 0; t < acc.count; t += 3) {
      const v = [0, 1, 2].map((k) => b.readUInt32LE(off + 4 * (t + k)));
      for (const x of v) if (!parent.has(x)) parent.set(x, x);
      const r = v.map(find);
      parent.set(r[1], r[0]);
      parent.set(find(r[2]), find(r[0]));
    }
  }
  const roots = new Set();
  for (const x of parent.keys()) roots.add(find(x));
  return roots.size;
}

let frames = [];
await check('demo writes 6 glb frames', async () => {
  await run(shardmesh, ['demo', '--frames', '6', '--out', demoDir]);
  const files = readdirSync(demoDir).filter((f) => /^frame_\d+\.glb$/.test(f)).sort();
  assert.equal(files.length, 6);
  frames = files.map((f) => ({ file: f, ...glbCounts(join(demoDir, f)), pieces: glbPieces(join(demoDir, f)) }));
  console.log('     frames:', frames.map((f) => `${f.frame}:${f.boundary}+${f.interior} tris/${f.pieces} pieces`).join(', '));
  assert.ok(frames[5].interior > 0, 'the last frame has fracture faces');
});

await check('view refuses a missing folder and a folder without frames', async () => {
  const missing = join(work, 'no-such-dir');
  await assert.rejects(run(shardmesh, ['view', missing, '--port', '0', '--exit-after', '1']),
    (e) => /exit 2/.test(e.message) && e.message.includes(`DIR '${missing}' is not a directory`));
  const empty = join(work, 'empty');
  mkdirSync(empty, { recursive: true });
  await assert.rejects(run(shardmesh, ['view', empty, '--port', '0', '--exit-after', '1']),
    (e) => /exit 2/.test(e.message) && e.message.includes('holds no frame_<frame>.glb files'));
});

const browser = await launch({ width: W, height: H });  // first: a missing Chromium fails here
const { page } = browser;
let server = null;
try {
  server = await startView(shardmesh, demoDir, { args: ['--page', dist], exitAfter: 170 });
  await check('frames.json lists the frames in order, the files are served', async () => {
    const idx = await (await fetch(`${server.url}frames.json`)).json();
    assert.equal(idx.live, false);
    assert.deepEqual(idx.frames.map((f) => f.frame), [0, 1, 2, 3, 4, 5]);
    assert.deepEqual(idx.frames.map((f) => f.url), frames.map((f) => `frames/${f.file}`));
    const r = await fetch(`${server.url}${idx.frames[3].url}`);
    assert.equal(r.status, 200);
    assert.equal(r.headers.get('content-type'), 'model/gltf-binary');
    assert.equal(Buffer.from(await r.arrayBuffer()).equals(readFileSync(join(demoDir, frames[3].file))), true);
    assert.equal((await fetch(`${server.url}frames/nope.glb`)).status, 404);
  });

  await check('page loads frame 0 and reports what the .glb holds', async () => {
    await page.goto(server.url);
    const s = await waitReady(page);
    assert.equal(s.frameCount, 6);
    assert.equal(s.frame, 0);
    assert.equal(s.boundaryTriangles, frames[0].boundary);
    assert.equal(s.interiorTriangles, frames[0].interior);
    assert.equal(s.triangles, frames[0].boundary + frames[0].interior);
    assert.equal(s.vertices, frames[0].vertices);
    assert.equal(s.pieces, frames[0].pieces);
    assert.equal(s.interiorVisible, true);
  });

  await check('play runs to frame >= 4, pause holds, counts match that frame', async () => {
    await page.fill('#fps', '20');
    await page.dispatchEvent('#fps', 'change');
    await page.click('#play');
    await page.waitForFunction(() => window.shardmeshViewer.playing && window.shardmeshViewer.frame >= 4, null, { timeout: 30000 });
    await page.click('#play');
    const s = await page.evaluate(() => window.shardmeshViewer);
    assert.equal(s.playing, false);
    assert.equal(s.fps, 20);
    const f = frames[s.position];
    assert.equal(s.frame, f.frame);
    assert.equal(s.boundaryTriangles, f.boundary);
    assert.equal(s.interiorTriangles, f.interior);
    assert.equal(s.pieces, f.pieces);
    assert.equal(await page.textContent('#st-triangles'), (f.boundary + f.interior).toLocaleString('en-US'));
  });

  await check('scrub slider to frame 5', async () => {
    await page.$eval('#scrub', (el) => { el.value = '5'; el.dispatchEvent(new Event('input', { bubbles: true })); });
    await page.waitForFunction(() => window.shardmeshViewer.frame === 5, null, { timeout: 15000 });
    const s = await page.evaluate(() => window.shardmeshViewer);
    assert.equal(s.triangles, frames[5].boundary + frames[5].interior);
    assert.equal(s.pieces, frames[5].pieces);
    assert.ok(s.pieces > 1, `the demo's last frame is in pieces (${s.pieces})`);
  });

  const redPixels = async () => {
    await waitDrawn(page);
    const png = await canvasShot(page);
    return page.evaluate(async (b64) => {
      const img = new Image();
      img.src = `data:image/png;base64,${b64}`;
      await img.decode();
      const c = document.createElement('canvas');
      c.width = img.width; c.height = img.height;
      const g = c.getContext('2d');
      g.drawImage(img, 0, 0);
      const d = g.getImageData(0, 0, c.width, c.height).data;
      let red = 0;
      for (let i = 0; i < d.length; i += 4) if (d[i] > d[i + 1] + 40 && d[i] > d[i + 2] + 40) red += 1;
      return red;
    }, png.toString('base64'));
  };

  await check('canvas is not blank (coloured by piece)', async () => {
    await waitDrawn(page);
    const st = await pixelStats(page, await canvasShot(page), BG);
    console.log(`     ${st.differing} of ${st.total} pixels drawn, ${st.colours} colours`);
    assert.ok(st.differing > 0.05 * st.total, 'more than 5% of the canvas is drawn');
    assert.ok(st.colours > 20, 'shaded pieces give many colours');
  });

  await check('interior toggle: red fracture faces go, then the canvas is empty without the boundary', async () => {
    await page.check('input[name=color][value=material]');
    await page.waitForFunction(() => window.shardmeshViewer.colorBy === 'material');
    const before = await redPixels();
    await page.uncheck('#show-interior');
    const s = await page.evaluate(() => window.shardmeshViewer);
    assert.equal(s.interiorVisible, false);
    const after = await redPixels();
    console.log(`     red pixels: ${before} with interior, ${after} without`);
    assert.ok(before > 500, 'fracture faces are drawn in red');
    assert.equal(after, 0);
    await page.uncheck('#show-boundary');
    await waitDrawn(page);
    const st = await pixelStats(page, await canvasShot(page), BG);
    assert.equal(st.differing, 0);
    await page.check('#show-interior');
    await page.check('#show-boundary');
    assert.ok((await redPixels()) > 500);
  });

  await check('particles as points (owner centroids)', async () => {
    await page.check('#show-particles');
    const s = await page.evaluate(() => window.shardmeshViewer);
    assert.equal(s.particleSource, 'owners');
    assert.ok(s.particles > 0);
  });
} finally {
  await browser.close().catch(() => {});
  if (server) await server.stop();
}

await check('live: view follows a demo writing into a folder made after it started', async () => {
  const liveDir = join(work, 'live');
  const live = await startView(shardmesh, liveDir, { args: ['--live', '--page', dist], exitAfter: 120 });
  const b = await launch({ width: 480, height: 360 });
  try {
    await b.page.goto(live.url);
    await b.page.waitForFunction(() => window.shardmeshViewer && window.shardmeshViewer.live, null, { timeout: 15000 });
    assert.equal(await b.page.evaluate(() => window.shardmeshViewer.frameCount), 0);
    await run(shardmesh, ['demo', '--frames', '6', '--out', liveDir]);
    await b.page.waitForFunction(() => window.shardmeshViewer.frameCount === 6 && window.shardmeshViewer.frame === 5,
      null, { timeout: 30000 });
    const s = await b.page.evaluate(() => window.shardmeshViewer);
    assert.equal(s.triangles, frames[5].boundary + frames[5].interior);  // the demo is deterministic
  } finally {
    await b.close().catch(() => {});
    await live.stop();
  }
});

console.log(`\nviewer_browser: ${passed} passed, ${failed} failed`);
process.exit(failed ? 1 : 0);
