//! Staging a subtask in a fresh simulated cell and judging it from the simulated world: shared
//! by the automated trials ([`crate::trial`]) and the runs with a person at the controls
//! (`unibidex eval --operator`).

use crate::EvalError;
use crate::task::{Goal, Scene, Subtask, scene};
use crate::trial::Failure;
use nalgebra::{UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use unibidex_core::{Arm, Bimanual, CycleRecord, JointCommand, JointVec};
use unibidex_hal::BimanualFollower;
use unibidex_sim::{ObjectHandle, SimCell, SimConfig};

/// Debounce of a lost item, ticks: an item counts as dropped when a gripper the operator keeps
/// closed has not held it for this long, after holding it for as long.
const DROP_DEBOUNCE_TICKS: u32 = 50;

/// A subtask staged in its own simulated cell: the scene drawn from the trial's seed, its
/// fixtures and items added, the items settled, the arms at their start joints.
pub struct Staged {
    /// The subtask.
    pub task: Subtask,
    /// The cell.
    pub cell: SimCell,
    /// The scene that was staged.
    pub scene: Scene,
    /// The items' handles in the cell, in the order of [`Scene::items`].
    pub items: Vec<ObjectHandle>,
    /// The arms' home joints.
    pub home: Bimanual<JointVec>,
    /// The joints the arms start in.
    pub start: Bimanual<JointVec>,
}

/// Stages `task` with the scene drawn from `seed`, the arms at `start` (the joints the previous
/// subtask of the routine ended in; `None` or non-finite joints: at home), and lets the items
/// settle for 0.2 s. `dt` is the control period, s.
pub fn stage(
    task: Subtask,
    seed: u64,
    start: Option<&Bimanual<JointVec>>,
    dt: f64,
) -> Result<Staged, EvalError> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let sc = scene(task, &mut rng);
    let sim_cfg = SimConfig {
        seed,
        ..SimConfig::default()
    };
    let home = sim_cfg.home.map(JointVec::from);
    let mut cell = SimCell::new(sim_cfg)?;
    let mut start = match start {
        Some(q) if q.iter().all(|(_, v)| v.iter().all(|x| x.is_finite())) => *q,
        _ => home,
    };
    for arm in Arm::BOTH {
        if start[arm] != home[arm] && cell.reset_joints(arm, &start[arm]).is_err() {
            tracing::warn!(
                ?arm,
                "the previous subtask's end joints were refused: starting at home"
            );
            start[arm] = home[arm];
            cell.reset_joints(arm, &home[arm])?;
        }
    }
    for f in &sc.fixtures {
        cell.add_object(f.clone())?;
    }
    let mut items = Vec::with_capacity(sc.items.len());
    for it in &sc.items {
        items.push(cell.add_object(it.clone())?);
    }
    // Let the items settle before the operator starts.
    for _ in 0..(0.2 / dt).round() as usize {
        if cell
            .command(&Bimanual::splat(JointCommand::hold()))
            .is_err()
        {
            return Err(EvalError::Scene("hold command refused"));
        }
        cell.advance(dt);
    }
    Ok(Staged {
        task,
        cell,
        scene: sc,
        items,
        home,
        start,
    })
}

fn yaw_of(r: &UnitQuaternion<f64>) -> f64 {
    let x = r * Vector3::x();
    x.y.atan2(x.x)
}

fn wrap_half_turn(a: f64) -> f64 {
    let pi = std::f64::consts::PI;
    let mut a = a % pi;
    if a > pi / 2.0 {
        a -= pi;
    } else if a < -pi / 2.0 {
        a += pi;
    }
    a
}

/// Checks one goal in the world: the item rests in its region, upright, released. Returns
/// whether it is met and the item's horizontal error, m.
pub fn goal_met(cell: &SimCell, h: ObjectHandle, g: &Goal) -> (bool, f64) {
    let Some(p) = cell.object_pose(h) else {
        return (false, f64::INFINITY);
    };
    let d = p.translation.vector - g.pos;
    let exy = (d.x * d.x + d.y * d.y).sqrt();
    let up = p.rotation * Vector3::z();
    let upright = up.z > 0.94;
    let still = cell.object_velocity(h).is_none_or(|v| v.norm() < 0.05);
    let free = Arm::BOTH.iter().all(|&a| cell.held_object(a) != Some(h));
    let yaw_ok = g
        .yaw
        .is_none_or(|(y, tol)| wrap_half_turn(yaw_of(&p.rotation) - y).abs() < tol);
    tracing::debug!(
        item = g.item,
        exy,
        dz = d.z,
        upright,
        still,
        free,
        yaw_ok,
        "goal check"
    );
    (
        exy < g.tol_xy && d.z.abs() < g.tol_z && upright && still && free && yaw_ok,
        exy,
    )
}

/// The judge of one subtask: the safety failures seen tick by tick (a follower joint at its
/// position limit, the arms touching, the watchdog, an item dropped or off the table) and the
/// goals checked in the world.
#[derive(Debug, Clone)]
pub struct Judge {
    items: Vec<ObjectHandle>,
    goals: Vec<Goal>,
    limit_hits0: Bimanual<u64>,
    held_for: Bimanual<u32>,
    lost_for: Bimanual<u32>,
}

impl Judge {
    /// A judge of the staged subtask, counting from the cell's state now.
    pub fn new(staged: &Staged) -> Self {
        Self {
            items: staged.items.clone(),
            goals: staged.scene.goals.clone(),
            limit_hits0: staged.cell.counters().position_limit_hits,
            held_for: Bimanual::default(),
            lost_for: Bimanual::default(),
        }
    }

    /// After a tick: the first safety failure seen, if any. `rec` is the tick's cycle record
    /// (its watchdog trips count from the pipeline's start), `closed` whether the operator
    /// keeps each gripper closed.
    pub fn check(
        &mut self,
        cell: &SimCell,
        rec: &CycleRecord,
        closed: Bimanual<bool>,
    ) -> Option<Failure> {
        let hits = cell.counters().position_limit_hits;
        let mut failure = None;
        if hits.left > self.limit_hits0.left || hits.right > self.limit_hits0.right {
            failure = Some(Failure::JointLimit);
        } else if cell.arms_in_contact() {
            failure = Some(Failure::InterArmContact);
        } else if rec.watchdog_trips > 0 {
            failure = Some(Failure::Watchdog);
        }
        for arm in Arm::BOTH {
            if cell.held_object(arm).is_some() {
                self.held_for[arm] = self.held_for[arm].saturating_add(1);
                self.lost_for[arm] = 0;
            } else if closed[arm] && self.held_for[arm] > DROP_DEBOUNCE_TICKS {
                // Gripper still closed by the operator, item gone.
                self.lost_for[arm] += 1;
                if self.lost_for[arm] > DROP_DEBOUNCE_TICKS && failure.is_none() {
                    failure = Some(Failure::DroppedItem);
                }
            } else if !closed[arm] {
                self.held_for[arm] = 0;
                self.lost_for[arm] = 0;
            }
        }
        for &h in &self.items {
            if cell.object_pose(h).is_some_and(|p| p.translation.z < -0.05) && failure.is_none() {
                failure = Some(Failure::DroppedItem);
            }
        }
        failure
    }

    /// Whether every goal is met, with each goal's item's horizontal error, m.
    pub fn goals(&self, cell: &SimCell) -> (bool, Vec<f64>) {
        let mut errors = Vec::with_capacity(self.goals.len());
        let mut all_met = true;
        for g in &self.goals {
            let (ok, e) = match self.items.get(g.item) {
                Some(&h) => goal_met(cell, h, g),
                None => (false, f64::INFINITY),
            };
            all_met &= ok;
            errors.push(e);
        }
        (all_met, errors)
    }
}
