//! [`SimCell`]: the two arms, the table and the objects in one rapier world, behind
//! [`BimanualFollower`].

use crate::arm::{ArmSim, FINGER_KD, FINGER_KP, GROUP_OBJECT, GROUP_TABLE, arm_spec, build_arm};
use crate::config::SimConfig;
use crate::convert::{pose_from_rp, pose_to_rp, vec_from_rp, vec_to_rp};
use crate::error::SimError;
use crate::noise::Gaussian;
use crate::objects::{ObjectHandle, ObjectInfo, ObjectSpec, Shape};
use crate::spec::{ArmSpec, GRAVITY};
use crate::tags::{Tag, TagKind};
use nalgebra::{Isometry3, Translation3, Vector3};
use rapier3d::math::Vector as RVec;
use rapier3d::prelude::{
    ColliderBuilder, ColliderHandle, InteractionGroups, InteractionTestMode, PhysicsWorld,
    RigidBodyBuilder, RigidBodyHandle, SpringCoefficients,
};
use unibidex_core::{
    Arm, Bimanual, DOF, FollowerState, JointCommand, JointVec, Nanos, Pose, pose_is_valid,
};
use unibidex_hal::{BimanualFollower, DeviceError};

/// Sides of the regular prism a [`Shape::Cylinder`] collides as.
pub const CYLINDER_PRISM_SIDES: usize = 16;

/// The collider of a [`Shape::Cylinder`] (axis z): a regular prism of
/// [`CYLINDER_PRISM_SIDES`] sides whose cross-section has the circle's area (so the same volume
/// and nearly the same inertia; its faces lie 1 % inside and its edges 1 % outside the circle),
/// as a convex polyhedron.
///
/// rapier's analytic cylinder touches a flat surface at one point of its rim at a time: a bottle
/// set down on its rim (11.5° tilted, from 2 cm) rocks from contact point to contact point and
/// gains energy on every rock until it falls over, even with contacts the step resolves
/// ([`crate::PhysicsConfig::static_contact_frequency`]). A polyhedron's face–face and
/// edge–face contacts give multi-point manifolds, and the rocking decays (both are needed: the
/// prism against 200 Hz contacts keeps rocking; `examples/rim.rs`, `tests/objects.rs`).
fn cylinder_prism(radius: f64, half_height: f64) -> Option<ColliderBuilder> {
    let n = CYLINDER_PRISM_SIDES;
    // Area of a regular n-gon of circumradius R: n/2 R² sin(2π/n); equal to π r².
    let tau = std::f64::consts::TAU;
    let circum = radius * (std::f64::consts::PI / (0.5 * n as f64 * (tau / n as f64).sin())).sqrt();
    let mut pts = Vec::with_capacity(2 * n);
    for k in 0..n {
        let a = tau * (k as f64 + 0.5) / n as f64;
        let (x, y) = ((circum * a.cos()) as f32, (circum * a.sin()) as f32);
        pts.push(RVec::new(x, y, -half_height as f32));
        pts.push(RVec::new(x, y, half_height as f32));
    }
    ColliderBuilder::convex_hull(&pts)
}

/// The most substeps one `advance` call runs (longer calls are cut short and logged).
const MAX_SUBSTEPS: usize = 2_500;
/// Largest test force [`SimCell::set_flange_force`] applies, N.
const MAX_FLANGE_FORCE: f64 = 500.0;

#[derive(Debug, Clone)]
struct ObjectEntry {
    body: RigidBodyHandle,
    info: ObjectInfo,
}

/// Contacts found at the end of the last tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactReport {
    /// Number of touching collider pairs between a part of the left arm and a part of the right.
    pub inter_arm_pairs: u32,
    /// Object held by each gripper: touched by both of its fingers.
    pub held: Bimanual<Option<ObjectHandle>>,
    /// Touching collider pairs between each arm's links or gripper body (not its fingers) and
    /// the table or an object: bumping into the environment.
    pub environment_pairs: Bimanual<u32>,
    /// Total normal contact force the table and the objects exert on each arm (links, gripper
    /// and fingers; world frame, N), over the last physics step. Friction is not included.
    pub environment_normal_force: Bimanual<[f64; 3]>,
}

/// Counters since the cell was built (or [`SimCell::reset_counters`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SimCounters {
    /// Physics substeps run.
    pub substeps: u64,
    /// Ticks (`advance` calls) run.
    pub ticks: u64,
    /// Ticks that ended with the two arms touching.
    pub inter_arm_contact_ticks: u64,
    /// Joint speed commands clamped to the speed limit, per arm (joint-ticks).
    pub velocity_limit_hits: Bimanual<u64>,
    /// Joint references stopped at a position limit, per arm (joint-substeps).
    pub position_limit_hits: Bimanual<u64>,
    /// Commands rejected as non-finite.
    pub rejected_commands: u64,
}

/// The simulated dual-xArm-7 cell.
///
/// World frame: z up, gravity `(0, 0, −9.81)`; the arms face +x (the table), the left arm at
/// +y. Each arm is a reduced-coordinate multibody (7 revolute joints, link masses and inertias of
/// the xArm-7, a two-finger prismatic gripper). The simulated controller holds a joint reference
/// from the command mode (speed- and position-limited like the real arm) with an implicit PD servo
/// plus gravity feed-forward; [`FollowerState::tau`] is the torque that servo applies, so it
/// contains gravity, dynamics and contact forces.
pub struct SimCell {
    pub(crate) cfg: SimConfig,
    spec: ArmSpec,
    pub(crate) world: PhysicsWorld,
    pub(crate) arms: Bimanual<ArmSim>,
    objects: Vec<ObjectEntry>,
    /// Every collider in the order of the scene model's bodies ([`crate::scene`]).
    pub(crate) scene_order: Vec<ColliderHandle>,
    table: Option<ColliderHandle>,
    noise: Gaussian,
    time: f64,
    contacts: ContactReport,
    counters: SimCounters,
    output: std::sync::Arc<SimOutput>,
    /// A command was accepted since the last [`BimanualFollower::advance`].
    commanded: bool,
    /// Where the environment's normal force on each arm is published after every physics step,
    /// if anything listens ([`SimCell::publish_contact_force`]).
    contact_feed: Option<unibidex_core::ContactFeed>,
}

/// The simulated cell's output stages ([`unibidex_hal::OutputStages`]). **Command out** is the
/// tick's command handed to the cell to the command applied to its simulated servos (taken
/// as the reference of the next physics step: the `command` call itself, by definition small).
/// **Follower** is one tick by definition: the physics steps that integrate a command run in the
/// `advance` after it, so the state read at the next tick is the first that reflects it; each
/// command records that advance's simulated time (the control period).
#[derive(Debug, Default)]
pub struct SimOutput {
    command_out: unibidex_hal::SharedHistogram,
    follower: unibidex_hal::SharedHistogram,
}

impl unibidex_hal::OutputStages for SimOutput {
    fn command_out(&self) -> unibidex_hal::StageSource {
        unibidex_hal::StageSource::Measured(self.command_out.copy())
    }

    fn follower(&self) -> unibidex_hal::StageSource {
        unibidex_hal::StageSource::Measured(self.follower.copy())
    }
}

fn check_config(cfg: &SimConfig) -> Result<(), SimError> {
    Ok(cfg.validate()?)
}

fn check_joints(spec: &ArmSpec, q: &JointVec) -> Result<(), SimError> {
    for i in 0..DOF {
        if !q[i].is_finite() {
            return Err(SimError::InvalidJoints(format!(
                "joint {} is not finite",
                i + 1
            )));
        }
        if q[i] < spec.lower[i] || q[i] > spec.upper[i] {
            return Err(SimError::InvalidJoints(format!(
                "joint {} = {} rad is outside [{}, {}]",
                i + 1,
                q[i],
                spec.lower[i],
                spec.upper[i]
            )));
        }
    }
    Ok(())
}

impl SimCell {
    /// Builds the cell described by `cfg`, both arms at `cfg.home`.
    pub fn new(cfg: SimConfig) -> Result<Self, SimError> {
        check_config(&cfg)?;
        let spec = arm_spec(&cfg)?;
        let home = cfg.home.map(JointVec::from);
        for (_, q) in home.iter() {
            check_joints(&spec, q)?;
        }
        let mut world = PhysicsWorld::new();
        world.gravity = RVec::new(0.0, 0.0, -GRAVITY as f32);
        world.integration_parameters.dt = cfg.physics.substep as f32;
        world.integration_parameters.num_solver_iterations = cfg.physics.solver_iterations;
        world.integration_parameters.contact_softness =
            SpringCoefficients::new(cfg.physics.contact_frequency as f32, 5.0);
        world.integration_parameters.static_contact_softness =
            SpringCoefficients::new(cfg.physics.static_contact_frequency as f32, 5.0);
        // Millimetre-scale contact slop: objects are centimetres, not metres.
        world.integration_parameters.length_unit = 0.1;

        let table = if cfg.table.enabled {
            let t = &cfg.table;
            let thickness = 0.05;
            let body = world.insert_body(RigidBodyBuilder::fixed().translation(RVec::new(
                ((t.x[0] + t.x[1]) / 2.0) as f32,
                ((t.y[0] + t.y[1]) / 2.0) as f32,
                (t.height - thickness / 2.0) as f32,
            )));
            let coll = ColliderBuilder::cuboid(
                ((t.x[1] - t.x[0]) / 2.0) as f32,
                ((t.y[1] - t.y[0]) / 2.0) as f32,
                (thickness / 2.0) as f32,
            )
            .friction(t.friction as f32)
            .collision_groups(InteractionGroups::new(
                GROUP_TABLE,
                crate::arm::GROUP_ARM | GROUP_OBJECT,
                InteractionTestMode::And,
            ))
            .user_data(Tag::new(TagKind::Table, 0, 0).encode());
            Some(
                world
                    .colliders
                    .insert_with_parent(coll, body, &mut world.bodies),
            )
        } else {
            None
        };

        let left = build_arm(&mut world, Arm::Left, &cfg, &spec, &home.left)?;
        let right = build_arm(&mut world, Arm::Right, &cfg, &spec, &home.right)?;
        let mut arms = Bimanual::new(left, right);
        for arm in Arm::BOTH {
            arms[arm].refresh_multibody(&world)?;
            arms[arm].read_joints(&world);
            // Before the first step the servo holds the arm against gravity: report that torque,
            // as after a reset, rather than zero.
            let q = arms[arm].q;
            arms[arm].tau = arms[arm].gravity_torque(&q);
        }
        tracing::debug!(substep = cfg.physics.substep, "simulated cell built");
        let scene_order = world.colliders.iter().map(|(h, _)| h).collect();
        Ok(Self {
            scene_order,
            noise: Gaussian::new(cfg.seed),
            cfg,
            spec,
            world,
            arms,
            objects: Vec::new(),
            table,
            time: 0.0,
            contacts: ContactReport::default(),
            counters: SimCounters::default(),
            output: std::sync::Arc::default(),
            commanded: false,
            contact_feed: None,
        })
    }

    /// The configuration the cell was built from.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// The arm the cell simulates (the xArm-7 with the gripper payload on link 7).
    pub fn arm_spec(&self) -> &ArmSpec {
        &self.spec
    }

    /// The robot model of the simulated arms (`unibidex_model::Model::xarm7`, flange tip, gripper
    /// payload when a gripper is mounted; gravity in the arm's base frame).
    pub fn model(&self, arm: Arm) -> &unibidex_model::Model {
        &self.arms[arm].model
    }

    /// The model's gravity torque g(q) of `arm` at `q` (base-frame gravity), N·m.
    pub fn model_gravity(&mut self, arm: Arm, q: &JointVec) -> JointVec {
        self.arms[arm].gravity_torque(q)
    }

    /// Simulated time since the cell was built, s.
    pub fn time(&self) -> f64 {
        self.time
    }

    /// Simulated time as a stamp.
    pub fn now(&self) -> Nanos {
        Nanos::from_secs_f64(self.time)
    }

    /// Counters since the cell was built.
    pub fn counters(&self) -> &SimCounters {
        &self.counters
    }

    /// Zeroes the counters.
    pub fn reset_counters(&mut self) {
        self.counters = SimCounters::default();
    }

    /// The contacts found at the end of the last tick.
    pub fn contacts(&self) -> &ContactReport {
        &self.contacts
    }

    /// `true` when links of the two arms touched at the end of the last tick.
    pub fn arms_in_contact(&self) -> bool {
        self.contacts.inter_arm_pairs > 0
    }

    /// The object the arm's gripper holds (touched by both fingers), if any.
    pub fn held_object(&self, arm: Arm) -> Option<ObjectHandle> {
        self.contacts.held[arm]
    }

    /// The arm's base pose in the world.
    pub fn base_pose(&self, arm: Arm) -> Pose {
        self.arms[arm].base_pose
    }

    /// Gravity expressed in the arm's base frame, m/s².
    pub fn gravity_in_base(&self, arm: Arm) -> Vector3<f64> {
        self.arms[arm].gravity_in_base
    }

    /// True (noise-free) joint positions, rad.
    pub fn joint_positions(&self, arm: Arm) -> JointVec {
        self.arms[arm].q
    }

    /// True (noise-free) joint velocities, rad/s.
    pub fn joint_velocities(&self, arm: Arm) -> JointVec {
        self.arms[arm].dq
    }

    /// Noise-free joint torques the servo applied in the last substep, N·m.
    pub fn joint_torques(&self, arm: Arm) -> JointVec {
        self.arms[arm].tau
    }

    /// The controller's current joint reference, rad.
    pub fn joint_reference(&self, arm: Arm) -> JointVec {
        self.arms[arm].servo.q_ref
    }

    /// The flange (link 7) pose in the world, as simulated.
    pub fn flange_pose(&self, arm: Arm) -> Pose {
        let h = self.arms[arm].links[DOF - 1];
        self.world
            .bodies
            .get(h)
            .map(|rb| pose_from_rp(rb.position()))
            .unwrap_or_else(Pose::identity)
    }

    /// Publishes the environment's normal force on each arm (the table's and the objects',
    /// [`ContactReport::environment_normal_force`]) on `feed` after every physics step, for a
    /// reader on another thread or in another object, such as an operator who presses by feel.
    pub fn publish_contact_force(&mut self, feed: unibidex_core::ContactFeed) {
        feed.publish(&self.contacts.environment_normal_force);
        self.contact_feed = Some(feed);
    }

    /// The tool centre point (between the finger tips, `gripper.tcp_offset` along flange z) in
    /// the world, as simulated. Without a gripper this is the flange.
    pub fn tool_pose(&self, arm: Arm) -> Pose {
        let off = if self.cfg.gripper.enabled {
            self.cfg.gripper.tcp_offset
        } else {
            0.0
        };
        self.flange_pose(arm) * Isometry3::translation(0.0, 0.0, off)
    }

    /// The gap between the finger pads, m (0 without a gripper).
    pub fn gripper_gap(&self, arm: Arm) -> f64 {
        let a = &self.arms[arm];
        if a.fingers.is_some() {
            a.finger_pos[0] + a.finger_pos[1]
        } else {
            0.0
        }
    }

    /// Teleports an arm to `q` at rest with the gripper open, and holds it there.
    pub fn reset_joints(&mut self, arm: Arm, q: &JointVec) -> Result<(), SimError> {
        check_joints(&self.spec, q)?;
        let cfg = self.cfg;
        self.arms[arm].set_configuration(&mut self.world, q, &cfg);
        self.arms[arm].tau = self.arms[arm].gravity_torque(q);
        Ok(())
    }

    /// Applies a constant force (world frame, N) at the flange origin of `arm` until cleared with
    /// `None`: the "known external force" for haptics tests and development.
    /// Non-finite forces clear it; the magnitude is capped at 500 N.
    pub fn set_flange_force(&mut self, arm: Arm, force: Option<Vector3<f64>>) {
        self.arms[arm].flange_force = force
            .filter(|f| f.iter().all(|v| v.is_finite()))
            .map(|f| f.cap_magnitude(MAX_FLANGE_FORCE));
    }

    /// Adds a rigid object to the world.
    pub fn add_object(&mut self, spec: ObjectSpec) -> Result<ObjectHandle, SimError> {
        let invalid = |why: &'static str| SimError::InvalidObject {
            name: spec.name.clone(),
            why,
        };
        if spec.parts.is_empty() {
            return Err(invalid("an object needs at least one part"));
        }
        if spec
            .parts
            .iter()
            .any(|p| !p.shape.is_valid() || !pose_is_valid(&p.pose))
        {
            return Err(invalid("part dimensions must be positive and poses valid"));
        }
        if !pose_is_valid(&spec.pose) {
            return Err(invalid("the pose must be finite with a unit rotation"));
        }
        if !(spec.fixed || spec.mass.is_finite() && spec.mass > 0.0) {
            return Err(invalid("a dynamic object needs a positive mass"));
        }
        if !(spec.friction.is_finite() && spec.friction >= 0.0) {
            return Err(invalid("friction must be finite and non-negative"));
        }
        let index = u32::try_from(self.objects.len()).map_err(|_| invalid("too many objects"))?;
        let builder = if spec.fixed {
            RigidBodyBuilder::fixed()
        } else {
            RigidBodyBuilder::dynamic()
        };
        let body = self
            .world
            .insert_body(builder.pose(pose_to_rp(&spec.pose)).ccd_enabled(false));
        let volume: f64 = spec.parts.iter().map(|p| p.shape.volume()).sum();
        let density = if spec.fixed || volume <= 0.0 {
            0.0
        } else {
            spec.mass / volume
        };
        let groups = InteractionGroups::new(
            GROUP_OBJECT,
            GROUP_OBJECT | GROUP_TABLE | crate::arm::GROUP_ARM | crate::arm::GROUP_ARM_ROOT,
            InteractionTestMode::And,
        );
        for part in &spec.parts {
            let b = match part.shape {
                Shape::Box { half_extents: h } => {
                    ColliderBuilder::cuboid(h[0] as f32, h[1] as f32, h[2] as f32)
                }
                Shape::Cylinder {
                    radius,
                    half_height,
                } => cylinder_prism(radius, half_height)
                    .ok_or_else(|| invalid("cylinder prism hull failed"))?,
                Shape::Ball { radius } => ColliderBuilder::ball(radius as f32),
            };
            let local = part.pose;
            let coll = b
                .position(pose_to_rp(&local))
                .density(density as f32)
                .friction(spec.friction as f32)
                .collision_groups(groups)
                .user_data(Tag::object(index).encode());
            let h = self
                .world
                .colliders
                .insert_with_parent(coll, body, &mut self.world.bodies);
            self.scene_order.push(h);
        }
        self.objects.push(ObjectEntry {
            body,
            info: ObjectInfo { spec },
        });
        Ok(ObjectHandle(index))
    }

    /// All objects, in insertion order.
    pub fn objects(&self) -> impl Iterator<Item = (ObjectHandle, &ObjectInfo)> {
        self.objects
            .iter()
            .enumerate()
            .map(|(i, o)| (ObjectHandle(i as u32), &o.info))
    }

    /// An object's current pose in the world.
    pub fn object_pose(&self, h: ObjectHandle) -> Option<Pose> {
        let e = self.objects.get(h.0 as usize)?;
        self.world
            .bodies
            .get(e.body)
            .map(|rb| pose_from_rp(rb.position()))
    }

    /// An object's linear velocity, m/s.
    pub fn object_velocity(&self, h: ObjectHandle) -> Option<Vector3<f64>> {
        let e = self.objects.get(h.0 as usize)?;
        self.world
            .bodies
            .get(e.body)
            .map(|rb| vec_from_rp(rb.linvel()))
    }

    /// Moves an object (at rest) to `pose`.
    pub fn set_object_pose(&mut self, h: ObjectHandle, pose: &Pose) -> Result<(), SimError> {
        if !pose_is_valid(pose) {
            return Err(SimError::InvalidPose);
        }
        let e = self
            .objects
            .get(h.0 as usize)
            .ok_or(SimError::UnknownObject(h))?;
        let rb = self
            .world
            .bodies
            .get_mut(e.body)
            .ok_or(SimError::UnknownObject(h))?;
        rb.set_position(pose_to_rp(pose), true);
        rb.set_linvel(RVec::ZERO, true);
        rb.set_angvel(RVec::ZERO, true);
        Ok(())
    }

    /// The table's collider, when the cell has a table.
    pub fn has_table(&self) -> bool {
        self.table.is_some()
    }

    /// One physics substep of length `h` (controller, then physics, then measurement).
    fn substep(&mut self, h: f64) {
        let cfg = &self.cfg;
        let bodies = &mut self.world.bodies;
        let mbs = &mut self.world.multibody_joints;
        for arm in Arm::BOTH {
            let a = &mut self.arms[arm];
            let rep = a.servo.substep(h, &a.q, &a.limits);
            self.counters.position_limit_hits[arm] += rep.position as u64;
            let g = if cfg.servo.gravity_feedforward {
                let q = a.q;
                a.gravity_torque(&q)
            } else {
                JointVec::zeros()
            };
            let kd = JointVec::from(cfg.servo.kd);
            a.tau_ff = g + kd.component_mul(&a.servo.v_ref);

            // Gripper: the finger reference slews toward the command; the squeeze force is
            // limited by keeping the reference within max_force / kp of the finger.
            let mut finger_ref = [0.0; 2];
            if a.fingers.is_some() {
                let half = cfg.gripper.stroke / 2.0;
                let goal = (1.0 - a.servo.gripper) * half;
                let step = cfg.gripper.max_speed * h;
                a.finger_target += (goal - a.finger_target).clamp(-step, step);
                let band = cfg.gripper.max_force / FINGER_KP;
                for (r, s) in finger_ref.iter_mut().zip(a.finger_pos) {
                    *r = a.finger_target.clamp(s - band, s + band);
                }
            }

            if let Some(mb) = mbs.get_multibody_mut(a.multibody) {
                for j in 0..DOF {
                    if let Some(l) = mb.link_mut(a.link_ids[j]) {
                        l.joint
                            .set_spring(3, cfg.servo.kp[j] as f32, a.servo.q_ref[j] as f32);
                    }
                }
                if a.fingers.is_some() {
                    for (id, r) in a.finger_ids.iter().zip(finger_ref) {
                        if let Some(l) = mb.link_mut(*id) {
                            l.joint.set_spring(0, FINGER_KP as f32, r as f32);
                        }
                    }
                }
                let damping = mb.damping_mut();
                for j in 0..DOF {
                    if let Some(d) = damping.get_mut(a.dof[j]) {
                        *d = cfg.servo.kd[j] as f32;
                    }
                }
                if a.fingers.is_some() {
                    for k in 0..2 {
                        if let Some(d) = damping.get_mut(a.finger_dof[k]) {
                            *d = FINGER_KD as f32;
                        }
                    }
                }
            }

            // Feed-forward torques as equal and opposite body torques on child and parent.
            for &hdl in a.links.iter() {
                if let Some(rb) = bodies.get_mut(hdl) {
                    rb.reset_torques(false);
                    rb.reset_forces(false);
                }
            }
            let mut parent = a.base;
            for j in 0..DOF {
                let child = a.links[j];
                let axis = match bodies.get(child) {
                    Some(rb) => *rb.rotation() * RVec::Z,
                    None => continue,
                };
                let t = axis * a.tau_ff[j] as f32;
                if let Some(rb) = bodies.get_mut(child) {
                    rb.add_torque(t, false);
                }
                if let Some(rb) = bodies.get_mut(parent) {
                    rb.add_torque(-t, false);
                }
                parent = child;
            }
            if let (Some(f), Some(rb)) = (a.flange_force, bodies.get_mut(a.links[DOF - 1])) {
                let p = rb.position().translation;
                rb.add_force_at_point(vec_to_rp(&f), p, false);
            }
        }

        self.world.step();
        self.counters.substeps += 1;

        for arm in Arm::BOTH {
            let a = &mut self.arms[arm];
            a.read_joints(&self.world);
            let kp = JointVec::from(cfg.servo.kp);
            let kd = JointVec::from(cfg.servo.kd);
            a.tau =
                a.tau_ff + kp.component_mul(&(a.servo.q_ref - a.q)) + kd.component_mul(&(-a.dq));
        }
    }

    /// Scans the contact graph: inter-arm touches and what each gripper holds.
    fn scan_contacts(&mut self) {
        let mut inter = 0u32;
        let mut env = [0u32; 2];
        let mut env_force = [Vector3::zeros(); 2];
        let h = f64::from(self.world.integration_parameters.dt);
        let inv_h = if h > 0.0 { 1.0 / h } else { 0.0 };
        let mut held: Bimanual<Option<ObjectHandle>> = Bimanual::default();
        // Objects touched by finger 0 / finger 1 of each arm (first one found).
        let mut touch: [[Option<u32>; 2]; 2] = [[None; 2]; 2];
        let mut both: [Option<u32>; 2] = [None; 2];
        for pair in self.world.narrow_phase.contact_pairs() {
            if !pair.has_any_active_contact() {
                continue;
            }
            let (Some(c1), Some(c2)) = (
                self.world.colliders.get(pair.collider1),
                self.world.colliders.get(pair.collider2),
            ) else {
                continue;
            };
            let (Some(t1), Some(t2)) = (Tag::decode(c1.user_data), Tag::decode(c2.user_data))
            else {
                continue;
            };
            if t1.is_arm() && t2.is_arm() {
                if t1.arm != t2.arm {
                    inter += 1;
                }
                continue;
            }
            // The normal impulse pushes collider 2 along the normal and collider 1 against it.
            let impulse = vec_from_rp(pair.total_impulse());
            for (a, b, sign) in [(t1, t2, -1.0), (t2, t1, 1.0)] {
                if a.is_arm() && matches!(b.kind, TagKind::Object | TagKind::Table) {
                    let ai = a.arm as usize & 1;
                    if a.kind == TagKind::ArmLink {
                        env[ai] += 1;
                    }
                    env_force[ai] += impulse * (sign * inv_h);
                }
            }
            let (finger, obj) = match (t1.kind, t2.kind) {
                (TagKind::Finger, TagKind::Object) => (t1, t2),
                (TagKind::Object, TagKind::Finger) => (t2, t1),
                _ => continue,
            };
            let (ai, fi) = (finger.arm as usize & 1, finger.index as usize & 1);
            if both[ai].is_none() {
                if touch[ai][1 - fi] == Some(obj.index) {
                    both[ai] = Some(obj.index);
                }
                if touch[ai][fi].is_none() {
                    touch[ai][fi] = Some(obj.index);
                }
            }
        }
        for arm in Arm::BOTH {
            held[arm] = both[arm.index()].map(ObjectHandle);
        }
        self.contacts = ContactReport {
            inter_arm_pairs: inter,
            held,
            environment_pairs: Bimanual::new(env[0], env[1]),
            environment_normal_force: Bimanual::new(env_force[0].into(), env_force[1].into()),
        };
        if let Some(feed) = &self.contact_feed {
            feed.publish(&self.contacts.environment_normal_force);
        }
        if inter > 0 {
            self.counters.inter_arm_contact_ticks += 1;
        }
    }

    fn measure(&mut self, arm: Arm, out: &mut FollowerState) {
        let a = &self.arms[arm];
        let n = self.cfg.noise;
        let mut q = a.q;
        let mut dq = a.dq;
        let mut tau = a.tau;
        self.noise.perturb(&mut q, n.q);
        self.noise.perturb(&mut dq, n.dq);
        self.noise.perturb(&mut tau, n.tau);
        let closed = if a.fingers.is_some() && self.cfg.gripper.stroke > 0.0 {
            (1.0 - (a.finger_pos[0] + a.finger_pos[1]) / self.cfg.gripper.stroke).clamp(0.0, 1.0)
        } else {
            0.0
        };
        *out = FollowerState {
            stamp: Nanos::from_secs_f64(self.time),
            q,
            dq,
            tau,
            gripper: closed,
            error_code: 0,
            warn_code: 0,
            online: true,
        };
    }
}

impl BimanualFollower for SimCell {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        for arm in Arm::BOTH {
            self.measure(arm, &mut out[arm]);
        }
        Ok(())
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        let handed = unibidex_core::monotonic_now();
        let mut ok = true;
        for arm in Arm::BOTH {
            if !self.arms[arm].servo.accept(&cmd[arm]) {
                ok = false;
                self.counters.rejected_commands += 1;
            }
        }
        let applied = unibidex_core::monotonic_now();
        self.output
            .command_out
            .record_ns(applied.saturating_sub(handed).0);
        self.commanded = true;
        if ok {
            Ok(())
        } else {
            Err(DeviceError::Rejected(
                "non-finite joint command: arm holds position",
            ))
        }
    }

    fn advance(&mut self, dt: f64) {
        if !(dt.is_finite() && dt > 0.0) {
            return;
        }
        let sub = self.cfg.physics.substep;
        let wanted = (dt / sub).ceil();
        let (n, h) = if wanted > MAX_SUBSTEPS as f64 {
            // Never integrate with a step longer than configured: simulate less time instead.
            tracing::warn!(dt, "advance: step too long, truncated");
            (MAX_SUBSTEPS, sub)
        } else {
            let n = (wanted as usize).max(1);
            (n, dt / n as f64)
        };
        let dt = h * n as f64;
        self.world.integration_parameters.dt = h as f32;
        for arm in Arm::BOTH {
            let a = &mut self.arms[arm];
            let rep = a.servo.begin_tick(dt, &a.limits);
            self.counters.velocity_limit_hits[arm] += rep.velocity as u64;
            self.counters.position_limit_hits[arm] += rep.position as u64;
        }
        for _ in 0..n {
            self.substep(h);
        }
        if std::mem::take(&mut self.commanded) {
            self.output.follower.record_ns((dt * 1e9).round() as u64);
        }
        self.time += dt;
        self.counters.ticks += 1;
        self.scan_contacts();
    }

    /// Both arms decelerate (at the acceleration limit) and hold.
    fn hold(&mut self) {
        for arm in Arm::BOTH {
            self.arms[arm].servo.hold();
        }
    }

    /// Both arms stop where they are, without a braking ramp.
    fn estop(&mut self) {
        for arm in Arm::BOTH {
            let a = &mut self.arms[arm];
            let q = a.q;
            a.servo.stop_at(&q);
        }
    }

    fn output_stages(&self) -> Option<std::sync::Arc<dyn unibidex_hal::OutputStages>> {
        Some(self.output.clone())
    }

    /// Collider world poses in the order of [`SimCell::scene_model`]; never allocates.
    fn scene_state(&self, out: &mut unibidex_core::SceneState) -> bool {
        crate::scene::fill_scene_state(self, out);
        true
    }

    /// [`ContactReport::environment_normal_force`] of the last tick.
    fn contact_force(&self) -> Option<Bimanual<[f64; 3]>> {
        Some(self.contacts.environment_normal_force)
    }
}

impl std::fmt::Debug for SimCell {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SimCell")
            .field("time", &self.time)
            .field("objects", &self.objects.len())
            .field("contacts", &self.contacts)
            .finish_non_exhaustive()
    }
}

/// Convenience: a pose from a translation, for building scenes.
pub fn at(x: f64, y: f64, z: f64) -> Pose {
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        nalgebra::UnitQuaternion::identity(),
    )
}
