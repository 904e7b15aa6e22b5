//! Garbled traffic in both directions: the emulator survives garbage, the client reports typed
//! errors for truncated, mismatched and garbled replies.

use proptest::prelude::*;
use std::io::{Read, Write};
use std::net::{IpAddr, Ipv4Addr, TcpListener, TcpStream};
use std::time::Duration;
use unibidex_xarm::XarmError;
use unibidex_xarm::codec::{CodecError, Command};
use unibidex_xarm::driver::XarmClient;
use unibidex_xarm::emulator::{self, EmulatorConfig};

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn emulator_survives_garbage_then_answers(garbage in proptest::collection::vec(any::<u8>(), 0..300)) {
        let e = emulator::start(EmulatorConfig::ephemeral(IpAddr::V4(Ipv4Addr::LOCALHOST))).unwrap();
        {
            let mut s = TcpStream::connect(e.addrs().command).unwrap();
            let _ = s.write_all(&garbage);
        }
        let mut c = XarmClient::connect(e.addrs().command, Duration::from_secs(1)).unwrap();
        prop_assert!(c.version().unwrap().starts_with("7,7,"));
    }
}

/// A one-shot fake controller: reads one request and answers with `reply(tid)`.
fn fake(reply: impl Fn(u16) -> Vec<u8> + Send + 'static) -> std::net::SocketAddr {
    let l = TcpListener::bind("127.0.0.1:0").unwrap();
    let addr = l.local_addr().unwrap();
    std::thread::spawn(move || {
        if let Ok((mut s, _)) = l.accept() {
            let mut buf = [0u8; 64];
            if s.read(&mut buf).is_ok() {
                let tid = u16::from_be_bytes([buf[0], buf[1]]);
                let _ = s.write_all(&reply(tid));
                std::thread::sleep(Duration::from_millis(300));
            }
        }
    });
    addr
}

fn ask(addr: std::net::SocketAddr) -> Result<Vec<u8>, XarmError> {
    let mut c = XarmClient::connect(addr, Duration::from_millis(200))?;
    let r = c.request(&Command::GetServoAngle { num: None })?;
    Ok(r.data.to_vec())
}

#[test]
fn truncated_reply_times_out_with_a_typed_error() {
    // LEN says 30 bytes follow, only 4 arrive.
    let addr = fake(|tid| {
        let mut v = tid.to_be_bytes().to_vec();
        v.extend_from_slice(&[0, 2, 0, 30, 0x2a, 0, 1, 2]);
        v
    });
    assert!(matches!(
        ask(addr),
        Err(XarmError::Timeout { reg: 0x2a, .. })
    ));
}

#[test]
fn wrong_protocol_and_register_are_reported() {
    let addr = fake(|tid| {
        let mut v = tid.to_be_bytes().to_vec();
        v.extend_from_slice(&[0, 5, 0, 2, 0x2a, 0]);
        v
    });
    assert!(matches!(
        ask(addr),
        Err(XarmError::Codec(CodecError::ProtMismatch {
            expected: 2,
            got: 5
        }))
    ));
    let addr = fake(|tid| {
        let mut v = tid.to_be_bytes().to_vec();
        v.extend_from_slice(&[0, 2, 0, 2, 0x0d, 0]);
        v
    });
    assert!(matches!(
        ask(addr),
        Err(XarmError::Codec(CodecError::RegMismatch { .. }))
    ));
    // A LEN of 1 cannot hold the status byte.
    let addr = fake(|tid| {
        let mut v = tid.to_be_bytes().to_vec();
        v.extend_from_slice(&[0, 2, 0, 1, 0x2a]);
        v
    });
    assert!(matches!(
        ask(addr),
        Err(XarmError::Codec(CodecError::BadLength { len: 1, min: 2 }))
    ));
}

#[test]
fn stale_reply_is_skipped_like_the_sdk() {
    // A late reply with another TID comes first, then the right one.
    let addr = fake(|tid| {
        let mut v = tid.wrapping_sub(1).to_be_bytes().to_vec();
        v.extend_from_slice(&[0, 2, 0, 2, 0x2a, 0]);
        v.extend_from_slice(&tid.to_be_bytes());
        v.extend_from_slice(&[0, 2, 0, 6, 0x2a, 0, 0xcd, 0xcc, 0xcc, 0x3d]);
        v
    });
    assert_eq!(ask(addr).unwrap(), vec![0xcd, 0xcc, 0xcc, 0x3d]);
}

#[test]
fn closed_connection_is_reported() {
    let addr = fake(|_| Vec::new());
    // The fake closes after writing nothing and sleeping; the client sees a timeout or a close.
    assert!(matches!(
        ask(addr),
        Err(XarmError::Timeout { .. } | XarmError::Closed)
    ));
}
