//! CRC-16 of Dynamixel Protocol 2.0 (polynomial 0x8005, init 0, no reflection: CRC-16/BUYPASS).

/// The 256-entry lookup table of polynomial 0x8005, built at compile time.
const TABLE: [u16; 256] = build_table();

const fn build_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = (i as u16) << 8;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 0x8000 != 0 {
                (crc << 1) ^ 0x8005
            } else {
                crc << 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
}

/// Continues a CRC over `data` (the SDK's `updateCRC`); start with `crc = 0`.
pub fn update(mut crc: u16, data: &[u8]) -> u16 {
    for &b in data {
        let idx = ((crc >> 8) as u8 ^ b) as usize;
        crc = (crc << 8) ^ TABLE[idx];
    }
    crc
}

/// The CRC of `data`.
pub fn crc16(data: &[u8]) -> u16 {
    update(0, data)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bitwise(data: &[u8]) -> u16 {
        let mut crc: u16 = 0;
        for &b in data {
            crc ^= (b as u16) << 8;
            for _ in 0..8 {
                crc = if crc & 0x8000 != 0 {
                    (crc << 1) ^ 0x8005
                } else {
                    crc << 1
                };
            }
        }
        crc
    }

    fn hex(s: &str) -> Vec<u8> {
        (0..s.len())
            .step_by(2)
            .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap_or(0))
            .collect()
    }

    #[test]
    fn reference_cases() {
        assert_eq!(crc16(b""), 0x0000);
        assert_eq!(crc16(b"123456789"), 0xFEE8);
        assert_eq!(crc16(&hex("fffffd0001030001")), 0x4E19);
        assert_eq!(crc16(&hex("fffffd000107000284000400")), 0x151D);
        assert_eq!(crc16(&hex("fffffd000104005500")), 0x0CA1);
        assert_eq!(crc16(&[0xFF; 8]), 0x8221);
    }

    #[test]
    fn table_matches_bitwise_form() {
        let data: Vec<u8> = (0..=255u8).chain((0..=255u8).rev()).collect();
        for n in 0..data.len() {
            assert_eq!(crc16(&data[..n]), bitwise(&data[..n]));
        }
    }

    #[test]
    fn update_is_incremental() {
        let a = update(0, b"1234");
        assert_eq!(update(a, b"56789"), 0xFEE8);
    }
}
