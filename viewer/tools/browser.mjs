// Shared by the browser test (tests/viewer/browser_test.mjs) and the figures
// (viewer/tools/figures.mjs): Debian's headless Chromium driven by playwright-core, a
// `shardmesh view` server, and an independent reader of .glb triangle counts.
import { spawn } from 'node:child_process';
import { existsSync, mkdtempSync, readFileSync, rmSync } from 'node:fs';
import { createRequire } from 'node:module';
import { tmpdir } from 'node:os';
import { join } from 'node:path';

export const CHROMIUM = process.env.SHARDMESH_CHROMIUM || '/usr/bin/chromium';

// The closed network of the build machines refuses Chromium's background connections; these
// flags keep it quiet. SwiftShader gives WebGL without a GPU.
export const CHROMIUM_FLAGS = [
  '--headless', '--no-sandbox', '--disable-gpu', '--disable-quic', '--no-first-run',
  '--disable-background-networking', '--disable-component-update', '--disable-sync',
  '--use-angle=swiftshader', '--enable-unsafe-swiftshader', '--ignore-gpu-blocklist',
];

/** Launches Chromium with a new empty profile. Throws an Error saying what to install. */
export async function launch({ width = 1024, height = 768 } = {}) {
  if (!existsSync(CHROMIUM)) throw new Error(`${CHROMIUM} not found: install Debian's chromium (scripts/setup does)`);
  let chromium;
  try {
    chromium = createRequire(import.meta.url)('playwright-core').chromium;
  } catch (e) {
    throw new Error(`playwright-core not installed in viewer/node_modules: run scripts/setup (${e.message})`);
  }
  const profile = mkdtempSync(join(tmpdir(), 'shardmesh-chromium-'));
  const context = await chromium.launchPersistentContext(profile, {
    executablePath: CHROMIUM,
    headless: true,
    args: CHROMIUM_FLAGS,
    viewport: { width, height },
    deviceScaleFactor: 1,
  });
  const page = context.pages()[0] || (await context.newPage());
  const logs = [];
  page.on('console', (m) => logs.push(`${m.type()}: ${m.text()}`));
  page.on('pageerror', (e) => logs.push(`pageerror: ${e.message}`));
  return {
    context, page, logs,
    async close() {
      await context.close();
      rmSync(profile, { recursive: true, force: true });
    },
  };
}

/** Runs a command to completion; rejects with its output when it fails. */
export function run(cmd, args, { quiet = true } = {}) {
  return new Promise((resolve, reject) => {
    const p = spawn(cmd, args, { stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '';
    p.stdout.on('data', (d) => { out += d; if (!quiet) process.stdout.write(d); });
    p.stderr.on('data', (d) => { out += d; if (!quiet) process.stderr.write(d); });
    p.on('error', reject);
    p.on('close', (code) => (code === 0 ? resolve(out) : reject(new Error(`${cmd} ${args.join(' ')}: exit ${code}\n${out}`))));
  });
}

/**
 * Starts `shardmesh view DIR --port 0 ...` and waits for the address it prints.
 * Returns {url, proc, output(), stop()}. The server also stops by itself after `exitAfter` s.
 */
export function startView(shardmesh, dir, { args = [], exitAfter = 600 } = {}) {
  return new Promise((resolve, reject) => {
    const proc = spawn(shardmesh, ['view', dir, '--port', '0', '--exit-after', String(exitAfter), ...args],
      { stdio: ['ignore', 'pipe', 'pipe'] });
    let out = '';
    const timer = setTimeout(() => { proc.kill('SIGTERM'); reject(new Error(`view did not print an address:\n${out}`)); }, 20000);
    const onData = (d) => {
      out += d;
      const m = out.match(/http:\/\/127\.0\.0\.1:(\d+)\//);
      if (m) {
        clearTimeout(timer);
        resolve({
          url: m[0], proc, output: () => out,
          stop: () => new Promise((res) => {
            if (proc.exitCode !== null) return res(proc.exitCode);
            proc.once('exit', (c) => res(c));
            proc.kill('SIGTERM');
          }),
        });
      }
    };
    proc.stdout.on('data', onData);
    proc.stderr.on('data', onData);
    proc.on('error', (e) => { clearTimeout(timer); reject(e); });
    proc.on('exit', (c) => { clearTimeout(timer); reject(new Error(`view exited (${c}) before serving:\n${out}`)); });
  });
}

/** Triangle counts of a .glb read straight from its JSON chunk: {boundary, interior, vertices, frame}. */
export function glbCounts(file) {
  const b = readFileSync(file);
  if (b.readUInt32LE(0) !== 0x46546c67) throw new Error(`${file}: not a GLB`);
  const len = b.readUInt32LE(12);
  const j = JSON.parse(b.subarray(20, 20 + len).toString('utf8'));
  const out = { boundary: 0, interior: 0, vertices: 0, frame: j.scenes?.[0]?.extras?.frame ?? null };
  for (const node of j.nodes || []) {
    if (node.mesh === undefined) continue;
    for (const prim of j.meshes[node.mesh].primitives) {
      out[node.name === 'interior' ? 'interior' : 'boundary'] += j.accessors[prim.indices].count / 3;
      out.vertices = j.accessors[prim.attributes.POSITION].count;
    }
  }
  return out;
}

/** Waits until the page reports ready (or an error) and has drawn `minRenders` times. */
export async function waitReady(page, timeout = 60000) {
  await page.waitForFunction(() => window.shardmeshViewer && (window.shardmeshViewer.ready || window.shardmeshViewer.error),
    null, { timeout });
  const s = await page.evaluate(() => window.shardmeshViewer);
  if (s.error) throw new Error(`the page reports an error: ${s.error}`);
  return s;
}

/** Resolves once no draw is queued in the page and the browser has shown a frame since. */
export async function waitDrawn(page) {
  await page.waitForFunction(() => !window.shardmeshViewer.pending, null, { timeout: 30000 });
  await page.evaluate(() => new Promise((res) => requestAnimationFrame(() => requestAnimationFrame(res))));
}

/**
 * Decodes a PNG screenshot in the page and counts pixels unlike the background colour
 * (per-channel difference > 24). Returns {total, differing, colours} (colours: distinct
 * colours at 5-bit precision among the differing pixels).
 */
export async function pixelStats(page, png, bg) {
  return page.evaluate(async ({ b64, bg }) => {
    const img = new Image();
    img.src = `data:image/png;base64,${b64}`;
    await img.decode();
    const c = document.createElement('canvas');
    c.width = img.width;
    c.height = img.height;
    const g = c.getContext('2d');
    g.drawImage(img, 0, 0);
    const d = g.getImageData(0, 0, c.width, c.height).data;
    let differing = 0;
    const colours = new Set();
    for (let i = 0; i < d.length; i += 4) {
      if (Math.abs(d[i] - bg[0]) > 24 || Math.abs(d[i + 1] - bg[1]) > 24 || Math.abs(d[i + 2] - bg[2]) > 24) {
        differing += 1;
        colours.add(((d[i] >> 3) << 10) | ((d[i + 1] >> 3) << 5) | (d[i + 2] >> 3));
      }
    }
    return { total: d.length / 4, differing, colours: colours.size };
  }, { b64: png.toString('base64'), bg });
}

export function tempDir(prefix) { return mkdtempSync(join(tmpdir(), prefix)); }
