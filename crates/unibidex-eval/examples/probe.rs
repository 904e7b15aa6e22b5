//! Runs one subtask trial per cell and prints the outcome (development aid).

use unibidex_eval::suite::CELLS;
use unibidex_eval::{Subtask, TrialOptions, run_subtask};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let which: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(1);
    let task = Subtask::ALL[which.min(4)];
    for (m, c) in CELLS {
        let t0 = std::time::Instant::now();
        match run_subtask(task, m, c, seed, &TrialOptions::default()) {
            Ok(o) => println!(
                "{:?} {:?} {}: success {} {:?} time {:.2}s errs {:?} ops {:?} wall {:.2}s stall {:.2} minman {:.4} mind {:.3}",
                m,
                c,
                task.name(),
                o.success,
                o.failure,
                o.time_s,
                o.goal_errors_m,
                o.operator,
                t0.elapsed().as_secs_f64(),
                o.metrics.stalled_s,
                o.metrics.min_manipulability,
                o.metrics.min_inter_arm_m,
            ),
            Err(e) => println!("{m:?} {c:?}: error {e}"),
        }
    }
}
