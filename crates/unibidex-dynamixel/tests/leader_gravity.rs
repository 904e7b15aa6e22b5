//! Leader torque rendering on emulated GELLO buses whose arms have the leader model's gravity:
//! a released leader sags without compensation and holds with it; the bus receives gravity
//! compensation alone in free motion and the contact torque on top of it.

use std::f64::consts::FRAC_PI_2;
use std::time::{Duration, Instant};
use unibidex_core::{Arm, Bimanual, HapticCue, JointVec};
use unibidex_dynamixel::compensation::{Compensator, LeaderCompensation, gello_xarm7_model};
use unibidex_dynamixel::control_table::XL330_M288;
use unibidex_dynamixel::emulator::{
    ArmBuild, BusEmulator, EmulatedTransport, EmulatorHandle, Motion,
};
use unibidex_dynamixel::leader::calibrate_emulated;
use unibidex_dynamixel::{Bus, HapticMode, LeaderInput, LeaderOptions};
use unibidex_hal::HapticOutput;

/// The pose the tests hold and release: upper arm forward, elbow bent, so gravity pulls on
/// joints 2, 4 and 6.
const POSE: [f64; 7] = [0.3, 0.5, 0.0, 1.2, 0.0, 0.8, 0.0];

/// Two emulated leaders; `exact`: assembled without errors, so the calibration is exact (the
/// default build's assembly errors of up to 2° stay in the mapped joints, as on a real GELLO).
fn leaders(exact: bool) -> (LeaderInput, Bimanual<EmulatorHandle>) {
    let mut handles = Vec::new();
    let mut buses = Vec::new();
    for k in 0..2u64 {
        let mut build = ArmBuild::gello_xarm7(40 + k);
        if exact {
            for m in &mut build.mountings {
                m.offset = (m.offset / FRAC_PI_2).round() * FRAC_PI_2;
            }
        }
        let emu = BusEmulator::gello(
            &build,
            4_000_000,
            0,
            Motion::Hold {
                q: POSE,
                gripper: 0.0,
            },
        );
        let t = EmulatedTransport::new(emu, true, &format!("emulated-{k}"));
        let h = t.handle();
        let mut bus = Bus::new(t);
        let cal = calibrate_emulated(&mut bus, &h).expect("calibrates");
        h.set_motion(Motion::Hold {
            q: POSE,
            gripper: 0.0,
        });
        handles.push(h);
        buses.push((bus, cal));
    }
    let (r, l) = (buses.pop().expect("two"), buses.pop().expect("two"));
    let (hr, hl) = (handles.pop().expect("two"), handles.pop().expect("two"));
    let li = LeaderInput::from_buses(
        Bimanual::new(l, r),
        LeaderOptions {
            min_period: Some(Duration::from_millis(1)),
            ..LeaderOptions::default()
        },
    )
    .expect("starts");
    (li, Bimanual::new(hl, hr))
}

fn wait(d: Duration) {
    std::thread::sleep(d);
}

/// The newest reading of an arm (joints as the reader thread mapped them).
fn q_of(li: &LeaderInput, arm: Arm) -> [f64; 7] {
    li.shared(arm).reading().0.q
}

fn max_diff(a: &[f64; 7], b: &[f64; 7]) -> f64 {
    (0..7).map(|j| (a[j] - b[j]).abs()).fold(0.0, f64::max)
}

fn gravity_on() -> LeaderCompensation {
    LeaderCompensation {
        gravity: true,
        ..LeaderCompensation::default()
    }
}

/// Releases both arms for `d`; returns each arm's largest joint drift, rad.
fn release(li: &LeaderInput, h: &Bimanual<EmulatorHandle>, d: Duration) -> Bimanual<f64> {
    let q0 = Bimanual::new(q_of(li, Arm::Left), q_of(li, Arm::Right));
    for arm in Arm::BOTH {
        h[arm].set_motion(Motion::Released { gripper: 0.0 });
    }
    wait(d);
    let drift = Bimanual::new(
        max_diff(&q0.left, &q_of(li, Arm::Left)),
        max_diff(&q0.right, &q_of(li, Arm::Right)),
    );
    for arm in Arm::BOTH {
        h[arm].set_motion(Motion::Hold {
            q: POSE,
            gripper: 0.0,
        });
    }
    wait(Duration::from_millis(50));
    drift
}

#[test]
fn released_leader_sags_without_compensation_and_holds_with_it() {
    let (mut li, h) = leaders(true);
    let mut hap = li.haptics(HapticMode::Current);
    // Torque on in current mode, nothing to render: the servos give no torque.
    hap.render(&Bimanual::<HapticCue>::default());
    wait(Duration::from_millis(100));
    let sag = release(&li, &h, Duration::from_millis(1000));
    eprintln!("without compensation: drift in 1 s {sag:?} rad");
    for arm in Arm::BOTH {
        assert!(sag[arm] > 0.3, "{arm:?} sagged only {} rad", sag[arm]);
    }
    for arm in Arm::BOTH {
        li.set_compensation(arm, &gravity_on()).expect("valid");
    }
    hap.render(&Bimanual::<HapticCue>::default());
    wait(Duration::from_millis(100));
    let held = release(&li, &h, Duration::from_millis(2000));
    eprintln!("with compensation: drift in 2 s {held:?} rad");
    for arm in Arm::BOTH {
        assert!(held[arm] < 0.02, "{arm:?} drifted {} rad", held[arm]);
    }
    hap.silence();
}

#[test]
fn the_bus_gets_gravity_compensation_alone_in_free_motion_and_contact_on_top() {
    let (mut li, h) = leaders(false);
    for arm in Arm::BOTH {
        li.set_compensation(arm, &gravity_on()).expect("valid");
    }
    let mut hap = li.haptics(HapticMode::Current);
    let mut cue = Bimanual::<HapticCue>::default();
    hap.render(&cue);
    wait(Duration::from_millis(100));
    // Held still: what the servos hold (Present Current echoes Goal Current in current mode) is
    // the leader model's gravity at the joints read, and nothing else.
    let model = gello_xarm7_model().expect("model");
    let expect = |arm: Arm, q: &[f64; 7], contact: &[f64; 7]| {
        let s = li.shared(arm);
        let mut c = Compensator::new(
            &gravity_on(),
            model.clone(),
            XL330_M288,
            s.signs,
            s.current_limit,
        )
        .expect("valid");
        c.currents(q, &[0.0; 7], contact).currents
    };
    for arm in Arm::BOTH {
        let (r, _) = li.shared(arm).reading();
        let want = expect(arm, &r.q, &[0.0; 7]);
        assert_eq!(&r.current[..], &want[..7], "{arm:?}");
        assert!(want[..7].iter().any(|c| c.abs() > 20), "{want:?}");
    }
    // Free motion (the operator moves the arm, the follower touches nothing: the cue is zero):
    // the rendered torque is the gravity compensation and the light damping, never a contact
    // torque.
    for arm in Arm::BOTH {
        h[arm].set_motion(Motion::Script { seed: 3 });
    }
    let t0 = Instant::now();
    let mut checked = 0;
    while t0.elapsed() < Duration::from_millis(1500) {
        for arm in Arm::BOTH {
            let r = li.shared(arm).rendered().expect("rendered");
            for j in 0..7 {
                assert_eq!(r.contact[j], 0.0);
                // The damping, 0.01 N·m·s/rad, at the scripted operator's joint speeds (below
                // 3 rad/s).
                assert!(
                    (r.total[j] - r.gravity[j]).abs() <= 0.03,
                    "{arm:?} joint {j}: {} vs gravity {}",
                    r.total[j],
                    r.gravity[j]
                );
            }
            checked += 1;
        }
        wait(Duration::from_millis(5));
    }
    assert!(checked > 100);
    // A contact torque on top, held still again: gravity plus the contact torque.
    for arm in Arm::BOTH {
        h[arm].set_motion(Motion::Hold {
            q: POSE,
            gripper: 0.0,
        });
    }
    let contact = [0.0, -0.08, 0.0, 0.05, 0.0, 0.0, 0.0];
    cue.left.leader_torque = JointVec::from_column_slice(&contact);
    cue.right.leader_torque = JointVec::from_column_slice(&contact);
    hap.render(&cue);
    wait(Duration::from_millis(100));
    for arm in Arm::BOTH {
        let (r, _) = li.shared(arm).reading();
        let want = expect(arm, &r.q, &contact);
        assert_eq!(&r.current[..], &want[..7], "{arm:?}");
        let grav = expect(arm, &r.q, &[0.0; 7]);
        assert!(
            (want[1] - grav[1]).abs() > 100,
            "the contact shows: {want:?} vs {grav:?}"
        );
    }
    hap.silence();
}
