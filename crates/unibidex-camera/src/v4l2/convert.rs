//! Pixel conversions of captured frames: YUYV to `RGB8` (BT.601, limited range, as uvcvideo
//! cameras deliver it), MJPEG to `RGB8`, and `RGB8` to JPEG for the raw log.

use crate::error::CameraError;

/// YUYV (packed 4:2:2: `Y0 U Y1 V` per pixel pair) to `RGB8`, BT.601 limited range
/// (Y 16..235, Cb/Cr 16..240). `stride` is the bytes per line (`2 * width` or more).
pub fn yuyv_to_rgb(src: &[u8], width: u32, height: u32, stride: u32) -> Result<Vec<u8>, String> {
    let (w, h) = (width as usize, height as usize);
    let stride = (stride as usize).max(2 * w);
    if !w.is_multiple_of(2) {
        return Err(format!("YUYV width {w} is odd"));
    }
    let need = stride * h.saturating_sub(1) + 2 * w;
    if h == 0 || src.len() < need {
        return Err(format!(
            "YUYV frame of {} bytes for {w}×{h} (stride {stride}) needs {need}",
            src.len()
        ));
    }
    let mut out = vec![0u8; w * h * 3];
    for (y, row_out) in out.chunks_exact_mut(w * 3).enumerate() {
        let row = &src[y * stride..y * stride + 2 * w];
        for (px, o) in row.chunks_exact(4).zip(row_out.chunks_exact_mut(6)) {
            let u = px[1] as i32 - 128;
            let v = px[3] as i32 - 128;
            // 8-bit fixed point of R = 1.164(Y−16) + 1.596 V, G = 1.164(Y−16) − 0.392 U − 0.813 V,
            // B = 1.164(Y−16) + 2.017 U.
            let rv = 409 * v;
            let guv = -100 * u - 208 * v;
            let bu = 516 * u;
            for (k, &yy) in [px[0], px[2]].iter().enumerate() {
                let c = 298 * (yy as i32 - 16) + 128;
                o[3 * k] = ((c + rv) >> 8).clamp(0, 255) as u8;
                o[3 * k + 1] = ((c + guv) >> 8).clamp(0, 255) as u8;
                o[3 * k + 2] = ((c + bu) >> 8).clamp(0, 255) as u8;
            }
        }
    }
    Ok(out)
}

/// Decodes an MJPEG frame (JPEG, possibly without Huffman tables, as UVC cameras send) to
/// `RGB8`: `(pixels, width, height)`.
pub fn decode_mjpeg(jpeg: &[u8]) -> Result<(Vec<u8>, u32, u32), CameraError> {
    crate::jpeg::decode_to_rgb(jpeg)
}

/// Encodes an `RGB8` frame as JPEG.
pub fn encode_jpeg(
    rgb: &[u8],
    width: u32,
    height: u32,
    quality: u8,
) -> Result<Vec<u8>, CameraError> {
    crate::jpeg::encode_rgb(rgb, width, height, quality)
}
