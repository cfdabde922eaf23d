//! The images renders make: RGBA8 texels, rows top to bottom, with window
//! glass alongside where there is any.

use std::path::Path;

/// An RGBA8 image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    pub width: u32,
    pub height: u32,
    pub rgba: Vec<u8>,
    /// Where an impostor shows window glass: per texel, RGBA8, the glass
    /// fraction g and the glass's unit normal n as g (n * 0.5 + 0.5) (the
    /// layout of ImpostorUpdate.reflectance); None where there is no glass.
    pub reflectance: Option<Vec<u8>>,
}

#[derive(Debug, thiserror::Error)]
pub enum ImageError {
    #[error("could not write {path}: {source}")]
    Io { path: String, source: std::io::Error },
    #[error("could not encode {path} as PNG: {source}")]
    Png { path: String, source: png::EncodingError },
}

impl Image {
    pub fn write_png(&self, path: &Path) -> Result<(), ImageError> {
        let name = path.display().to_string();
        let file = std::fs::File::create(path).map_err(|source| ImageError::Io { path: name.clone(), source })?;
        let mut enc = png::Encoder::new(std::io::BufWriter::new(file), self.width, self.height);
        enc.set_color(png::ColorType::Rgba);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header().map_err(|source| ImageError::Png { path: name.clone(), source })?;
        w.write_image_data(&self.rgba).map_err(|source| ImageError::Png { path: name, source })
    }

    /// Covered texels (alpha > 0).
    pub fn covered(&self) -> usize {
        self.rgba.chunks_exact(4).filter(|p| p[3] > 0).count()
    }
}
