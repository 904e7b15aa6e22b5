//! Replays one trial of the suite as one session (every subtask starting in the joints the
//! previous one ended in, as `unibidex eval` runs it) and dumps one subtask of it tick by tick for
//! one arm (development aid).
//!
//! `cargo run --release -p unibidex-eval --example session -- CELL TRIAL SUBTASK [ARM] [options]`
//!
//! `CELL` 0..3 as in `suite::CELLS`, `TRIAL` the trial number (suite seed 0), `SUBTASK` 0..4,
//! `ARM` `l` or `r` (default: the arm that handles the subtask's first goal). Options:
//! `--from S` / `--to S` (time window of the dump, s), `--every N` (print every N-th tick,
//! default 25), `--item I` (the item whose pose is printed relative to the arm's tool centre
//! point, default the first goal's item), `--quiet` (outcomes only).
//!
//! Every printed tick shows the operator's step and gripper command, the finger gap and what the
//! fingers hold, tool and target (base frame) and their errors, the measured joints and joint
//! velocities, the commanded joint velocities, the safety clamps of the tick (position, velocity,
//! acceleration), the inter-arm capsule distance and the slow-down factor it applies, the
//! manipulability, and the item's pose in the world and in the tool centre point's frame (slip in
//! the grasp). For the `unibidex` law it recomputes the two terms besides the Cartesian task: the
//! null-space pull toward the nearest `Q_ref` pair (`N k_n (q* − q)` per tick, as joint velocity)
//! and, with leader arms, the part of the joint-matching term that does not cancel in the task
//! (`r (I − Jᵀ A⁻¹ J) dq_C`, `r = w_q / (w_q + μ²)`, from the leader readings' increment), and
//! the Cartesian-only step for comparison.

use nalgebra::{Isometry3, Vector3, Vector6};
use unibidex_core::{Arm, Bimanual, CycleRecord, JointVec, Modality};
use unibidex_eval::operator::HumanOperator;
use unibidex_eval::suite::{CELLS, trial_seed};
use unibidex_eval::task::{Subtask, arm_of};
use unibidex_eval::trial::follower_model;
use unibidex_eval::{TrialOptions, run_subtask_from};
use unibidex_model::{Data, joint_kinematics_and_jacobian};
use unibidex_pipeline::control::dls::{self, Factor};
use unibidex_pipeline::control::inter_arm;
use unibidex_pipeline::control::pose_error;
use unibidex_pipeline::{ControllerKind, PipelineConfig, QRefSet};
use unibidex_sim::{ObjectHandle, SimCell};

fn arg<T: std::str::FromStr>(args: &[String], name: &str) -> Option<T> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|s| s.parse().ok())
}

fn v3(v: &Vector3<f64>) -> String {
    format!("({:.3},{:.3},{:.3})", v.x, v.y, v.z)
}

fn jv(v: &JointVec) -> String {
    let s: Vec<String> = v.iter().map(|x| format!("{x:6.2}")).collect();
    format!("[{}]", s.join(","))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let pos: Vec<&String> = args
        .iter()
        .skip(1)
        .take_while(|a| !a.starts_with("--"))
        .collect();
    let cell_i: usize = pos.first().and_then(|s| s.parse().ok()).unwrap_or(2);
    let trial: usize = pos.get(1).and_then(|s| s.parse().ok()).unwrap_or(0);
    let sub: usize = pos
        .get(2)
        .and_then(|s| s.parse().ok())
        .unwrap_or(4usize)
        .min(4);
    let task = Subtask::ALL[sub];
    let arm = match pos.get(3).map(|s| s.as_str()) {
        Some("l") => Arm::Left,
        Some("r") => Arm::Right,
        _ => arm_of(task, 0),
    };
    let from: f64 = arg(&args, "--from").unwrap_or(0.0);
    let to: f64 = arg(&args, "--to").unwrap_or(f64::INFINITY);
    let every: u64 = arg(&args, "--every").unwrap_or(25u64).max(1);
    let item_i: usize =
        arg(&args, "--item").unwrap_or(if arm == Arm::Left || task == Subtask::ClampAttachment {
            0
        } else {
            1
        });
    let quiet = args.iter().any(|a| a == "--quiet");
    let (modality, controller) = CELLS[cell_i.min(3)];
    let seed0 = trial_seed(0, trial);
    let opts = TrialOptions::default();
    let mut start: Option<Bimanual<JointVec>> = None;
    for (n, &t) in Subtask::ALL[..sub].iter().enumerate() {
        match run_subtask_from(
            t,
            modality,
            controller,
            seed0.wrapping_add(n as u64),
            &opts,
            start.as_ref(),
            &mut |_, _, _| {},
        ) {
            Ok(o) => {
                println!(
                    "{}: {} {:?} at {:.2}s errs {:.3?} min manip {:.4} end q L {} R {}",
                    t.name(),
                    if o.success { "ok" } else { "FAIL" },
                    o.failure,
                    o.time_s,
                    o.goal_errors_m,
                    o.metrics.min_manipulability,
                    jv(&o.final_q.left),
                    jv(&o.final_q.right)
                );
                start = Some(o.final_q);
            }
            Err(e) => {
                println!("{}: error {e}", t.name());
                return;
            }
        }
    }

    let cfg = PipelineConfig {
        controller,
        ..PipelineConfig::default()
    };
    let c = cfg.control.clone();
    let s = cfg.safety.clone();
    let dt = cfg.dt();
    let model = follower_model();
    let mut data = Bimanual::new(
        Data::<7>::new(&model).expect("model data"),
        Data::<7>::new(&model).expect("model data"),
    );
    let qref = QRefSet::default_xarm7();
    let unibidex = controller == ControllerKind::Unibidex;
    let lf = modality == Modality::Lf;
    let mut tick = 0u64;
    let mut prev_leader: Option<JointVec> = None;
    let mut grasp_rel: Option<Isometry3<f64>> = None;
    let mut peak = PeakLog::default();
    let (mut reaction, mut speed) = (0.0, 0.0);
    let mut slipped = false;
    let mut last_step = usize::MAX;
    let mut low = (f64::INFINITY, 0.0);
    let mut probe = |rec: &CycleRecord, cell: &SimCell, op: &HumanOperator| {
        tick += 1;
        let t = tick as f64 * dt;
        let a = &rec.arms[arm];
        let q = a.state.q;
        for b in Arm::BOTH {
            joint_kinematics_and_jacobian(&model, &mut data[b], &rec.arms[b].state.q);
        }
        let j = data[arm].jacobian;
        let mut jw = j;
        for col in 0..7 {
            for r in 3..6 {
                jw[(r, col)] *= c.rotation_weight;
            }
        }
        let jjt = dls::gram(&jw);
        let w = dls::manipulability(&jjt) / c.rotation_weight.powi(3);
        let mut mu2 = (c.damping * c.damping).max(1e-9);
        if w < c.manipulability_threshold {
            let r = 1.0 - w / c.manipulability_threshold;
            mu2 += c.singular_damping * r * r;
        }
        let f_n = Factor::new(&jjt, mu2);
        // The null-space pull (unibidex), as joint velocity.
        // (And through an undamped projector, for comparison: what an exact null space leaves.)
        let (pull_v, pull_exact_v, qref_name) = match (unibidex, &f_n) {
            (true, Some(f)) => {
                let k = qref.nearest(&rec.arms.left.state.q, &rec.arms.right.state.q);
                let (ql, qr) = qref.pair(k);
                let qs = if arm == Arm::Left { ql } else { qr };
                let p = (qs - q) * c.nullspace_gain;
                let exact = Factor::new(&jjt, 1e-12).map_or(JointVec::zeros(), |f0| {
                    dls::nullspace_apply(&jw, &f0, &p) / dt
                });
                (
                    dls::nullspace_apply(&jw, f, &p) / dt,
                    exact,
                    qref.name(k).to_string(),
                )
            }
            _ => (JointVec::zeros(), JointVec::zeros(), String::new()),
        };
        // The joint-matching term (unibidex with leader arms), as joint velocity.
        let leader = rec.sample.arms[arm].joints;
        let dq_c = match (leader, prev_leader) {
            (Some(l), Some(p)) => l - p,
            _ => JointVec::zeros(),
        };
        prev_leader = leader;
        let (match_v, cart_v) = if unibidex {
            let e_full = pose_error(&a.tool, &a.target);
            let clip = |v: Vector3<f64>, m: f64| {
                let n = v.norm();
                if n > m { v * (m / n) } else { v }
            };
            let ep = clip(e_full.fixed_rows::<3>(0).into(), c.max_position_error_m);
            let er = clip(e_full.fixed_rows::<3>(3).into(), c.max_rotation_error_rad);
            let wr = c.rotation_weight;
            let e = Vector6::new(ep.x, ep.y, ep.z, er.x * wr, er.y * wr, er.z * wr) * c.kp * dt;
            let w_q = if lf { c.joint_matching_weight } else { 0.0 };
            match Factor::new(&jjt, mu2 + w_q) {
                Some(f) => {
                    let cart = dls::solve_eq1(&jw, &e, &JointVec::zeros(), 0.0, &f) / dt;
                    let with = dls::solve_eq1(&jw, &e, &dq_c, w_q, &f) / dt;
                    (with - cart, cart)
                }
                None => (JointVec::zeros(), JointVec::zeros()),
            }
        } else {
            (JointVec::zeros(), JointVec::zeros())
        };
        // Inter-arm slow-down factor applied this tick (when the motion closes the gap).
        let d = rec.inter_arm_distance_m;
        let slow = if d < s.inter_arm_slow_m {
            inter_arm::approach_scale(d, s.inter_arm_slow_m, s.inter_arm_stop_m)
        } else {
            1.0
        };
        // The item relative to the tool centre point.
        let h = cell
            .objects()
            .filter(|(_, info)| !info.spec.fixed)
            .nth(item_i)
            .map(|(h, _)| h);
        let tcp = cell.tool_pose(arm);
        let held = cell.held_object(arm);
        let item = h.and_then(|h| cell.object_pose(h));
        let rel = item.map(|p| tcp.inverse() * p);
        if held.is_some() && held == h && grasp_rel.is_none() {
            grasp_rel = rel;
            if let Some(r) = rel {
                println!(
                    "GRASP at t {t:.3}: item centre in the tool centre point's frame {} (z along the approach)",
                    v3(&r.translation.vector)
                );
            }
        }
        if held.is_none() && op.gripper(arm) < 0.5 {
            grasp_rel = None;
        }
        let slip = match (rel, grasp_rel) {
            (Some(r), Some(g)) => Some((
                (r.translation.vector - g.translation.vector).norm(),
                r.rotation.angle_to(&g.rotation),
            )),
            _ => None,
        };
        if let (Some((d, ang)), Some(p), false) = (slip, item, slipped)
            && (d > 0.005 || ang > 0.1)
        {
            slipped = true;
            let cr = cell.contacts();
            println!(
                "SLIP at t {t:.3} step {}: {:.1} mm {:.1}° in the grasp; item {} tilt {:.1}°, tool {} target {} (base frame), arm-environment pairs {} normal force {:.1?}",
                op.step_index(arm),
                d * 1e3,
                ang.to_degrees(),
                v3(&p.translation.vector),
                (p.rotation * Vector3::z())
                    .z
                    .clamp(-1.0, 1.0)
                    .acos()
                    .to_degrees(),
                v3(&a.tool.translation.vector),
                v3(&a.target.translation.vector),
                cr.environment_pairs[arm],
                cr.environment_normal_force[arm]
            );
        }
        if op.step_index(arm) != last_step {
            if last_step != usize::MAX {
                println!(
                    "  (step {last_step:2}: lowest tool centre point z {:.3} m at x {:.3} m, world)",
                    low.0, low.1
                );
            }
            last_step = op.step_index(arm);
            low = (f64::INFINITY, 0.0);
            println!(
                "STEP {last_step:2} at t {t:.3}: tool centre point (world) {}, item {}",
                v3(&tcp.translation.vector),
                item.map(|p| v3(&p.translation.vector)).unwrap_or_default()
            );
        }
        if tcp.translation.z < low.0 {
            low = (tcp.translation.z, tcp.translation.x);
        }
        let qdot = a.state.dq;
        reaction = op.reaction_s();
        speed = op.peak_speed_m_s();
        peak.update(t, &qdot, &a.command.velocity, a);
        if quiet || t < from || t > to {
            return;
        }
        // Every N-th tick, and every tick a joint position limit clamps.
        if !tick.is_multiple_of(every) && a.joint_limit_hits == 0 {
            return;
        }
        let mut line = format!(
            "t {t:6.3} step {:2} grip {:.2} gap {:.4} held {:?} err {:.4} m {:.3} rad man {:.3} d_arms {:.3} slow {:.2}{}",
            op.step_index(arm),
            a.command.gripper,
            cell.gripper_gap(arm),
            held.map(|ObjectHandle(i)| i),
            a.tracking_error_m,
            a.tracking_error_rad,
            w,
            d,
            slow,
            if rec.watchdog { " WATCHDOG" } else { "" }
        );
        line += &format!(
            "\n   tool {} target {}  yaw tool {:.2} target {:.2}",
            v3(&a.tool.translation.vector),
            v3(&a.target.translation.vector),
            yaw(&a.tool.rotation),
            yaw(&a.target.rotation)
        );
        line += &format!(
            "\n   q    {}\n   qdot {}\n   cmd  {}  clamps pos {} vel {} acc {}",
            jv(&q),
            jv(&qdot),
            jv(&a.command.velocity),
            a.joint_limit_hits,
            a.velocity_limit_hits,
            a.acceleration_limit_hits
        );
        if let Some(l) = leader {
            line += &format!("\n   leader {}  leader-follower {}", jv(&l), jv(&(l - q)));
        }
        if unibidex {
            // What each term does to the tool (linear velocity, base frame, m/s).
            let jp = j.fixed_rows::<3>(0);
            let tv = |v: &JointVec| v3(&(jp * v));
            line += &format!(
                "\n   cart {} tool {}\n   pull {} tool {} ({qref_name}; exact null space: tool {}) damping of N {:.4}",
                jv(&cart_v),
                tv(&cart_v),
                jv(&pull_v),
                tv(&pull_v),
                tv(&pull_exact_v),
                mu2
            );
            if lf {
                line += &format!("\n   match {} tool {}", jv(&match_v), tv(&match_v));
            }
        }
        if let (Some(p), Some(r)) = (item, rel) {
            let up = p.rotation * Vector3::z();
            line += &format!(
                "\n   item {} tilt {:.1}° yaw {:.2}  in tcp {}{}",
                v3(&p.translation.vector),
                up.z.clamp(-1.0, 1.0).acos().to_degrees(),
                yaw(&p.rotation),
                v3(&r.translation.vector),
                slip.map(|(d, a)| format!(" slip {:.1} mm {:.1}°", d * 1e3, a.to_degrees()))
                    .unwrap_or_default()
            );
        }
        let cr = cell.contacts();
        line += &format!(
            "\n   env contacts {:?} normal force {:.1?}",
            cr.environment_pairs[arm], cr.environment_normal_force[arm]
        );
        println!("{line}");
    };
    match run_subtask_from(
        task,
        modality,
        controller,
        seed0.wrapping_add(sub as u64),
        &opts,
        start.as_ref(),
        &mut probe,
    ) {
        Ok(o) => {
            println!(
                "{} {modality:?} {} trial {trial}: {} {:?} at {:.2}s errs {:.3?} min manip {:.4} stall {:.2}s ops {:?}",
                task.name(),
                controller.name(),
                if o.success { "ok" } else { "FAIL" },
                o.failure,
                o.time_s,
                o.goal_errors_m,
                o.metrics.min_manipulability,
                o.metrics.stalled_s,
                o.operator
            );
            peak.print(arm);
            println!(
                "operator: reaction {:.3} s, peak hand speed {:.2} m/s",
                reaction, speed
            );
        }
        Err(e) => println!("{}: error {e}", task.name()),
    }
}

fn yaw(r: &nalgebra::UnitQuaternion<f64>) -> f64 {
    let x = r * Vector3::x();
    x.y.atan2(x.x)
}

/// The largest joint speeds and clamp counts of the subtask.
#[derive(Default)]
struct PeakLog {
    qdot: [f64; 7],
    at: [f64; 7],
    pos_hits: u64,
    vel_hits: u64,
    acc_hits: u64,
}

impl PeakLog {
    fn update(&mut self, t: f64, qdot: &JointVec, _cmd: &JointVec, a: &unibidex_core::ArmRecord) {
        for i in 0..7 {
            if qdot[i].abs() > self.qdot[i] {
                self.qdot[i] = qdot[i].abs();
                self.at[i] = t;
            }
        }
        self.pos_hits += u64::from(a.joint_limit_hits);
        self.vel_hits += u64::from(a.velocity_limit_hits);
        self.acc_hits += u64::from(a.acceleration_limit_hits);
    }

    fn print(&self, arm: Arm) {
        let p: Vec<String> = self
            .qdot
            .iter()
            .zip(self.at)
            .map(|(v, t)| format!("{v:.2}@{t:.2}s"))
            .collect();
        println!(
            "{arm:?} peak |qdot| [{}]; clamp ticks pos {} vel {} acc {}",
            p.join(", "),
            self.pos_hits,
            self.vel_hits,
            self.acc_hits
        );
    }
}
