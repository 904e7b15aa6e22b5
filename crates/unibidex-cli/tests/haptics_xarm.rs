//! `unibidex haptics identify --xarm` against two xArm emulators: the sweep runs through the
//! driver and the last-line limiter, and the fit recovers the emulated arms' viscous joint
//! damping (the only friction the emulator puts into its reported torques); without
//! `--confirm-motion` nothing moves.

use std::net::{IpAddr, Ipv4Addr};
use std::process::{Command, Stdio};
use unibidex_xarm::codec::ReportKind;
use unibidex_xarm::emulator::sim_arm::SimArmConfig;
use unibidex_xarm::emulator::{self, EmulatorConfig, EmulatorHandle};

/// Two emulators on two loopback addresses with the same ports (the command takes one port pair
/// for both arms, as on a real cell).
fn emulators() -> (EmulatorHandle, EmulatorHandle) {
    let left = emulator::start(EmulatorConfig::ephemeral(IpAddr::V4(Ipv4Addr::new(
        127, 0, 0, 31,
    ))))
    .expect("left emulator");
    let a = left.addrs();
    let real = a.report(ReportKind::Real).expect("real report port").port();
    let mut cfg = EmulatorConfig::ephemeral(IpAddr::V4(Ipv4Addr::new(127, 0, 0, 32)));
    cfg.command_port = a.command.port();
    cfg.report_ports = vec![(ReportKind::Real, real)];
    let right = emulator::start(cfg).expect("right emulator");
    (left, right)
}

fn identify(emu: &EmulatorHandle, out: &std::path::Path, extra: &[&str]) -> std::process::Output {
    let a = emu.addrs();
    Command::new(env!("CARGO_BIN_EXE_unibidex"))
        .args([
            "haptics",
            "identify",
            "--xarm",
            "127.0.0.31,127.0.0.32",
            "--json",
        ])
        .args(["--port", &a.command.port().to_string()])
        .args([
            "--report-port",
            &a.report(ReportKind::Real)
                .expect("report")
                .port()
                .to_string(),
        ])
        .arg("--out")
        .arg(out)
        .args(extra)
        .env("UNIBIDEX_NO_RT", "1")
        .stdin(Stdio::null())
        .output()
        .expect("runs")
}

#[test]
fn identify_on_two_xarms_recovers_their_joint_damping() {
    let (left, _right) = emulators();
    let dir = std::env::temp_dir().join(format!("unibidex-hid-xarm-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let out = dir.join("id.toml");

    // Refused before anything moves.
    let q0 = left.snapshot().q;
    let r = identify(&left, &out, &["--duration", "6"]);
    assert_eq!(r.status.code(), Some(1));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        err.contains("--confirm-motion") && err.lines().count() == 1,
        "{err}"
    );
    assert_eq!(left.snapshot().q, q0, "nothing moved");
    assert!(!out.exists());

    let r = identify(&left, &out, &["--duration", "6", "--confirm-motion"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(
        !err.contains("replaced by a hold"),
        "the sweep stays within the limiter's bounds: {err}"
    );
    let text = String::from_utf8_lossy(&r.stdout);
    let v: serde_json::Value = serde_json::from_str(text.lines().last().unwrap()).unwrap();
    let damping = SimArmConfig::default().damping;
    for name in ["xarm/127.0.0.31", "xarm/127.0.0.32"] {
        let e = &v[name];
        let viscous: Vec<f64> = e["friction_viscous_nm_s"]
            .as_array()
            .unwrap_or_else(|| panic!("{name}: {e}"))
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        for (j, (&got, &want)) in viscous.iter().zip(damping.iter()).enumerate() {
            assert!(
                (got - want).abs() <= 0.15 * want,
                "{name} joint {}: viscous {got:.3} against the emulator's {want}",
                j + 1
            );
        }
        assert_eq!(e["source"], format!("xArm at {}", &name[5..]));
    }
    let saved = std::fs::read_to_string(&out).unwrap();
    assert!(saved.contains("xarm/127.0.0.31") && saved.contains("xarm/127.0.0.32"));
    let _ = std::fs::remove_dir_all(&dir);
}
