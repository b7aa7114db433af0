//! Texture decoding and the linear mean the solver uses as reflectance.

use std::path::Path;

use glam::Vec3;

use crate::model::Texture;

/// Largest texture accepted, in texels, to keep a corrupted header from
/// asking for gigabytes.
const MAX_TEXELS: u64 = 1 << 26;

/// Reads and decodes an image file.
pub(crate) fn load_texture_file(path: &Path) -> Result<Texture, String> {
    let bytes = std::fs::read(path).map_err(|e| e.to_string())?;
    decode_texture(&bytes, path.display().to_string())
}

/// Decodes PNG or JPEG bytes and computes the mean linear colour.
pub(crate) fn decode_texture(bytes: &[u8], source: String) -> Result<Texture, String> {
    let reader = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| e.to_string())?;
    let (w, h) = reader.into_dimensions().map_err(|e| e.to_string())?;
    if (w as u64) * (h as u64) > MAX_TEXELS {
        return Err(format!("{w}x{h} texels is more than the {MAX_TEXELS} allowed"));
    }
    let img = image::load_from_memory(bytes).map_err(|e| e.to_string())?.to_rgba8();
    let mean_linear = mean_linear(img.as_raw());
    Ok(Texture {
        source,
        width: img.width(),
        height: img.height(),
        rgba8: img.into_raw(),
        mean_linear,
    })
}

/// sRGB transfer function, decoded.
pub fn srgb_to_linear(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

fn mean_linear(rgba: &[u8]) -> Vec3 {
    let lut: Vec<f64> = (0..256).map(|i| srgb_to_linear(i as f32 / 255.0) as f64).collect();
    let mut sum = [0f64; 3];
    let mut n = 0u64;
    for px in rgba.chunks_exact(4) {
        for c in 0..3 {
            sum[c] += lut[px[c] as usize];
        }
        n += 1;
    }
    if n == 0 {
        return Vec3::ZERO;
    }
    Vec3::new(
        (sum[0] / n as f64) as f32,
        (sum[1] / n as f64) as f32,
        (sum[2] / n as f64) as f32,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mean_is_taken_in_linear_space() {
        // Half black, half white sRGB: the linear mean is 0.5, not sRGB 0.5.
        let px = [0u8, 0, 0, 255, 255, 255, 255, 255];
        let m = mean_linear(&px);
        assert!((m.x - 0.5).abs() < 1e-6);
        assert!((srgb_to_linear(0.5) - 0.214).abs() < 1e-3);
    }
}
