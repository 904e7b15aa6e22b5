//! The paper's other claims per trial, and the operator scaling of the sensitivity sweep.

use unibidex_core::Modality;
use unibidex_eval::operator::OperatorParams;
use unibidex_eval::sensitivity::{default_sweep, point_options};
use unibidex_eval::{Subtask, SuiteOptions, TrialOptions, run_subtask};
use unibidex_pipeline::ControllerKind;

#[test]
fn a_trial_measures_margins_clamps_and_overshoot_consistently() {
    let o = run_subtask(
        Subtask::TowelFolding,
        Modality::Vr,
        ControllerKind::NaiveVr,
        7,
        &TrialOptions::default(),
    )
    .expect("trial");
    let m = o.metrics;
    assert!(m.ticks > 0 && m.jerk_n > 0, "{m:?}");
    // The follower starts at home, well inside its limits, and the safety layer keeps a margin.
    assert!(
        m.min_limit_margin_rad > 0.0 && m.min_limit_margin_rad < std::f64::consts::PI,
        "{m:?}"
    );
    assert!(m.overshoot_max_m >= 0.0 && m.overshoot_sum_m >= m.overshoot_max_m - 1e-12);
    if m.overshoot_events == 0 {
        assert_eq!(m.overshoot_max_m, 0.0);
    }
    assert!(m.overshoot_sum_m <= f64::from(m.overshoot_events) * m.overshoot_max_m + 1e-12);
    assert!(m.min_inter_arm_m.is_finite() && m.min_inter_arm_m > 0.0);
}

#[test]
fn operator_scaling_changes_only_what_it_documents() {
    let d = OperatorParams::default();
    assert_eq!(d.scaled(1.0, 1.0), d);
    let s = d.scaled(2.0, 3.0);
    assert_eq!(
        s.max_speed_m_s,
        [d.max_speed_m_s[0] * 2.0, d.max_speed_m_s[1] * 2.0]
    );
    assert!((s.fitts_a_s - d.fitts_a_s / 2.0).abs() < 1e-15);
    assert!((s.fitts_b_s - d.fitts_b_s / 2.0).abs() < 1e-15);
    assert!((s.lf_calibration_rad - 3.0 * d.lf_calibration_rad).abs() < 1e-15);
    assert_eq!(s.reaction_s, d.reaction_s);
    assert_eq!(s.endpoint_noise, d.endpoint_noise);
    assert_eq!(d.scaled(1.0, 0.0).lf_calibration_rad, 0.0);
    // Nonsense scales leave the operator as it is.
    assert_eq!(d.scaled(f64::NAN, -1.0), d);
}

#[test]
fn the_sweep_varies_one_parameter_at_a_time_and_runs_calibration_on_leader_arms_only() {
    let base = SuiteOptions::default();
    let pts = default_sweep();
    assert!(
        pts.iter()
            .all(|p| p.operator_speed == 1.0 || p.calib_offset_scale == 1.0)
    );
    assert_eq!(
        pts.iter()
            .filter(|p| p.operator_speed == 1.0 && p.calib_offset_scale == 1.0)
            .count(),
        1
    );
    for p in &pts {
        let o = point_options(&base, p);
        let want = base
            .trial
            .operator
            .scaled(p.operator_speed, p.calib_offset_scale);
        assert_eq!(o.trial.operator, want);
        if p.lf_only {
            assert!(p.calib_offset_scale != 1.0);
            assert!(!o.cells.is_empty() && o.cells.iter().all(|c| c.0 == Modality::Lf));
        } else {
            assert_eq!(o.cells, base.cells);
        }
    }
}
