//! What an image costs on the wire, and the codec comparison the paper's
//! sec. 4.4.2 plans (uncompressed, run-length, entropy-coded, lossy) over
//! the impostors a bench run rendered. [`wire_bytes`] is what the gateway
//! sends for an image at its default policy (`trompe serve --codec auto`:
//! per image the smallest of zlib and WebP within the error budget of
//! `gateway/src/codec.rs`); screen-shipped frames go through the same
//! function, so both sides of a ratio use the same codec family.

use serde::Serialize;
use std::time::Instant;
use trompe_gateway::codec::{self, Encoded, Policy, WebpMode, DEFAULT_MAX_RMS};
use trompe_proto::v1::Codec;
use trompe_render::Image;

/// The gateway's default policy.
pub const GATEWAY_POLICY: Policy = Policy::Budgeted { max_rms: DEFAULT_MAX_RMS };

/// Bytes on the wire for an image as the gateway sends it: its texels at
/// [`GATEWAY_POLICY`], its glass reflectance (where there is glass) lossless.
pub fn wire_bytes(img: &Image) -> u64 {
    let texels = codec::choose(&img.rgba, img.width, img.height, GATEWAY_POLICY).payload.len();
    let glass = img.reflectance.as_deref().map_or(0, |r| codec::encode(r, GATEWAY_POLICY.lossless()).len());
    (texels + glass) as u64
}

/// Run-length coding of RGBA texels, PackBits-like on whole texels: a
/// byte n < 128 followed by one texel repeated n + 1 times, or 128 + n
/// followed by n + 1 literal texels.
pub fn run_length(rgba: &[u8]) -> Vec<u8> {
    let texels: Vec<&[u8]> = rgba.chunks_exact(4).collect();
    let mut out = Vec::with_capacity(rgba.len() / 4);
    let mut i = 0;
    while i < texels.len() {
        let mut run = 1;
        while i + run < texels.len() && run < 128 && texels[i + run] == texels[i] {
            run += 1;
        }
        if run > 1 {
            out.push((run - 1) as u8);
            out.extend_from_slice(texels[i]);
            i += run;
            continue;
        }
        let start = i;
        while i < texels.len() && i - start < 128 && (i + 1 >= texels.len() || texels[i + 1] != texels[i]) {
            i += 1;
        }
        let n = (i - start).max(1);
        i = start + n;
        out.push(128 + (n - 1) as u8);
        for t in &texels[start..start + n] {
            out.extend_from_slice(t);
        }
    }
    out
}

/// The inverse of [`run_length`].
pub fn run_length_decode(coded: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut i = 0;
    while i < coded.len() {
        let n = (coded[i] & 127) as usize + 1;
        if coded[i] < 128 {
            for _ in 0..n {
                out.extend_from_slice(&coded[i + 1..i + 5]);
            }
            i += 5;
        } else {
            out.extend_from_slice(&coded[i + 1..i + 1 + 4 * n]);
            i += 1 + 4 * n;
        }
    }
    out
}

/// One codec's row of the comparison.
#[derive(Clone, Debug, Serialize)]
pub struct CodecRow {
    pub codec: String,
    pub impostors: usize,
    pub bytes_per_impostor: f64,
    /// Raw bytes over this codec's.
    pub compression_ratio: f64,
    /// What decoding adds, RMS over the premultiplied RGBA (0..255):
    /// the mean over impostors, and the largest.
    pub added_rms_mean: f64,
    pub added_rms_max: f64,
    pub encode_ms_per_impostor: f64,
    /// Measured in the browser by `e2e/codec.spec.ts` only (its log line),
    /// not here: null.
    pub browser_decode_ms_per_impostor: Option<f64>,
}

/// The fixed lossy quality of the comparison's plain WebP row (the
/// gateway's own pick searches the quality per impostor).
const FIXED_QUALITY: f32 = 90.0;

/// Every codec over `images` (each encoded one at a time on this thread, so
/// the times are one core's).
pub fn codec_table(images: &[&Image]) -> Vec<CodecRow> {
    let lossless = |f: fn(&[u8]) -> Vec<u8>| {
        move |img: &Image| Encoded { codec: Codec::RawRgba, payload: f(&img.rgba), rms: 0.0, alpha_exact: true, webp: None }
    };
    let webp = |mode: WebpMode| {
        move |img: &Image| codec::webp_attempt(&img.rgba, img.width, img.height, mode).expect("libwebp encodes every impostor")
    };
    type Coder<'a> = Box<dyn Fn(&Image) -> Encoded + 'a>;
    let coders: Vec<(String, Coder)> = vec![
        ("raw".into(), Box::new(lossless(|b| b.to_vec()))),
        ("rle".into(), Box::new(lossless(run_length))),
        ("zlib".into(), Box::new(lossless(|b| codec::encode(b, Codec::ZlibRgba)))),
        ("webp-lossless".into(), Box::new(webp(WebpMode::Lossless))),
        ("webp-near-lossless-60".into(), Box::new(webp(WebpMode::NearLossless(60)))),
        (format!("webp-lossy-q{FIXED_QUALITY}"), Box::new(webp(WebpMode::Lossy(FIXED_QUALITY)))),
        (
            format!("gateway-auto-rms-{DEFAULT_MAX_RMS}"),
            Box::new(|img: &Image| codec::choose(&img.rgba, img.width, img.height, GATEWAY_POLICY)),
        ),
    ];
    let raw: f64 = images.iter().map(|i| i.rgba.len() as f64).sum();
    coders
        .into_iter()
        .map(|(name, coder)| {
            let (mut bytes, mut rms_sum, mut rms_max) = (0.0, 0.0, 0.0f64);
            let t0 = Instant::now();
            for img in images {
                let e = coder(img);
                bytes += e.payload.len() as f64;
                rms_sum += e.rms;
                rms_max = rms_max.max(e.rms);
            }
            let n = images.len().max(1) as f64;
            CodecRow {
                codec: name,
                impostors: images.len(),
                bytes_per_impostor: bytes / n,
                compression_ratio: raw / bytes.max(1.0),
                added_rms_mean: rms_sum / n,
                added_rms_max: rms_max,
                encode_ms_per_impostor: t0.elapsed().as_secs_f64() * 1e3 / n,
                browser_decode_ms_per_impostor: None,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_length_round_trips_runs_and_literals() {
        let mut rgba = vec![0u8; 4 * 300];
        for (k, t) in rgba.chunks_exact_mut(4).enumerate().skip(200) {
            t.copy_from_slice(&[k as u8, 1, 2, 255]);
        }
        let coded = run_length(&rgba);
        // 200 clear texels in two runs (10 bytes), 100 distinct ones (1 + 400).
        assert_eq!(coded.len(), 10 + 401);
        assert_eq!(run_length_decode(&coded), rgba);
        assert_eq!(run_length_decode(&run_length(&[])), Vec::<u8>::new());
        let one = [9u8, 8, 7, 6];
        assert_eq!(run_length_decode(&run_length(&one)), one);
    }

    #[test]
    fn the_table_has_every_codec_and_the_lossless_ones_add_nothing() {
        let (w, h) = (48u32, 32u32);
        let mut rgba = vec![0u8; (w * h * 4) as usize];
        for (k, t) in rgba.chunks_exact_mut(4).enumerate() {
            let on = (k as u32 % w) > 8;
            let texel = if on { [(k % 97) as u8, 60, 40, 255] } else { [0, 0, 0, 0] };
            t.copy_from_slice(&texel);
        }
        let img = Image { width: w, height: h, rgba, reflectance: None };
        let table = codec_table(&[&img, &img]);
        assert_eq!(table.len(), 7);
        for r in &table {
            assert_eq!(r.impostors, 2);
            assert!(r.bytes_per_impostor > 0.0 && r.encode_ms_per_impostor >= 0.0, "{r:?}");
        }
        for name in ["raw", "rle", "zlib", "webp-lossless"] {
            let r = table.iter().find(|r| r.codec == name).unwrap();
            assert_eq!(r.added_rms_max, 0.0, "{name}");
        }
        assert_eq!(table[0].bytes_per_impostor, (w * h * 4) as f64);
        let auto = table.last().unwrap();
        assert!(auto.added_rms_max <= DEFAULT_MAX_RMS);
        assert!(auto.bytes_per_impostor <= table[2].bytes_per_impostor, "the gateway's pick is never larger than zlib");
    }
}
