//! Shared plotting support: the embedded font and atomic PNG output.

use std::path::Path;

use crate::Error;

static FONT: &[u8] = include_bytes!("../../assets/fonts/DejaVuSans.ttf");

/// Registers the embedded DejaVu Sans as "sans-serif" (once).
pub fn fonts() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let _ = plotters::style::register_font("sans-serif", plotters::style::FontStyle::Normal, FONT);
    });
}

/// Encodes an RGB buffer as PNG and writes it atomically.
pub fn write_png(path: &Path, rgb: &[u8], w: u32, h: u32) -> Result<(), Error> {
    let mut bytes = Vec::new();
    {
        let mut e = png::Encoder::new(&mut bytes, w, h);
        e.set_color(png::ColorType::Rgb);
        e.set_depth(png::BitDepth::Eight);
        let mut enc = e.write_header().map_err(|e| Error::Internal(format!("png: {e}")))?;
        enc.write_image_data(rgb).map_err(|e| Error::Internal(format!("png: {e}")))?;
    }
    crate::app::output::write_atomic(path, &bytes)
}
