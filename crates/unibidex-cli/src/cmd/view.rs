//! `--view` on `sim`, `teleop` and `replay`: the live 3D view of the session in a browser
//! (crates/unibidex-view), on its own port, read-only.
//!
//! The view is opt-in: it opens a port on the lab's network and shows the robots' state to
//! anyone who can reach it, which a batch run (an evaluation, a CI job, a replay on a shared
//! host) should not do unasked, and two sessions on one host would otherwise fight over the
//! port.

use anyhow::Context;
use clap::Args;
use std::net::{IpAddr, Ipv4Addr};
use unibidex_camera::render::SceneModel;
use unibidex_core::{Bimanual, DOF};
use unibidex_pipeline::Pipeline;
use unibidex_view::{SceneDesc, ViewConfig, ViewObserver, ViewServer};

/// The view's options, shared by `sim`, `teleop` and `replay`.
#[derive(Debug, Clone, Args)]
pub struct ViewArgs {
    /// Serve a live 3D view of the cell (read-only) and print its address: arms, grippers,
    /// targets and tracking error, inter-arm distance, engaged/watchdog/recording state.
    #[arg(long)]
    pub view: bool,
    /// Port of the live view (0: any free port).
    #[arg(long, default_value_t = 8090, value_name = "PORT")]
    pub view_port: u16,
    /// Address the live view listens on (default: every interface, so the lab's network
    /// reaches it; 127.0.0.1 keeps it on this machine).
    #[arg(long, value_name = "IP")]
    pub view_bind: Option<IpAddr>,
}

/// A running view: the server and the observer the session feeds.
pub struct View {
    server: ViewServer,
    /// The WebXR server that also serves the view's routes to the headset, if any.
    headset: Option<unibidex_webxr::cell::CellHandle>,
    /// The control-loop side: add it to the session's observers.
    pub observer: ViewObserver,
}

impl View {
    /// The observer that feeds `unibidex status` and the page's latency line (`/status.json`)
    /// from the control thread; `title` names the session, `realtime` whether it keeps
    /// deadlines `period_s` apart, `limiter` the counters of its command limiter.
    pub fn status_observer(
        &self,
        title: &str,
        realtime: bool,
        period_s: f64,
        limiter: unibidex_hal::LimiterCounts,
        recording: bool,
    ) -> unibidex_view::StatusObserver {
        let status = self.server.status();
        status.set_title(title);
        status.set_limiter(limiter);
        status.set_recording(recording);
        status.observer(realtime, period_s)
    }

    /// The follower's output stages (command out, follower) that `unibidex status` shows live.
    pub fn set_output_stages(&self, out: Option<std::sync::Arc<dyn unibidex_hal::OutputStages>>) {
        self.server.status().set_output_stages(out);
    }

    /// The haptic output's own stage (the leader arms' goal currents) that `unibidex status`
    /// shows live.
    pub fn set_haptic_stage(&self, stage: Option<std::sync::Arc<dyn unibidex_hal::HapticStage>>) {
        self.server.status().set_haptic_stage(stage);
    }

    /// The live cameras' store the view serves (see [`super::cameras::SessionCameras::show_in_view`]).
    pub fn cameras(&self) -> std::sync::Arc<unibidex_view::CameraBoard> {
        self.server.cameras()
    }

    /// Stops the server (closing every viewer), and stops serving the cell to a headset.
    pub fn finish(self) {
        if let Some(cell) = &self.headset {
            cell.show(None);
        }
        let viewers = self.server.viewers();
        let contended = self.server.contended();
        tracing::info!(viewers, contended, "view: stopping");
        self.server.shutdown();
    }
}

/// Starts the view when `--view` is given and prints its addresses on stderr. `scene` is the
/// cell's geometry (the simulated cell has one; other followers show tool frames and targets
/// only).
pub fn start(
    args: &ViewArgs,
    scene: Option<&SceneModel>,
    pipeline: &Pipeline,
    title: &str,
    recording: bool,
) -> anyhow::Result<Option<View>> {
    start_quiet(args, scene, pipeline, title, recording, false)
}

/// [`start`], printing the addresses unless `quiet`.
fn start_quiet(
    args: &ViewArgs,
    scene: Option<&SceneModel>,
    pipeline: &Pipeline,
    title: &str,
    recording: bool,
    quiet: bool,
) -> anyhow::Result<Option<View>> {
    if !args.view {
        return Ok(None);
    }
    let bases = *pipeline.bases();
    let safety = &pipeline.config().safety;
    let (slow, stop) = (safety.inter_arm_slow_m, safety.inter_arm_stop_m);
    let qref = pipeline.qref();
    let pairs: Vec<(String, Bimanual<[f64; DOF]>)> = (0..qref.len())
        .map(|k| {
            let (l, r) = qref.pair(k);
            (
                qref.name(k).to_string(),
                Bimanual::new((*l).into(), (*r).into()),
            )
        })
        .collect();
    let desc = match scene {
        Some(m) => SceneDesc::from_model(m, bases, slow, stop),
        None => SceneDesc::empty(bases, slow, stop),
    }
    .with_title(title)
    .with_link_radius(safety.link_radius_m)
    .with_qref(pipeline.model(), &bases, &pairs)
    .context("the live view's Q_ref ghosts")?;
    let cfg = ViewConfig {
        bind: args.view_bind.unwrap_or(IpAddr::V4(Ipv4Addr::UNSPECIFIED)),
        port: args.view_port,
        ..ViewConfig::default()
    };
    let (server, mut observer) =
        ViewServer::start(&cfg, &desc, bases).context("starting the live view (--view)")?;
    observer.set_recording(recording);
    // The model draws followers without cell geometry as capsule chains, and gives every
    // follower its tool-force arrows.
    observer
        .set_model(pipeline.model())
        .context("the live view's arm model")?;
    observer.set_qref(pairs.into_iter().map(|(_, q)| q).collect());
    for url in server.urls().into_iter().filter(|_| !quiet) {
        eprintln!("view: {url} (live 3D view, read-only)");
    }
    Ok(Some(View {
        server,
        observer,
        headset: None,
    }))
}

/// The WebXR server among what keeps a session's input alive (VR input), if any.
pub fn vr_server_in(keep: &[Box<dyn std::any::Any>]) -> Option<&unibidex_webxr::VrServer> {
    keep.iter().find_map(|k| k.downcast_ref())
}

/// [`start`], and with VR input (`vr`, the session's WebXR server) the same view served to
/// the headset's page under `/cell/` on the page's own origin, so that its immersive session
/// renders the simulated cell. Without `--view` the view then listens on the loopback
/// interface only, on any free port, and prints nothing.
pub fn start_with_headset(
    args: &ViewArgs,
    scene: Option<&SceneModel>,
    pipeline: &Pipeline,
    title: &str,
    recording: bool,
    vr: Option<&unibidex_webxr::VrServer>,
) -> anyhow::Result<Option<View>> {
    let (Some(vr), Some(_)) = (vr, scene) else {
        return start(args, scene, pipeline, title, recording);
    };
    let local = ViewArgs {
        view: true,
        view_port: 0,
        view_bind: Some(IpAddr::V4(Ipv4Addr::LOCALHOST)),
    };
    let quiet = !args.view;
    let mut view = start_quiet(
        if quiet { &local } else { args },
        scene,
        pipeline,
        title,
        recording,
        quiet,
    )?;
    if let Some(v) = view.as_mut() {
        let cell = vr.cell();
        cell.show(Some(v.server.router()));
        v.headset = Some(cell);
        tracing::info!("the headset's page shows the simulated cell");
    }
    Ok(view)
}
