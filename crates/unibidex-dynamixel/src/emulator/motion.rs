//! Human-like leader motion for the emulator: scripted, held, replayed from a file, or driven live
//! by another thread.

use std::f64::consts::PI;

/// Joint angles (robot convention, rad) of the 7 joints plus the gripper value 0..1.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ArmFrame {
    /// Joint angles, rad.
    pub q: [f64; 7],
    /// Joint velocities, rad/s.
    pub dq: [f64; 7],
    /// Gripper, 0 = open, 1 = closed.
    pub gripper: f64,
}

/// A leader arm's frame published live from another thread ([`Motion::Live`]); cloning shares
/// it. Publishing and reading never block.
#[derive(Debug, Clone, Default)]
pub struct LiveArm(std::sync::Arc<unibidex_core::slot::SeqSlot<15>>);

impl LiveArm {
    /// A feed holding the default frame (all joints at zero, gripper open) until the first
    /// publication.
    pub fn new() -> Self {
        Self::default()
    }

    /// Publishes the hand's frame. Only one thread may publish on a feed.
    pub fn publish(&self, f: &ArmFrame) {
        let mut w = [0u64; 15];
        for j in 0..7 {
            w[j] = f.q[j].to_bits();
            w[7 + j] = f.dq[j].to_bits();
        }
        w[14] = f.gripper.to_bits();
        self.0.write(&w);
    }

    /// The newest frame (the default one if the writer kept racing the reader).
    pub fn latest(&self) -> ArmFrame {
        let Some((w, _)) = self.0.read() else {
            return ArmFrame::default();
        };
        let mut f = ArmFrame::default();
        for j in 0..7 {
            f.q[j] = f64::from_bits(w[j]);
            f.dq[j] = f64::from_bits(w[7 + j]);
        }
        f.gripper = f64::from_bits(w[14]).clamp(0.0, 1.0);
        f
    }
}

/// Two feeds are equal when they are the same feed.
impl PartialEq for LiveArm {
    fn eq(&self, other: &Self) -> bool {
        std::sync::Arc::ptr_eq(&self.0, &other.0)
    }
}

/// How the emulated operator moves the leader arm.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// A smooth, seeded, human-like motion: slow multi-frequency sweeps around a working pose
    /// with periodic grasps.
    Script {
        /// Seed of the phases and frequencies.
        seed: u64,
    },
    /// The arm held still.
    Hold {
        /// Joint angles, rad.
        q: [f64; 7],
        /// Gripper 0..1.
        gripper: f64,
    },
    /// Frames replayed from a file, linearly interpolated, looping.
    Replay {
        /// `(t, q[7], gripper)` rows, `t` increasing.
        frames: Vec<(f64, [f64; 7], f64)>,
    },
    /// Joint angles published live by another thread ([`LiveArm`]): an emulated operator that
    /// reacts to the session, such as one who presses by the force it feels.
    Live {
        /// Where the operator's hand is.
        feed: LiveArm,
    },
    /// The operator lets go where the arm is: on a GELLO bus the arm then moves under its own
    /// gravity and the servos' torque ([`super::gravity`]); [`Motion::sample`] gives the working
    /// pose at rest.
    Released {
        /// Gripper 0..1 (the trigger stays where it was let go).
        gripper: f64,
    },
}

/// The working pose the scripted motion moves around (xArm-7 convention, rad).
pub const WORK_POSE: [f64; 7] = [0.0, 0.2, 0.0, 1.0, 0.0, 0.8, 0.0];

fn splitmix(state: &mut u64) -> f64 {
    *state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
    let mut z = *state;
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^= z >> 31;
    (z >> 11) as f64 / (1u64 << 53) as f64
}

impl Motion {
    /// The arm's state at `t` seconds.
    pub fn sample(&self, t: f64) -> ArmFrame {
        let t = if t.is_finite() { t.max(0.0) } else { 0.0 };
        match self {
            Motion::Released { gripper } => ArmFrame {
                q: WORK_POSE,
                dq: [0.0; 7],
                gripper: gripper.clamp(0.0, 1.0),
            },
            Motion::Live { feed } => feed.latest(),
            Motion::Hold { q, gripper } => ArmFrame {
                q: *q,
                dq: [0.0; 7],
                gripper: gripper.clamp(0.0, 1.0),
            },
            Motion::Script { seed } => {
                let mut s = *seed;
                let mut f = ArmFrame::default();
                for j in 0..7 {
                    let amp = 0.15 + 0.35 * splitmix(&mut s);
                    let f1 = 0.08 + 0.25 * splitmix(&mut s);
                    let f2 = f1 * (1.9 + 0.8 * splitmix(&mut s));
                    let p1 = 2.0 * PI * splitmix(&mut s);
                    let p2 = 2.0 * PI * splitmix(&mut s);
                    // Ease in over the first 2 s so the motion starts at the working pose.
                    let ease = (t / 2.0).min(1.0);
                    let dease = if t < 2.0 { 0.5 } else { 0.0 };
                    let w1 = 2.0 * PI * f1;
                    let w2 = 2.0 * PI * f2;
                    let y = amp * ((w1 * t + p1).sin() - p1.sin())
                        + 0.3 * amp * ((w2 * t + p2).sin() - p2.sin());
                    let dy = amp * w1 * (w1 * t + p1).cos() + 0.3 * amp * w2 * (w2 * t + p2).cos();
                    f.q[j] = WORK_POSE[j] + ease * y;
                    f.dq[j] = ease * dy + dease * y;
                }
                // Grasp every ~6 s: a smooth close, hold, open.
                let period = 5.0 + 2.0 * splitmix(&mut s);
                let phase = (t % period) / period;
                f.gripper = if phase < 0.5 {
                    0.0
                } else {
                    0.5 - 0.5 * (2.0 * PI * (phase - 0.5) * 2.0).cos()
                };
                f
            }
            Motion::Replay { frames } => {
                let (Some(first), Some(last)) = (frames.first(), frames.last()) else {
                    return ArmFrame::default();
                };
                let span = last.0 - first.0;
                let tt = if span > 0.0 {
                    first.0 + (t % span)
                } else {
                    first.0
                };
                let i = frames.partition_point(|f| f.0 <= tt);
                let (a, b) = match (i.checked_sub(1).and_then(|k| frames.get(k)), frames.get(i)) {
                    (Some(a), Some(b)) => (a, b),
                    (Some(a), None) => (a, a),
                    (None, Some(b)) => (b, b),
                    (None, None) => return ArmFrame::default(),
                };
                let dt = b.0 - a.0;
                let w = if dt > 0.0 {
                    ((tt - a.0) / dt).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                let mut f = ArmFrame::default();
                for j in 0..7 {
                    f.q[j] = a.1[j] + w * (b.1[j] - a.1[j]);
                    f.dq[j] = if dt > 0.0 {
                        (b.1[j] - a.1[j]) / dt
                    } else {
                        0.0
                    };
                }
                f.gripper = (a.2 + w * (b.2 - a.2)).clamp(0.0, 1.0);
                f
            }
        }
    }

    /// Parses a replay file: one row per line, `t q1 … q7 gripper` (radians, gripper 0..1),
    /// separated by commas or whitespace; `#` starts a comment; a non-numeric first line is a
    /// header.
    pub fn parse_replay(text: &str) -> Result<Motion, String> {
        let mut frames: Vec<(f64, [f64; 7], f64)> = Vec::new();
        for (n, line) in text.lines().enumerate() {
            let line = line.split('#').next().unwrap_or("").trim();
            if line.is_empty() {
                continue;
            }
            let vals: Result<Vec<f64>, _> = line
                .split(|c: char| c == ',' || c.is_whitespace())
                .filter(|s| !s.is_empty())
                .map(str::parse::<f64>)
                .collect();
            let vals = match vals {
                Ok(v) => v,
                Err(_) if frames.is_empty() && n == 0 => continue,
                Err(e) => return Err(format!("line {}: {e}", n + 1)),
            };
            if vals.len() != 9 || vals.iter().any(|v| !v.is_finite()) {
                return Err(format!(
                    "line {}: expected 9 finite numbers (t, q1..q7, gripper), got {}",
                    n + 1,
                    vals.len()
                ));
            }
            if let Some(prev) = frames.last()
                && vals[0] <= prev.0
            {
                return Err(format!("line {}: time must increase", n + 1));
            }
            let mut q = [0.0; 7];
            q.copy_from_slice(&vals[1..8]);
            frames.push((vals[0], q, vals[8]));
        }
        if frames.is_empty() {
            return Err("replay file has no rows".into());
        }
        Ok(Motion::Replay { frames })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn script_is_smooth_and_velocity_matches_derivative() {
        let m = Motion::Script { seed: 7 };
        let h = 1e-5;
        for &t in &[2.5, 5.0, 11.3] {
            let a = m.sample(t);
            let b = m.sample(t + h);
            for j in 0..7 {
                let num = (b.q[j] - a.q[j]) / h;
                assert!((num - a.dq[j]).abs() < 1e-3, "joint {j} at {t}");
                assert!((a.q[j] - WORK_POSE[j]).abs() < 1.0);
            }
            assert!((0.0..=1.0).contains(&a.gripper));
        }
        assert_eq!(m.sample(0.0).q, WORK_POSE);
    }

    #[test]
    fn replay_interpolates() {
        let m = Motion::parse_replay(
            "t,q1,q2,q3,q4,q5,q6,q7,g\n0 0 0 0 0 0 0 0 0\n1 1 1 1 1 1 1 1 1\n2 0 0 0 0 0 0 0 0\n",
        )
        .expect("parses");
        let f = m.sample(0.5);
        assert!((f.q[0] - 0.5).abs() < 1e-12 && (f.gripper - 0.5).abs() < 1e-12);
        assert!(Motion::parse_replay("0 1 2").is_err());
    }
}
