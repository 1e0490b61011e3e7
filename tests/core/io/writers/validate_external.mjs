// Manual check of written files with independent readers (not part of CI, which has no npm
// packages): the Khronos glTF validator and three.js GLTFLoader for .glb, vtk.js's
// vtkXMLPolyDataReader for .vtp. In a scratch folder:
//   npm install gltf-validator three @kitware/vtk.js
//   NODE_PATH=$PWD/node_modules node <repo>/tests/core/io/writers/validate_external.mjs a.glb b.vtp ...
// Exit status 1 when the validator reports an error or warning or a reader fails.
import fs from 'fs';
import { createRequire } from 'module';
import path from 'path';

const require = createRequire(path.join(process.env.NODE_PATH || process.cwd(), 'x.js'));
const resolve = (m) => 'file://' + require.resolve(m);
let bad = 0;
for (const f of process.argv.slice(2)) {
  const buf = fs.readFileSync(f);
  const ab = buf.buffer.slice(buf.byteOffset, buf.byteOffset + buf.byteLength);
  if (f.endsWith('.glb')) {
    const validator = (await import(resolve('gltf-validator'))).default;
    const r = await validator.validateBytes(new Uint8Array(buf), { maxIssues: 20 });
    console.log(f, 'validator errors', r.issues.numErrors, 'warnings', r.issues.numWarnings, 'infos', r.issues.numInfos);
    for (const m of r.issues.messages.slice(0, 10)) console.log('   ', m.severity, m.code, m.pointer ?? '', m.message);
    if (r.issues.numErrors || r.issues.numWarnings) bad = 1;
    const { GLTFLoader } = await import(resolve('three/examples/jsm/loaders/GLTFLoader.js'));
    await new Promise((res) => new GLTFLoader().parse(ab, '', (g) => {
      console.log('    three.js userData', JSON.stringify(g.scene.userData));
      g.scene.traverse((o) => { if (o.isMesh) console.log('    mesh', o.name, 'vertices', o.geometry.attributes.position.count,
        'indices', o.geometry.index.count, 'attributes', Object.keys(o.geometry.attributes).join(',')); });
      res();
    }, (e) => { console.log('    three.js ERROR', e.message); bad = 1; res(); }));
  } else if (f.endsWith('.vtp')) {
    globalThis.Node = { ELEMENT_NODE: 1 };  // vtk.js's XML reader expects the DOM constant
    const reader = (await import(resolve('@kitware/vtk.js/IO/XML/XMLPolyDataReader.js'))).default.newInstance();
    if (!reader.parseAsArrayBuffer(ab)) { console.log(f, 'vtk.js could not parse'); bad = 1; continue; }
    const pd = reader.getOutputData(0);
    const names = (d) => d.getArrays().map((a) => `${a.getName()}(${a.getNumberOfComponents()}x${a.getNumberOfTuples()})`).join(',');
    console.log(f, 'vtk.js points', pd.getPoints().getNumberOfPoints(), 'polys', pd.getPolys().getNumberOfCells(),
      'point data', names(pd.getPointData()), 'cell data', names(pd.getCellData()), 'field data', names(pd.getFieldData()));
  } else {
    console.log(f, 'skipped: only .glb and .vtp are checked');
  }
}
process.exit(bad);
