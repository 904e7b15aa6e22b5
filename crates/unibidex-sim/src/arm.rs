//! One simulated xArm-7 (plus gripper) as a rapier multibody: building it and reading its joints.

use crate::config::{GripperConfig, SimConfig};
use crate::convert::{pose_to_rp, vec_to_rp};
use crate::error::SimError;
use crate::servo::{Servo, ServoLimits};
use crate::spec::{ArmSpec, GRAVITY};
use crate::tags::{Tag, TagKind};
use nalgebra::{Isometry3, Matrix3, Vector3};
use rapier3d::math::{Pose as RPose, Rotation as RRot, Vector as RVec};
use rapier3d::prelude::{
    ColliderBuilder, GenericJointBuilder, Group, InteractionGroups, InteractionTestMode,
    JointAxesMask, JointAxis, MassProperties, MultibodyIndex, PhysicsWorld, RigidBodyBuilder,
    RigidBodyHandle,
};
use unibidex_core::{Arm, DOF, JointVec};
use unibidex_model::{Data, Model, Xarm7Options, Xarm7Tip};

/// Collision group of the table.
pub const GROUP_TABLE: Group = Group::GROUP_1;
/// Collision group of arm links that sit on the table (base, link 1): they never touch it.
pub const GROUP_ARM_ROOT: Group = Group::GROUP_2;
/// Collision group of the moving arm links and fingers.
pub const GROUP_ARM: Group = Group::GROUP_3;
/// Collision group of objects.
pub const GROUP_OBJECT: Group = Group::GROUP_4;

/// Link capsules `(a, b, radius)` in each link frame, index 0 = base, 1..=7 = links 1..7.
const LINK_CAPSULES: [([f32; 3], [f32; 3], f32); 8] = [
    ([0.0, 0.0, 0.03], [0.0, 0.0, 0.15], 0.06),
    ([0.0, 0.0, -0.11], [0.0, 0.0, 0.0], 0.06),
    ([0.0, 0.0, 0.0], [0.0, -0.293, 0.0], 0.05),
    ([0.0, 0.0, 0.0], [0.0525, 0.0, 0.0], 0.05),
    ([0.0, 0.0, 0.0], [0.0775, -0.3425, 0.0], 0.045),
    ([0.0, 0.0, 0.0], [0.0, 0.0, 0.0], 0.045),
    ([0.0, 0.0, 0.0], [0.076, 0.097, 0.0], 0.04),
    ([0.0, 0.0, -0.03], [0.0, 0.0, 0.0], 0.04),
];

/// How far past a position limit the mechanical stop sits, rad.
const STOP_MARGIN: f32 = 0.002;

/// Gripper body box: centre z and half extents, link-7 frame.
const GRIPPER_BODY_Z: f64 = 0.065;
const GRIPPER_BODY_HALF: [f64; 3] = [0.035, 0.065, 0.05];
/// Finger box half extents (x = width, y = pad thickness, z = length).
const FINGER_HALF: [f64; 3] = [0.012, 0.006, 0.031];
/// Mass used only to give the gripper body a rotational inertia (the model lumps it as a point).
const GRIPPER_BODY_MASS: f64 = 0.54156;
/// Stiffness of the finger position servo, N/m, and its damping, N·s/m.
pub const FINGER_KP: f64 = 3000.0;
/// Finger servo damping, N·s/m.
pub const FINGER_KD: f64 = 25.0;

/// Gripper mounting geometry derived from the config.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperGeometry {
    /// z of the finger frames (centre of the finger boxes) in the link-7 frame.
    pub finger_z: f64,
}

impl GripperGeometry {
    /// Geometry of the configured gripper: the finger tips end 5 mm past the TCP.
    pub fn new(cfg: &GripperConfig) -> Self {
        Self {
            finger_z: cfg.tcp_offset + 0.005 - FINGER_HALF[2],
        }
    }
}

/// The robot model the cell simulates: the built-in xArm-7, with the xArm Gripper payload when
/// a gripper is mounted (flange tip).
pub fn arm_model(cfg: &SimConfig) -> Model {
    Model::xarm7(&Xarm7Options {
        tip: Xarm7Tip::Flange,
        gripper_payload: cfg.gripper.enabled,
    })
}

/// The kinematic/dynamic spec the cell simulates.
pub fn arm_spec(cfg: &SimConfig) -> Result<ArmSpec, SimError> {
    ArmSpec::from_model(&arm_model(cfg))
}

/// Rotation taking rapier's joint axis (local x) onto the URDF joint axis (local z).
fn x_to_z() -> RRot {
    RRot::from_rotation_arc(RVec::X, RVec::Z)
}

fn mat3_to_rp(m: &Matrix3<f64>) -> rapier3d::math::Matrix {
    rapier3d::math::Matrix::from_cols(
        RVec::new(m[(0, 0)] as f32, m[(1, 0)] as f32, m[(2, 0)] as f32),
        RVec::new(m[(0, 1)] as f32, m[(1, 1)] as f32, m[(2, 1)] as f32),
        RVec::new(m[(0, 2)] as f32, m[(1, 2)] as f32, m[(2, 2)] as f32),
    )
}

fn box_inertia(mass: f64, half: [f64; 3]) -> Matrix3<f64> {
    let [a, b, c] = half.map(|h| 2.0 * h);
    Matrix3::from_diagonal(&Vector3::new(
        mass / 12.0 * (b * b + c * c),
        mass / 12.0 * (a * a + c * c),
        mass / 12.0 * (a * a + b * b),
    ))
}

/// One built arm: its bodies, joints and controller state.
#[derive(Debug, Clone)]
pub struct ArmSim {
    /// Base pose in the world.
    pub base_pose: Isometry3<f64>,
    /// Gravity vector expressed in the base frame.
    pub gravity_in_base: Vector3<f64>,
    /// The fixed base body.
    pub base: RigidBodyHandle,
    /// Link bodies 1..7.
    pub links: [RigidBodyHandle; DOF],
    /// Finger bodies (`+y` side, `−y` side), when a gripper is mounted.
    pub fingers: Option<[RigidBodyHandle; 2]>,
    /// The robot model (gravity expressed in this arm's base frame) used for feed-forward.
    pub model: Model,
    /// Scratch of the model's algorithms.
    pub data: Data<DOF>,
    /// The multibody holding the arm.
    pub multibody: MultibodyIndex,
    /// Multibody link ids of links 1..7.
    pub link_ids: [usize; DOF],
    /// Multibody link ids of the fingers.
    pub finger_ids: [usize; 2],
    /// Dof indices of joints 1..7 in the multibody's generalized coordinates.
    pub dof: [usize; DOF],
    /// Dof indices of the fingers.
    pub finger_dof: [usize; 2],
    /// The controller.
    pub servo: Servo,
    /// The controller's limits.
    pub limits: ServoLimits,
    /// Measured joint positions (noise-free), rad.
    pub q: JointVec,
    /// Measured joint velocities (noise-free), rad/s.
    pub dq: JointVec,
    /// Joint torque applied by the motors during the last substep, N·m.
    pub tau: JointVec,
    /// Gravity feed-forward used in the last substep, N·m.
    pub tau_ff: JointVec,
    /// Finger positions (distance of each pad from the centre line), m.
    pub finger_pos: [f64; 2],
    /// Finger position references, m.
    pub finger_target: f64,
    /// A constant external force applied at the flange origin (world frame, N), for tests and
    /// haptics development.
    pub flange_force: Option<Vector3<f64>>,
}

/// Builds one arm (with its gripper) into `world` at configuration `q0`.
pub fn build_arm(
    world: &mut PhysicsWorld,
    arm: Arm,
    cfg: &SimConfig,
    spec: &ArmSpec,
    q0: &JointVec,
) -> Result<ArmSim, SimError> {
    let base_pose = cfg.mounts.get(arm).to_mount().pose();
    let gravity_in_base = base_pose.rotation.inverse() * Vector3::new(0.0, 0.0, -GRAVITY);
    let ai = arm.index() as u8;

    let arm_groups = InteractionGroups::new(
        GROUP_ARM,
        GROUP_ARM | GROUP_ARM_ROOT | GROUP_OBJECT | GROUP_TABLE,
        InteractionTestMode::And,
    );
    let root_groups = InteractionGroups::new(
        GROUP_ARM_ROOT,
        GROUP_ARM | GROUP_ARM_ROOT | GROUP_OBJECT,
        InteractionTestMode::And,
    );

    let capsule = |i: usize| {
        let (a, b, r) = LINK_CAPSULES[i];
        let a = RVec::from_array(a);
        let b = RVec::from_array(b);
        let builder = if (a - b).length() < 1e-6 {
            ColliderBuilder::ball(r).translation(a)
        } else {
            ColliderBuilder::capsule_from_endpoints(a, b, r)
        };
        builder
            .density(0.0)
            .friction(0.6)
            .collision_groups(if i <= 1 { root_groups } else { arm_groups })
            .user_data(Tag::new(TagKind::ArmLink, ai, i as u16).encode())
    };

    let base = world.insert_body(RigidBodyBuilder::fixed().pose(pose_to_rp(&base_pose)));
    world
        .colliders
        .insert_with_parent(capsule(0), base, &mut world.bodies);

    let mut frames = [Isometry3::identity(); DOF];
    spec.link_frames(q0, &mut frames);
    let geo = GripperGeometry::new(&cfg.gripper);

    let mut links = [base; DOF];
    let mut parent = base;
    let finger_total = if cfg.gripper.enabled {
        2.0 * cfg.gripper.finger_mass
    } else {
        0.0
    };
    for i in 0..DOF {
        let l = &spec.links[i];
        let (mass, com, inertia) = if i == DOF - 1 && finger_total > 0.0 {
            // The fingers are their own bodies: take their mass out of link 7 so that link 7
            // plus the fingers (whose combined COM stays on the axis) is the model's link 7.
            let m = (l.mass - finger_total).max(1e-3);
            let c = (l.com * l.mass - Vector3::new(0.0, 0.0, geo.finger_z) * finger_total) / m;
            let body = cfg
                .gripper
                .enabled
                .then(|| box_inertia(GRIPPER_BODY_MASS, GRIPPER_BODY_HALF));
            (m, c, l.inertia + body.unwrap_or_else(Matrix3::zeros))
        } else {
            (l.mass, l.com, l.inertia)
        };
        let mprops =
            MassProperties::with_inertia_matrix(vec_to_rp(&com), mass as f32, mat3_to_rp(&inertia));
        let world_pose = base_pose * frames[i];
        let body = world.insert_body(
            RigidBodyBuilder::dynamic()
                .pose(pose_to_rp(&world_pose))
                .can_sleep(false)
                .additional_mass_properties(mprops),
        );
        world
            .colliders
            .insert_with_parent(capsule(i + 1), body, &mut world.bodies);
        let origin = pose_to_rp(&spec.origins[i]);
        let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
            .local_frame1(origin * RPose::from_rotation(x_to_z()))
            .local_frame2(RPose::from_rotation(x_to_z()))
            .contacts_enabled(false)
            .limits(
                JointAxis::AngX,
                [
                    spec.lower[i] as f32 - STOP_MARGIN,
                    spec.upper[i] as f32 + STOP_MARGIN,
                ],
            )
            .build();
        // Insertion only fails for cycles, which this chain cannot form.
        let _ = world.multibody_joints.insert(parent, body, joint, true);
        links[i] = body;
        parent = body;
    }

    let flange = links[DOF - 1];
    let mut fingers = None;
    if cfg.gripper.enabled {
        world.colliders.insert_with_parent(
            ColliderBuilder::cuboid(
                GRIPPER_BODY_HALF[0] as f32,
                GRIPPER_BODY_HALF[1] as f32,
                GRIPPER_BODY_HALF[2] as f32,
            )
            .translation(RVec::new(0.0, 0.0, GRIPPER_BODY_Z as f32))
            .density(0.0)
            .friction(0.6)
            .collision_groups(arm_groups)
            .user_data(Tag::new(TagKind::ArmLink, ai, 8).encode()),
            flange,
            &mut world.bodies,
        );
        let open = cfg.gripper.stroke / 2.0;
        let mut fb = [flange; 2];
        for (k, side) in [1.0f32, -1.0f32].into_iter().enumerate() {
            let align = RRot::from_rotation_arc(RVec::X, RVec::Y * side);
            let frame1 = RPose::from_parts(RVec::new(0.0, 0.0, geo.finger_z as f32), align);
            let mf = cfg.gripper.finger_mass;
            let mprops = MassProperties::with_inertia_matrix(
                RVec::ZERO,
                mf as f32,
                mat3_to_rp(&box_inertia(mf, FINGER_HALF)),
            );
            let flange_world = base_pose * frames[DOF - 1];
            let local = Isometry3::translation(0.0, side as f64 * open, geo.finger_z);
            let body = world.insert_body(
                RigidBodyBuilder::dynamic()
                    .pose(pose_to_rp(&(flange_world * local)))
                    .can_sleep(false)
                    .additional_mass_properties(mprops),
            );
            world.colliders.insert_with_parent(
                ColliderBuilder::cuboid(
                    FINGER_HALF[0] as f32,
                    FINGER_HALF[1] as f32,
                    FINGER_HALF[2] as f32,
                )
                .translation(RVec::new(0.0, side * FINGER_HALF[1] as f32, 0.0))
                .density(0.0)
                .friction(cfg.gripper.friction as f32)
                .collision_groups(arm_groups)
                .user_data(Tag::new(TagKind::Finger, ai, k as u16).encode()),
                body,
                &mut world.bodies,
            );
            let joint = GenericJointBuilder::new(JointAxesMask::LOCKED_PRISMATIC_AXES)
                .local_frame1(frame1)
                .local_frame2(RPose::from_rotation(align))
                .contacts_enabled(false)
                .build();
            let _ = world.multibody_joints.insert(flange, body, joint, true);
            fb[k] = body;
        }
        fingers = Some(fb);
    }

    let link_of = |world: &PhysicsWorld, h: RigidBodyHandle| {
        world
            .multibody_joints
            .rigid_body_link(h)
            .map(|l| (l.multibody, l.id))
    };
    let (multibody, _) =
        link_of(world, links[0]).ok_or(SimError::Physics("arm link is not in a multibody"))?;
    let link_ids = links.map(|h| link_of(world, h).map(|l| l.1).unwrap_or(usize::MAX));
    let finger_ids = fingers
        .map(|f| f.map(|h| link_of(world, h).map(|l| l.1).unwrap_or(usize::MAX)))
        .unwrap_or([usize::MAX; 2]);
    if link_ids.contains(&usize::MAX) || (fingers.is_some() && finger_ids.contains(&usize::MAX)) {
        return Err(SimError::Physics("arm link is not in the arm's multibody"));
    }

    let limits = ServoLimits {
        lower: spec.lower,
        upper: spec.upper,
        velocity: JointVec::from_fn(|i, _| cfg.servo.max_velocity[i]),
        acceleration: JointVec::from_fn(|i, _| cfg.servo.max_acceleration[i]),
        max_lag: JointVec::from_fn(|i, _| spec.effort[i] / cfg.servo.kp[i].max(1e-9)),
    };

    let mut model = arm_model(cfg);
    model.set_gravity(gravity_in_base);
    let data = Data::<DOF>::new(&model).map_err(|_| SimError::Physics("model is not 7-dof"))?;
    let mut sim = ArmSim {
        model,
        data,
        base_pose,
        gravity_in_base,
        base,
        links,
        fingers,
        multibody,
        link_ids,
        finger_ids,
        dof: [0; DOF],
        finger_dof: [0; 2],
        servo: Servo::holding(*q0),
        limits,
        q: *q0,
        dq: JointVec::zeros(),
        tau: JointVec::zeros(),
        tau_ff: JointVec::zeros(),
        finger_pos: [open_or_zero(cfg); 2],
        finger_target: open_or_zero(cfg),
        flange_force: None,
    };
    if let Some(mb) = world.multibody_joints.get_multibody_mut(multibody) {
        mb.set_self_contacts_enabled(false);
    }
    sim.set_configuration(world, q0, cfg);
    Ok(sim)
}

fn open_or_zero(cfg: &SimConfig) -> f64 {
    if cfg.gripper.enabled {
        cfg.gripper.stroke / 2.0
    } else {
        0.0
    }
}

impl ArmSim {
    /// Looks the arm's multibody up again (indices can move while other multibodies are built).
    pub fn refresh_multibody(&mut self, world: &PhysicsWorld) -> Result<(), SimError> {
        let l = world
            .multibody_joints
            .rigid_body_link(self.links[0])
            .ok_or(SimError::Physics("arm link is not in a multibody"))?;
        self.multibody = l.multibody;
        Ok(())
    }

    /// Teleports the arm to `q` at rest (fingers open), and makes the controller hold it.
    pub fn set_configuration(&mut self, world: &mut PhysicsWorld, q: &JointVec, cfg: &SimConfig) {
        let open = open_or_zero(cfg);
        let Some(mb) = world.multibody_joints.get_multibody_mut(self.multibody) else {
            return;
        };
        // Make the root fixed so the dof layout is final, then read it.
        mb.forward_kinematics(&world.bodies, true);
        for i in 0..DOF {
            if let Some(l) = mb.link(self.link_ids[i]) {
                self.dof[i] = l.assembly_id();
            }
        }
        if self.fingers.is_some() {
            for k in 0..2 {
                if let Some(l) = mb.link(self.finger_ids[k]) {
                    self.finger_dof[k] = l.assembly_id();
                }
            }
        }
        let mut disp = vec![0.0f32; mb.ndofs()];
        for i in 0..DOF {
            if let Some(l) = mb.link(self.link_ids[i]) {
                disp[self.dof[i]] = (q[i] - l.joint().coords()[3] as f64) as f32;
            }
        }
        if self.fingers.is_some() {
            for k in 0..2 {
                if let Some(l) = mb.link(self.finger_ids[k]) {
                    disp[self.finger_dof[k]] = (open - l.joint().coords()[0] as f64) as f32;
                }
            }
        }
        mb.apply_displacements(&disp);
        mb.generalized_velocity_mut().fill(0.0);
        mb.forward_kinematics(&world.bodies, true);
        mb.update_rigid_bodies(&mut world.bodies, false);
        for i in 0..DOF {
            if let Some(l) = mb.link(self.link_ids[i]) {
                self.q[i] = l.joint().coords()[3] as f64;
            }
        }
        for h in self.links.iter().chain(self.fingers.iter().flatten()) {
            if let Some(rb) = world.bodies.get_mut(*h) {
                rb.set_linvel(RVec::ZERO, true);
                rb.set_angvel(RVec::ZERO, true);
            }
        }
        self.dq = JointVec::zeros();
        self.finger_pos = [open; 2];
        self.finger_target = open;
        let gripper = self.servo.gripper;
        self.servo = Servo::holding(self.q);
        self.servo.gripper = gripper;
    }

    /// The model's gravity torque at `q` (what holding the arm still takes).
    pub fn gravity_torque(&mut self, q: &JointVec) -> JointVec {
        *unibidex_model::gravity_torque(&self.model, &mut self.data, q)
    }

    /// Reads joint positions and velocities from the multibody.
    pub fn read_joints(&mut self, world: &PhysicsWorld) {
        let Some(mb) = world.multibody_joints.get_multibody(self.multibody) else {
            return;
        };
        let v = mb.generalized_velocity();
        for i in 0..DOF {
            if let Some(l) = mb.link(self.link_ids[i]) {
                self.q[i] = l.joint().coords()[3] as f64;
            }
            self.dq[i] = v.get(self.dof[i]).copied().unwrap_or(0.0) as f64;
        }
        if self.fingers.is_some() {
            for k in 0..2 {
                if let Some(l) = mb.link(self.finger_ids[k]) {
                    self.finger_pos[k] = l.joint().coords()[0] as f64;
                }
            }
        }
    }
}
