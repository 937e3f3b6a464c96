//! Colour spaces (thesis §2.2). HSV is the thesis's choice, used in its *cartesian* form
//! `(S·cos H, S·sin H, V)` so that hues near 0 and near 2π, which are the same colour, are near
//! each other and means, variances and distances are meaningful. RGB mean, the 4-MSB
//! histogram-peak RGB (§2.2, Fig. 2.4) and YCbCr are kept for comparison.

use std::f64::consts::TAU;

/// A colour space in which an object's mean colour can be computed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ColourSpace {
    /// HSV in cartesian form: S·cos H, S·sin H, V, each within [-1, 1] (thesis §2.2-2.3).
    HsvCartesian,
    /// Mean of r, g, b in [0, 1].
    Rgb,
    /// Per channel, the peak of the 16-bin histogram of the 4 most significant bits, as a bin
    /// centre in [0, 1] (§2.2, Fig. 2.4: robust to exposure).
    RgbHistogramPeak,
    /// ITU-R BT.601 full-range Y, Cb, Cr in [0, 1].
    YCbCr,
}

/// HSV of an 8-bit RGB colour: hue in [0, 2π), saturation and value in [0, 1].
#[inline]
pub fn rgb_to_hsv(rgb: [u8; 3]) -> [f64; 3] {
    let [r, g, b] = rgb.map(|c| c as f64 / 255.0);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let delta = max - min;
    let s = if max > 0.0 { delta / max } else { 0.0 };
    let h = if delta <= 0.0 {
        0.0
    } else if max == r {
        ((g - b) / delta).rem_euclid(6.0)
    } else if max == g {
        (b - r) / delta + 2.0
    } else {
        (r - g) / delta + 4.0
    };
    [(h / 6.0 * TAU).rem_euclid(TAU), s, max]
}

/// HSV in cartesian form `(S·cos H, S·sin H, V)`.
#[inline]
pub fn hsv_cartesian(rgb: [u8; 3]) -> [f64; 3] {
    let [h, s, v] = rgb_to_hsv(rgb);
    let (sin, cos) = h.sin_cos();
    [s * cos, s * sin, v]
}

/// Sine of `u ∈ [-π/2, π/2]` (Taylor to u⁹; error < 4·10⁻⁶).
#[inline(always)]
fn sin_poly(u: f32) -> f32 {
    let u2 = u * u;
    u * (1.0
        + u2 * (-1.0 / 6.0 + u2 * (1.0 / 120.0 + u2 * (-1.0 / 5040.0 + u2 * (1.0 / 362_880.0)))))
}

/// Cosine of `u ∈ [-π/2, π/2]` (Taylor to u¹⁰; error < 5·10⁻⁷).
#[inline(always)]
fn cos_poly(u: f32) -> f32 {
    let u2 = u * u;
    1.0 + u2
        * (-0.5
            + u2 * (1.0 / 24.0
                + u2 * (-1.0 / 720.0 + u2 * (1.0 / 40_320.0 + u2 * (-1.0 / 3_628_800.0)))))
}

/// [`hsv_cartesian`] for a block of colours, written into `out` (one `[x, y, v]` per colour),
/// with no branch and no table: the sector of the hue is chosen by selects and its cosine and
/// sine come from polynomials, so the loop vectorises. This is the feature extraction's inner
/// loop; it agrees with [`hsv_cartesian`] to about 10⁻⁵.
pub fn hsv_cartesian_block(colours: &[[u8; 3]], out: &mut Vec<[f32; 3]>) {
    use std::f32::consts::FRAC_PI_2;
    out.clear();
    out.extend(colours.iter().map(|c| {
        let [r, g, b] = c.map(|x| x as f32);
        let max = r.max(g).max(b);
        let min = r.min(g).min(b);
        let delta = max - min;
        let inv_delta = if delta > 0.0 { 1.0 / delta } else { 0.0 };
        let h_r = (g - b) * inv_delta;
        let h_r = if h_r < 0.0 { h_r + 6.0 } else { h_r };
        let h_g = (b - r) * inv_delta + 2.0;
        let h_b = (r - g) * inv_delta + 4.0;
        let h6 = if max == r {
            h_r
        } else if max == g {
            h_g
        } else {
            h_b
        };
        // θ = h6·π/3 ∈ [0, 2π); with u = θ/2 − π/2 ∈ [−π/2, π/2):
        // cos θ = 1 − 2·cos²u and sin θ = −2·sin u·cos u.
        let u = h6 * (std::f32::consts::PI / 6.0) - FRAC_PI_2;
        let (su, cu) = (sin_poly(u), cos_poly(u));
        let s = if max > 0.0 { delta / max } else { 0.0 };
        [
            s * (1.0 - 2.0 * cu * cu),
            s * (-2.0 * su * cu),
            max * (1.0 / 255.0),
        ]
    }));
}

/// YCbCr (BT.601, full range) in [0, 1].
#[inline]
pub fn rgb_to_ycbcr(rgb: [u8; 3]) -> [f64; 3] {
    let [r, g, b] = rgb.map(|c| c as f64 / 255.0);
    let y = 0.299 * r + 0.587 * g + 0.114 * b;
    [y, 0.5 + (b - y) / 1.772, 0.5 + (r - y) / 1.402]
}

/// Mean colour of `colours` in `space`; `None` for an empty set.
pub fn mean_colour(
    space: ColourSpace,
    colours: impl IntoIterator<Item = [u8; 3]>,
) -> Option<[f64; 3]> {
    let mut n = 0usize;
    let mut sum = [0.0f64; 3];
    let mut hist = [[0usize; 16]; 3];
    for c in colours {
        n += 1;
        let v = match space {
            ColourSpace::HsvCartesian => hsv_cartesian(c),
            ColourSpace::Rgb => c.map(|x| x as f64 / 255.0),
            ColourSpace::YCbCr => rgb_to_ycbcr(c),
            ColourSpace::RgbHistogramPeak => {
                for k in 0..3 {
                    hist[k][(c[k] >> 4) as usize] += 1;
                }
                continue;
            }
        };
        for k in 0..3 {
            sum[k] += v[k];
        }
    }
    if n == 0 {
        return None;
    }
    Some(match space {
        ColourSpace::RgbHistogramPeak => hist.map(|h| {
            // Lowest bin among equal peaks, so the result is deterministic.
            let (bin, _) =
                h.iter().enumerate().fold(
                    (0, 0),
                    |best, (i, &c)| if c > best.1 { (i, c) } else { best },
                );
            (bin as f64 * 16.0 + 8.0) / 255.0
        }),
        _ => sum.map(|s| s / n as f64),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn primary_hues() {
        let close = |a: [f64; 3], b: [f64; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-9);
        assert!(close(rgb_to_hsv([255, 0, 0]), [0.0, 1.0, 1.0]));
        assert!(close(rgb_to_hsv([0, 255, 0]), [TAU / 3.0, 1.0, 1.0]));
        assert!(close(rgb_to_hsv([0, 0, 255]), [2.0 * TAU / 3.0, 1.0, 1.0]));
        assert!(close(rgb_to_hsv([0, 0, 0]), [0.0, 0.0, 0.0]));
        assert!(close(
            rgb_to_hsv([128, 128, 128]),
            [0.0, 0.0, 128.0 / 255.0]
        ));
    }

    #[test]
    fn hue_near_zero_and_near_two_pi_are_near_in_cartesian_form() {
        // Slightly yellowish red (H ≈ 0.02 rad) and slightly purplish red (H ≈ 2π − 0.02).
        let a = rgb_to_hsv([255, 5, 0]);
        let b = rgb_to_hsv([255, 0, 5]);
        assert!(a[0] < 0.1 && b[0] > TAU - 0.1, "hues {} {}", a[0], b[0]);
        let (ca, cb) = (hsv_cartesian([255, 5, 0]), hsv_cartesian([255, 0, 5]));
        let d =
            ((ca[0] - cb[0]).powi(2) + (ca[1] - cb[1]).powi(2) + (ca[2] - cb[2]).powi(2)).sqrt();
        assert!(d < 0.05, "cartesian distance {d}");
    }

    #[test]
    fn block_hsv_agrees_with_exact_on_all_hues() {
        let mut colours = Vec::new();
        for r in (0..=255).step_by(3) {
            for g in (0..=255).step_by(5) {
                for b in (0..=255).step_by(7) {
                    colours.push([r as u8, g as u8, b as u8]);
                }
            }
        }
        let mut out = Vec::new();
        hsv_cartesian_block(&colours, &mut out);
        let mut worst = 0.0f64;
        for (c, f) in colours.iter().zip(&out) {
            let e = hsv_cartesian(*c);
            for k in 0..3 {
                worst = worst.max((e[k] - f[k] as f64).abs());
            }
        }
        assert!(worst < 1e-5, "worst difference {worst}");
    }

    #[test]
    fn histogram_peak_ignores_exposure_outliers() {
        let mut colours = vec![[200u8, 40, 40]; 80];
        colours.extend(vec![[255u8, 255, 255]; 20]);
        let peak = mean_colour(ColourSpace::RgbHistogramPeak, colours.clone()).unwrap_or_default();
        assert!((peak[0] - (12.0 * 16.0 + 8.0) / 255.0).abs() < 1e-12);
        let mean = mean_colour(ColourSpace::Rgb, colours).unwrap_or_default();
        assert!(mean[1] > 0.25, "the white outliers pull the plain mean");
        assert!(mean_colour(ColourSpace::YCbCr, std::iter::empty()).is_none());
        let y = rgb_to_ycbcr([255, 255, 255]);
        assert!(
            (y[0] - 1.0).abs() < 1e-9 && (y[1] - 0.5).abs() < 1e-9 && (y[2] - 0.5).abs() < 1e-9
        );
    }
}
