//! Video screen shipping, as Pixel Streaming does it: every display frame
//! rendered whole and streamed as H.264 (OpenH264, built from source by
//! the `openh264` crate) at a constant bitrate. The bench encodes a window
//! of consecutive display frames of a path at each bitrate of a sweep,
//! decodes them, and measures what the codec adds to each frame (RMS over
//! RGB, 0..255, against the frame as rendered); a shipped frame's error
//! against the converged reference is then the renderer's sampling noise
//! and the codec's added error in quadrature. The bitrate whose error
//! equals the impostors' is interpolated on that curve.

use anyhow::{ensure, Context, Result};
use openh264::decoder::Decoder;
use openh264::encoder::{BitRate, Encoder, EncoderConfig, FrameRate, RateControlMode};
use openh264::formats::{RgbaSliceU8, YUVBuffer};
use openh264::OpenH264API;
use serde::Serialize;
use trompe_render::Image;

/// Bitrates swept at 1024x768, in Mbit/s; other sizes scale them by their
/// pixel count (Pixel Streaming ships 1080p at 5 to 12 Mbit/s).
pub const SWEEP_MBIT_S_AT_1024X768: [f64; 8] = [0.25, 0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0];

/// One bitrate of the sweep.
#[derive(Clone, Debug, Serialize)]
pub struct VideoPoint {
    pub mbit_s: f64,
    /// Bytes the encoder wrote per frame of the window.
    pub bytes_per_frame: f64,
    /// What decoding adds to the rendered frames, RMS over RGB (0..255).
    pub codec_rms: f64,
    /// That in quadrature with the renderer's sampling noise: the shipped
    /// frames' estimated error against the converged reference.
    pub rms: f64,
}

/// The sweep and its equal-error point.
#[derive(Clone, Debug, Serialize)]
pub struct VideoShipping {
    pub frames: usize,
    pub fps: f64,
    pub width: u32,
    pub height: u32,
    pub sweep: Vec<VideoPoint>,
    /// The bitrate whose error equals `target_rms`, the bytes per frame
    /// the encoder wrote there (under the bitrate where its rate control
    /// saturates), and the error there.
    pub mbit_s_at_equal_error: f64,
    pub bytes_per_frame_at_equal_error: f64,
    pub rms_at_equal_error: f64,
    pub target_rms: f64,
    /// False where the target lies outside the sweep: the nearest end is taken.
    pub equal_error_on_curve: bool,
}

/// Encodes and decodes `frames` (consecutive display frames at `fps`) at
/// `mbit_s`; returns the bytes per frame and the mean RMS over RGB the codec adds.
pub fn encode_at(frames: &[&Image], fps: f64, mbit_s: f64) -> Result<(f64, f64)> {
    ensure!(!frames.is_empty(), "no frames to encode");
    let (w, h) = (frames[0].width as usize, frames[0].height as usize);
    ensure!(w % 2 == 0 && h % 2 == 0, "H.264 with 4:2:0 chroma needs an even frame size, not {w}x{h}");
    let config = EncoderConfig::new()
        .bitrate(BitRate::from_bps((mbit_s * 1e6) as u32))
        .max_frame_rate(FrameRate::from_hz(fps as f32))
        .rate_control_mode(RateControlMode::Bitrate)
        .skip_frames(false);
    let mut encoder = Encoder::with_api_config(OpenH264API::from_source(), config).context("starting the H.264 encoder")?;
    let mut decoder = Decoder::new().context("starting the H.264 decoder")?;
    let (mut bytes, mut sum) = (0usize, 0.0);
    let mut rgb = vec![0u8; w * h * 3];
    for f in frames {
        ensure!((f.width as usize, f.height as usize) == (w, h), "frames of different sizes");
        let yuv = YUVBuffer::from_rgba8_source(RgbaSliceU8::new(&f.rgba, (w, h)));
        let packet = encoder.encode(&yuv).context("H.264 encoding")?.to_vec();
        bytes += packet.len();
        let decoded = decoder.decode(&packet).context("H.264 decoding")?.context("the decoder gave no frame for a packet")?;
        decoded.write_rgb8(&mut rgb);
        sum += rms_rgb(&f.rgba, &rgb);
    }
    Ok((bytes as f64 / frames.len() as f64, sum / frames.len() as f64))
}

fn rms_rgb(rgba: &[u8], rgb: &[u8]) -> f64 {
    let sq: u64 = rgba
        .chunks_exact(4)
        .zip(rgb.chunks_exact(3))
        .map(|(a, b)| (0..3).map(|c| (a[c] as i64 - b[c] as i64).pow(2) as u64).sum::<u64>())
        .sum();
    (sq as f64 / rgb.len().max(1) as f64).sqrt()
}

/// The sweep over `frames`, and the bitrate at which shipped frames
/// (sampling noise `noise_rms`, the full re-render's) show `target_rms`.
pub fn video_shipping(frames: &[&Image], fps: f64, noise_rms: f64, target_rms: f64) -> Result<VideoShipping> {
    let (width, height) = (frames[0].width, frames[0].height);
    let scale = (width * height) as f64 / (1024.0 * 768.0);
    let mut sweep = Vec::new();
    for m in SWEEP_MBIT_S_AT_1024X768 {
        let mbit_s = m * scale;
        let (bytes_per_frame, codec_rms) = encode_at(frames, fps, mbit_s)?;
        let rms = (noise_rms * noise_rms + codec_rms * codec_rms).sqrt();
        sweep.push(VideoPoint { mbit_s, bytes_per_frame, codec_rms, rms });
    }
    let at = equal_error(&sweep, target_rms);
    Ok(VideoShipping {
        frames: frames.len(),
        fps,
        width,
        height,
        sweep,
        mbit_s_at_equal_error: at.mbit_s,
        bytes_per_frame_at_equal_error: at.bytes_per_frame,
        rms_at_equal_error: at.rms,
        target_rms,
        equal_error_on_curve: at.on_curve,
    })
}

/// Where the sweep's error crosses a target.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Crossing {
    mbit_s: f64,
    bytes_per_frame: f64,
    rms: f64,
    on_curve: bool,
}

/// Interpolates the bitrate and the bytes (on their logarithms) where the
/// error, falling with bitrate, crosses `target`; the sweep's nearest end
/// where it does not.
fn equal_error(sweep: &[VideoPoint], target: f64) -> Crossing {
    let lerp_log = |a: f64, b: f64, s: f64| (a.ln() + s * (b.ln() - a.ln())).exp();
    for w in sweep.windows(2) {
        let (a, b) = (&w[0], &w[1]);
        if a.rms >= target && target >= b.rms {
            let s = if a.rms > b.rms { (a.rms - target) / (a.rms - b.rms) } else { 0.0 };
            let (mbit_s, bytes_per_frame) = (lerp_log(a.mbit_s, b.mbit_s, s), lerp_log(a.bytes_per_frame, b.bytes_per_frame, s));
            return Crossing { mbit_s, bytes_per_frame, rms: target, on_curve: true };
        }
    }
    let end = if target > sweep[0].rms { &sweep[0] } else { &sweep[sweep.len() - 1] };
    Crossing { mbit_s: end.mbit_s, bytes_per_frame: end.bytes_per_frame, rms: end.rms, on_curve: false }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: u32, h: u32, shift: u32) -> Image {
        let mut rgba = vec![255u8; (w * h * 4) as usize];
        for (k, t) in rgba.chunks_exact_mut(4).enumerate() {
            let (x, y) = (k as u32 % w + shift, k as u32 / w);
            t[0] = (x * 3 % 256) as u8;
            t[1] = (y * 5 % 256) as u8;
            t[2] = ((x ^ y) % 256) as u8;
        }
        Image { width: w, height: h, rgba, reflectance: None }
    }

    #[test]
    fn more_bitrate_means_more_bytes_and_less_error() {
        let frames: Vec<Image> = (0..8).map(|s| frame(64, 48, s)).collect();
        let refs: Vec<&Image> = frames.iter().collect();
        let (low_bytes, low_rms) = encode_at(&refs, 30.0, 0.05).unwrap();
        let (high_bytes, high_rms) = encode_at(&refs, 30.0, 2.0).unwrap();
        assert!(high_bytes > low_bytes && high_rms < low_rms, "{low_bytes} B {low_rms} RMS, then {high_bytes} B {high_rms} RMS");
        assert!(high_rms < 8.0, "a high bitrate decodes close to its input: {high_rms}");
        let odd = frame(63, 48, 0);
        assert!(encode_at(&[&odd], 30.0, 1.0).unwrap_err().to_string().contains("63x48"));
    }

    #[test]
    fn the_equal_error_point_lies_between_the_bitrates_that_bracket_it() {
        let p = |mbit_s: f64, rms: f64| VideoPoint { mbit_s, bytes_per_frame: 100.0 * mbit_s, codec_rms: 0.0, rms };
        let sweep = [p(1.0, 6.0), p(2.0, 4.0), p(4.0, 3.0)];
        let c = equal_error(&sweep, 5.0);
        assert!(c.on_curve && c.rms == 5.0 && (c.mbit_s - 2f64.sqrt()).abs() < 1e-9, "{c:?}");
        assert!((c.bytes_per_frame - 100.0 * 2f64.sqrt()).abs() < 1e-9, "{c:?}");
        assert_eq!(equal_error(&sweep, 9.0), Crossing { mbit_s: 1.0, bytes_per_frame: 100.0, rms: 6.0, on_curve: false });
        assert_eq!(equal_error(&sweep, 1.0), Crossing { mbit_s: 4.0, bytes_per_frame: 400.0, rms: 3.0, on_curve: false });
    }
}
