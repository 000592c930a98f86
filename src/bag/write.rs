//! [`BagWriter`]: MCAP bags the way rosbag2 writes them.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use super::qos::Qos;
use super::{cdr, BagError};
use crate::msgs::RosMsg;

/// Where a bag goes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Layout {
    /// One `.mcap` file at the given path.
    #[default]
    File,
    /// A rosbag2 directory at the given path `NAME`: `NAME/NAME_0.mcap` and
    /// `NAME/metadata.yaml` (written by [`BagWriter::finish`]).
    Rosbag2Dir,
}

/// Chunk compression.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChunkCompression {
    /// zstd (rosbag2's and Foxglove's usual choice).
    #[default]
    Zstd,
    /// lz4.
    Lz4,
    /// Uncompressed chunks.
    None,
}

/// Options of a [`BagWriter`].
#[derive(Debug, Clone)]
pub struct WriterOptions {
    /// File or rosbag2 directory.
    pub layout: Layout,
    /// Chunk compression.
    pub compression: ChunkCompression,
    /// A chunk is closed once it holds this many uncompressed bytes.
    pub chunk_size: u64,
    /// [`BagWriter::maybe_flush`] closes the open chunk when it is older than
    /// this (wall time): what a killed process loses at most.
    pub flush_interval: Duration,
    /// Write to a temporary file beside the target and rename it on
    /// [`BagWriter::finish`] (a failure leaves no half file). For recording
    /// live leave it off, so a crash leaves a readable file.
    pub atomic: bool,
}

impl Default for WriterOptions {
    fn default() -> Self {
        WriterOptions {
            layout: Layout::File,
            compression: ChunkCompression::Zstd,
            chunk_size: 1 << 20,
            flush_interval: Duration::from_secs(1),
            atomic: false,
        }
    }
}

/// A message serialized for a bag: topic, type, times and CDR payload.
#[derive(Debug, Clone, PartialEq)]
pub struct Encoded {
    /// Topic.
    pub topic: String,
    /// Full type name (`pkg/msg/Type`).
    pub type_name: &'static str,
    /// The type's `ros2msg` definition.
    pub definition: &'static str,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Publish time, ns.
    pub publish_time_ns: u64,
    /// CDR payload with its 4-byte header.
    pub payload: Vec<u8>,
}

impl Encoded {
    /// Serializes `msg` (CDR) for `topic`.
    pub fn new<M: RosMsg>(
        topic: &str,
        log_time_ns: u64,
        publish_time_ns: u64,
        msg: &M,
    ) -> Result<Encoded, BagError> {
        let payload = cdr::encode(msg).map_err(|e| BagError::Cdr {
            topic: topic.to_string(),
            log_time_ns,
            source: e,
        })?;
        Ok(Encoded {
            topic: topic.to_string(),
            type_name: M::TYPE,
            definition: M::definition(),
            log_time_ns,
            publish_time_ns,
            payload,
        })
    }
}

struct ChannelInfo {
    id: u16,
    type_name: &'static str,
    qos: Qos,
    count: u64,
    sequence: u32,
}

/// What a finished bag holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BagSummary {
    /// The `.mcap` file written.
    pub file: PathBuf,
    /// Messages written.
    pub message_count: u64,
    /// Messages per topic (sorted by topic).
    pub topics: Vec<(String, String, u64)>,
    /// First and last log time, ns (0, 0 when empty).
    pub time_range_ns: (u64, u64),
}

/// Writes an MCAP bag: profile `ros2`, one `ros2msg` schema per type, `cdr`
/// channels with rosbag2's `offered_qos_profiles` metadata, zstd chunks,
/// message indexes and a summary. Messages may come in any time order.
/// Usable from one thread at a time (it is `Send`); each `write` costs a
/// CDR serialization and a buffered append (a chunk is compressed when full
/// or on `flush`).
pub struct BagWriter {
    writer: Option<mcap::Writer<BufWriter<File>>>,
    /// The `.mcap` being written (the temporary one in atomic mode).
    writing: PathBuf,
    /// The `.mcap` path once finished.
    target: PathBuf,
    /// The rosbag2 directory, in directory mode.
    dir: Option<PathBuf>,
    temp: Option<tempfile::TempPath>,
    schemas: BTreeMap<&'static str, u16>,
    channels: BTreeMap<String, ChannelInfo>,
    flush_interval: Duration,
    last_flush: Instant,
    unflushed: bool,
    count: u64,
    time_range: Option<(u64, u64)>,
}

impl BagWriter {
    /// Creates the bag at `path` (a `.mcap` file, or in [`Layout::Rosbag2Dir`]
    /// a directory `NAME` that must not exist yet or be empty).
    pub fn create(path: &Path, options: &WriterOptions) -> Result<BagWriter, BagError> {
        let io = |p: &Path, e: std::io::Error| BagError::Write { path: p.to_path_buf(), source: e };
        let (target, dir) = match options.layout {
            Layout::File => (path.to_path_buf(), None),
            Layout::Rosbag2Dir => {
                let name = path
                    .file_name()
                    .and_then(|n| n.to_str())
                    .ok_or_else(|| BagError::BadPath {
                        path: path.to_path_buf(),
                        message: "no directory name".into(),
                    })?
                    .to_string();
                if path.exists() && std::fs::read_dir(path).map_err(|e| io(path, e))?.next().is_some() {
                    return Err(BagError::BadPath {
                        path: path.to_path_buf(),
                        message: "directory exists and is not empty".into(),
                    });
                }
                std::fs::create_dir_all(path).map_err(|e| io(path, e))?;
                (path.join(format!("{name}_0.mcap")), Some(path.to_path_buf()))
            }
        };
        let (file, writing, temp) = if options.atomic {
            let parent = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
            let t = tempfile::Builder::new()
                .prefix(".shatter-bag-")
                .suffix(".mcap.part")
                .tempfile_in(parent)
                .map_err(|e| io(&target, e))?;
            let (f, tp) = t.into_parts();
            let p = tp.to_path_buf();
            (f, p, Some(tp))
        } else {
            (File::create(&target).map_err(|e| io(&target, e))?, target.clone(), None)
        };
        let compression = match options.compression {
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
            ChunkCompression::None => None,
        };
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("shatter ", env!("CARGO_PKG_VERSION")))
            .compression(compression)
            .compression_threads(0)
            .chunk_size(Some(options.chunk_size.max(1024)))
            .use_chunks(true)
            .emit_message_indexes(true)
            .emit_chunk_indexes(true)
            .emit_statistics(true)
            .emit_summary_offsets(true);
        let writer = opts.create(BufWriter::new(file)).map_err(|e| BagError::from_mcap(&writing, e))?;
        Ok(BagWriter {
            writer: Some(writer),
            writing,
            target,
            dir,
            temp,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            flush_interval: options.flush_interval,
            last_flush: Instant::now(),
            unflushed: false,
            count: 0,
            time_range: None,
        })
    }

    /// The `.mcap` file this writer produces.
    pub fn path(&self) -> &Path {
        &self.target
    }

    fn inner(&mut self) -> Result<&mut mcap::Writer<BufWriter<File>>, BagError> {
        self.writer.as_mut().ok_or_else(|| BagError::Closed { path: self.target.clone() })
    }

    /// Declares `topic` with type `M` and the QoS it is offered with. Optional:
    /// [`write`](Self::write) declares an unknown topic with [`Qos::for_topic`].
    pub fn add_topic<M: RosMsg>(&mut self, topic: &str, qos: Qos) -> Result<(), BagError> {
        self.add_topic_raw(topic, M::TYPE, M::definition(), qos)
    }

    fn add_topic_raw(
        &mut self,
        topic: &str,
        type_name: &'static str,
        definition: &'static str,
        qos: Qos,
    ) -> Result<(), BagError> {
        if let Some(c) = self.channels.get(topic) {
            if c.type_name != type_name {
                return Err(BagError::TopicType {
                    topic: topic.to_string(),
                    existing: c.type_name.to_string(),
                    new: type_name.to_string(),
                });
            }
            return Ok(());
        }
        let schema_id = match self.schemas.get(type_name) {
            Some(&id) => id,
            None => {
                if definition.is_empty() {
                    return Err(BagError::Internal(format!("no embedded definition for {type_name}")));
                }
                let path = self.writing.clone();
                let id = self
                    .inner()?
                    .add_schema(type_name, "ros2msg", definition.as_bytes())
                    .map_err(|e| self.fail(&path, e))?;
                self.schemas.insert(type_name, id);
                id
            }
        };
        let metadata = BTreeMap::from([("offered_qos_profiles".to_string(), qos.offered_profiles_yaml())]);
        let path = self.writing.clone();
        let id =
            self.inner()?.add_channel(schema_id, topic, "cdr", &metadata).map_err(|e| self.fail(&path, e))?;
        self.channels.insert(topic.to_string(), ChannelInfo { id, type_name, qos, count: 0, sequence: 0 });
        Ok(())
    }

    fn fail(&mut self, path: &Path, e: mcap::McapError) -> BagError {
        // After an I/O error the file is not trustworthy: stop writing.
        let err = BagError::from_mcap(path, e);
        if matches!(err, BagError::Write { .. }) {
            if let Some(w) = self.writer.take() {
                // Dropping would try to write the summary again; ignore what it says.
                drop(w);
            }
        }
        err
    }

    /// Writes one message on `topic`, log time and publish time in ns
    /// (shatter stamps both with simulated time).
    pub fn write<M: RosMsg>(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        publish_time_ns: u64,
        msg: &M,
    ) -> Result<(), BagError> {
        let e = Encoded::new(topic, log_time_ns, publish_time_ns, msg)?;
        self.write_encoded(&e)
    }

    /// Writes a message serialized beforehand (e.g. in another thread, see
    /// [`super::Recorder`]).
    pub fn write_encoded(&mut self, e: &Encoded) -> Result<(), BagError> {
        let (topic, log_time_ns, publish_time_ns) = (e.topic.as_str(), e.log_time_ns, e.publish_time_ns);
        if !self.channels.contains_key(topic) {
            self.add_topic_raw(topic, e.type_name, e.definition, Qos::for_topic(topic))?;
        }
        let payload = &e.payload;
        let c = self.channels.get_mut(topic).expect("declared above");
        if c.type_name != e.type_name {
            return Err(BagError::TopicType {
                topic: topic.to_string(),
                existing: c.type_name.to_string(),
                new: e.type_name.to_string(),
            });
        }
        let header = mcap::records::MessageHeader {
            channel_id: c.id,
            sequence: c.sequence,
            log_time: log_time_ns,
            publish_time: publish_time_ns,
        };
        c.sequence = c.sequence.wrapping_add(1);
        c.count += 1;
        let path = self.writing.clone();
        self.inner()?.write_to_known_channel(&header, payload).map_err(|e| self.fail(&path, e))?;
        self.count += 1;
        self.unflushed = true;
        self.time_range = Some(match self.time_range {
            None => (log_time_ns, log_time_ns),
            Some((a, b)) => (a.min(log_time_ns), b.max(log_time_ns)),
        });
        Ok(())
    }

    /// Closes the open chunk and flushes it to the file (a reader then sees
    /// every message written so far, through the recovery path).
    pub fn flush(&mut self) -> Result<(), BagError> {
        let path = self.writing.clone();
        self.inner()?.flush().map_err(|e| self.fail(&path, e))?;
        self.unflushed = false;
        self.last_flush = Instant::now();
        Ok(())
    }

    /// [`flush`](Self::flush)es if messages are waiting and the last flush
    /// is at least the flush interval (wall time) before `now`. Call it from
    /// the recording loop; returns whether it flushed.
    pub fn maybe_flush(&mut self, now: Instant) -> Result<bool, BagError> {
        if self.unflushed && now.saturating_duration_since(self.last_flush) >= self.flush_interval {
            self.flush()?;
            return Ok(true);
        }
        Ok(false)
    }

    /// Writes the summary and footer (and in directory mode `metadata.yaml`),
    /// renames an atomic bag into place, and reports what was written.
    pub fn finish(mut self) -> Result<BagSummary, BagError> {
        let path = self.writing.clone();
        let mut w = self.writer.take().ok_or_else(|| BagError::Closed { path: self.target.clone() })?;
        w.finish().map_err(|e| BagError::from_mcap(&path, e))?;
        let mut buf = w.into_inner();
        use std::io::Write;
        buf.flush().map_err(|e| BagError::Write { path: path.clone(), source: e })?;
        let file =
            buf.into_inner().map_err(|e| BagError::Write { path: path.clone(), source: e.into_error() })?;
        file.sync_all().map_err(|e| BagError::Write { path: path.clone(), source: e })?;
        drop(file);
        if let Some(t) = self.temp.take() {
            // A temporary file is created 0600; a bag is an ordinary output file.
            set_readable(&path);
            t.persist(&self.target)
                .map_err(|e| BagError::Write { path: self.target.clone(), source: e.error })?;
        }
        let (t0, t1) = self.time_range.unwrap_or((0, 0));
        let topics: Vec<(String, String, u64)> =
            self.channels.iter().map(|(t, c)| (t.clone(), c.type_name.to_string(), c.count)).collect();
        if let Some(dir) = &self.dir {
            let yaml = self.metadata_yaml(t0, t1);
            let p = dir.join("metadata.yaml");
            std::fs::write(&p, yaml).map_err(|e| BagError::Write { path: p.clone(), source: e })?;
        }
        Ok(BagSummary {
            file: self.target.clone(),
            message_count: self.count,
            topics,
            time_range_ns: (t0, t1),
        })
    }

    /// rosbag2's `metadata.yaml` (version 9) for this bag.
    fn metadata_yaml(&self, t0: u64, t1: u64) -> String {
        let file = self.target.file_name().and_then(|n| n.to_str()).unwrap_or("bag_0.mcap").to_string();
        let q = |s: &str| serde_json::to_string(s).unwrap_or_default(); // a JSON string is a YAML double-quoted scalar
        let duration = t1 - t0;
        let mut y = String::new();
        y.push_str("rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n");
        y.push_str(&format!(
            "  duration:\n    nanoseconds: {duration}\n  starting_time:\n    nanoseconds_since_epoch: {t0}\n"
        ));
        y.push_str(&format!("  message_count: {}\n  topics_with_message_count:\n", self.count));
        for (topic, c) in &self.channels {
            // Version 9 (Jazzy, Kilted): the profiles as a YAML sequence (the
            // MCAP channel metadata holds the same YAML as text).
            let profiles: String =
                c.qos.offered_profiles_yaml().lines().map(|l| format!("          {l}\n")).collect();
            y.push_str(&format!(
                "    - topic_metadata:\n        name: {}\n        type: {}\n        serialization_format: cdr\n        offered_qos_profiles:\n{profiles}        type_description_hash: \"\"\n      message_count: {}\n",
                q(topic),
                c.type_name,
                c.count
            ));
        }
        if self.channels.is_empty() {
            y.push_str("    []\n");
        }
        y.push_str("  compression_format: \"\"\n  compression_mode: \"\"\n");
        y.push_str(&format!("  relative_file_paths:\n    - {}\n", q(&file)));
        y.push_str(&format!(
            "  files:\n    - path: {}\n      starting_time:\n        nanoseconds_since_epoch: {t0}\n      duration:\n        nanoseconds: {duration}\n      message_count: {}\n",
            q(&file),
            self.count
        ));
        y.push_str("  custom_data: ~\n  ros_distro: kilted\n");
        y
    }
}

#[cfg(unix)]
fn set_readable(path: &Path) {
    use std::os::unix::fs::PermissionsExt;
    let _ = std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o644));
}

#[cfg(not(unix))]
fn set_readable(_path: &Path) {}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writer_is_send() {
        fn send<T: Send>() {}
        send::<BagWriter>();
    }
}
