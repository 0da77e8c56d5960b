//! The Turtlebot's depth camera: what it sees at one instant ([`DepthScene`]) rendered into a
//! row-major `u16` millimetre image, 0 for an invalid pixel.
//!
//! The camera sits 0.3 m above the floor and looks horizontally: a back wall, the floor in the
//! lower rows (nearest at the bottom), and optionally a person in front of it, a passer-by at one
//! edge, a near object (while driving past a door frame) and a blob of invalid pixels. A person
//! at depth `d` is a body 0.45 m wide from 0.3 m below to 1.4 m above the optical axis, so it
//! grows as it approaches and fills most of the image within reach. Depths outside the sensor's
//! range read 0, like a real structured-light sensor.

use rand::Rng;

use super::geometry::{
    BufferSizeError, DEPTH_FOCAL_PX, DEPTH_HEIGHT, DEPTH_PIXELS, DEPTH_WIDTH, PixelRect, check_len,
};
use super::noise::{DepthNoise, unit_noise};

/// Nearest depth the sensor measures; nearer pixels read 0.
pub const MIN_RANGE_MM: u16 = 250;
/// Farthest depth the sensor measures; farther pixels read 0.
pub const MAX_RANGE_MM: u16 = 8000;
/// First image row showing the floor.
pub const FLOOR_START_ROW: usize = 84;
/// Row of the optical axis.
const OPTICAL_AXIS_ROW: f32 = 60.0;
/// Half the width of a person's body, in millimetres.
const PERSON_HALF_WIDTH_MM: f32 = 225.0;
/// Height of a person's head above the optical axis, in millimetres.
const PERSON_TOP_MM: f32 = 1400.0;
/// Depth of the floor below the optical axis, in millimetres.
const FLOOR_BELOW_AXIS_MM: f32 = 300.0;
/// How much farther a body's sides are than its centre, in millimetres.
const BODY_CURVATURE_MM: f32 = 120.0;

/// A person facing the camera (the human coming to take a tool, or the one walking away).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PersonInView {
    /// Image column of the body's centre.
    pub center_x: f32,
    /// Depth of the body's centre in millimetres.
    pub depth_mm: u16,
}

/// Which image edge a passer-by walks along.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Edge {
    /// Columns from 0.
    Left,
    /// Columns up to the image width.
    Right,
}

/// Someone walking past the camera, seen only in a few columns at one edge of the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PasserBy {
    /// The edge.
    pub edge: Edge,
    /// How many columns from the edge the person covers.
    pub visible_columns: u16,
    /// Its depth in millimetres.
    pub depth_mm: u16,
}

/// A flat object at one depth (a door frame, a wall the robot drives along).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NearObject {
    /// Where it is in the image.
    pub rect: PixelRect,
    /// Its depth in millimetres.
    pub depth_mm: u16,
}

/// What the depth camera sees at one instant.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DepthScene {
    /// Depth of the back wall in millimetres.
    pub wall_mm: u16,
    /// Depth of the floor in the bottom image row, in millimetres.
    pub floor_nearest_mm: u16,
    /// A person facing the camera.
    pub person: Option<PersonInView>,
    /// A passer-by at one edge.
    pub passer_by: Option<PasserBy>,
    /// A near flat object.
    pub near_object: Option<NearObject>,
    /// A region of invalid pixels (a reflective or black surface).
    pub invalid_blob: Option<PixelRect>,
}

impl DepthScene {
    /// The empty delivery spot: the back wall at 3.5 m, the floor from 1.3 m.
    pub const EMPTY: DepthScene = DepthScene {
        wall_mm: 3500,
        floor_nearest_mm: 1300,
        person: None,
        passer_by: None,
        near_object: None,
        invalid_blob: None,
    };

    /// The noise-free depth of pixel `(x, y)` in millimetres (before range limits).
    pub fn ideal_depth(&self, x: usize, y: usize) -> f32 {
        self.ideal_depth_with(self.person.map(Silhouette::of).as_ref(), x, y)
    }

    fn background_depth(&self, y: usize) -> f32 {
        if y >= FLOOR_START_ROW {
            let span = (DEPTH_HEIGHT - 1 - FLOOR_START_ROW) as f32;
            let along = (y - FLOOR_START_ROW) as f32 / span;
            f32::from(self.wall_mm)
                + along * (f32::from(self.floor_nearest_mm) - f32::from(self.wall_mm))
        } else {
            f32::from(self.wall_mm)
        }
    }

    fn ideal_depth_with(&self, person: Option<&Silhouette>, x: usize, y: usize) -> f32 {
        let mut depth = self.background_depth(y);
        if let Some(object) = self.near_object
            && object.rect.contains(x, y)
        {
            depth = depth.min(f32::from(object.depth_mm));
        }
        if let Some(person) = person
            && let Some(d) = person.depth_at(x, y)
        {
            depth = depth.min(d);
        }
        if let Some(passer) = self.passer_by {
            let columns = usize::from(passer.visible_columns);
            let inside = match passer.edge {
                Edge::Left => x < columns,
                Edge::Right => x + columns >= DEPTH_WIDTH,
            };
            if inside {
                depth = depth.min(f32::from(passer.depth_mm));
            }
        }
        depth
    }
}

/// A person's outline in the image, computed once per frame.
#[derive(Clone, Copy, Debug)]
struct Silhouette {
    depth_mm: f32,
    center_x: f32,
    inverse_half_width: f32,
    top: f32,
    bottom: f32,
}

impl Silhouette {
    fn of(person: PersonInView) -> Self {
        let d = f32::from(person.depth_mm).max(1.0);
        Self {
            depth_mm: d,
            center_x: person.center_x,
            inverse_half_width: d / (DEPTH_FOCAL_PX * PERSON_HALF_WIDTH_MM),
            top: OPTICAL_AXIS_ROW - DEPTH_FOCAL_PX * PERSON_TOP_MM / d,
            bottom: OPTICAL_AXIS_ROW + DEPTH_FOCAL_PX * FLOOR_BELOW_AXIS_MM / d,
        }
    }

    /// The body's depth at pixel `(x, y)`, `None` outside the body.
    #[inline]
    fn depth_at(&self, x: usize, y: usize) -> Option<f32> {
        let dx = (x as f32 + 0.5 - self.center_x) * self.inverse_half_width;
        let row = y as f32 + 0.5;
        (dx.abs() <= 1.0 && row >= self.top && row <= self.bottom)
            .then_some(self.depth_mm + BODY_CURVATURE_MM * dx * dx)
    }
}

/// Renders `scene` into `out` (`out[y * DEPTH_WIDTH + x]`, millimetres, 0 = invalid) with the
/// sensor's noise, invalid pixels and flying pixels drawn from `rng`.
pub fn render_depth<R: Rng + ?Sized>(
    scene: &DepthScene,
    noise: &DepthNoise,
    rng: &mut R,
    out: &mut [u16],
) -> Result<(), BufferSizeError> {
    check_len(out.len(), DEPTH_PIXELS)?;
    let invalid_threshold =
        (f64::from(noise.invalid_fraction.clamp(0.0, 1.0)) * f64::from(u32::MAX)) as u32;
    let sigma_per_mm = noise.sigma_mm_per_m / 1000.0;
    let person = scene.person.map(Silhouette::of);
    for (y, row) in out.chunks_exact_mut(DEPTH_WIDTH).enumerate() {
        for (x, pixel) in row.iter_mut().enumerate() {
            let bits: u64 = rng.random();
            let invalid = noise.invalid_fraction > 0.0 && ((bits >> 32) as u32) < invalid_threshold;
            let blob = scene.invalid_blob.is_some_and(|rect| rect.contains(x, y));
            *pixel = if invalid || blob {
                0
            } else {
                let ideal = scene.ideal_depth_with(person.as_ref(), x, y);
                to_reading(ideal + unit_noise(bits as u32) * sigma_per_mm * ideal)
            };
        }
    }
    for _ in 0..noise.flying_pixels {
        let i = rng.random_range(0..DEPTH_PIXELS);
        out[i] = to_reading(rng.random_range(300.0..4000.0));
    }
    Ok(())
}

/// A depth in millimetres as the sensor reports it: rounded, 0 outside the range.
fn to_reading(depth_mm: f32) -> u16 {
    let rounded = depth_mm.round();
    if rounded < f32::from(MIN_RANGE_MM) || rounded > f32::from(MAX_RANGE_MM) {
        0
    } else {
        rounded as u16
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::{DEPTH_PIXELS, NuisanceConfig};
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    fn render(scene: &DepthScene, noise: &DepthNoise, seed: u64) -> Vec<u16> {
        let mut out = vec![0; DEPTH_PIXELS];
        render_depth(scene, noise, &mut Pcg64Mcg::seed_from_u64(seed), &mut out).expect("size");
        out
    }

    #[test]
    fn an_approaching_person_is_a_growing_near_region() {
        let noise = NuisanceConfig::clean().depth;
        let far = DepthScene {
            person: Some(PersonInView {
                center_x: 80.0,
                depth_mm: 3000,
            }),
            ..DepthScene::EMPTY
        };
        let near = DepthScene {
            person: Some(PersonInView {
                center_x: 80.0,
                depth_mm: 500,
            }),
            ..DepthScene::EMPTY
        };
        let below = |img: &[u16], mm: u16| img.iter().filter(|&&d| d != 0 && d < mm).count();
        assert_eq!(below(&render(&DepthScene::EMPTY, &noise, 1), 1200), 0);
        assert_eq!(below(&render(&far, &noise, 1), 1200), 0);
        assert!(below(&render(&near, &noise, 1), 700) > 2000);
    }

    #[test]
    fn rendering_is_seeded_and_checks_the_buffer() {
        let noise = NuisanceConfig::harsh().depth;
        assert_eq!(
            render(&DepthScene::EMPTY, &noise, 7),
            render(&DepthScene::EMPTY, &noise, 7)
        );
        assert_ne!(
            render(&DepthScene::EMPTY, &noise, 7),
            render(&DepthScene::EMPTY, &noise, 8)
        );
        let mut short = vec![0u16; 10];
        let err = render_depth(
            &DepthScene::EMPTY,
            &noise,
            &mut Pcg64Mcg::seed_from_u64(0),
            &mut short,
        );
        assert_eq!(
            err,
            Err(BufferSizeError {
                expected: DEPTH_PIXELS,
                actual: 10
            })
        );
    }

    #[test]
    fn invalid_pixels_follow_the_configured_fraction() {
        let noise = DepthNoise {
            sigma_mm_per_m: 5.0,
            invalid_fraction: 0.1,
            flying_pixels: 0,
        };
        let img = render(&DepthScene::EMPTY, &noise, 3);
        let zeros = img.iter().filter(|&&d| d == 0).count() as f64 / DEPTH_PIXELS as f64;
        assert!((zeros - 0.1).abs() < 0.01, "invalid fraction {zeros}");
    }
}
