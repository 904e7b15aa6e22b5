//! The control-path calls (`VrInput::poll`, `VrHaptics::render`) allocate nothing, while the
//! server thread is receiving pose frames and publishing samples.

use std::time::Duration;
use unibidex_core::{Bimanual, HapticCue, Nanos, Sample};
use unibidex_hal::{HapticOutput, InputDevice, Poll};
use unibidex_webxr::protocol::{HandFrame, PoseFrame, encode_frame};
use unibidex_webxr::{Transport, VrConfig, VrServer};

#[global_allocator]
static ALLOC: unibidex_testalloc::Counting = unibidex_testalloc::Counting;

#[test]
fn poll_and_render_do_not_allocate() {
    use futures_util::{SinkExt, StreamExt};
    let cfg = VrConfig {
        transport: Transport::Http,
        port: 0,
        control_port: None,
        token: Some("alloctest1234".into()),
        ..VrConfig::default()
    };
    let (server, mut input, mut haptics) = VrServer::start(&cfg).expect("start");
    let addr = server.local_addr();
    // A client thread streams frames at ~500 Hz and drains the server's messages.
    let client = std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("rt");
        rt.block_on(async {
            let (ws, _) =
                tokio_tungstenite::connect_async(format!("ws://{addr}/ws?token=alloctest1234"))
                    .await
                    .expect("ws");
            let (mut tx, mut rx) = ws.split();
            tokio::spawn(async move { while rx.next().await.is_some() {} });
            for seq in 1..=1500u32 {
                let hand = HandFrame {
                    present: true,
                    emulated: false,
                    pose: Some(unibidex_core::Pose::translation(
                        0.001 * seq as f64,
                        1.0,
                        -0.3,
                    )),
                    squeeze: 1.0,
                    ..HandFrame::default()
                };
                let f = PoseFrame {
                    seq,
                    t_ms: seq as f64 * 2.0,
                    desktop: false,
                    hands: Bimanual::new(hand, hand),
                };
                let m = tokio_tungstenite::tungstenite::Message::binary(encode_frame(&f).to_vec());
                if tx.send(m).await.is_err() {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(2)).await;
            }
        });
    });
    let mut s = Sample::default();
    let mut cue = Bimanual::<HapticCue>::default();
    // Warm up (first use of the arc-swap slot on this thread registers it).
    let t0 = std::time::Instant::now();
    while input.poll(Nanos(0), &mut s) != Poll::Fresh && t0.elapsed() < Duration::from_secs(3) {
        std::thread::sleep(Duration::from_millis(1));
    }
    haptics.render(&cue);
    let before = unibidex_testalloc::this_thread();
    let mut fresh = 0;
    // At least 1000 ticks, and on until enough samples came (the rate-limited haptics make a
    // tick cheap, so 1000 of them can pass before a loaded machine delivers 50 frames).
    let t1 = std::time::Instant::now();
    let mut k = 0u64;
    while k < 1000 || (fresh <= 50 && t1.elapsed() < Duration::from_secs(5)) {
        if input.poll(Nanos(k), &mut s) == Poll::Fresh {
            fresh += 1;
        }
        cue.right.vibration = (k % 10) as f64 / 10.0;
        cue.right.vibration_s = 0.1;
        haptics.render(&cue);
        std::thread::sleep(Duration::from_micros(500));
        k += 1;
    }
    let during = unibidex_testalloc::this_thread() - before;
    assert_eq!(during, 0, "allocations on the control path");
    assert!(
        fresh > 50,
        "samples kept arriving during the measurement ({fresh})"
    );
    client.join().expect("client");
    server.shutdown();
}
