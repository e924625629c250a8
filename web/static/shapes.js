// Example parts generated client-side as OBJ text (metres, closed, outward-wound), uploaded
// exactly like a user's file. No three.js dependency, so node tests can import it too.

/** OBJ text from vertex triples and 0-based triangles. */
export function toObj(name, vertices, triangles) {
  const lines = [`# dnaas viewer example: ${name}`, `o ${name}`];
  for (const [x, y, z] of vertices) lines.push(`v ${fmt(x)} ${fmt(y)} ${fmt(z)}`);
  for (const [a, b, c] of triangles) lines.push(`f ${a + 1} ${b + 1} ${c + 1}`);
  return lines.join('\n') + '\n';
}

function fmt(v) {
  // Fixed precision keeps the text (and so the server's mesh hash) stable across browsers.
  const s = v.toFixed(7);
  return s === '-0.0000000' ? '0.0000000' : s;
}

/** Axis-aligned box centred on the origin. */
export function box(sx = 0.03, sy = 0.045, sz = 0.1) {
  const [x, y, z] = [sx / 2, sy / 2, sz / 2];
  const v = [
    [-x, -y, -z], [x, -y, -z], [x, y, -z], [-x, y, -z],
    [-x, -y, z], [x, -y, z], [x, y, z], [-x, y, z],
  ];
  const f = [
    [0, 2, 1], [0, 3, 2], // -z
    [4, 5, 6], [4, 6, 7], // +z
    [0, 1, 5], [0, 5, 4], // -y
    [1, 2, 6], [1, 6, 5], // +x
    [2, 3, 7], [2, 7, 6], // +y
    [3, 0, 4], [3, 4, 7], // -x
  ];
  return { name: 'box', vertices: v, triangles: f };
}

/** Cylinder along z, centred on the origin, `n` sides. */
export function cylinder(r = 0.02, h = 0.1, n = 48) {
  const v = [];
  for (let i = 0; i < n; i++) {
    const t = (2 * Math.PI * i) / n;
    v.push([r * Math.cos(t), r * Math.sin(t), -h / 2]);
  }
  for (let i = 0; i < n; i++) {
    const t = (2 * Math.PI * i) / n;
    v.push([r * Math.cos(t), r * Math.sin(t), h / 2]);
  }
  const bottom = v.push([0, 0, -h / 2]) - 1;
  const top = v.push([0, 0, h / 2]) - 1;
  const f = [];
  for (let i = 0; i < n; i++) {
    const j = (i + 1) % n;
    f.push([i, j, n + j], [i, n + j, n + i]); // side, outward
    f.push([bottom, j, i]); // bottom cap, facing -z
    f.push([top, n + i, n + j]); // top cap, facing +z
  }
  return { name: 'cylinder', vertices: v, triangles: f };
}

/** Icosphere of radius `r` with `subdivisions` loop splits. */
export function icosphere(r = 0.03, subdivisions = 2) {
  const p = (1 + Math.sqrt(5)) / 2;
  let v = [
    [-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0],
    [0, -1, p], [0, 1, p], [0, -1, -p], [0, 1, -p],
    [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1],
  ].map(unit);
  let f = [
    [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
    [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
    [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
    [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
  ];
  for (let s = 0; s < subdivisions; s++) {
    const mid = new Map();
    const m = (a, b) => {
      const key = a < b ? `${a},${b}` : `${b},${a}`;
      if (!mid.has(key)) {
        const [pa, pb] = [v[a], v[b]];
        mid.set(key, v.push(unit([pa[0] + pb[0], pa[1] + pb[1], pa[2] + pb[2]])) - 1);
      }
      return mid.get(key);
    };
    const next = [];
    for (const [a, b, c] of f) {
      const [ab, bc, ca] = [m(a, b), m(b, c), m(c, a)];
      next.push([a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]);
    }
    f = next;
  }
  v = v.map(([x, y, z]) => [x * r, y * r, z * r]);
  return { name: 'sphere', vertices: v, triangles: f };
}

function unit([x, y, z]) {
  const n = Math.hypot(x, y, z);
  return [x / n, y / n, z / n];
}

/**
 * L-bracket: the L profile (legs `a` along x and `b` along z, thickness `t`) in the xz plane,
 * extruded over y in [-d/2, d/2].
 */
export function lBracket(a = 0.06, b = 0.05, t = 0.012, d = 0.03) {
  // Profile counter-clockwise seen from -y (so x right, z up), star-shaped from corner 0.
  const prof = [[0, 0], [a, 0], [a, t], [t, t], [t, b], [0, b]];
  const n = prof.length;
  const v = [];
  for (const [x, z] of prof) v.push([x - a / 2, -d / 2, z - b / 2]); // front (y = -d/2)
  for (const [x, z] of prof) v.push([x - a / 2, d / 2, z - b / 2]); // back (y = +d/2)
  const f = [];
  for (let i = 1; i < n - 1; i++) {
    f.push([0, i, i + 1]); // front cap: CCW seen from -y, normal -y
    f.push([n, n + i + 1, n + i]); // back cap, normal +y
  }
  for (let i = 0; i < n; i++) {
    const j = (i + 1) % n;
    f.push([i, n + i, n + j], [i, n + j, j]);
  }
  return { name: 'l-bracket', vertices: v, triangles: f };
}

/** The gallery, in display order. */
export const EXAMPLES = [
  { id: 'box', label: 'Box 30×45×100 mm', make: () => box() },
  { id: 'cylinder', label: 'Cylinder Ø40×100 mm', make: () => cylinder() },
  { id: 'sphere', label: 'Icosphere Ø60 mm', make: () => icosphere() },
  { id: 'l-bracket', label: 'L-bracket 60×50×30 mm', make: () => lBracket() },
];

/** OBJ text of the gallery example `id`. */
export function exampleObj(id) {
  const ex = EXAMPLES.find((e) => e.id === id);
  if (!ex) throw new Error(`unknown example ${id}`);
  const s = ex.make();
  return toObj(s.name, s.vertices, s.triangles);
}
