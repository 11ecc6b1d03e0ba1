//! Reads `dataset.mcap` into [`Transitions`], checking that it is complete, uncorrupted,
//! of this build's format version and of this build's state/action layout; every rejection
//! says what differs.

use std::path::{Path, PathBuf};

use super::format::{
    DatasetMeta, TransitionRecord, FORMAT_VERSION, METADATA_NAME, OLDEST_READABLE_VERSION,
    TRANSITION_SCHEMA_NAME, TRANSITION_TOPIC,
};
use super::Transitions;
use crate::task::layout;

/// Errors of the dataset writer and reader.
#[derive(Debug, thiserror::Error)]
pub enum DatasetError {
    #[error("cannot read dataset {path}: {cause}")]
    Read {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("cannot write dataset {path}: {cause}")]
    Write {
        path: PathBuf,
        cause: std::io::Error,
    },
    #[error("MCAP error in {path}: {cause}")]
    Mcap {
        path: PathBuf,
        cause: mcap::McapError,
    },
    #[error(
        "{path} is not an MCAP file (it does not start with the MCAP magic bytes): run \
         `naohrl collect` again"
    )]
    NotMcap { path: PathBuf },
    #[error(
        "dataset {path} is truncated (it does not end with the MCAP footer and magic): \
         an interrupted write? Run `naohrl collect` again"
    )]
    Truncated { path: PathBuf },
    #[error("dataset {path} is corrupt: {detail}: run `naohrl collect` again")]
    Corrupt { path: PathBuf, detail: String },
    #[error(
        "dataset {path} has format version {found}, this naohrl reads version {expected}: \
         run `naohrl collect` again"
    )]
    Version {
        path: PathBuf,
        found: u32,
        expected: u32,
    },
    #[error(
        "dataset {path} does not match this build's layout: {detail}: run `naohrl collect` again"
    )]
    Layout { path: PathBuf, detail: String },
    #[error("transition {episode}/{step}: {message}")]
    BadRecord {
        episode: u32,
        step: u32,
        message: String,
    },
}

/// A dataset: its metadata and its transitions.
#[derive(Debug, Clone)]
pub struct Dataset {
    pub meta: DatasetMeta,
    pub transitions: Transitions,
}

/// Loads every transition of the dataset at `path`.
pub fn read_transitions(path: &Path) -> Result<Transitions, DatasetError> {
    read_dataset(path).map(|d| d.transitions)
}

/// Loads the dataset at `path` with its metadata.
pub fn read_dataset(path: &Path) -> Result<Dataset, DatasetError> {
    let bytes = std::fs::read(path).map_err(|source| DatasetError::Read {
        path: path.to_path_buf(),
        cause: source,
    })?;
    read_dataset_bytes(&bytes, path)
}

/// Where the layout of `meta` differs from this build's, in words; `None` if it matches.
pub fn layout_difference(meta: &DatasetMeta) -> Option<String> {
    let expected_state = layout::state_names();
    let expected_action = layout::action_names();
    let mut differences = Vec::new();
    for (what, found, expected) in [
        ("state", &meta.state_names, &expected_state),
        ("action", &meta.action_names, &expected_action),
    ] {
        if let Some(d) = list_difference(what, found, expected) {
            differences.push(d);
        }
    }
    for (what, names, units) in [
        ("state", &meta.state_names, &meta.state_units),
        ("action", &meta.action_names, &meta.action_units),
    ] {
        let derived: Vec<String> = names.iter().map(|n| super::format::unit_of(n)).collect();
        if &derived != units {
            differences.push(format!(
                "{what} units {units:?} do not match the names' units {derived:?}"
            ));
        }
    }
    if meta.action_bound_rad != layout::ACTION_BOUND_RAD {
        differences.push(format!(
            "action bound {} rad, this build uses {} rad",
            meta.action_bound_rad,
            layout::ACTION_BOUND_RAD
        ));
    }
    (!differences.is_empty()).then(|| differences.join("; "))
}

fn list_difference(what: &str, found: &[String], expected: &[String]) -> Option<String> {
    if found == expected {
        return None;
    }
    let first = found
        .iter()
        .zip(expected)
        .position(|(a, b)| a != b)
        .map(|i| {
            format!(
                ", first difference at component {i}: dataset {:?}, this build {:?}",
                found[i], expected[i]
            )
        })
        .unwrap_or_default();
    Some(format!(
        "{what} has {} components in the dataset and {} in this build{first} (dataset {found:?}, \
         this build {expected:?})",
        found.len(),
        expected.len()
    ))
}

fn read_dataset_bytes(bytes: &[u8], path: &Path) -> Result<Dataset, DatasetError> {
    let path_buf = || path.to_path_buf();
    let corrupt = |detail: String| DatasetError::Corrupt {
        path: path.to_path_buf(),
        detail,
    };
    if !bytes.starts_with(mcap::MAGIC) {
        return Err(DatasetError::NotMcap { path: path_buf() });
    }
    if bytes.len() < 2 * mcap::MAGIC.len() + 21 || !bytes.ends_with(mcap::MAGIC) {
        return Err(DatasetError::Truncated { path: path_buf() });
    }
    check_data_section_crc(bytes).map_err(corrupt)?;
    let summary = mcap::Summary::read(bytes)
        .map_err(|e| corrupt(format!("cannot read the summary section: {e}")))?
        .ok_or_else(|| corrupt("the file has no summary section".into()))?;

    let meta_index = summary
        .metadata_indexes
        .iter()
        .find(|m| m.name == METADATA_NAME)
        .ok_or_else(|| corrupt(format!("no {METADATA_NAME:?} metadata record")))?;
    let record = mcap::read::metadata(bytes, meta_index)
        .map_err(|e| corrupt(format!("cannot read the {METADATA_NAME:?} metadata: {e}")))?;
    if let Some(found) = record.metadata.get("format_version") {
        match found.parse::<u32>() {
            Ok(v) if (OLDEST_READABLE_VERSION..=FORMAT_VERSION).contains(&v) => {}
            Ok(v) => {
                return Err(DatasetError::Version {
                    path: path_buf(),
                    found: v,
                    expected: FORMAT_VERSION,
                })
            }
            Err(_) => return Err(corrupt(format!("format_version {found:?} is not a number"))),
        }
    }
    let meta = DatasetMeta::from_map(&record.metadata).map_err(corrupt)?;
    if let Some(detail) = layout_difference(&meta) {
        return Err(DatasetError::Layout {
            path: path_buf(),
            detail,
        });
    }

    let channel = summary
        .channels
        .values()
        .find(|c| c.topic == TRANSITION_TOPIC)
        .ok_or_else(|| corrupt(format!("no {TRANSITION_TOPIC} channel")))?;
    let schema_name = channel.schema.as_ref().map(|s| s.name.as_str());
    if channel.message_encoding != "json" || schema_name != Some(TRANSITION_SCHEMA_NAME) {
        return Err(corrupt(format!(
            "channel {TRANSITION_TOPIC} has encoding {:?} and schema {schema_name:?}, expected \
             \"json\" and {TRANSITION_SCHEMA_NAME:?}",
            channel.message_encoding
        )));
    }
    let channel_id = channel.id;
    let expected_count = summary
        .stats
        .as_ref()
        .and_then(|s| s.channel_message_counts.get(&channel_id).copied());

    let (state_dim, action_dim) = (meta.state_dim(), meta.action_dim());
    let mut t = Transitions {
        state_dim,
        action_dim,
        ..Transitions::default()
    };
    let stream =
        mcap::MessageStream::new_with_options(bytes, mcap::read::Options::ValidateChunkCrcs.into())
            .map_err(|e| corrupt(e.to_string()))?;
    for (index, message) in stream.enumerate() {
        let message = message.map_err(|e| corrupt(format!("after {index} messages: {e}")))?;
        if message.channel.id != channel_id {
            continue;
        }
        let r: TransitionRecord = serde_json::from_slice(&message.data).map_err(|e| {
            corrupt(format!(
                "transition message {} is not a valid transition: {e}",
                t.len()
            ))
        })?;
        check_record(&r, state_dim, action_dim).map_err(|m| {
            corrupt(format!(
                "transition {}/{} (message {}): {m}",
                r.episode,
                r.step,
                t.len()
            ))
        })?;
        t.states.extend_from_slice(&r.state);
        t.actions.extend_from_slice(&r.action);
        t.next_states.extend_from_slice(&r.next_state);
        t.rewards.push(r.reward);
        t.terminated.push(r.terminated);
        t.truncated.push(r.truncated);
        t.episode.push(r.episode);
        t.step.push(r.step);
        t.time_s.push(r.time_s);
        t.platform_pitch_rad.push(r.platform_pitch_rad);
        t.support_foot.push(r.support_foot);
        t.gait_cycle_phase.push(r.gait_cycle_phase);
        t.physical_single_support.push(r.physical_single_support);
    }
    if let Some(expected) = expected_count {
        if expected != t.len() as u64 {
            return Err(corrupt(format!(
                "the summary counts {expected} transitions, the file holds {}",
                t.len()
            )));
        }
    }
    Ok(Dataset {
        meta,
        transitions: t,
    })
}

/// Checks the CRC-32s of the data section (every byte before the DataEnd record: metadata,
/// chunks, message indexes) and of the summary, so that a flipped byte anywhere is caught.
fn check_data_section_crc(bytes: &[u8]) -> Result<(), String> {
    const DATA_END_OPCODE: u8 = 0x0F;
    const DATA_END_LEN: usize = 1 + 8 + 4;
    let footer = mcap::read::footer(bytes).map_err(|e| format!("bad footer: {e}"))?;
    let data_end = usize::try_from(footer.summary_start)
        .ok()
        .filter(|&s| s >= mcap::MAGIC.len() + DATA_END_LEN && s <= bytes.len())
        .ok_or_else(|| "the footer points outside the file".to_string())?
        - DATA_END_LEN;
    if bytes[data_end] != DATA_END_OPCODE {
        return Err("no data-end record before the summary".into());
    }
    let saved = u32::from_le_bytes(
        bytes[data_end + 9..data_end + 13]
            .try_into()
            .expect("four bytes"),
    );
    let calculated = crc32fast::hash(&bytes[..data_end]);
    if saved != 0 && saved != calculated {
        return Err(format!(
            "data section CRC mismatch (stored {saved:08X}, computed {calculated:08X})"
        ));
    }
    // The summary CRC runs from the summary start to the footer's CRC field.
    let summary_end = bytes.len() - mcap::MAGIC.len() - 4;
    let calculated = crc32fast::hash(&bytes[data_end + DATA_END_LEN..summary_end]);
    if footer.summary_crc != 0 && footer.summary_crc != calculated {
        return Err(format!(
            "summary section CRC mismatch (stored {:08X}, computed {calculated:08X})",
            footer.summary_crc
        ));
    }
    Ok(())
}

fn check_record(r: &TransitionRecord, state_dim: usize, action_dim: usize) -> Result<(), String> {
    for (what, got, expected) in [
        ("state", r.state.len(), state_dim),
        ("action", r.action.len(), action_dim),
        ("next_state", r.next_state.len(), state_dim),
    ] {
        if got != expected {
            return Err(format!("{what} has {got} components, expected {expected}"));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dataset::writer::DatasetWriter;
    use crate::task::layout::{Foot, SupportPhase, ACTION_DIM, STATE_DIM};
    use rand::RngExt;

    /// Records with awkward floats (tiny, huge, negative zero, many digits).
    fn records(episodes: u32, steps: u32) -> Vec<TransitionRecord> {
        let mut rng = crate::seeding::rng_for(9, &[0]);
        let mut out = Vec::new();
        for episode in 0..episodes {
            for step in 0..steps {
                let mut v = |n: usize| -> Vec<f64> {
                    (0..n)
                        .map(|_| rng.random::<f64>() * 10f64.powi(rng.random_range(-300..300)))
                        .collect()
                };
                let mut state = v(STATE_DIM);
                state[0] = -0.0;
                out.push(TransitionRecord {
                    episode,
                    step,
                    time_s: 0.02 * f64::from(step + 1),
                    state,
                    action: v(ACTION_DIM),
                    reward: -1.0 / 3.0,
                    next_state: v(STATE_DIM),
                    terminated: step + 1 == steps && episode % 2 == 0,
                    truncated: step + 1 == steps && episode % 2 == 1,
                    platform_pitch_rad: 0.1 * f64::from(step),
                    platform_roll_rad: -1e-17,
                    support_foot: if step % 2 == 0 {
                        Foot::Left
                    } else {
                        Foot::Right
                    },
                    phase: SupportPhase::Single,
                    gait_cycle_phase: f64::from(step % 50) / 50.0,
                    physical_single_support: step % 3 == 0,
                })
            }
        }
        out
    }

    fn meta() -> DatasetMeta {
        DatasetMeta::current(3, "uphill", "pitch:7", "name = \"t\"\n", 11, 4, 30)
    }

    fn write(path: &Path, meta: &DatasetMeta, records: &[TransitionRecord]) {
        let mut w = DatasetWriter::create(path, meta).unwrap();
        for r in records {
            w.write(r).unwrap();
        }
        w.finish().unwrap();
    }

    fn bits(v: &[f64]) -> Vec<u64> {
        v.iter().map(|x| x.to_bits()).collect()
    }

    #[test]
    fn every_value_reads_back_bit_for_bit() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.mcap");
        let recs = records(4, 30);
        write(&path, &meta(), &recs);
        let d = read_dataset(&path).unwrap();
        assert_eq!(d.meta, meta());
        let t = &d.transitions;
        assert_eq!(t.len(), recs.len());
        assert_eq!((t.state_dim, t.action_dim), (STATE_DIM, ACTION_DIM));
        for (i, r) in recs.iter().enumerate() {
            assert_eq!(bits(t.state(i)), bits(&r.state), "state {i}");
            assert_eq!(bits(t.action(i)), bits(&r.action), "action {i}");
            assert_eq!(bits(t.next_state(i)), bits(&r.next_state), "next state {i}");
            assert_eq!(t.rewards[i].to_bits(), r.reward.to_bits());
            assert_eq!(t.time_s[i].to_bits(), r.time_s.to_bits());
            assert_eq!(
                t.platform_pitch_rad[i].to_bits(),
                r.platform_pitch_rad.to_bits()
            );
            assert_eq!(
                (t.terminated[i], t.truncated[i]),
                (r.terminated, r.truncated)
            );
            assert_eq!((t.episode[i], t.step[i]), (r.episode, r.step));
            assert_eq!(t.support_foot[i], r.support_foot);
            assert_eq!(
                t.gait_cycle_phase[i].to_bits(),
                r.gait_cycle_phase.to_bits()
            );
            assert_eq!(t.physical_single_support[i], r.physical_single_support);
        }
        // Only the finished file remains: the temporary one was renamed.
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn the_file_follows_the_mcap_json_conventions_on_a_simulated_clock() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.mcap");
        let recs = records(3, 20);
        write(&path, &meta(), &recs);
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
        let channel = summary.channels.values().next().unwrap();
        assert_eq!(
            (channel.topic.as_str(), channel.message_encoding.as_str()),
            (TRANSITION_TOPIC, "json")
        );
        let schema = channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "jsonschema");
        let schema: serde_json::Value = serde_json::from_slice(&schema.data).unwrap();
        let properties = schema["properties"].as_object().unwrap();
        let required: Vec<&str> = schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        assert!(summary
            .chunk_indexes
            .iter()
            .all(|c| c.compression == "zstd"));
        let mut last_log_time = 0;
        for (i, message) in mcap::MessageStream::new(&bytes).unwrap().enumerate() {
            let message = message.unwrap();
            let value: serde_json::Value = serde_json::from_slice(&message.data).unwrap();
            let object = value.as_object().unwrap();
            assert!(
                object.keys().all(|k| properties.contains_key(k)),
                "{object:?}"
            );
            assert!(
                required.iter().all(|k| object.contains_key(*k)),
                "{object:?}"
            );
            assert_eq!(value["state"].as_array().unwrap().len(), STATE_DIM);
            // Simulated time: episodes follow each other on one clock starting at 0.
            assert!(message.log_time >= last_log_time);
            assert_eq!(message.log_time, message.publish_time);
            last_log_time = message.log_time;
            assert_eq!(message.sequence as usize, i);
        }
        let end_s = last_log_time as f64 * 1e-9;
        let expected_end_s: f64 = (0..3).map(|_| recs[19].time_s).sum();
        assert!(
            (end_s - expected_end_s).abs() < 1e-6,
            "{end_s} vs {expected_end_s}"
        );
    }

    #[test]
    fn an_unfinished_writer_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.mcap");
        let mut w = DatasetWriter::create(&path, &meta()).unwrap();
        for r in &records(1, 5) {
            w.write(r).unwrap();
        }
        drop(w);
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn writer_rejects_bad_records_with_their_position() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = DatasetWriter::create(&dir.path().join("d.mcap"), &meta()).unwrap();
        let mut r = records(1, 1).remove(0);
        r.state.pop();
        let err = w.write(&r).unwrap_err().to_string();
        assert!(err.contains("state has 11 components"), "{err}");
        let mut r = records(1, 1).remove(0);
        r.action[3] = f64::NAN;
        let err = w.write(&r).unwrap_err().to_string();
        assert!(err.contains("action") && err.contains("NaN"), "{err}");
    }

    #[test]
    fn truncated_and_corrupt_files_are_rejected_without_panic() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.mcap");
        write(&path, &meta(), &records(4, 30));
        let bytes = std::fs::read(&path).unwrap();
        let bad = dir.path().join("bad.mcap");
        for cut in [0, 5, 8, 100, bytes.len() / 2, bytes.len() - 1] {
            std::fs::write(&bad, &bytes[..cut]).unwrap();
            let err = read_transitions(&bad).unwrap_err();
            let expected_truncated = cut >= 8;
            assert_eq!(
                matches!(err, DatasetError::Truncated { .. }),
                expected_truncated,
                "cut at {cut}: {err}"
            );
            assert!(err.to_string().contains("bad.mcap"), "{err}");
        }
        // One flipped byte anywhere (header, metadata, chunks, summary) is caught.
        for at in (8..bytes.len() - 8).step_by(331) {
            let mut flipped = bytes.clone();
            flipped[at] ^= 0x40;
            std::fs::write(&bad, &flipped).unwrap();
            assert!(read_transitions(&bad).is_err(), "flip at {at} not detected");
        }
        std::fs::write(&bad, b"hello, not an mcap file").unwrap();
        let err = read_transitions(&bad).unwrap_err();
        assert!(matches!(err, DatasetError::NotMcap { .. }), "{err}");
        let err = read_transitions(&dir.path().join("missing.mcap")).unwrap_err();
        assert!(err.to_string().contains("missing.mcap"), "{err}");
    }

    #[test]
    fn other_versions_and_layouts_are_rejected_saying_what_differs() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("d.mcap");
        let mut old = meta();
        old.format_version = FORMAT_VERSION + 1;
        write(&path, &old, &records(1, 2));
        let err = read_transitions(&path).unwrap_err().to_string();
        assert!(
            err.contains(&format!("format version {}", FORMAT_VERSION + 1))
                && err.contains(&format!("reads version {FORMAT_VERSION}")),
            "{err}"
        );

        let mut renamed = meta();
        renamed.state_names[2] = "LHipYaw_rad".into();
        write(&path, &renamed, &records(1, 2));
        let err = read_transitions(&path).unwrap_err().to_string();
        assert!(
            err.contains("component 2")
                && err.contains("LHipYaw_rad")
                && err.contains("LHipRoll_rad"),
            "{err}"
        );

        let mut shorter = meta();
        shorter.action_names.pop();
        shorter.action_units.pop();
        let recs: Vec<_> = records(1, 2)
            .into_iter()
            .map(|mut r| {
                r.action.pop();
                r
            })
            .collect();
        write(&path, &shorter, &recs);
        let err = read_transitions(&path).unwrap_err().to_string();
        assert!(
            err.contains("action has 9 components in the dataset and 10"),
            "{err}"
        );
    }
}
