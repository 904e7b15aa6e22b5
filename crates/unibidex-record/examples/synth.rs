//! Writes a dataset and raw log from synthetic 250 Hz cycle records through the real
//! [`Recorder`], for the Python read-back tests.
//!
//! ```text
//! cargo run -p unibidex-record --example synth -- DIR [--episodes N] [--seconds S] [--fps F]
//!     [--discard] [--budget BYTES] [--hang]
//! ```
//! `--discard` records (and discards) a take before every kept episode; `--hang` starts one more
//! episode and keeps recording in real time until killed; `--budget` limits the bytes written
//! (a full disk). Prints the final recorder status as JSON.

use std::time::Duration;
use unibidex_record::synth::record;
use unibidex_record::{ByteBudget, CycleSink, Recorder, RecorderConfig};

fn arg<T: std::str::FromStr>(args: &[String], name: &str, default: T) -> T {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(dir) = args.first().filter(|a| !a.starts_with("--")) else {
        eprintln!(
            "usage: synth DIR [--episodes N] [--seconds S] [--fps F] [--discard] [--budget BYTES] [--hang]"
        );
        std::process::exit(2);
    };
    let episodes: u64 = arg(&args, "--episodes", 3);
    let seconds: f64 = arg(&args, "--seconds", 2.0);
    let fps: u32 = arg(&args, "--fps", 30);
    let budget: u64 = arg(&args, "--budget", 0);
    let discard = args.iter().any(|a| a == "--discard");
    let hang = args.iter().any(|a| a == "--hang");

    let mut cfg = RecorderConfig::new(dir);
    cfg.dataset.fps = fps;
    if budget > 0 {
        cfg.dataset.budget = ByteBudget::limited(budget);
    }
    let rec = Recorder::start(cfg)?;
    let tasks = [
        rec.intern_task("hand over the cup"),
        rec.intern_task("fold the towel"),
    ];
    let mut sink = rec.sink();
    let mut tick = 0u64;
    let per_episode = (seconds * 250.0).round() as u64;
    let run = |sink: &mut unibidex_record::RecorderSink, rec: &Recorder, n: u64, tick: &mut u64| {
        for _ in 0..n {
            // Back-pressure for this offline generator only: a control loop never waits.
            while rec.status().pushed.saturating_sub(rec.status().processed) > 2048 {
                std::thread::sleep(Duration::from_millis(1));
            }
            sink.push(&record(*tick));
            *tick += 1;
        }
    };
    run(&mut sink, &rec, 25, &mut tick);
    for e in 0..episodes {
        if discard {
            sink.episode(unibidex_record::EpisodeCmd::Start(tasks[0]));
            run(&mut sink, &rec, 100, &mut tick);
            sink.episode(unibidex_record::EpisodeCmd::Discard);
        }
        sink.episode(unibidex_record::EpisodeCmd::Start(tasks[(e % 2) as usize]));
        run(&mut sink, &rec, per_episode, &mut tick);
        sink.episode(unibidex_record::EpisodeCmd::Stop);
        run(&mut sink, &rec, 50, &mut tick);
    }
    if hang {
        // Wait until every episode is saved, then record one more in real time until killed.
        while rec.status().episodes_saved < episodes && rec.status().error.is_none() {
            std::thread::sleep(Duration::from_millis(10));
        }
        println!("{{\"hanging\": true}}");
        sink.episode(unibidex_record::EpisodeCmd::Start(tasks[0]));
        loop {
            sink.push(&record(tick));
            tick += 1;
            std::thread::sleep(Duration::from_millis(4));
        }
    }
    drop(sink);
    let status = match rec.finish() {
        Ok(s) => s,
        Err(e) => {
            println!("{{\"error\": {:?}}}", e.to_string());
            std::process::exit(3);
        }
    };
    println!(
        "{{\"episodes_saved\": {}, \"episodes_discarded\": {}, \"frames_saved\": {}, \"dropped\": {}, \"max_save_ms\": {:.3}, \"error\": {}}}",
        status.episodes_saved,
        status.episodes_discarded,
        status.frames_saved,
        status.dropped,
        status.max_save.as_secs_f64() * 1e3,
        status
            .error
            .map_or("null".to_string(), |e| format!("{e:?}")),
    );
    Ok(())
}
