// Node-only tests of the viewer's browser-free modules: the generated examples are closed and
// outward-wound, the OBJ reader handles the forms it claims, and job events of every shape
// fold into the same progress.

import { test } from 'node:test';
import assert from 'node:assert/strict';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

const stat = path.resolve(path.dirname(fileURLToPath(import.meta.url)), '../../web/static');
const { EXAMPLES, exampleObj } = await import(path.join(stat, 'shapes.js'));
const { parseObj } = await import(path.join(stat, 'obj.js'));
globalThis.performance ??= { now: () => Date.now() };
const { fold } = await import(path.join(stat, 'job.js'));

test('every gallery example is closed, consistently wound outward, with the stated size', () => {
  for (const ex of EXAMPLES) {
    const m = parseObj(exampleObj(ex.id));
    const edges = new Map();
    let vol = 0;
    const p = (i) => [0, 1, 2].map((k) => m.positions[3 * i + k]);
    for (let f = 0; f < m.faceCount; f++) {
      const t = [0, 1, 2].map((k) => m.indices[3 * f + k]);
      for (let k = 0; k < 3; k++) {
        const key = `${t[k]},${t[(k + 1) % 3]}`;
        edges.set(key, (edges.get(key) ?? 0) + 1);
      }
      const [a, b, c] = t.map(p);
      vol += (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0]) + a[2] * (b[0] * c[1] - b[1] * c[0])) / 6;
    }
    for (const [key, n] of edges) {
      const [a, b] = key.split(',');
      assert.equal(n, 1, `${ex.id}: edge ${key} used twice`);
      assert.equal(edges.get(`${b},${a}`), 1, `${ex.id}: edge ${key} has no twin`);
    }
    assert.ok(vol > 0, `${ex.id}: outward winding gives a positive volume (${vol})`);
    const size = [0, 1, 2].map((k) => Math.round((m.bounds.max[k] - m.bounds.min[k]) * 1000));
    const stated = ex.label.match(/(\d+)/g).map(Number);
    for (const s of stated) assert.ok(size.includes(s), `${ex.id}: ${size} vs label ${ex.label}`);
  }
});

test('the OBJ reader takes v/vt/vn forms, negative indices and polygons, and refuses bad indices', () => {
  const m = parseObj('o a\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1 4//1\no b\nf -4/1 -3/2 -2/3\n');
  assert.equal(m.vertexCount, 4);
  assert.deepEqual([...m.indices], [0, 1, 2, 0, 2, 3, 0, 1, 2]);
  assert.deepEqual(m.groups.map((g) => [g.name, g.start, g.count]), [['a', 0, 6], ['b', 6, 3]]);
  assert.throws(() => parseObj('v 0 0 0\nf 1 2 3\n'), /out of range/);
  assert.throws(() => parseObj('v 0 nan 0\n'), /bad vertex/);
});

test('job events of every shape fold into the same state and stage progress', () => {
  const want = { sample: { done: 2, total: 4 } };
  for (const [data, type] of [
    [{ stage: 'sample', done: 2, total: 4 }, 'progress'],
    [{ progress: [{ stage: 'sample', done: 2, total: 4 }] }, 'message'],
    [{ Progress: [{ stage: 'sample', done: 2, total: 4 }] }, 'message'],
    [{ job_id: 'j', state: 'running', progress: { sample: { done: 2, total: 4 } } }, 'status'],
  ]) {
    const f = fold(data, type);
    assert.deepEqual(f.stages, want, JSON.stringify(data));
  }
  assert.equal(fold({ Done: { mesh_hash: 'm', params_hash: 'p' } }, 'message').state, 'done');
  assert.equal(fold({}, 'done').state, 'done');
  const failed = fold({ Failed: { reason: 'mesh has no volume' } }, 'message');
  assert.deepEqual([failed.state, failed.error], ['failed', 'mesh has no volume']);
  assert.equal(fold({ state: 'failed', error: { code: 'x', message: 'why' } }).error, 'why');
});
