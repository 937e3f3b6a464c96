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

/// Entries per unit of the hexcone hue `h6 ∈ [0, 6)`: 8-bit colours give hue steps no finer
/// than 1/255 of a sector, so 1 024 entries with linear interpolation are exact to ~10⁻⁶.
const HUE_LUT_PER_SECTOR: usize = 1024;

/// `(cos, sin)` of the hue at `h6 = k / HUE_LUT_PER_SECTOR`, one full turn plus one entry, and
/// the reciprocals `1/k` of the 8-bit values (so the conversion needs no division).
#[derive(Debug)]
pub struct HueTable(Vec<(f32, f32)>, [f32; 256]);

impl HueTable {
    /// The table, built on first use.
    pub fn get() -> &'static HueTable {
        static LUT: std::sync::OnceLock<HueTable> = std::sync::OnceLock::new();
        LUT.get_or_init(|| {
            let mut recip = [0.0f32; 256];
            for (k, r) in recip.iter_mut().enumerate().skip(1) {
                *r = 1.0 / k as f32;
            }
            HueTable(
                (0..=6 * HUE_LUT_PER_SECTOR)
                    .map(|k| {
                        let h = k as f64 / (6 * HUE_LUT_PER_SECTOR) as f64 * TAU;
                        (h.cos() as f32, h.sin() as f32)
                    })
                    .collect(),
                recip,
            )
        })
    }

    /// [`hsv_cartesian`] in `f32` with the hue's cosine and sine from the table: the feature
    /// loop runs for every point of every object, and `sin_cos` would dominate it. Agrees with
    /// [`hsv_cartesian`] to about 10⁻⁶.
    #[inline]
    pub fn hsv_cartesian(&self, rgb: [u8; 3]) -> [f32; 3] {
        let max8 = rgb[0].max(rgb[1]).max(rgb[2]);
        let min8 = rgb[0].min(rgb[1]).min(rgb[2]);
        let [r, g, b] = rgb.map(|c| c as f32);
        let (max, delta) = (max8 as f32, (max8 - min8) as f32);
        if max8 == min8 {
            return [0.0, 0.0, max * (1.0 / 255.0)];
        }
        let inv_delta = self.1[(max8 - min8) as usize];
        let h6 = if max8 == rgb[0] {
            let h = (g - b) * inv_delta;
            if h < 0.0 { h + 6.0 } else { h }
        } else if max8 == rgb[1] {
            (b - r) * inv_delta + 2.0
        } else {
            (r - g) * inv_delta + 4.0
        };
        let s = delta * self.1[max8 as usize];
        let x = h6 * HUE_LUT_PER_SECTOR as f32;
        let lut = &self.0;
        let k = (x as usize).min(lut.len().saturating_sub(2));
        let f = x - k as f32;
        let ((c0, s0), (c1, s1)) = match (lut.get(k), lut.get(k + 1)) {
            (Some(a), Some(b)) => (*a, *b),
            _ => return [0.0, 0.0, max / 255.0],
        };
        [
            s * (c0 + f * (c1 - c0)),
            s * (s0 + f * (s1 - s0)),
            max / 255.0,
        ]
    }
}

/// [`HueTable::hsv_cartesian`] with the shared table.
#[inline]
pub fn hsv_cartesian_fast(rgb: [u8; 3]) -> [f32; 3] {
    HueTable::get().hsv_cartesian(rgb)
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
    fn fast_hsv_agrees_with_exact_on_all_hues() {
        let mut worst = 0.0f64;
        for r in (0..=255).step_by(5) {
            for g in (0..=255).step_by(5) {
                for b in (0..=255).step_by(5) {
                    let c = [r as u8, g as u8, b as u8];
                    let (e, f) = (hsv_cartesian(c), hsv_cartesian_fast(c));
                    for k in 0..3 {
                        worst = worst.max((e[k] - f[k] as f64).abs());
                    }
                }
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
