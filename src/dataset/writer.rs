//! Writes `dataset.mcap` (layout in [`super::format`]) into a temporary file beside the
//! target, renamed over it only by [`DatasetWriter::finish`]: an interrupted collect leaves
//! no file that looks finished (the temporary file is removed when the writer is dropped).
//!
//! The output is a pure function of the metadata and the records: no wall-clock times, and
//! zstd compresses single-threaded (its multi-threaded output depends on the worker count).

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use super::format::{
    self, DatasetMeta, TransitionRecord, METADATA_NAME, TRANSITION_SCHEMA_NAME, TRANSITION_TOPIC,
};
use super::DatasetError;

/// Streams transitions into an MCAP file.
pub struct DatasetWriter {
    path: PathBuf,
    // Field order matters on drop: the MCAP writer finishes into the file before the
    // temporary file is deleted.
    mcap: Option<mcap::Writer<BufWriter<File>>>,
    tmp: Option<tempfile::NamedTempFile>,
    channel_id: u16,
    state_dim: usize,
    action_dim: usize,
    sequence: u32,
    /// Simulated time at which the current episode started on the file's clock (ns).
    episode_offset_ns: u64,
    /// End of the last message written (ns), where the next episode starts.
    clock_ns: u64,
    current_episode: Option<u32>,
    written: u64,
}

impl DatasetWriter {
    /// Opens a temporary file beside `path` and writes the header, schema, channel and the
    /// metadata record.
    pub fn create(path: &Path, meta: &DatasetMeta) -> Result<DatasetWriter, DatasetError> {
        let io_err = |source| DatasetError::Write {
            path: path.to_path_buf(),
            cause: source,
        };
        let dir = match path.parent() {
            Some(p) if !p.as_os_str().is_empty() => p,
            _ => Path::new("."),
        };
        let tmp = tempfile::Builder::new()
            .prefix(".tmp-dataset-")
            .suffix(".mcap")
            .tempfile_in(dir)
            .map_err(io_err)?;
        let file = tmp.as_file().try_clone().map_err(io_err)?;
        let options = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .compression_threads(0)
            .profile(format::PROFILE)
            .library(format!("naohrl {}", env!("CARGO_PKG_VERSION")));
        let mcap_err = |source| DatasetError::Mcap {
            path: path.to_path_buf(),
            cause: source,
        };
        let mut mcap = options.create(BufWriter::new(file)).map_err(mcap_err)?;
        let schema = format::transition_json_schema(meta.state_dim(), meta.action_dim());
        let schema_id = mcap
            .add_schema(
                TRANSITION_SCHEMA_NAME,
                "jsonschema",
                schema.to_string().as_bytes(),
            )
            .map_err(mcap_err)?;
        let channel_id = mcap
            .add_channel(schema_id, TRANSITION_TOPIC, "json", &BTreeMap::new())
            .map_err(mcap_err)?;
        mcap.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.to_string(),
            metadata: meta.to_map(),
        })
        .map_err(mcap_err)?;
        Ok(DatasetWriter {
            path: path.to_path_buf(),
            mcap: Some(mcap),
            tmp: Some(tmp),
            channel_id,
            state_dim: meta.state_dim(),
            action_dim: meta.action_dim(),
            sequence: 0,
            episode_offset_ns: 0,
            clock_ns: 0,
            current_episode: None,
            written: 0,
        })
    }

    /// Transitions written so far.
    pub fn written(&self) -> u64 {
        self.written
    }

    /// Appends one transition. Episodes must come in order, their steps in order; every
    /// value must be finite and the vectors must match the metadata's layout.
    pub fn write(&mut self, record: &TransitionRecord) -> Result<(), DatasetError> {
        let bad = |message: String| DatasetError::BadRecord {
            episode: record.episode,
            step: record.step,
            message,
        };
        for (what, got, expected) in [
            ("state", record.state.len(), self.state_dim),
            ("action", record.action.len(), self.action_dim),
            ("next_state", record.next_state.len(), self.state_dim),
        ] {
            if got != expected {
                return Err(bad(format!(
                    "{what} has {got} components, the layout has {expected}"
                )));
            }
        }
        let scalars = [
            ("time_s", record.time_s),
            ("reward", record.reward),
            ("platform_pitch_rad", record.platform_pitch_rad),
            ("platform_roll_rad", record.platform_roll_rad),
        ];
        let vectors = [
            ("state", &record.state),
            ("action", &record.action),
            ("next_state", &record.next_state),
        ];
        for (what, value) in scalars.iter().copied().chain(
            vectors
                .iter()
                .flat_map(|(what, v)| v.iter().map(move |x| (*what, *x))),
        ) {
            if !value.is_finite() {
                return Err(bad(format!("{what} contains the non-finite value {value}")));
            }
        }
        if record.time_s < 0.0 {
            return Err(bad(format!("time_s is negative ({})", record.time_s)));
        }
        match self.current_episode {
            Some(e) if e == record.episode => {}
            Some(e) if record.episode < e => {
                return Err(bad(format!("episode comes after episode {e}")));
            }
            _ => {
                self.current_episode = Some(record.episode);
                self.episode_offset_ns = self.clock_ns;
            }
        }
        let log_time = self.episode_offset_ns + (record.time_s * 1e9).round() as u64;
        if log_time < self.clock_ns {
            return Err(bad("time_s goes back within the episode".into()));
        }
        self.clock_ns = log_time;
        let data = serde_json::to_vec(record).expect("a finite record serialises");
        let header = mcap::records::MessageHeader {
            channel_id: self.channel_id,
            sequence: self.sequence,
            log_time,
            publish_time: log_time,
        };
        let path = &self.path;
        self.mcap
            .as_mut()
            .expect("writer is open until finish")
            .write_to_known_channel(&header, &data)
            .map_err(|source| DatasetError::Mcap {
                path: path.clone(),
                cause: source,
            })?;
        self.sequence = self.sequence.wrapping_add(1);
        self.written += 1;
        Ok(())
    }

    /// Adds a metadata record (e.g. the collect summary) after the messages.
    pub fn write_metadata(
        &mut self,
        name: &str,
        entries: BTreeMap<String, String>,
    ) -> Result<(), DatasetError> {
        let path = &self.path;
        self.mcap
            .as_mut()
            .expect("writer is open until finish")
            .write_metadata(&mcap::records::Metadata {
                name: name.to_string(),
                metadata: entries,
            })
            .map_err(|source| DatasetError::Mcap {
                path: path.clone(),
                cause: source,
            })
    }

    /// Writes the summary and footer, syncs, and renames the file into place. Returns the
    /// file size in bytes.
    pub fn finish(mut self) -> Result<u64, DatasetError> {
        let io_err = |source| DatasetError::Write {
            path: self.path.clone(),
            cause: source,
        };
        let mut mcap = self.mcap.take().expect("writer is open until finish");
        mcap.finish().map_err(|source| DatasetError::Mcap {
            path: self.path.clone(),
            cause: source,
        })?;
        let mut buffered = mcap.into_inner();
        buffered.flush().map_err(io_err)?;
        let file = buffered.into_inner().map_err(|e| io_err(e.into_error()))?;
        file.sync_all().map_err(io_err)?;
        let bytes = file.metadata().map_err(io_err)?.len();
        let tmp = self.tmp.take().expect("temporary file exists until finish");
        crate::artifact::set_shared_permissions(tmp.path()).map_err(io_err)?;
        tmp.persist(&self.path).map_err(|e| io_err(e.error))?;
        Ok(bytes)
    }
}
