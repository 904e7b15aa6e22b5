//! False external torque in free motion: the default scripted session (`unibidex sim` with the
//! default config: VR scripted operator, the unibidex controller, the simulated cell with
//! grippers), with the recorded `observation.tau_ext` from the pipeline's estimator and, on the
//! same trajectory in the same run, what the static formula `τ_meas − g(q)` reports and what the
//! observer reports once each arm's friction and offsets were identified by a free-space sweep
//! ([`unibidex_eval::haptics::identify_friction`], on a separate cell).
//!
//! The session touches nothing, so every N·m reported is false. Run with
//! `cargo run --release -p unibidex-eval --example haptics_free_motion [-- --json]`.

use unibidex_core::{Arm, Bimanual, CycleRecord, FollowerState, JointVec, Modality, Nanos, Sample};
use unibidex_eval::haptics::identify_friction;
use unibidex_hal::{BimanualFollower, InputDevice, Poll};
use unibidex_model::{Model, Xarm7Options, Xarm7Tip};
use unibidex_pipeline::config::HapticsConfig;
use unibidex_pipeline::haptics::Haptics;
use unibidex_pipeline::preprocess::Preprocessor;
use unibidex_pipeline::{CellGeometry, HapticsEstimator, Pipeline, PipelineConfig, QRefSet};
use unibidex_runtime::scripted::{ScriptedConfig, ScriptedOperator};
use unibidex_sim::{SimCell, SimConfig};

/// A cell without the table, the arms far apart, both at `home`: for the identification sweeps.
fn free_space_cell(home: &Bimanual<JointVec>) -> Result<SimCell, unibidex_sim::SimError> {
    let mut cfg = SimConfig {
        home: home.map(|q| q.into()),
        ..SimConfig::default()
    };
    cfg.table.enabled = false;
    cfg.mounts.left.position = [0.0, 1.5, 0.0];
    cfg.mounts.right.position = [0.0, -1.5, 0.0];
    cfg.gripper.enabled = true;
    cfg.seed = 101;
    SimCell::new(cfg)
}

/// Per-joint RMS and maximum of |τ| over a run.
#[derive(Default, Clone)]
struct Stats {
    sum_sq: [f64; 7],
    max: [f64; 7],
    above: u64,
    n: u64,
}

impl Stats {
    fn push(&mut self, t: &JointVec, deadband: f64) {
        for i in 0..7 {
            self.sum_sq[i] += t[i] * t[i];
            self.max[i] = self.max[i].max(t[i].abs());
        }
        if t.amax() > deadband {
            self.above += 1;
        }
        self.n += 1;
    }
    fn rms(&self) -> [f64; 7] {
        std::array::from_fn(|i| (self.sum_sq[i] / self.n.max(1) as f64).sqrt())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let json = std::env::args().any(|a| a == "--json");
    let pcfg = PipelineConfig::default();
    let cell_geo = CellGeometry::default();
    let qref = QRefSet::default_xarm7();
    let (l, r) = qref.pair(0);
    let home = Bimanual::new(*l, *r);
    let mut sim = SimConfig {
        home: home.map(|q| q.into()),
        ..SimConfig::default()
    }
    .with_mounts(&cell_geo.mounts());
    sim.gripper.enabled = true;
    let seed = sim.seed;
    let model = Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Tcp,
        gripper_payload: true,
    });
    let mut pipeline = Pipeline::new(&pcfg, model.clone(), qref.clone(), &cell_geo, Modality::Vr)?;
    let mut op = ScriptedOperator::new(
        ScriptedConfig {
            modality: Modality::Vr,
            rate_hz: 90.0,
            device_to_robot: Preprocessor::new(&pcfg.preprocess, Modality::Vr).device_to_robot(),
            noise_m: 0.0005,
            seed,
            repeats: 1,
        },
        model.clone(),
        &qref.named_pairs(),
        home,
    )?;
    let mut cell = SimCell::new(sim)?;
    let dt = pcfg.dt();
    let static_cfg = HapticsConfig {
        estimator: HapticsEstimator::Static,
        ..pcfg.haptics.clone()
    };
    let mut before = Bimanual::splat(Haptics::new(&static_cfg, dt, &model)?);
    let mut identified = Bimanual::splat(Haptics::new(&pcfg.haptics, dt, &model)?);
    let mut fits = Vec::new();
    for arm in Arm::BOTH {
        let mut free = free_space_cell(&home)?;
        let fit = identify_friction(&mut free, arm, &mut identified[arm], home[arm], 20.0)?;
        identified[arm].apply_fit(&fit);
        fits.push(fit);
    }
    let deadband = pcfg.haptics.deadband_nm;

    let ticks = (op.duration() / dt).round() as u64;
    let mut state = Bimanual::<FollowerState>::default();
    let mut sample = Sample::default();
    let mut rec = CycleRecord::default();
    let mut st_before = Bimanual::<Stats>::default();
    let mut st_after = Bimanual::<Stats>::default();
    let mut raw_after = Bimanual::<Stats>::default();
    let mut st_ident = Bimanual::<Stats>::default();
    let mut raw_ident = Bimanual::<Stats>::default();
    let mut contact_ticks = Bimanual::<u64>::default();
    let mut peak_tool_speed: f64 = 0.0;
    let mut last_tool = Bimanual::splat(None::<nalgebra::Vector3<f64>>);
    for tick in 0..ticks {
        let now = Nanos((tick as f64 * dt * 1e9).round() as u64);
        cell.read(&mut state)?;
        op.observe(now, &state);
        let fresh = op.poll(now, &mut sample) == Poll::Fresh;
        let cmd = pipeline.step(now, &sample, fresh, &state, &mut rec);
        cell.command(&cmd)?;
        let cues = pipeline.haptics_step(&mut rec);
        for arm in Arm::BOTH {
            let s = &rec.arms[arm].state;
            let b = before[arm].step(&s.q, &s.dq, &s.tau);
            let c = identified[arm].step(&s.q, &s.dq, &s.tau);
            st_ident[arm].push(&c.tau_ext, 0.0);
            raw_ident[arm].push(identified[arm].raw_estimate(), deadband);
            st_before[arm].push(&b.tau_ext, 0.0);
            st_after[arm].push(&cues[arm].tau_ext, 0.0);
            raw_after[arm].push(pipeline.haptics_mut(arm).raw_estimate(), deadband);
            if cell.contacts().environment_pairs[arm] > 0 {
                contact_ticks[arm] += 1;
            }
            let p = cell.tool_pose(arm).translation.vector;
            if let Some(prev) = last_tool[arm] {
                peak_tool_speed = peak_tool_speed.max((p - prev).norm() / dt);
            }
            last_tool[arm] = Some(p);
        }
        cell.advance(dt);
    }

    let fmt3 = |v: &[f64]| {
        v.iter()
            .map(|x| format!("{x:.3}"))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    let fmt = |v: [f64; 7]| {
        v.iter()
            .map(|x| format!("{x:.2}"))
            .collect::<Vec<_>>()
            .join(" / ")
    };
    if json {
        let arm_json = |arm: Arm| {
            serde_json::json!({
                "static_rms": st_before[arm].rms(), "static_max": st_before[arm].max,
                "observer_rms": st_after[arm].rms(), "observer_max": st_after[arm].max,
                "observer_raw_rms": raw_after[arm].rms(), "observer_raw_max": raw_after[arm].max,
                "observer_raw_ticks_above_deadband": raw_after[arm].above,
                "identified_rms": st_ident[arm].rms(), "identified_max": st_ident[arm].max,
                "identified_raw_rms": raw_ident[arm].rms(), "identified_raw_max": raw_ident[arm].max,
                "identified_raw_ticks_above_deadband": raw_ident[arm].above,
                "fit_coulomb": fits[arm.index()].friction.coulomb.as_slice(),
                "fit_viscous": fits[arm.index()].friction.viscous.as_slice(),
                "fit_offset": fits[arm.index()].offset.as_slice(),
                "fit_residual_rms": fits[arm.index()].rms_after.as_slice(),
                "environment_contact_ticks": contact_ticks[arm],
            })
        };
        println!(
            "{}",
            serde_json::json!({
                "duration_s": ticks as f64 * dt, "ticks": ticks,
                "peak_tool_speed_m_s": peak_tool_speed,
                "left": arm_json(Arm::Left), "right": arm_json(Arm::Right),
            })
        );
        return Ok(());
    }
    println!(
        "default scripted session: {:.1} s, {ticks} ticks at {:.0} Hz, peak tool speed {:.2} m/s",
        ticks as f64 * dt,
        1.0 / dt,
        peak_tool_speed
    );
    println!(
        "reported tau_ext (after the {deadband} N·m deadband and the low-pass), N·m, joints 1–7:"
    );
    for arm in Arm::BOTH {
        println!(
            "  {arm:?}: environment contact on {} ticks",
            contact_ticks[arm]
        );
        println!("    static  τ_meas − g  RMS {}", fmt(st_before[arm].rms()));
        println!("    static  τ_meas − g  max {}", fmt(st_before[arm].max));
        println!("    momentum observer   RMS {}", fmt(st_after[arm].rms()));
        println!("    momentum observer   max {}", fmt(st_after[arm].max));
        println!(
            "    observer before the deadband: RMS {}, max {}; {} of {} ticks above {deadband} N·m",
            fmt(raw_after[arm].rms()),
            fmt(raw_after[arm].max),
            raw_after[arm].above,
            raw_after[arm].n
        );
        println!("    observer, identified RMS {}", fmt(st_ident[arm].rms()));
        println!("    observer, identified max {}", fmt(st_ident[arm].max));
        println!(
            "    identified, before the deadband: RMS {}, max {}; {} ticks above {deadband} N·m",
            fmt(raw_ident[arm].rms()),
            fmt(raw_ident[arm].max),
            raw_ident[arm].above
        );
        let f = &fits[arm.index()];
        println!(
            "    identification: Coulomb {} N·m, viscous {} N·m·s/rad, offset {} N·m, fit residual RMS {}",
            fmt3(f.friction.coulomb.as_slice()),
            fmt3(f.friction.viscous.as_slice()),
            fmt3(f.offset.as_slice()),
            fmt3(f.rms_after.as_slice())
        );
    }
    Ok(())
}
