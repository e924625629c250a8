//! Timing of the collide stage on an endstop-holder-like workload (72,704 faces).
//!
//! `cargo run --release -p planner --example collide_bench [GRASPS]`
//!
//! Loads `shared/meshes/dnaas_endstop_holder.obj` (284 faces) with a tiny private OBJ reader
//! (vertices welded by exact position, winding flipped outward when inward), subdivides it
//! 4× (72,704 faces), samples antipodal-ish grasps by ray casting, and times
//! `first_free_angle` (Exact and Discrete), crane grasps for six tables, a naive per-pose
//! DNaaS emulation, and parry's own convex-vs-TriMesh test as a baseline. Prints only.

use std::collections::BTreeMap;
use std::time::Instant;

use planner::collision::{TablePlane, approach_is_free, crane_angle, first_free_angle};
use planner::grasp::{approach_direction, grasp_rotation};
use planner::gripper::{GripperModel, GripperParams};
use planner::math::{Point3, Vec3, to_parry_point};
use planner::mesh::Mesh;
use planner::object::ObjectModel;
use planner::params::{Profile, Settings, SweepMode};
use planner::shapes::{cylinder, subdivide};
use rand::{Rng, SeedableRng};
use rayon::prelude::*;

const MESH: &str =
    concat!(env!("CARGO_MANIFEST_DIR"), "/../../shared/meshes/dnaas_endstop_holder.obj");

fn load_obj(text: &str) -> Result<Mesh, String> {
    let mut raw = Vec::new();
    let mut faces = Vec::new();
    for line in text.lines() {
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let c: Vec<f64> = it
                    .take(3)
                    .map(|t| t.parse().map_err(|e| format!("{t}: {e}")))
                    .collect::<Result<_, _>>()?;
                if c.len() != 3 {
                    return Err(format!("short vertex line {line:?}"));
                }
                raw.push(Point3::new(c[0], c[1], c[2]));
            }
            Some("f") => {
                let idx: Vec<usize> = it
                    .map(|t| {
                        let i = t.split('/').next().unwrap_or(t);
                        match i.parse::<usize>() {
                            Ok(i) if i >= 1 => Ok(i - 1),
                            _ => Err(format!("bad index {t:?}")),
                        }
                    })
                    .collect::<Result<_, _>>()?;
                if idx.len() < 3 || idx.iter().any(|&i| i >= raw.len()) {
                    return Err(format!("bad face line {line:?}"));
                }
                for k in 1..idx.len() - 1 {
                    faces.push([idx[0], idx[k], idx[k + 1]]);
                }
            }
            _ => {}
        }
    }
    // Weld identical positions.
    let mut ids: BTreeMap<[u64; 3], u32> = BTreeMap::new();
    let mut vertices = Vec::new();
    let remap: Vec<u32> = raw
        .iter()
        .map(|p| {
            let key = [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()];
            *ids.entry(key).or_insert_with(|| {
                vertices.push(*p);
                (vertices.len() - 1) as u32
            })
        })
        .collect();
    let mut faces: Vec<[u32; 3]> =
        faces.iter().map(|f| [remap[f[0]], remap[f[1]], remap[f[2]]]).collect();
    let mut m = Mesh { vertices, faces: faces.clone() };
    let vol: f64 = (0..m.faces.len())
        .map(|f| {
            let [a, b, c] = m.triangle(f);
            a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
        })
        .sum();
    if vol < 0.0 {
        for f in &mut faces {
            f.swap(1, 2);
        }
        m.faces = faces;
    }
    Ok(m)
}

struct G {
    center: Point3,
    axis: Vec3,
}

fn sample_grasps(obj: &ObjectModel, n: usize, width: f64) -> Vec<G> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1);
    let mut cum = Vec::with_capacity(obj.face_count());
    let mut acc = 0.0;
    for a in obj.areas() {
        acc += a;
        cum.push(acc);
    }
    let mut out = Vec::new();
    let mut tries = 0;
    while out.len() < n && tries < 100 * n {
        tries += 1;
        let t = rng.random_range(0.0..acc);
        let f = cum.partition_point(|&c| c < t).min(cum.len() - 1) as u32;
        let (mut u, mut v): (f64, f64) = (rng.random(), rng.random());
        if u + v > 1.0 {
            (u, v) = (1.0 - u, 1.0 - v);
        }
        let p = obj.surface_point(f, u, v);
        let n = obj.normal(f);
        let Some(hit) = obj.cast(&(p - n * 1e-6), &-n, width) else { continue };
        if hit.distance < 1e-4 {
            continue;
        }
        let q = hit.point;
        out.push(G { center: nalgebra::center(&p, &q), axis: (q - p).normalize() });
    }
    out
}

/// Best wall time of `reps` runs of `f` (seconds) and its last result: the machine is shared.
fn best_of<T>(reps: usize, mut f: impl FnMut() -> T) -> (f64, T) {
    let mut best = f64::INFINITY;
    let mut out = None;
    for _ in 0..reps {
        let t = Instant::now();
        let r = f();
        best = best.min(t.elapsed().as_secs_f64());
        out = Some(r);
    }
    (best, out.unwrap()) // ok: reps >= 1
}

fn angle_index(theta: Option<f64>, n: usize) -> usize {
    match theta {
        Some(t) => (t / std::f64::consts::TAU * n as f64).round() as usize + 1,
        None => n,
    }
}

fn main() {
    let n_grasps: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(200);
    let base =
        match std::fs::read_to_string(MESH).map_err(|e| e.to_string()).and_then(|t| load_obj(&t)) {
            Ok(m) => m,
            Err(e) => {
                println!("({e})");
                println!("SKIP: ../shared/meshes absent; using a 284-face cylinder instead");
                cylinder(0.015, 0.1, 71)
            }
        };
    let mut mesh = base;
    for _ in 0..4 {
        mesh = subdivide(&mesh);
    }
    let t0 = Instant::now();
    let obj = match ObjectModel::new(&mesh) {
        Ok(o) => o,
        Err(e) => {
            println!("cannot index the mesh: {e}");
            return;
        }
    };
    println!(
        "mesh: {} faces, {} vertices; ObjectModel::new {:.1} ms",
        mesh.faces.len(),
        mesh.vertices.len(),
        t0.elapsed().as_secs_f64() * 1e3
    );
    let params = GripperParams::default();
    let gripper = GripperModel::new(&params);
    let grasps = sample_grasps(&obj, n_grasps, params.width);
    println!("grasps: {}", grasps.len());

    let exact = Settings::for_profile(Profile::Default);
    let discrete = Settings::for_profile(Profile::Dnaas);
    let pool2 = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap(); // ok: no global state
    for (name, s) in [("Exact", &exact), ("Discrete 5 mm", &discrete)] {
        // Warm-up, then time single-threaded.
        let _ = first_free_angle(&obj, &gripper, &grasps[0].center, &grasps[0].axis, s);
        let (dt, res) = best_of(5, || {
            grasps
                .iter()
                .map(|g| first_free_angle(&obj, &gripper, &g.center, &g.axis, s))
                .collect::<Vec<Option<f64>>>()
        });
        let checks: usize = res.iter().map(|r| angle_index(*r, s.approach_angles)).sum();
        let free = res.iter().filter(|r| r.is_some()).count();
        let (dt2, res2) = best_of(5, || {
            pool2.install(|| {
                grasps
                    .par_iter()
                    .map(|g| first_free_angle(&obj, &gripper, &g.center, &g.axis, s))
                    .collect::<Vec<Option<f64>>>()
            })
        });
        assert_eq!(res, res2);
        println!(
            "{name:>14}: {} grasps, {free} with a free angle, {checks} approach checks; \
             1 thread {:.1} ms ({:.1} us/grasp, {:.2} us/check); 2 threads {:.1} ms",
            grasps.len(),
            dt * 1e3,
            dt * 1e6 / grasps.len() as f64,
            dt * 1e6 / checks as f64,
            dt2 * 1e3
        );
    }

    // Per-check cost on a fixed set of 20 angles per grasp (free and colliding mixed).
    for (name, s) in [("Exact", &exact), ("Discrete 5 mm", &discrete)] {
        let (dt, free) = best_of(5, || {
            let mut free = 0;
            for g in &grasps {
                for k in 0..20 {
                    let th = std::f64::consts::TAU * k as f64 / 20.0;
                    free += approach_is_free(&obj, &gripper, &g.center, &g.axis, th, s) as usize;
                }
            }
            free
        });
        let n = grasps.len() * 20;
        println!(
            "{name:>14}: fixed 20 angles: {n} checks ({free} free), {:.2} us/check",
            dt * 1e6 / n as f64
        );
    }

    // Free and colliding checks apart (no hints: each check on its own).
    let cases: Vec<(usize, f64, bool)> = grasps
        .iter()
        .enumerate()
        .flat_map(|(i, g)| {
            let exact = &exact;
            let gripper = &gripper;
            let obj = &obj;
            (0..20).map(move |k| {
                let th = std::f64::consts::TAU * k as f64 / 20.0;
                (i, th, approach_is_free(obj, gripper, &g.center, &g.axis, th, exact))
            })
        })
        .collect();
    for (name, s) in [("Exact", &exact), ("Discrete 5 mm", &discrete)] {
        for want in [true, false] {
            let sel: Vec<_> = cases.iter().filter(|c| c.2 == want).collect();
            let (dt, ()) = best_of(5, || {
                for &&(i, th, _) in &sel {
                    let g = &grasps[i];
                    let free = approach_is_free(&obj, &gripper, &g.center, &g.axis, th, s);
                    assert_eq!(free, want);
                }
            });
            println!(
                "{name:>14}: {} checks: {:.2} us/check",
                if want { "free" } else { "colliding" },
                dt * 1e6 / sel.len() as f64
            );
        }
    }
    let pose_only = Settings { approach_distance: 0.0, sweep: SweepMode::Exact, ..exact.clone() };
    for want in [true, false] {
        let sel: Vec<_> = cases.iter().filter(|c| c.2 == want).collect();
        let (dt, ()) = best_of(5, || {
            for &&(i, th, _) in &sel {
                let g = &grasps[i];
                let x = approach_direction(&g.axis, th);
                let free = (0..=20).all(|k| {
                    let c = g.center - x * (0.005 * k as f64);
                    approach_is_free(&obj, &gripper, &c, &g.axis, th, &pose_only)
                });
                assert_eq!(free, want);
            }
        });
        println!(
            "naive 21 poses: {} checks: {:.2} us/check",
            if want { "free" } else { "colliding" },
            dt * 1e6 / sel.len() as f64
        );
    }

    // Crane grasps on six axis-aligned tables (±x, ±y, ±z), for the free grasps.
    let tables: Vec<TablePlane> =
        [Vec3::x(), -Vec3::x(), Vec3::y(), -Vec3::y(), Vec3::z(), -Vec3::z()]
            .iter()
            .map(|up| {
                let low =
                    mesh.vertices.iter().map(|v| up.dot(&v.coords)).fold(f64::INFINITY, f64::min);
                TablePlane::new(*up, low - exact.table_offset)
            })
            .collect();
    for (name, s) in [("Exact", &exact), ("Discrete 5 mm", &discrete)] {
        let (dt, (tried, found)) = best_of(5, || {
            let (mut tried, mut found) = (0, 0);
            for g in &grasps {
                for tab in &tables {
                    tried += 1;
                    found +=
                        crane_angle(&obj, &gripper, &g.center, &g.axis, tab, s).is_some() as usize;
                }
            }
            (tried, found)
        });
        println!(
            "{name:>14}: crane: {tried} (grasp, table) pairs, {found} crane grasps, {:.1} ms total",
            dt * 1e3
        );
    }

    let subset = &grasps[..grasps.len().min(50)];
    // parry baseline: swept hull of each part as a ConvexPolyhedron vs the TriMesh
    // (surface only, no containment probe).
    use parry3d::math::Isometry;
    use parry3d::query::intersection_test;
    use parry3d::shape::ConvexPolyhedron;
    let verts = mesh.vertices.iter().map(to_parry_point).collect();
    let parry_mesh = parry3d::shape::TriMesh::new(verts, mesh.faces.clone()).unwrap(); // ok: a loaded mesh has faces
    let t = Instant::now();
    let mut checks = 0;
    let mut free = 0;
    let mut disagree = 0;
    for g in subset {
        for k in 0..20 {
            let th = std::f64::consts::TAU * k as f64 / 20.0;
            let r = grasp_rotation(&g.axis, th);
            let x = r.column(0).into_owned();
            checks += 1;
            let hit = gripper.parts().iter().any(|part| {
                let pts: Vec<_> = part
                    .vertices()
                    .iter()
                    .flat_map(|v| {
                        let p = g.center + r * v.coords;
                        [to_parry_point(&p), to_parry_point(&(p - x * 0.1))]
                    })
                    .collect();
                let hull = ConvexPolyhedron::from_convex_hull(&pts).unwrap(); // ok: 16 non-coplanar points
                intersection_test(&Isometry::identity(), &hull, &Isometry::identity(), &parry_mesh)
                    .unwrap()
            });
            free += !hit as usize;
            let ours = approach_is_free(&obj, &gripper, &g.center, &g.axis, th, &exact);
            if ours == hit {
                disagree += 1;
            }
        }
    }
    let dt = t.elapsed().as_secs_f64();
    println!(
        "parry ConvexPolyhedron x3: {:.2} us/check ({free}/{checks} free; {disagree} differ from Exact)",
        dt * 1e6 / checks as f64
    );
}
