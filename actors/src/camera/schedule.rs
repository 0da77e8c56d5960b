//! The frame schedule of the simulated cameras: when each macro step's burst of frames is
//! captured on the simulated clock.
//!
//! Each macro step owns [`SLOTS_PER_STEP`] frame slots, `1 / fps` apart, and each episode owns
//! [`STEPS_PER_EPISODE`] steps, so a step's slots are a pure function of `(episode, step)` and
//! the clock never goes back within a run. A step is filmed in its first slots: [`DEPTH_PER_STEP`]
//! depth frames, the last [`RGB_PER_STEP`] of them with a table frame at the same capture time;
//! the remaining slots are the pause before the next step's burst.
//!
//! Guarantees: every function here is pure (no clock is read); [`pause_between_steps_ns`] is the
//! longest gap between two consecutive depth frames of a run, so a depth stream that tolerates it
//! never reports a camera as blind between two lockstep steps.

/// Depth frames per step.
pub const DEPTH_PER_STEP: u64 = 4;
/// RGB frames per step (the table detector confirms a reading over 3 agreeing frames).
pub const RGB_PER_STEP: u64 = 3;
/// Frame slots reserved per macro step on the simulated clock.
const SLOTS_PER_STEP: u64 = 8;
/// Macro steps reserved per episode on the simulated clock.
const STEPS_PER_EPISODE: u64 = 4096;
// The table frames share the capture times of the last depth frames, and a burst leaves a pause.
const _: () = assert!(RGB_PER_STEP <= DEPTH_PER_STEP && DEPTH_PER_STEP < SLOTS_PER_STEP);

/// Simulated time between frames at `fps` frames per second (at least one frame per second).
pub fn frame_period_ns(fps: u32) -> u64 {
    1_000_000_000 / u64::from(fps.max(1))
}

/// Simulated time from a step's last frame to the next step's first: the longest a camera
/// facing a human stays without frames in lockstep mode.
pub fn pause_between_steps_ns(fps: u32) -> u64 {
    (SLOTS_PER_STEP - DEPTH_PER_STEP + 1) * frame_period_ns(fps)
}

/// The slot of step `(episode, step)`'s first frame; its `i`-th frame is captured at
/// `(first_slot + i) * frame_period_ns(fps)`. Slot 0 is never used.
pub fn first_slot(episode: u64, step: u64) -> u64 {
    (episode * STEPS_PER_EPISODE + step) * SLOTS_PER_STEP + 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_period_is_one_over_the_rate_and_never_divides_by_zero() {
        assert_eq!(frame_period_ns(30), 33_333_333);
        assert_eq!(frame_period_ns(1), 1_000_000_000);
        assert_eq!(frame_period_ns(0), frame_period_ns(1));
    }

    #[test]
    fn a_step_burst_fits_its_slots_and_the_pause_is_the_gap_to_the_next_burst() {
        let fps = 30;
        let period = frame_period_ns(fps);
        let last_depth = (first_slot(2, 7) + DEPTH_PER_STEP - 1) * period;
        let next_first = first_slot(2, 8) * period;
        assert_eq!(next_first - last_depth, pause_between_steps_ns(fps));
    }

    #[test]
    fn slots_increase_across_steps_and_episodes() {
        assert_eq!(first_slot(0, 0), 1);
        assert!(first_slot(0, STEPS_PER_EPISODE - 1) < first_slot(1, 0));
        assert!(first_slot(3, 5) < first_slot(3, 6));
    }
}
