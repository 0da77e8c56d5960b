//! Prior ensembles: one trained parameter set per prior hypothesis (docs/spec.md section 4).
//!
//! Each member is trained on transitions `(s, a, s', o)` of its hypothesis's true simulator
//! under a uniformly random policy (reset on terminal or after the episode cap), full batch,
//! 2000 epochs at learning rate 0.1 by default. Members train in parallel; each has its own
//! generator seeded from `(seed, member)`, so an ensemble is the same whatever the thread count.
//!
//! The byte format (pure: the runtime does the file I/O):
//! `MAGIC (8) | format version u32 LE | CRC-32 of payload u32 LE | payload length u64 LE |
//! payload = MessagePack({header, members})`. A wrong magic, version, length or checksum, or a
//! payload that does not decode into valid networks, is an error, never a panic.

use std::sync::Arc;
use std::sync::Mutex;
use std::sync::atomic::{AtomicUsize, Ordering};

use rand::Rng;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use robrl_domains::{FactoredPomdp, FeatureVec};
use serde::{Deserialize, Serialize};

use super::mlp::{BatchScratch, Mlp, MlpError, MlpShape};
use super::model::{BaState, ParticleNets};
use super::variant::{NetSpec, Variant};
use crate::seed::{Purpose, derive_seed};

/// Magic bytes of a prior file.
pub const PRIOR_MAGIC: [u8; 8] = *b"RBRLPRIR";
/// Version of the prior byte format.
pub const PRIOR_FORMAT_VERSION: u32 = 1;

/// How each member is trained.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PriorTraining {
    /// Random-policy transitions per member.
    pub samples: usize,
    /// Full-batch epochs.
    pub epochs: usize,
    /// SGD learning rate.
    pub learning_rate: f32,
    /// Hidden width of the networks.
    pub hidden: usize,
    /// Dropout rate.
    pub dropout: f32,
    /// Seed of the ensemble.
    pub seed: u64,
}

impl Default for PriorTraining {
    fn default() -> Self {
        Self {
            // The method (docs/spec.md section 4) leaves the data size open. With 1000 random-policy transitions the later
            // stages (reached only after lucky deliveries) are too rare, and the nets
            // extrapolate there; 3000 covers them (README, "Prior data size").
            samples: 3000,
            epochs: 2000,
            learning_rate: 0.1,
            hidden: 128,
            dropout: 0.1,
            seed: 0,
        }
    }
}

/// What a prior was made for: checked before a cached prior is reused.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PriorHeader {
    /// Format version of the file.
    pub format_version: u32,
    /// Domain name.
    pub domain: String,
    /// Model variant.
    pub variant: Variant,
    /// Domain parameters the data depended on (e.g. `n_tools`, the data's `p_correct`).
    pub domain_params: Vec<(String, String)>,
    /// Shape of the transition nets.
    pub transition_shape: MlpShape,
    /// Shape of the observation nets.
    pub observation_shape: MlpShape,
    /// Training settings.
    pub training: PriorTraining,
}

/// One trained member.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PriorMember {
    /// The hypothesis it was trained on.
    pub truth: Vec<u32>,
    /// That hypothesis's `s0` features.
    pub initial: Vec<u16>,
    /// The trained networks.
    pub nets: ParticleNets,
    /// Final mean training losses (transition, observation).
    pub final_loss: (f32, f32),
}

/// A prior ensemble: a header and one member per hypothesis.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PriorEnsemble {
    /// What it was made for.
    pub header: PriorHeader,
    /// The members.
    pub members: Vec<PriorMember>,
}

/// Errors reading or matching a prior.
#[derive(Debug, thiserror::Error)]
pub enum PriorError {
    /// Not a prior file.
    #[error("not a robrl prior (bad magic bytes)")]
    Magic,
    /// Another format version.
    #[error("prior format version {found}, expected {PRIOR_FORMAT_VERSION}")]
    Version {
        /// Version found.
        found: u32,
    },
    /// Shorter or longer than its header says.
    #[error(
        "prior is truncated or has trailing bytes ({found} payload bytes, header says {expected})"
    )]
    Length {
        /// Payload bytes present.
        found: u64,
        /// Payload bytes announced.
        expected: u64,
    },
    /// Checksum mismatch.
    #[error("prior checksum mismatch (corrupt file)")]
    Checksum,
    /// Payload does not decode.
    #[error("prior payload does not decode: {0}")]
    Decode(String),
    /// A network inside is invalid.
    #[error("prior holds an invalid network: {0}")]
    Network(#[from] MlpError),
    /// Made for something else.
    #[error("prior does not match: {field} is {found}, expected {expected}")]
    Mismatch {
        /// The differing header field.
        field: &'static str,
        /// Its value in the file.
        found: String,
        /// The value wanted.
        expected: String,
    },
    /// Members disagree with the header.
    #[error("prior member {0} does not match the header's network shapes")]
    MemberShape(usize),
}

/// The header a prior for `domain` and `variant` trained with `training` must have.
pub fn expected_header<D: FactoredPomdp>(
    domain: &D,
    variant: Variant,
    training: &PriorTraining,
    params: Vec<(String, String)>,
) -> PriorHeader {
    let spec = NetSpec::new(domain, variant);
    PriorHeader {
        format_version: PRIOR_FORMAT_VERSION,
        domain: domain.name().to_string(),
        variant,
        domain_params: params,
        transition_shape: spec.transition_shape(training.hidden, training.dropout),
        observation_shape: spec.observation_shape(training.hidden, training.dropout),
        training: training.clone(),
    }
}

impl PriorHeader {
    /// Checks that `self` (from a file) matches `expected`, naming the first differing field.
    pub fn check_matches(&self, expected: &PriorHeader) -> Result<(), PriorError> {
        let mismatch = |field, found: String, expected: String| {
            Err(PriorError::Mismatch {
                field,
                found,
                expected,
            })
        };
        if self.domain != expected.domain {
            return mismatch("domain", self.domain.clone(), expected.domain.clone());
        }
        if self.variant != expected.variant {
            return mismatch(
                "variant",
                self.variant.name().into(),
                expected.variant.name().into(),
            );
        }
        if self.domain_params != expected.domain_params {
            return mismatch(
                "domain_params",
                format!("{:?}", self.domain_params),
                format!("{:?}", expected.domain_params),
            );
        }
        if self.training != expected.training {
            return mismatch(
                "training",
                format!("{:?}", self.training),
                format!("{:?}", expected.training),
            );
        }
        if self.transition_shape != expected.transition_shape
            || self.observation_shape != expected.observation_shape
        {
            return mismatch(
                "network shapes",
                format!("{:?}", self.transition_shape),
                format!("{:?}", expected.transition_shape),
            );
        }
        Ok(())
    }
}

/// Training data of one hypothesis: encoded inputs and targets of both nets.
#[derive(Clone, Debug, Default)]
pub struct Dataset {
    /// Transition inputs, row-major.
    pub transition_x: Vec<f32>,
    /// Transition targets, row-major.
    pub transition_y: Vec<u8>,
    /// Observation inputs, row-major.
    pub observation_x: Vec<f32>,
    /// Observation targets, row-major.
    pub observation_y: Vec<u8>,
    /// Number of transitions.
    pub len: usize,
}

/// Random-policy transitions of `hypothesis`'s true simulator, encoded for `spec`.
pub fn random_policy_dataset<D: FactoredPomdp, R: Rng + ?Sized>(
    hypothesis: &D,
    spec: &NetSpec,
    samples: usize,
    rng: &mut R,
) -> Dataset {
    let mut data = Dataset::default();
    let (mut input, mut targets) = (Vec::new(), Vec::new());
    let mut state = hypothesis.sample_initial_state(rng);
    let mut steps = 0;
    while data.len < samples {
        let action = rng.random_range(0..hypothesis.num_actions());
        let step = hypothesis.step(&state, action, rng);
        let (s, next) = (
            hypothesis.features(&state),
            hypothesis.features(&step.state),
        );
        spec.encode_transition_input(&s, action, &mut input);
        data.transition_x.extend_from_slice(&input);
        spec.encode_transition_targets(&s, &next, &mut targets);
        data.transition_y.extend_from_slice(&targets);
        spec.encode_observation_input(&s, action, &next, &mut input);
        data.observation_x.extend_from_slice(&input);
        spec.encode_observation_targets(&step.obs, &mut targets);
        data.observation_y.extend_from_slice(&targets);
        data.len += 1;
        steps += 1;
        if step.terminal || steps >= hypothesis.horizon() {
            state = hypothesis.sample_initial_state(rng);
            steps = 0;
        } else {
            state = step.state;
        }
    }
    data
}

/// Trains one member on `hypothesis`; `on_epoch` is called after every epoch of each net.
pub fn train_member<D: FactoredPomdp>(
    hypothesis: &D,
    variant: Variant,
    training: &PriorTraining,
    seed: u64,
    on_epoch: &dyn Fn(),
) -> Result<PriorMember, MlpError> {
    let spec = NetSpec::new(hypothesis, variant);
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let data = random_policy_dataset(hypothesis, &spec, training.samples, &mut rng);
    let mut batch = BatchScratch::new();
    let mut train = |shape: MlpShape,
                     xs: &[f32],
                     ys: &[u8],
                     rng: &mut Pcg64Mcg|
     -> Result<(Mlp, f32), MlpError> {
        let mut net = Mlp::new(shape, rng)?;
        let mut loss = f32::NAN;
        for _ in 0..training.epochs {
            loss = net.train_full_batch_epoch(xs, ys, training.learning_rate, rng, &mut batch);
            on_epoch();
        }
        Ok((net, loss))
    };
    let (transition, t_loss) = train(
        spec.transition_shape(training.hidden, training.dropout),
        &data.transition_x,
        &data.transition_y,
        &mut rng,
    )?;
    let (observation, o_loss) = train(
        spec.observation_shape(training.hidden, training.dropout),
        &data.observation_x,
        &data.observation_y,
        &mut rng,
    )?;
    Ok(PriorMember {
        truth: hypothesis.truth(),
        initial: hypothesis.initial_features().as_slice().to_vec(),
        nets: ParticleNets {
            transition,
            observation,
        },
        final_loss: (t_loss, o_loss),
    })
}

/// Trains the ensemble of `domain`'s prior hypotheses on `jobs` threads.
/// `on_epoch` is called after every epoch of every net (2 x members x epochs calls).
pub fn train_ensemble<D: FactoredPomdp + Sync>(
    domain: &D,
    variant: Variant,
    training: &PriorTraining,
    params: Vec<(String, String)>,
    jobs: usize,
    on_epoch: &(dyn Fn() + Sync),
) -> Result<PriorEnsemble, MlpError> {
    let hypotheses = domain.prior_hypotheses();
    let next = AtomicUsize::new(0);
    let members: Mutex<Vec<Option<Result<PriorMember, MlpError>>>> =
        Mutex::new((0..hypotheses.len()).map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, hypotheses.len()) {
            scope.spawn(|| {
                loop {
                    let k = next.fetch_add(1, Ordering::Relaxed);
                    let Some(hypothesis) = hypotheses.get(k) else {
                        break;
                    };
                    let seed = derive_seed(training.seed, k as u64, 0, Purpose::Prior);
                    let member = train_member(hypothesis, variant, training, seed, on_epoch);
                    members.lock().expect("no trainer panicked")[k] = Some(member);
                }
            });
        }
    });
    let members = members
        .into_inner()
        .expect("no trainer panicked")
        .into_iter()
        .map(|m| m.expect("every member trained"))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(PriorEnsemble {
        header: expected_header(domain, variant, training, params),
        members,
    })
}

impl PriorEnsemble {
    /// The prior particles `(s0, w)` of each member, for [`super::BaModel::new`].
    pub fn particles(&self) -> Vec<BaState> {
        self.members
            .iter()
            .map(|m| BaState {
                features: FeatureVec::from_slice(&m.initial),
                nets: Arc::new(m.nets.clone()),
            })
            .collect()
    }

    /// Encodes the ensemble (see the module doc for the format).
    pub fn to_bytes(&self) -> Result<Vec<u8>, PriorError> {
        let payload =
            rmp_serde::to_vec_named(self).map_err(|e| PriorError::Decode(e.to_string()))?;
        let mut bytes = Vec::with_capacity(payload.len() + 24);
        bytes.extend_from_slice(&PRIOR_MAGIC);
        bytes.extend_from_slice(&PRIOR_FORMAT_VERSION.to_le_bytes());
        bytes.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
        bytes.extend_from_slice(&(payload.len() as u64).to_le_bytes());
        bytes.extend_from_slice(&payload);
        Ok(bytes)
    }

    /// Decodes and checks an ensemble.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, PriorError> {
        if bytes.len() < 24 || bytes[..8] != PRIOR_MAGIC {
            return Err(PriorError::Magic);
        }
        let word = |at: usize| u32::from_le_bytes(bytes[at..at + 4].try_into().expect("4 bytes"));
        let version = word(8);
        if version != PRIOR_FORMAT_VERSION {
            return Err(PriorError::Version { found: version });
        }
        let crc = word(12);
        let expected = u64::from_le_bytes(bytes[16..24].try_into().expect("8 bytes"));
        let payload = &bytes[24..];
        if payload.len() as u64 != expected {
            return Err(PriorError::Length {
                found: payload.len() as u64,
                expected,
            });
        }
        if crc32fast::hash(payload) != crc {
            return Err(PriorError::Checksum);
        }
        let ensemble: PriorEnsemble =
            rmp_serde::from_slice(payload).map_err(|e| PriorError::Decode(e.to_string()))?;
        for (k, member) in ensemble.members.iter().enumerate() {
            if *member.nets.transition.shape() != ensemble.header.transition_shape
                || *member.nets.observation.shape() != ensemble.header.observation_shape
            {
                return Err(PriorError::MemberShape(k));
            }
        }
        if ensemble.members.is_empty() {
            return Err(PriorError::Decode("no members".into()));
        }
        Ok(ensemble)
    }
}
