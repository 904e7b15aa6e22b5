//! Costs on the paths that run per pose frame (server side) and per control tick.

use std::hint::black_box;
use unibidex_core::{Bimanual, HapticCue, Nanos, Pose, Sample};
use unibidex_hal::{HapticOutput, InputDevice};
use unibidex_webxr::controls::{Controls, Mapper};
use unibidex_webxr::protocol::{HandFrame, PoseFrame, decode_frame, encode_frame};
use unibidex_webxr::{Transport, VrConfig, VrServer};

fn main() {
    divan::main();
}

fn frame(seq: u32) -> PoseFrame {
    let hand = HandFrame {
        present: true,
        emulated: false,
        pose: Some(Pose::translation(0.1, 1.0, -0.3)),
        buttons: 0b10,
        trigger: 0.3,
        squeeze: 1.0,
        stick: [0.0; 2],
    };
    PoseFrame {
        seq,
        t_ms: 100.0,
        desktop: false,
        hands: Bimanual::new(hand, hand),
    }
}

/// Decoding one 112-byte pose frame.
#[divan::bench]
fn decode(b: divan::Bencher) {
    let bytes = encode_frame(&frame(1));
    b.bench(|| decode_frame(black_box(&bytes)));
}

/// Mapping a decoded frame onto a sample (clutch, gripper, button edges).
#[divan::bench]
fn map_to_sample(b: divan::Bencher) {
    let f = frame(1);
    let mut m = Mapper::new(Controls::default());
    let mut s = Sample::default();
    b.bench_local(|| m.apply(black_box(&f), &mut s));
}

/// One control-tick `poll` + `render` against a running server.
#[divan::bench]
fn poll_and_render(b: divan::Bencher) {
    let cfg = VrConfig {
        transport: Transport::Http,
        port: 0,
        control_port: None,
        ..VrConfig::default()
    };
    let Ok((server, mut input, mut haptics)) = VrServer::start(&cfg) else {
        return;
    };
    let mut s = Sample::default();
    let cue = Bimanual::<HapticCue>::default();
    b.bench_local(|| {
        let p = input.poll(Nanos(0), &mut s);
        haptics.render(&cue);
        p
    });
    server.shutdown();
}
