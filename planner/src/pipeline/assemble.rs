//! Final merge: rank grasps by robust quality and build the [`GraspSet`].

use crate::grasp::{Grasp, approach_direction, grasp_pose};
use crate::output::{GraspOut, GraspSet, MeshInfo, MeshSummary, PoseOut, SCHEMA, Timings};
use crate::params::PlanParams;
use crate::pipeline::{CollideResult, PrepareOutput};
use crate::robust::RobustQuality;

/// Version of the planning algorithms; part of the params hash, so a cached grasp set made
/// by an older algorithm is never served for a newer one.
pub const ALGORITHM_VERSION: &str = "dnaas-rs/planner/3";

/// Hex BLAKE3 of the canonical encoding of the effective parameters (seed included).
pub fn params_hash(params: &PlanParams) -> String {
    let mut h = blake3::Hasher::new();
    h.update(ALGORITHM_VERSION.as_bytes());
    h.update(&[0]);
    // serde_json writes struct fields in declaration order: a canonical encoding.
    let json = serde_json::to_vec(params).unwrap_or_default(); // ok: plain data never fails
    h.update(&json);
    h.finalize().to_hex().to_string()
}

fn p3(p: &crate::math::Point3) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn v3(v: &crate::math::Vec3) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Builds the grasp set. `free[i] = (pool index, approach angle)` is grasp id `i`;
/// `qualities[i]` its robust quality; `collide` holds the collide results of the pool (any
/// order).
pub fn assemble(
    mesh: &MeshSummary,
    params: &PlanParams,
    prep: &PrepareOutput,
    pool: &[Grasp],
    collide: &[CollideResult],
    free: &[(u32, f64)],
    qualities: &[RobustQuality],
) -> GraspSet {
    let mut crane_lists: Vec<Vec<(u32, [f64; 3])>> = vec![Vec::new(); prep.poses.len()];
    let by_pool: std::collections::BTreeMap<u32, &CollideResult> =
        collide.iter().map(|c| (c.pool_index, c)).collect();
    let mut grasps: Vec<GraspOut> = Vec::with_capacity(free.len());
    for (id, ((pool_index, theta), q)) in free.iter().zip(qualities).enumerate() {
        let id = id as u32;
        let Some(g) = pool.get(*pool_index as usize) else { continue };
        if let Some(c) = by_pool.get(pool_index) {
            for (pose, approach) in &c.crane {
                if let Some(list) = crane_lists.get_mut(*pose as usize) {
                    list.push((id, *approach));
                }
            }
        }
        let pose = grasp_pose(&g.center, &g.axis, *theta);
        let mut rows = [[0.0; 4]; 4];
        for (r, row) in rows.iter_mut().enumerate() {
            for (c, cell) in row.iter_mut().enumerate() {
                *cell = pose[(r, c)];
            }
        }
        grasps.push(GraspOut {
            id,
            center: p3(&g.center),
            axis: v3(&g.axis),
            width: g.contact_width(),
            contacts: [p3(&g.contacts[0]), p3(&g.contacts[1])],
            normals: [v3(&g.normals[0]), v3(&g.normals[1])],
            approach: v3(&approach_direction(&g.axis, *theta)),
            pose: rows,
            quality: *q,
        });
    }
    grasps.sort_by(|a, b| b.quality.mean.total_cmp(&a.quality.mean).then(a.id.cmp(&b.id)));
    let stable_poses = prep
        .poses
        .iter()
        .zip(crane_lists)
        .enumerate()
        .map(|(i, (p, crane))| PoseOut {
            id: i as u32,
            probability: p.probability,
            rotation: p.rotation,
            translation: p.translation,
            crane_grasps: crane.iter().map(|c| c.0).collect(),
            crane_approaches: crane.iter().map(|c| c.1).collect(),
        })
        .collect();
    GraspSet {
        schema: SCHEMA.to_string(),
        mesh: MeshInfo {
            hash: mesh.hash.to_string(),
            vertices: mesh.vertices,
            faces: mesh.faces,
            closed: mesh.closed,
            volume: prep.mass.volume,
            center_of_mass: prep.com,
            com_source: format!("{:?}", prep.com_source),
            bounds: mesh.bounds,
            warnings: plan_warnings(mesh, params, &grasps, pool.len()),
        },
        params: params.clone(),
        params_hash: params_hash(params),
        stable_poses,
        grasps,
        timings_ms: Timings::default(),
    }
}

/// The loader's warnings, plus one when no grasp is usable because the part is larger than
/// the gripper opening in every direction (a mm file read as metres, or the wrong gripper),
/// and one when fewer grasps than requested are returned, with the stage that ran short:
/// the sampler (`candidates` antipodal pairs kept in all) or the collision check.
fn plan_warnings(
    mesh: &MeshSummary,
    params: &PlanParams,
    grasps: &[GraspOut],
    candidates: usize,
) -> Vec<String> {
    let mut w = mesh.warnings.clone();
    let [lo, hi] = mesh.bounds;
    let smallest = (0..3).map(|i| hi[i] - lo[i]).fold(f64::INFINITY, f64::min);
    let opening = params.gripper.width;
    if smallest > opening && grasps.iter().all(|g| g.quality.mean <= 0.0) {
        w.push(format!(
            "no grasp with positive quality: the part's smallest extent ({:.1} mm) exceeds the \
             gripper opening ({:.1} mm)",
            smallest * 1e3,
            opening * 1e3
        ));
    }
    let (asked, got) = (params.grasps, grasps.len());
    if got < asked {
        let why = if candidates < asked {
            format!(
                "candidates exhausted: the sampler found only {candidates} antipodal contact \
                 pairs that fit the {:.1} mm opening",
                opening * 1e3
            )
        } else {
            format!(
                "collisions: only {got} of the {candidates} candidates have an approach on which \
                 the gripper clears the part"
            )
        };
        w.push(format!("{got} of the {asked} requested grasps returned: {why}"));
    }
    w
}
