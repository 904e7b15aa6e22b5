//! Replays the kept fuzz corpus (`fuzz/corpus/<target>/`) through the same functions the fuzz
//! targets call, so an ordinary `cargo test` catches a decoder that regresses on any input the
//! fuzzer ever kept (and on the crash reproducers added there after a fix).

use std::path::PathBuf;
use std::time::{Duration, Instant};

fn corpus_dir(target: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../fuzz/corpus")
        .join(target)
}

#[test]
fn every_target_has_a_seeded_corpus_and_every_file_replays() {
    let mut total = 0usize;
    for t in unibidex_fuzz::TARGETS {
        let dir = corpus_dir(t.name);
        let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("corpus {}: {e}", dir.display()))
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_file())
            .collect();
        files.sort();
        assert!(!files.is_empty(), "corpus of {} is empty", t.name);
        for f in &files {
            let data = std::fs::read(f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            let start = Instant::now();
            (t.run)(&data);
            // A hang in a decoder shows as one input taking far longer than the others.
            assert!(
                start.elapsed() < Duration::from_secs(10),
                "{} took {:?}",
                f.display(),
                start.elapsed()
            );
        }
        total += files.len();
    }
    eprintln!("replayed {total} corpus files");
}

#[test]
fn targets_match_the_fuzz_crate() {
    // Every target here has a libFuzzer binary in fuzz/fuzz_targets/ and the reverse.
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../fuzz/fuzz_targets");
    let mut bins: Vec<String> = std::fs::read_dir(&dir)
        .expect("fuzz/fuzz_targets")
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            e.path()
                .file_stem()
                .and_then(|s| s.to_str())
                .map(str::to_string)
        })
        .collect();
    bins.sort();
    let mut names: Vec<String> = unibidex_fuzz::TARGETS
        .iter()
        .map(|t| t.name.to_string())
        .collect();
    names.sort();
    assert_eq!(bins, names);
}
