//! JPEG encoding and decoding of `RGB8` frames (`jpeg-encoder` and `zune-jpeg`, pure Rust).
//!
//! Simulated cameras encode every rendered frame (baseline JPEG, 4:2:0 chroma, the quality
//! asked for); MJPEG frames of real cameras are decoded back to `RGB8` with
//! [`decode_to_rgb`]. The encoder's AVX2 paths are on (`jpeg-encoder`'s `simd` feature, chosen
//! at run time, with the portable code on CPUs without AVX2): a 640×480 frame of the simulated
//! cell encodes in about 2.2 ms at quality 90 (3.1 ms without them) and decodes in about
//! 0.6 ms on the 2-core development machine (release build; `cargo bench -p unibidex-camera
//! --bench render`).

use crate::error::CameraError;
use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
use zune_jpeg::JpegDecoder;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;

/// The camera name codec errors of this module carry (they are not tied to one camera; callers
/// that know the camera rewrap them).
const CODEC: &str = "jpeg";

/// Why a frame could not be encoded or decoded.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum JpegError {
    /// The pixel buffer does not hold `width * height * 3` bytes.
    #[error("rgb buffer of {got} bytes for {width}×{height} (expected {expected})")]
    BufferSize {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
        /// Bytes expected.
        expected: usize,
        /// Bytes given.
        got: usize,
    },
    /// JPEG frames are at most 65535 pixels on a side, and not empty.
    #[error("size {width}×{height} cannot be a JPEG frame (1..=65535 per side)")]
    Size {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
    /// The quality is outside 1..=100.
    #[error("jpeg quality {0} is outside 1..=100")]
    Quality(u8),
    /// The encoder failed.
    #[error("jpeg encode: {0}")]
    Encode(String),
    /// The data is not a JPEG the decoder can read.
    #[error("jpeg decode: {0}")]
    Decode(String),
}

fn codec(e: JpegError) -> CameraError {
    CameraError::Codec {
        name: CODEC.to_string(),
        source: Box::new(e),
    }
}

/// Encodes an `RGB8` row-major frame as a baseline JPEG (4:2:0 chroma) into `out` (cleared
/// first; its capacity is reused).
pub fn encode_rgb_into(
    rgb: &[u8],
    width: u32,
    height: u32,
    quality: u8,
    out: &mut Vec<u8>,
) -> Result<(), JpegError> {
    let (Ok(w), Ok(h)) = (u16::try_from(width), u16::try_from(height)) else {
        return Err(JpegError::Size { width, height });
    };
    if w == 0 || h == 0 {
        return Err(JpegError::Size { width, height });
    }
    if !(1..=100).contains(&quality) {
        return Err(JpegError::Quality(quality));
    }
    let expected = usize::from(w) * usize::from(h) * 3;
    if rgb.len() != expected {
        return Err(JpegError::BufferSize {
            width,
            height,
            expected,
            got: rgb.len(),
        });
    }
    out.clear();
    let mut enc = Encoder::new(&mut *out, quality);
    enc.set_sampling_factor(SamplingFactor::R_4_2_0);
    enc.encode(rgb, w, h, ColorType::Rgb)
        .map_err(|e| JpegError::Encode(e.to_string()))
}

/// Encodes an `RGB8` row-major frame (`width * height * 3` bytes) as a baseline JPEG at
/// `quality` (1..=100; 90 keeps the simulated cell's edges clean).
pub fn encode_rgb(
    rgb: &[u8],
    width: u32,
    height: u32,
    quality: u8,
) -> Result<Vec<u8>, CameraError> {
    let mut out = Vec::with_capacity(rgb.len() / 8);
    encode_rgb_into(rgb, width, height, quality, &mut out).map_err(codec)?;
    Ok(out)
}

/// Largest frame [`decode_to_rgb`] decodes, pixels: DCI 4K (4096×2160), the largest UVC MJPEG
/// mode.
pub const MAX_DECODE_PIXELS: u64 = 4096 * 2160;

/// Longest side [`decode_to_rgb`] decodes, pixels (DCI 4K's width; a portrait frame may be as
/// tall).
pub const MAX_DECODE_SIDE: u32 = 4096;

/// Decodes a JPEG (baseline or progressive, any chroma subsampling, greyscale included) to
/// `RGB8` row-major: `(pixels, width, height)`.
pub fn decode_to_rgb(jpeg: &[u8]) -> Result<(Vec<u8>, u32, u32), CameraError> {
    let opts = DecoderOptions::default()
        .jpeg_set_out_colorspace(ColorSpace::RGB)
        .set_max_width(8192)
        .set_max_height(8192);
    let mut dec = JpegDecoder::new_with_options(ZCursor::new(jpeg), opts);
    // The frame size is read before anything is decoded: a few hundred bytes can declare an
    // 8192×8192 frame, whose decoding takes seconds and hundreds of MB.
    dec.decode_headers()
        .map_err(|e| codec(JpegError::Decode(format!("{e:?}"))))?;
    if let Some(info) = dec.info() {
        let (w, h) = (u32::from(info.width), u32::from(info.height));
        if u64::from(w) * u64::from(h) > MAX_DECODE_PIXELS
            || w > MAX_DECODE_SIDE
            || h > MAX_DECODE_SIDE
        {
            return Err(codec(JpegError::Decode(format!(
                "a {w}×{h} frame is larger than decoded ({MAX_DECODE_PIXELS} pixels, \
                 {MAX_DECODE_SIDE} a side)"
            ))));
        }
    }
    let rgb = dec
        .decode()
        .map_err(|e| codec(JpegError::Decode(format!("{e:?}"))))?;
    let info = dec
        .info()
        .ok_or_else(|| codec(JpegError::Decode("no frame header".into())))?;
    let (w, h) = (u32::from(info.width), u32::from(info.height));
    let expected = w as usize * h as usize * 3;
    if rgb.len() != expected {
        return Err(codec(JpegError::Decode(format!(
            "decoded {} bytes for {w}×{h} RGB",
            rgb.len()
        ))));
    }
    Ok((rgb, w, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gradient(w: u32, h: u32) -> Vec<u8> {
        let mut v = Vec::with_capacity((w * h * 3) as usize);
        for y in 0..h {
            for x in 0..w {
                v.extend_from_slice(&[(x * 255 / w) as u8, (y * 255 / h) as u8, 128]);
            }
        }
        v
    }

    #[test]
    fn round_trip_is_close() {
        let (w, h) = (64, 48);
        let rgb = gradient(w, h);
        let jpeg = encode_rgb(&rgb, w, h, 90).expect("encode");
        assert_eq!(&jpeg[..2], &[0xff, 0xd8]);
        let (back, bw, bh) = decode_to_rgb(&jpeg).expect("decode");
        assert_eq!((bw, bh), (w, h));
        let err: u64 = rgb
            .iter()
            .zip(&back)
            .map(|(a, b)| u64::from(a.abs_diff(*b)))
            .sum();
        let mean = err as f64 / rgb.len() as f64;
        assert!(mean < 3.0, "mean abs error {mean}");
    }

    #[test]
    fn bad_inputs_are_errors() {
        assert!(encode_rgb(&[0; 10], 4, 4, 90).is_err());
        assert!(encode_rgb(&[0; 48], 4, 4, 0).is_err());
        assert!(encode_rgb(&[], 0, 0, 90).is_err());
        assert!(encode_rgb(&[0; 3], 70_000, 1, 90).is_err());
        assert!(decode_to_rgb(b"not a jpeg").is_err());
        // Found by fuzzing: a few hundred bytes declaring a 6144×8192 frame took seconds (over
        // 10 s on a busy host) to decode into 150 MB; such a frame is refused from its header.
        let mut small = encode_rgb(&[0u8; 8 * 8 * 3], 8, 8, 90).expect("encode");
        let sof = small
            .windows(2)
            .position(|w| w == [0xFF, 0xC0])
            .expect("SOF0");
        small[sof + 5..sof + 9].copy_from_slice(&[0x20, 0x00, 0x18, 0x00]);
        let t = std::time::Instant::now();
        assert!(decode_to_rgb(&small).is_err());
        assert!(
            t.elapsed() < std::time::Duration::from_millis(500),
            "{:?}",
            t.elapsed()
        );
        assert!(decode_to_rgb(&[]).is_err());
    }
}
