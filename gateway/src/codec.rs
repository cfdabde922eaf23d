//! Impostor compression on the way to the browser. Each impostor goes out
//! in the smallest encoding the gateway's [`Policy`] allows: zlib of the
//! premultiplied RGBA bytes is lossless and decodes natively in the browser
//! (`DecompressionStream('deflate')`); WebP (libwebp, decoded by the
//! browser's own image decoder) is taken where it is smaller and its added
//! error, measured on that impostor against its exact texels, stays within
//! the budget: lossless (VP8L), near-lossless (VP8L after libwebp bounds
//! each texel's change), or lossy (a VP8 colour image with a losslessly
//! coded alpha plane) at the lowest quality the budget allows; raw RGBA is
//! the fallback.
//!
//! ```
//! use trompe_gateway::codec::{choose, decode, Policy};
//! let rgba = vec![200u8; 16 * 16 * 4];
//! let sent = choose(&rgba, 16, 16, Policy::Budgeted { max_rms: 0.5 });
//! let back = decode(&sent.payload, sent.codec, 16, 16).unwrap();
//! assert!(sent.rms <= 0.5 && back.len() == rgba.len());
//! ```

use flate2::{read::ZlibDecoder, write::ZlibEncoder, Compression};
use std::io::{Read, Write};
use trompe_proto::v1::Codec;

/// The added RMS (0..255, over the four premultiplied channels of every
/// texel) a lossy impostor may carry by default: half a display level,
/// under twice what rounding to 8 bits itself adds (1/sqrt(12) = 0.29),
/// and small beside the renderer's sampling noise, which it adds to in
/// quadrature.
pub const DEFAULT_MAX_RMS: f64 = 0.5;

/// How the gateway picks each impostor's encoding.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Policy {
    /// Uncompressed premultiplied RGBA.
    Raw,
    /// zlib of premultiplied RGBA (lossless).
    Zlib,
    /// The smallest of zlib and the WebP encodings whose added RMS
    /// (0..255) on this impostor is at most `max_rms`.
    Budgeted { max_rms: f64 },
}

impl Policy {
    /// The lossless codec this policy sends what must arrive exact in
    /// (an impostor's glass, whose normals a lossy codec would bend).
    pub fn lossless(self) -> Codec {
        match self {
            Policy::Raw => Codec::RawRgba,
            Policy::Zlib | Policy::Budgeted { .. } => Codec::ZlibRgba,
        }
    }
}

/// One impostor's texels as they go on the wire.
#[derive(Clone, Debug, PartialEq)]
pub struct Encoded {
    pub codec: Codec,
    pub payload: Vec<u8>,
    /// What decoding adds, RMS over every channel of every texel (0..255).
    pub rms: f64,
    /// Whether every texel's alpha decodes exact. [`choose`] takes only
    /// such encodings: alpha is coverage, where the renderer put an edge,
    /// or, in a ground patch, the label of the texel's detail texture.
    pub alpha_exact: bool,
    /// How a WebP payload was made.
    pub webp: Option<WebpMode>,
}

/// The ways libwebp can code an impostor, from exact to smallest.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum WebpMode {
    /// VP8L: every texel exact (but colour over alpha, which premultiplied
    /// texels never have).
    Lossless,
    /// VP8L after libwebp's near-lossless preprocessing at this level
    /// (100 lossless, 0 the coarsest): a texel's change is bounded, in
    /// smooth regions none; it may change alpha too.
    NearLossless(u8),
    /// VP8 at this quality (0..=100), alpha coded losslessly.
    Lossy(f32),
}

/// Near-lossless levels tried, finest first.
const NEAR_LOSSLESS: [u8; 2] = [80, 60];
/// Lossy qualities tried: 100, then bisections, each halving the interval
/// left between the best within budget and the worst over it.
const QUALITY_STEPS: usize = 5;
const LOWEST_QUALITY: f32 = 40.0;

/// Encodes premultiplied RGBA (`width` x `height`) as `policy` picks.
pub fn choose(rgba: &[u8], width: u32, height: u32, policy: Policy) -> Encoded {
    let lossless = Encoded { codec: policy.lossless(), payload: encode(rgba, policy.lossless()), rms: 0.0, alpha_exact: true, webp: None };
    let Policy::Budgeted { max_rms } = policy else { return lossless };
    let mut best = lossless;
    for mode in [WebpMode::Lossless, WebpMode::NearLossless(NEAR_LOSSLESS[0]), WebpMode::NearLossless(NEAR_LOSSLESS[1])] {
        keep_if_better(&mut best, webp_attempt(rgba, width, height, mode), max_rms);
    }
    let within = |e: &Option<Encoded>| e.as_ref().is_some_and(|e| e.alpha_exact && e.rms <= max_rms);
    let top = webp_attempt(rgba, width, height, WebpMode::Lossy(100.0));
    if within(&top) {
        keep_if_better(&mut best, top, max_rms);
        let (mut over, mut under) = (LOWEST_QUALITY, 100.0f32);
        for _ in 1..QUALITY_STEPS {
            let q = ((over + under) / 2.0).round();
            let attempt = webp_attempt(rgba, width, height, WebpMode::Lossy(q));
            if within(&attempt) {
                under = q;
                keep_if_better(&mut best, attempt, max_rms);
            } else {
                over = q;
            }
        }
    }
    best
}

fn keep_if_better(best: &mut Encoded, candidate: Option<Encoded>, max_rms: f64) {
    if let Some(e) = candidate.filter(|e| e.alpha_exact && e.rms <= max_rms && e.payload.len() < best.payload.len()) {
        *best = e;
    }
}

/// One WebP encoding of `rgba` and the error it adds; none where libwebp
/// refuses it.
pub fn webp_attempt(rgba: &[u8], width: u32, height: u32, mode: WebpMode) -> Option<Encoded> {
    let payload = webp_encode(rgba, width, height, mode).ok()?;
    let back = decode(&payload, Codec::WebpRgba, width, height).ok()?;
    let alpha_exact = rgba.chunks_exact(4).zip(back.chunks_exact(4)).all(|(p, q)| p[3] == q[3]);
    Some(Encoded { codec: Codec::WebpRgba, rms: rms(rgba, &back), payload, alpha_exact, webp: Some(mode) })
}

/// Compresses premultiplied RGBA for the wire with a lossless codec.
///
/// # Panics
/// On [`Codec::WebpRgba`], which needs the image's size and a quality:
/// [`webp_encode`].
pub fn encode(rgba: &[u8], codec: Codec) -> Vec<u8> {
    match codec {
        Codec::ZlibRgba => {
            let mut e = ZlibEncoder::new(Vec::with_capacity(rgba.len() / 4), Compression::new(6));
            e.write_all(rgba).expect("writing to memory");
            e.finish().expect("writing to memory")
        }
        Codec::RawRgba | Codec::Unspecified => rgba.to_vec(),
        Codec::WebpRgba => panic!("codec::encode is lossless only; WebP goes through webp_encode"),
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum EncodeError {
    #[error("impostor of {width}x{height} holds {got} bytes, but RGBA needs {want}")]
    Size { got: usize, want: usize, width: u32, height: u32 },
    #[error("WebP quality or near-lossless level {0} is outside 0..=100")]
    Quality(f32),
    #[error("libwebp refused a {width}x{height} impostor: {reason}")]
    Libwebp { width: u32, height: u32, reason: String },
}

/// WebP of premultiplied RGBA: the straight colour (colour x 255 / alpha,
/// rounded, at most 255) goes to libwebp, as WebP defines it, and
/// [`decode`] multiplies it back.
pub fn webp_encode(rgba: &[u8], width: u32, height: u32, mode: WebpMode) -> Result<Vec<u8>, EncodeError> {
    let want = width as usize * height as usize * 4;
    if rgba.len() != want {
        return Err(EncodeError::Size { got: rgba.len(), want, width, height });
    }
    let straight = unpremultiply(rgba);
    let mut config =
        webp::WebPConfig::new().map_err(|()| EncodeError::Libwebp { width, height, reason: "no default configuration".into() })?;
    match mode {
        WebpMode::Lossless | WebpMode::NearLossless(_) => {
            config.lossless = 1;
            // Effort: the smallest files cost several times the encode time for a few per cent.
            config.quality = 50.0;
            config.method = 2;
            if let WebpMode::NearLossless(level) = mode {
                if level > 100 {
                    return Err(EncodeError::Quality(level as f32));
                }
                config.near_lossless = level as i32;
            }
        }
        WebpMode::Lossy(quality) => {
            if !(0.0..=100.0).contains(&quality) {
                return Err(EncodeError::Quality(quality));
            }
            config.lossless = 0;
            config.quality = quality;
            // Alpha is coverage: kept exact (lossless alpha plane), so edges stay where the renderer put them.
            config.alpha_compression = 1;
            config.alpha_quality = 100;
            // Sharp RGB to YUV conversion keeps chroma edges (foliage against sky) from bleeding.
            config.use_sharp_yuv = 1;
            config.method = 4;
        }
    }
    webp::Encoder::from_rgba(&straight, width, height).encode_advanced(&config).map(|m| m.to_vec()).map_err(|e| EncodeError::Libwebp {
        width,
        height,
        reason: format!("{e:?}"),
    })
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DecodeError {
    #[error("impostor payload is not valid zlib data: {0}")]
    Corrupt(String),
    #[error("impostor payload is not a still WebP image")]
    NotWebp,
    #[error("impostor payload is a {got_width}x{got_height} WebP image, but the update says {width}x{height}")]
    WebpSize { got_width: u32, got_height: u32, width: u32, height: u32 },
    #[error("impostor payload holds {got} bytes, but {width}x{height} RGBA needs {want}")]
    Size { got: usize, want: usize, width: u32, height: u32 },
}

/// The inverse of [`encode`] and [`webp_encode`], checking the size (what
/// the browser does): premultiplied RGBA.
pub fn decode(payload: &[u8], codec: Codec, width: u32, height: u32) -> Result<Vec<u8>, DecodeError> {
    let bytes = match codec {
        Codec::ZlibRgba => {
            let mut out = Vec::new();
            ZlibDecoder::new(payload).read_to_end(&mut out).map_err(|e| DecodeError::Corrupt(e.to_string()))?;
            out
        }
        Codec::WebpRgba => webp_decode(payload, width, height)?,
        Codec::RawRgba | Codec::Unspecified => payload.to_vec(),
    };
    let want = width as usize * height as usize * 4;
    if bytes.len() != want {
        return Err(DecodeError::Size { got: bytes.len(), want, width, height });
    }
    Ok(bytes)
}

fn webp_decode(payload: &[u8], width: u32, height: u32) -> Result<Vec<u8>, DecodeError> {
    let image = webp::Decoder::new(payload).decode().ok_or(DecodeError::NotWebp)?;
    if (image.width(), image.height()) != (width, height) {
        return Err(DecodeError::WebpSize { got_width: image.width(), got_height: image.height(), width, height });
    }
    // An image whose alpha is all 255 comes back as RGB.
    let rgba: Vec<u8> =
        if image.is_alpha() { image.to_vec() } else { image.chunks_exact(3).flat_map(|p| [p[0], p[1], p[2], 255]).collect() };
    Ok(premultiply(&rgba))
}

/// `c * a / 255`, rounded to nearest: what a browser's decoder does to a
/// WebP with alpha (libwebp's premultiplied output).
pub fn premultiply(straight: &[u8]) -> Vec<u8> {
    let mut out = straight.to_vec();
    for p in out.chunks_exact_mut(4) {
        let a = p[3] as u32;
        for c in &mut p[..3] {
            *c = ((*c as u32 * a + 127) / 255) as u8;
        }
    }
    out
}

/// `c * 255 / a`, rounded to nearest and at most 255; colour under zero
/// alpha is 0. [`premultiply`] undoes it exactly where `c <= a`.
pub fn unpremultiply(premultiplied: &[u8]) -> Vec<u8> {
    let mut out = premultiplied.to_vec();
    for p in out.chunks_exact_mut(4) {
        let a = p[3] as u32;
        for c in &mut p[..3] {
            *c = (*c as u32 * 255 + a / 2).checked_div(a).map_or(0, |v| v.min(255) as u8);
        }
    }
    out
}

/// RMS difference (0..255) over every byte of two same-sized images.
pub fn rms(a: &[u8], b: &[u8]) -> f64 {
    assert_eq!(a.len(), b.len(), "rms of images of different sizes");
    if a.is_empty() {
        return 0.0;
    }
    let sum: u64 = a.iter().zip(b).map(|(&x, &y)| (x as i64 - y as i64).pow(2) as u64).sum();
    (sum as f64 / a.len() as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Transparent surround, smooth interior with an antialiased edge:
    /// what an impostor looks like.
    fn impostor_like(w: u32, h: u32) -> Vec<u8> {
        let mut rgba = vec![0u8; (w * h * 4) as usize];
        for j in 0..h {
            for i in 0..w {
                let (x, y) = (i as f64 - w as f64 / 2.0, j as f64 - h as f64 / 2.0);
                let coverage = (w as f64 / 3.0 - (x * x + y * y).sqrt()).clamp(0.0, 1.0);
                let straight = [90.0 + 40.0 * (i as f64 / 9.0).sin(), 120.0 + 30.0 * (j as f64 / 7.0).cos(), 60.0];
                let p = ((j * w + i) * 4) as usize;
                for c in 0..3 {
                    rgba[p + c] = (straight[c] * coverage).round() as u8;
                }
                rgba[p + 3] = (255.0 * coverage).round() as u8;
            }
        }
        rgba
    }

    #[test]
    fn zlib_round_trips_and_shrinks_an_impostor_like_image() {
        let (w, h) = (64u32, 48u32);
        let mut rgba = vec![0u8; (w * h * 4) as usize];
        for j in 10..40 {
            for i in 8..56 {
                let p = ((j * w + i) * 4) as usize;
                rgba[p..p + 4].copy_from_slice(&[90 + (i as u8 % 7), 40, 30, 255]);
            }
        }
        let z = encode(&rgba, Codec::ZlibRgba);
        assert!(z.len() * 8 < rgba.len(), "{} bytes from {}", z.len(), rgba.len());
        assert_eq!(decode(&z, Codec::ZlibRgba, w, h).unwrap(), rgba);
        assert_eq!(decode(&encode(&rgba, Codec::RawRgba), Codec::RawRgba, w, h).unwrap(), rgba);
    }

    #[test]
    fn corrupt_or_short_payloads_say_what_is_wrong() {
        assert!(matches!(decode(b"not zlib", Codec::ZlibRgba, 1, 1), Err(DecodeError::Corrupt(_))));
        let e = decode(&[0; 12], Codec::RawRgba, 2, 2).unwrap_err();
        assert_eq!(e, DecodeError::Size { got: 12, want: 16, width: 2, height: 2 });
        assert!(e.to_string().contains("2x2"));
        assert_eq!(decode(b"RIFF....WEBPVP8 ", Codec::WebpRgba, 2, 2).unwrap_err(), DecodeError::NotWebp);
        let webp = webp_encode(&impostor_like(16, 8), 16, 8, WebpMode::Lossy(80.0)).unwrap();
        let e = decode(&webp, Codec::WebpRgba, 8, 16).unwrap_err();
        assert!(e.to_string().contains("16x8 WebP image, but the update says 8x16"), "{e}");
        assert_eq!(
            webp_encode(&[0; 15], 2, 2, WebpMode::Lossy(80.0)).unwrap_err(),
            EncodeError::Size { got: 15, want: 16, width: 2, height: 2 }
        );
        assert_eq!(webp_encode(&[0; 16], 2, 2, WebpMode::Lossy(101.0)).unwrap_err(), EncodeError::Quality(101.0));
    }

    /// The golden WebP impostor (proto/golden/vectors.json, which the web
    /// client's tests read too) decodes to its texels' exact coverage, and
    /// its colour to what libwebp's bit-exact VP8 decoder gives it.
    #[test]
    fn the_golden_webp_impostor_decodes() {
        use prost::Message;
        use trompe_proto::v1::{server_message::Body, ServerMessage};
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../proto/golden/vectors.json");
        let vectors: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let v = vectors.as_array().unwrap().iter().find(|v| v["name"] == "impostor_webp").expect("an impostor_webp vector");
        let bytes = hex::decode(v["hex"].as_str().unwrap()).unwrap();
        let Some(Body::Impostor(u)) = ServerMessage::decode(bytes.as_slice()).unwrap().body else { panic!("not an impostor") };
        assert_eq!((u.codec(), u.reflectance_codec()), (Codec::WebpRgba, Codec::ZlibRgba));
        let texels = [255u8, 0, 0, 255, 0, 128, 0, 128, 0, 0, 0, 0, 255, 255, 255, 255];
        assert_eq!(decode(&u.reflectance, u.reflectance_codec(), 2, 2).unwrap(), texels);
        let back = decode(&u.payload, u.codec(), u.width, u.height).unwrap();
        // A 2x2 of four colours is 4:2:0 chroma's worst case: the colours blur, the coverage stays.
        assert_eq!(back, [123, 66, 12, 255, 98, 69, 42, 128, 0, 0, 0, 0, 255, 243, 189, 255]);
    }

    #[test]
    fn premultiplying_undoes_unpremultiplying_wherever_colour_fits_under_alpha() {
        let mut all = Vec::new();
        for a in 0..=255u8 {
            for c in 0..=a {
                all.extend_from_slice(&[c, a - c, c / 2, a]);
            }
        }
        assert_eq!(premultiply(&unpremultiply(&all)), all);
        assert_eq!(unpremultiply(&[7, 0, 0, 0]), [0, 0, 0, 0], "no colour without coverage");
        assert_eq!(premultiply(&[255, 128, 0, 128]), [128, 64, 0, 128]);
    }

    #[test]
    fn webp_keeps_coverage_exact_and_premultiplied_colour_under_it() {
        let (w, h) = (96u32, 64u32);
        let rgba = impostor_like(w, h);
        let payload = webp_encode(&rgba, w, h, WebpMode::Lossy(90.0)).unwrap();
        let back = decode(&payload, Codec::WebpRgba, w, h).unwrap();
        for (p, q) in rgba.chunks_exact(4).zip(back.chunks_exact(4)) {
            assert_eq!(p[3], q[3], "alpha is coded losslessly");
            assert!(q[..3].iter().all(|&c| c <= q[3]), "decoded texel {q:?} is not premultiplied");
        }
        // Measured 1.1 at q90 on this image; 3 would be a visibly wrong decode.
        let e = rms(&rgba, &back);
        assert!(e > 0.0 && e < 3.0, "rms {e}");
    }

    #[test]
    fn the_budget_picks_webp_only_where_it_is_smaller_and_within_the_error() {
        let (w, h) = (128u32, 128u32);
        let rgba = impostor_like(w, h);
        let zlib = encode(&rgba, Codec::ZlibRgba).len();
        let loose = choose(&rgba, w, h, Policy::Budgeted { max_rms: 3.0 });
        assert_eq!(loose.codec, Codec::WebpRgba);
        assert!(loose.payload.len() < zlib && loose.rms <= 3.0, "{} bytes (zlib {zlib}), rms {}", loose.payload.len(), loose.rms);
        let back = decode(&loose.payload, loose.codec, w, h).unwrap();
        assert_eq!(rms(&rgba, &back), loose.rms);
        assert!(rgba.chunks_exact(4).zip(back.chunks_exact(4)).all(|(p, q)| p[3] == q[3]), "coverage changed");
        let tighter = choose(&rgba, w, h, Policy::Budgeted { max_rms: loose.rms / 2.0 });
        assert!(tighter.rms <= loose.rms / 2.0 && tighter.payload.len() >= loose.payload.len());
        // Within no budget at all, only an exact coding: WebP lossless where it beats zlib.
        let exact = choose(&rgba, w, h, Policy::Budgeted { max_rms: 0.0 });
        assert_eq!(exact.rms, 0.0);
        assert!(exact.payload.len() <= zlib);
        assert_eq!(decode(&exact.payload, exact.codec, w, h).unwrap(), rgba);
        assert_eq!(choose(&rgba, w, h, Policy::Zlib).payload.len(), zlib);
        assert_eq!(choose(&rgba, w, h, Policy::Raw).payload, rgba);
    }
}
