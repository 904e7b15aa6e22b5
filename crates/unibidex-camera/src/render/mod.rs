//! A software rasteriser for the simulated cameras.
//!
//! A [`SceneModel`] is the scene's geometry, built once: a triangle [`Mesh`] per body (in the
//! body's frame) plus static meshes in the world frame. Each frame, a
//! [`unibidex_core::SceneState`] poses the bodies and a [`View`] places the camera; a
//! [`Renderer`] draws the triangles into an `RGB8` image with a z-buffer (perspective-correct
//! inverse depth), a pinhole projection from the vertical field of view, clipping at the near
//! plane, back faces of closed meshes skipped, and flat Lambert shading under a fixed
//! directional light plus ambient light.
//!
//! Rendering is single-threaded, uses no randomness and evaluates everything in the same order
//! every time: the same model, state and view give bit-identical images. After the first frame
//! (which sizes the scratch buffers to the largest mesh) a render allocates nothing.
//!
//! Camera frames follow the optical convention: +z along the optical axis, +x to the right of
//! the image, +y down. [`camera_view`] composes a configured camera's mount.

mod mesh;

pub use mesh::{Mesh, SceneModel};

use crate::config::{CameraConfig, CameraSource, Mount};
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use unibidex_core::{Pose, ScenePose, SceneState};

/// Why a render or a model could not be made.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
#[non_exhaustive]
pub enum RenderError {
    /// The output buffer is not `width * height * 3` bytes.
    #[error("rgb output of {got} bytes, expected {expected}")]
    BufferSize {
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// A mesh is malformed.
    #[error("mesh: {0}")]
    Mesh(String),
    /// A scene model has more bodies than a scene state carries.
    #[error("{0} bodies: a scene state carries at most {max}", max = unibidex_core::MAX_SCENE_BODIES)]
    TooManyBodies(usize),
}

/// Default near-plane distance, m (wrist cameras see the fingers a few centimetres away).
pub const DEFAULT_NEAR: f64 = 0.01;

/// Direction toward the light in the world frame (from above, slightly in front and to the
/// left of the arms), not normalised.
pub const LIGHT_DIR: [f64; 3] = [0.45, 0.3, 1.0];
/// Ambient share of the shading.
pub const AMBIENT: f32 = 0.38;
/// Diffuse share of the shading (faces lit head-on reach `AMBIENT + DIFFUSE` = 1).
pub const DIFFUSE: f32 = 0.62;

/// Where a camera is and how wide it sees.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct View {
    /// The camera's pose in the world (camera → world), optical axes: +z forward, +x right,
    /// +y down.
    pub pose: Pose,
    /// Vertical field of view, degrees.
    pub fov_y_deg: f64,
    /// Near-plane distance, m: geometry closer than this is clipped away.
    pub near: f64,
}

impl View {
    /// A view from a camera pose (optical axes) and a vertical field of view.
    pub fn new(pose: Pose, fov_y_deg: f64) -> Self {
        Self {
            pose,
            fov_y_deg,
            near: DEFAULT_NEAR,
        }
    }

    /// A camera at `eye` looking at `target`, image up toward world +z (toward world +x when
    /// looking straight up or down). `None` when the two points coincide or are not finite.
    pub fn look_at(eye: [f64; 3], target: [f64; 3], fov_y_deg: f64) -> Option<Self> {
        let e = Vector3::from(eye);
        let f = Vector3::from(target) - e;
        let n = f.norm();
        if !(n.is_finite() && n > 1e-9) {
            return None;
        }
        let z = f / n;
        let mut x = z.cross(&Vector3::z());
        if x.norm() < 1e-6 {
            x = z.cross(&Vector3::x());
        }
        let x = x.normalize();
        let y = z.cross(&x);
        let rot = Rotation3::from_matrix_unchecked(Matrix3::from_columns(&[x, y, z]));
        Some(Self::new(
            Isometry3::from_parts(
                Translation3::from(e),
                UnitQuaternion::from_rotation_matrix(&rot),
            ),
            fov_y_deg,
        ))
    }
}

/// The view of a configured simulated camera in a scene state: world mounts from `position`
/// and `look_at` (image up toward world +z), flange mounts as the flange pose of `state`
/// composed with the offset (`position`, then `rpy_deg` about the flange's x, y, z). With
/// `rpy_deg = 0` a flange camera's optical axis is the flange's z axis and its image right the
/// flange's x axis. `None` for cameras that are not simulated.
pub fn camera_view(cfg: &CameraConfig, state: &SceneState) -> Option<View> {
    let CameraSource::Sim {
        mount,
        position,
        look_at,
        rpy_deg,
        fov_deg,
    } = cfg.source
    else {
        return None;
    };
    let flange = match mount {
        Mount::World => return View::look_at(position, look_at, fov_deg),
        Mount::LeftFlange => state.flanges.left,
        Mount::RightFlange => state.flanges.right,
    };
    let [r, p, y] = rpy_deg.map(f64::to_radians);
    let offset = Isometry3::from_parts(
        Translation3::from(Vector3::from(position)),
        UnitQuaternion::from_euler_angles(r, p, y),
    );
    Some(View::new(flange.to_pose() * offset, fov_deg))
}

/// A rigid transform in single precision: `p' = m · p + t` (row-major `m`).
#[derive(Debug, Clone, Copy)]
struct Affine {
    m: [[f32; 3]; 3],
    t: [f32; 3],
}

impl Affine {
    #[inline]
    fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let m = &self.m;
        [
            m[0][0] * p[0] + m[0][1] * p[1] + m[0][2] * p[2] + self.t[0],
            m[1][0] * p[0] + m[1][1] * p[1] + m[1][2] * p[2] + self.t[1],
            m[2][0] * p[0] + m[2][1] * p[1] + m[2][2] * p[2] + self.t[2],
        ]
    }
}

/// Rotation matrix (row-major, f64) and translation of a scene pose (quaternion renormalised;
/// a zero quaternion is the identity).
fn pose_parts(p: &ScenePose) -> ([[f64; 3]; 3], [f64; 3]) {
    let [mut x, mut y, mut z, mut w] = p.q.map(f64::from);
    let n = (x * x + y * y + z * z + w * w).sqrt();
    if n > 1e-12 && n.is_finite() {
        (x, y, z, w) = (x / n, y / n, z / n, w / n);
    } else {
        (x, y, z, w) = (0.0, 0.0, 0.0, 1.0);
    }
    let m = [
        [
            1.0 - 2.0 * (y * y + z * z),
            2.0 * (x * y - z * w),
            2.0 * (x * z + y * w),
        ],
        [
            2.0 * (x * y + z * w),
            1.0 - 2.0 * (x * x + z * z),
            2.0 * (y * z - x * w),
        ],
        [
            2.0 * (x * z - y * w),
            2.0 * (y * z + x * w),
            1.0 - 2.0 * (x * x + y * y),
        ],
    ];
    (m, p.t.map(f64::from))
}

/// World → camera as a row-major matrix and translation (f64).
struct CameraXf {
    r: [[f64; 3]; 3],
    t: [f64; 3],
}

impl CameraXf {
    fn of(view: &View) -> Self {
        let inv = view.pose.inverse();
        let m = inv.rotation.to_rotation_matrix();
        let m = m.matrix();
        let r = [
            [m[(0, 0)], m[(0, 1)], m[(0, 2)]],
            [m[(1, 0)], m[(1, 1)], m[(1, 2)]],
            [m[(2, 0)], m[(2, 1)], m[(2, 2)]],
        ];
        let t = inv.translation.vector;
        Self {
            r,
            t: [t.x, t.y, t.z],
        }
    }

    /// Camera ← body for a body at world pose (`br`, `bt`).
    fn compose(&self, br: &[[f64; 3]; 3], bt: &[f64; 3]) -> Affine {
        let mut m = [[0.0f32; 3]; 3];
        let mut t = [0.0f32; 3];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] = (self.r[i][0] * br[0][j]
                    + self.r[i][1] * br[1][j]
                    + self.r[i][2] * br[2][j]) as f32;
            }
            t[i] = (self.r[i][0] * bt[0] + self.r[i][1] * bt[1] + self.r[i][2] * bt[2] + self.t[i])
                as f32;
        }
        Affine { m, t }
    }

    fn world(&self) -> Affine {
        self.compose(
            &[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
            &[0.0; 3],
        )
    }
}

#[inline]
fn sub3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
#[inline]
fn cross3(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
#[inline]
fn dot3(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// Per-frame constants of the rasteriser.
#[derive(Debug, Clone, Copy)]
struct Frame {
    fx: f32,
    fy: f32,
    cx: f32,
    cy: f32,
    near: f32,
    light: [f32; 3],
}

/// Counters of the last render.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RenderStats {
    /// Triangles submitted.
    pub triangles: u32,
    /// Triangles skipped as back faces.
    pub culled: u32,
    /// Triangles (after near clipping) that reached the rasteriser.
    pub rasterised: u32,
    /// Pixels written (depth test passed).
    pub pixels: u64,
}

/// A software renderer of one image size; owns its z-buffer and scratch memory.
#[derive(Debug, Clone)]
pub struct Renderer {
    width: usize,
    height: usize,
    /// Inverse view depth per pixel (0 = nothing drawn).
    depth: Vec<f32>,
    /// Vertices of the mesh being drawn, in camera space.
    verts: Vec<[f32; 3]>,
    stats: RenderStats,
}

impl Renderer {
    /// A renderer of `width × height` images.
    pub fn new(width: u32, height: u32) -> Self {
        let (w, h) = (width as usize, height as usize);
        Self {
            width: w,
            height: h,
            depth: vec![0.0; w * h],
            verts: Vec::new(),
            stats: RenderStats::default(),
        }
    }

    /// Image width, pixels.
    pub fn width(&self) -> u32 {
        self.width as u32
    }

    /// Image height, pixels.
    pub fn height(&self) -> u32 {
        self.height as u32
    }

    /// Bytes of one `RGB8` image.
    pub fn rgb_len(&self) -> usize {
        self.width * self.height * 3
    }

    /// Counters of the last render.
    pub fn stats(&self) -> RenderStats {
        self.stats
    }

    /// The inverse depth (1 / z along the optical axis, m⁻¹; 0 where nothing was drawn) of the
    /// last render, row-major.
    pub fn inverse_depth(&self) -> &[f32] {
        &self.depth
    }

    /// Renders `model` posed by `state` (bodies past `state.len` are not drawn) seen from
    /// `view` into `rgb_out` (`RGB8`, row-major, `width * height * 3` bytes).
    pub fn render(
        &mut self,
        model: &SceneModel,
        state: &SceneState,
        view: &View,
        rgb_out: &mut [u8],
    ) -> Result<(), RenderError> {
        let expected = self.rgb_len();
        if rgb_out.len() != expected {
            return Err(RenderError::BufferSize {
                expected,
                got: rgb_out.len(),
            });
        }
        let bg = model.background;
        let row = self.width * 3;
        if let Some((first, rest)) = rgb_out.split_at_mut_checked(row).filter(|_| row > 0) {
            for px in first.chunks_exact_mut(3) {
                px.copy_from_slice(&bg);
            }
            for r in rest.chunks_exact_mut(row) {
                r.copy_from_slice(first);
            }
        }
        self.depth.fill(0.0);
        self.stats = RenderStats::default();

        let half_fov = (view.fov_y_deg.clamp(1.0, 179.0) * 0.5).to_radians();
        let fy = (self.height as f64 * 0.5 / half_fov.tan()) as f32;
        let cam = CameraXf::of(view);
        let l = Vector3::from(LIGHT_DIR).normalize();
        let lc =
            [0, 1, 2].map(|i| (cam.r[i][0] * l.x + cam.r[i][1] * l.y + cam.r[i][2] * l.z) as f32);
        let fr = Frame {
            fx: fy,
            fy,
            cx: self.width as f32 * 0.5,
            cy: self.height as f32 * 0.5,
            near: view.near.max(1e-4) as f32,
            light: lc,
        };

        // Bodies before the static meshes: the floor, drawn last, fails the depth test under
        // everything instead of being painted over.
        for (mesh, pose) in model.bodies.iter().zip(state.bodies()) {
            let (br, bt) = pose_parts(pose);
            let xf = cam.compose(&br, &bt);
            self.draw_mesh(mesh, &xf, &fr, rgb_out);
        }
        let world = cam.world();
        for mesh in &model.statics {
            self.draw_mesh(mesh, &world, &fr, rgb_out);
        }
        Ok(())
    }

    fn draw_mesh(&mut self, mesh: &Mesh, xf: &Affine, fr: &Frame, rgb: &mut [u8]) {
        let mut verts = std::mem::take(&mut self.verts);
        verts.clear();
        verts.extend(mesh.positions.iter().map(|&p| xf.apply(p)));
        let base = mesh.color.map(f32::from);
        for tri in &mesh.triangles {
            self.stats.triangles += 1;
            let (Some(&a), Some(&b), Some(&c)) = (
                verts.get(tri[0] as usize),
                verts.get(tri[1] as usize),
                verts.get(tri[2] as usize),
            ) else {
                continue;
            };
            let mut n = cross3(sub3(b, a), sub3(c, a));
            // The camera is at the origin: a face whose normal points away from it is a back
            // face.
            let facing = dot3(n, a);
            if facing >= 0.0 {
                if mesh.closed {
                    self.stats.culled += 1;
                    continue;
                }
                n = [-n[0], -n[1], -n[2]];
            }
            let len = dot3(n, n).sqrt();
            if len.is_nan() || len <= 0.0 {
                continue;
            }
            let lambert = (dot3(n, fr.light) / len).max(0.0);
            let k = AMBIENT + DIFFUSE * lambert;
            let color = base.map(|c| (c * k + 0.5).min(255.0) as u8);
            self.clip_and_raster([a, b, c], color, fr, rgb);
        }
        self.verts = verts;
    }

    /// Clips a camera-space triangle at the near plane and rasterises what is left.
    fn clip_and_raster(&mut self, v: [[f32; 3]; 3], color: [u8; 3], fr: &Frame, rgb: &mut [u8]) {
        let inside = v.map(|p| p[2] >= fr.near);
        match inside {
            [true, true, true] => self.raster(v, color, fr, rgb),
            [false, false, false] => {}
            _ => {
                // Sutherland–Hodgman against z = near: a triangle becomes at most a quad.
                let mut poly = [[0.0f32; 3]; 4];
                let mut n = 0;
                for i in 0..3 {
                    let p = v[i];
                    let q = v[(i + 1) % 3];
                    let (pi, qi) = (inside[i], inside[(i + 1) % 3]);
                    if pi {
                        poly[n] = p;
                        n += 1;
                    }
                    if pi != qi {
                        let s = (fr.near - p[2]) / (q[2] - p[2]);
                        poly[n] = [p[0] + s * (q[0] - p[0]), p[1] + s * (q[1] - p[1]), fr.near];
                        n += 1;
                    }
                }
                if n >= 3 {
                    self.raster([poly[0], poly[1], poly[2]], color, fr, rgb);
                }
                if n == 4 {
                    self.raster([poly[0], poly[2], poly[3]], color, fr, rgb);
                }
            }
        }
    }

    /// Rasterises a camera-space triangle (all vertices at or beyond the near plane).
    fn raster(&mut self, v: [[f32; 3]; 3], color: [u8; 3], fr: &Frame, rgb: &mut [u8]) {
        // Screen positions and inverse depths.
        let mut s = [[0.0f32; 3]; 3];
        for k in 0..3 {
            let iz = 1.0 / v[k][2];
            s[k] = [
                fr.cx + fr.fx * v[k][0] * iz,
                fr.cy + fr.fy * v[k][1] * iz,
                iz,
            ];
        }
        let edge = |p: [f32; 3], q: [f32; 3], r: [f32; 3]| {
            (r[0] - p[0]) * (q[1] - p[1]) - (r[1] - p[1]) * (q[0] - p[0])
        };
        let mut area = edge(s[0], s[1], s[2]);
        if area < 0.0 {
            s.swap(1, 2);
            area = -area;
        }
        if !area.is_finite() || area <= 0.0 {
            return;
        }
        let (w, h) = (self.width as f32, self.height as f32);
        let minx = s[0][0].min(s[1][0]).min(s[2][0]);
        let maxx = s[0][0].max(s[1][0]).max(s[2][0]);
        let miny = s[0][1].min(s[1][1]).min(s[2][1]);
        let maxy = s[0][1].max(s[1][1]).max(s[2][1]);
        if !(maxx >= 0.0 && maxy >= 0.0 && minx <= w && miny <= h) {
            return;
        }
        self.stats.rasterised += 1;
        // Pixel (i, j) has its centre at (i + ½, j + ½).
        let x0 = (minx - 0.5).max(0.0).floor() as usize;
        let x1 = ((maxx - 0.5).ceil().min(w - 1.0)).max(0.0) as usize;
        let y0 = (miny - 0.5).max(0.0).floor() as usize;
        let y1 = ((maxy - 0.5).ceil().min(h - 1.0)).max(0.0) as usize;

        // Edge k runs from vertex k to vertex k+1; e_k(p) = A (px − xk) + B (py − yk) ≥ 0 inside.
        let mut ea = [0.0f32; 3];
        let mut eb = [0.0f32; 3];
        for k in 0..3 {
            let p = s[k];
            let q = s[(k + 1) % 3];
            ea[k] = q[1] - p[1];
            eb[k] = p[0] - q[0];
        }
        // Inverse depth is affine in screen space: iz = iz0 + gx (px − x0) + gy (py − y0).
        let (dx1, dy1) = (s[1][0] - s[0][0], s[1][1] - s[0][1]);
        let (dx2, dy2) = (s[2][0] - s[0][0], s[2][1] - s[0][1]);
        let (dz1, dz2) = (s[1][2] - s[0][2], s[2][2] - s[0][2]);
        let det = dx1 * dy2 - dx2 * dy1;
        if !det.is_finite() || det == 0.0 {
            return;
        }
        let gx = (dz1 * dy2 - dz2 * dy1) / det;
        let gy = (dx1 * dz2 - dx2 * dz1) / det;
        let zmin = s[0][2].min(s[1][2]).min(s[2][2]);
        let zmax = s[0][2].max(s[1][2]).max(s[2][2]);
        let wi = self.width;
        let depth = &mut self.depth;
        let mut written = 0u64;
        for j in y0..=y1 {
            let py = j as f32 + 0.5;
            // The row's span: where all three edge functions are non-negative.
            let (mut lo, mut hi) = (x0 as f32 + 0.5, x1 as f32 + 0.5);
            for k in 0..3 {
                let row = eb[k] * (py - s[k][1]);
                // e_k crosses zero along the row at px = xk − row / A.
                if ea[k] > 0.0 {
                    lo = lo.max(s[k][0] - row / ea[k]);
                } else if ea[k] < 0.0 {
                    hi = hi.min(s[k][0] - row / ea[k]);
                } else if row < 0.0 {
                    hi = f32::NEG_INFINITY;
                }
            }
            // Pixel i is inside when its centre i + ½ lies in [lo, hi].
            let (a, b) = ((lo - 0.5).ceil(), (hi - 0.5).floor());
            if a.is_nan() || b.is_nan() || b < a {
                continue;
            }
            let (i0, i1) = (a as usize, b as usize);
            let zrow = s[0][2] + gy * (py - s[0][1]) - gx * s[0][0];
            let base = j * wi;
            let (Some(drow), Some(crow)) = (
                depth.get_mut(base + i0..=base + i1),
                rgb.get_mut((base + i0) * 3..(base + i1 + 1) * 3),
            ) else {
                continue;
            };
            let mut px = i0 as f32 + 0.5;
            for (d, c) in drow.iter_mut().zip(crow.chunks_exact_mut(3)) {
                let z = (zrow + gx * px).clamp(zmin, zmax);
                px += 1.0;
                if z > *d {
                    *d = z;
                    c.copy_from_slice(&color);
                    written += 1;
                }
            }
        }
        self.stats.pixels += written;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn look_at_axes() {
        let v = View::look_at([0.0, 0.0, 1.0], [1.0, 0.0, 1.0], 60.0).expect("view");
        let r = v.pose.rotation;
        // Optical z along +x, image right (x) along −y, image down (y) along −z.
        assert!((r * Vector3::z() - Vector3::x()).norm() < 1e-12);
        assert!((r * Vector3::x() + Vector3::y()).norm() < 1e-12);
        assert!((r * Vector3::y() + Vector3::z()).norm() < 1e-12);
        assert!(View::look_at([0.0; 3], [0.0; 3], 60.0).is_none());
        let down = View::look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], 60.0).expect("view");
        assert!((down.pose.rotation * Vector3::z() + Vector3::z()).norm() < 1e-12);
    }

    #[test]
    fn wrong_buffer_is_an_error() {
        let mut r = Renderer::new(8, 6);
        let m = SceneModel::default();
        let v = View::look_at([0.0; 3], [1.0, 0.0, 0.0], 60.0).expect("view");
        let mut out = vec![0u8; 10];
        assert!(matches!(
            r.render(&m, &SceneState::default(), &v, &mut out),
            Err(RenderError::BufferSize {
                expected: 144,
                got: 10
            })
        ));
        let mut out = vec![0u8; 144];
        assert!(r.render(&m, &SceneState::default(), &v, &mut out).is_ok());
        assert!(out.chunks(3).all(|p| p == m.background));
    }
}
