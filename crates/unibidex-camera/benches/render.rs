//! One 640×480 frame of a simulated camera: the render, its JPEG encode, a JPEG decode.
//!
//! The scene stands in for the default simulated cell at its home pose (this crate cannot
//! depend on `unibidex-sim`): the table, two arms of capsule links (20 × 10 tessellation like
//! the cell's), gripper bodies, finger pads, three items, the floor, table legs and pedestals —
//! about the same triangle count and screen coverage as `SimCell::scene_model`.

use divan::Bencher;
use unibidex_camera::render::{Mesh, Renderer, SceneModel, camera_view};
use unibidex_camera::{CameraConfig, jpeg};
use unibidex_core::{ScenePose, SceneState};

fn main() {
    divan::main();
}

const LINK: [u8; 3] = [208, 210, 214];

fn cell() -> (SceneModel, SceneState) {
    let mut m = SceneModel {
        background: [186, 198, 212],
        ..SceneModel::default()
    };
    let mut poses = Vec::new();
    let mut body = |m: &mut SceneModel, mesh: Mesh, t: [f32; 3]| {
        let _ = m.push_body("body", mesh);
        poses.push(ScenePose {
            t,
            q: [0.0, 0.0, 0.0, 1.0],
        });
    };
    let mut table = Mesh::cuboid([0.415, 0.8, 0.025], [178, 142, 102]);
    table.orient_convex();
    body(&mut m, table, [0.535, 0.0, -0.025]);
    for y in [0.3f32, -0.3] {
        let caps = |a: [f32; 3], b: [f32; 3], r: f32| Mesh::capsule(a, b, r, 20, 5, LINK);
        body(
            &mut m,
            caps([0.0, 0.0, 0.03], [0.0, 0.0, 0.15], 0.06),
            [0.0, y, 0.0],
        );
        body(
            &mut m,
            caps([0.0, 0.0, 0.15], [0.0, 0.0, 0.267], 0.06),
            [0.0, y, 0.0],
        );
        body(
            &mut m,
            caps([0.0, 0.0, 0.267], [0.05, 0.0, 0.55], 0.05),
            [0.0, y, 0.0],
        );
        body(
            &mut m,
            caps([0.05, 0.0, 0.55], [0.1, 0.0, 0.56], 0.05),
            [0.0, y, 0.0],
        );
        body(
            &mut m,
            caps([0.1, 0.0, 0.56], [0.4, 0.0, 0.46], 0.045),
            [0.0, y, 0.0],
        );
        body(
            &mut m,
            caps([0.4, 0.0, 0.46], [0.4, 0.0, 0.46], 0.045),
            [0.0, y, 0.0],
        );
        body(
            &mut m,
            caps([0.4, 0.0, 0.46], [0.4, 0.0, 0.378], 0.04),
            [0.0, y, 0.0],
        );
        body(
            &mut m,
            caps([0.4, 0.0, 0.378], [0.4, 0.0, 0.348], 0.04),
            [0.0, y, 0.0],
        );
        body(
            &mut m,
            Mesh::cuboid([0.035, 0.065, 0.05], [72, 74, 80]),
            [0.4, y, 0.283],
        );
        for s in [1.0f32, -1.0] {
            body(
                &mut m,
                Mesh::cuboid([0.012, 0.006, 0.031], [38, 40, 46]),
                [0.4, y + s * 0.0485, 0.202],
            );
        }
    }
    body(
        &mut m,
        Mesh::cuboid([0.025; 3], [206, 44, 40]),
        [0.45, 0.12, 0.025],
    );
    body(
        &mut m,
        Mesh::capsule(
            [0.0, 0.0, -0.06],
            [0.0, 0.0, 0.06],
            0.03,
            16,
            1,
            [44, 96, 210],
        ),
        [0.5, -0.15, 0.09],
    );
    body(
        &mut m,
        Mesh::capsule([0.0; 3], [0.0; 3], 0.035, 20, 5, [52, 160, 72]),
        [0.62, 0.0, 0.035],
    );
    m.statics.push(Mesh::rectangle(
        [-6.0, 6.0],
        [-6.0, 6.0],
        -0.75,
        [112, 116, 122],
    ));
    for (x, y) in [
        (0.145, -0.775),
        (0.145, 0.775),
        (0.925, -0.775),
        (0.925, 0.775),
    ] {
        let mut leg = Mesh::cuboid([0.025, 0.025, 0.35], [88, 90, 96]);
        for p in &mut leg.positions {
            p[0] += x;
            p[1] += y;
            p[2] -= 0.4;
        }
        m.statics.push(leg);
    }
    let mut s = SceneState::default();
    s.poses[..poses.len()].copy_from_slice(&poses);
    s.len = poses.len() as u16;
    // Flanges at the home pose: 0.35 m up, tool pointing down (flange x along world +x).
    for (f, y) in [(&mut s.flanges.left, 0.3f32), (&mut s.flanges.right, -0.3)] {
        *f = ScenePose {
            t: [0.4, y, 0.348],
            q: [1.0, 0.0, 0.0, 0.0],
        };
    }
    (m, s)
}

#[divan::bench(args = ["scene", "wrist_left"])]
fn render_640x480(bencher: Bencher, camera: &str) {
    let (model, state) = cell();
    let cams = CameraConfig::sim_defaults();
    let Some(cam) = cams.iter().find(|c| c.name == camera) else {
        return;
    };
    let Some(view) = camera_view(cam, &state) else {
        return;
    };
    let mut r = Renderer::new(cam.width, cam.height);
    let mut rgb = vec![0u8; r.rgb_len()];
    bencher.bench_local(|| r.render(&model, &state, &view, &mut rgb));
}

fn scene_frame() -> Vec<u8> {
    let (model, state) = cell();
    let cams = CameraConfig::sim_defaults();
    let mut r = Renderer::new(640, 480);
    let mut rgb = vec![0u8; r.rgb_len()];
    if let Some(view) = camera_view(&cams[0], &state) {
        let _ = r.render(&model, &state, &view, &mut rgb);
    }
    rgb
}

#[divan::bench(args = [75, 90])]
fn jpeg_encode_640x480(bencher: Bencher, quality: u8) {
    let rgb = scene_frame();
    let mut out = Vec::new();
    bencher.bench_local(|| jpeg::encode_rgb_into(&rgb, 640, 480, quality, &mut out));
}

#[divan::bench]
fn jpeg_decode_640x480(bencher: Bencher) {
    let rgb = scene_frame();
    let Ok(j) = jpeg::encode_rgb(&rgb, 640, 480, 90) else {
        return;
    };
    bencher.bench_local(|| jpeg::decode_to_rgb(&j));
}
