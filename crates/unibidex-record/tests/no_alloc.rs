//! The control thread's side of the recorder never allocates.

use unibidex_record::synth::record;
use unibidex_record::{CycleSink, EpisodeCmd, Recorder, RecorderConfig};

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

#[test]
fn push_and_episode_commands_do_not_allocate() {
    let dir = tempfile::tempdir().unwrap();
    let mut cfg = RecorderConfig::new(dir.path());
    cfg.queue_capacity = 64;
    let rec = Recorder::start(cfg).unwrap();
    let task = rec.intern_task("pick");
    let mut sink = rec.sink();
    let records: Vec<_> = (0..5000).map(record).collect();
    let mut scene = Box::new(unibidex_core::SceneState {
        len: 23,
        ..unibidex_core::SceneState::default()
    });
    let ((), n) = unibidex_testalloc::count(|| {
        sink.episode(EpisodeCmd::Start(task));
        for (i, r) in records.iter().enumerate() {
            sink.push(r);
            if i % 8 == 0 {
                // The cell's poses for the raw log, as the record observer hands them over.
                scene.tick = r.tick;
                sink.push_scene(&scene);
            }
            if i % 1000 == 999 {
                sink.episode(EpisodeCmd::Stop);
                sink.episode(EpisodeCmd::Start(task));
            }
        }
        sink.episode(EpisodeCmd::Discard);
    });
    assert_eq!(n, 0, "{n} allocations on the control thread");
    drop(sink);
    let st = rec.finish().unwrap();
    // With a 64-slot queue and no pacing some records are dropped and counted, never blocked on.
    assert_eq!(st.pushed + st.dropped, 5000);
}

#[test]
fn taking_pedal_actions_on_the_control_thread_does_not_allocate() {
    use unibidex_record::episode::ButtonControl;
    use unibidex_record::pedal::InputEvent;
    use unibidex_record::pedal::event::KEY_PRESS;
    use unibidex_record::{PedalConfig, PedalInput};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("events");
    let bytes: Vec<u8> = (0..20)
        .flat_map(|i| InputEvent::key(i * 1_000_000, 48, KEY_PRESS).encode())
        .collect();
    std::fs::write(&path, bytes).unwrap();
    let pedal = PedalInput::start(&path, &PedalConfig::default()).unwrap();
    while !pedal.status().ended {
        std::thread::sleep(std::time::Duration::from_millis(1));
    }
    let mut control = ButtonControl::default();
    let mut cmds = 0;
    let ((), n) = unibidex_testalloc::count(|| {
        for _ in 0..100 {
            while let Some(a) = pedal.try_action() {
                cmds += usize::from(control.apply(a).is_some());
            }
        }
    });
    assert_eq!(n, 0, "{n} allocations on the control thread");
    assert_eq!(cmds, 20);
}
