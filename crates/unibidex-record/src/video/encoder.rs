//! One video encoder: an `ffmpeg` process fed raw `yuv420p` frames (converted from the cameras'
//! RGB here, [`super::yuv`]) on its standard input, writing a constant-frame-rate mp4 whose
//! presentation times are exactly `k / fps`.
//!
//! Frames are streamed while the episode runs, so stopping an episode only waits for the frames
//! still in the encoder's pipe, not for a whole encode.

use crate::error::{RecordError, Result};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};

/// A video codec of the dataset's video features.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VideoCodec {
    /// H.264 through libx264 (the default: about 0.15 of a core per 640×480×30 camera at the
    /// `superfast` preset, where a software AV1 encoder needs more than a core).
    H264,
    /// AV1 through libsvtav1 (what LeRobot writes by default; smaller files, far more CPU).
    Av1,
}

impl VideoCodec {
    /// The canonical codec name, as PyAV reports it and `meta/info.json` records it.
    pub fn name(self) -> &'static str {
        match self {
            VideoCodec::H264 => "h264",
            VideoCodec::Av1 => "av1",
        }
    }

    /// The ffmpeg encoder.
    pub fn encoder(self) -> &'static str {
        match self {
            VideoCodec::H264 => "libx264",
            VideoCodec::Av1 => "libsvtav1",
        }
    }

    /// Parses `h264` or `av1`.
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "h264" => Some(VideoCodec::H264),
            "av1" => Some(VideoCodec::Av1),
            _ => None,
        }
    }
}

/// How videos are encoded.
#[derive(Debug, Clone, PartialEq)]
pub struct VideoSettings {
    /// The codec.
    pub codec: VideoCodec,
    /// Constant rate factor (quality; lower is better).
    pub crf: u32,
    /// Encoder preset (`superfast` for libx264; a number 0–13 for libsvtav1).
    pub preset: String,
    /// Keyframe interval, frames (LeRobot uses 2: every other frame can be decoded alone).
    pub gop: u32,
    /// The ffmpeg executable.
    pub ffmpeg: PathBuf,
}

impl Default for VideoSettings {
    fn default() -> Self {
        Self::for_codec(VideoCodec::H264)
    }
}

impl VideoSettings {
    /// Defaults for `codec`: libx264 `superfast` CRF 23, or libsvtav1 preset 12 CRF 30
    /// (LeRobot's own setting); GOP 2.
    pub fn for_codec(codec: VideoCodec) -> Self {
        let (crf, preset) = match codec {
            VideoCodec::H264 => (23, "superfast"),
            VideoCodec::Av1 => (30, "12"),
        };
        Self {
            codec,
            crf,
            preset: preset.to_string(),
            gop: 2,
            ffmpeg: PathBuf::from("ffmpeg"),
        }
    }

    /// Checks that ffmpeg runs and has the codec's encoder; the error names what to install.
    pub fn check_encoder(&self) -> Result<()> {
        let out = Command::new(&self.ffmpeg)
            .args(["-hide_banner", "-encoders"])
            .stdin(Stdio::null())
            .stderr(Stdio::null())
            .output()
            .map_err(|e| RecordError::Encoder(format!(
                "cannot run `{}` ({e}): video recording needs ffmpeg; install Debian's `ffmpeg` \
                 package (apt-get install ffmpeg), or record with --cameras none",
                self.ffmpeg.display()
            )))?;
        let list = String::from_utf8_lossy(&out.stdout);
        let enc = self.codec.encoder();
        if !list.split_whitespace().any(|w| w == enc) {
            return Err(RecordError::Encoder(format!(
                "`{}` has no {enc} encoder for {} video: install Debian's `ffmpeg` package \
                 (it includes libx264 and libsvtav1), or choose another codec",
                self.ffmpeg.display(),
                self.codec.name()
            )));
        }
        Ok(())
    }

    /// The mp4 track timescale: a multiple of `fps`, so that every frame time `k / fps` is an
    /// exact integer tick (a 1/1000 timescale would round 1/30 s by up to 0.5 ms).
    pub fn timescale(fps: u32) -> u32 {
        fps.max(1) * 512
    }
}

/// A running encoder of one episode of one camera.
#[derive(Debug)]
pub struct EpisodeEncoder {
    child: Child,
    stdin: Option<ChildStdin>,
    path: PathBuf,
    width: usize,
    height: usize,
    frame_bytes: usize,
    /// The frame being written, converted to `yuv420p` (reused from frame to frame).
    yuv: Vec<u8>,
    frames: u64,
}

impl EpisodeEncoder {
    /// Starts ffmpeg writing `path` (`width`×`height` RGB frames at `fps`).
    pub fn start(
        settings: &VideoSettings,
        path: &Path,
        width: u32,
        height: u32,
        fps: u32,
    ) -> Result<Self> {
        if let Some(dir) = path.parent() {
            crate::storage::create_dir_all(dir)?;
        }
        let mut cmd = Command::new(&settings.ffmpeg);
        cmd.args(["-hide_banner", "-loglevel", "error", "-y"])
            .args(["-f", "rawvideo", "-pix_fmt", "yuv420p"])
            .args(["-s", &format!("{width}x{height}")])
            .args(["-framerate", &fps.to_string()])
            .args(["-i", "pipe:0", "-an"])
            .args(["-c:v", settings.codec.encoder()])
            .args(["-g", &settings.gop.to_string()])
            .args(["-crf", &settings.crf.to_string()])
            .args(["-preset", &settings.preset])
            .args(["-pix_fmt", "yuv420p"]);
        match settings.codec {
            // No B-frames: with a GOP of 2 they buy nothing, and without them the mp4 needs no
            // edit list, so stream-copied concatenations keep exact times.
            VideoCodec::H264 => {
                cmd.args(["-bf", "0", "-threads", "1"]);
            }
            VideoCodec::Av1 => {
                cmd.args(["-svtav1-params", "lp=1"]);
            }
        }
        cmd.args([
            "-video_track_timescale",
            &VideoSettings::timescale(fps).to_string(),
        ])
        .args(["-f", "mp4"])
        .arg(path)
        .stdin(Stdio::piped())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
        let mut child = cmd.spawn().map_err(|e| {
            RecordError::Encoder(format!(
                "cannot start `{}` ({e}): install Debian's `ffmpeg` package",
                settings.ffmpeg.display()
            ))
        })?;
        let stdin = child.stdin.take();
        Ok(Self {
            child,
            stdin,
            path: path.to_path_buf(),
            width: width as usize,
            height: height as usize,
            frame_bytes: width as usize * height as usize * 3,
            yuv: Vec::with_capacity(super::yuv::yuv420p_len(width as usize, height as usize)),
            frames: 0,
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Frames written so far.
    pub fn frames(&self) -> u64 {
        self.frames
    }

    /// Writes one RGB frame, converted to `yuv420p` (blocks while the encoder's pipe is full).
    pub fn push(&mut self, rgb: &[u8]) -> Result<()> {
        if rgb.len() != self.frame_bytes {
            return Err(RecordError::Encoder(format!(
                "frame of {} bytes, the encoder takes {}",
                rgb.len(),
                self.frame_bytes
            )));
        }
        let Some(stdin) = self.stdin.as_mut() else {
            return Err(RecordError::Encoder("the encoder's input is closed".into()));
        };
        super::yuv::rgb_to_yuv420p(rgb, self.width, self.height, &mut self.yuv);
        if let Err(e) = stdin.write_all(&self.yuv) {
            let why = self.stderr_tail();
            return Err(RecordError::Encoder(format!(
                "the video encoder for {} stopped taking frames ({e}){why}",
                self.path.display()
            )));
        }
        self.frames += 1;
        Ok(())
    }

    fn stderr_tail(&mut self) -> String {
        use std::io::Read;
        let _ = self.child.kill();
        let mut s = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut s);
        }
        let _ = self.child.wait();
        let s = s.trim();
        if s.is_empty() {
            String::new()
        } else {
            format!(": {}", s.lines().last().unwrap_or(s))
        }
    }

    /// Closes the input and waits for the encoder to write the file; returns the frame count.
    pub fn finish(mut self) -> Result<u64> {
        use std::io::Read;
        drop(self.stdin.take());
        let mut err = String::new();
        if let Some(mut e) = self.child.stderr.take() {
            let _ = e.read_to_string(&mut err);
        }
        let status = self
            .child
            .wait()
            .map_err(|e| RecordError::io("wait for the video encoder", &self.path, e))?;
        if !status.success() {
            let _ = std::fs::remove_file(&self.path);
            let err = err.trim();
            if err.contains("No space left") {
                return Err(RecordError::StorageFull {
                    path: self.path.clone(),
                });
            }
            return Err(RecordError::Encoder(format!(
                "the video encoder for {} failed ({status}): {}",
                self.path.display(),
                err.lines().last().unwrap_or("no message")
            )));
        }
        Ok(self.frames)
    }

    /// Stops the encoder and removes its file (a discarded take).
    pub fn abort(mut self) {
        drop(self.stdin.take());
        let _ = self.child.kill();
        let _ = self.child.wait();
        let _ = std::fs::remove_file(&self.path);
    }
}

impl Drop for EpisodeEncoder {
    fn drop(&mut self) {
        if self.stdin.is_some() {
            drop(self.stdin.take());
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Appends one mp4 to another by stream copy (no re-encode): frame times continue exactly, both
/// files being constant-rate at the same fps and timescale. Several cameras' files are joined in
/// parallel, one job each.
#[derive(Debug)]
pub struct ConcatJob {
    child: Child,
    list: PathBuf,
    out: PathBuf,
    current: PathBuf,
    next: PathBuf,
}

impl ConcatJob {
    /// Starts joining `next` onto `current` into `out`.
    pub fn spawn(ffmpeg: &Path, current: &Path, next: &Path, out: &Path) -> Result<Self> {
        let list = out.with_extension("ffconcat");
        let esc = |p: &Path| p.display().to_string().replace('\'', "'\\''");
        let text = format!(
            "ffconcat version 1.0\nfile '{}'\nfile '{}'\n",
            esc(current),
            esc(next)
        );
        std::fs::write(&list, text).map_err(|e| RecordError::io("write", &list, e))?;
        let child = Command::new(ffmpeg)
            .args(["-hide_banner", "-loglevel", "error", "-y"])
            .args(["-f", "concat", "-safe", "0", "-i"])
            .arg(&list)
            .args(["-c", "copy", "-f", "mp4"])
            .arg(out)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn();
        let child = match child {
            Ok(c) => c,
            Err(e) => {
                let _ = std::fs::remove_file(&list);
                return Err(RecordError::Encoder(format!(
                    "cannot run ffmpeg to join videos: {e}"
                )));
            }
        };
        Ok(Self {
            child,
            list,
            out: out.to_path_buf(),
            current: current.to_path_buf(),
            next: next.to_path_buf(),
        })
    }

    /// Waits for the join; the output is removed if it failed.
    pub fn wait(self) -> Result<()> {
        let o = self.child.wait_with_output();
        let _ = std::fs::remove_file(&self.list);
        let o = o.map_err(|e| RecordError::io("wait for ffmpeg", &self.out, e))?;
        if !o.status.success() {
            let _ = std::fs::remove_file(&self.out);
            let err = String::from_utf8_lossy(&o.stderr);
            if err.contains("No space left") {
                return Err(RecordError::StorageFull { path: self.out });
            }
            return Err(RecordError::Encoder(format!(
                "joining {} onto {} failed: {}",
                self.next.display(),
                self.current.display(),
                err.trim().lines().last().unwrap_or("no message")
            )));
        }
        Ok(())
    }
}
