//! Byte-exact packets against the official SDK's output (protocols.md §2.3).

use unibidex_dynamixel::packet::{self, Instruction, Scan, params};

fn hex(s: &str) -> Vec<u8> {
    s.split_whitespace()
        .map(|b| u8::from_str_radix(b, 16).expect("test vector is hex"))
        .collect()
}

fn inst(id: u8, i: Instruction, p: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    packet::encode_instruction(&mut out, id, i, p).expect("encodes");
    out
}

#[test]
fn ping() {
    assert_eq!(
        inst(1, Instruction::Ping, &[]),
        hex("ff ff fd 00 01 03 00 01 19 4e")
    );
    assert_eq!(
        inst(0xFE, Instruction::Ping, &[]),
        hex("ff ff fd 00 fe 03 00 01 31 42")
    );
    let mut s = Vec::new();
    let st = packet::decode_status(&hex("ff ff fd 00 01 07 00 55 00 b0 04 2e ed 54"), &mut s)
        .expect("valid reply");
    assert_eq!(st.id, 1);
    assert!(st.error.is_ok());
    assert_eq!(u16::from_le_bytes([st.data[0], st.data[1]]), 1200);
    assert_eq!(st.data[2], 46);
}

#[test]
fn read() {
    let mut p = Vec::new();
    params::read(&mut p, 132, 4);
    assert_eq!(
        inst(1, Instruction::Read, &p),
        hex("ff ff fd 00 01 07 00 02 84 00 04 00 1d 15")
    );
    let mut s = Vec::new();
    let st = packet::decode_status(&hex("ff ff fd 00 01 08 00 55 00 00 08 00 00 1c 38"), &mut s)
        .expect("valid reply");
    assert_eq!(
        i32::from_le_bytes(st.data.try_into().expect("4 bytes")),
        2048
    );

    params::read(&mut p, 126, 2);
    assert_eq!(
        inst(3, Instruction::Read, &p),
        hex("ff ff fd 00 03 07 00 02 7e 00 02 00 39 69")
    );
    let st = packet::decode_status(&hex("ff ff fd 00 03 06 00 55 00 e7 ff e8 89"), &mut s)
        .expect("valid reply");
    assert_eq!(i16::from_le_bytes([st.data[0], st.data[1]]), -25);
}

#[test]
fn sync_read_and_fast_sync_read() {
    let ids = [1, 2, 3, 4, 5, 6, 7, 8];
    let mut p = Vec::new();
    params::sync_read(&mut p, 132, 4, &ids);
    assert_eq!(
        inst(0xFE, Instruction::SyncRead, &p),
        hex("ff ff fd 00 fe 0f 00 82 84 00 04 00 01 02 03 04 05 06 07 08 99 c9")
    );
    assert_eq!(
        inst(0xFE, Instruction::FastSyncRead, &p),
        hex("ff ff fd 00 fe 0f 00 8a 84 00 04 00 01 02 03 04 05 06 07 08 90 b5")
    );
    params::sync_read(&mut p, 128, 8, &ids);
    assert_eq!(
        inst(0xFE, Instruction::SyncRead, &p),
        hex("ff ff fd 00 fe 0f 00 82 80 00 08 00 01 02 03 04 05 06 07 08 9b 48")
    );
}

#[test]
fn sync_write() {
    let ids = [1, 2, 3, 4, 5, 6, 7];
    let cur: Vec<u8> = [50i16, -50, 100, -100, 200, 0, 300]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    let mut p = Vec::new();
    assert!(params::sync_write(&mut p, 102, 2, &ids, &cur));
    assert_eq!(
        inst(0xFE, Instruction::SyncWrite, &p),
        hex(
            "ff ff fd 00 fe 1c 00 83 66 00 02 00 01 32 00 02 ce ff 03 64 00 04 9c ff 05 c8 00 06 00 00 07 2c 01 67 6a"
        )
    );
    let pos: Vec<u8> = [2048i32, 1024, 3072, 0, 4095, 2000, -4096]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    assert!(params::sync_write(&mut p, 116, 4, &ids, &pos));
    assert_eq!(
        inst(0xFE, Instruction::SyncWrite, &p),
        hex(
            "ff ff fd 00 fe 2a 00 83 74 00 04 00 01 00 08 00 00 02 00 04 00 00 03 00 0c 00 00 04 00 00 00 00 05 ff 0f 00 00 06 d0 07 00 00 07 00 f0 ff ff b2 ab"
        )
    );
    // C++ SDK with stuffing inside a sync write.
    let data: Vec<u8> = [0x00FD_FFFFi32, 2048]
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    assert!(params::sync_write(&mut p, 116, 4, &[1, 2], &data));
    assert_eq!(
        inst(0xFE, Instruction::SyncWrite, &p),
        hex("ff ff fd 00 fe 12 00 83 74 00 04 00 01 ff ff fd fd 00 02 00 08 00 00 db 98")
    );
}

#[test]
fn write_that_needs_stuffing_follows_the_cpp_sdk() {
    let mut p = Vec::new();
    params::write(&mut p, 116, &0x00FD_FFFFi32.to_le_bytes());
    let bytes = inst(1, Instruction::Write, &p);
    assert_eq!(
        bytes,
        hex("ff ff fd 00 01 0a 00 03 74 00 ff ff fd fd 00 21 e7")
    );
    assert_ne!(
        bytes,
        hex("ff ff fd 00 01 09 00 03 74 00 ff ff fd 00 c9 07"),
        "the Python SDK's unstuffed form is a known bug"
    );
    // Receiving either form gives the same parameters.
    let mut s = Vec::new();
    let d = packet::decode(&bytes, &mut s).expect("valid");
    assert_eq!(d.params, &[0x74, 0x00, 0xff, 0xff, 0xfd, 0x00]);
    let py = hex("ff ff fd 00 01 09 00 03 74 00 ff ff fd 00 c9 07");
    let d = packet::decode(&py, &mut s).expect("valid");
    assert_eq!(d.params, &[0x74, 0x00, 0xff, 0xff, 0xfd, 0x00]);
    // A stuffed status carrying FF FF FD 00.
    let st = packet::decode_status(
        &hex("ff ff fd 00 01 09 00 55 00 ff ff fd fd 00 d8 9c"),
        &mut s,
    )
    .expect("valid");
    assert_eq!(
        u32::from_le_bytes(st.data.try_into().expect("4 bytes")),
        0x00FD_FFFF
    );
}

#[test]
fn other_vectors() {
    let mut p = Vec::new();
    params::write(&mut p, 64, &[1]);
    assert_eq!(
        inst(1, Instruction::Write, &p),
        hex("ff ff fd 00 01 06 00 03 40 00 01 db 66")
    );
    params::write(&mut p, 11, &[0]);
    assert_eq!(
        inst(1, Instruction::Write, &p),
        hex("ff ff fd 00 01 06 00 03 0b 00 00 42 e3")
    );
    params::write(&mut p, 11, &[5]);
    assert_eq!(
        inst(7, Instruction::Write, &p),
        hex("ff ff fd 00 07 06 00 03 0b 00 05 3c e5")
    );
    params::write(&mut p, 102, &(-100i16).to_le_bytes());
    assert_eq!(
        inst(1, Instruction::Write, &p),
        hex("ff ff fd 00 01 07 00 03 66 00 9c ff 40 6f")
    );
    params::bulk_read(&mut p, &[(1, 132, 4), (2, 126, 2), (3, 128, 4)]);
    assert_eq!(
        inst(0xFE, Instruction::BulkRead, &p),
        hex("ff ff fd 00 fe 12 00 92 01 84 00 04 00 02 7e 00 02 00 03 80 00 04 00 09 04")
    );
    params::bulk_write(
        &mut p,
        &[
            (1, 116, &2048i32.to_le_bytes()),
            (2, 102, &100i16.to_le_bytes()),
        ],
    );
    assert_eq!(
        inst(0xFE, Instruction::BulkWrite, &p),
        hex("ff ff fd 00 fe 13 00 93 01 74 00 04 00 00 08 00 00 02 66 00 02 00 64 00 1f f3")
    );
    assert_eq!(
        inst(1, Instruction::Reboot, &[]),
        hex("ff ff fd 00 01 03 00 08 2f 4e")
    );
    let mut s = Vec::new();
    let ok = packet::decode_status(&hex("ff ff fd 00 01 04 00 55 00 a1 0c"), &mut s).expect("ok");
    assert!(ok.error.is_ok());
    let err = packet::decode_status(&hex("ff ff fd 00 01 04 00 55 04 ba 8c"), &mut s).expect("ok");
    assert_eq!(err.error.kind(), Some(packet::ErrorKind::DataRange));
}

#[test]
fn status_encoder_matches_vectors() {
    let mut out = Vec::new();
    let mut s = Vec::new();
    packet::encode_status(
        &mut out,
        1,
        packet::StatusError(0),
        &[0xb0, 0x04, 0x2e],
        &mut s,
    )
    .expect("encodes");
    assert_eq!(out, hex("ff ff fd 00 01 07 00 55 00 b0 04 2e ed 54"));
    packet::encode_status(
        &mut out,
        1,
        packet::StatusError(0),
        &0x00FD_FFFFu32.to_le_bytes(),
        &mut s,
    )
    .expect("encodes");
    assert_eq!(out, hex("ff ff fd 00 01 09 00 55 00 ff ff fd fd 00 d8 9c"));
}

#[test]
fn scan_resynchronises_after_garbage_and_flags_bad_crc() {
    let mut buf = hex("00 13 ff ff fd 00 01 04 00 55 00 a1 0c");
    assert_eq!(packet::scan(&buf), Scan::Skip(2));
    buf.drain(..2);
    assert!(matches!(
        packet::scan(&buf),
        Scan::Packet {
            id: 1,
            len: 11,
            crc_ok: true,
            ..
        }
    ));
    let last = buf.len() - 1;
    buf[last] ^= 1;
    assert!(matches!(
        packet::scan(&buf),
        Scan::Packet { crc_ok: false, .. }
    ));
    assert_eq!(packet::scan(&hex("ff ff fd 00 01")), Scan::Incomplete);
}
