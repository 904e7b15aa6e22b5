//! The pairing URL as a QR code in the terminal.

/// Renders `data` as a QR code of Unicode half blocks (two modules per character row), with a
/// quiet zone; `None` if the data does not fit a QR code.
pub fn terminal_qr(data: &str) -> Option<String> {
    let code = qrcode::QrCode::new(data.as_bytes()).ok()?;
    Some(
        code.render::<qrcode::render::unicode::Dense1x2>()
            .dark_color(qrcode::render::unicode::Dense1x2::Light)
            .light_color(qrcode::render::unicode::Dense1x2::Dark)
            .quiet_zone(true)
            .build(),
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn renders_blocks() {
        let q = super::terminal_qr("https://192.0.2.1:8443/?token=0123456789abcdef").expect("fits");
        assert!(q.lines().count() > 10);
        assert!(q.contains('█') || q.contains('▀') || q.contains('▄'));
    }
}
