//! The built-in scripted operator: a sequence of named bimanual motions, as VR controller poses or
//! as leader-arm joint angles, with clutch re-grips, at a device's own sample rate.
//!
//! VR motions are keyframes of each hand's offset (position and rotation, robot-aligned axes) from
//! where the hand was at the start; they are converted into the WebXR device frame using the
//! pipeline's configured device-to-robot rotation, so the whole input path is exercised. LF motions
//! are keyframes of leader joint configurations; the leader pose is the FK of the leader's joints.
//! Between keyframes the operator moves with minimum-jerk profiles.

use nalgebra::{Translation3, UnitQuaternion, Vector3};
use rand::SeedableRng;
use rand_distr::{Distribution, Normal};
use unibidex_core::setting::{Range, check};
use unibidex_core::{
    Arm, ArmSample, Bimanual, InvalidSetting, JointVec, Modality, Nanos, Pose, Sample,
};
use unibidex_hal::{InputDevice, Poll};
use unibidex_model::{Data, Model, forward_kinematics};

/// One hand's keyframe for VR motions.
#[derive(Debug, Clone, Copy)]
struct HandKey {
    offset: Vector3<f64>,
    rot: Vector3<f64>,
    gripper: f64,
    engaged: bool,
}

/// One keyframe of a motion: reached `dur` seconds after the previous one.
#[derive(Debug, Clone, Copy)]
enum Key {
    Vr {
        dur: f64,
        hands: Bimanual<HandKey>,
    },
    Lf {
        dur: f64,
        q: Bimanual<JointVec>,
        gripper: f64,
    },
}

impl Key {
    fn dur(&self) -> f64 {
        match self {
            Key::Vr { dur, .. } | Key::Lf { dur, .. } => *dur,
        }
    }
}

/// A named motion.
#[derive(Debug, Clone)]
struct Motion {
    name: &'static str,
    keys: Vec<Key>,
}

pub(crate) fn min_jerk(s: f64) -> f64 {
    let s = s.clamp(0.0, 1.0);
    s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)
}

fn hk(offset: [f64; 3], rot: [f64; 3], gripper: f64, engaged: bool) -> HandKey {
    HandKey {
        offset: Vector3::from(offset),
        rot: Vector3::from(rot),
        gripper,
        engaged,
    }
}

fn vr(dur: f64, l: HandKey, r: HandKey) -> Key {
    Key::Vr {
        dur,
        hands: Bimanual::new(l, r),
    }
}

fn vr_motions() -> Vec<Motion> {
    let rest = hk([0.0; 3], [0.0; 3], 0.0, true);
    let mirror = |h: HandKey| HandKey {
        offset: Vector3::new(h.offset.x, -h.offset.y, h.offset.z),
        rot: Vector3::new(-h.rot.x, h.rot.y, -h.rot.z),
        ..h
    };
    let both = |dur: f64, h: HandKey| vr(dur, h, mirror(h));
    vec![
        Motion {
            name: "reach-and-lift",
            keys: vec![
                both(0.5, rest),
                both(1.2, hk([0.12, 0.0, -0.12], [0.0; 3], 0.0, true)),
                both(0.4, hk([0.12, 0.0, -0.12], [0.0; 3], 1.0, true)),
                both(1.2, hk([0.10, 0.0, 0.06], [0.0; 3], 1.0, true)),
                both(1.2, hk([0.0; 3], [0.0; 3], 0.0, true)),
            ],
        },
        Motion {
            name: "handover",
            keys: vec![
                both(0.3, rest),
                both(1.5, hk([0.06, -0.13, 0.06], [0.5, 0.0, 0.0], 0.0, true)),
                both(0.6, hk([0.06, -0.13, 0.06], [0.5, 0.0, 0.0], 1.0, true)),
                both(1.5, hk([0.0; 3], [0.0; 3], 0.0, true)),
            ],
        },
        Motion {
            name: "circles",
            keys: {
                let mut k = vec![both(0.3, rest)];
                for i in 1..=16 {
                    let a = i as f64 * std::f64::consts::PI / 4.0;
                    k.push(both(
                        0.25,
                        hk(
                            [0.0, 0.06 * a.sin(), 0.06 * (1.0 - a.cos())],
                            [0.0; 3],
                            0.0,
                            true,
                        ),
                    ));
                }
                k
            },
        },
        Motion {
            name: "wrist-roll",
            keys: vec![
                both(0.3, rest),
                both(1.0, hk([0.0; 3], [0.0, 0.0, 0.8], 0.0, true)),
                both(1.5, hk([0.0; 3], [0.0, 0.0, -0.8], 0.0, true)),
                both(1.0, hk([0.0; 3], [0.0, 0.4, 0.0], 0.0, true)),
                both(1.0, rest),
            ],
        },
        Motion {
            name: "regrip-reach",
            keys: vec![
                both(0.3, rest),
                both(1.2, hk([0.15, 0.0, 0.0], [0.0; 3], 0.0, true)),
                // Release the clutch, bring the hand back (the arm stays), engage again.
                both(0.2, hk([0.15, 0.0, 0.0], [0.0; 3], 0.0, false)),
                both(0.8, hk([0.0, 0.0, 0.0], [0.0; 3], 0.0, false)),
                both(0.2, hk([0.0, 0.0, 0.0], [0.0; 3], 0.0, true)),
                both(1.2, hk([0.12, 0.0, -0.05], [0.0; 3], 0.0, true)),
                both(0.2, hk([0.12, 0.0, -0.05], [0.0; 3], 0.0, false)),
                both(1.0, hk([0.27, 0.0, -0.05], [0.0; 3], 0.0, false)),
                both(0.2, hk([0.27, 0.0, -0.05], [0.0; 3], 0.0, true)),
                both(1.5, hk([0.0, 0.0, 0.0], [0.0; 3], 0.0, true)),
            ],
        },
        Motion {
            name: "high-reach",
            keys: vec![
                both(0.3, rest),
                both(1.6, hk([0.08, 0.0, 0.28], [0.0, -0.5, 0.0], 0.0, true)),
                both(0.5, hk([0.08, 0.0, 0.28], [0.0, -0.5, 0.0], 1.0, true)),
                both(1.6, hk([0.0; 3], [0.0; 3], 0.0, true)),
            ],
        },
    ]
}

fn lf_motions(qref: &[(String, Bimanual<JointVec>)], ready: &Bimanual<JointVec>) -> Vec<Motion> {
    // A person holds the leader in human-preferred, not robot-optimal, configurations: offsets on
    // the redundant joints.
    let human = JointVec::from([0.05, 0.0, 0.25, 0.0, -0.2, 0.0, 0.15]);
    let mirror = |q: JointVec| JointVec::from_fn(|i, _| if i % 2 == 0 { -q[i] } else { q[i] });
    let pick = |name: &str| qref.iter().find(|(n, _)| n == name).map(|(_, q)| *q);
    let names: [(&'static str, &str); 5] = [
        ("reach-into-bag", "reach-into-bag"),
        ("far-reach", "table-far"),
        ("fold-together", "fold-together"),
        ("handover", "handover"),
        ("wide-low", "wide-low"),
    ];
    let mut out = vec![];
    for (motion, pose) in names {
        let Some(goal) = pick(pose) else { continue };
        let goal = Bimanual::new(goal.left + human, goal.right + mirror(human));
        out.push(Motion {
            name: motion,
            keys: vec![
                Key::Lf {
                    dur: 0.3,
                    q: *ready,
                    gripper: 0.0,
                },
                Key::Lf {
                    dur: 2.0,
                    q: goal,
                    gripper: 0.0,
                },
                Key::Lf {
                    dur: 0.5,
                    q: goal,
                    gripper: 1.0,
                },
                Key::Lf {
                    dur: 2.0,
                    q: *ready,
                    gripper: 0.0,
                },
            ],
        });
    }
    out
}

/// A scripted device's sample clock: samples fall on its own grid of `1 / rate_hz` s.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct SampleGrid {
    next: f64,
}

impl SampleGrid {
    /// The time of the newest grid sample at or before `t` when it is one not yet given, else
    /// `None` (the device has nothing new).
    pub(crate) fn due(&mut self, t: f64, rate_hz: f64) -> Option<f64> {
        if t + 1e-12 < self.next {
            return None;
        }
        let period = 1.0 / rate_hz;
        let ts = (t / period).floor() * period;
        self.next = ts + period;
        Some(ts)
    }
}

/// Where the scripted operator holds the controllers at the start (WebXR local-floor: y up, −z
/// forward).
pub(crate) fn start_hands() -> Bimanual<Pose> {
    let hold = UnitQuaternion::from_euler_angles(-0.6, 0.0, 0.0);
    Bimanual::new(
        Pose::from_parts(Translation3::new(-0.22, 1.05, -0.35), hold),
        Pose::from_parts(Translation3::new(0.22, 1.05, -0.35), hold),
    )
}

/// Settings of the scripted operator.
#[derive(Debug, Clone)]
pub struct ScriptedConfig {
    /// VR poses or leader joints.
    pub modality: Modality,
    /// Device sample rate, Hz (a Quest streams at 72–120 Hz, a leader arm at hundreds).
    /// Valid: [`RATE_HZ_RANGE`], `[1, 10000]` Hz.
    pub rate_hz: f64,
    /// Device-to-robot rotation the pipeline applies (VR), so the script can speak robot axes.
    pub device_to_robot: UnitQuaternion<f64>,
    /// Standard deviation of tracking noise added to VR positions, m. Valid: [`NOISE_M_RANGE`],
    /// `[0, 0.1]` m.
    pub noise_m: f64,
    /// Random seed of the noise.
    pub seed: u64,
    /// Play the motions this many times.
    pub repeats: u32,
}

/// Valid range of a scripted device's sample rate ([`ScriptedConfig::rate_hz`]), Hz.
pub const RATE_HZ_RANGE: Range = Range::closed(1.0, 10_000.0).unit("Hz");

/// Valid range of the VR tracking noise ([`ScriptedConfig::noise_m`]), m.
pub const NOISE_M_RANGE: Range = Range::closed(0.0, 0.1).unit("m");

impl ScriptedConfig {
    /// Checks the settings against their stated ranges ([`RATE_HZ_RANGE`], [`NOISE_M_RANGE`]).
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        check("rate_hz", self.rate_hz, RATE_HZ_RANGE)?;
        check("noise_m", self.noise_m, NOISE_M_RANGE)
    }
}

/// The scripted operator (an [`InputDevice`]).
pub struct ScriptedOperator {
    cfg: ScriptedConfig,
    motions: Vec<Motion>,
    /// Start time of each motion, s, and the total length.
    starts: Vec<f64>,
    total: f64,
    model: Model,
    data: Data<7>,
    hands0: Bimanual<Pose>,
    grid: SampleGrid,
    seq: u64,
    rng: rand_chacha::ChaCha8Rng,
    last: Sample,
}

impl ScriptedOperator {
    /// An operator for the given settings. `qref` gives named configuration pairs (the LF script
    /// visits some of them) and `ready` the leader's start configuration.
    pub fn new(
        cfg: ScriptedConfig,
        model: Model,
        qref: &[(String, Bimanual<JointVec>)],
        ready: Bimanual<JointVec>,
    ) -> Result<Self, unibidex_model::ModelError> {
        let motions = match cfg.modality {
            Modality::Vr => vr_motions(),
            Modality::Lf => lf_motions(qref, &ready),
        };
        Self::with_motions(cfg, model, motions)
    }

    fn with_motions(
        cfg: ScriptedConfig,
        model: Model,
        motions: Vec<Motion>,
    ) -> Result<Self, unibidex_model::ModelError> {
        let mut starts = vec![];
        let mut t = 0.0;
        for _ in 0..cfg.repeats.max(1) {
            for m in &motions {
                starts.push(t);
                t += m.keys.iter().map(Key::dur).sum::<f64>();
            }
        }
        let data = Data::<7>::new(&model)?;
        let hands0 = start_hands();
        Ok(Self {
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(cfg.seed),
            cfg,
            motions,
            starts,
            total: t,
            model,
            data,
            hands0,
            grid: SampleGrid::default(),
            seq: 0,
            last: Sample::default(),
        })
    }

    /// Length of the whole script, s.
    pub fn duration(&self) -> f64 {
        self.total
    }

    /// The motion playing at time `t` (index and name), `None` after the end.
    pub fn motion_at(&self, t: f64) -> Option<(usize, &'static str)> {
        if t >= self.total || t < 0.0 {
            return None;
        }
        let i = self.starts.iter().rposition(|&s| s <= t)?;
        Some((i, self.motions[i % self.motions.len()].name))
    }

    /// Every motion played: `(start s, end s, name)`, in order.
    pub fn schedule(&self) -> Vec<(f64, f64, &'static str)> {
        (0..self.starts.len())
            .map(|i| {
                let end = self.starts.get(i + 1).copied().unwrap_or(self.total);
                (
                    self.starts[i],
                    end,
                    self.motions[i % self.motions.len()].name,
                )
            })
            .collect()
    }

    /// Number of motions played (episodes, when recording).
    pub fn motion_count(&self) -> usize {
        self.starts.len()
    }

    fn sample_at(&mut self, t: f64) -> Sample {
        let mut s = Sample {
            stamp: Nanos::from_secs_f64(t),
            seq: self.seq,
            ..Sample::default()
        };
        let Some((i, _)) = self.motion_at(t) else {
            return s;
        };
        let m = &self.motions[i % self.motions.len()];
        let mut tk = t - self.starts[i];
        let mut prev = m.keys[0];
        let mut cur = m.keys[0];
        let mut frac = 1.0;
        for k in &m.keys {
            cur = *k;
            if tk <= k.dur() {
                frac = if k.dur() > 0.0 { tk / k.dur() } else { 1.0 };
                break;
            }
            tk -= k.dur();
            prev = *k;
        }
        let a = min_jerk(frac);
        match (prev, cur) {
            (Key::Vr { hands: hp, .. }, Key::Vr { hands: hc, .. }) => {
                let r = self.cfg.device_to_robot;
                let noise = Normal::new(0.0, self.cfg.noise_m.max(0.0)).ok();
                for arm in Arm::BOTH {
                    let (p, c) = (hp[arm], hc[arm]);
                    let off = p.offset + (c.offset - p.offset) * a;
                    let rot = UnitQuaternion::from_scaled_axis(p.rot + (c.rot - p.rot) * a);
                    let h0 = self.hands0[arm];
                    let mut n = Vector3::zeros();
                    if let Some(d) = noise {
                        n = Vector3::new(
                            d.sample(&mut self.rng),
                            d.sample(&mut self.rng),
                            d.sample(&mut self.rng),
                        );
                    }
                    let pos = h0.translation.vector + r.inverse() * off + n;
                    let ori = r.inverse() * rot * r * h0.rotation;
                    s.arms[arm] = ArmSample {
                        pose: Pose::from_parts(Translation3::from(pos), ori),
                        joints: None,
                        gripper: p.gripper + (c.gripper - p.gripper) * a,
                        engaged: if frac >= 1.0 {
                            c.engaged
                        } else {
                            p.engaged && c.engaged
                        },
                        tracked: true,
                    };
                }
            }
            (
                Key::Lf {
                    q: qp, gripper: gp, ..
                },
                Key::Lf {
                    q: qc, gripper: gc, ..
                },
            ) => {
                for arm in Arm::BOTH {
                    let q = qp[arm] + (qc[arm] - qp[arm]) * a;
                    forward_kinematics(&self.model, &mut self.data, &q);
                    s.arms[arm] = ArmSample {
                        pose: self.data.tip,
                        joints: Some(q),
                        gripper: gp + (gc - gp) * a,
                        engaged: true,
                        tracked: true,
                    };
                }
            }
            _ => {}
        }
        s
    }
}

impl InputDevice for ScriptedOperator {
    fn modality(&self) -> Modality {
        self.cfg.modality
    }

    fn poll(&mut self, now: Nanos, out: &mut Sample) -> Poll {
        let t = now.as_secs_f64();
        if t >= self.total {
            *out = self.last;
            return Poll::Ended;
        }
        // The newest device sample at or before `now`, on the device's own clock grid.
        let Some(ts) = self.grid.due(t, self.cfg.rate_hz) else {
            *out = self.last;
            return Poll::Stale;
        };
        self.seq += 1;
        self.last = self.sample_at(ts);
        *out = self.last;
        Poll::Fresh
    }
}
