//! A unibidex station resolved from its config file, the same way for every front end (the
//! command-line tool, the evaluation, any other program driving the arms).
//!
//! - [`config`]: the config file ([`FileConfig`]): its tables, reading it and what it resolves
//!   to (the Q_ref set, the follower model, the simulated cell, the start configuration).
//! - [`validate`]: every setting of the file checked against its stated range, and the checks
//!   that only make sense for the file as a whole.
//! - [`toml_text`]: TOML errors in one line, with the line, the column and the dotted key.
//! - [`pipeline`]: the control pipeline a config and a control law build.
//! - [`scripted`]: the built-in scripted operator a config sets up.
//! - [`input`]: the input devices ([`InputSpec`]) and opening them ([`open_input`]), leader
//!   arms behind the start gate.
//! - [`error`]: the typed errors of all of these.

pub mod config;
pub mod error;
pub mod input;
pub mod pipeline;
pub mod scripted;
pub mod toml_text;
pub mod validate;

pub use config::{FileConfig, ScriptedSettings, VideoToml};
pub use error::{
    ConfigError, InputError, PipelineBuildError, QRefError, SameDevice, ScriptedError,
    SettingsError, UnknownInput, VideoError,
};
pub use input::{InputSpec, OpenInput, check_distinct, default_calibration_file, open_input};
pub use pipeline::build_pipeline;
pub use scripted::{scripted_config, scripted_input, scripted_operator};
