//! `robrl bench`: throughput, latency and memory of the cores and of a real `robrl up` run, as a
//! table for people or one JSON object for machines (`--json`; docs/bench.md).
//!
//! Guarantees: every figure has one stable key in [`fields::FIELDS`], its unit in the name; the
//! JSON object always holds every key (`null` when its section did not run), with
//! [`SCHEMA`], [`SCHEMA_VERSION`], the sections run and the settings; the table shows the same
//! figures. A section name outside [`Section::ALL`] is refused ([`UnknownSection`]) before
//! anything is measured. Figures are measurements of this machine: nothing here asserts a
//! timing.

pub mod fields;
pub mod learner;
pub mod planner;
pub mod prior;
pub mod procfs;
pub mod record;
pub mod snapshot;
pub mod up;

use std::collections::BTreeMap;
use std::path::PathBuf;

use robrl_actors::learner::prior::{PriorEnsemble, PriorTraining};
use serde_json::{Map, Value, json};

pub use fields::{FIELDS, Field};

/// The `schema` of the JSON object.
pub const SCHEMA: &str = "robrl-bench";
/// Its version: bumped whenever a key changes meaning or goes away (new keys keep it).
pub const SCHEMA_VERSION: u32 = 1;

/// A part of the bench, selectable by name.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Section {
    /// POMCP on the true simulators.
    Planner,
    /// Network passes, belief updates and planning on the OTD Bayes-adaptive model.
    Learner,
    /// Training the OTD prior ensemble.
    Prior,
    /// Belief snapshot write and restore.
    Snapshot,
    /// A short real `robrl up` run: per-step phases and the actors' memory.
    Up,
    /// The up section's run without and with `--record`, alternated.
    Record,
}

/// A section name that is not one.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
#[error(
    "unknown bench section '{name}' (the sections: planner, learner, prior, snapshot, up, record)"
)]
pub struct UnknownSection {
    /// The name given.
    pub name: String,
}

impl Section {
    /// Every section, in the order they run.
    pub const ALL: [Section; 6] = [
        Self::Planner,
        Self::Learner,
        Self::Prior,
        Self::Snapshot,
        Self::Up,
        Self::Record,
    ];

    /// The section's name on the command line and in the JSON.
    pub fn name(self) -> &'static str {
        match self {
            Self::Planner => "planner",
            Self::Learner => "learner",
            Self::Prior => "prior",
            Self::Snapshot => "snapshot",
            Self::Up => "up",
            Self::Record => "record",
        }
    }

    /// The sections `names` select, each once, in run order; none selects every section.
    pub fn parse_all(names: &[String]) -> Result<Vec<Section>, UnknownSection> {
        let mut sections = Vec::new();
        for name in names {
            let section = Self::ALL
                .into_iter()
                .find(|s| s.name() == name.trim())
                .ok_or_else(|| UnknownSection { name: name.clone() })?;
            sections.push(section);
        }
        if sections.is_empty() {
            sections = Self::ALL.to_vec();
        }
        sections.sort_unstable();
        sections.dedup();
        Ok(sections)
    }

    /// Whether the section needs the cached factored OTD prior.
    fn needs_prior(self) -> bool {
        matches!(self, Self::Learner | Self::Snapshot)
    }
}

/// Measured figures, by field.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Figures {
    values: BTreeMap<&'static str, Value>,
}

impl Figures {
    /// Records `value` for `field`.
    pub fn set(&mut self, field: Field, value: impl Into<Value>) {
        self.values.insert(field.key, value.into());
    }

    /// Records a measured number (a non-finite one, e.g. a rate of nothing, as `null`).
    pub fn number(&mut self, field: Field, value: f64) {
        let value = serde_json::Number::from_f64(value).map_or(Value::Null, Value::Number);
        self.values.insert(field.key, value);
    }

    /// The value recorded for `field`.
    pub fn get(&self, field: Field) -> Option<&Value> {
        self.values.get(field.key)
    }

    /// Takes in `other`'s figures.
    pub fn extend(&mut self, other: Figures) {
        self.values.extend(other.values);
    }
}

/// What one bench run measures and with which settings.
#[derive(Clone, Debug)]
pub struct BenchSettings {
    /// The sections to run.
    pub sections: Vec<Section>,
    /// Belief particles (the `p1024` figures; 1024 by default).
    pub particles: usize,
    /// Particles of the small belief (the `p64` figure).
    pub small_particles: usize,
    /// POMCP simulations per search.
    pub sims: u64,
    /// Root-parallel planning trees of the learner and up sections' searches.
    pub trees: usize,
    /// Searches per domain on the true simulators.
    pub searches: u64,
    /// Real steps (belief update, then a search) on the Bayes-adaptive model.
    pub ba_steps: usize,
    /// Prior training settings (the factored OTD prior, cached like experiments').
    pub training: PriorTraining,
    /// Directory of cached priors.
    pub prior_cache: PathBuf,
    /// Scratch directory (snapshot files, the `robrl up` run), removed afterwards.
    pub scratch: PathBuf,
    /// Episodes of the `robrl up` run.
    pub up_episodes: u64,
    /// The `robrl` binary that runs `robrl up`.
    pub exe: PathBuf,
    /// Threads available (prior training).
    pub threads: usize,
}

/// Why a bench run stopped.
#[derive(Debug, thiserror::Error)]
pub enum BenchError {
    /// The prior could not be loaded, trained or stored.
    #[error(transparent)]
    Prior(#[from] crate::store::PriorStoreError),
    /// Training the prior for its timing failed.
    #[error("training the prior: {0}")]
    Training(#[from] robrl_actors::learner::mlp::MlpError),
    /// The snapshot section failed.
    #[error(transparent)]
    Snapshot(#[from] crate::store::snapshot::SnapshotError),
    /// The `robrl up` section failed.
    #[error(transparent)]
    Up(#[from] up::UpBenchError),
}

/// Where the bench reports progress (stderr in the CLI).
pub type Progress<'a> = &'a dyn Fn(&str);

/// Runs `settings.sections` and returns their figures.
pub fn run(settings: &BenchSettings, progress: Progress<'_>) -> Result<Figures, BenchError> {
    let mut figures = Figures::default();
    let mut prior: Option<PriorEnsemble> = None;
    for &section in &settings.sections {
        progress(&format!("bench: {} ...", section.name()));
        if section.needs_prior() && prior.is_none() {
            prior = Some(learner::cached_prior(settings, progress)?);
        }
        let measured = match (section, &prior) {
            (Section::Planner, _) => planner::figures(settings.sims, settings.searches),
            (Section::Learner, Some(prior)) => learner::figures(settings, prior, progress),
            (Section::Snapshot, Some(prior)) => snapshot::figures(
                prior,
                settings.particles,
                &settings.scratch.join("snapshot"),
            )?,
            (Section::Prior, _) => prior::figures(settings, progress)?,
            (Section::Up, _) => up::figures(settings, progress)?,
            (Section::Record, _) => record::figures(settings, progress)?,
            (Section::Learner | Section::Snapshot, None) => Figures::default(),
        };
        figures.extend(measured);
    }
    Ok(figures)
}

/// The JSON object: [`SCHEMA`], [`SCHEMA_VERSION`], the sections run, the settings and every
/// field of [`FIELDS`] (`null` when not measured).
pub fn to_json(settings: &BenchSettings, figures: &Figures) -> Value {
    let mut object = Map::new();
    object.insert("schema".into(), json!(SCHEMA));
    object.insert("schema_version".into(), json!(SCHEMA_VERSION));
    let sections: Vec<&str> = settings.sections.iter().map(|s| s.name()).collect();
    object.insert("sections".into(), json!(sections));
    object.insert("settings".into(), settings_json(settings));
    for field in FIELDS {
        let value = figures.get(*field).cloned().unwrap_or(Value::Null);
        object.insert(field.key.into(), value);
    }
    Value::Object(object)
}

fn settings_json(settings: &BenchSettings) -> Value {
    let t = &settings.training;
    json!({
        "particles": settings.particles,
        "small_particles": settings.small_particles,
        "sims": settings.sims,
        "searches": settings.searches,
        "ba_steps": settings.ba_steps,
        "up_episodes": settings.up_episodes,
        "trees": settings.trees,
        "threads": settings.threads,
        "prior": {
            "epochs": t.epochs,
            "samples": t.samples,
            "hidden": t.hidden,
            "learning_rate": f64::from(t.learning_rate),
            "seed": t.seed,
        },
        "cpu_features": cpu_features(),
        "kernel": robrl_actors::learner::mlp::Kernel::selected().path().name(),
    })
}

/// The SIMD extensions this CPU has (the network kernels may pick a path by them).
fn cpu_features() -> Vec<&'static str> {
    #[cfg(target_arch = "x86_64")]
    {
        let mut found = Vec::new();
        if std::arch::is_x86_feature_detected!("avx2") {
            found.push("avx2");
        }
        if std::arch::is_x86_feature_detected!("fma") {
            found.push("fma");
        }
        if std::arch::is_x86_feature_detected!("avx512f") {
            found.push("avx512f");
        }
        found
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        Vec::new()
    }
}

/// The measured figures as an aligned table, in [`FIELDS`] order.
pub fn render(figures: &Figures) -> String {
    let shown: Vec<(&Field, String)> = FIELDS
        .iter()
        .filter_map(|f| figures.get(*f).map(|v| (f, format_value(v))))
        .collect();
    let width = shown.iter().map(|(f, _)| f.label.len()).max().unwrap_or(0);
    shown
        .iter()
        .map(|(f, value)| {
            let line = format!("{:<width$}  {:>14} {}", f.label, value, f.unit);
            format!("{}\n", line.trim_end())
        })
        .collect()
}

fn format_value(value: &Value) -> String {
    match value {
        Value::Bool(true) => "yes".into(),
        Value::Bool(false) => "no".into(),
        Value::Number(n) if n.is_u64() || n.is_i64() => n.to_string(),
        Value::Number(n) => {
            let x = n.as_f64().unwrap_or(f64::NAN);
            if x.abs() >= 100.0 {
                format!("{x:.0}")
            } else if x.abs() >= 10.0 {
                format!("{x:.1}")
            } else {
                format!("{x:.2}")
            }
        }
        Value::Null => "-".into(),
        other => other.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(list: &[&str]) -> Vec<String> {
        list.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn sections_parse_in_run_order_once_and_none_means_all() {
        assert_eq!(
            Section::parse_all(&names(&["up", "planner", "up"])),
            Ok(vec![Section::Planner, Section::Up])
        );
        assert_eq!(Section::parse_all(&[]), Ok(Section::ALL.to_vec()));
        let error = Section::parse_all(&names(&["planner", "gpu"])).unwrap_err();
        assert_eq!(error.name, "gpu");
        assert!(error.to_string().contains("'gpu'"));
        assert!(!error.to_string().contains('\n'));
    }

    fn settings() -> BenchSettings {
        BenchSettings {
            sections: vec![Section::Planner],
            particles: 8,
            small_particles: 4,
            sims: 16,
            trees: 1,
            searches: 1,
            ba_steps: 2,
            training: PriorTraining::default(),
            prior_cache: PathBuf::from("cache"),
            scratch: PathBuf::from("scratch"),
            up_episodes: 1,
            exe: PathBuf::from("robrl"),
            threads: 2,
        }
    }

    #[test]
    fn the_json_holds_every_field_null_when_not_measured() {
        let mut figures = Figures::default();
        figures.number(fields::OTD_TRUE_SIMS_PER_S, 1234.5);
        figures.number(fields::STD_TRUE_SIMS_PER_S, f64::NAN);
        figures.set(fields::SNAPSHOT_DIGEST_EQUAL, true);
        let json = to_json(&settings(), &figures);
        assert_eq!(json["schema"], SCHEMA);
        assert_eq!(json["schema_version"], SCHEMA_VERSION);
        assert_eq!(json["sections"], json!(["planner"]));
        assert_eq!(json["settings"]["particles"], 8);
        assert_eq!(json["otd_true_sims_per_s"], 1234.5);
        assert_eq!(json["std_true_sims_per_s"], Value::Null);
        assert_eq!(json["snapshot_digest_equal"], true);
        for field in FIELDS {
            assert!(json.get(field.key).is_some(), "{}", field.key);
        }
        assert_eq!(json["arena_publish_ms"], Value::Null);
    }

    #[test]
    fn the_table_shows_only_what_was_measured_with_units() {
        let mut figures = Figures::default();
        figures.number(fields::ARENA_PUBLISH_MS, 1.234);
        figures.set(fields::UP_STEPS, 40u64);
        let table = render(&figures);
        assert_eq!(table.lines().count(), 2, "{table}");
        assert!(table.contains("arena publish, median") && table.contains("1.23 ms"));
        assert!(table.contains("steps timed") && table.contains(" 40"));
    }
}
