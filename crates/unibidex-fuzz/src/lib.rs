//! The bodies of the fuzz targets: one function per decoder that a device, a network peer or a
//! file can reach. Each takes arbitrary bytes and must return without panicking, hanging or
//! allocating without bound, whatever the bytes.
//!
//! The libFuzzer harness in `fuzz/` (outside the workspace, run by `scripts/fuzz.sh`) calls
//! these functions, and `tests/corpus.rs` feeds every file of the kept corpus
//! (`fuzz/corpus/<target>/`) through the same functions in an ordinary `cargo test`, so CI
//! replays the corpus without libFuzzer.

#![warn(missing_docs)]

use std::path::Path;
use unibidex_core::{Nanos, Sample};
use unibidex_hal::InputDevice;

/// A fuzz target: its name (the corpus directory under `fuzz/corpus/`) and its body.
#[derive(Debug, Clone, Copy)]
pub struct Target {
    /// Name of the target and of its corpus directory.
    pub name: &'static str,
    /// The body.
    pub run: fn(&[u8]),
}

/// Every target, in the order `scripts/fuzz.sh` runs them.
pub const TARGETS: &[Target] = &[
    Target {
        name: "webxr_frame",
        run: webxr_frame,
    },
    Target {
        name: "webxr_control",
        run: webxr_control,
    },
    Target {
        name: "xarm",
        run: xarm,
    },
    Target {
        name: "dynamixel",
        run: dynamixel,
    },
    Target {
        name: "urdf",
        run: urdf,
    },
    Target {
        name: "config",
        run: config,
    },
    Target {
        name: "replay",
        run: replay,
    },
    Target {
        name: "pedal",
        run: pedal,
    },
    Target {
        name: "mcap",
        run: mcap,
    },
    Target {
        name: "jpeg",
        run: jpeg,
    },
];

/// WebSocket binary messages (pose frames), as one page connection streams them: the input is
/// cut into messages at pose-frame length (the last one shorter), each decoded and, when valid,
/// mapped onto the connection's sample with the default controls.
pub fn webxr_frame(data: &[u8]) {
    use unibidex_webxr::controls::{Controls, Mapper};
    use unibidex_webxr::protocol::{FRAME_LEN, decode_frame};
    let _ = decode_frame(data);
    let mut mapper = Mapper::new(Controls::default());
    let mut sample = Sample::default();
    for msg in data.chunks(FRAME_LEN) {
        if let Ok(f) = decode_frame(msg) {
            mapper.apply(&f, &mut sample);
            for arm in unibidex_core::Arm::BOTH {
                let a = sample.arms.get(arm);
                assert!(
                    !a.tracked || a.pose.translation.vector.iter().all(|v| v.is_finite()),
                    "a tracked pose with a non-finite position"
                );
                assert!((0.0..=1.0).contains(&a.gripper), "gripper outside 0..1");
            }
        }
    }
}

/// WebSocket text messages (control messages from the page): each line of the input is one
/// message, decoded as the server does, and clock probes are fed to the clock estimate.
pub fn webxr_control(data: &[u8]) {
    use unibidex_webxr::protocol::{PageMsg, decode_text};
    use unibidex_webxr::stats::ClockSync;
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = decode_text(text);
    let mut clock = ClockSync::default();
    for line in text.lines() {
        if let Ok(PageMsg::Pong { s, c }) = decode_text(line) {
            let _ = clock.record(s, c, s.saturating_add(1_000_000));
            let _ = clock.to_server_ns(c);
        }
    }
}

/// xArm controller bytes: command-socket replies (and requests, as the emulator reads them) and
/// report frames of every report port, framed as the driver frames its streams.
pub fn xarm(data: &[u8]) {
    use unibidex_xarm::codec::message::{Command, VersionInfo, decode_err_warn, decode_version};
    use unibidex_xarm::codec::message::{decode_f32s, decode_u8};
    use unibidex_xarm::codec::{
        ReportKind, decode_report, decode_request, decode_response, frame_len, gripper,
        report_frame_len,
    };
    // The command socket, as the client and the emulator split it.
    let mut rest = data;
    while let Ok(Some(len)) = frame_len(rest) {
        let frame = &rest[..len];
        if let Ok(r) = decode_request(frame) {
            let _ = Command::decode(r.reg, r.params);
        }
        if let Ok(r) = decode_response(frame) {
            let _ = r.check(1, 2, r.reg);
            let _ = decode_f32s::<7>(r.data);
            let _ = decode_f32s::<6>(r.data);
            let _ = decode_err_warn(r.data);
            let _ = decode_u8(r.data);
            let _ = gripper::decode_read_i32(r.data);
            if let Ok(s) = decode_version(r.data) {
                let _ = VersionInfo::parse(s);
            }
        }
        rest = &rest[len..];
    }
    // The report sockets: one kind per input, by its first byte.
    if let Some((&k, stream)) = data.split_first() {
        let kind = ReportKind::ALL[usize::from(k) % ReportKind::ALL.len()];
        let _ = decode_report(kind, stream);
        let mut rest = stream;
        while let Some(len) = report_frame_len(rest) {
            if len != kind.size() || rest.len() < len {
                break;
            }
            let _ = decode_report(kind, &rest[..len]);
            rest = &rest[len..];
        }
    }
}

/// Dynamixel bytes from the bus: packets found by the scanner, decoded as status packets and as
/// Fast Sync Read replies.
pub fn dynamixel(data: &[u8]) {
    use unibidex_dynamixel::packet::{self, Scan};
    let mut scratch = Vec::new();
    let _ = packet::decode(data, &mut scratch);
    let _ = packet::decode_status(data, &mut scratch);
    let mut rest = data;
    loop {
        match packet::scan(rest) {
            Scan::Incomplete => break,
            Scan::Skip(n) => {
                assert!(
                    n > 0 && n <= rest.len(),
                    "scanner skipped {n} of {}",
                    rest.len()
                );
                rest = &rest[n..];
            }
            Scan::Packet { len, .. } => {
                assert!(
                    len > 0 && len <= rest.len(),
                    "packet of {len} in {}",
                    rest.len()
                );
                let p = &rest[..len];
                let _ = packet::decode(p, &mut scratch);
                let _ = packet::decode_status(p, &mut scratch);
                for k in 0..8 {
                    let _ = packet::fast_sync_entry(p, 4, k);
                    let _ = packet::fast_sync_entry(p, 2, k);
                }
                rest = &rest[len..];
            }
        }
    }
}

/// URDF text (`--urdf FILE`): parsed, and a model that parses is written back and read again.
pub fn urdf(data: &[u8]) {
    use unibidex_model::Model;
    let Ok(xml) = std::str::from_utf8(data) else {
        return;
    };
    if let Ok(m) = Model::from_urdf_str(xml, None) {
        let _ = Model::from_urdf_str(&m.to_urdf(), None);
    }
}

/// The TOML config file (`--config FILE`), table by table into the library types that read it
/// (`[pipeline]` with its validation, `[cell]`, `[vr]`, `[pedal]`, `[[cameras]]` resolved), and
/// the whole text as a Q_ref file.
pub fn config(data: &[u8]) {
    use unibidex_pipeline::{CellGeometry, PipelineConfig, QRefSet};
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let _ = QRefSet::from_toml(text);
    let Ok(doc) = text.parse::<toml::Table>() else {
        return;
    };
    if let Some(Ok(p)) = doc
        .get("pipeline")
        .map(|v| v.clone().try_into::<PipelineConfig>())
    {
        let _ = p.validate();
    }
    if let Some(Ok(c)) = doc
        .get("cell")
        .map(|v| v.clone().try_into::<CellGeometry>())
    {
        let _ = c.bases();
    }
    if let Some(v) = doc.get("vr") {
        let _ = v.clone().try_into::<unibidex_webxr::VrConfig>();
    }
    if let Some(Ok(p)) = doc
        .get("pedal")
        .map(|v| v.clone().try_into::<unibidex_record::PedalConfig>())
    {
        let _ = p.keys().describe();
    }
    if let Some(Ok(c)) = doc.get("cameras").map(|v| {
        v.clone()
            .try_into::<Vec<unibidex_camera::config::CameraToml>>()
    }) {
        let _ = unibidex_camera::config::resolve_all(&c);
    }
}

/// Replay input lines (`--input replay:FILE`): read, then played to the end.
pub fn replay(data: &[u8]) {
    use unibidex_runtime::replay::ReplayInput;
    let Ok(mut r) = ReplayInput::from_reader(data) else {
        return;
    };
    let _ = r.duration();
    play(&mut r);
}

/// Polls `input` over its whole length (bounded: a few thousand polls).
fn play(input: &mut impl InputDevice) {
    let mut out = Sample::default();
    let _ = input.poll(Nanos(0), &mut out);
    let mut now = 0u64;
    for _ in 0..4096 {
        if input.poll(Nanos(now), &mut out) == unibidex_hal::Poll::Ended {
            return;
        }
        now = now.saturating_mul(2).saturating_add(1_000_000);
    }
}

/// Foot-pedal bytes (`--pedal PATH`): `struct input_event` records in reads of varying size (the
/// first byte picks the read size), through the parser and the press filter.
pub fn pedal(data: &[u8]) {
    use unibidex_record::pedal::{EventParser, KeyCode, KeyMap, PressFilter};
    let Some((&step, stream)) = data.split_first() else {
        return;
    };
    if let Ok(s) = std::str::from_utf8(stream) {
        let _ = KeyCode::parse(s);
    }
    let mut parser = EventParser::new();
    let mut filter = PressFilter::new(KeyMap::default(), 250);
    for read in stream.chunks(usize::from(step).max(1)) {
        let mut events = Vec::new();
        parser.feed(read, |e| events.push(e), |_| {});
        for e in &events {
            let _ = filter.on_event(e);
        }
        assert!(parser.pending() < unibidex_record::pedal::EVENT_SIZE);
    }
}

/// A raw log (MCAP) as `replay`, `dataset export` and `dataset repair` read it: its session
/// record (provenance: controller, modality, version) found by the metadata scan, every message
/// decoded and converted, and the samples replayed as an input device.
pub fn mcap(data: &[u8]) {
    use unibidex_record::McapInput;
    let _ = unibidex_record::provenance::read_session(data);
    use unibidex_record::rawlog::{LogEvent, read_log_bytes};
    let mut samples = Vec::new();
    let mut record = unibidex_core::CycleRecord::default();
    let report = read_log_bytes(data, Path::new("fuzz.mcap"), |ev| match ev {
        LogEvent::Sample(s) => samples.push(s.to_sample()),
        LogEvent::Follower(f) => {
            let _ = (f.left.to_state(), f.right.to_state());
        }
        LogEvent::Command(c) => {
            let _ = (c.left.to_command(), c.right.to_command());
        }
        LogEvent::Haptic(h) => {
            let _ = (h.left.to_cue(), h.right.to_cue());
        }
        LogEvent::Cycle(c) => c.apply(&mut record),
        LogEvent::Episode(_) | LogEvent::Limiter(_) => {}
        LogEvent::Image(i) => {
            let _ = (i.stamp_ns(), i.jpeg());
        }
        // What `unibidex view LOG` rebuilds from them.
        LogEvent::SceneModel(m) => {
            let _ = m.to_model();
        }
        LogEvent::ScenePoses(p) => {
            let _ = p.to_state();
        }
    });
    if let Ok(report) = report {
        let mut input = McapInput::from_samples(samples, None, report);
        play(&mut input);
    }
}

/// Camera JPEG (V4L2 MJPEG frames and the raw log's images) decoded to RGB.
pub fn jpeg(data: &[u8]) {
    if let Ok((rgb, w, h)) = unibidex_camera::jpeg::decode_to_rgb(data) {
        assert_eq!(rgb.len(), w as usize * h as usize * 3);
    }
}
