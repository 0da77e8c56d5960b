//! Why a table frame gives no reading: the one error type of the table detector, shared by the
//! slot statistics ([`super::reflectance`]: a frame of the wrong size, an unusable calibration
//! card) and the detector itself ([`super::table`]: an unrecognized slot, no or a stale reading).

use serde::{Deserialize, Serialize};

/// Why a table frame gives no reading.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize, thiserror::Error)]
pub enum TableError {
    /// The slice is not a `320 x 240` RGB image.
    #[error("RGB frame of {width}x{height} with {len} bytes")]
    Geometry {
        /// Width given.
        width: usize,
        /// Height given.
        height: usize,
        /// Slice length.
        len: usize,
    },
    /// The calibration card is not usable (garbage, darkness, glare, occlusion).
    #[error("calibration card unusable: white {white:?}, black {black:?}, sd {sd}")]
    Card {
        /// Mean white-patch levels (the darker patch per channel).
        white: [f32; 3],
        /// Mean black-patch levels.
        black: [f32; 3],
        /// Largest in-patch standard deviation.
        sd: f32,
    },
    /// A slot matches no reference clearly.
    #[error("slot {slot} unrecognized (reflectance {reflectance:?}, distance {distance})")]
    Unrecognized {
        /// The slot.
        slot: usize,
        /// Its normalized mean reflectance.
        reflectance: [f32; 3],
        /// Distance to the nearest reference.
        distance: f32,
    },
    /// No stable reading yet.
    #[error("no stable table reading yet")]
    NoReading,
    /// The stable reading is older than asked for.
    #[error("table reading confirmed only up to {confirmed_ns} ns, {needed_ns} ns needed")]
    Stale {
        /// Last confirmation.
        confirmed_ns: u64,
        /// Time asked for.
        needed_ns: u64,
    },
}
