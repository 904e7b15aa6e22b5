//! The simulated cell's configuration (TOML/JSON via serde; every field has a default).

use serde::{Deserialize, Serialize};
use unibidex_core::setting::{Range, check, check_each, rule};
use unibidex_core::{Bimanual, DOF, InvalidSetting};

/// Where an arm's base sits in the world: position (m) and yaw about world z (rad).
///
/// The world frame has z up and gravity along −z; the table top is the plane `z = table.height`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MountConfig {
    /// Base position in the world, m.
    ///
    /// Valid: each coordinate within `[-10, 10]` m.
    pub position: [f64; 3],
    /// Base yaw about world z, rad (0 = the arm's x axis points along world +x, toward the table).
    ///
    /// Valid: `[-2π, 2π]` rad.
    pub yaw: f64,
}

impl From<unibidex_core::ArmMount> for MountConfig {
    fn from(m: unibidex_core::ArmMount) -> Self {
        Self {
            position: m.position,
            yaw: m.yaw_rad,
        }
    }
}

impl MountConfig {
    /// The mount as the shared layout type.
    pub fn to_mount(&self) -> unibidex_core::ArmMount {
        unibidex_core::ArmMount {
            position: self.position,
            yaw_rad: self.yaw,
        }
    }
}

impl Default for MountConfig {
    fn default() -> Self {
        Self {
            position: [0.0, 0.0, 0.0],
            yaw: 0.0,
        }
    }
}

/// The work table: a fixed box whose top face is at `height`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TableConfig {
    /// Whether the cell has a table at all.
    pub enabled: bool,
    /// World z of the table top, m.
    ///
    /// Valid: `[-2, 2]` m.
    pub height: f64,
    /// Extent along world x: `[min, max]`, m.
    ///
    /// Valid: each within `[-10, 10]` m, `max > min`.
    pub x: [f64; 2],
    /// Extent along world y: `[min, max]`, m.
    ///
    /// Valid: each within `[-10, 10]` m, `max > min`.
    pub y: [f64; 2],
    /// Coulomb friction coefficient of the table top.
    ///
    /// Valid: `[0, 10]`.
    pub friction: f64,
}

impl Default for TableConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            height: 0.0,
            x: [0.12, 0.95],
            y: [-0.8, 0.8],
            friction: 0.8,
        }
    }
}

/// Gaussian measurement noise added to what [`crate::SimCell`] reports (standard deviations).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NoiseConfig {
    /// Joint position noise, rad.
    ///
    /// Valid: `[0, 1]` rad.
    pub q: f64,
    /// Joint velocity noise, rad/s.
    ///
    /// Valid: `[0, 10]` rad/s.
    pub dq: f64,
    /// Joint torque noise, N·m.
    ///
    /// Valid: `[0, 100]` N·m.
    pub tau: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        Self {
            q: 0.0,
            dq: 0.0,
            tau: 0.05,
        }
    }
}

/// Gains of the simulated joint controller: an implicit PD servo around the reference the
/// command mode produces, plus gravity feed-forward from the arm model.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ServoConfig {
    /// Position gain per joint, N·m/rad.
    ///
    /// Valid: each within `(0, 1e6]` N·m/rad.
    pub kp: [f64; DOF],
    /// Velocity gain per joint, N·m·s/rad.
    ///
    /// Valid: each within `[0, 1e5]` N·m·s/rad.
    pub kd: [f64; DOF],
    /// Joint speed limit per joint, rad/s (the xArm's servo speed is π rad/s).
    ///
    /// Valid: each within `(0, 10]` rad/s.
    pub max_velocity: [f64; DOF],
    /// Joint acceleration limit of the reference per joint, rad/s².
    ///
    /// Valid: each within `(0, 1000]` rad/s².
    pub max_acceleration: [f64; DOF],
    /// Add the model's gravity torque as a feed-forward (as the real controller does).
    pub gravity_feedforward: bool,
}

impl Default for ServoConfig {
    fn default() -> Self {
        Self {
            kp: [4000.0, 4000.0, 1500.0, 1500.0, 300.0, 300.0, 60.0],
            kd: [120.0, 140.0, 40.0, 50.0, 6.0, 6.0, 1.0],
            max_velocity: [std::f64::consts::PI; DOF],
            max_acceleration: [20.0; DOF],
            gravity_feedforward: true,
        }
    }
}

/// The parallel-jaw gripper on each flange.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperConfig {
    /// Whether a gripper is mounted.
    pub enabled: bool,
    /// Full stroke: the gap between the finger pads when open, m.
    ///
    /// Valid: `(0, 0.5]` m.
    pub stroke: f64,
    /// Maximum squeeze force per finger, N.
    ///
    /// Valid: `(0, 1000]` N.
    pub max_force: f64,
    /// Finger speed limit, m/s.
    ///
    /// Valid: `(0, 10]` m/s.
    pub max_speed: f64,
    /// Friction coefficient of the finger pads.
    ///
    /// Valid: `[0, 10]`.
    pub friction: f64,
    /// Mass of each finger pad body, kg (split off the model's gripper payload: the gripper's
    /// total mass and centre of mass are those of `unibidex_model`'s xArm Gripper payload).
    ///
    /// Valid: `(0, 0.1)` kg.
    pub finger_mass: f64,
    /// Distance from the flange to the TCP (between the finger tips) along flange z, m.
    ///
    /// Valid: `(0, 1]` m.
    pub tcp_offset: f64,
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            stroke: 0.085,
            max_force: 40.0,
            max_speed: 0.15,
            friction: 1.2,
            finger_mass: 0.03,
            tcp_offset: unibidex_model::TCP_OFFSET_Z,
        }
    }
}

/// The physics integration.
///
/// Each `advance(dt)` runs `ceil(dt / substep)` equal physics steps; the simulated controller
/// (reference generator, gravity feed-forward) runs once per step, and rapier splits every step
/// into `solver_iterations` internal substeps, in which the implicit PD servo, gravity, contacts
/// and the multibody dynamics are integrated. The default integrates at 2 ms with one solver
/// pass per step: rapier's internal substeps report joint velocities that disagree with the
/// integrated motion by a few per cent at speed, so the default keeps them off.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PhysicsConfig {
    /// Physics step, s.
    ///
    /// Valid: `(1e-5, 0.02]` s.
    pub substep: f64,
    /// Internal substeps (rapier solver iterations) per physics step.
    ///
    /// Valid: `[1, 100]`.
    pub solver_iterations: usize,
    /// Contact natural frequency between moving bodies (fingers and items), Hz (stiffer contacts
    /// keep fingers from sinking into objects).
    ///
    /// Valid: `(0, 10000]` Hz.
    pub contact_frequency: f64,
    /// Contact natural frequency where one side is fixed (the table, fixtures), Hz. Kept at or
    /// below `1 / (2π · substep)` (80 Hz at 2 ms): stiffer soft contacts than the step resolves
    /// pump energy into a body rocking on an edge (a bottle set down on its rim rocked with
    /// growing amplitude until it fell over at 200 Hz).
    ///
    /// Valid: `(0, 10000]` Hz.
    pub static_contact_frequency: f64,
}

impl Default for PhysicsConfig {
    fn default() -> Self {
        Self {
            substep: 0.002,
            solver_iterations: 1,
            contact_frequency: 200.0,
            static_contact_frequency: 60.0,
        }
    }
}

/// Everything [`crate::SimCell::new`] needs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Base mounts of the two arms. Default: side by side at y = ±0.30 m on the table's back edge,
    /// both facing +x.
    pub mounts: Bimanual<MountConfig>,
    /// The joint configuration both arms start in (and `reset` returns to), rad.
    ///
    /// Valid: every joint within the arm's joint limits.
    pub home: Bimanual<[f64; DOF]>,
    /// The table.
    pub table: TableConfig,
    /// The grippers.
    pub gripper: GripperConfig,
    /// The joint servo.
    pub servo: ServoConfig,
    /// Measurement noise.
    pub noise: NoiseConfig,
    /// The physics integration.
    pub physics: PhysicsConfig,
    /// Seed of the measurement-noise generator.
    pub seed: u64,
}

/// A comfortable starting pose: elbow up, tool pointing down about 0.3 m in front of the base and
/// about 0.25 m above the table.
pub const DEFAULT_HOME: [f64; DOF] = [0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0];

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            mounts: Bimanual::new(
                MountConfig::from(unibidex_core::DEFAULT_MOUNTS.left),
                MountConfig::from(unibidex_core::DEFAULT_MOUNTS.right),
            ),
            home: Bimanual::splat(DEFAULT_HOME),
            table: TableConfig::default(),
            gripper: GripperConfig::default(),
            servo: ServoConfig::default(),
            noise: NoiseConfig::default(),
            physics: PhysicsConfig::default(),
            seed: 0,
        }
    }
}

impl SimConfig {
    /// Mounts the arms where the cell's layout puts them (the pipeline's `[cell]`, so the
    /// simulated arms stand where the controller computes their bases).
    pub fn with_mounts(mut self, mounts: &Bimanual<unibidex_core::ArmMount>) -> Self {
        self.mounts = Bimanual::new(mounts.left.into(), mounts.right.into());
        self
    }

    /// Checks every setting against its stated range (a NaN or an infinity is never valid). Keys
    /// in the error are relative to the `[sim]` table, e.g. `servo.kp[2]`. The home joints are
    /// checked against the arm's joint limits when the cell is built.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        let pos = |a: f64, b: f64, unit: &'static str| Range::open_closed(a, b).unit(unit);
        let non_neg = |b: f64, unit: &'static str| Range::closed(0.0, b).unit(unit);
        for (arm, m) in self.mounts.iter() {
            let key = |k: &str| format!("mounts.{}.{k}", arm.name());
            check_each(
                &key("position"),
                &m.position,
                Range::closed(-10.0, 10.0).unit("m"),
            )?;
            let tau = std::f64::consts::TAU;
            check(&key("yaw"), m.yaw, Range::closed(-tau, tau).unit("rad"))?;
        }
        let t = &self.table;
        check("table.height", t.height, Range::closed(-2.0, 2.0).unit("m"))?;
        for (k, v) in [("table.x", t.x), ("table.y", t.y)] {
            check_each(k, &v, Range::closed(-10.0, 10.0).unit("m"))?;
            if v[1] <= v[0] {
                return Err(rule(
                    &format!("{k}[1]"),
                    v[1],
                    format!("must exceed {k}[0] ({})", v[0]),
                ));
            }
        }
        check("table.friction", t.friction, non_neg(10.0, ""))?;
        let g = &self.gripper;
        check("gripper.stroke", g.stroke, pos(0.0, 0.5, "m"))?;
        check("gripper.max_force", g.max_force, pos(0.0, 1000.0, "N"))?;
        check("gripper.max_speed", g.max_speed, pos(0.0, 10.0, "m/s"))?;
        check("gripper.friction", g.friction, non_neg(10.0, ""))?;
        let finger = Range {
            max_inclusive: false,
            ..pos(0.0, 0.1, "kg")
        };
        check("gripper.finger_mass", g.finger_mass, finger)?;
        check("gripper.tcp_offset", g.tcp_offset, pos(0.0, 1.0, "m"))?;
        let s = &self.servo;
        check_each("servo.kp", &s.kp, pos(0.0, 1e6, "N·m/rad"))?;
        check_each("servo.kd", &s.kd, non_neg(1e5, "N·m·s/rad"))?;
        check_each(
            "servo.max_velocity",
            &s.max_velocity,
            pos(0.0, 10.0, "rad/s"),
        )?;
        check_each(
            "servo.max_acceleration",
            &s.max_acceleration,
            pos(0.0, 1000.0, "rad/s²"),
        )?;
        let n = &self.noise;
        check("noise.q", n.q, non_neg(1.0, "rad"))?;
        check("noise.dq", n.dq, non_neg(10.0, "rad/s"))?;
        check("noise.tau", n.tau, non_neg(100.0, "N·m"))?;
        let p = &self.physics;
        check("physics.substep", p.substep, pos(1e-5, 0.02, "s"))?;
        check(
            "physics.solver_iterations",
            p.solver_iterations as f64,
            Range::closed(1.0, 100.0),
        )?;
        check(
            "physics.contact_frequency",
            p.contact_frequency,
            pos(0.0, 10_000.0, "Hz"),
        )?;
        check(
            "physics.static_contact_frequency",
            p.static_contact_frequency,
            pos(0.0, 10_000.0, "Hz"),
        )?;
        Ok(())
    }
}
