//! The last-line limiter's interventions reach the raw log: the recorder's observer reads them
//! from the followers every tick and writes `/follower/limiter` on each tick one happened.

use unibidex_core::{ArmLimits, Bimanual, CommandMode, FollowerState, JointCommand, JointVec};
use unibidex_hal::{BimanualFollower, CommandLimiter, DeviceError, FollowerLimits};
use unibidex_record::rawlog::{LogEvent, read_log};
use unibidex_record::synth::record;
use unibidex_record::{RecordObserver, Recorder, RecorderConfig};
use unibidex_runtime::CycleObserver;

/// Followers that take anything.
struct Null;

impl BimanualFollower for Null {
    fn read(&mut self, out: &mut Bimanual<FollowerState>) -> Result<(), DeviceError> {
        *out = Bimanual::default();
        Ok(())
    }
    fn command(&mut self, _cmd: &Bimanual<JointCommand>) -> Result<(), DeviceError> {
        Ok(())
    }
    fn hold(&mut self) {}
}

fn limits() -> FollowerLimits {
    let arm = ArmLimits {
        lower: JointVec::from_element(-3.0),
        upper: JointVec::from_element(3.0),
        velocity: JointVec::from_element(3.0),
        acceleration: JointVec::from_element(20.0),
        effort: JointVec::from_element(50.0),
    };
    FollowerLimits::new(Bimanual::splat(arm), 0.004)
}

#[test]
fn every_intervention_is_in_the_raw_log_with_its_tick() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path().join("ds"));
    cfg.queue_capacity = 1 << 12;
    let rec = Recorder::start(cfg).unwrap();
    let log = rec.raw_log_path().unwrap().to_path_buf();
    let mut obs = RecordObserver::new(&rec, &[], "task");
    let mut f = CommandLimiter::new(Null, limits());
    let mut state = Bimanual::default();
    let bad_ticks = [3u64, 7, 8];
    for tick in 0..12 {
        f.read(&mut state).unwrap();
        let mut cmd = Bimanual::splat(JointCommand::hold());
        if bad_ticks.contains(&tick) {
            // A non-finite velocity on the left arm: replaced by a hold.
            let mut c = JointCommand {
                mode: CommandMode::JointVelocity,
                ..JointCommand::hold()
            };
            c.velocity[0] = f64::NAN;
            cmd.left = c;
        }
        f.command(&cmd).unwrap();
        obs.on_cycle_with(&record(tick), &f);
    }
    obs.finish().unwrap();
    drop(obs);
    rec.finish().unwrap();
    let mut seen = Vec::new();
    read_log(&log, |ev| {
        if let LogEvent::Limiter(l) = ev {
            seen.push((l.tick, l.left.non_finite, l.left.held, l.right.held));
        }
    })
    .unwrap();
    assert_eq!(seen, vec![(3, 1, 1, 0), (7, 2, 2, 0), (8, 3, 3, 0)]);
}
