//! `RGB8` to planar `yuv420p` (BT.601, limited range), the pixel format the dataset's videos are
//! stored in.
//!
//! Converting here rather than in the encoder process saves most of the encoder's time: ffmpeg's
//! generic `rgb24` → `yuv420p` path took about 1.1 ms of a 640×480 frame's 3.2 ms on the 2-core
//! development machine, this one about 0.3 ms. The matrix and range are the ones ffmpeg uses by
//! default for that conversion (BT.601, Y in 16..=235, Cb/Cr in 16..=240), so players and
//! LeRobot's decoders, which assume them for untagged standard-definition video, read the colours
//! back unchanged. Chroma is the mean of each 2×2 block (centred siting between the four pixels).

/// The bytes a `width`×`height` `yuv420p` frame takes: a full-size Y plane and two chroma planes
/// of `ceil(width/2)`×`ceil(height/2)`.
pub fn yuv420p_len(width: usize, height: usize) -> usize {
    let (cw, ch) = (width.div_ceil(2), height.div_ceil(2));
    width * height + 2 * cw * ch
}

/// BT.601 limited-range coefficients in 8-bit fixed point (the precision libyuv and most
/// converters use: every result is within one level of the exact value). With these, every
/// intermediate fits 16-bit lanes, which the compiler vectorises.
mod coef {
    pub const YR: u16 = 66;
    pub const YG: u16 = 129;
    pub const YB: u16 = 25;
    pub const UR: i16 = -38;
    pub const UG: i16 = -74;
    pub const UB: i16 = 112;
    pub const VR: i16 = 112;
    pub const VG: i16 = -94;
    pub const VB: i16 = -18;
}

#[inline(always)]
fn luma(r: u16, g: u16, b: u16) -> u8 {
    (((coef::YR * r + coef::YG * g + coef::YB * b + 128) >> 8) + 16) as u8
}

#[inline(always)]
fn chroma(r: i16, g: i16, b: i16) -> (u8, u8) {
    let u = ((coef::UR * r + coef::UG * g + coef::UB * b + 128) >> 8) + 128;
    let v = ((coef::VR * r + coef::VG * g + coef::VB * b + 128) >> 8) + 128;
    (u as u8, v as u8)
}

/// Pixels per block of the vectorised path.
const LANES: usize = 16;

/// Splits `LANES` interleaved RGB pixels into three 16-bit planes.
#[inline(always)]
fn planes(px: &[u8]) -> ([u16; LANES], [u16; LANES], [u16; LANES]) {
    let mut r = [0u16; LANES];
    let mut g = [0u16; LANES];
    let mut b = [0u16; LANES];
    for i in 0..LANES {
        r[i] = px[3 * i] as u16;
        g[i] = px[3 * i + 1] as u16;
        b[i] = px[3 * i + 2] as u16;
    }
    (r, g, b)
}

#[inline(always)]
fn luma_block(r: &[u16; LANES], g: &[u16; LANES], b: &[u16; LANES], out: &mut [u8]) {
    let mut y = [0u16; LANES];
    for i in 0..LANES {
        y[i] = ((coef::YR * r[i] + coef::YG * g[i] + coef::YB * b[i] + 128) >> 8) + 16;
    }
    for (o, y) in out.iter_mut().zip(y) {
        *o = y as u8;
    }
}

/// Converts one `RGB8` row-major frame into planar `yuv420p` in `out` (resized to
/// [`yuv420p_len`]; its capacity is reused, so a steady stream of same-size frames allocates
/// nothing). `rgb` must hold `width * height * 3` bytes.
///
/// On x86-64 CPUs with AVX2 (detected at run time) the same code runs compiled for AVX2.
pub fn rgb_to_yuv420p(rgb: &[u8], width: usize, height: usize, out: &mut Vec<u8>) {
    debug_assert_eq!(rgb.len(), width * height * 3);
    out.resize(yuv420p_len(width, height), 0);
    if width == 0 || height == 0 || rgb.len() < width * height * 3 {
        return;
    }
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the CPU has AVX2 (checked just above).
        unsafe { convert_avx2(rgb, width, height, out) };
        return;
    }
    convert(rgb, width, height, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn convert_avx2(rgb: &[u8], width: usize, height: usize, out: &mut [u8]) {
    convert(rgb, width, height, out);
}

#[inline(always)]
fn convert(rgb: &[u8], width: usize, height: usize, out: &mut [u8]) {
    let (cw, ch) = (width.div_ceil(2), height.div_ceil(2));
    let (y_plane, c_planes) = out.split_at_mut(width * height);
    let (u_plane, v_plane) = c_planes.split_at_mut(cw * ch);
    let stride = width * 3;
    // Whole blocks of LANES pixels (an even count) go through the vectorised path; the rest of
    // each row, and an odd last column, through the scalar one.
    let blocks = width / LANES;
    for cy in 0..ch {
        let r0 = 2 * cy;
        // An odd last row pairs with itself.
        let r1 = (r0 + 1).min(height - 1);
        let top = &rgb[r0 * stride..(r0 + 1) * stride];
        let bottom = &rgb[r1 * stride..(r1 + 1) * stride];
        let u_row = &mut u_plane[cy * cw..(cy + 1) * cw];
        let v_row = &mut v_plane[cy * cw..(cy + 1) * cw];
        for k in 0..blocks {
            let x = k * LANES;
            let (tr, tg, tb) = planes(&top[3 * x..3 * (x + LANES)]);
            let (br, bg, bb) = planes(&bottom[3 * x..3 * (x + LANES)]);
            luma_block(
                &tr,
                &tg,
                &tb,
                &mut y_plane[r0 * width + x..r0 * width + x + LANES],
            );
            if r1 != r0 {
                luma_block(
                    &br,
                    &bg,
                    &bb,
                    &mut y_plane[r1 * width + x..r1 * width + x + LANES],
                );
            }
            let mut u = [0i16; LANES / 2];
            let mut v = [0i16; LANES / 2];
            for i in 0..LANES / 2 {
                let m = |t: &[u16; LANES], b: &[u16; LANES]| {
                    ((t[2 * i] + t[2 * i + 1] + b[2 * i] + b[2 * i + 1] + 2) >> 2) as i16
                };
                let (r, g, b) = (m(&tr, &br), m(&tg, &bg), m(&tb, &bb));
                u[i] = ((coef::UR * r + coef::UG * g + coef::UB * b + 128) >> 8) + 128;
                v[i] = ((coef::VR * r + coef::VG * g + coef::VB * b + 128) >> 8) + 128;
            }
            let c = x / 2;
            for i in 0..LANES / 2 {
                u_row[c + i] = u[i] as u8;
                v_row[c + i] = v[i] as u8;
            }
        }
        for x in blocks * LANES..width {
            for row in [r0, r1] {
                let p = &rgb[row * stride + 3 * x..row * stride + 3 * x + 3];
                y_plane[row * width + x] = luma(p[0] as u16, p[1] as u16, p[2] as u16);
            }
        }
        for cx in blocks * LANES / 2..cw {
            let c0 = 2 * cx;
            let c1 = (c0 + 1).min(width - 1);
            let (a, b) = (3 * c0, 3 * c1);
            let m = |k: usize| -> i16 {
                ((top[a + k] as u16
                    + top[b + k] as u16
                    + bottom[a + k] as u16
                    + bottom[b + k] as u16
                    + 2)
                    >> 2) as i16
            };
            (u_row[cx], v_row[cx]) = chroma(m(0), m(1), m(2));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn solid(r: u8, g: u8, b: u8, w: usize, h: usize) -> Vec<u8> {
        [r, g, b].repeat(w * h)
    }

    #[test]
    fn reference_colours_map_to_bt601_limited_range() {
        // (R, G, B) → (Y, Cb, Cr), BT.601 studio swing.
        let cases = [
            ((0, 0, 0), (16, 128, 128)),
            ((255, 255, 255), (235, 128, 128)),
            ((255, 0, 0), (82, 90, 240)),
            ((0, 255, 0), (145, 54, 34)),
            ((0, 0, 255), (41, 240, 110)),
            ((128, 128, 128), (126, 128, 128)),
        ];
        let mut out = Vec::new();
        for ((r, g, b), (y, u, v)) in cases {
            rgb_to_yuv420p(&solid(r, g, b, 4, 2), 4, 2, &mut out);
            assert_eq!(out.len(), 8 + 2 + 2);
            for &got in &out[..8] {
                assert!(
                    (got as i32 - y).abs() <= 1,
                    "Y of {r},{g},{b}: {got} vs {y}"
                );
            }
            for &got in &out[8..10] {
                assert!(
                    (got as i32 - u).abs() <= 1,
                    "Cb of {r},{g},{b}: {got} vs {u}"
                );
            }
            for &got in &out[10..12] {
                assert!(
                    (got as i32 - v).abs() <= 1,
                    "Cr of {r},{g},{b}: {got} vs {v}"
                );
            }
        }
    }

    #[test]
    fn chroma_is_the_mean_of_each_block_and_odd_sizes_round_up() {
        // 3×3: the chroma planes are 2×2; the last column and row pair with themselves.
        let mut rgb = solid(0, 0, 0, 3, 3);
        // Pixel (0, 0) blue, the others black: the first block's Cb is a quarter of the way.
        rgb[2] = 255;
        // Pixel (2, 2) (last column, last row) blue: its block is all that pixel.
        rgb[(2 * 3 + 2) * 3 + 2] = 255;
        let mut out = Vec::new();
        rgb_to_yuv420p(&rgb, 3, 3, &mut out);
        assert_eq!(out.len(), yuv420p_len(3, 3));
        assert_eq!(out.len(), 9 + 2 * 4);
        let u = &out[9..13];
        // Quarter blue: 128 + 0.25 · 0.439216 · 255 ≈ 156.
        assert!((u[0] as i32 - 156).abs() <= 1, "{u:?}");
        assert_eq!(u[1], 128);
        assert_eq!(u[2], 128);
        assert!((u[3] as i32 - 240).abs() <= 1, "{u:?}");
    }

    #[test]
    fn the_buffer_is_reused() {
        let rgb = solid(10, 20, 30, 64, 48);
        let mut out = Vec::new();
        rgb_to_yuv420p(&rgb, 64, 48, &mut out);
        let p = out.as_ptr();
        rgb_to_yuv420p(&rgb, 64, 48, &mut out);
        assert_eq!(p, out.as_ptr());
    }
}
