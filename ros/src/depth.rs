//! A registered depth image, its colour image and the camera's calibration into the organized
//! cloud the pipeline takes, as `depth_image_proc`'s `point_cloud_xyzrgb` node does: pixel
//! (u, v) of depth z is the point `((u − cx) z / fx, (v − cy) z / fy, z)` in the optical frame
//! of the depth camera, coloured by the colour pixel at the same place.
//!
//! Depth: `16UC1` (millimetres, 0 is no depth) or `32FC1` (metres, NaN or 0 is no depth), either
//! byte order. Colour: `rgb8`, `bgr8`, `rgba8`, `bgra8` or `mono8`; a colour image of another
//! size is sampled at the nearest pixel (registered drivers give the same size). The intrinsics
//! are `CameraInfo.k` (the rectified `p` when `k` is all zero), scaled when the calibration was
//! made at another resolution than the depth image's.

use crate::cloud::Cloud;
use crate::msg::{CameraInfo, Image};

/// Why the three messages were not turned into a cloud; [`DepthError::kind`] labels it.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DepthError {
    /// An empty image.
    #[error("empty {0} image")]
    Empty(&'static str),
    /// An encoding this reader does not take.
    #[error("{which} image encoding {encoding:?} is not one of {allowed}")]
    Encoding {
        /// `depth` or `colour`.
        which: &'static str,
        /// The encoding.
        encoding: String,
        /// What is taken.
        allowed: &'static str,
    },
    /// `data` shorter than `step × height`, or `step` shorter than a row.
    #[error("{which} image: {detail}")]
    Size {
        /// `depth` or `colour`.
        which: &'static str,
        /// What is wrong.
        detail: String,
    },
    /// No usable focal length in the calibration.
    #[error("camera info has no usable intrinsics (k = {0:?})")]
    Intrinsics([f64; 4]),
}

impl DepthError {
    /// The counter label of this error.
    pub fn kind(&self) -> &'static str {
        match self {
            DepthError::Empty(_) => "image_empty",
            DepthError::Encoding { .. } => "image_encoding",
            DepthError::Size { .. } => "image_size",
            DepthError::Intrinsics(_) => "camera_info",
        }
    }
}

fn check_size(img: &Image<'_>, which: &'static str, bpp: usize) -> Result<(), DepthError> {
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    if w == 0 || h == 0 {
        return Err(DepthError::Empty(which));
    }
    if w > 1 << 14 || h > 1 << 14 {
        return Err(DepthError::Size {
            which,
            detail: format!("{w} × {h} pixels is too large"),
        });
    }
    if step < w * bpp {
        return Err(DepthError::Size {
            which,
            detail: format!("step {step} shorter than {w} pixels of {bpp} bytes"),
        });
    }
    if img.data.len() < step * h {
        return Err(DepthError::Size {
            which,
            detail: format!("{} bytes, step × height is {}", img.data.len(), step * h),
        });
    }
    Ok(())
}

/// Converts a depth image and its colour image into an organized cloud in the depth camera's
/// optical frame.
pub fn to_point_cloud(
    depth: &Image<'_>,
    colour: &Image<'_>,
    info: &CameraInfo<'_>,
) -> Result<Cloud, DepthError> {
    let millimetres = match depth.encoding.as_ref() {
        "16UC1" | "mono16" => true,
        "32FC1" => false,
        other => {
            return Err(DepthError::Encoding {
                which: "depth",
                encoding: other.to_owned(),
                allowed: "16UC1, 32FC1",
            });
        }
    };
    check_size(depth, "depth", if millimetres { 2 } else { 4 })?;
    // Colour: bytes per pixel and where r, g, b are.
    let (cbpp, order): (usize, [usize; 3]) = match colour.encoding.as_ref() {
        "rgb8" => (3, [0, 1, 2]),
        "bgr8" => (3, [2, 1, 0]),
        "rgba8" => (4, [0, 1, 2]),
        "bgra8" => (4, [2, 1, 0]),
        "mono8" => (1, [0, 0, 0]),
        other => {
            return Err(DepthError::Encoding {
                which: "colour",
                encoding: other.to_owned(),
                allowed: "rgb8, bgr8, rgba8, bgra8, mono8",
            });
        }
    };
    check_size(colour, "colour", cbpp)?;
    let k = info.k.0;
    let (mut fx, mut fy, mut cx, mut cy) = (k[0], k[4], k[2], k[5]);
    if fx == 0.0 && fy == 0.0 {
        let p = info.p.0;
        (fx, fy, cx, cy) = (p[0], p[5], p[2], p[6]);
    }
    if !(fx.is_finite()
        && fy.is_finite()
        && fx > 0.0
        && fy > 0.0
        && cx.is_finite()
        && cy.is_finite())
    {
        return Err(DepthError::Intrinsics([fx, fy, cx, cy]));
    }
    let (w, h) = (depth.width as usize, depth.height as usize);
    if info.width > 0 && info.height > 0 && (info.width as usize != w || info.height as usize != h)
    {
        let (sx, sy) = (
            w as f64 / f64::from(info.width),
            h as f64 / f64::from(info.height),
        );
        (fx, cx) = (fx * sx, (cx + 0.5) * sx - 0.5);
        (fy, cy) = (fy * sy, (cy + 0.5) * sy - 0.5);
    }
    let (cw, ch) = (colour.width as usize, colour.height as usize);
    let big = depth.is_bigendian != 0;
    let mut cloud = Cloud {
        width: w,
        height: h,
        xyz: Vec::with_capacity(w * h),
        rgb: Vec::with_capacity(w * h),
    };
    let (dstep, cstep) = (depth.step as usize, colour.step as usize);
    for v in 0..h {
        let drow = &depth.data[v * dstep..];
        let cv = if ch == h { v } else { v * ch / h };
        let crow = &colour.data[cv * cstep..];
        let yk = (v as f64 - cy) / fy;
        for u in 0..w {
            let z = if millimetres {
                let b = [drow[2 * u], drow[2 * u + 1]];
                let mm = if big {
                    u16::from_be_bytes(b)
                } else {
                    u16::from_le_bytes(b)
                };
                f64::from(mm) * 1e-3
            } else {
                let b = [
                    drow[4 * u],
                    drow[4 * u + 1],
                    drow[4 * u + 2],
                    drow[4 * u + 3],
                ];
                f64::from(if big {
                    f32::from_be_bytes(b)
                } else {
                    f32::from_le_bytes(b)
                })
            };
            cloud.xyz.push(if z.is_finite() && z > 0.0 {
                [((u as f64 - cx) / fx * z) as f32, (yk * z) as f32, z as f32]
            } else {
                [f32::NAN; 3]
            });
            let cu = if cw == w { u } else { u * cw / w };
            let px = &crow[cu * cbpp..];
            cloud.rgb.push([px[order[0]], px[order[1]], px[order[2]]]);
        }
    }
    Ok(cloud)
}
