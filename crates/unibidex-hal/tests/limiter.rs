//! The last-line limiter under a deliberately broken control law: nothing past a limit reaches the
//! follower, every refusal is counted, and a sound law passes untouched.

use unibidex_core::{Arm, ArmLimits, Bimanual, CommandMode, FollowerState, JointCommand, JointVec};
use unibidex_hal::{BimanualFollower, CommandLimiter, DeviceError, FollowerLimits, Intervention};

const DT: f64 = 0.004;

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

fn limits() -> FollowerLimits {
    let arm = ArmLimits {
        lower: JointVec::from([-6.0, -2.0, -6.0, -0.1, -6.0, -1.6, -6.0]),
        upper: JointVec::from([6.0, 2.0, 6.0, 3.9, 6.0, 3.1, 6.0]),
        velocity: JointVec::repeat(3.0),
        acceleration: JointVec::repeat(10.0),
        effort: JointVec::repeat(50.0),
    };
    FollowerLimits::new(Bimanual::splat(arm), DT)
}

/// A follower that integrates velocity commands and keeps every command it receives.
#[derive(Default)]
struct Recording {
    q: Bimanual<JointVec>,
    received: Vec<Bimanual<JointCommand>>,
}

impl BimanualFollower for Recording {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        for arm in Arm::BOTH {
            out[arm].q = self.q[arm];
            out[arm].online = true;
        }
        Ok(())
    }

    fn command(&mut self, cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        for arm in Arm::BOTH {
            match cmd[arm].mode {
                CommandMode::JointVelocity => self.q[arm] += cmd[arm].velocity * DT,
                CommandMode::ServoJoint => self.q[arm] = cmd[arm].position,
                CommandMode::Hold => {}
            }
        }
        self.received.push(*cmd);
        Ok(())
    }

    fn hold(&mut self) {}
}

fn rng(seed: u64) -> impl FnMut() -> f64 {
    let mut s = seed;
    move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn home() -> JointVec {
    JointVec::from([0.0, -0.2, 0.0, 0.8, 0.0, 1.0, 0.0])
}

/// A sound law: a smooth, slow joint velocity toward a moving goal, acceleration-limited.
fn sound(k: usize, q: &JointVec, v_prev: &JointVec) -> JointCommand {
    let t = k as f64 * DT;
    let goal = home() + JointVec::repeat(0.3 * (0.5 * t).sin());
    let want = (goal - q) * 2.0;
    let v = v_prev + (want - v_prev).map(|d| d.clamp(-10.0 * DT, 10.0 * DT));
    JointCommand {
        mode: CommandMode::JointVelocity,
        velocity: v,
        position: q + v * DT,
        gripper: 0.5,
    }
}

/// A broken law: mostly the sound one, but now and then a NaN, a huge velocity, a jump in
/// velocity, a target past a joint limit, a servo target far away.
fn broken(k: usize, q: &JointVec, v_prev: &JointVec, r: &mut impl FnMut() -> f64) -> JointCommand {
    let mut c = sound(k, q, v_prev);
    let j = (r() * 7.0) as usize % 7;
    match (r() * 12.0) as u32 {
        0 => c.velocity[j] = f64::NAN,
        1 => c.position[j] = f64::INFINITY,
        2 => c.gripper = f64::NAN,
        3 => c.velocity[j] = 1e3 * (r() - 0.5),
        4 => c.velocity[j] += 2.0,
        5 => c.position[j] = 10.0,
        6 => {
            c.mode = CommandMode::ServoJoint;
            c.position[j] += 1.0;
        }
        7 => {
            c.mode = CommandMode::ServoJoint;
            c.position = JointVec::repeat(-7.0);
        }
        8 => c = JointCommand::hold(),
        _ => {}
    }
    c
}

/// Checks everything the follower received against the limits, independently of the limiter's
/// own code: every motion command is finite, within the joint ranges and the velocity limits,
/// within the acceleration limit of the command before it (or slowing down toward a stop), and
/// within the largest step of the last motion command's position (or of the position measured
/// before it, after a hold).
fn assert_within_limits(received: &[Bimanual<JointCommand>], measured: &[Bimanual<JointVec>]) {
    let l = limits();
    for arm in Arm::BOTH {
        let lim = &l.arms[arm];
        let mut v_prev = JointVec::zeros();
        let mut reference: Option<JointVec> = None;
        for (k, cmd) in received.iter().enumerate() {
            let c = &cmd[arm];
            if c.mode == CommandMode::Hold {
                v_prev = JointVec::zeros();
                reference = None;
                continue;
            }
            let r = reference.unwrap_or(measured[k][arm]);
            assert!(c.gripper.is_finite(), "tick {k} {arm:?}: {c:?}");
            for i in 0..7 {
                let (p, v) = (c.position[i], c.velocity[i]);
                assert!(p.is_finite() && v.is_finite(), "tick {k} {arm:?}: {c:?}");
                assert!(p >= lim.lower[i] && p <= lim.upper[i], "tick {k}: {c:?}");
                assert!(v.abs() <= lim.velocity[i] * l.tolerance, "tick {k}: {c:?}");
                let slowing = (v_prev[i] >= 0.0 && v >= 0.0 && v <= v_prev[i])
                    || (v_prev[i] <= 0.0 && v <= 0.0 && v >= v_prev[i]);
                assert!(
                    slowing || (v - v_prev[i]).abs() <= lim.acceleration[i] * DT * l.tolerance,
                    "tick {k}: {c:?} after {v_prev:?}"
                );
                assert!(
                    (p - r[i]).abs() <= l.max_step_rad,
                    "tick {k}: {c:?} from {r:?}"
                );
            }
            v_prev = c.velocity;
            reference = Some(c.position);
        }
    }
}

#[test]
fn a_broken_law_never_gets_past_a_limit() {
    let mut r = rng(11);
    let mut f = CommandLimiter::new(
        Recording {
            q: Bimanual::splat(home()),
            ..Recording::default()
        },
        limits(),
    );
    let counts = f.counts();
    let mut state = Bimanual::<FollowerState>::default();
    let mut v_law = Bimanual::splat(JointVec::zeros());
    let mut measured = Vec::new();
    let ticks = 20_000;
    for k in 0..ticks {
        f.read(&mut state).expect("read");
        measured.push(state.map(|s| s.q));
        let cmd = Bimanual::from_fn(|arm| broken(k, &state[arm].q, &v_law[arm], &mut r));
        for arm in Arm::BOTH {
            // The law believes its own command went out (as a real law would).
            v_law[arm] = if cmd[arm].velocity.iter().all(|v| v.is_finite()) {
                cmd[arm].velocity.map(|v| v.clamp(-2.9, 2.9))
            } else {
                JointVec::zeros()
            };
        }
        f.command(&cmd).expect("command");
    }
    assert_within_limits(&f.inner().received, &measured);
    let rep = counts.report();
    assert_eq!(rep.checked, ticks as u64);
    for arm in Arm::BOTH {
        let a = &rep.arms[arm];
        for why in Intervention::ALL {
            assert!(
                a.get(why) > 0,
                "{arm:?}: no {} interventions: {a:?}",
                why.name()
            );
        }
        let held = f
            .inner()
            .received
            .iter()
            .filter(|c| c[arm].mode == CommandMode::Hold);
        // Holds that reached the follower: the law's own plus the limiter's.
        assert!(held.count() as u64 >= a.held);
        assert!(a.held > 0);
    }
}

#[test]
fn a_sound_law_passes_untouched() {
    let mut f = CommandLimiter::new(
        Recording {
            q: Bimanual::splat(home()),
            ..Recording::default()
        },
        limits(),
    );
    let counts = f.counts();
    let mut state = Bimanual::<FollowerState>::default();
    let mut sent = Vec::new();
    let mut v = Bimanual::splat(JointVec::zeros());
    for k in 0..5_000 {
        f.read(&mut state).expect("read");
        let cmd = Bimanual::from_fn(|arm| sound(k, &state[arm].q, &v[arm]));
        v = cmd.map(|c| c.velocity);
        f.command(&cmd).expect("command");
        sent.push(cmd);
    }
    assert_eq!(f.inner().received, sent);
    let rep = counts.report();
    assert_eq!(rep.checked, 5_000);
    assert_eq!(rep.held(), 0, "{rep:?}");
}

#[test]
fn a_refused_command_becomes_a_hold_at_the_last_good_one() {
    let mut f = CommandLimiter::new(
        Recording {
            q: Bimanual::splat(home()),
            ..Recording::default()
        },
        limits(),
    );
    let counts = f.counts();
    let mut state = Bimanual::<FollowerState>::default();
    f.read(&mut state).expect("read");
    let good = sound(0, &home(), &JointVec::zeros());
    f.command(&Bimanual::splat(good)).expect("command");
    let mut bad = good;
    bad.velocity[3] = f64::NAN;
    f.command(&Bimanual::new(bad, good)).expect("command");
    let last = f.inner().received.last().copied().expect("sent");
    assert_eq!(last.left.mode, CommandMode::Hold);
    assert_eq!(last.left.position, good.position);
    assert_eq!(last.left.gripper, good.gripper);
    assert_eq!(last.left.velocity, JointVec::zeros());
    assert_eq!(last.right, good);
    let rep = counts.report();
    assert_eq!(rep.arms.left.non_finite, 1);
    assert_eq!(rep.arms.left.held, 1);
    assert_eq!(rep.arms.right.held, 0);
    // A target past the upper limit of joint 2 (and so a huge step): both reasons count.
    let mut past = good;
    past.mode = CommandMode::ServoJoint;
    past.position[1] = 2.5;
    f.command(&Bimanual::new(good, past)).expect("command");
    let rep = counts.report();
    assert_eq!(rep.arms.right.position, 1);
    assert_eq!(rep.arms.right.step, 1);
    assert_eq!(rep.arms.right.held, 1);
    assert_eq!(
        f.inner().received.last().expect("sent").right.mode,
        CommandMode::Hold
    );
}

#[test]
fn checking_and_holding_do_not_allocate() {
    let mut f = CommandLimiter::new(
        Recording {
            q: Bimanual::splat(home()),
            received: Vec::with_capacity(4_000),
        },
        limits(),
    );
    let counts = f.counts();
    let mut state = Bimanual::<FollowerState>::default();
    let mut r = rng(5);
    let mut v = Bimanual::splat(JointVec::zeros());
    // Warm-up: the first intervention's log line.
    f.read(&mut state).expect("read");
    f.command(&Bimanual::splat(JointCommand {
        velocity: JointVec::repeat(f64::NAN),
        ..sound(0, &home(), &JointVec::zeros())
    }))
    .expect("command");
    let ((), n) = unibidex_testalloc::count(|| {
        for k in 0..3_000 {
            f.read(&mut state).expect("read");
            let cmd = Bimanual::from_fn(|arm| broken(k, &state[arm].q, &v[arm], &mut r));
            v = cmd.map(|c| {
                c.velocity.map(|x| {
                    if x.is_finite() {
                        x.clamp(-2.9, 2.9)
                    } else {
                        0.0
                    }
                })
            });
            f.command(&cmd).expect("command");
            std::hint::black_box(counts.report());
        }
    });
    assert_eq!(n, 0, "{n} allocations");
    assert!(counts.report().held() > 0);
}
