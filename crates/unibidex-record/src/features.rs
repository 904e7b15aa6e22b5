//! The per-frame features of a unibidex dataset and how each is read from a [`CycleRecord`].
//!
//! A feature is a fixed-length vector (`shape = [dim]`) of one dtype. The list is data, not code
//! paths: the parquet schema, `meta/info.json`, the stats and the frame extraction all iterate the
//! same [`FeatureSet`], so a new feature (or, later, a `video` feature stored outside the parquet
//! file) is one more entry.

use serde_json::{Value, json};
use unibidex_core::{Arm, ArmRecord, CycleRecord, DOF, Pose};

/// The storage type of a feature's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DType {
    /// 32-bit float (`"float32"`).
    F32,
    /// 64-bit signed integer (`"int64"`).
    I64,
}

impl DType {
    /// The LeRobot / Hugging Face dtype name.
    pub fn name(self) -> &'static str {
        match self {
            DType::F32 => "float32",
            DType::I64 => "int64",
        }
    }
}

/// Reads one feature's values from a cycle record into `out` (`out.len()` = the feature's dim).
pub type Extract = fn(&CycleRecord, &mut [f64]);

/// One feature of the dataset.
#[derive(Debug, Clone)]
pub struct FeatureSpec {
    /// The column name, e.g. `observation.state`.
    pub key: &'static str,
    /// The value type.
    pub dtype: DType,
    /// One name per element; the feature's shape is `[names.len()]`.
    pub names: Vec<String>,
    /// How the values are read from a cycle record.
    pub extract: Extract,
    /// For the per-row camera columns: which video feature fills it, and which of its columns.
    pub camera: Option<(usize, CameraColumn)>,
}

/// A per-row column a camera fills (not read from the cycle record).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CameraColumn {
    /// `camera.<name>.frame_age`: row instant minus the frame's capture stamp, s.
    Age,
    /// `camera.<name>.frame`: the frame's sequence number, and 1 when it repeats the previous
    /// row's frame.
    SeqRepeated,
}

/// One camera's video feature, `observation.images.<name>` (stored in mp4 files, not in the
/// parquet data).
#[derive(Debug, Clone, PartialEq)]
pub struct VideoFeature {
    /// The camera's name.
    pub name: String,
    /// `observation.images.<name>`.
    pub key: String,
    /// Frame width, pixels.
    pub width: u32,
    /// Frame height, pixels.
    pub height: u32,
    /// The video's codec.
    pub codec: crate::video::VideoCodec,
}

impl VideoFeature {
    /// The video feature of camera `name`.
    pub fn new(name: &str, width: u32, height: u32, codec: crate::video::VideoCodec) -> Self {
        Self {
            name: name.to_string(),
            key: format!("observation.images.{name}"),
            width,
            height,
            codec,
        }
    }

    /// The feature's `meta/info.json` entry (as LeRobot v3.0 writes it).
    pub fn info_json(&self, fps: u32) -> Value {
        json!({
            "dtype": "video",
            "shape": [self.height, self.width, 3],
            "names": ["height", "width", "channels"],
            "info": {
                "video.height": self.height,
                "video.width": self.width,
                "video.codec": self.codec.name(),
                "video.pix_fmt": "yuv420p",
                "video.fps": fps,
                "video.channels": 3,
                "has_audio": false,
                "is_depth_map": false,
            }
        })
    }
}

impl FeatureSpec {
    /// Number of values per frame.
    pub fn dim(&self) -> usize {
        self.names.len()
    }

    /// The feature's `meta/info.json` entry.
    pub fn info_json(&self) -> Value {
        json!({"dtype": self.dtype.name(), "shape": [self.dim()], "names": self.names})
    }
}

/// The features recorded per frame, in column order.
#[derive(Debug, Clone)]
pub struct FeatureSet {
    /// The features.
    pub features: Vec<FeatureSpec>,
    /// The video features (one per camera), stored outside the parquet data.
    pub videos: Vec<VideoFeature>,
}

/// The bookkeeping columns every LeRobot dataset has, after the recorded features.
pub const DEFAULT_FEATURES: [(&str, DType); 5] = [
    ("timestamp", DType::F32),
    ("frame_index", DType::I64),
    ("episode_index", DType::I64),
    ("index", DType::I64),
    ("task_index", DType::I64),
];

impl FeatureSet {
    /// The unibidex bimanual xArm-7 feature set.
    pub fn bimanual_xarm7() -> Self {
        Self {
            videos: Vec::new(),
            features: vec![
                spec(
                    "observation.state",
                    DType::F32,
                    joints_and_gripper(),
                    |r, o| {
                        per_arm(r, o, 8, |a, o| {
                            o[..DOF].copy_from_slice(a.state.q.as_slice());
                            o[DOF] = a.state.gripper;
                        })
                    },
                ),
                spec("observation.velocity", DType::F32, joints(""), |r, o| {
                    per_arm(r, o, DOF, |a, o| o.copy_from_slice(a.state.dq.as_slice()))
                }),
                spec("observation.ee_pose", DType::F32, pose_names(), |r, o| {
                    per_arm(r, o, 7, |a, o| write_pose(&a.tool, o))
                }),
                spec("observation.tau_ext", DType::F32, joints(""), |r, o| {
                    per_arm(r, o, DOF, |a, o| {
                        o.copy_from_slice(a.haptic.tau_ext.as_slice())
                    })
                }),
                spec("action", DType::F32, joints_and_gripper(), |r, o| {
                    per_arm(r, o, 8, |a, o| {
                        o[..DOF].copy_from_slice(a.command.position.as_slice());
                        o[DOF] = a.command.gripper;
                    })
                }),
                spec("action.joint_velocity", DType::F32, joints(""), |r, o| {
                    per_arm(r, o, DOF, |a, o| {
                        o.copy_from_slice(a.command.velocity.as_slice())
                    })
                }),
                spec("action.ee_pose", DType::F32, pose_names(), |r, o| {
                    per_arm(r, o, 7, |a, o| write_pose(&a.target, o))
                }),
                spec("control.ik_residual", DType::F32, arm_names(""), |r, o| {
                    per_arm(r, o, 1, |a, o| o[0] = a.ik_residual)
                }),
                spec(
                    "control.tracking_error",
                    DType::F32,
                    arm_names2("position_m", "rotation_rad"),
                    |r, o| {
                        per_arm(r, o, 2, |a, o| {
                            o[0] = a.tracking_error_m;
                            o[1] = a.tracking_error_rad;
                        })
                    },
                ),
                spec(
                    "control.manipulability",
                    DType::F32,
                    arm_names(""),
                    |r, o| per_arm(r, o, 1, |a, o| o[0] = a.manipulability),
                ),
                spec("control.engaged", DType::I64, arm_names(""), |r, o| {
                    per_arm(r, o, 1, |a, o| o[0] = f64::from(u8::from(a.engaged)))
                }),
                spec(
                    "control.limit_hits",
                    DType::I64,
                    arm_names2("joint_limit", "velocity_limit"),
                    |r, o| {
                        per_arm(r, o, 2, |a, o| {
                            o[0] = f64::from(a.joint_limit_hits);
                            o[1] = f64::from(a.velocity_limit_hits);
                        })
                    },
                ),
                spec(
                    "control.qref_index",
                    DType::I64,
                    vec!["qref_index".into()],
                    |r, o| o[0] = r.qref_index.map_or(-1.0, f64::from),
                ),
                spec(
                    "control.watchdog",
                    DType::I64,
                    vec!["watchdog".into()],
                    |r, o| o[0] = f64::from(u8::from(r.watchdog)),
                ),
                spec(
                    "control.watchdog_trips",
                    DType::I64,
                    vec!["watchdog_trips".into()],
                    |r, o| o[0] = f64::from(r.watchdog_trips),
                ),
                spec(
                    "control.inter_arm_distance",
                    DType::F32,
                    vec!["distance_m".into()],
                    |r, o| o[0] = r.inter_arm_distance_m,
                ),
            ],
        }
    }

    /// Adds one camera: its video feature and its two per-row columns (`camera.<name>.frame_age`,
    /// `camera.<name>.frame`).
    pub fn with_camera(mut self, video: VideoFeature) -> Self {
        let i = self.videos.len();
        // Keys are made once per camera and session and live as long as the process.
        let age: &'static str =
            Box::leak(format!("camera.{}.frame_age", video.name).into_boxed_str());
        let frame: &'static str =
            Box::leak(format!("camera.{}.frame", video.name).into_boxed_str());
        let mut a = spec(age, DType::F32, vec!["seconds".into()], |_, _| {});
        a.camera = Some((i, CameraColumn::Age));
        let mut f = spec(
            frame,
            DType::I64,
            vec!["seq".into(), "repeated".into()],
            |_, _| {},
        );
        f.camera = Some((i, CameraColumn::SeqRepeated));
        self.features.push(a);
        self.features.push(f);
        self.videos.push(video);
        self
    }

    /// Total values per frame over all features.
    pub fn total_dim(&self) -> usize {
        self.features.iter().map(FeatureSpec::dim).sum()
    }

    /// The `features` object of `meta/info.json`: the recorded features followed by the default
    /// bookkeeping columns.
    pub fn info_json(&self, fps: u32) -> Value {
        let mut m = serde_json::Map::new();
        for v in &self.videos {
            m.insert(v.key.clone(), v.info_json(fps));
        }
        for f in &self.features {
            m.insert(f.key.to_string(), f.info_json());
        }
        for (key, dtype) in DEFAULT_FEATURES {
            m.insert(
                key.to_string(),
                json!({"dtype": dtype.name(), "shape": [1], "names": null}),
            );
        }
        Value::Object(m)
    }
}

fn spec(key: &'static str, dtype: DType, names: Vec<String>, extract: Extract) -> FeatureSpec {
    FeatureSpec {
        key,
        dtype,
        names,
        extract,
        camera: None,
    }
}

/// Runs `f` for each arm on its `stride`-long slice of `out` (left first).
fn per_arm(r: &CycleRecord, out: &mut [f64], stride: usize, f: impl Fn(&ArmRecord, &mut [f64])) {
    for arm in Arm::BOTH {
        let i = arm.index() * stride;
        if let Some(slot) = out.get_mut(i..i + stride) {
            f(&r.arms[arm], slot);
        }
    }
}

/// Position then quaternion `x, y, z, qx, qy, qz, qw`.
fn write_pose(p: &Pose, o: &mut [f64]) {
    let t = &p.translation.vector;
    let q = p.rotation.quaternion();
    o[0] = t.x;
    o[1] = t.y;
    o[2] = t.z;
    o[3] = q.i;
    o[4] = q.j;
    o[5] = q.k;
    o[6] = q.w;
}

fn joints(suffix: &str) -> Vec<String> {
    Arm::BOTH
        .iter()
        .flat_map(|a| (1..=DOF).map(move |j| format!("{}_joint{j}{suffix}", a.name())))
        .collect()
}

fn joints_and_gripper() -> Vec<String> {
    Arm::BOTH
        .iter()
        .flat_map(|a| {
            (1..=DOF)
                .map(move |j| format!("{}_joint{j}", a.name()))
                .chain(std::iter::once(format!("{}_gripper", a.name())))
        })
        .collect()
}

fn pose_names() -> Vec<String> {
    Arm::BOTH
        .iter()
        .flat_map(|a| {
            ["x", "y", "z", "qx", "qy", "qz", "qw"]
                .into_iter()
                .map(move |c| format!("{}_{c}", a.name()))
        })
        .collect()
}

fn arm_names(suffix: &str) -> Vec<String> {
    Arm::BOTH
        .iter()
        .map(|a| format!("{}{suffix}", a.name()))
        .collect()
}

fn arm_names2(a: &str, b: &str) -> Vec<String> {
    Arm::BOTH
        .iter()
        .flat_map(|arm| [format!("{}_{a}", arm.name()), format!("{}_{b}", arm.name())])
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn state_layout_is_left_then_right_with_grippers() {
        let mut r = CycleRecord::default();
        r.arms.left.state.q[0] = 1.0;
        r.arms.left.state.gripper = 0.5;
        r.arms.right.state.q[6] = -2.0;
        r.arms.right.state.gripper = 0.25;
        let fs = FeatureSet::bimanual_xarm7();
        let f = &fs.features[0];
        assert_eq!(f.dim(), 16);
        let mut out = vec![0.0; 16];
        (f.extract)(&r, &mut out);
        assert_eq!(out[0], 1.0);
        assert_eq!(out[7], 0.5);
        assert_eq!(out[14], -2.0);
        assert_eq!(out[15], 0.25);
        assert_eq!(f.names[8], "right_joint1");
    }

    #[test]
    fn every_feature_fills_its_dim_without_panicking() {
        let r = CycleRecord::default();
        for f in FeatureSet::bimanual_xarm7().features {
            let mut out = vec![f64::NAN; f.dim()];
            (f.extract)(&r, &mut out);
            assert!(out.iter().all(|v| v.is_finite()), "{}", f.key);
        }
    }
}
