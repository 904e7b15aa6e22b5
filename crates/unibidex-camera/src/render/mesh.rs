//! Triangle meshes and the scene model they make up.

use super::RenderError;
use unibidex_core::{MAX_SCENE_BODIES, Pose};

/// A triangle mesh in a body's local frame, with one colour.
///
/// Triangles of a `closed` mesh wind counter-clockwise seen from outside (their normal
/// `(b − a) × (c − a)` points out of the body): the renderer skips the ones facing away from the
/// camera. Open meshes (planes, sheets) are drawn from both sides.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Vertex positions, m, in the body's frame.
    pub positions: Vec<[f32; 3]>,
    /// Triangles: indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
    /// Base colour, `RGB8` (shaded by the light).
    pub color: [u8; 3],
    /// The mesh bounds a solid and its triangles wind outward: back faces may be skipped.
    pub closed: bool,
}

impl Mesh {
    /// A mesh from vertices and triangles. Fails when an index is out of range or a position is
    /// not finite.
    pub fn new(
        positions: Vec<[f32; 3]>,
        triangles: Vec<[u32; 3]>,
        color: [u8; 3],
        closed: bool,
    ) -> Result<Self, RenderError> {
        if positions.iter().flatten().any(|v| !v.is_finite()) {
            return Err(RenderError::Mesh("a vertex position is not finite".into()));
        }
        let n = positions.len();
        if let Some(t) = triangles
            .iter()
            .find(|t| t.iter().any(|&i| i as usize >= n))
        {
            return Err(RenderError::Mesh(format!(
                "triangle {t:?} indexes past the {n} vertices"
            )));
        }
        Ok(Self {
            positions,
            triangles,
            color,
            closed,
        })
    }

    /// A box centred at the origin with the given half extents (closed, 12 triangles).
    pub fn cuboid(half: [f32; 3], color: [u8; 3]) -> Self {
        let [x, y, z] = half;
        let positions = vec![
            [-x, -y, -z],
            [x, -y, -z],
            [x, y, -z],
            [-x, y, -z],
            [-x, -y, z],
            [x, -y, z],
            [x, y, z],
            [-x, y, z],
        ];
        let triangles = vec![
            [0, 2, 1],
            [0, 3, 2], // −z
            [4, 5, 6],
            [4, 6, 7], // +z
            [0, 1, 5],
            [0, 5, 4], // −y
            [3, 7, 6],
            [3, 6, 2], // +y
            [0, 4, 7],
            [0, 7, 3], // −x
            [1, 2, 6],
            [1, 6, 5], // +x
        ];
        Self {
            positions,
            triangles,
            color,
            closed: true,
        }
    }

    /// A capsule around the segment `a`–`b` (a ball when they coincide): `around` segments
    /// about the axis (at least 3), `rings` rings per hemisphere (at least 1). Closed.
    pub fn capsule(
        a: [f32; 3],
        b: [f32; 3],
        radius: f32,
        around: u32,
        rings: u32,
        color: [u8; 3],
    ) -> Self {
        let (around, rings) = (around.max(3), rings.max(1));
        let a64 = a.map(f64::from);
        let b64 = b.map(f64::from);
        let d = sub(b64, a64);
        let len = dot(d, d).sqrt();
        let w = if len > 1e-9 {
            d.map(|x| x / len)
        } else {
            [0.0, 0.0, 1.0]
        };
        // Any unit vector not along w, then an orthonormal pair (u, v) across the axis.
        let pick = if w[0].abs() < 0.9 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 1.0, 0.0]
        };
        let u = cross(w, pick);
        let ul = dot(u, u).sqrt();
        let u = u.map(|x| x / ul);
        let v = cross(w, u);
        let r = f64::from(radius);
        let mut positions = Vec::new();
        let mut rings_idx: Vec<u32> = Vec::new();
        // Pole at a, rings from a's pole to its equator, then b's equator to its pole.
        let pt = |c: [f64; 3], phi: f64, th: f64, s: f64| {
            let (sp, cp) = phi.sin_cos();
            let (st, ct) = th.sin_cos();
            [0, 1, 2].map(|k| (c[k] + r * (cp * (ct * u[k] + st * v[k]) + s * sp * w[k])) as f32)
        };
        positions.push(pt(a64, std::f64::consts::FRAC_PI_2, 0.0, -1.0));
        let step = std::f64::consts::FRAC_PI_2 / f64::from(rings);
        let mut ring_list: Vec<([f64; 3], f64, f64)> = Vec::new();
        for i in (0..rings).rev() {
            ring_list.push((a64, f64::from(i) * step, -1.0));
        }
        for i in 0..rings {
            ring_list.push((b64, f64::from(i) * step, 1.0));
        }
        for (c, phi, s) in ring_list {
            rings_idx.push(positions.len() as u32);
            for j in 0..around {
                let th = std::f64::consts::TAU * f64::from(j) / f64::from(around);
                positions.push(pt(c, phi, th, s));
            }
        }
        let top = positions.len() as u32;
        positions.push(pt(b64, std::f64::consts::FRAC_PI_2, 0.0, 1.0));
        let mut triangles = Vec::new();
        let first = rings_idx[0];
        let last = rings_idx[rings_idx.len() - 1];
        for j in 0..around {
            let k = (j + 1) % around;
            triangles.push([0, first + j, first + k]);
            triangles.push([top, last + k, last + j]);
        }
        for pair in rings_idx.windows(2) {
            let (p, q) = (pair[0], pair[1]);
            for j in 0..around {
                let k = (j + 1) % around;
                triangles.push([p + j, q + j, q + k]);
                triangles.push([p + j, q + k, p + k]);
            }
        }
        let mut m = Self {
            positions,
            triangles,
            color,
            closed: true,
        };
        m.orient_convex();
        m
    }

    /// A horizontal rectangle `x0..x1 × y0..y1` at height `z` (open: seen from both sides).
    pub fn rectangle(x: [f32; 2], y: [f32; 2], z: f32, color: [u8; 3]) -> Self {
        Self {
            positions: vec![
                [x[0], y[0], z],
                [x[1], y[0], z],
                [x[1], y[1], z],
                [x[0], y[1], z],
            ],
            triangles: vec![[0, 1, 2], [0, 2, 3]],
            color,
            closed: false,
        }
    }

    /// Makes every triangle of a convex mesh wind outward (its normal pointing away from the
    /// centroid of the vertices) and marks the mesh closed. Degenerate triangles are removed.
    pub fn orient_convex(&mut self) {
        let n = self.positions.len().max(1) as f64;
        let mut c = [0.0f64; 3];
        for p in &self.positions {
            for k in 0..3 {
                c[k] += f64::from(p[k]) / n;
            }
        }
        let pos = &self.positions;
        self.triangles.retain_mut(|t| {
            let [a, b, cc] = t.map(|i| pos[i as usize].map(f64::from));
            let u = sub(b, a);
            let v = sub(cc, a);
            let nrm = cross(u, v);
            let len2 = dot(nrm, nrm);
            if len2 <= 1e-24 {
                return false;
            }
            let mid = [
                (a[0] + b[0] + cc[0]) / 3.0 - c[0],
                (a[1] + b[1] + cc[1]) / 3.0 - c[1],
                (a[2] + b[2] + cc[2]) / 3.0 - c[2],
            ];
            if dot(nrm, mid) < 0.0 {
                t.swap(1, 2);
            }
            true
        });
        self.closed = true;
    }

    /// The mesh moved by `pose` (for baking a part into its body's frame or a static mesh into
    /// the world).
    pub fn transformed(&self, pose: &Pose) -> Mesh {
        let positions = self
            .positions
            .iter()
            .map(|p| {
                let q = pose * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                [q.x as f32, q.y as f32, q.z as f32]
            })
            .collect();
        Mesh {
            positions,
            triangles: self.triangles.clone(),
            color: self.color,
            closed: self.closed,
        }
    }

    /// Appends another mesh of the same frame (the colour and closedness of `self` are kept).
    pub fn append(&mut self, other: &Mesh) {
        let base = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + base)));
    }
}

fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// The geometry of a scene: moving bodies (body `i` is posed by
/// [`unibidex_core::SceneState::poses`]`[i]`) and static meshes in the world frame.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneModel {
    /// One mesh per body, in the body's frame, in the order of the scene state's poses.
    pub bodies: Vec<Mesh>,
    /// What each body is (for logs and tests), parallel to `bodies`.
    pub labels: Vec<String>,
    /// Meshes fixed in the world frame (floor, table legs, pedestals): drawn without a pose.
    pub statics: Vec<Mesh>,
    /// Colour of pixels no mesh covers, `RGB8`.
    pub background: [u8; 3],
}

impl Default for SceneModel {
    fn default() -> Self {
        Self {
            bodies: Vec::new(),
            labels: Vec::new(),
            statics: Vec::new(),
            background: [168, 190, 212],
        }
    }
}

impl SceneModel {
    /// Adds a body; its index (the entry of the scene state that poses it) is returned.
    pub fn push_body(
        &mut self,
        label: impl Into<String>,
        mesh: Mesh,
    ) -> Result<usize, RenderError> {
        if self.bodies.len() >= MAX_SCENE_BODIES {
            return Err(RenderError::TooManyBodies(self.bodies.len() + 1));
        }
        self.bodies.push(mesh);
        self.labels.push(label.into());
        Ok(self.bodies.len() - 1)
    }

    /// Vertex count of the largest mesh (the renderer's scratch size).
    pub fn max_vertices(&self) -> usize {
        self.bodies
            .iter()
            .chain(&self.statics)
            .map(|m| m.positions.len())
            .max()
            .unwrap_or(0)
    }

    /// Total triangle count.
    pub fn triangle_count(&self) -> usize {
        self.bodies
            .iter()
            .chain(&self.statics)
            .map(|m| m.triangles.len())
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cuboid_winds_outward() {
        let mut m = Mesh::cuboid([1.0, 2.0, 3.0], [0; 3]);
        let before = m.triangles.clone();
        m.orient_convex();
        assert_eq!(m.triangles, before);
        let mut flipped = m.clone();
        for t in &mut flipped.triangles {
            t.swap(0, 1);
        }
        flipped.orient_convex();
        let norm = |t: &[u32; 3]| {
            let mut s = *t;
            let k = (0..3).min_by_key(|&k| s[k]).unwrap_or(0);
            s.rotate_left(k);
            s
        };
        let a: Vec<_> = flipped.triangles.iter().map(norm).collect();
        let b: Vec<_> = before.iter().map(norm).collect();
        assert_eq!(a, b);
    }

    #[test]
    fn bad_meshes_are_rejected() {
        assert!(Mesh::new(vec![[0.0; 3]], vec![[0, 0, 1]], [0; 3], false).is_err());
        assert!(Mesh::new(vec![[f32::NAN, 0.0, 0.0]], vec![], [0; 3], false).is_err());
        assert!(Mesh::new(vec![[0.0; 3]; 3], vec![[0, 1, 2]], [0; 3], false).is_ok());
    }
}
