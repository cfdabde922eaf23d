//! Impostor compression on the way to the browser. zlib of the
//! premultiplied RGBA bytes is lossless and decodes natively in the browser
//! (`DecompressionStream('deflate')`), so a fresh impostor arrives exactly
//! as rendered; raw RGBA is the fallback.

use flate2::{read::ZlibDecoder, write::ZlibEncoder, Compression};
use std::io::{Read, Write};
use trompe_proto::v1::Codec;

/// Compresses premultiplied RGBA for the wire.
pub fn encode(rgba: &[u8], codec: Codec) -> Vec<u8> {
    match codec {
        Codec::ZlibRgba => {
            let mut e = ZlibEncoder::new(Vec::with_capacity(rgba.len() / 4), Compression::new(6));
            e.write_all(rgba).expect("writing to memory");
            e.finish().expect("writing to memory")
        }
        Codec::RawRgba | Codec::Unspecified => rgba.to_vec(),
    }
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DecodeError {
    #[error("impostor payload is not valid zlib data: {0}")]
    Corrupt(String),
    #[error("impostor payload holds {got} bytes, but {width}x{height} RGBA needs {want}")]
    Size { got: usize, want: usize, width: u32, height: u32 },
}

/// The inverse of [`encode`], checking the size (what the browser does).
pub fn decode(payload: &[u8], codec: Codec, width: u32, height: u32) -> Result<Vec<u8>, DecodeError> {
    let bytes = match codec {
        Codec::ZlibRgba => {
            let mut out = Vec::new();
            ZlibDecoder::new(payload).read_to_end(&mut out).map_err(|e| DecodeError::Corrupt(e.to_string()))?;
            out
        }
        Codec::RawRgba | Codec::Unspecified => payload.to_vec(),
    };
    let want = width as usize * height as usize * 4;
    if bytes.len() != want {
        return Err(DecodeError::Size { got: bytes.len(), want, width, height });
    }
    Ok(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zlib_round_trips_and_shrinks_an_impostor_like_image() {
        // Transparent surround, smooth interior: what an impostor looks like.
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
    }
}
