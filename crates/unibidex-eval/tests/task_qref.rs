//! The per-task Q_ref sets the simulated operator records before each task's trials.

use unibidex_eval::qref::{RECORD_PAIRS, record_seed, record_task_qref};
use unibidex_eval::trial::{TrialOptions, follower_model};
use unibidex_eval::{QrefVariant, Subtask, SuiteOptions, run_suite};
use unibidex_pipeline::QRefSet;
use unibidex_pipeline::pipeline::arm_limits;

#[test]
fn each_task_records_8_to_12_pairs_within_the_limits_and_the_sets_differ() {
    let opts = TrialOptions::default();
    let limits = arm_limits(&follower_model(), 1.0).expect("limits");
    let mut sets = vec![];
    for t in Subtask::ALL {
        let r = record_task_qref(t, record_seed(0, t), &opts).expect("recorded");
        let n = r.file.pairs.len();
        eprintln!("{}: {n} pairs in {:.1} s simulated", t.name(), r.sim_s);
        assert!((8..=12).contains(&n), "{}: {n} pairs", t.name());
        assert_eq!(n, RECORD_PAIRS);
        r.set
            .check_limits(&limits)
            .expect("within the joint limits");
        // The pairs of one set are distinct postures.
        for (i, a) in r.file.pairs.iter().enumerate() {
            for b in &r.file.pairs[i + 1..] {
                assert_ne!((a.left, a.right), (b.left, b.right));
            }
        }
        // The file text loads back as the same set (the format `unibidex calibrate` writes).
        let text = r.toml(0).expect("toml");
        assert!(text.starts_with("# Q_ref recorded by `unibidex eval`"));
        assert_eq!(QRefSet::from_toml(&text).expect("loads"), r.set);
        assert_ne!(r.set, QRefSet::default_xarm7());
        sets.push(r.set);
    }
    for (i, a) in sets.iter().enumerate() {
        for b in &sets[i + 1..] {
            assert_ne!(a, b, "two tasks recorded the same set");
        }
    }
    // Deterministic: the same seed records the same set.
    let t = Subtask::TowelFolding;
    let again = record_task_qref(t, record_seed(0, t), &opts).expect("recorded");
    assert_eq!(again.set, sets[2]);
}

#[test]
fn a_suite_with_both_variants_runs_them_side_by_side() {
    let opts = SuiteOptions {
        trials: 1,
        subtasks: vec![Subtask::TowelFolding],
        qref: vec![QrefVariant::Task, QrefVariant::Global],
        ..SuiteOptions::default()
    };
    let r = run_suite(&opts, &|_, _| {}).expect("suite");
    let kinds: Vec<_> = r
        .cells
        .iter()
        .map(|c| (c.modality.name(), c.controller.name(), c.qref))
        .collect();
    assert_eq!(
        kinds,
        vec![
            ("vr", "unibidex", Some(QrefVariant::Task)),
            ("vr", "unibidex", Some(QrefVariant::Global)),
            ("vr", "naive-vr", None),
            ("lf", "unibidex", Some(QrefVariant::Task)),
            ("lf", "unibidex", Some(QrefVariant::Global)),
            ("lf", "naive-lf", None),
        ]
    );
    assert_eq!(r.task_qref.len(), 1);
    let s = unibidex_eval::report::summarize(&r);
    let json = serde_json::to_value(&s).expect("json");
    assert_eq!(json["results"][0]["qref"], "task");
    assert_eq!(json["results"][1]["qref"], "global");
    assert!(json["results"][2].get("qref").is_none());
}
