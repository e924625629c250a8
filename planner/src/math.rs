//! Math aliases: the rest of the crate names these, never nalgebra types directly.
//!
//! Planning geometry is `f64`. parry3d (the BVH, ray casts and convex-vs-mesh tests) is `f32`;
//! the conversions live here so the boundary is explicit.

/// Scalar type of all planning geometry.
pub type Real = f64;
/// A 3-vector.
pub type Vec3 = nalgebra::Vector3<Real>;
/// A point in 3-D.
pub type Point3 = nalgebra::Point3<Real>;
/// A 3x3 matrix.
pub type Mat3 = nalgebra::Matrix3<Real>;
/// A 4x4 homogeneous matrix.
pub type Mat4 = nalgebra::Matrix4<Real>;

/// parry3d's point type (`f32`).
pub type PPoint = parry3d::math::Point<f32>;
/// parry3d's vector type (`f32`).
pub type PVec = parry3d::math::Vector<f32>;

/// Converts a planning point to parry3d's `f32` point.
#[inline]
pub fn to_parry_point(p: &Point3) -> PPoint {
    PPoint::new(p.x as f32, p.y as f32, p.z as f32)
}

/// Converts a planning vector to parry3d's `f32` vector.
#[inline]
pub fn to_parry_vec(v: &Vec3) -> PVec {
    PVec::new(v.x as f32, v.y as f32, v.z as f32)
}

/// Converts a parry3d point back to the planning type.
#[inline]
pub fn from_parry_point(p: &PPoint) -> Point3 {
    Point3::new(p.x as Real, p.y as Real, p.z as Real)
}

/// Unit vector perpendicular to `v`, chosen deterministically (Dex-Net's convention:
/// `normalise(v_y, -v_x, 0)`, or `+x` when `v` is parallel to `z`).
#[inline]
pub fn dexnet_perpendicular(v: &Vec3) -> Vec3 {
    let t = Vec3::new(v.y, -v.x, 0.0);
    let n = t.norm();
    if n < 1e-12 { Vec3::x() } else { t / n }
}

/// Three words mixed into one: each multiplied by its own odd constant (which carries
/// every bit of it into the high bits), then XORed. A key for hash tables and buckets
/// (the even sampler's grid cells, the weld's buckets), not for resisting chosen inputs.
#[inline]
pub(crate) fn mix3([a, b, c]: [u64; 3]) -> u64 {
    a.wrapping_mul(0x9e37_79b9_7f4a_7c15)
        ^ b.wrapping_mul(0xc2b2_ae3d_27d4_eb4f)
        ^ c.wrapping_mul(0x1656_67b1_9e37_79f9)
}
