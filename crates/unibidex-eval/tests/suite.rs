//! The suite's own guarantees: the success criterion can fail, and runs are deterministic.

use unibidex_core::Modality;
use unibidex_eval::report::summarize;
use unibidex_eval::suite::CELLS;
use unibidex_eval::{Sabotage, Subtask, SuiteOptions, TrialOptions, run_subtask, run_suite};
use unibidex_pipeline::ControllerKind;

#[test]
fn a_controller_that_ignores_its_targets_scores_zero() {
    // The same trial with and without the sabotage: the working stack succeeds, the one whose
    // commands are dropped (the arms never move) fails.
    let short = TrialOptions {
        time_limit_scale: 0.5,
        ..TrialOptions::default()
    };
    let ok = run_subtask(
        Subtask::ItemUnpacking,
        Modality::Lf,
        ControllerKind::Unibidex,
        3,
        &short,
    )
    .expect("trial");
    assert!(ok.success, "the working stack should succeed: {ok:?}");
    let broken = TrialOptions {
        sabotage: Sabotage::DropCommands,
        ..short
    };
    let opts = SuiteOptions {
        trials: 1,
        seed: 3,
        threads: 2,
        trial: broken,
        ..SuiteOptions::default()
    };
    let r = run_suite(&opts, &|_, _| {}).expect("suite");
    let s = summarize(&r);
    assert_eq!(s.results.len(), CELLS.len());
    for c in &s.results {
        assert_eq!(c.overall.successes, 0, "{}/{}", c.modality, c.controller);
        for st in &c.subtasks {
            assert_eq!(
                st.successes, 0,
                "{} {}/{}",
                st.name, c.modality, c.controller
            );
            assert!(st.time_s.mean.is_none());
        }
    }
}

#[test]
fn same_seed_gives_identical_results_whatever_the_thread_count() {
    let opts = |threads| SuiteOptions {
        trials: 2,
        seed: 11,
        threads,
        subtasks: vec![Subtask::TowelFolding],
        ..SuiteOptions::default()
    };
    let a = run_suite(&opts(2), &|_, _| {}).expect("suite");
    let b = run_suite(&opts(1), &|_, _| {}).expect("suite");
    assert_eq!(a, b);
    let ja = serde_json::to_string(&summarize(&a)).expect("json");
    let jb = serde_json::to_string(&summarize(&b)).expect("json");
    assert_eq!(ja, jb);
    // A different seed changes the scenes and the operator.
    let c = run_suite(
        &SuiteOptions {
            seed: 12,
            ..opts(2)
        },
        &|_, _| {},
    )
    .expect("suite");
    assert_ne!(a, c);
}

#[test]
fn a_stopped_run_keeps_whole_paired_trials_equal_to_a_shorter_run() {
    // Stop once 5 trials (of 4 cells × 3) have finished, on one worker: trial 0 of every cell
    // and trial 1 of the first cell are done, so one whole trial per cell is kept.
    let opts = |trials| SuiteOptions {
        trials,
        seed: 5,
        threads: 1,
        subtasks: vec![Subtask::TowelFolding],
        ..SuiteOptions::default()
    };
    let done = std::sync::atomic::AtomicUsize::new(0);
    let r = unibidex_eval::run_suite_until(
        &opts(3),
        &|_, _| {
            done.fetch_add(1, std::sync::atomic::Ordering::SeqCst);
        },
        &|| done.load(std::sync::atomic::Ordering::SeqCst) > CELLS.len(),
    )
    .expect("suite");
    assert_eq!(r.trials, 1);
    assert!(r.cells.iter().all(|c| c.trials.len() == 1));
    // The kept trials are those a one-trial run gives: same seeds, same outcomes.
    assert_eq!(r, run_suite(&opts(1), &|_, _| {}).expect("suite"));
    // Stopped before anything finished: an error, not an empty table.
    let none = unibidex_eval::run_suite_until(&opts(3), &|_, _| {}, &|| true);
    assert!(matches!(none, Err(unibidex_eval::EvalError::Interrupted)));
}
