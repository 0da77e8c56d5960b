//! The figures `robrl bench` reports: one stable field name each, its unit in the name, the
//! section that measures it and the label of the human table (docs/bench.md documents them).
//!
//! Guarantees: every key is unique, ends with its unit (`_ms`, `_us`, `_s`, `_mib`, `_kib`,
//! `_per_s`, `_pct`) or is a count or a flag, and belongs to exactly one section; [`FIELDS`]
//! lists every field in table order. A field name never changes meaning within one
//! [`super::SCHEMA_VERSION`].

use super::Section;

/// One reported figure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Field {
    /// The JSON key (stable; the unit is in the name).
    pub key: &'static str,
    /// The section that measures it.
    pub section: Section,
    /// The unit printed in the table ("" for counts and flags).
    pub unit: &'static str,
    /// The table's label.
    pub label: &'static str,
}

macro_rules! fields {
    ($($name:ident = $key:literal, $section:ident, $unit:literal, $label:literal;)*) => {
        $(
            #[doc = $label]
            pub const $name: Field = Field {
                key: $key,
                section: Section::$section,
                unit: $unit,
                label: $label,
            };
        )*
        /// Every field, in table order.
        pub const FIELDS: &[Field] = &[$($name),*];
    };
}

fields! {
    OTD_TRUE_SIMS_PER_S = "otd_true_sims_per_s", Planner, "sims/s",
        "POMCP on the true OTD simulator";
    STD_TRUE_SIMS_PER_S = "std_true_sims_per_s", Planner, "sims/s",
        "POMCP on the true STD simulator";

    MLP_FORWARD_US = "mlp_forward_us", Learner, "us",
        "transition net forward (128 wide)";
    MLP_SGD_STEP_US = "mlp_sgd_step_us", Learner, "us",
        "transition net forward + backward + SGD step";
    OTD_BA_PLAN_1024_SIMS_MS = "otd_ba_plan_1024_sims_ms", Learner, "ms",
        "POMCP on the OTD Bayes-adaptive model, P = 1024, 1024 sims, median after a real update";
    OTD_BA_PLAN_TREES = "otd_ba_plan_trees", Learner, "",
        "planning trees of that search";
    OTD_BA_PLAN_1024_SIMS_ONE_TREE_MS = "otd_ba_plan_1024_sims_one_tree_ms", Learner, "ms",
        "the same search with one tree";
    OTD_BA_SIMS_PER_S_P1024 = "otd_ba_sims_per_s_p1024", Learner, "sims/s",
        "POMCP on the OTD Bayes-adaptive model, P = 1024, those trees";
    OTD_BA_SIMS_PER_S_P64 = "otd_ba_sims_per_s_p64", Learner, "sims/s",
        "POMCP on the OTD Bayes-adaptive model, P = 64, those trees";
    BELIEF_UPDATE_P1024_MS = "belief_update_p1024_ms", Learner, "ms",
        "belief update, P = 1024, median over the episode's updates";
    BELIEF_UPDATE_P1024_FIRST_MS = "belief_update_p1024_first_ms", Learner, "ms",
        "belief update, P = 1024, the first one";
    BELIEF_UPDATE_P1024_CHUNKED_MS = "belief_update_p1024_chunked_ms", Learner, "ms",
        "belief update, P = 1024, in one chunk per core on the cores (median)";
    BELIEF_UPDATE_CHUNKS = "belief_update_chunks", Learner, "",
        "chunks (= cores) of that update";
    BELIEF_UPDATES = "belief_updates", Learner, "",
        "belief updates measured";
    BELIEF_UPDATE_ACCEPTANCE_PCT = "belief_update_acceptance_pct", Learner, "%",
        "belief update acceptance rate (mean)";
    PARTICLE_NETWORKS_KIB = "particle_networks_kib", Learner, "KiB",
        "network memory of one particle with its own networks";
    BELIEF_NETWORKS_AFTER_UPDATE_MIB = "belief_networks_after_update_mib", Learner, "MiB",
        "belief network memory after the first update, P = 1024";

    PRIOR_OTD_6_MEMBERS_S = "prior_otd_6_members_s", Prior, "s",
        "prior training, every OTD member (factored), all threads";
    PRIOR_OTD_MEMBERS = "prior_otd_members", Prior, "",
        "OTD prior members trained";
    PRIOR_THREADS = "prior_threads", Prior, "",
        "threads that trained them";

    SNAPSHOT_SETS = "snapshot_sets", Snapshot, "",
        "snapshot, P = 1024: distinct network sets";
    SNAPSHOT_FILE_MIB = "snapshot_file_mib", Snapshot, "MiB",
        "snapshot file size";
    SNAPSHOT_WRITE_MS = "snapshot_write_ms", Snapshot, "ms",
        "snapshot write (encode, fsync, rename, dir fsync)";
    SNAPSHOT_RESTORE_MS = "snapshot_restore_ms", Snapshot, "ms",
        "snapshot restore (read, CRC, decode, check, rebuild)";
    SNAPSHOT_READ_MS = "snapshot_read_ms", Snapshot, "ms",
        "  of which read, CRC and decode";
    SNAPSHOT_DIGEST_EQUAL = "snapshot_digest_equal", Snapshot, "",
        "restored belief digest equals the original";

    UP_STEPS = "up_steps", Up, "",
        "robrl up: steps timed";
    UP_PLANNING_MS = "up_planning_ms", Up, "ms",
        "robrl up: planning, median";
    UP_BELIEF_UPDATE_MS = "up_belief_update_ms", Up, "ms",
        "robrl up: belief update, median";
    ARENA_PUBLISH_MS = "arena_publish_ms", Up, "ms",
        "robrl up: arena publish, median";
    BELIEF_HANDOFF_US = "belief_handoff_us", Up, "us",
        "robrl up: belief hand-off to the planner, median";
    JOURNAL_FSYNC_MS = "journal_fsync_ms", Up, "ms",
        "robrl up: journal append and fsync, median";
    STEP_OVERHEAD_MS = "step_overhead_ms", Up, "ms",
        "robrl up: messaging, controller and world, median";
    STEP_OUTSIDE_PLANNING_MS = "step_outside_planning_ms", Up, "ms",
        "robrl up: per-step time outside planning, median";
    LEARNER_PLANNER_PSS_MIB = "learner_planner_pss_mib", Up, "MiB",
        "robrl up: learner + planner PSS, peak";
    LEARNER_PEAK_PSS_MIB = "learner_peak_pss_mib", Up, "MiB",
        "robrl up: learner PSS, peak";
    LEARNER_PEAK_RSS_MIB = "learner_peak_rss_mib", Up, "MiB",
        "robrl up: learner RSS, peak";
    PLANNER_PEAK_PSS_MIB = "planner_peak_pss_mib", Up, "MiB",
        "robrl up: planner PSS, peak";
    PLANNER_PEAK_RSS_MIB = "planner_peak_rss_mib", Up, "MiB",
        "robrl up: planner RSS, peak";
    UP_MEMORY_SAMPLES = "up_memory_samples", Up, "",
        "robrl up: memory samples taken";
    UP_WALL_S = "up_wall_s", Up, "s",
        "robrl up: the whole run, start to exit";

    RECORD_PAIRS = "record_pairs", Record, "",
        "robrl up without and with --record: pairs of runs";
    RECORD_PLAIN_OUTSIDE_PLANNING_MS = "record_plain_outside_planning_ms", Record, "ms",
        "per-step time outside planning without --record, median of the pooled steps";
    RECORD_OUTSIDE_PLANNING_MS = "record_outside_planning_ms", Record, "ms",
        "the same with --record";
    RECORD_ADDED_MS = "record_added_ms", Record, "ms",
        "what --record adds per step, difference of the pooled medians";
    RECORD_FILE_MIB = "record_file_mib", Record, "MiB",
        "the recording of one run";
    RECORD_RETURNS_EQUAL = "record_returns_equal", Record, "",
        "1: every recorded run returned what its plain run did";
}

/// The field whose key is `key`.
pub fn field(key: &str) -> Option<&'static Field> {
    FIELDS.iter().find(|f| f.key == key)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_unique_and_name_their_unit() {
        let mut keys: Vec<&str> = FIELDS.iter().map(|f| f.key).collect();
        keys.sort_unstable();
        keys.dedup();
        assert_eq!(keys.len(), FIELDS.len(), "a key given twice");
        let suffixes = ["_ms", "_us", "_s", "_mib", "_kib", "_per_s", "_pct"];
        for f in FIELDS {
            let named = f.key.contains("_per_s_") || suffixes.iter().any(|s| f.key.ends_with(s));
            assert_eq!(named, !f.unit.is_empty(), "{}: unit {:?}", f.key, f.unit);
        }
    }

    #[test]
    fn every_section_has_fields_and_docs_name_every_field() {
        for section in Section::ALL {
            assert!(FIELDS.iter().any(|f| f.section == section), "{section:?}");
        }
        let docs = include_str!("../../../docs/bench.md");
        for f in FIELDS {
            assert!(
                docs.contains(&format!("`{}`", f.key)),
                "docs/bench.md lacks {}",
                f.key
            );
        }
        assert_eq!(field("arena_publish_ms"), Some(&ARENA_PUBLISH_MS));
        assert_eq!(field("no_such_ms"), None);
    }
}
