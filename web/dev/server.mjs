// A stand-in for the coordinator's HTTP API, for working on the viewer without a Rust build:
//   node web/dev/server.mjs [PORT] [GRASP_SET.json]
// Serves web/static and the three.js files like the coordinator does, keeps uploaded meshes
// in memory, and answers every job with the given grasp set (from `dnaas plan example:box
// --local`), re-labelled with the job's mesh hash. Progress events are simulated. Not used by
// the browser tests, which run against the real coordinator (tests/browser/run.sh).

import http from 'node:http';
import fs from 'node:fs';
import path from 'node:path';
import crypto from 'node:crypto';
import { fileURLToPath } from 'node:url';
import { parseObj } from '../static/obj.js';

const here = path.dirname(fileURLToPath(import.meta.url));
const web = path.resolve(here, '..');
const port = Number(process.argv[2] ?? 8090);
const canned = JSON.parse(fs.readFileSync(process.argv[3] ?? '/tmp/dnaas-box.json', 'utf8'));

const ASSETS = {
  '/assets/three.module.js': 'node_modules/three/build/three.module.js',
  '/assets/three.core.js': 'node_modules/three/build/three.core.js',
  '/assets/OrbitControls.js': 'node_modules/three/examples/jsm/controls/OrbitControls.js',
};
const TYPES = { '.html': 'text/html', '.js': 'text/javascript', '.css': 'text/css', '.json': 'application/json' };

const meshes = new Map(); // hash -> {text, faces, vertices}
const jobs = new Map(); // id -> {mesh, params, created, state, set}
const sets = new Map(); // `${mesh}/${params}` -> {set, job_id, created}

function send(res, status, body, type = 'application/json') {
  const data = typeof body === 'string' || Buffer.isBuffer(body) ? body : JSON.stringify(body);
  res.writeHead(status, { 'Content-Type': type, 'Cache-Control': 'no-store' });
  res.end(data);
}
const error = (res, status, code, message) => send(res, status, { error: { code, message } });

function body(req) {
  return new Promise((resolve, reject) => {
    const chunks = [];
    req.on('data', (c) => chunks.push(c));
    req.on('end', () => resolve(Buffer.concat(chunks)));
    req.on('error', reject);
  });
}

/** The gripper OBJ, a port of planner::gripper::GripperModel::to_obj. */
function gripperObj(q) {
  const w = Number(q.get('width') ?? 0.05);
  const l = Number(q.get('finger_length') ?? 0.05);
  const fx = Number(q.get('fingertip_thickness') ?? 0.01);
  const h = Number(q.get('fingertip_width') ?? 0.01) / 2;
  const o = Number(q.get('offset') ?? 0.01);
  const [tip, base] = [o, o - l];
  const [inner, tipOut, baseOut] = [w / 2, w / 2 + fx, w / 2 + 2 * fx];
  const [back, y] = [o - 1.5 * l, 0.6 * (4 * fx + w)];
  const parts = [
    ['finger_plus', [[base, inner], [tip, inner], [tip, tipOut], [base, baseOut]]],
    ['finger_minus', [[base, -baseOut], [tip, -tipOut], [tip, -inner], [base, -inner]]],
    ['palm', [[back, -y], [base, -y], [base, y], [back, y]]],
  ];
  const tris = [[0, 3, 2], [0, 2, 1], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]];
  const out = ['# dev stand-in gripper'];
  parts.forEach(([name, prof], k) => {
    out.push(`o ${name}`);
    for (let i = 0; i < 8; i++) out.push(`v ${prof[i % 4][0]} ${prof[i % 4][1]} ${i < 4 ? -h : h}`);
    for (const [a, b, c] of tris) out.push(`f ${8 * k + 1 + a} ${8 * k + 1 + b} ${8 * k + 1 + c}`);
  });
  return out.join('\n') + '\n';
}

function sse(res, job) {
  res.writeHead(200, { 'Content-Type': 'text/event-stream', 'Cache-Control': 'no-store' });
  const stages = [['prepare', 1], ['sample', 4], ['collide', 6], ['robust', 6]];
  let step = 0;
  const plan = stages.flatMap(([s, n]) => Array.from({ length: n }, (_, i) => [s, i + 1, n]));
  const timer = setInterval(() => {
    if (step < plan.length) {
      const [stage, done, total] = plan[step++];
      res.write(`event: progress\ndata: ${JSON.stringify({ stage, done, total })}\n\n`);
    } else {
      clearInterval(timer);
      job.state = 'done';
      res.write(`event: done\ndata: ${JSON.stringify({ job_id: job.id, state: 'done', params_hash: job.set.params_hash })}\n\n`);
      res.end();
    }
  }, 60);
  res.on('close', () => clearInterval(timer));
}

const server = http.createServer(async (req, res) => {
  const url = new URL(req.url, 'http://x');
  const p = url.pathname;
  const m = (re) => p.match(re);
  let g;
  try {
    if (req.method === 'GET' && (p === '/' || p === '/index.html')) {
      return send(res, 200, fs.readFileSync(path.join(web, 'static/index.html')), 'text/html');
    }
    if (req.method === 'GET' && ASSETS[p]) {
      return send(res, 200, fs.readFileSync(path.join(web, ASSETS[p])), 'text/javascript');
    }
    if (req.method === 'GET' && /^\/[\w.-]+$/.test(p) && fs.existsSync(path.join(web, 'static', p))) {
      return send(res, 200, fs.readFileSync(path.join(web, 'static', p)), TYPES[path.extname(p)] ?? 'application/octet-stream');
    }
    if (req.method === 'POST' && p === '/api/v1/meshes') {
      const text = (await body(req)).toString('utf8');
      let parsed;
      try {
        parsed = parseObj(text);
      } catch (e) {
        return error(res, 422, 'parse', e.message);
      }
      if (parsed.faceCount === 0) return error(res, 422, 'empty', 'the file has no faces');
      const hash = crypto.createHash('sha256').update(text).digest('hex');
      meshes.set(hash, { text, faces: parsed.faceCount, vertices: parsed.vertexCount });
      return send(res, 201, { mesh_hash: hash, vertices: parsed.vertexCount, faces: parsed.faceCount, closed: true, warnings: [] });
    }
    if (req.method === 'GET' && p === '/api/v1/meshes') {
      return send(res, 200, [...meshes].map(([hash, v]) => ({ hash, faces: v.faces, vertices: v.vertices })));
    }
    if (req.method === 'GET' && (g = m(/^\/api\/v1\/meshes\/(\w+)$/))) {
      const mesh = meshes.get(g[1]);
      return mesh ? send(res, 200, mesh.text, 'text/plain') : error(res, 404, 'not_found', 'no such mesh');
    }
    if (req.method === 'GET' && (g = m(/^\/api\/v1\/meshes\/(\w+)\/grasp-sets$/))) {
      return send(res, 200, [...sets].filter(([k]) => k.startsWith(g[1])).map(([k, v]) => ({ params_hash: k.split('/')[1], job_id: v.job_id, created: v.created })));
    }
    if (req.method === 'GET' && (g = m(/^\/api\/v1\/meshes\/(\w+)\/grasp-sets\/(\w+)$/))) {
      const s = sets.get(`${g[1]}/${g[2]}`);
      return s ? send(res, 200, s.set) : error(res, 404, 'not_found', 'no such grasp set');
    }
    if (req.method === 'POST' && p === '/api/v1/jobs') {
      const req1 = JSON.parse((await body(req)).toString('utf8'));
      if (!meshes.has(req1.mesh_hash)) return error(res, 404, 'not_found', 'unknown mesh_hash');
      const id = `job${jobs.size + 1}`;
      const set = structuredClone(canned);
      set.mesh.hash = req1.mesh_hash;
      set.params_hash = crypto.createHash('sha256').update(JSON.stringify(req1.params ?? {})).digest('hex');
      const job = { id, state: 'running', set };
      jobs.set(id, job);
      sets.set(`${req1.mesh_hash}/${set.params_hash}`, { set, job_id: id, created: new Date().toISOString() });
      return send(res, 202, { job_id: id });
    }
    if (req.method === 'GET' && (g = m(/^\/api\/v1\/jobs\/(\w+)(\/events|\/grasps)?$/))) {
      const job = jobs.get(g[1]);
      if (!job) return error(res, 404, 'not_found', 'no such job');
      if (g[2] === '/events') return sse(res, job);
      if (g[2] === '/grasps') return job.state === 'done' ? send(res, 200, job.set) : error(res, 409, 'not_done', 'job not done');
      return send(res, 200, { job_id: job.id, state: job.state, progress: {}, error: null });
    }
    if (req.method === 'GET' && p === '/api/v1/gripper') {
      return send(res, 200, gripperObj(url.searchParams), 'text/plain');
    }
    return error(res, 404, 'not_found', `no route ${req.method} ${p}`);
  } catch (e) {
    return error(res, 500, 'internal', String(e));
  }
});
server.listen(port, '127.0.0.1', () => console.log(`stand-in on http://127.0.0.1:${port}/`));
