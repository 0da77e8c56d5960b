//! Fetch's head camera looking down at the tool table: one slot per tool copy, each tool type
//! with its own appearance, and a calibration strip (two white patches and a black one) that lets a
//! detector normalize the lighting away.
//!
//! Slot `tool * copies + copy` holds copy `copy` of tool `tool`; slots are laid out row-major in
//! a grid of at most four columns below the card. The renderer keeps the reflectance image of the
//! last scene (allocated once) and redraws it only when the scene changes; each frame then
//! applies the lighting and the sensor noise, so a frame costs one pass over the image.

use rand::Rng;

use super::geometry::{
    BufferSizeError, PixelRect, RGB_BYTES, RGB_CHANNELS, RGB_HEIGHT, RGB_WIDTH, check_len,
};
use super::noise::{Illumination, RgbNoise, unit_noise_pair};

/// Most slots a table has.
pub const MAX_SLOTS: usize = 16;
/// Most slot columns per row.
const MAX_COLUMNS: usize = 4;
/// Reflectance of the table surface.
pub const TABLE_REFLECTANCE: [f32; 3] = [0.30, 0.32, 0.36];
/// Reflectance of the calibration card's white patches (a light grey, so that bright lighting
/// does not saturate them).
pub const WHITE_REFLECTANCE: f32 = 0.60;
/// Reflectance of the calibration card's black patch.
pub const BLACK_REFLECTANCE: f32 = 0.04;
/// The calibration card's two white patches, at the left and the right end of the strip above
/// the slots (two, so a detector can follow a left-to-right lighting gradient).
pub const WHITE_PATCHES: [PixelRect; 2] = [
    PixelRect {
        x0: 8,
        y0: 8,
        x1: 38,
        y1: 34,
    },
    PixelRect {
        x0: 282,
        y0: 8,
        x1: 312,
        y1: 34,
    },
];
/// The calibration card's black patch, in the middle of the strip.
pub const BLACK_PATCH: PixelRect = PixelRect {
    x0: 145,
    y0: 8,
    x1: 175,
    y1: 34,
};
/// The part of the image holding the slots.
const SLOT_AREA: PixelRect = PixelRect {
    x0: 8,
    y0: 44,
    x1: 312,
    y1: 236,
};
/// Pixels between a slot's cell and the slot.
const SLOT_INSET: u16 = 4;

/// The appearance of a tool type; tool `i` of a domain looks like [`ToolKind::ALL`]`[i]`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum ToolKind {
    /// An orange C-clamp with a steel screw.
    Clamp,
    /// A sheet of beige, grainy sandpaper.
    Sandpaper,
    /// A yellow tape measure with a black centre.
    TapeMeasure,
    /// A screwdriver with a blue handle.
    Screwdriver,
    /// A green drill with a black grip.
    Drill,
}

impl ToolKind {
    /// Every appearance, in tool-index order.
    pub const ALL: [ToolKind; 5] = [
        ToolKind::Clamp,
        ToolKind::Sandpaper,
        ToolKind::TapeMeasure,
        ToolKind::Screwdriver,
        ToolKind::Drill,
    ];

    /// The appearance of tool `tool`, `None` beyond the known tool types.
    pub fn of_tool(tool: u8) -> Option<ToolKind> {
        Self::ALL.get(usize::from(tool)).copied()
    }

    /// Reflectance at relative slot coordinates `(u, v)` in `[0, 1)`, `None` where the table
    /// shows through; `grain` in `[-1, 1]` is a fixed per-pixel texture value.
    fn reflectance(self, u: f32, v: f32, grain: f32) -> Option<[f32; 3]> {
        let inside =
            |u0: f32, u1: f32, v0: f32, v1: f32| (u0..u1).contains(&u) && (v0..v1).contains(&v);
        match self {
            ToolKind::Clamp => {
                if inside(0.60, 0.68, 0.35, 0.65) {
                    Some([0.55, 0.55, 0.58])
                } else if inside(0.12, 0.88, 0.12, 0.35)
                    || inside(0.12, 0.88, 0.65, 0.88)
                    || inside(0.12, 0.38, 0.12, 0.88)
                {
                    Some([0.75, 0.29, 0.07])
                } else {
                    None
                }
            }
            ToolKind::Sandpaper => inside(0.10, 0.90, 0.10, 0.90).then(|| {
                let g = 0.06 * grain;
                [0.70 + g, 0.59 + g, 0.39 + g]
            }),
            ToolKind::TapeMeasure => {
                let (du, dv) = (u - 0.5, v - 0.5);
                if du * du + dv * dv < 0.12 * 0.12 {
                    Some([0.06, 0.06, 0.06])
                } else if inside(0.12, 0.88, 0.12, 0.88) {
                    Some([0.78, 0.66, 0.07])
                } else {
                    None
                }
            }
            ToolKind::Screwdriver => {
                if inside(0.10, 0.65, 0.25, 0.75) {
                    Some([0.10, 0.25, 0.80])
                } else if inside(0.65, 0.92, 0.45, 0.55) {
                    Some([0.60, 0.60, 0.62])
                } else {
                    None
                }
            }
            ToolKind::Drill => {
                if inside(0.50, 0.70, 0.60, 0.90) {
                    Some([0.06, 0.06, 0.06])
                } else if inside(0.15, 0.85, 0.20, 0.60) {
                    Some([0.15, 0.65, 0.20])
                } else {
                    None
                }
            }
        }
    }
}

/// What one slot holds.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, Hash, Default, serde::Serialize, serde::Deserialize,
)]
pub enum SlotContent {
    /// Nothing: the table shows.
    #[default]
    Empty,
    /// A copy of tool `i`.
    Tool(u8),
}

/// Where the slots are in the image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TableLayout {
    n_tools: u8,
    copies: u8,
    columns: u16,
    rows: u16,
}

/// A table of this shape cannot be laid out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
#[error(
    "a table of {n_tools} tools x {copies} copies needs 1..={max_slots} slots \
     and at most {max_tools} tool types"
)]
pub struct LayoutError {
    /// Tool types asked for.
    pub n_tools: usize,
    /// Copies asked for.
    pub copies: usize,
    /// Most slots.
    pub max_slots: usize,
    /// Most tool types with an appearance.
    pub max_tools: usize,
}

impl TableLayout {
    /// The table of `n_tools` tool types with `copies` copies each.
    pub fn new(n_tools: usize, copies: usize) -> Result<Self, LayoutError> {
        let slots = n_tools * copies;
        if slots == 0 || slots > MAX_SLOTS || n_tools > ToolKind::ALL.len() {
            return Err(LayoutError {
                n_tools,
                copies,
                max_slots: MAX_SLOTS,
                max_tools: ToolKind::ALL.len(),
            });
        }
        let columns = slots.min(MAX_COLUMNS);
        let rows = slots.div_ceil(columns);
        Ok(Self {
            n_tools: n_tools as u8,
            copies: copies as u8,
            columns: columns as u16,
            rows: rows as u16,
        })
    }

    /// Number of tool types.
    pub fn n_tools(&self) -> usize {
        usize::from(self.n_tools)
    }

    /// Copies of each tool.
    pub fn copies(&self) -> usize {
        usize::from(self.copies)
    }

    /// Number of slots, `n_tools * copies`.
    pub fn n_slots(&self) -> usize {
        self.n_tools() * self.copies()
    }

    /// The tool slot `slot` holds on a full table.
    pub fn tool_of_slot(&self, slot: usize) -> u8 {
        (slot / self.copies()) as u8
    }

    /// The pixels of slot `slot` (`slot < n_slots()`).
    pub fn slot_rect(&self, slot: usize) -> PixelRect {
        let (column, row) = (
            (slot % usize::from(self.columns)) as u16,
            (slot / usize::from(self.columns)) as u16,
        );
        let cell_w = (SLOT_AREA.x1 - SLOT_AREA.x0) / self.columns;
        let cell_h = (SLOT_AREA.y1 - SLOT_AREA.y0) / self.rows;
        let x0 = SLOT_AREA.x0 + column * cell_w;
        let y0 = SLOT_AREA.y0 + row * cell_h;
        PixelRect {
            x0: x0 + SLOT_INSET,
            y0: y0 + SLOT_INSET,
            x1: x0 + cell_w - SLOT_INSET,
            y1: y0 + cell_h - SLOT_INSET,
        }
    }

    /// The scene of a full table (every copy of every tool in its slot).
    pub fn full_table(&self) -> TableScene {
        let mut scene = TableScene::EMPTY;
        for slot in 0..self.n_slots() {
            scene.slots[slot] = SlotContent::Tool(self.tool_of_slot(slot));
        }
        scene
    }
}

/// What the table camera sees: the content of every slot (slots past the layout are ignored).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct TableScene {
    /// Content of each slot.
    pub slots: [SlotContent; MAX_SLOTS],
}

impl TableScene {
    /// A table with every slot empty.
    pub const EMPTY: TableScene = TableScene {
        slots: [SlotContent::Empty; MAX_SLOTS],
    };
}

/// Renders table scenes; holds the reflectance image of the last scene.
#[derive(Clone, Debug)]
pub struct TableRenderer {
    layout: TableLayout,
    reflectance: Vec<f32>,
    drawn: Option<TableScene>,
}

/// A fixed texture value in `[-1, 1]` per pixel (a hash, so it is the same in every frame).
fn grain(x: usize, y: usize) -> f32 {
    let mut h = (x as u32).wrapping_mul(0x9E37_79B1) ^ (y as u32).wrapping_mul(0x85EB_CA77);
    h ^= h >> 15;
    h = h.wrapping_mul(0x2C1B_3C6D);
    h ^= h >> 12;
    f32::from((h & 0xFF) as u8) / 127.5 - 1.0
}

impl TableRenderer {
    /// A renderer for `layout` (allocates its reflectance image once).
    pub fn new(layout: TableLayout) -> Self {
        Self {
            layout,
            reflectance: vec![0.0; RGB_BYTES],
            drawn: None,
        }
    }

    /// The layout it renders.
    pub fn layout(&self) -> &TableLayout {
        &self.layout
    }

    fn draw(&mut self, scene: &TableScene) {
        for y in 0..RGB_HEIGHT {
            for x in 0..RGB_WIDTH {
                let g = grain(x, y);
                let table = TABLE_REFLECTANCE.map(|r| r + 0.02 * g);
                let i = (y * RGB_WIDTH + x) * RGB_CHANNELS;
                self.reflectance[i..i + RGB_CHANNELS].copy_from_slice(&table);
            }
        }
        for (patch, level) in [
            (WHITE_PATCHES[0], WHITE_REFLECTANCE),
            (WHITE_PATCHES[1], WHITE_REFLECTANCE),
            (BLACK_PATCH, BLACK_REFLECTANCE),
        ] {
            self.fill(patch, |_, _, _| Some([level; 3]));
        }
        for slot in 0..self.layout.n_slots() {
            let SlotContent::Tool(tool) = scene.slots[slot] else {
                continue;
            };
            let Some(kind) = ToolKind::of_tool(tool) else {
                continue;
            };
            let rect = self.layout.slot_rect(slot);
            let (w, h) = (f32::from(rect.x1 - rect.x0), f32::from(rect.y1 - rect.y0));
            self.fill(rect, |x, y, g| {
                let u = (x as f32 - f32::from(rect.x0) + 0.5) / w;
                let v = (y as f32 - f32::from(rect.y0) + 0.5) / h;
                kind.reflectance(u, v, g)
            });
        }
        self.drawn = Some(*scene);
    }

    fn fill(&mut self, rect: PixelRect, paint: impl Fn(usize, usize, f32) -> Option<[f32; 3]>) {
        for y in usize::from(rect.y0)..usize::from(rect.y1).min(RGB_HEIGHT) {
            for x in usize::from(rect.x0)..usize::from(rect.x1).min(RGB_WIDTH) {
                if let Some(colour) = paint(x, y, grain(x, y)) {
                    let i = (y * RGB_WIDTH + x) * RGB_CHANNELS;
                    self.reflectance[i..i + RGB_CHANNELS].copy_from_slice(&colour);
                }
            }
        }
    }

    /// Renders `scene` under `light` with sensor noise from `rng` into `out`
    /// (`out[(y * RGB_WIDTH + x) * 3 + c]`).
    pub fn render<R: Rng + ?Sized>(
        &mut self,
        scene: &TableScene,
        light: &Illumination,
        noise: &RgbNoise,
        rng: &mut R,
        out: &mut [u8],
    ) -> Result<(), BufferSizeError> {
        check_len(out.len(), RGB_BYTES)?;
        if self.drawn.as_ref() != Some(scene) {
            self.draw(scene);
        }
        // Per byte of a row: the gain times the shading, and the offset, of its column and
        // channel (the lighting does not depend on the row).
        let mut scale = [0.0f32; RGB_WIDTH * RGB_CHANNELS];
        let mut offset = [0.0f32; RGB_WIDTH * RGB_CHANNELS];
        for x in 0..RGB_WIDTH {
            let shade = 1.0 + light.gradient * (x as f32 / RGB_WIDTH as f32 - 0.5);
            for c in 0..RGB_CHANNELS {
                scale[x * RGB_CHANNELS + c] = 255.0 * light.gain[c] * shade;
                offset[x * RGB_CHANNELS + c] = light.offset[c];
            }
        }
        let row_len = RGB_WIDTH * RGB_CHANNELS;
        for (out_row, refl_row) in out
            .chunks_exact_mut(row_len)
            .zip(self.reflectance.chunks_exact(row_len))
        {
            for j in (0..row_len).step_by(2) {
                let (n0, n1) = unit_noise_pair(rng.random());
                out_row[j] = to_level(refl_row[j] * scale[j] + offset[j] + n0 * noise.sigma);
                out_row[j + 1] =
                    to_level(refl_row[j + 1] * scale[j + 1] + offset[j + 1] + n1 * noise.sigma);
            }
        }
        Ok(())
    }
}

/// A level rounded to the nearest integer; `as` saturates, so the sensor clips at 0 and 255.
#[inline]
fn to_level(value: f32) -> u8 {
    (value + 0.5) as u8
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::NuisanceConfig;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    fn mean_in(img: &[u8], rect: PixelRect) -> [f32; 3] {
        let mut sum = [0.0f32; 3];
        let mut n = 0.0;
        for y in rect.y0..rect.y1 {
            for x in rect.x0..rect.x1 {
                let i = (usize::from(y) * RGB_WIDTH + usize::from(x)) * 3;
                for c in 0..3 {
                    sum[c] += f32::from(img[i + c]);
                }
                n += 1.0;
            }
        }
        sum.map(|s| s / n)
    }

    #[test]
    fn slots_are_disjoint_inside_the_image_and_below_the_card() {
        for (tools, copies) in [(3, 1), (3, 2), (5, 1), (4, 2), (5, 3)] {
            let layout = TableLayout::new(tools, copies).expect("valid layout");
            let rects: Vec<PixelRect> =
                (0..layout.n_slots()).map(|s| layout.slot_rect(s)).collect();
            for (i, a) in rects.iter().enumerate() {
                assert!(usize::from(a.x1) <= RGB_WIDTH && usize::from(a.y1) <= RGB_HEIGHT);
                assert!(a.y0 > WHITE_PATCHES[0].y1 && a.x1 > a.x0 + 20 && a.y1 > a.y0 + 20);
                for b in &rects[i + 1..] {
                    assert!(a.x1 <= b.x0 || b.x1 <= a.x0 || a.y1 <= b.y0 || b.y1 <= a.y0);
                }
            }
        }
        assert!(TableLayout::new(6, 1).is_err());
        assert!(TableLayout::new(3, 6).is_err());
        assert!(TableLayout::new(0, 1).is_err());
    }

    #[test]
    fn tools_look_different_from_the_table_and_from_each_other() {
        let layout = TableLayout::new(5, 1).expect("layout");
        let mut renderer = TableRenderer::new(layout);
        let mut img = vec![0u8; RGB_BYTES];
        let noise = NuisanceConfig::clean().rgb;
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        renderer
            .render(
                &layout.full_table(),
                &Illumination::NOMINAL,
                &noise,
                &mut rng,
                &mut img,
            )
            .expect("size");
        let mut means: Vec<[f32; 3]> = (0..5).map(|s| mean_in(&img, layout.slot_rect(s))).collect();
        renderer
            .render(
                &TableScene::EMPTY,
                &Illumination::NOMINAL,
                &noise,
                &mut rng,
                &mut img,
            )
            .expect("size");
        means.push(mean_in(&img, layout.slot_rect(0)));
        for (i, a) in means.iter().enumerate() {
            for b in &means[i + 1..] {
                let d: f32 = (0..3).map(|c| (a[c] - b[c]).powi(2)).sum::<f32>().sqrt();
                assert!(d > 15.0, "{a:?} vs {b:?}");
            }
        }
        let white = mean_in(&img, WHITE_PATCHES[1]);
        assert!(white.iter().all(|&w| (w - 153.0).abs() < 1.5), "{white:?}");
    }
}
