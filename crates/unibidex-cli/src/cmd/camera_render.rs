//! `unibidex camera render`: re-runs a scripted session of the simulated cell (deterministic for
//! a seed) and renders one simulated camera at given instants, synchronously, into PPM files: an
//! independent reference for what a recorded video should show at each row.

use super::common::open_input;
use super::session_args::{ConfigArg, ControllerArg, DurationArg, ModalityFlag, SeedArg};
use super::sim::{FollowerKind, build_follower_with_scene};
use anyhow::{Context, bail};
use clap::Args;
use std::path::PathBuf;
use std::sync::Arc;
use unibidex_camera::CameraConfig;
use unibidex_camera::render::{Renderer, SceneModel, camera_view};
use unibidex_core::{CycleRecord, SceneState};
use unibidex_runtime::{CycleObserver, Session, SessionOptions};
use unibidex_station::{InputSpec, build_pipeline};

/// Arguments of `unibidex camera render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// The camera to render (from the config's `[[cameras]]`, or the default scene, wrist_left
    /// and wrist_right).
    #[arg(long)]
    pub camera: String,
    /// Instants to render, ns of simulated time, separated by commas: each renders the newest
    /// tick at or before it (the tick a dataset row at that instant holds).
    #[arg(long, value_delimiter = ',', required = true)]
    pub at: Vec<u64>,
    /// Output directory: one `<camera>-<instant>.ppm` (binary RGB) per instant.
    #[arg(long)]
    pub out: PathBuf,
    /// Control law, as for `unibidex sim`.
    #[command(flatten)]
    pub controller: ControllerArg,
    /// Config file, as for `unibidex sim`.
    #[command(flatten)]
    pub config: ConfigArg,
    /// Modality of the scripted operator, as for `unibidex sim`.
    #[command(flatten)]
    pub modality: ModalityFlag,
    /// Random seed, as for `unibidex sim`.
    #[command(flatten)]
    pub seed: SeedArg,
    /// Session length (default: the scripted input's).
    #[command(flatten)]
    pub duration: DurationArg,
}

struct RenderAt {
    cam: CameraConfig,
    model: Arc<SceneModel>,
    renderer: Renderer,
    scene: Box<SceneState>,
    at: Vec<u64>,
    next: usize,
    period_ns: u64,
    out: PathBuf,
    rgb: Vec<u8>,
    error: Option<anyhow::Error>,
    written: usize,
}

impl RenderAt {
    fn write(&mut self, instant: u64) -> anyhow::Result<()> {
        let view = camera_view(&self.cam, &self.scene)
            .with_context(|| format!("camera `{}` has no view", self.cam.name))?;
        self.renderer
            .render(&self.model, &self.scene, &view, &mut self.rgb)
            .map_err(|e| anyhow::anyhow!("rendering: {e}"))?;
        let p = self.out.join(format!("{}-{instant}.ppm", self.cam.name));
        let mut bytes = format!("P6\n{} {}\n255\n", self.cam.width, self.cam.height).into_bytes();
        bytes.extend_from_slice(&self.rgb);
        std::fs::write(&p, bytes).with_context(|| format!("writing {}", p.display()))?;
        self.written += 1;
        Ok(())
    }
}

impl CycleObserver for RenderAt {
    fn on_cycle(&mut self, _rec: &CycleRecord) {}

    fn on_cycle_with(&mut self, rec: &CycleRecord, follower: &dyn unibidex_hal::BimanualFollower) {
        let end = rec.stamp.0 + self.period_ns;
        let mut have = false;
        while self.error.is_none() && self.next < self.at.len() && self.at[self.next] < end {
            let t = self.at[self.next];
            self.next += 1;
            if t < rec.stamp.0 {
                continue;
            }
            if !have {
                if !follower.scene_state(&mut self.scene) {
                    self.error = Some(anyhow::anyhow!("the follower has no simulated scene"));
                    return;
                }
                self.scene.stamp = rec.stamp;
                self.scene.tick = rec.tick;
                have = true;
            }
            if let Err(e) = self.write(t) {
                self.error = Some(e);
            }
        }
    }
}

/// Runs `unibidex camera render`.
pub fn run(args: RenderArgs) -> anyhow::Result<()> {
    let cfg = args.config.load()?;
    let controller = args.controller.of(&cfg);
    let seed = args.seed.of(&cfg);
    let cam = cfg
        .camera_configs()?
        .into_iter()
        .find(|c| c.name == args.camera)
        .with_context(|| format!("no camera named `{}`", args.camera))?;
    if !cam.is_sim() {
        bail!("camera `{}` is not a simulated camera", cam.name);
    }
    let modality = args.modality.of(controller);
    let input = open_input(&InputSpec::Scripted, &cfg, modality, seed)?;
    let pipeline = build_pipeline(&cfg, controller, input.device.modality())?;
    let (follower, scene) = build_follower_with_scene(FollowerKind::Sim, &cfg, seed)?;
    let model = scene.context("the simulated cell has no scene")?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("creating {}", args.out.display()))?;
    let period_ns = (pipeline.config().dt() * 1e9).round() as u64;
    let mut at = args.at.clone();
    at.sort_unstable();
    let duration = args.duration.seconds.or(input.duration_s);
    let mut session = Session {
        pipeline,
        input: input.device,
        follower,
        haptics: input.haptics,
    };
    let mut obs = RenderAt {
        renderer: Renderer::new(cam.width, cam.height),
        rgb: vec![0; cam.width as usize * cam.height as usize * 3],
        cam,
        model,
        scene: Box::default(),
        at,
        next: 0,
        period_ns,
        out: args.out.clone(),
        error: None,
        written: 0,
    };
    let mut observers: Vec<&mut dyn CycleObserver> = vec![&mut obs];
    session.run(
        SessionOptions {
            realtime: false,
            duration_s: duration,
        },
        &mut observers,
        &mut |_| {},
    )?;
    drop(input.keep);
    if let Some(e) = obs.error {
        return Err(e);
    }
    eprintln!("rendered {} of {} instants", obs.written, obs.at.len());
    Ok(())
}
