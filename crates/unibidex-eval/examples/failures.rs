//! Runs the suite (as `unibidex eval` does: one session per trial) and lists every failed
//! subtask with its reason, the goal errors and the operator's draws.
//!
//! `cargo run --release -p unibidex-eval --example failures -- [TRIALS] [LAST_SUBTASK]`

use unibidex_eval::{Subtask, SuiteOptions, run_suite};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let trials: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(40);
    let last: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(4);
    let opts = SuiteOptions {
        trials,
        subtasks: Subtask::ALL[..=last.min(4)].to_vec(),
        ..SuiteOptions::default()
    };
    match run_suite(&opts, &|d, n| eprint!("\r{d}/{n} trials")) {
        Ok(r) => {
            eprintln!();
            for c in &r.cells {
                for (k, t) in c.trials.iter().enumerate() {
                    for o in t.subtasks.iter().filter(|o| !o.success) {
                        let errs: Vec<String> = o
                            .goal_errors_m
                            .iter()
                            .map(|e| format!("{:.1} mm", e * 1e3))
                            .collect();
                        println!(
                            "{:?} {} trial {k:2} {}: {:?} goal errors [{}] min manip {:.4} lead resets {} regrips {}",
                            c.modality,
                            c.controller.name(),
                            o.subtask.name(),
                            o.failure,
                            errs.join(", "),
                            o.metrics.min_manipulability,
                            o.operator.lead_resets,
                            o.operator.regrips,
                        );
                    }
                }
            }
        }
        Err(e) => eprintln!("error: {e}"),
    }
}
