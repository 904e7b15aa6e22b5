//! Time to save one episode (stop → episode on disk: data file, episodes metadata, tasks, stats,
//! info, all written atomically), for 15 s, 5 min and 1 h of 250 Hz records at 30 fps; the
//! dataset-wide quantile estimate over many episodes (recomputed at every save); and the cost of
//! the control thread's `push`.

use divan::Bencher;
use unibidex_record::dataset::{DatasetOptions, DatasetWriter, EpisodeFrames};
use unibidex_record::episode::EpisodeBuilder;
use unibidex_record::synth::record;
use unibidex_record::{CycleSink, FeatureSet, Recorder, RecorderConfig};

fn main() {
    divan::main();
}

/// The frames of an episode of `seconds` of 250 Hz records, resampled at 30 fps.
fn episode(seconds: u64) -> EpisodeFrames {
    let mut b = EpisodeBuilder::new(FeatureSet::bimanual_xarm7(), 30);
    b.start("bench");
    for t in 0..seconds * 250 {
        b.push(&record(t));
    }
    b.stop()
        .map(|e| e.frames)
        .unwrap_or_else(|| EpisodeFrames::new(&FeatureSet::bimanual_xarm7()))
}

#[divan::bench(args = [15, 300, 3600], sample_count = 5)]
fn save_episode(bencher: Bencher, seconds: u64) {
    let frames = episode(seconds);
    bencher
        .with_inputs(|| {
            let dir = tempfile::tempdir().unwrap();
            let w = DatasetWriter::open(dir.path().join("ds"), DatasetOptions::default()).unwrap();
            (dir, w)
        })
        .bench_local_refs(|(_dir, w)| w.save_episode("bench", &frames).unwrap());
}

/// The worst case of the default data-file cap (16 MiB of columns): a 5 min episode saved into
/// a data file that already holds 40 episodes of 15 s (≈ 10 MiB), so the whole file (≈ 15 MiB)
/// is rewritten.
#[divan::bench(sample_count = 5)]
fn save_5min_episode_into_a_nearly_full_data_file(bencher: Bencher) {
    let long = episode(300);
    let short = episode(15);
    bencher
        .with_inputs(|| {
            let dir = tempfile::tempdir().unwrap();
            let mut w =
                DatasetWriter::open(dir.path().join("ds"), DatasetOptions::default()).unwrap();
            for _ in 0..40 {
                w.save_episode("bench", &short).unwrap();
            }
            (dir, w)
        })
        .bench_local_refs(|(_dir, w)| w.save_episode("bench", &long).unwrap());
}

/// The stats of one episode (min/max/mean/std and the exact quantiles of every element), part
/// of each save.
#[divan::bench(args = [300, 3600], sample_count = 5)]
fn episode_stats(bencher: Bencher, seconds: u64) {
    use unibidex_record::stats::FeatureStats;
    let frames = episode(seconds);
    let n = FeatureSet::bimanual_xarm7().features.len();
    bencher.bench_local(|| {
        (0..n)
            .map(|i| FeatureStats::compute(frames.column(i), frames.dim(i)).count)
            .sum::<u64>()
    });
}

/// The dataset-wide quantiles of every feature (125 elements) of a dataset of `episodes`
/// episodes, as each save recomputes them.
#[divan::bench(args = [100, 1000, 10000], sample_count = 5)]
fn dataset_quantiles(bencher: Bencher, episodes: usize) {
    use unibidex_record::quantile::QuantileMixture;
    use unibidex_record::stats::FeatureStats;
    let fs = FeatureSet::bimanual_xarm7();
    let frames = episode(15);
    let per: Vec<FeatureStats> = (0..fs.features.len())
        .map(|i| FeatureStats::compute(frames.column(i), frames.dim(i)))
        .collect();
    let mut mixtures: Vec<QuantileMixture> = per
        .iter()
        .map(|s| QuantileMixture::new(s.mean.len()))
        .collect();
    for e in 0..episodes {
        for (m, s) in mixtures.iter_mut().zip(&per) {
            // Shift each episode a little so the knots do not coincide.
            let shift = e as f64 * 1e-3;
            let sh = |v: &[f64]| v.iter().map(|x| x + shift).collect::<Vec<_>>();
            let q = s.quantiles.as_ref().map(|q| q.clone().map(|v| sh(&v)));
            m.push(s.count, &sh(&s.min), &sh(&s.max), q.as_ref());
        }
    }
    bencher.bench_local(|| {
        mixtures
            .iter()
            .map(|m| m.quantiles().map_or(0, |q| q[0].len()))
            .sum::<usize>()
    });
}

/// Resampling and buffering 5 min of records (done as they arrive, on the writer thread).
#[divan::bench(sample_count = 5)]
fn build_5min_episode() -> EpisodeFrames {
    episode(300)
}

/// One `push` from the control thread (queue never full here: the writer drains it).
#[divan::bench(sample_count = 20, sample_size = 500)]
fn control_thread_push(bencher: Bencher) {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path().join("ds"));
    cfg.raw_log = false;
    cfg.queue_capacity = 1 << 20;
    let rec = Recorder::start(cfg).unwrap();
    let mut sink = rec.sink();
    let r = record(1);
    bencher.bench_local(|| sink.push(divan::black_box(&r)));
}
