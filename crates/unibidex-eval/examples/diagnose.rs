//! Runs the suite's trials of one subtask for one cell and prints why each failed (development
//! aid). With `--dump K` the K-th trial is printed tick by tick (every 25th tick, and every tick
//! around a watchdog trip): operator step, leader joints, follower joints, tool and target, what
//! each gripper holds, the items' tilt.
//!
//! `cargo run --release -p unibidex-eval --example diagnose -- SUBTASK CELL [TRIALS] [--dump K]`
//! (SUBTASK 0..4, CELL 0..3 as in `suite::CELLS`, suite seed 0).

use nalgebra::Vector3;
use unibidex_core::{Arm, CycleRecord};
use unibidex_eval::suite::{CELLS, trial_seed};
use unibidex_eval::{Subtask, TrialOptions, run_subtask_probed};
use unibidex_sim::{ObjectHandle, SimCell};

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let task = Subtask::ALL[args
        .get(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(3usize)
        .min(4)];
    let cell: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(2);
    let trials: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(10);
    let dump: Option<usize> = args
        .iter()
        .position(|a| a == "--dump")
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok());
    let n = Subtask::ALL.iter().position(|&t| t == task).unwrap_or(0);
    let (m, c) = CELLS[cell.min(3)];
    let mut fails = std::collections::BTreeMap::new();
    for k in 0..trials {
        if dump.is_some_and(|d| d != k) {
            continue;
        }
        let seed = trial_seed(0, k).wrapping_add(n as u64);
        let mut tick = 0u64;
        let mut trips = 0u32;
        let mut max_tilt = [0.0f64; 4];
        let mut last: Option<CycleRecord> = None;
        let mut probe = |rec: &CycleRecord,
                         cell: &SimCell,
                         op: &unibidex_eval::operator::HumanOperator| {
            tick += 1;
            let nobj = cell.objects().count() as u32;
            let mut tilts = String::new();
            for (i, (h, info)) in cell.objects().enumerate() {
                if info.spec.fixed {
                    continue;
                }
                if let Some(p) = cell.object_pose(h) {
                    let up = p.rotation * Vector3::z();
                    let tilt = up.z.clamp(-1.0, 1.0).acos();
                    let slot = (i % 4).min(3);
                    max_tilt[slot] = max_tilt[slot].max(tilt);
                    tilts += &format!(
                        " {}:({:.3},{:.3},{:.3}) tilt {:.0}°",
                        i,
                        p.translation.x,
                        p.translation.y,
                        p.translation.z,
                        tilt.to_degrees()
                    );
                }
            }
            let _ = nobj;
            let tripped = rec.watchdog_trips > trips;
            trips = rec.watchdog_trips;
            if dump.is_some() && (tick.is_multiple_of(25) || tripped) {
                let mut line = format!(
                    "t {:6.3}{}",
                    tick as f64 * 0.004,
                    if tripped { " TRIP" } else { "" }
                );
                for arm in Arm::BOTH {
                    let a = &rec.arms[arm];
                    let lq = rec.sample.arms[arm]
                        .joints
                        .map(|j| format!("{:.2?}", j.as_slice()))
                        .unwrap_or_default();
                    line += &format!(
                        "\n   {arm:?} step {} err {:.3} man {:.3} held {:?} tool ({:.3},{:.3},{:.3}) target ({:.3},{:.3},{:.3}) q {:.2?} leader {}",
                        op.step_index(arm),
                        a.tracking_error_m,
                        a.manipulability,
                        cell.held_object(arm).map(|ObjectHandle(i)| i),
                        a.tool.translation.x,
                        a.tool.translation.y,
                        a.tool.translation.z,
                        a.target.translation.x,
                        a.target.translation.y,
                        a.target.translation.z,
                        a.state.q.as_slice(),
                        lq
                    );
                }
                let c = cell.contacts();
                println!(
                    "{line}\n   env contacts {:?} force L {:.1?} R {:.1?}\n  {tilts}",
                    c.environment_pairs,
                    c.environment_normal_force.left,
                    c.environment_normal_force.right
                );
            }
            last = Some(*rec);
        };
        match run_subtask_probed(task, m, c, seed, &TrialOptions::default(), &mut probe) {
            Ok(o) => {
                println!(
                    "trial {k:2} seed {seed:20}: {} {:?} at {:.2}s (ticks {tick}) errs {:.3?} trips {trips} max tilt {:.0?}° ops {:?} minman {:.4} stall {:.2}",
                    if o.success { "ok  " } else { "FAIL" },
                    o.failure,
                    o.time_s,
                    o.goal_errors_m,
                    max_tilt.map(f64::to_degrees),
                    o.operator,
                    o.metrics.min_manipulability,
                    o.metrics.stalled_s,
                );
                *fails.entry(format!("{:?}", o.failure)).or_insert(0) += 1;
            }
            Err(e) => println!("trial {k}: error {e}"),
        }
        let _ = last;
    }
    println!("{m:?} {c:?} {}: {fails:?}", task.name());
}
