//! Camera settings: one `[[cameras]]` table per camera in the TOML config.
//!
//! ```toml
//! [[cameras]]                      # a USB/UVC camera through V4L2
//! name = "wrist_left"
//! device = "/dev/v4l/by-id/usb-…-video-index0"
//! width = 640
//! height = 480
//! fps = 30
//! format = "mjpeg"                 # or "yuyv"
//! exposure = "auto"                # or a fixed exposure time in µs, e.g. 8000
//!
//! [[cameras]]                      # a simulated camera in the simulated cell
//! name = "scene"
//! mount = "world"                  # or "left_flange" / "right_flange"
//! position = [0.0, -0.9, 1.2]      # m, in the mount's frame
//! look_at = [0.0, 0.0, 0.8]        # world mounts: the point the camera looks at
//! fov_deg = 60.0                   # vertical field of view
//! ```
//!
//! A table with `device` is a real camera, one with `mount` a simulated one. Camera frames follow
//! the optical convention: +z along the optical axis, +x to the right of the image, +y down.

use crate::error::CameraError;
use serde::Deserialize;
use std::path::PathBuf;

/// Pixel formats a V4L2 camera can be asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Deserialize, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PixelFormat {
    /// Motion-JPEG (compressed on the camera; preferred: a 640×480×30 stream is ~9 Mbit/s).
    Mjpeg,
    /// Packed YUV 4:2:2 (uncompressed: ~147 Mbit/s at 640×480×30, more than one saturates USB 2).
    Yuyv,
}

impl PixelFormat {
    /// The V4L2 fourcc.
    pub fn fourcc(self) -> [u8; 4] {
        match self {
            PixelFormat::Mjpeg => *b"MJPG",
            PixelFormat::Yuyv => *b"YUYV",
        }
    }

    /// The format of a fourcc, if it is one of ours.
    pub fn from_fourcc(f: [u8; 4]) -> Option<Self> {
        match &f {
            b"MJPG" => Some(PixelFormat::Mjpeg),
            b"YUYV" => Some(PixelFormat::Yuyv),
            _ => None,
        }
    }
}

/// Exposure control of a V4L2 camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Exposure {
    /// Leave the camera's setting alone.
    Default,
    /// Auto exposure (aperture priority). With auto-exposure priority on, a dim scene lowers the
    /// frame rate: `camera check` shows it.
    Auto,
    /// Manual exposure, this long (µs; V4L2 takes it in units of 100 µs).
    Manual {
        /// Exposure time, µs.
        us: u32,
    },
}

/// Where a simulated camera is mounted.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Mount {
    /// Fixed in the world (the cell's frame).
    World,
    /// On the left arm's flange.
    LeftFlange,
    /// On the right arm's flange.
    RightFlange,
}

/// Where a camera's frames come from.
#[derive(Debug, Clone, PartialEq)]
pub enum CameraSource {
    /// A V4L2 device.
    V4l2 {
        /// The device node (prefer `/dev/v4l/by-id/…`, stable across replugs).
        device: PathBuf,
        /// The pixel format asked for.
        format: PixelFormat,
        /// Exposure control.
        exposure: Exposure,
    },
    /// A camera rendered from the simulated cell.
    Sim {
        /// What it is mounted on.
        mount: Mount,
        /// Its position in the mount's frame, m.
        position: [f64; 3],
        /// World mounts: the world point it looks at.
        look_at: [f64; 3],
        /// Flange mounts: its orientation in the flange frame, roll-pitch-yaw (degrees, applied
        /// about the flange's x, then y, then z).
        rpy_deg: [f64; 3],
        /// Vertical field of view, degrees.
        fov_deg: f64,
    },
}

/// One camera.
#[derive(Debug, Clone, PartialEq)]
pub struct CameraConfig {
    /// Its name: the dataset feature is `observation.images.<name>`, the raw-log topic
    /// `/camera/<name>`.
    pub name: String,
    /// Image width, pixels (even: the video is 4:2:0).
    pub width: u32,
    /// Image height, pixels (even).
    pub height: u32,
    /// Frames per second.
    pub fps: u32,
    /// Where the frames come from.
    pub source: CameraSource,
}

/// A `[[cameras]]` table as written.
#[derive(Debug, Clone, Deserialize, serde::Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CameraToml {
    /// See [`CameraConfig::name`].
    pub name: String,
    /// A V4L2 device node.
    pub device: Option<PathBuf>,
    /// A simulated camera's mount.
    pub mount: Option<Mount>,
    /// Width, pixels (default 640).
    pub width: Option<u32>,
    /// Height, pixels (default 480).
    pub height: Option<u32>,
    /// Frames per second (default 30).
    pub fps: Option<u32>,
    /// V4L2 pixel format (default `mjpeg`).
    pub format: Option<PixelFormat>,
    /// V4L2 exposure: `"auto"`, or a fixed time in µs.
    pub exposure: Option<toml_exposure::ExposureToml>,
    /// Simulated: position in the mount's frame, m.
    pub position: Option<[f64; 3]>,
    /// Simulated, world mount: the point looked at.
    pub look_at: Option<[f64; 3]>,
    /// Simulated, flange mount: orientation in the flange frame, degrees.
    pub rpy_deg: Option<[f64; 3]>,
    /// Simulated: vertical field of view, degrees (default 60).
    pub fov_deg: Option<f64>,
}

/// The `exposure` key: a string or a number.
pub mod toml_exposure {
    use serde::{Deserialize, Serialize};

    /// `exposure = "auto"` or `exposure = 8000` (µs).
    #[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
    #[serde(untagged)]
    pub enum ExposureToml {
        /// `"auto"`.
        Mode(String),
        /// A fixed exposure time, µs.
        Micros(f64),
    }
}

fn finite3(name: &str, key: &str, v: [f64; 3]) -> Result<[f64; 3], CameraError> {
    if v.iter().all(|x| x.is_finite()) {
        Ok(v)
    } else {
        Err(CameraError::Config(format!(
            "camera `{name}`: {key} must be three finite numbers, got {v:?}"
        )))
    }
}

impl CameraToml {
    /// Checks the table and turns it into a [`CameraConfig`].
    pub fn resolve(&self) -> Result<CameraConfig, CameraError> {
        let name = self.name.trim().to_string();
        let bad = |m: String| Err(CameraError::Config(format!("camera `{name}`: {m}")));
        if name.is_empty()
            || !name
                .chars()
                .all(|c| c.is_ascii_lowercase() || c.is_ascii_digit() || c == '_')
        {
            return Err(CameraError::Config(format!(
                "camera name `{}` must be lowercase letters, digits and `_` (it becomes the \
                 feature observation.images.<name>)",
                self.name
            )));
        }
        let width = self.width.unwrap_or(640);
        let height = self.height.unwrap_or(480);
        let fps = self.fps.unwrap_or(30);
        if !(16..=4096).contains(&width) || !(16..=4096).contains(&height) {
            return bad(format!("size {width}×{height} is outside 16..4096"));
        }
        if !width.is_multiple_of(2) || !height.is_multiple_of(2) {
            return bad(format!(
                "size {width}×{height}: width and height must be even (the video is yuv420p)"
            ));
        }
        if !(1..=240).contains(&fps) {
            return bad(format!("fps {fps} is outside 1..240"));
        }
        let source = match (&self.device, self.mount) {
            (Some(_), Some(_)) => return bad("give either `device` or `mount`, not both".into()),
            (None, None) => {
                return bad("give `device` (a V4L2 camera) or `mount` (a simulated camera)".into());
            }
            (Some(device), None) => {
                if self.position.is_some()
                    || self.look_at.is_some()
                    || self.rpy_deg.is_some()
                    || self.fov_deg.is_some()
                {
                    return bad(
                        "position, look_at, rpy_deg and fov_deg are for simulated cameras".into(),
                    );
                }
                let exposure = match &self.exposure {
                    None => Exposure::Default,
                    Some(toml_exposure::ExposureToml::Mode(m)) if m == "auto" => Exposure::Auto,
                    Some(toml_exposure::ExposureToml::Mode(m)) => {
                        return bad(format!(
                            "exposure `{m}`: use \"auto\" or a time in µs (e.g. 8000)"
                        ));
                    }
                    Some(toml_exposure::ExposureToml::Micros(us)) => {
                        if !us.is_finite() || *us < 100.0 || *us > 10_000_000.0 {
                            return bad(format!("exposure {us} µs is outside 100 µs .. 10 s"));
                        }
                        Exposure::Manual { us: *us as u32 }
                    }
                };
                CameraSource::V4l2 {
                    device: device.clone(),
                    format: self.format.unwrap_or(PixelFormat::Mjpeg),
                    exposure,
                }
            }
            (None, Some(mount)) => {
                if self.format.is_some() || self.exposure.is_some() {
                    return bad("format and exposure are for V4L2 cameras".into());
                }
                let fov = self.fov_deg.unwrap_or(60.0);
                if !fov.is_finite() || !(5.0..=170.0).contains(&fov) {
                    return bad(format!("fov_deg {fov} is outside 5..170"));
                }
                let position = finite3(&name, "position", self.position.unwrap_or([0.0; 3]))?;
                let look_at = match (mount, self.look_at) {
                    (Mount::World, Some(l)) => finite3(&name, "look_at", l)?,
                    (Mount::World, None) => {
                        return bad("a world-mounted camera needs `look_at`".into());
                    }
                    (_, Some(_)) => {
                        return bad(
                            "look_at is for world mounts; flange mounts take rpy_deg".into()
                        );
                    }
                    (_, None) => [0.0; 3],
                };
                let rpy_deg = match (mount, self.rpy_deg) {
                    (Mount::World, Some(_)) => {
                        return bad(
                            "rpy_deg is for flange mounts; world mounts take look_at".into()
                        );
                    }
                    (_, r) => finite3(&name, "rpy_deg", r.unwrap_or([0.0; 3]))?,
                };
                if mount == Mount::World {
                    let d: f64 = (0..3).map(|i| (look_at[i] - position[i]).powi(2)).sum();
                    if d.sqrt() < 1e-3 {
                        return bad("look_at must differ from position".into());
                    }
                }
                CameraSource::Sim {
                    mount,
                    position,
                    look_at,
                    rpy_deg,
                    fov_deg: fov,
                }
            }
        };
        Ok(CameraConfig {
            name,
            width,
            height,
            fps,
            source,
        })
    }
}

/// Checks a whole `[[cameras]]` list: every table, and names unique.
pub fn resolve_all(tables: &[CameraToml]) -> Result<Vec<CameraConfig>, CameraError> {
    let mut out: Vec<CameraConfig> = Vec::with_capacity(tables.len());
    for t in tables {
        let c = t.resolve()?;
        if out.iter().any(|o| o.name == c.name) {
            return Err(CameraError::Config(format!(
                "two cameras are named `{}`",
                c.name
            )));
        }
        out.push(c);
    }
    Ok(out)
}

impl CameraConfig {
    /// The simulated cell's default cameras: a scene camera over the table and a wrist camera on
    /// each arm's flange, 640×480 at 30 fps.
    pub fn sim_defaults() -> Vec<CameraConfig> {
        let sim = |name: &str, source| CameraConfig {
            name: name.to_string(),
            width: 640,
            height: 480,
            fps: 30,
            source,
        };
        // Under the front of the gripper body, looking down and slightly back.
        let wrist = |mount| CameraSource::Sim {
            mount,
            position: [0.055, 0.0, 0.12],
            look_at: [0.0; 3],
            rpy_deg: [-15.0, 0.0, 90.0],
            fov_deg: 75.0,
        };
        vec![
            sim(
                "scene",
                CameraSource::Sim {
                    mount: Mount::World,
                    position: [1.45, 0.0, 0.8],
                    look_at: [0.35, 0.0, 0.08],
                    rpy_deg: [0.0; 3],
                    fov_deg: 55.0,
                },
            ),
            sim("wrist_left", wrist(Mount::LeftFlange)),
            sim("wrist_right", wrist(Mount::RightFlange)),
        ]
    }

    /// `true` for a simulated camera.
    pub fn is_sim(&self) -> bool {
        matches!(self.source, CameraSource::Sim { .. })
    }

    /// The dataset feature key, `observation.images.<name>`.
    pub fn feature_key(&self) -> String {
        format!("observation.images.{}", self.name)
    }
}
