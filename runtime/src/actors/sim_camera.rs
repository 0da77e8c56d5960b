//! The simulated cameras of the world actor (unless `world.observations = "ground-truth"`):
//! what the Turtlebot's depth camera and Fetch's table camera see at the end of each macro step.
//!
//! Each concluded step is filmed as a burst of [`DEPTH_PER_STEP`] depth frames and
//! [`RGB_PER_STEP`] table frames, `1 / world.camera_fps` apart, on a simulated clock that never
//! goes back within a run (episode and step are part of the capture time: the schedule of
//! [`robrl_actors::camera::schedule`]). The depth burst is
//! clear, near, near, clear when the human the robot faces took a tool during the step (an
//! approach entering and leaving the view), all clear otherwise; the table frames show the
//! copies still on the table. The last depth and the last RGB frame share one capture time, so
//! the perception actor knows when a step's frames are complete.
//!
//! Guarantees: the pixels are a pure function of the run seed, `(episode, step)` and the world
//! state ([`robrl_actors::seed::rng_for`] with [`Purpose::Camera`]), so a restarted world
//! re-renders the same frames with the same capture times (the detectors then ignore them as
//! stale). The sensor noise floor is always on (a real camera is never bit-identical twice);
//! `world.cameras = "noisy"` adds the pixel-level nuisances of
//! [`NuisanceConfig::harsh`] (strong depth noise, invalid and flying pixels, invalid regions,
//! strong RGB noise), a new random lighting of the table every step and, in one step of five, a
//! passer-by at the edge of the depth image. Dropped and repeated frames are not simulated here:
//! a step's approach lasts two frames of the burst, shorter than the blind span the counter
//! tolerates, so a dropped near frame would hide it (on a robot an approach lasts seconds); the
//! detectors' handling of drops and repeats is tested on the core's frame sequences.

use rand::Rng;
use robrl_actors::camera::schedule::{DEPTH_PER_STEP, RGB_PER_STEP, first_slot, frame_period_ns};
use robrl_actors::camera::table::LayoutError;
use robrl_actors::camera::{
    DepthScene, Edge, Illumination, NuisanceConfig, PasserBy, PersonInView, SlotContent,
    TableLayout, TableRenderer, render_depth,
};
use robrl_actors::seed::{Purpose, rng_for};
use robrl_domains::workspace::{Spot, WorldState};

use super::io::Loan;
use crate::config::CameraConditions;
use crate::transport::TransportError;
use crate::wire::{DepthFrame, RgbFrame};

/// Why the cameras cannot film this workspace.
#[derive(Debug, thiserror::Error)]
pub enum SimCameraError {
    /// The table of the workspace cannot be laid out.
    #[error("simulated cameras: the table")]
    Table(#[from] LayoutError),
}

/// A step's burst of frames.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Burst {
    /// Capture time of its first frame.
    pub from_ns: u64,
    /// Capture time of its last depth and last RGB frame.
    pub through_ns: u64,
}

/// Steps, out of one, with a passer-by at the edge of the depth image (noisy cameras).
const PASSER_BY_PER_STEP: f64 = 0.2;

/// The cameras (their renderer caches the last table drawn).
#[derive(Debug)]
pub struct SimCameras {
    seed: u64,
    layout: TableLayout,
    renderer: TableRenderer,
    conditions: CameraConditions,
    nuisance: NuisanceConfig,
    period_ns: u64,
}

impl SimCameras {
    /// Cameras of a run with `seed` over a table of `n_tools` tools with `copies` each, filming
    /// at `fps` frames per second.
    pub fn new(
        seed: u64,
        n_tools: usize,
        copies: u8,
        conditions: CameraConditions,
        fps: u32,
    ) -> Result<Self, SimCameraError> {
        let layout = TableLayout::new(n_tools, usize::from(copies))?;
        Ok(Self {
            seed,
            layout,
            renderer: TableRenderer::new(layout),
            conditions,
            period_ns: frame_period_ns(fps),
            nuisance: match conditions {
                CameraConditions::Clean => NuisanceConfig::clean(),
                CameraConditions::Noisy => NuisanceConfig::harsh(),
            },
        })
    }

    /// The capture times of step `(episode, step)`'s burst (a pure function of the step and
    /// the frame rate: what [`SimCameras::film`] stamps).
    pub fn burst(&self, episode: u64, step: u64) -> Burst {
        let slot0 = first_slot(episode, step);
        let at = |i: u64| (slot0 + i) * self.period_ns;
        Burst {
            from_ns: at(0),
            through_ns: at(DEPTH_PER_STEP - 1),
        }
    }

    /// Films step `(episode, step)` ending in `state` into frames loaned from `loan` (rendered
    /// in place); `served`: per human, whether it took a tool during the step (the one the
    /// robot faces then walks in and out of view). The frames carry the times of
    /// [`SimCameras::burst`].
    pub fn film(
        &mut self,
        loan: &mut dyn Loan,
        episode: u64,
        step: u64,
        state: &WorldState,
        served: &[bool],
    ) -> Result<(), TransportError> {
        let slot0 = first_slot(episode, step);
        let at = |i: u64| (slot0 + i) * self.period_ns;
        let mut rng = rng_for(self.seed, episode, step, Purpose::Camera);
        let approach = match state.spot {
            Spot::Delivery(j) => served.get(usize::from(j)) == Some(&true),
            _ => false,
        };
        let noisy = self.conditions == CameraConditions::Noisy;
        let light = if noisy {
            self.nuisance.draw_illumination(&mut rng)
        } else {
            Illumination::default()
        };
        let passer_by = (noisy && rng.random_bool(PASSER_BY_PER_STEP)).then(|| PasserBy {
            edge: if rng.random_bool(0.5) {
                Edge::Left
            } else {
                Edge::Right
            },
            visible_columns: rng.random_range(4..=16),
            depth_mm: rng.random_range(500..1500),
        });
        for i in 0..DEPTH_PER_STEP {
            let near = approach && (1..DEPTH_PER_STEP - 1).contains(&i);
            let scene = DepthScene {
                person: near.then_some(PersonInView {
                    center_x: 80.0,
                    depth_mm: 500,
                }),
                passer_by,
                invalid_blob: self.nuisance.draw_invalid_blob(&mut rng),
                ..DepthScene::EMPTY
            };
            let mut failed = None;
            loan.depth_frame(&mut |f: &mut DepthFrame| {
                f.header.seq = slot0 + i;
                f.header.timestamp_ns = at(i);
                if let Err(e) =
                    render_depth(&scene, &self.nuisance.depth, &mut rng, &mut f.depth_mm)
                {
                    failed = Some(e);
                }
            })?;
            if let Some(e) = failed {
                tracing::error!(%e, "depth frame not rendered");
            }
        }
        let mut scene = self.layout.full_table();
        let mut left = [0u8; robrl_domains::workspace::MAX_TOOLS];
        for (slot, content) in scene
            .slots
            .iter_mut()
            .enumerate()
            .take(self.layout.n_slots())
        {
            let tool = usize::from(self.layout.tool_of_slot(slot));
            let copies = self.layout.copies() as u8;
            let on_table = copies - state.handed[tool].min(copies);
            if left[tool] < on_table {
                left[tool] += 1;
            } else {
                *content = SlotContent::Empty;
            }
        }
        for i in DEPTH_PER_STEP - RGB_PER_STEP..DEPTH_PER_STEP {
            let (renderer, noise) = (&mut self.renderer, &self.nuisance.rgb);
            let mut failed = None;
            loan.rgb_frame(&mut |f: &mut RgbFrame| {
                f.header.seq = slot0 + i;
                f.header.timestamp_ns = at(i);
                if let Err(e) = renderer.render(&scene, &light, noise, &mut rng, &mut f.rgb) {
                    failed = Some(e);
                }
            })?;
            if let Some(e) = failed {
                tracing::error!(%e, "table frame not rendered");
            }
        }
        Ok(())
    }
}

/// What the simulated basket sensor reports for a step from `before` to `after`: per human
/// `served` during it, the tool that left the basket (`None`: the human took nothing).
pub fn taken_tools(before: &WorldState, after: &WorldState, served: &[bool]) -> Vec<Option<u8>> {
    served
        .iter()
        .map(|&s| {
            s.then(|| {
                (0..before.basket.len())
                    .find(|&i| after.basket[i] < before.basket[i])
                    .map(|i| i as u8)
            })
            .flatten()
        })
        .collect()
}
