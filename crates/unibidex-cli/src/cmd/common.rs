//! What several subcommands share besides their flags: opening inputs (with the VR pairing
//! links printed), the episode pedal, what records a session, `--duration` and `--on-interrupt`.
//! The config file, the pipeline and the inputs themselves are resolved in `unibidex_station`.

use anyhow::bail;
use std::path::Path;
use unibidex_core::Modality;
use unibidex_pipeline::ControllerKind;
use unibidex_station::{FileConfig, InputSpec, OpenInput};

/// Opens the named input (see [`unibidex_station::open_input`]) and, for VR input, prints the
/// headset's pairing links.
pub fn open_input(
    spec: &InputSpec,
    cfg: &FileConfig,
    modality: Modality,
    seed: u64,
) -> anyhow::Result<OpenInput> {
    let input = unibidex_station::open_input(spec, cfg, modality, seed)?;
    if let Some(server) = input.vr_server() {
        super::vr::print_pairing(server, false);
    }
    Ok(input)
}

/// What records a session, for its raw log and episodes: a new session id, the controller,
/// the modality and this software's version.
pub fn session_info(
    controller: ControllerKind,
    modality: Modality,
) -> unibidex_record::SessionInfo {
    unibidex_record::SessionInfo::new(
        Some(controller.name().to_string()),
        Some(modality.name().to_string()),
    )
}

/// The valid range of `--duration`, as said in its error message.
const DURATION_RANGE: &str = "a finite number of seconds greater than 0, e.g. 30 or 1.5";

/// Parses `--duration`: a finite number of seconds greater than 0.
pub fn parse_duration(s: &str) -> Result<f64, String> {
    let d: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("not a number: use {DURATION_RANGE}"))?;
    if d.is_finite() && d > 0.0 {
        Ok(d)
    } else {
        Err(format!("out of range: use {DURATION_RANGE}"))
    }
}

/// Opens the episode pedal given by `--pedal PATH` (or, when recording, the config's
/// `[pedal] path`), if any. `--pedal` without `--record` is refused.
pub fn open_pedal(
    flag: Option<&Path>,
    cfg: &FileConfig,
    recording: bool,
) -> anyhow::Result<Option<unibidex_record::PedalInput>> {
    if flag.is_some() && !recording {
        bail!("--pedal starts and stops recorded episodes: add --record DIR");
    }
    let Some(path) = flag.or(cfg.pedal.path.as_deref()).filter(|_| recording) else {
        return Ok(None);
    };
    let pedal = unibidex_record::PedalInput::start(path, &cfg.pedal)?;
    eprintln!(
        "recording: pedal {}: {}",
        path.display(),
        cfg.pedal.keys().describe()
    );
    Ok(Some(pedal))
}

/// The recorder's episodes are driven in the record crate (every front end gets the same ones).
pub use unibidex_record::RecordObserver;

/// What a stop by a signal does with the episode being recorded (`--on-interrupt`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, clap::ValueEnum)]
pub enum OnInterrupt {
    /// Save it, as a normal stop does.
    #[default]
    Save,
    /// Discard it.
    Discard,
}

impl From<OnInterrupt> for unibidex_record::OnInterrupt {
    fn from(o: OnInterrupt) -> Self {
        match o {
            OnInterrupt::Save => Self::Save,
            OnInterrupt::Discard => Self::Discard,
        }
    }
}

impl OnInterrupt {
    /// The command that ends the episode in progress (see
    /// [`unibidex_record::OnInterrupt::final_command`]).
    pub fn final_command(self) -> unibidex_record::EpisodeCmd {
        unibidex_record::OnInterrupt::from(self).final_command()
    }
}

impl unibidex_record::FrameFeed for super::cameras::SimFeed {
    fn on_tick(
        &mut self,
        rec: &unibidex_core::CycleRecord,
        follower: &dyn unibidex_hal::BimanualFollower,
        episode_started: bool,
    ) {
        super::cameras::SimFeed::on_tick(self, rec, follower, episode_started);
    }
}
