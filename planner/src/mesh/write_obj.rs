//! Writing the canonical mesh as OBJ: `v x y z` lines with Rust's shortest round-trip `f64`
//! formatting, then `f a b c` lines (1-based). Loading the output back gives the same mesh
//! and hash.

use std::fmt::Write;

use super::Mesh;

impl Mesh {
    /// The mesh as OBJ text (a comment line, then `v` and `f` lines).
    pub fn to_obj(&self) -> String {
        let mut s = String::with_capacity(self.vertices.len() * 40 + self.faces.len() * 24 + 64);
        // Writing into a String cannot fail.
        let _ = writeln!(
            s,
            "# dnaas mesh: {} vertices, {} faces",
            self.vertices.len(),
            self.faces.len()
        );
        for v in &self.vertices {
            let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
        }
        for [a, b, c] in &self.faces {
            let _ = writeln!(s, "f {} {} {}", a + 1, b + 1, c + 1);
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use crate::math::Point3;
    use crate::mesh::Mesh;

    #[test]
    fn floats_are_written_exactly() {
        let m = Mesh {
            vertices: vec![
                Point3::new(0.1, -1e-300, 123456.789),
                Point3::new(1.0 / 3.0, 2.0, -0.0),
                Point3::new(f64::MIN_POSITIVE, 5e-324, 0.3),
            ],
            faces: vec![[0, 1, 2]],
        };
        let text = m.to_obj();
        let parsed: Vec<f64> = text
            .lines()
            .filter_map(|l| l.strip_prefix("v "))
            .flat_map(|l| l.split(' ').map(|t| t.parse::<f64>().unwrap()))
            .collect();
        let orig: Vec<f64> = m.vertices.iter().flat_map(|v| [v.x, v.y, v.z]).collect();
        assert_eq!(
            parsed.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            orig.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        assert!(text.ends_with("f 1 2 3\n"));
    }
}
