//! Runs the whole suite from the library and prints the table and the wall time (the same code
//! `unibidex eval` runs; handy for timing a release build of this crate alone).
//!
//! `cargo run --release -p unibidex-eval --example suite -- [TRIALS] [SEED]`

use unibidex_eval::report::{markdown, summarize, write_report};
use unibidex_eval::{SuiteOptions, run_suite};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let trials: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(40);
    let seed: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(0);
    let opts = SuiteOptions {
        trials,
        seed,
        ..SuiteOptions::default()
    };
    let t0 = std::time::Instant::now();
    match run_suite(&opts, &|d, n| eprint!("\r{d}/{n} trials")) {
        Ok(r) => {
            eprintln!();
            print!("{}", markdown(&summarize(&r), &r.subtasks));
            if let Some(dir) = args.get(3)
                && let Err(e) = write_report(std::path::Path::new(dir), &r)
            {
                eprintln!("report: {e}");
            }
            println!("\nwall time {:.1} s", t0.elapsed().as_secs_f64());
        }
        Err(e) => eprintln!("error: {e}"),
    }
}
