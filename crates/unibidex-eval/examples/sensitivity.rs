//! The sensitivity sweep of `unibidex eval --sensitivity` without the command-line front end:
//! `cargo run --release -p unibidex-eval --example sensitivity -- TRIALS [SEED] [OUT_DIR]`
//! runs [`unibidex_eval::sensitivity::default_sweep`] with TRIALS trials per cell (seed SEED,
//! default 0), prints the Markdown table and writes `sensitivity.md` and `sensitivity.json` to
//! OUT_DIR when given.

use unibidex_eval::SuiteOptions;
use unibidex_eval::sensitivity::{default_sweep, run_sweep, summarize_sweep, sweep_markdown};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let trials: usize = args.first().map_or(Ok(40), |s| s.parse())?;
    let seed: u64 = args.get(1).map_or(Ok(0), |s| s.parse())?;
    let opts = SuiteOptions {
        trials,
        seed,
        ..SuiteOptions::default()
    };
    let started = std::time::Instant::now();
    let points = default_sweep();
    let runs = run_sweep(
        &opts,
        &points,
        &|i, d, t| {
            if d == t {
                eprintln!(
                    "point {} of {} done ({:.0} s)",
                    i + 1,
                    points.len(),
                    started.elapsed().as_secs_f64()
                );
            }
        },
        &|| false,
    )?;
    let s = summarize_sweep(&runs);
    let md = sweep_markdown(&s);
    if let Some(dir) = args.get(2) {
        std::fs::create_dir_all(dir)?;
        std::fs::write(format!("{dir}/sensitivity.md"), &md)?;
        std::fs::write(
            format!("{dir}/sensitivity.json"),
            serde_json::to_string_pretty(&s)?,
        )?;
    }
    print!("{md}");
    eprintln!("sweep: {:.1} s wall", started.elapsed().as_secs_f64());
    Ok(())
}
