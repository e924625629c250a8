//! Mass properties of a mesh at unit density: volume, centre of mass, inertia tensor about
//! the centre of mass, principal axes and moments.
//!
//! Closed meshes: exact integrals over the signed tetrahedra spanned by each face and the
//! bounding-box centre (the choice of apex cancels for a closed surface; the box centre keeps
//! round-off small). Every integral is multiplied by the sign of the total signed volume, so
//! the result does not depend on a global winding flip (dexnet-algorithms §2.2).
//!
//! Open meshes ([`ComSource::BoundingBoxCentre`]): the centre of mass is the bounding-box
//! centre (Dex-Net's fallback). The volume and inertia are those of the solid obtained by
//! joining every face to that centre (as if each hole were capped by a cone to it). This is
//! a fair estimate when the holes are small; when it is under 0.1 % of the bounding-box
//! volume (a sheet, a flat or degenerate mesh) it is not meaningful and the volume,
//! inertia and moments are reported as 0, with the principal axes taken from the vertex
//! covariance instead.
//!
//! Principal axes are the eigenvectors of the covariance `∫ (x - c)(x - c)ᵀ dV`, as the
//! columns of `principal_axes`, sorted by **decreasing covariance** (so increasing moment of
//! inertia: column 0 is the long axis), unit length and right-handed (column 2 = column 0 ×
//! column 1). Signs are fixed so the largest-magnitude component of columns 0 and 1 is
//! positive. `principal_moments[k]` is the moment of inertia about column `k`.

use serde::{Deserialize, Serialize};

use crate::math::{Mat3, Point3, Vec3};
use crate::mesh::Mesh;

/// Where a centre of mass came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ComSource {
    /// Uniform density over the enclosed volume (closed mesh).
    Volumetric,
    /// The bounding-box centre (open mesh).
    BoundingBoxCentre,
    /// Given by the user (`--com`).
    User,
    /// The origin of the mesh file.
    FileOrigin,
    /// Open mesh: the centroid of the tetrahedra joining each face to the file origin
    /// (trimesh's `center_mass`, what DNaaS centred an open mesh on; [`cone_centroid`]).
    OpenCentroid,
}

/// Mass properties at unit density (see the module doc for the conventions).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MassProperties {
    /// Enclosed volume in m³ (an estimate, or 0, for open meshes).
    pub volume: f64,
    /// Centre of mass.
    #[serde(with = "arrays::point")]
    pub center_of_mass: Point3,
    /// Where `center_of_mass` came from.
    pub com_source: ComSource,
    /// Inertia tensor about `center_of_mass`, unit density (kg m² per kg/m³).
    #[serde(with = "arrays::matrix")]
    pub inertia: Mat3,
    /// Principal axes as columns: unit, right-handed, by decreasing covariance.
    #[serde(with = "arrays::matrix")]
    pub principal_axes: Mat3,
    /// Moments of inertia about the principal axes (increasing).
    #[serde(with = "arrays::vector")]
    pub principal_moments: Vec3,
}

/// An open mesh's capped volume below this fraction of its bounding-box volume is reported
/// as 0.
pub const MIN_OPEN_VOLUME_FRACTION: f64 = 1e-3;

/// Mass properties of `mesh`; `closed` is [`MeshReport::closed`](crate::mesh::MeshReport).
pub fn mass_properties(mesh: &Mesh, closed: bool) -> MassProperties {
    let Some((lo, hi)) = mesh.bounds() else {
        return from_covariance(
            0.0,
            Point3::origin(),
            ComSource::BoundingBoxCentre,
            Mat3::zeros(),
            None,
        );
    };
    let r = nalgebra::center(&lo, &hi);
    let (six_v, first, second) = cone_sums(mesh, &r);
    let sign = if six_v < 0.0 { -1.0 } else { 1.0 };
    let volume = six_v.abs() / 6.0;
    let about_r = second * (sign / 120.0);
    if closed && volume > 0.0 {
        let offset = first / (4.0 * six_v);
        let cov = about_r - volume * offset * offset.transpose();
        return from_covariance(volume, r + offset, ComSource::Volumetric, cov, None);
    }
    let ext = hi - lo;
    let box_volume = ext.x * ext.y * ext.z;
    if volume > 0.0 && volume >= MIN_OPEN_VOLUME_FRACTION * box_volume {
        return from_covariance(volume, r, ComSource::BoundingBoxCentre, about_r, None);
    }
    let n = mesh.vertices.len() as f64;
    let mean = mesh.vertices.iter().fold(Vec3::zeros(), |acc, p| acc + p.coords) / n;
    let vcov = mesh
        .vertices
        .iter()
        .map(|p| (p.coords - mean) * (p.coords - mean).transpose())
        .fold(Mat3::zeros(), |acc, m| acc + m)
        / n;
    from_covariance(0.0, r, ComSource::BoundingBoxCentre, Mat3::zeros(), Some(vcov))
}

/// The centroid of the signed tetrahedra joining each face of `mesh` to the file origin,
/// or `None` when their volumes cancel (below 1e-12 of the bounding box's). For a closed mesh
/// this is the volumetric centre of mass (the apex cancels); for an open one it depends on
/// where the origin is, and is what trimesh's `center_mass` gives (DNaaS's choice).
pub fn cone_centroid(mesh: &Mesh) -> Option<Point3> {
    let (lo, hi) = mesh.bounds()?;
    let (six_v, first, _) = cone_sums(mesh, &Point3::origin());
    let ext = hi - lo;
    let scale = (ext.x * ext.y * ext.z).abs();
    if !(six_v.abs() / 6.0 > 1e-12 * scale && six_v.is_finite()) {
        return None;
    }
    Some(Point3::from(first / (4.0 * six_v)))
}

/// The sums over the tetrahedra joining each face to `apex` (coordinates relative to it):
/// six times the signed volume `Σ d`, `Σ d (a + b + c)` and `Σ d (aaᵀ + bbᵀ + ccᵀ + ssᵀ)`,
/// with `d = a · (b × c)` and `s = a + b + c`.
fn cone_sums(mesh: &Mesh, apex: &Point3) -> (f64, Vec3, Mat3) {
    let mut six_v = 0.0;
    let mut first = Vec3::zeros();
    let mut second = Mat3::zeros();
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.triangle(f).map(|p| p - apex);
        let d = a.dot(&b.cross(&c));
        let s = a + b + c;
        six_v += d;
        first += d * s;
        second +=
            d * (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose());
    }
    (six_v, first, second)
}

impl MassProperties {
    /// The covariance `∫ (x - c)(x - c)ᵀ dV` about the centre of mass (from the inertia:
    /// `C = tr(I)/2 · 1 - I`).
    pub fn covariance(&self) -> Mat3 {
        Mat3::identity() * (self.inertia.trace() / 2.0) - self.inertia
    }

    /// The same body with the centre of mass moved to `com` (a user override or the file
    /// origin): the inertia, axes and moments are re-taken about `com` (parallel axes).
    pub fn with_center_of_mass(&self, com: Point3, source: ComSource) -> MassProperties {
        let d = self.center_of_mass - com;
        let cov = self.covariance() + self.volume * d * d.transpose();
        let axes_from = (self.volume == 0.0).then_some(self.principal_axes);
        let mut out = from_covariance(self.volume, com, source, cov, None);
        if let Some(axes) = axes_from {
            out.principal_axes = axes; // nothing to re-derive them from
        }
        out
    }
}

/// Assembles the properties from the covariance about `com`. `axes_from` overrides the
/// matrix the principal axes are taken from (the vertex covariance of a sheet).
fn from_covariance(
    volume: f64,
    com: Point3,
    source: ComSource,
    cov: Mat3,
    axes_from: Option<Mat3>,
) -> MassProperties {
    let cov = (cov + cov.transpose()) / 2.0;
    let inertia = Mat3::identity() * cov.trace() - cov;
    let (axes, variances) = principal(&axes_from.unwrap_or(cov));
    let moments = if axes_from.is_some() {
        Vec3::zeros()
    } else {
        Vec3::from_fn(|k, _| cov.trace() - variances[k])
    };
    MassProperties {
        volume,
        center_of_mass: com,
        com_source: source,
        inertia,
        principal_axes: axes,
        principal_moments: moments,
    }
}

/// Eigenvectors of a symmetric matrix as right-handed columns, by decreasing eigenvalue,
/// with the sign convention of the module doc; and the sorted eigenvalues.
fn principal(m: &Mat3) -> (Mat3, Vec3) {
    let eig = nalgebra::SymmetricEigen::new(*m);
    let mut idx = [0usize, 1, 2];
    idx.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]).then(i.cmp(&j)));
    let canonical = |v: Vec3| {
        let n = v.norm();
        let v = if n > 0.0 && n.is_finite() { v / n } else { Vec3::zeros() };
        let k = v.iamax();
        if v[k] < 0.0 { -v } else { v }
    };
    let mut e0 = canonical(eig.eigenvectors.column(idx[0]).into_owned());
    let mut e1 = canonical(eig.eigenvectors.column(idx[1]).into_owned());
    if e0 == Vec3::zeros() || e1 == Vec3::zeros() || e0.cross(&e1).norm() < 0.5 {
        (e0, e1) = (Vec3::x(), Vec3::y()); // a non-finite input: fall back to the frame
    }
    let e2 = e0.cross(&e1).normalize();
    let axes = Mat3::from_columns(&[e0, e1, e2]);
    (axes, Vec3::new(eig.eigenvalues[idx[0]], eig.eigenvalues[idx[1]], eig.eigenvalues[idx[2]]))
}

/// serde adapters: points and vectors as `[x, y, z]`, matrices as rows `[[..], [..], [..]]`.
mod arrays {
    pub(super) mod point {
        use crate::math::Point3;
        use serde::{Deserialize, Deserializer, Serialize, Serializer};
        pub(crate) fn serialize<S: Serializer>(p: &Point3, s: S) -> Result<S::Ok, S::Error> {
            [p.x, p.y, p.z].serialize(s)
        }
        pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Point3, D::Error> {
            let [x, y, z] = <[f64; 3]>::deserialize(d)?;
            Ok(Point3::new(x, y, z))
        }
    }
    pub(super) mod vector {
        use crate::math::Vec3;
        use serde::{Deserialize, Deserializer, Serialize, Serializer};
        pub(crate) fn serialize<S: Serializer>(v: &Vec3, s: S) -> Result<S::Ok, S::Error> {
            [v.x, v.y, v.z].serialize(s)
        }
        pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec3, D::Error> {
            let [x, y, z] = <[f64; 3]>::deserialize(d)?;
            Ok(Vec3::new(x, y, z))
        }
    }
    pub(super) mod matrix {
        use crate::math::Mat3;
        use serde::{Deserialize, Deserializer, Serialize, Serializer};
        pub(crate) fn serialize<S: Serializer>(m: &Mat3, s: S) -> Result<S::Ok, S::Error> {
            let rows: [[f64; 3]; 3] = std::array::from_fn(|i| std::array::from_fn(|j| m[(i, j)]));
            rows.serialize(s)
        }
        pub(crate) fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Mat3, D::Error> {
            let rows = <[[f64; 3]; 3]>::deserialize(d)?;
            Ok(Mat3::from_fn(|i, j| rows[i][j]))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{cuboid, icosphere};

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + b.abs())
    }

    #[test]
    fn box_inertia_matches_the_formula_and_is_winding_and_translation_invariant() {
        let (a, b, c) = (1.0, 2.0, 3.0);
        let mut m = cuboid(a, b, c);
        for v in &mut m.vertices {
            *v += Vec3::new(10.0, -5.0, 2.0);
        }
        let p = mass_properties(&m, true);
        let v = a * b * c;
        assert!(close(p.volume, v, 1e-12));
        assert!((p.center_of_mass - Point3::new(10.0, -5.0, 2.0)).norm() < 1e-12);
        assert_eq!(p.com_source, ComSource::Volumetric);
        let want =
            [v * (b * b + c * c) / 12.0, v * (a * a + c * c) / 12.0, v * (a * a + b * b) / 12.0];
        for (k, w) in want.iter().enumerate() {
            assert!(close(p.inertia[(k, k)], *w, 1e-12), "{k}: {}", p.inertia);
        }
        assert!((p.inertia - Mat3::from_diagonal(&p.inertia.diagonal())).norm() < 1e-12);
        // Long axis (z, c = 3) first, then y, then x; moments increasing.
        assert!((p.principal_axes.column(0) - Vec3::z()).norm() < 1e-9, "{}", p.principal_axes);
        assert!((p.principal_axes.column(1) - Vec3::y()).norm() < 1e-9);
        assert!(p.principal_axes.determinant() > 0.999);
        assert!(close(p.principal_moments[0], want[2], 1e-12));
        assert!(close(p.principal_moments[2], want[0], 1e-12));
        for f in &mut m.faces {
            f.swap(1, 2);
        }
        let q = mass_properties(&m, true);
        assert!(close(q.volume, p.volume, 1e-12));
        assert!((q.center_of_mass - p.center_of_mass).norm() < 1e-12);
        assert!((q.inertia - p.inertia).norm() < 1e-12);
    }

    #[test]
    fn sphere_inertia_approaches_two_fifths() {
        let p = mass_properties(&icosphere(1.0, 4), true);
        let exact = 2.0 / 5.0 * p.volume; // 2/5 m r², m = volume
        for k in 0..3 {
            assert!(close(p.principal_moments[k], exact, 2e-3), "{}", p.principal_moments);
        }
    }

    #[test]
    fn open_meshes_use_the_box_centre_and_a_capped_volume() {
        let mut m = cuboid(1.0, 1.0, 1.0);
        for v in &mut m.vertices {
            v.z += 0.5;
        }
        m.faces.drain(2..4); // remove the +z face
        let p = mass_properties(&m, false);
        assert_eq!(p.com_source, ComSource::BoundingBoxCentre);
        assert_eq!(p.center_of_mass, Point3::new(0.0, 0.0, 0.5));
        assert!(close(p.volume, 5.0 / 6.0, 1e-12), "{}", p.volume);
        // A flat square: no volume, axes from the vertices.
        let sheet = Mesh {
            vertices: vec![
                Point3::new(0.0, 0.0, 0.0),
                Point3::new(2.0, 0.0, 0.0),
                Point3::new(2.0, 1.0, 0.0),
                Point3::new(0.0, 1.0, 0.0),
            ],
            faces: vec![[0, 1, 2], [0, 2, 3]],
        };
        let p = mass_properties(&sheet, false);
        assert_eq!(p.volume, 0.0);
        assert_eq!(p.principal_moments, Vec3::zeros());
        assert!((p.principal_axes.column(0) - Vec3::x()).norm() < 1e-9);
        assert!((p.principal_axes.column(2).abs() - Vec3::z()).norm() < 1e-9);
    }

    #[test]
    fn moving_the_com_uses_parallel_axes_and_serde_round_trips() {
        let p = mass_properties(&cuboid(1.0, 2.0, 3.0), true);
        let q = p.with_center_of_mass(Point3::new(0.0, 0.0, 1.0), ComSource::User);
        // I_xx about a point 1 m up the z axis gains V * 1².
        assert!(close(q.inertia[(0, 0)], p.inertia[(0, 0)] + 6.0, 1e-12));
        assert!(close(q.inertia[(2, 2)], p.inertia[(2, 2)], 1e-12));
        assert_eq!(q.com_source, ComSource::User);
        let json = serde_json::to_string(&q).unwrap();
        assert!(json.contains("\"com_source\":\"user\""), "{json}");
        let back: MassProperties = serde_json::from_str(&json).unwrap();
        assert_eq!(back, q);
    }
}
