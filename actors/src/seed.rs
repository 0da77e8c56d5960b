//! Seeds derived from *where* a random draw happens, never from process-local history.
//!
//! Every generator of a run is seeded from `(run seed, episode, step, purpose)`, so the same
//! draw gets the same seed in one process, across processes, and after a restart.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;

/// What a generator is used for; part of its seed.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
#[repr(u64)]
pub enum Purpose {
    /// The simulated world (observation noise).
    World = 1,
    /// The planner's search.
    Plan = 2,
    /// The belief update.
    Belief = 3,
    /// The initial belief of an episode.
    EpisodeStart = 4,
    /// The random agent's choices.
    RandomPolicy = 5,
    /// Prior ensemble data and training.
    Prior = 6,
    /// The simulated cameras' noise.
    Camera = 7,
    /// A model-free baseline's action choices (epsilon-greedy, policy sampling).
    ModelFreePolicy = 8,
    /// A model-free baseline's network initialisation and training draws (replay batches).
    ModelFreeTraining = 9,
}

fn splitmix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The seed of the generator for `(run_seed, episode, step, purpose)`.
pub fn derive_seed(run_seed: u64, episode: u64, step: u64, purpose: Purpose) -> u64 {
    [episode, step, purpose as u64]
        .iter()
        .fold(splitmix64(run_seed), |acc, &x| {
            splitmix64(acc ^ splitmix64(x))
        })
}

/// The seed of the `index`-th of several generators used for one draw site (the trees of a
/// root-parallel search): index 0 is `seed` itself, so one generator is the site's own.
pub fn derive_subseed(seed: u64, index: u64) -> u64 {
    if index == 0 {
        seed
    } else {
        splitmix64(seed ^ splitmix64(index))
    }
}

/// The generator for `(run_seed, episode, step, purpose)`.
pub fn rng_for(run_seed: u64, episode: u64, step: u64, purpose: Purpose) -> Pcg64Mcg {
    Pcg64Mcg::seed_from_u64(derive_seed(run_seed, episode, step, purpose))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_differ_by_every_coordinate() {
        let base = derive_seed(1, 2, 3, Purpose::Plan);
        assert_eq!(base, derive_seed(1, 2, 3, Purpose::Plan));
        assert_ne!(base, derive_seed(0, 2, 3, Purpose::Plan));
        assert_ne!(base, derive_seed(1, 3, 3, Purpose::Plan));
        assert_ne!(base, derive_seed(1, 2, 4, Purpose::Plan));
        assert_ne!(base, derive_seed(1, 2, 3, Purpose::World));
        assert_ne!(
            derive_seed(0, 1, 0, Purpose::Plan),
            derive_seed(0, 0, 1, Purpose::Plan)
        );
    }

    #[test]
    fn subseed_zero_is_the_seed_and_the_others_differ() {
        let seed = derive_seed(1, 2, 3, Purpose::Plan);
        assert_eq!(derive_subseed(seed, 0), seed);
        let others: Vec<u64> = (1..4).map(|i| derive_subseed(seed, i)).collect();
        assert!(others.iter().all(|&s| s != seed));
        assert!(others[0] != others[1] && others[1] != others[2]);
    }
}
