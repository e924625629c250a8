//! Generated analytic shapes used as test oracles and benchmark inputs: boxes, regular
//! tetrahedra, icospheres, cylinders, and 4-way subdivision of any mesh.
//!
//! Every shape is closed and wound counter-clockwise seen from outside.

use std::collections::BTreeMap;

use crate::math::{Point3, Vec3};
use crate::mesh::Mesh;

/// Axis-aligned box with side lengths `(a, b, c)` centred on the origin (12 triangles).
pub fn cuboid(a: f64, b: f64, c: f64) -> Mesh {
    let (x, y, z) = (a / 2.0, b / 2.0, c / 2.0);
    let vertices = vec![
        Point3::new(-x, -y, -z),
        Point3::new(x, -y, -z),
        Point3::new(x, y, -z),
        Point3::new(-x, y, -z),
        Point3::new(-x, -y, z),
        Point3::new(x, -y, z),
        Point3::new(x, y, z),
        Point3::new(-x, y, z),
    ];
    let faces = vec![
        [0, 2, 1],
        [0, 3, 2], // -z
        [4, 5, 6],
        [4, 6, 7], // +z
        [0, 1, 5],
        [0, 5, 4], // -y
        [3, 7, 6],
        [3, 6, 2], // +y
        [0, 4, 7],
        [0, 7, 3], // -x
        [1, 2, 6],
        [1, 6, 5], // +x
    ];
    Mesh { vertices, faces }
}

/// Regular tetrahedron with circumradius `r`, centroid at the origin.
pub fn regular_tetrahedron(r: f64) -> Mesh {
    let s = r / 3f64.sqrt();
    let vertices = vec![
        Point3::new(s, s, s),
        Point3::new(s, -s, -s),
        Point3::new(-s, s, -s),
        Point3::new(-s, -s, s),
    ];
    let faces = vec![[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]];
    Mesh { vertices, faces }
}

/// Icosphere of radius `r`: an icosahedron subdivided `level` times (20·4^level faces),
/// vertices projected onto the sphere.
pub fn icosphere(r: f64, level: u32) -> Mesh {
    let t = (1.0 + 5f64.sqrt()) / 2.0;
    let raw = [
        (-1.0, t, 0.0),
        (1.0, t, 0.0),
        (-1.0, -t, 0.0),
        (1.0, -t, 0.0),
        (0.0, -1.0, t),
        (0.0, 1.0, t),
        (0.0, -1.0, -t),
        (0.0, 1.0, -t),
        (t, 0.0, -1.0),
        (t, 0.0, 1.0),
        (-t, 0.0, -1.0),
        (-t, 0.0, 1.0),
    ];
    let vertices =
        raw.iter().map(|&(x, y, z)| Point3::from(Vec3::new(x, y, z).normalize() * r)).collect();
    let faces = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    let mut m = Mesh { vertices, faces };
    for _ in 0..level {
        m = subdivide(&m);
        for v in &mut m.vertices {
            *v = Point3::from(v.coords.normalize() * r);
        }
    }
    m
}

/// Closed cylinder of radius `r` and height `h` along `z`, centred on the origin, with
/// `sides` facets around (caps fanned from their centres).
pub fn cylinder(r: f64, h: f64, sides: u32) -> Mesh {
    let n = sides.max(3);
    let mut vertices = Vec::with_capacity(2 * n as usize + 2);
    for k in 0..n {
        let a = std::f64::consts::TAU * k as f64 / n as f64;
        vertices.push(Point3::new(r * a.cos(), r * a.sin(), -h / 2.0));
        vertices.push(Point3::new(r * a.cos(), r * a.sin(), h / 2.0));
    }
    let bottom = vertices.len() as u32;
    vertices.push(Point3::new(0.0, 0.0, -h / 2.0));
    let top = bottom + 1;
    vertices.push(Point3::new(0.0, 0.0, h / 2.0));
    let mut faces = Vec::with_capacity(4 * n as usize);
    for k in 0..n {
        let (b0, t0) = (2 * k, 2 * k + 1);
        let (b1, t1) = (2 * ((k + 1) % n), 2 * ((k + 1) % n) + 1);
        faces.push([b0, b1, t1]);
        faces.push([b0, t1, t0]);
        faces.push([bottom, b1, b0]);
        faces.push([top, t0, t1]);
    }
    Mesh { vertices, faces }
}

/// The benches' stand-in for the endstop holder when no real mesh is at hand: a closed
/// 71-sided cylinder 3 cm across and 6 cm tall, 284 faces like the endstop, so four
/// subdivisions give the same 72,704 faces.
pub fn bench_cylinder() -> Mesh {
    cylinder(0.015, 0.06, 71)
}

/// 4-way midpoint subdivision: every triangle becomes four; shared edges share midpoints.
/// The surface is unchanged (flat subdivision), so volume and hull are preserved.
pub fn subdivide(m: &Mesh) -> Mesh {
    let mut vertices = m.vertices.clone();
    let mut mids: BTreeMap<(u32, u32), u32> = BTreeMap::new();
    let mut mid = |a: u32, b: u32, vertices: &mut Vec<Point3>| -> u32 {
        let key = (a.min(b), a.max(b));
        *mids.entry(key).or_insert_with(|| {
            let p = nalgebra::center(&vertices[a as usize], &vertices[b as usize]);
            vertices.push(p);
            (vertices.len() - 1) as u32
        })
    };
    let mut faces = Vec::with_capacity(m.faces.len() * 4);
    for &[a, b, c] in &m.faces {
        let ab = mid(a, b, &mut vertices);
        let bc = mid(b, c, &mut vertices);
        let ca = mid(c, a, &mut vertices);
        faces.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    Mesh { vertices, faces }
}

/// Signed volume by the divergence theorem (positive for outward winding).
pub fn signed_volume(m: &Mesh) -> f64 {
    (0..m.faces.len())
        .map(|f| {
            let [a, b, c] = m.triangle(f);
            a.coords.dot(&b.coords.cross(&c.coords)) / 6.0
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volumes_match_the_formulas() {
        assert!((signed_volume(&cuboid(1.0, 2.0, 3.0)) - 6.0).abs() < 1e-12);
        let t = regular_tetrahedron(1.0);
        let edge = (t.vertices[0] - t.vertices[1]).norm();
        assert!((signed_volume(&t) - edge.powi(3) / (6.0 * 2f64.sqrt())).abs() < 1e-12);
        let s = icosphere(1.0, 4);
        assert_eq!(s.faces.len(), 20 * 256);
        let v = signed_volume(&s);
        assert!(v > 4.15 && v < 4.0 / 3.0 * std::f64::consts::PI, "{v}");
        let c = cylinder(0.02, 0.1, 32);
        let exact = 0.5 * 32.0 * 0.02f64.powi(2) * (std::f64::consts::TAU / 32.0).sin() * 0.1;
        assert!((signed_volume(&c) - exact).abs() < 1e-15);
    }

    #[test]
    fn subdivision_keeps_volume_and_multiplies_faces() {
        let b = cuboid(0.02, 0.04, 0.1);
        let s = subdivide(&subdivide(&b));
        assert_eq!(s.faces.len(), 12 * 16);
        assert!((signed_volume(&s) - signed_volume(&b)).abs() < 1e-15);
        // Euler characteristic of a closed genus-0 surface: V - E + F = 2, E = 3F/2.
        assert_eq!(
            s.vertices.len() as i64 - (3 * s.faces.len() / 2) as i64 + s.faces.len() as i64,
            2
        );
    }

    #[test]
    fn the_bench_cylinder_has_the_endstops_face_counts() {
        let mut m = bench_cylinder();
        assert_eq!(m.faces.len(), 284);
        for _ in 0..4 {
            m = subdivide(&m);
        }
        assert_eq!(m.faces.len(), 72_704);
    }
}
