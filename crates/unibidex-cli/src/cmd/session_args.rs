//! The session flags several subcommands share (`--config`, `--controller`, `--seed`,
//! `--modality`, `--duration`, `--json`, `--trace`), declared once and flattened into each.

use clap::Args;
use std::path::PathBuf;
use unibidex_core::Modality;
use unibidex_pipeline::ControllerKind;
use unibidex_station::{ConfigError, FileConfig};

/// `--config FILE`.
#[derive(Debug, Clone, Args)]
pub struct ConfigArg {
    /// Config file (TOML; tables [pipeline], [cell], [sim], [vr], [scripted], key qref).
    #[arg(id = "config", long = "config", value_name = "CONFIG")]
    pub file: Option<PathBuf>,
}

impl ConfigArg {
    /// Reads the config file, or the defaults without one.
    pub fn load(&self) -> Result<FileConfig, ConfigError> {
        FileConfig::load(self.file.as_deref())
    }
}

/// `--controller NAME`.
#[derive(Debug, Clone, Args)]
pub struct ControllerArg {
    /// Control law: unibidex, naive-vr or naive-lf (default: the config's
    /// `pipeline.controller`, else unibidex).
    #[arg(id = "controller", long = "controller", value_name = "CONTROLLER", value_parser = super::sim::parse_controller)]
    pub kind: Option<ControllerKind>,
}

impl ControllerArg {
    /// The flag's control law, else the config's.
    pub fn of(&self, cfg: &FileConfig) -> ControllerKind {
        cfg.controller(self.kind)
    }
}

/// `--seed N`.
#[derive(Debug, Clone, Args)]
pub struct SeedArg {
    /// Random seed (sensor noise, operator noise) (default: the config's `sim.seed`, else 0).
    #[arg(id = "seed", long = "seed", value_name = "SEED")]
    pub value: Option<u64>,
}

impl SeedArg {
    /// The flag's seed, else the config's.
    pub fn of(&self, cfg: &FileConfig) -> u64 {
        cfg.seed(self.value)
    }
}

/// `--modality vr|lf` of the scripted operator.
#[derive(Debug, Clone, Args)]
pub struct ModalityFlag {
    /// Modality of the scripted operator (default: lf for naive-lf, else vr).
    #[arg(
        id = "modality",
        long = "modality",
        value_name = "MODALITY",
        value_enum
    )]
    pub value: Option<super::sim::ModalityArg>,
}

impl ModalityFlag {
    /// The scripted operator's modality for a control law.
    pub fn of(&self, controller: ControllerKind) -> Modality {
        super::sim::default_modality(controller, self.value)
    }
}

/// `--duration S`.
#[derive(Debug, Clone, Args)]
pub struct DurationArg {
    /// Session length, s, a finite number greater than 0 (default: the length of the scripted
    /// or replayed input; live input runs until Ctrl-C or an e-stop).
    #[arg(id = "duration", long = "duration", value_name = "DURATION", value_parser = super::common::parse_duration, allow_hyphen_values = true)]
    pub seconds: Option<f64>,
}

/// `--json`.
#[derive(Debug, Clone, Args)]
pub struct JsonArg {
    /// Print the summary as one JSON object.
    #[arg(long)]
    pub json: bool,
}

/// `--trace FILE`.
#[derive(Debug, Clone, Args)]
pub struct TraceArg {
    /// Write one JSON line per tick to this file.
    #[arg(id = "trace", long = "trace", value_name = "TRACE")]
    pub file: Option<PathBuf>,
}
