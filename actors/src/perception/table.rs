//! Which tools are on the table (`t_table`) from Fetch's head camera: one slot per tool copy.
//!
//! Per slot, the mean colour is normalized against the calibration strip in the same frame
//! (`reflectance = black + (mean - black_level) / (white_level - black_level) * (white - black)`
//! per channel, the white level interpolated between the strip's two white patches at the slot's
//! column), which removes any gain, colour cast, offset and left-to-right gradient of the
//! lighting, and is then
//! matched to the nearest reference reflectance (the empty table or a tool type) from the config.
//! A slot further than `max_distance` from every reference, or with two references nearly as
//! close (`min_margin`), is unrecognized and the whole frame is rejected: a reading is all slots
//! or nothing.
//!
//! Guarantees: a frame that is stale, identical to the previous one (frozen driver), of the wrong
//! size, has an unusable calibration card (garbage, darkness, saturation, occlusion) or an
//! unrecognized slot yields no reading. The *stable* reading ([`TableDetector::stable_through`])
//! changes only after `confirm_frames` consecutive trusted frames agree, and is refused when no
//! trusted frame confirms it at or after the time asked for.

use serde::{Deserialize, Serialize};

use super::ConfigError;
use super::config::TableDetectorConfig;
use super::reflectance::{distance, slot_reflectances};
use super::stream::{Admission, FrameMeta, StreamHealth, StreamMonitor, StreamStats};
use super::table_error::TableError;
use crate::camera::{MAX_SLOTS, RGB_BYTES, RGB_HEIGHT, RGB_WIDTH, SlotContent, TableLayout};

/// The contents of every slot at one time.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct TableReading {
    /// Content of each slot (slots past `n_slots` are empty).
    pub slots: [SlotContent; MAX_SLOTS],
    /// Number of slots.
    pub n_slots: usize,
    /// Capture time of the latest frame showing it.
    pub as_of_ns: u64,
}

impl TableReading {
    /// Copies of `tool` on the table.
    pub fn on_table(&self, tool: u8) -> u8 {
        self.slots[..self.n_slots]
            .iter()
            .filter(|&&s| s == SlotContent::Tool(tool))
            .count() as u8
    }

    /// Copies on the table per tool, for tools `0..out.len()`.
    pub fn counts_into(&self, out: &mut [u8]) {
        for (tool, count) in out.iter_mut().enumerate() {
            *count = self.on_table(tool as u8);
        }
    }
}

/// What a frame did (for the shell to log).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum TableVerdict {
    /// Not later than the previous frame: ignored.
    Stale,
    /// Identical to the previous frame (frozen driver): ignored.
    Identical,
    /// No reading from this frame.
    Rejected(TableError),
    /// A reading; `changed` when it became the new stable reading.
    Read {
        /// The frame's reading.
        reading: TableReading,
        /// Whether the stable reading changed with this frame.
        changed: bool,
    },
}

/// Reads the table (see the module guarantees). Serde: its working state, for an actor that
/// must continue after a restart (the stream's last frame is not kept, see [`StreamMonitor`]).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct TableDetector {
    config: TableDetectorConfig,
    layout: TableLayout,
    stream: StreamMonitor<u8>,
    candidate: Option<(TableReading, u32)>,
    stable: Option<TableReading>,
}

impl TableDetector {
    /// A detector for `layout`.
    pub fn new(config: TableDetectorConfig, layout: TableLayout) -> Result<Self, ConfigError> {
        config.validate(layout.n_tools())?;
        Ok(Self {
            stream: StreamMonitor::new(config.stream, RGB_BYTES),
            config,
            layout,
            candidate: None,
            stable: None,
        })
    }

    /// The settings.
    pub fn config(&self) -> &TableDetectorConfig {
        &self.config
    }

    /// Processes one RGB frame (`rgb[(y * width + x) * 3 + c]`).
    pub fn process(
        &mut self,
        meta: FrameMeta,
        width: usize,
        height: usize,
        rgb: &[u8],
    ) -> TableVerdict {
        if width != RGB_WIDTH || height != RGB_HEIGHT || rgb.len() != RGB_BYTES {
            self.stream.reject(meta);
            return TableVerdict::Rejected(TableError::Geometry {
                width,
                height,
                len: rgb.len(),
            });
        }
        match self.stream.admit(meta, rgb) {
            Admission::Stale => return TableVerdict::Stale,
            Admission::Identical => return TableVerdict::Identical,
            Admission::New => {}
        }
        match self.classify(width, height, rgb, meta.timestamp_ns) {
            Ok(reading) => {
                self.stream.trust(meta);
                let changed = self.confirm(reading);
                TableVerdict::Read { reading, changed }
            }
            Err(error) => {
                self.stream.reject(meta);
                TableVerdict::Rejected(error)
            }
        }
    }

    fn classify(
        &self,
        width: usize,
        height: usize,
        rgb: &[u8],
        as_of_ns: u64,
    ) -> Result<TableReading, TableError> {
        let reflectances = slot_reflectances(&self.config, &self.layout, width, height, rgb)?;
        let mut reading = TableReading {
            slots: [SlotContent::Empty; MAX_SLOTS],
            n_slots: self.layout.n_slots(),
            as_of_ns,
        };
        let references = std::iter::once((SlotContent::Empty, &self.config.empty_reflectance))
            .chain(
                self.config.tool_reflectance[..self.layout.n_tools()]
                    .iter()
                    .enumerate()
                    .map(|(tool, r)| (SlotContent::Tool(tool as u8), r)),
            );
        for (slot, r) in reflectances.iter().enumerate().take(self.layout.n_slots()) {
            let (mut best, mut best_d, mut second_d) =
                (SlotContent::Empty, f32::INFINITY, f32::INFINITY);
            for (content, reference) in references.clone() {
                let d = distance(r, reference);
                if d < best_d {
                    (second_d, best_d, best) = (best_d, d, content);
                } else if d < second_d {
                    second_d = d;
                }
            }
            if best_d > self.config.max_distance || second_d - best_d < self.config.min_margin {
                return Err(TableError::Unrecognized {
                    slot,
                    reflectance: *r,
                    distance: best_d,
                });
            }
            reading.slots[slot] = best;
        }
        Ok(reading)
    }

    /// Debounces readings; `true` when the stable reading changed.
    fn confirm(&mut self, reading: TableReading) -> bool {
        if let Some(stable) = &mut self.stable
            && stable.slots == reading.slots
        {
            stable.as_of_ns = reading.as_of_ns;
            self.candidate = None;
            return false;
        }
        let run = match &self.candidate {
            Some((candidate, run)) if candidate.slots == reading.slots => run + 1,
            _ => 1,
        };
        if run >= self.config.confirm_frames {
            self.stable = Some(reading);
            self.candidate = None;
            true
        } else {
            self.candidate = Some((reading, run));
            false
        }
    }

    /// The stable reading, if a trusted frame at or after `through_ns` confirms it.
    pub fn stable_through(&self, through_ns: u64) -> Result<&TableReading, TableError> {
        match &self.stable {
            None => Err(TableError::NoReading),
            Some(stable) if stable.as_of_ns >= through_ns => Ok(stable),
            Some(stable) => Err(TableError::Stale {
                confirmed_ns: stable.as_of_ns,
                needed_ns: through_ns,
            }),
        }
    }

    /// Forgets the stable reading (a new episode: the table is being refilled).
    pub fn reset_episode(&mut self) {
        self.stable = None;
        self.candidate = None;
    }

    /// The stream's condition.
    pub fn health(&self) -> StreamHealth {
        self.stream.health()
    }

    /// Notes the shell's clock (for the no-frames health).
    pub fn poll(&mut self, now_ns: u64) {
        self.stream.observe_time(now_ns);
    }

    /// The stream's counters.
    pub fn stats(&self) -> &StreamStats {
        self.stream.stats()
    }
}

#[cfg(test)]
mod tests {
    use super::super::reflectance::calibrate;
    use super::*;
    use crate::camera::{
        Illumination, NuisanceConfig, RGB_BYTES, TableRenderer, TableScene, fill_garbage,
    };
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    fn frame(
        renderer: &mut TableRenderer,
        scene: &TableScene,
        light: &Illumination,
        rng: &mut Pcg64Mcg,
    ) -> Vec<u8> {
        let mut out = vec![0u8; RGB_BYTES];
        renderer
            .render(scene, light, &NuisanceConfig::harsh().rgb, rng, &mut out)
            .expect("size");
        out
    }

    #[test]
    fn default_references_match_a_calibration_on_a_clean_frame() {
        let layout = TableLayout::new(5, 1).expect("layout");
        let mut renderer = TableRenderer::new(layout);
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let mut img = vec![0u8; RGB_BYTES];
        let config = TableDetectorConfig::default();
        let scene = layout.full_table();
        renderer
            .render(
                &scene,
                &Illumination::NOMINAL,
                &NuisanceConfig::clean().rgb,
                &mut rng,
                &mut img,
            )
            .expect("size");
        let tools = calibrate(&config, &layout, &img, &scene)
            .expect("card visible")
            .tools;
        renderer
            .render(
                &TableScene::EMPTY,
                &Illumination::NOMINAL,
                &NuisanceConfig::clean().rgb,
                &mut rng,
                &mut img,
            )
            .expect("size");
        let empty = calibrate(&config, &layout, &img, &TableScene::EMPTY)
            .expect("card visible")
            .empty;
        let close = |a: &[f32; 3], b: &[f32; 3]| distance(a, b) < 0.01;
        assert!(
            close(&empty.expect("empty slots"), &config.empty_reflectance),
            "{empty:?}"
        );
        for (tool, measured) in tools.iter().enumerate() {
            let measured = measured.expect("every tool shown");
            assert!(
                close(&measured, &config.tool_reflectance[tool]),
                "tool {tool}: {measured:?}"
            );
        }
    }

    #[test]
    fn readings_ignore_lighting_and_are_debounced() {
        let layout = TableLayout::new(3, 2).expect("layout");
        let mut renderer = TableRenderer::new(layout);
        let mut detector =
            TableDetector::new(TableDetectorConfig::default(), layout).expect("valid");
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let mut scene = layout.full_table();
        scene.slots[1] = SlotContent::Empty;
        scene.slots[4] = SlotContent::Empty;
        let dim = Illumination {
            gain: [0.55, 0.62, 0.5],
            offset: [12.0, 3.0, 8.0],
            gradient: -0.2,
        };
        for (i, light) in [Illumination::NOMINAL, dim, dim, dim].iter().enumerate() {
            let img = frame(&mut renderer, &scene, light, &mut rng);
            let meta = FrameMeta {
                seq: i as u64,
                timestamp_ns: 10 * i as u64,
            };
            match detector.process(meta, RGB_WIDTH, RGB_HEIGHT, &img) {
                TableVerdict::Read { reading, changed } => {
                    assert_eq!(reading.slots, scene.slots);
                    assert_eq!(changed, i == 2, "confirmed on the third agreeing frame");
                }
                other => panic!("frame {i}: {other:?}"),
            }
        }
        let stable = detector.stable_through(30).expect("confirmed");
        assert_eq!(
            (stable.on_table(0), stable.on_table(1), stable.on_table(2)),
            (1, 2, 1)
        );
        assert!(matches!(
            detector.stable_through(31),
            Err(TableError::Stale { .. })
        ));
    }

    #[test]
    fn garbage_dark_and_frozen_frames_give_no_reading() {
        let layout = TableLayout::new(3, 1).expect("layout");
        let mut renderer = TableRenderer::new(layout);
        let mut detector =
            TableDetector::new(TableDetectorConfig::default(), layout).expect("valid");
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut garbage = vec![0u8; RGB_BYTES];
        for i in 0..20u64 {
            fill_garbage(&mut rng, |r: &mut Pcg64Mcg| r.random::<u8>(), &mut garbage);
            let meta = FrameMeta {
                seq: i,
                timestamp_ns: i,
            };
            assert!(matches!(
                detector.process(meta, RGB_WIDTH, RGB_HEIGHT, &garbage),
                TableVerdict::Rejected(TableError::Card { .. }) | TableVerdict::Identical
            ));
        }
        let dark = Illumination {
            gain: [0.1; 3],
            ..Illumination::NOMINAL
        };
        let img = frame(&mut renderer, &layout.full_table(), &dark, &mut rng);
        assert!(matches!(
            detector.process(
                FrameMeta {
                    seq: 30,
                    timestamp_ns: 30
                },
                RGB_WIDTH,
                RGB_HEIGHT,
                &img
            ),
            TableVerdict::Rejected(TableError::Card { .. })
        ));
        let img = frame(
            &mut renderer,
            &layout.full_table(),
            &Illumination::NOMINAL,
            &mut rng,
        );
        for i in 0..10u64 {
            let verdict = detector.process(
                FrameMeta {
                    seq: 40 + i,
                    timestamp_ns: 40 + i,
                },
                RGB_WIDTH,
                RGB_HEIGHT,
                &img,
            );
            assert_eq!(matches!(verdict, TableVerdict::Identical), i > 0);
        }
        assert!(matches!(
            detector.stable_through(0),
            Err(TableError::NoReading)
        ));
        assert_eq!(detector.health(), StreamHealth::Frozen);
        assert!(matches!(
            detector.process(
                FrameMeta {
                    seq: 99,
                    timestamp_ns: 99
                },
                10,
                10,
                &img
            ),
            TableVerdict::Rejected(TableError::Geometry { .. })
        ));
    }

    #[test]
    fn config_is_validated_and_deserializable() {
        let json = r#"{"max_distance": 0.1, "confirm_frames": 2}"#;
        let config: TableDetectorConfig = serde_json::from_str(json).expect("parses");
        assert_eq!(config.confirm_frames, 2);
        assert_eq!(config.tool_reflectance.len(), 5);
        let short = TableDetectorConfig {
            tool_reflectance: vec![[0.5; 3]],
            ..TableDetectorConfig::default()
        };
        let layout = TableLayout::new(3, 1).expect("layout");
        assert_eq!(
            TableDetector::new(short, layout)
                .map(|_| ())
                .map_err(|e| e.field),
            Err("tool_reflectance")
        );
    }
}
