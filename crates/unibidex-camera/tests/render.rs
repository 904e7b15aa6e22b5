//! The software rasteriser and the simulated camera threads.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use std::sync::Arc;
use unibidex_camera::render::{Mesh, Renderer, SceneModel, View, camera_view};
use unibidex_camera::sim::SimCameras;
use unibidex_camera::{CameraConfig, CameraMsg, CameraSource, Mount, camera_channel, jpeg};
use unibidex_core::{Nanos, ScenePose, SceneState};

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

const W: u32 = 160;
const H: u32 = 120;
const RED: [u8; 3] = [220, 40, 40];
const BLUE: [u8; 3] = [40, 40, 220];

fn at(x: f32, y: f32, z: f32) -> ScenePose {
    ScenePose {
        t: [x, y, z],
        q: [0.0, 0.0, 0.0, 1.0],
    }
}

fn state(poses: &[ScenePose]) -> SceneState {
    let mut s = SceneState::default();
    s.poses[..poses.len()].copy_from_slice(poses);
    s.len = poses.len() as u16;
    s
}

fn model(meshes: Vec<Mesh>) -> SceneModel {
    let mut m = SceneModel::default();
    for (i, mesh) in meshes.into_iter().enumerate() {
        m.push_body(format!("body {i}"), mesh).expect("body");
    }
    m
}

/// A camera at the origin looking along world +x (image right = world −y, down = world −z).
fn forward_view() -> View {
    View::look_at([0.0; 3], [1.0, 0.0, 0.0], 60.0).expect("view")
}

fn render(m: &SceneModel, s: &SceneState, v: &View) -> Vec<u8> {
    let mut r = Renderer::new(W, H);
    let mut rgb = vec![0u8; r.rgb_len()];
    r.render(m, s, v, &mut rgb).expect("render");
    rgb
}

fn pixel(rgb: &[u8], x: u32, y: u32) -> [u8; 3] {
    let i = ((y * W + x) * 3) as usize;
    [rgb[i], rgb[i + 1], rgb[i + 2]]
}

/// Pixels that are not the background, and their centroid.
fn coverage(rgb: &[u8], bg: [u8; 3]) -> (usize, f64, f64) {
    let (mut n, mut sx, mut sy) = (0usize, 0.0, 0.0);
    for (i, p) in rgb.chunks(3).enumerate() {
        if p != bg {
            n += 1;
            sx += (i as u32 % W) as f64 + 0.5;
            sy += (i as u32 / W) as f64 + 0.5;
        }
    }
    (n, sx / n.max(1) as f64, sy / n.max(1) as f64)
}

/// Is `p` a shade of `c` (the same hue, scaled by the lighting)?
fn shade_of(p: [u8; 3], c: [u8; 3]) -> bool {
    let k = f64::from(p[0].max(p[1]).max(p[2])) / f64::from(c[0].max(c[1]).max(c[2]));
    (0..3).all(|i| (f64::from(p[i]) - k * f64::from(c[i])).abs() <= 3.0)
}

#[test]
fn a_cube_straight_ahead_is_centred() {
    let m = model(vec![Mesh::cuboid([0.1; 3], RED)]);
    let s = state(&[at(1.5, 0.0, 0.0)]);
    let rgb = render(&m, &s, &forward_view());
    let (n, cx, cy) = coverage(&rgb, m.background);
    // Front face 0.2 m at 1.4 m: fy = 60 / tan 30° ≈ 103.9 px, so ≈ 14.8 px on a side.
    assert!((150..=300).contains(&n), "{n} pixels");
    assert!(
        (cx - 80.0).abs() < 0.01 && (cy - 60.0).abs() < 0.01,
        "centroid ({cx}, {cy})"
    );
    assert!(shade_of(pixel(&rgb, 80, 60), RED));
    // Moved to world −y it appears to the right; moved up (+z) it appears higher.
    let right = render(&m, &state(&[at(1.5, -0.3, 0.0)]), &forward_view());
    assert!(coverage(&right, m.background).1 > 95.0);
    let up = render(&m, &state(&[at(1.5, 0.0, 0.3)]), &forward_view());
    assert!(coverage(&up, m.background).2 < 45.0);
    // Behind the camera it is not drawn.
    let behind = render(&m, &state(&[at(-1.5, 0.0, 0.0)]), &forward_view());
    assert_eq!(coverage(&behind, m.background).0, 0);
}

#[test]
fn the_near_box_hides_the_far_one_in_either_order() {
    let near = Mesh::cuboid([0.1; 3], RED);
    let far = Mesh::cuboid([0.4; 3], BLUE);
    let a = model(vec![near.clone(), far.clone()]);
    let b = model(vec![far, near]);
    let sa = state(&[at(1.0, 0.0, 0.0), at(3.0, 0.0, 0.0)]);
    let sb = state(&[at(3.0, 0.0, 0.0), at(1.0, 0.0, 0.0)]);
    let ra = render(&a, &sa, &forward_view());
    let rb = render(&b, &sb, &forward_view());
    assert!(shade_of(pixel(&ra, 80, 60), RED));
    assert!(shade_of(pixel(&rb, 80, 60), RED));
    // Around the near box the far one shows.
    assert!(shade_of(pixel(&ra, 80, 45), BLUE));
    assert!(ra == rb, "drawing order does not matter");
}

#[test]
fn renders_are_deterministic_and_allocation_free() {
    let mut meshes = Vec::new();
    let mut poses = Vec::new();
    for i in 0..40 {
        let f = i as f32;
        meshes.push(Mesh::cuboid(
            [0.05 + 0.01 * (f % 5.0), 0.08, 0.03],
            [(40 + 5 * i) as u8, 120, (200 - 4 * i) as u8],
        ));
        let q = UnitQuaternion::from_euler_angles(0.3 * f, 0.17 * f, 0.05 * f);
        let q = q.quaternion();
        poses.push(ScenePose {
            t: [1.0 + 0.05 * f, (f * 0.7).sin() * 0.6, (f * 0.3).cos() * 0.4],
            q: [q.i, q.j, q.k, q.w],
        });
    }
    let mut m = model(meshes);
    m.statics.push(Mesh::rectangle(
        [-5.0, 5.0],
        [-5.0, 5.0],
        -0.5,
        [90, 90, 90],
    ));
    let s = state(&poses);
    let v = forward_view();
    let mut r = Renderer::new(W, H);
    let mut a = vec![0u8; r.rgb_len()];
    let mut b = vec![0u8; r.rgb_len()];
    r.render(&m, &s, &v, &mut a).expect("render");
    let (res, n) = unibidex_testalloc::count(|| r.render(&m, &s, &v, &mut b));
    res.expect("render");
    assert_eq!(n, 0, "a second render allocated");
    assert!(a == b);
    assert!(
        render(&m, &s, &v) == a,
        "a fresh renderer draws the same bytes"
    );
    assert!(r.stats().culled > 0 && r.stats().pixels > 0);
}

#[test]
fn near_plane_clipping_keeps_what_is_in_front() {
    // A floor under the camera reaching far behind it: the part in front fills the lower half.
    let mut m = SceneModel::default();
    m.statics.push(Mesh::rectangle(
        [-20.0, 20.0],
        [-20.0, 20.0],
        -0.3,
        [90, 140, 90],
    ));
    let rgb = render(&m, &SceneState::default(), &forward_view());
    let lower = (H / 2 + 2..H)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .filter(|&(x, y)| pixel(&rgb, x, y) != m.background)
        .count();
    let upper = (0..H / 2 - 2)
        .flat_map(|y| (0..W).map(move |x| (x, y)))
        .filter(|&(x, y)| pixel(&rgb, x, y) != m.background)
        .count();
    assert_eq!(lower as u32, W * (H / 2 - 2));
    assert_eq!(upper, 0);
}

#[test]
fn back_faces_of_closed_meshes_are_skipped() {
    // From inside a closed box nothing faces the camera; an open sheet shows from both sides.
    let m = model(vec![Mesh::cuboid([1.0; 3], RED)]);
    let rgb = render(&m, &state(&[at(0.0, 0.0, 0.0)]), &forward_view());
    assert_eq!(coverage(&rgb, m.background).0, 0);
    let sheet = Mesh::rectangle([-0.5, 0.5], [-0.5, 0.5], 0.0, BLUE);
    let m = model(vec![sheet]);
    let above = View::look_at([0.0, 0.0, 1.0], [0.0; 3], 60.0).expect("view");
    let below = View::look_at([0.0, 0.0, -1.0], [0.0; 3], 60.0).expect("view");
    let s = state(&[at(0.0, 0.0, 0.0)]);
    assert!(coverage(&render(&m, &s, &above), m.background).0 > 1000);
    assert!(coverage(&render(&m, &s, &below), m.background).0 > 1000);
}

fn flange_camera(mount: Mount) -> CameraConfig {
    CameraConfig {
        name: "wrist".into(),
        width: W,
        height: H,
        fps: 30,
        source: CameraSource::Sim {
            mount,
            position: [0.05, 0.0, 0.1],
            look_at: [0.0; 3],
            rpy_deg: [-15.0, 0.0, 90.0],
            fov_deg: 70.0,
        },
    }
}

#[test]
fn a_flange_camera_is_the_flange_pose_times_its_offset() {
    let cam = flange_camera(Mount::LeftFlange);
    let mut s = SceneState::default();
    let flange = Isometry3::from_parts(
        Translation3::new(0.4, 0.3, 0.35),
        UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.2),
    );
    s.flanges.left = ScenePose::from_pose(&flange);
    let v = camera_view(&cam, &s).expect("view");
    let offset = Isometry3::from_parts(
        Translation3::new(0.05, 0.0, 0.1),
        UnitQuaternion::from_euler_angles(-15f64.to_radians(), 0.0, 90f64.to_radians()),
    );
    let want = s.flanges.left.to_pose() * offset;
    assert!((v.pose.translation.vector - want.translation.vector).norm() < 1e-9);
    assert!(v.pose.rotation.angle_to(&want.rotation) < 1e-9);
    // The right-flange camera follows the right flange.
    let r = camera_view(&flange_camera(Mount::RightFlange), &s).expect("view");
    assert!((r.pose.translation.vector - offset.translation.vector).norm() < 1e-9);
    // A V4L2 camera has no view.
    let v4l2 = CameraConfig {
        source: CameraSource::V4l2 {
            device: "/dev/video0".into(),
            format: unibidex_camera::PixelFormat::Mjpeg,
            exposure: unibidex_camera::config::Exposure::Default,
        },
        ..cam
    };
    assert!(camera_view(&v4l2, &s).is_none());
}

#[test]
fn a_flange_camera_moves_with_the_flange() {
    // A box under the flange: moving flange and box together leaves the wrist image as it was;
    // moving the flange alone changes it.
    let cam = flange_camera(Mount::LeftFlange);
    let m = model(vec![
        Mesh::cuboid([0.03; 3], RED),
        Mesh::cuboid([0.2, 0.2, 0.01], BLUE),
    ]);
    let down = UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0);
    let pose_at = |x: f64, y: f64| {
        let mut s = state(&[
            at(x as f32 + 0.05, y as f32, 0.03),
            at(x as f32, y as f32, -0.01),
        ]);
        s.flanges.left =
            ScenePose::from_pose(&Isometry3::from_parts(Translation3::new(x, y, 0.35), down));
        s
    };
    let s0 = pose_at(0.4, 0.3);
    let s1 = pose_at(0.5, 0.1);
    let img = |s: &SceneState| render(&m, s, &camera_view(&cam, s).expect("view"));
    let a = img(&s0);
    let b = img(&s1);
    assert!(coverage(&a, m.background).0 > 1000);
    let differ = a.chunks(3).zip(b.chunks(3)).filter(|(p, q)| p != q).count();
    assert!(differ * 100 < (W * H) as usize, "{differ} pixels differ");
    let mut moved = s0;
    moved.flanges.left.t[0] += 0.15;
    let c = img(&moved);
    let differ = a.chunks(3).zip(c.chunks(3)).filter(|(p, q)| p != q).count();
    assert!(
        differ * 10 > (W * H) as usize,
        "only {differ} pixels differ"
    );
}

fn sim_cams() -> Vec<CameraConfig> {
    let world = CameraConfig {
        name: "scene".into(),
        width: W,
        height: H,
        fps: 30,
        source: CameraSource::Sim {
            mount: Mount::World,
            position: [0.0; 3],
            look_at: [1.0, 0.0, 0.0],
            rpy_deg: [0.0; 3],
            fov_deg: 60.0,
        },
    };
    vec![world, flange_camera(Mount::LeftFlange)]
}

#[test]
fn camera_threads_render_every_state_when_waiting() {
    let m = Arc::new(model(vec![Mesh::cuboid([0.1; 3], RED)]));
    let cams = sim_cams();
    let (txs, rxs): (Vec<_>, Vec<_>) = cams.iter().map(|_| camera_channel(4)).unzip();
    let mut sc = SimCameras::spawn(m.clone(), &cams, txs, 90).expect("spawn");
    let n = 20u64;
    let readers: Vec<_> = rxs
        .into_iter()
        .map(|rx| std::thread::spawn(move || rx.iter().collect::<Vec<_>>()))
        .collect();
    for k in 0..n {
        let mut s = state(&[at(1.5, 0.02 * (k % 4) as f32, 0.0)]);
        s.stamp = Nanos(k * 4_000_000);
        s.tick = k;
        assert_eq!(sc.offer(&s, true), 2);
    }
    let stats = sc.finish();
    assert_eq!(stats.len(), 2);
    for st in &stats {
        assert_eq!((st.frames, st.dropped, st.errors), (n, 0, 0), "{st:?}");
        assert!(st.render_ms_mean > 0.0 && st.render_ms_median > 0.0 && st.jpeg_ms_mean > 0.0);
    }
    for (cam, reader) in cams.iter().zip(readers) {
        let msgs = reader.join().expect("reader");
        let frames: Vec<_> = msgs
            .into_iter()
            .filter_map(|m| match m {
                CameraMsg::Frame(f) => Some(f),
                _ => None,
            })
            .collect();
        assert_eq!(frames.len() as u64, n, "{}", cam.name);
        for (k, f) in frames.iter().enumerate() {
            let k = k as u64;
            assert_eq!(
                (f.seq, f.tick, f.stamp, f.ready),
                (k, Some(k), Nanos(k * 4_000_000), f.stamp)
            );
            assert_eq!(
                (f.width, f.height, f.rgb.len()),
                (W, H, (W * H * 3) as usize)
            );
            let (_, w, h) = jpeg::decode_to_rgb(&f.jpeg).expect("jpeg");
            assert_eq!((w, h), (W, H));
        }
        // Equal states give equal frames (ticks 0, 4, 8, … share a pose).
        assert!(frames[0].rgb == frames[4].rgb);
        assert!(frames[0].jpeg == frames[8].jpeg);
        if cam.name == "scene" {
            assert!(frames[0].rgb != frames[1].rgb, "the cube moved");
        }
        // And the same bytes as a render on this thread.
        let s0 = state(&[at(1.5, 0.0, 0.0)]);
        let v = camera_view(cam, &s0).expect("view");
        assert!(render(&m, &s0, &v) == frames[0].rgb);
    }
}

#[test]
fn a_full_queue_drops_and_counts_without_waiting() {
    let m = Arc::new(model(vec![Mesh::cuboid([0.1; 3], RED)]));
    let cams = &sim_cams()[..1];
    // Nobody reads the frames: the camera thread blocks on its second frame, its state queue
    // fills up, and later offers drop.
    let (tx, rx) = camera_channel(1);
    let mut sc = SimCameras::spawn(m, cams, vec![tx], 80).expect("spawn");
    let mut trigger = sc.take_trigger().expect("trigger");
    let s = state(&[at(1.5, 0.0, 0.0)]);
    let mut taken = 0;
    for _ in 0..40 {
        taken += trigger.offer(&s, false);
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let dropped: Vec<u64> = trigger.dropped().collect();
    assert_eq!(dropped.len(), 1);
    assert!(
        dropped[0] > 0 && taken as u64 + dropped[0] == 40,
        "{taken} {dropped:?}"
    );
    drop(rx);
    drop(trigger);
    let stats = sc.finish();
    assert_eq!(stats[0].dropped, dropped[0]);
    assert!(stats[0].frames <= 2);
}

#[test]
fn pacing_follows_the_camera_rate() {
    let m = Arc::new(model(vec![]));
    let cams = &sim_cams()[..1];
    let (tx, rx) = camera_channel(64);
    let mut sc = SimCameras::spawn(m, cams, vec![tx], 80).expect("spawn");
    let t = sc.trigger_mut().expect("trigger");
    t.set_paced(true);
    let mut taken = 0;
    // One second of 4 ms ticks at 30 fps: 30 frames.
    for k in 0..250u64 {
        let s = SceneState {
            stamp: Nanos(k * 4_000_000),
            ..SceneState::default()
        };
        taken += t.offer(&s, true);
    }
    assert_eq!(taken, 30);
    let stats = sc.finish();
    assert_eq!(stats[0].frames, 30);
    assert_eq!(rx.try_iter().count(), 30);
}

#[test]
fn spawn_rejects_bad_setups() {
    let m = Arc::new(SceneModel::default());
    let cams = sim_cams();
    let (tx, _rx) = camera_channel(1);
    assert!(SimCameras::spawn(m.clone(), &cams, vec![tx.clone()], 90).is_err());
    assert!(SimCameras::spawn(m.clone(), &cams[..1], vec![tx.clone()], 0).is_err());
    let v4l2 = CameraConfig {
        source: CameraSource::V4l2 {
            device: "/dev/video0".into(),
            format: unibidex_camera::PixelFormat::Mjpeg,
            exposure: unibidex_camera::config::Exposure::Default,
        },
        ..cams[0].clone()
    };
    assert!(SimCameras::spawn(m, &[v4l2], vec![tx], 90).is_err());
}
