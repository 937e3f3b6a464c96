//! A picture of a segmented organized frame: each object in its own colour over a dimmed grey
//! copy of the camera image, floor in dark blue, points beyond range darker grey, missing pixels
//! black. For `inspect --preview`.

use crate::cloud::PointCloud;
use std::io::Write;

/// Error writing a preview.
#[derive(Debug, thiserror::Error)]
pub enum PreviewError {
    /// Only depth-image-shaped clouds have a picture.
    #[error("a preview needs an organized cloud (height > 1), this one is {width}×{height}")]
    Unorganized {
        /// Cloud width.
        width: usize,
        /// Cloud height.
        height: usize,
    },
    /// PNG encoding failed.
    #[error("PNG encoding: {0}")]
    Png(#[from] png::EncodingError),
}

/// A distinct, saturated colour for object `k` (golden-angle hue steps).
pub fn object_colour(k: usize) -> [u8; 3] {
    let h = (k as f64 * 137.507_764).rem_euclid(360.0) / 60.0;
    let x = 1.0 - (h.rem_euclid(2.0) - 1.0).abs();
    let (r, g, b) = match h as u32 {
        0 => (1.0, x, 0.0),
        1 => (x, 1.0, 0.0),
        2 => (0.0, 1.0, x),
        3 => (0.0, x, 1.0),
        4 => (x, 0.0, 1.0),
        _ => (1.0, 0.0, x),
    };
    [r, g, b].map(|c: f64| (55.0 + 200.0 * c) as u8)
}

/// RGB pixels of the preview: `objects` are index lists, `kept` marks the non-floor points;
/// points deeper than `max_range_m` (0: no limit) were dropped for range, not as floor, and are
/// drawn dark grey.
pub fn render(
    cloud: &PointCloud,
    kept: &[bool],
    objects: &[Vec<u32>],
    max_range_m: f64,
) -> Result<Vec<u8>, PreviewError> {
    let max_z = if max_range_m > 0.0 {
        max_range_m as f32
    } else {
        f32::INFINITY
    };
    if !cloud.is_organized() {
        return Err(PreviewError::Unorganized {
            width: cloud.width,
            height: cloud.height,
        });
    }
    let mut px = vec![0u8; cloud.len() * 3];
    for (i, (p, c)) in cloud.xyz.iter().zip(&cloud.rgb).enumerate() {
        if !crate::cloud::is_finite(p) {
            continue;
        }
        let grey = ((c[0] as u32 * 3 + c[1] as u32 * 6 + c[2] as u32) / 10 * 2 / 5) as u8;
        let out = if kept.get(i).copied().unwrap_or(true) {
            [grey; 3]
        } else if p[2] > max_z {
            [grey / 3; 3]
        } else {
            [grey / 2, grey / 2, 90]
        };
        px[i * 3..i * 3 + 3].copy_from_slice(&out);
    }
    for (k, obj) in objects.iter().enumerate() {
        let colour = object_colour(k);
        for &i in obj {
            if let Some(slot) = px.get_mut(i as usize * 3..i as usize * 3 + 3) {
                slot.copy_from_slice(&colour);
            }
        }
    }
    Ok(px)
}

/// Writes the preview as an 8-bit RGB PNG.
pub fn write_png(
    out: impl Write,
    cloud: &PointCloud,
    kept: &[bool],
    objects: &[Vec<u32>],
    max_range_m: f64,
) -> Result<(), PreviewError> {
    let px = render(cloud, kept, objects, max_range_m)?;
    encode_rgb(out, cloud.width, cloud.height, &px)
}

/// Encodes `w × h` 8-bit RGB pixels as a PNG.
fn encode_rgb(out: impl Write, w: usize, h: usize, px: &[u8]) -> Result<(), PreviewError> {
    let mut enc = png::Encoder::new(out, w as u32, h as u32);
    enc.set_color(png::ColorType::Rgb);
    enc.set_depth(png::BitDepth::Eight);
    let mut writer = enc.write_header()?;
    writer.write_image_data(px)?;
    writer.finish()?;
    Ok(())
}

/// Writes a labelled organized frame as a PNG twice as wide: the colour image on the left, and on
/// the right each label (ground-truth object id) in its own colour, label 0 dark grey, missing
/// pixels black.
pub fn write_labels_png(out: impl Write, cloud: &PointCloud) -> Result<(), PreviewError> {
    if !cloud.is_organized() {
        return Err(PreviewError::Unorganized {
            width: cloud.width,
            height: cloud.height,
        });
    }
    let (w, h) = (cloud.width, cloud.height);
    let mut px = vec![0u8; w * 2 * h * 3];
    for v in 0..h {
        for u in 0..w {
            let i = v * w + u;
            let finite = crate::cloud::is_finite(&cloud.xyz[i]);
            let left = (v * 2 * w + u) * 3;
            let right = (v * 2 * w + w + u) * 3;
            if finite {
                px[left..left + 3].copy_from_slice(&cloud.rgb[i]);
                let label = cloud
                    .labels
                    .as_ref()
                    .and_then(|l| l.get(i))
                    .copied()
                    .unwrap_or(0);
                let c = if label == 0 {
                    [60, 60, 60]
                } else {
                    object_colour(label as usize)
                };
                px[right..right + 3].copy_from_slice(&c);
            }
        }
    }
    encode_rgb(out, 2 * w, h, &px)
}
