//! The cell as the simulated cameras see it: scene model, scene state, renders of the default
//! cameras (written as PNGs under the target directory for a visual check).

use std::path::PathBuf;
use unibidex_camera::render::{Renderer, SceneModel, camera_view};
use unibidex_camera::{CameraConfig, jpeg};
use unibidex_core::{Arm, SceneState};
use unibidex_hal::BimanualFollower;
use unibidex_sim::{ObjectSpec, Shape, SimCell, SimConfig, at};

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

use unibidex_testalloc::count as allocations;

fn cell_with_items() -> SimCell {
    let mut cell = SimCell::new(SimConfig::default()).expect("cell");
    cell.add_object(ObjectSpec::cuboid(
        "red_cube",
        [0.025; 3],
        at(0.45, 0.12, 0.025),
        0.1,
    ))
    .expect("cube");
    cell.add_object(ObjectSpec::item(
        "bottle",
        Shape::Cylinder {
            radius: 0.03,
            half_height: 0.09,
        },
        at(0.5, -0.15, 0.09),
        0.3,
        0.8,
    ))
    .expect("bottle");
    cell.add_object(ObjectSpec::item(
        "ball",
        Shape::Ball { radius: 0.035 },
        at(0.62, 0.0, 0.035),
        0.05,
        0.8,
    ))
    .expect("ball");
    cell
}

fn state_of(cell: &SimCell) -> SceneState {
    let mut s = SceneState::default();
    assert!(cell.scene_state(&mut s));
    s
}

fn render(model: &SceneModel, state: &SceneState, cam: &CameraConfig) -> Vec<u8> {
    let view = camera_view(cam, state).expect("a simulated camera");
    let mut r = Renderer::new(cam.width, cam.height);
    let mut rgb = vec![0u8; r.rgb_len()];
    r.render(model, state, &view, &mut rgb).expect("render");
    rgb
}

/// The model with the bodies whose label passes `drop` made invisible.
fn without(model: &SceneModel, drop: impl Fn(&str) -> bool) -> SceneModel {
    let mut m = model.clone();
    for (b, l) in m.bodies.iter_mut().zip(&model.labels) {
        if drop(l) {
            b.triangles.clear();
        }
    }
    m
}

fn differing(a: &[u8], b: &[u8]) -> usize {
    a.chunks(3).zip(b.chunks(3)).filter(|(x, y)| x != y).count()
}

fn write_png(name: &str, w: u32, h: u32, rgb: &[u8]) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("camera-pictures");
    std::fs::create_dir_all(&dir).expect("picture dir");
    let path = dir.join(format!("{name}.png"));
    let file = std::fs::File::create(&path).expect("png file");
    let mut enc = png::Encoder::new(std::io::BufWriter::new(file), w, h);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut wr = enc.write_header().expect("png header");
    wr.write_image_data(rgb).expect("png data");
    path
}

#[test]
fn model_has_a_mesh_per_collider_in_state_order() {
    let cell = cell_with_items();
    let model = cell.scene_model();
    let state = state_of(&cell);
    assert_eq!(model.bodies.len(), usize::from(state.len));
    assert_eq!(model.labels.len(), model.bodies.len());
    // Table, 2 × (base + 7 links + gripper + 2 fingers), 3 objects.
    assert_eq!(model.bodies.len(), 1 + 2 * 11 + 3);
    assert_eq!(model.labels[0], "table");
    assert!(model.labels.iter().any(|l| l == "left gripper"));
    assert!(model.labels.iter().any(|l| l == "right finger 1"));
    assert!(model.labels.iter().any(|l| l.ends_with("red_cube")));
    assert!(model.bodies.iter().all(|b| !b.triangles.is_empty()));
    // The cube's pose is where it was put.
    let i = model
        .labels
        .iter()
        .position(|l| l.ends_with("red_cube"))
        .expect("cube");
    let t = state.poses[i].t;
    assert!((t[0] - 0.45).abs() < 1e-5 && (t[1] - 0.12).abs() < 1e-5);
    // Flanges are the cell's.
    for arm in Arm::BOTH {
        let f = cell.flange_pose(arm).translation.vector;
        let s = state.flanges[arm].t;
        assert!((f.x as f32 - s[0]).abs() < 1e-5 && (f.z as f32 - s[2]).abs() < 1e-5);
    }
    // The same cell gives the same model.
    assert_eq!(cell.scene_model(), model);
}

#[test]
fn scene_state_does_not_allocate() {
    let mut cell = cell_with_items();
    let mut s = Box::<SceneState>::default();
    cell.advance(0.004);
    let (ok, n) = allocations(|| cell.scene_state(&mut s));
    assert!(ok);
    assert_eq!(n, 0, "scene_state allocated {n} times");
    assert_eq!(s.tick, 1);
    assert_eq!(s.stamp, cell.now());
}

#[test]
fn default_cameras_see_the_table_and_the_arms() {
    let cell = cell_with_items();
    let model = cell.scene_model();
    let state = state_of(&cell);
    for cam in CameraConfig::sim_defaults() {
        let full = render(&model, &state, &cam);
        let pixels = (cam.width * cam.height) as usize;
        let non_bg = full.chunks(3).filter(|p| *p != model.background).count();
        let table = differing(
            &full,
            &render(&without(&model, |l| l == "table"), &state, &cam),
        );
        let left = differing(
            &full,
            &render(&without(&model, |l| l.starts_with("left")), &state, &cam),
        );
        let right = differing(
            &full,
            &render(&without(&model, |l| l.starts_with("right")), &state, &cam),
        );
        let objects = differing(
            &full,
            &render(&without(&model, |l| l.starts_with("object")), &state, &cam),
        );
        let path = write_png(&cam.name, cam.width, cam.height, &full);
        eprintln!(
            "{}: {} — non-background {:.1} %, table {:.1} %, left arm {:.1} %, right arm {:.1} %, objects {:.1} %",
            cam.name,
            path.display(),
            100.0 * non_bg as f64 / pixels as f64,
            100.0 * table as f64 / pixels as f64,
            100.0 * left as f64 / pixels as f64,
            100.0 * right as f64 / pixels as f64,
            100.0 * objects as f64 / pixels as f64,
        );
        assert!(non_bg > pixels / 4, "{}: mostly background", cam.name);
        assert!(
            table > pixels / 20,
            "{}: the table is hardly visible",
            cam.name
        );
        assert!(left + right > pixels / 100, "{}: no arm visible", cam.name);
        if cam.name == "scene" {
            assert!(
                left > pixels / 100 && right > pixels / 100,
                "scene: both arms"
            );
            assert!(objects > 0, "scene: the objects");
        }
        // The JPEG of the frame decodes to the same size.
        let j = jpeg::encode_rgb(&full, cam.width, cam.height, 90).expect("jpeg");
        let (_, w, h) = jpeg::decode_to_rgb(&j).expect("decode");
        assert_eq!((w, h), (cam.width, cam.height));
    }
}

#[test]
fn wrist_camera_follows_the_arm() {
    let mut cell = cell_with_items();
    let model = cell.scene_model();
    let cams = CameraConfig::sim_defaults();
    let wrist = cams
        .iter()
        .find(|c| c.name == "wrist_left")
        .expect("wrist camera");
    let scene = cams
        .iter()
        .find(|c| c.name == "scene")
        .expect("scene camera");
    let before = state_of(&cell);
    let wrist0 = render(&model, &before, wrist);
    let scene0 = render(&model, &before, scene);
    // Turn the left arm's first joint: the left wrist view changes, and renders stay
    // deterministic.
    let mut q = cell.joint_positions(Arm::Left);
    q[0] += 0.5;
    cell.reset_joints(Arm::Left, &q).expect("reset");
    cell.advance(0.004);
    let after = state_of(&cell);
    let wrist1 = render(&model, &after, wrist);
    assert!(differing(&wrist0, &wrist1) > wrist0.len() / 3 / 10);
    assert_eq!(render(&model, &after, wrist), wrist1);
    assert_ne!(render(&model, &after, scene), scene0);
}

#[test]
fn render_time_of_the_default_cell() {
    // Printed for the record (a release run: `cargo test --release -p unibidex-sim --test scene
    // -- --nocapture render_time`); no bound asserted, the build and the host vary.
    let cell = cell_with_items();
    let model = cell.scene_model();
    let state = state_of(&cell);
    for cam in CameraConfig::sim_defaults() {
        let view = camera_view(&cam, &state).expect("view");
        let mut r = Renderer::new(cam.width, cam.height);
        let mut rgb = vec![0u8; r.rgb_len()];
        let mut ms = Vec::new();
        for _ in 0..15 {
            let t = std::time::Instant::now();
            r.render(&model, &state, &view, &mut rgb).expect("render");
            ms.push(t.elapsed().as_secs_f64() * 1e3);
        }
        ms.sort_by(f64::total_cmp);
        let t = std::time::Instant::now();
        let j = jpeg::encode_rgb(&rgb, cam.width, cam.height, 90).expect("jpeg");
        let enc = t.elapsed().as_secs_f64() * 1e3;
        eprintln!(
            "{}: {} triangles, render median {:.2} ms (min {:.2}), jpeg q90 {:.2} ms, {} bytes",
            cam.name,
            model.triangle_count(),
            ms[ms.len() / 2],
            ms[0],
            enc,
            j.len()
        );
    }
}
