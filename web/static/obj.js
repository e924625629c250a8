// A small Wavefront OBJ reader for what the server sends (its canonical meshes and the gripper
// model): `v` and `f` records, `v/vt/vn` index forms, negative (relative) indices, polygons
// split as fans, `o` objects kept as groups. Everything else is ignored. Throws on indices
// that do not resolve, so a bad file is never drawn half right.

/**
 * @returns {{positions: Float32Array, indices: Uint32Array, groups: {name: string, start: number, count: number}[],
 *            bounds: {min: number[], max: number[]}, vertexCount: number, faceCount: number}}
 */
export function parseObj(text) {
  const pos = [];
  const idx = [];
  const groups = [];
  let group = null;
  const lines = text.split(/\r?\n/);
  for (let ln = 0; ln < lines.length; ln++) {
    const line = lines[ln].trim();
    if (line === '' || line[0] === '#') continue;
    const parts = line.split(/\s+/);
    const tag = parts[0];
    if (tag === 'v') {
      const x = Number(parts[1]);
      const y = Number(parts[2]);
      const z = Number(parts[3]);
      if (![x, y, z].every(Number.isFinite)) throw new Error(`OBJ line ${ln + 1}: bad vertex`);
      pos.push(x, y, z);
    } else if (tag === 'f') {
      const nv = pos.length / 3;
      const corner = parts.slice(1).map((tok) => {
        const i = parseInt(tok.split('/')[0], 10);
        const r = i < 0 ? nv + i : i - 1;
        if (!Number.isInteger(r) || r < 0 || r >= nv) {
          throw new Error(`OBJ line ${ln + 1}: face index ${tok} out of range`);
        }
        return r;
      });
      if (corner.length < 3) throw new Error(`OBJ line ${ln + 1}: face with < 3 vertices`);
      for (let k = 1; k + 1 < corner.length; k++) idx.push(corner[0], corner[k], corner[k + 1]);
    } else if (tag === 'o' || tag === 'g') {
      if (group) group.count = idx.length - group.start;
      group = { name: parts.slice(1).join(' '), start: idx.length, count: 0 };
      groups.push(group);
    }
  }
  if (group) group.count = idx.length - group.start;
  const min = [Infinity, Infinity, Infinity];
  const max = [-Infinity, -Infinity, -Infinity];
  for (let i = 0; i < pos.length; i += 3) {
    for (let k = 0; k < 3; k++) {
      min[k] = Math.min(min[k], pos[i + k]);
      max[k] = Math.max(max[k], pos[i + k]);
    }
  }
  return {
    positions: Float32Array.from(pos),
    indices: Uint32Array.from(idx),
    groups,
    bounds: { min, max },
    vertexCount: pos.length / 3,
    faceCount: idx.length / 3,
  };
}
