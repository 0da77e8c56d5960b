//! Seeded sensor noise and nuisance settings shared by the depth and RGB renderers.
//!
//! Pixel noise is an Irwin-Hall sum of four uniform bytes scaled to unit variance: bell-shaped,
//! bounded at about +-3.5 sigma, and cheap enough to draw for every pixel of every frame (one
//! `u64` gives two samples). Heavy tails are modelled separately, as flying pixels and invalid
//! pixels, so a test controls them explicitly.

use rand::Rng;
use serde::{Deserialize, Serialize};

use super::geometry::{DEPTH_HEIGHT, DEPTH_WIDTH, PixelRect};

/// Mean of the sum of four uniform bytes.
const IRWIN_HALL_MEAN: f32 = 510.0;
/// Standard deviation of the sum of four uniform bytes, `sqrt(4 * (256^2 - 1) / 12)`.
const IRWIN_HALL_SD: f32 = 147.80;

/// Two unit-variance, zero-mean noise samples from 64 random bits.
#[inline]
pub(crate) fn unit_noise_pair(bits: u64) -> (f32, f32) {
    let sum = |word: u32| -> f32 {
        let b = word.to_le_bytes();
        f32::from(u16::from(b[0]) + u16::from(b[1]) + u16::from(b[2]) + u16::from(b[3]))
    };
    let lo = sum(bits as u32);
    let hi = sum((bits >> 32) as u32);
    (
        (lo - IRWIN_HALL_MEAN) / IRWIN_HALL_SD,
        (hi - IRWIN_HALL_MEAN) / IRWIN_HALL_SD,
    )
}

/// One unit-variance noise sample from the low 32 bits of `bits`.
#[inline]
pub(crate) fn unit_noise(bits: u32) -> f32 {
    let b = bits.to_le_bytes();
    let sum = f32::from(u16::from(b[0]) + u16::from(b[1]) + u16::from(b[2]) + u16::from(b[3]));
    (sum - IRWIN_HALL_MEAN) / IRWIN_HALL_SD
}

/// The depth sensor's own imperfections, present in every frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct DepthNoise {
    /// Noise standard deviation in millimetres per metre of depth (structured-light sensors
    /// get worse with distance).
    pub sigma_mm_per_m: f32,
    /// Fraction of pixels that read 0 (invalid), independently per pixel.
    pub invalid_fraction: f32,
    /// Isolated outlier pixels per frame at a random depth, near ones included.
    pub flying_pixels: u16,
}

/// The RGB sensor's own noise, present in every frame.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct RgbNoise {
    /// Per-channel noise standard deviation in 8-bit levels.
    pub sigma: f32,
}

/// Lighting of the tool table: `level = reflectance * 255 * gain_c * shade(x) + offset_c`,
/// with `shade(x) = 1 + gradient * (x / width - 0.5)` (a shadow or a lamp to one side).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Illumination {
    /// Per-channel gain (brightness and colour temperature).
    pub gain: [f32; 3],
    /// Per-channel additive offset in levels (glare, ambient light).
    pub offset: [f32; 3],
    /// Left-to-right relative brightness change across the image.
    pub gradient: f32,
}

impl Illumination {
    /// The lighting the table was calibrated under.
    pub const NOMINAL: Illumination = Illumination {
        gain: [1.0, 1.0, 1.0],
        offset: [0.0, 0.0, 0.0],
        gradient: 0.0,
    };
}

impl Default for Illumination {
    fn default() -> Self {
        Self::NOMINAL
    }
}

/// Every seeded nuisance of a scenario, per frame probabilities and ranges.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct NuisanceConfig {
    /// Depth sensor noise.
    pub depth: DepthNoise,
    /// RGB sensor noise.
    pub rgb: RgbNoise,
    /// Probability per depth frame of a rectangular invalid blob (a reflective surface).
    pub invalid_blob_probability: f32,
    /// Probability per tick that the table lighting changes to a new random illumination.
    pub illumination_change_probability: f32,
    /// Range of the overall gain of a new illumination.
    pub gain_range: [f32; 2],
    /// Largest per-channel deviation of the gain from the overall gain (colour cast).
    pub max_colour_cast: f32,
    /// Range of the additive offset of a new illumination, in levels.
    pub offset_range: [f32; 2],
    /// Largest absolute left-to-right gradient of a new illumination.
    pub max_gradient: f32,
    /// Probability per frame that the frame is dropped (never delivered).
    pub drop_probability: f32,
    /// Probability per frame that the previous frame is delivered again instead (same header).
    pub repeat_probability: f32,
    /// Probability per tick that a passer-by starts walking along an edge of the depth image.
    pub passer_by_probability: f32,
    /// Probability per frame of a garbage frame (random pixels from a broken driver).
    pub garbage_probability: f32,
}

impl NuisanceConfig {
    /// No nuisance: only the sensors' noise floor (a real sensor is never bit-identical from one
    /// frame to the next, which the frozen-camera detection relies on).
    pub fn clean() -> Self {
        Self {
            depth: DepthNoise {
                sigma_mm_per_m: 2.0,
                invalid_fraction: 0.0,
                flying_pixels: 0,
            },
            rgb: RgbNoise { sigma: 1.0 },
            invalid_blob_probability: 0.0,
            illumination_change_probability: 0.0,
            gain_range: [1.0, 1.0],
            max_colour_cast: 0.0,
            offset_range: [0.0, 0.0],
            max_gradient: 0.0,
            drop_probability: 0.0,
            repeat_probability: 0.0,
            passer_by_probability: 0.0,
            garbage_probability: 0.0,
        }
    }

    /// Every nuisance at once, at rates well above a healthy real camera's.
    pub fn harsh() -> Self {
        Self {
            depth: DepthNoise {
                sigma_mm_per_m: 12.0,
                invalid_fraction: 0.08,
                flying_pixels: 12,
            },
            rgb: RgbNoise { sigma: 6.0 },
            invalid_blob_probability: 0.05,
            illumination_change_probability: 0.01,
            gain_range: [0.5, 1.0],
            max_colour_cast: 0.12,
            offset_range: [0.0, 8.0],
            max_gradient: 0.2,
            drop_probability: 0.03,
            repeat_probability: 0.03,
            passer_by_probability: 0.004,
            garbage_probability: 0.005,
        }
    }
}

impl NuisanceConfig {
    /// A new lighting of the table: back to nominal one time in four, else a random gain, colour
    /// cast, offset and gradient within the configured ranges.
    pub fn draw_illumination<R: Rng + ?Sized>(&self, rng: &mut R) -> Illumination {
        if rng.random_bool(0.25) {
            return Illumination::NOMINAL;
        }
        let uniform = |rng: &mut R, [lo, hi]: [f32; 2]| {
            if hi > lo {
                rng.random_range(lo..hi)
            } else {
                lo
            }
        };
        let gain = uniform(rng, self.gain_range);
        let cast = self.max_colour_cast;
        Illumination {
            gain: std::array::from_fn(|_| gain * (1.0 + uniform(rng, [-cast, cast]))),
            offset: std::array::from_fn(|_| uniform(rng, self.offset_range)),
            gradient: uniform(rng, [-self.max_gradient, self.max_gradient]),
        }
    }

    /// With probability `invalid_blob_probability`, a region of invalid depth pixels (a
    /// reflective or black surface) for one frame.
    pub fn draw_invalid_blob<R: Rng + ?Sized>(&self, rng: &mut R) -> Option<PixelRect> {
        (rng.random::<f32>() < self.invalid_blob_probability).then(|| {
            let x0 = rng.random_range(0..DEPTH_WIDTH as u16 - 40);
            let y0 = rng.random_range(0..DEPTH_HEIGHT as u16 - 30);
            PixelRect {
                x0,
                y0,
                x1: x0 + rng.random_range(10..40),
                y1: y0 + rng.random_range(10..30),
            }
        })
    }
}

/// Fills a frame with what a broken driver sends: either uniformly random values or all zeros
/// (a blinded or disconnected sensor), chosen at random.
pub fn fill_garbage<T: Copy + Default, R: Rng + ?Sized>(
    rng: &mut R,
    random: impl Fn(&mut R) -> T,
    out: &mut [T],
) {
    if rng.random_bool(0.5) {
        out.fill(T::default());
    } else {
        for value in out.iter_mut() {
            *value = random(rng);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn noise_has_zero_mean_unit_variance_and_bounded_support() {
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let n = 200_000;
        let (mut sum, mut sum_sq, mut max_abs) = (0.0f64, 0.0f64, 0.0f32);
        for _ in 0..n / 2 {
            let (a, b) = unit_noise_pair(rng.random());
            for x in [a, b] {
                sum += f64::from(x);
                sum_sq += f64::from(x) * f64::from(x);
                max_abs = max_abs.max(x.abs());
            }
        }
        let mean = sum / n as f64;
        let var = sum_sq / n as f64 - mean * mean;
        assert!(mean.abs() < 0.01, "mean {mean}");
        assert!((var - 1.0).abs() < 0.02, "variance {var}");
        assert!(max_abs < 3.5, "support {max_abs}");
        assert!(unit_noise(0).abs() <= 3.5);
    }
}
