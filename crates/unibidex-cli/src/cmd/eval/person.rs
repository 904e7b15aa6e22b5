//! The operator's input of `unibidex eval --operator`: the VR server or leader arms as `sim`
//! opens them, or, for `leader:EMULATED`, emulated leader arms that the suite's simulated person
//! moves (its leader joints become the emulated servos' positions, read back over the buses
//! behind the leader start gate), so the whole path of a person's run can be tried without one.

use anyhow::Context;
use std::sync::{Arc, Mutex};
use unibidex_core::{Arm, Bimanual, FollowerState, Modality, Nanos, Sample};
use unibidex_dynamixel::emulator::{EmulatorHandle, Motion};
use unibidex_eval::judge::Staged;
use unibidex_eval::operator::{HumanOperator, OperatorParams};
use unibidex_hal::{DecodeCounts, HapticOutput, InputDevice, Poll, SampleTiming};
use unibidex_station::{FileConfig, InputSpec};

/// What keeps an input alive (a server, reader threads).
pub type Keep = Vec<Box<dyn std::any::Any>>;

/// The input of a run, its haptics, what keeps it alive, and the simulated person's slot when
/// the emulated leader arms are moved by one.
pub type Opened = (
    Box<dyn InputDevice>,
    Box<dyn HapticOutput>,
    Keep,
    Option<PersonSlot>,
);

/// Opens the operator's input named by `spec`.
pub fn open(spec: &InputSpec, cfg: &FileConfig, seed: u64) -> anyhow::Result<Opened> {
    if matches!(spec, InputSpec::Leader(s) if s == "EMULATED") {
        return open_emulated(cfg, seed);
    }
    let input = crate::cmd::common::open_input(spec, cfg, Modality::Vr, seed)?;
    Ok((input.device, input.haptics, input.keep, None))
}

/// The simulated person at the emulated leader arms, replaced for each subtask.
#[derive(Clone)]
pub struct PersonSlot(Arc<Mutex<Option<Person>>>);

struct Person {
    op: HumanOperator,
    t0: Option<Nanos>,
    sample: Sample,
}

impl PersonSlot {
    /// Puts a new simulated person at the leaders for the staged subtask (its plans, the arms'
    /// start joints).
    pub fn begin(&self, staged: &Staged, params: &OperatorParams, seed: u64) -> anyhow::Result<()> {
        let d2r = unibidex_pipeline::preprocess::Preprocessor::new(
            &unibidex_pipeline::PipelineConfig::default().preprocess,
            Modality::Lf,
        )
        .device_to_robot();
        let op = HumanOperator::new(
            Modality::Lf,
            *params,
            staged.scene.plans.clone(),
            unibidex_pipeline::CellGeometry::default().bases(),
            staged.home,
            staged.start,
            d2r,
            seed ^ 0x9e37_79b9_7f4a_7c15,
        )
        .context("the simulated person")?;
        *self.0.lock().unwrap_or_else(|e| e.into_inner()) = Some(Person {
            op,
            t0: None,
            sample: Sample::default(),
        });
        Ok(())
    }
}

fn open_emulated(cfg: &FileConfig, seed: u64) -> anyhow::Result<Opened> {
    let home = cfg.home();
    let hold = |q: unibidex_core::JointVec| Motion::Hold {
        q: q.into(),
        gripper: 0.0,
    };
    // Assembled without errors: the mapped joints are the person's leader joints.
    let mut leader = unibidex_dynamixel::LeaderInput::emulated_following(
        seed,
        Bimanual::new(hold(home.left), hold(home.right)),
        true,
    )
    .context("starting the emulated leader arms")?;
    for arm in Arm::BOTH {
        leader
            .set_compensation(arm, &cfg.leader_haptics.arms()[arm])
            .with_context(|| format!("[leader_haptics.{}]", arm.name()))?;
    }
    let handles = leader
        .emulator_handles()
        .cloned()
        .context("the emulated leader arms have no emulator handles")?;
    let haptics = leader.haptics(unibidex_dynamixel::HapticMode::Current);
    let slot = PersonSlot(Arc::new(Mutex::new(None)));
    let device = PersonAtLeaders {
        inner: unibidex_runtime::gate::GatedLeader::new(leader, cfg.engage_threshold_rad),
        handles,
        person: slot.clone(),
    };
    Ok((Box::new(device), Box::new(haptics), Vec::new(), Some(slot)))
}

/// The gated emulated leader arms, their servos moved by the simulated person, who sees the
/// followers as the session reads them.
struct PersonAtLeaders<I> {
    inner: I,
    handles: Bimanual<EmulatorHandle>,
    person: PersonSlot,
}

impl<I: InputDevice> InputDevice for PersonAtLeaders<I> {
    fn modality(&self) -> Modality {
        Modality::Lf
    }

    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        self.inner.poll(now, out)
    }

    fn observe(&mut self, now: Nanos, state: &Bimanual<FollowerState>) {
        self.inner.observe(now, state);
        let mut slot = self.person.0.lock().unwrap_or_else(|e| e.into_inner());
        let Some(p) = slot.as_mut() else { return };
        let t = now.saturating_sub(*p.t0.get_or_insert(now));
        p.op.observe(t, state);
        if p.op.poll(t, &mut p.sample) != Poll::Fresh {
            return;
        }
        for arm in Arm::BOTH {
            let a = &p.sample.arms[arm];
            if let Some(q) = a.joints {
                self.handles[arm].set_motion(Motion::Hold {
                    q: q.into(),
                    gripper: a.gripper,
                });
            }
        }
    }

    fn decode_counts(&self) -> DecodeCounts {
        self.inner.decode_counts()
    }

    fn sample_timing(&self) -> Option<SampleTiming> {
        self.inner.sample_timing()
    }

    fn fresh_pending(&self) -> bool {
        self.inner.fresh_pending()
    }

    fn clock_offset_uncertainty(&self) -> Option<Nanos> {
        self.inner.clock_offset_uncertainty()
    }
}
