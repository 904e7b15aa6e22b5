//! One module per subcommand group. Each defines its clap arguments and a `run` function.

pub mod bench;
pub mod bench_latency;
pub mod bench_leader;
pub mod bench_loop;
pub mod bench_vr_client;
pub mod calibrate;
pub mod camera;
pub mod camera_render;
pub mod cameras;
pub mod common;
#[cfg(test)]
mod config_corpus;
pub mod eval;
pub mod haptics;
pub mod haptics_xarm;
pub mod leader;
pub mod leader_hold;
pub mod limiter;
pub mod model;
pub mod pair_keys;
pub mod record;
pub mod record_args;
pub mod settings;
pub mod sim;
pub mod status;
pub mod teleop;
pub mod view;
pub mod view_log;
pub mod vr;
pub mod xarm;
