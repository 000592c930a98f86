//! [`read_bag`]: every message of an MCAP file or rosbag2 directory, decoded
//! through the bag's own schemas, in log-time order.
//!
//! The reader walks the records from the start (it never needs the summary,
//! so a truncated file or one a killed recorder left without a summary reads
//! the same way), decompresses and CRC-checks each chunk, and decodes each
//! `cdr` message with its channel's `ros2msg` schema. Strict mode stops at
//! the first problem with an error naming the file and offset or topic;
//! lenient mode uses everything readable and lists the damage.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use super::cdr::{self, Value};
use super::msgdef::{normalize_type_name, Schema};
use super::BagError;

const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";
const OP_SCHEMA: u8 = 0x03;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;
const OP_CHUNK: u8 = 0x06;
const OP_FOOTER: u8 = 0x02;
const OP_DATA_END: u8 = 0x0F;
/// Chunks claiming more than this uncompressed are treated as corrupt, bytes.
const MAX_CHUNK: u64 = 1 << 31;
/// ... or more than this times their compressed size (zstd and lz4 stay far below).
const MAX_RATIO: u64 = 4096;

/// How to read.
#[derive(Debug, Clone, Default)]
pub struct ReadOptions {
    /// Use everything readable and count the damage instead of failing.
    pub lenient: bool,
    /// Topic remappings `(from, to)`, exact names, applied as read.
    pub remap: Vec<(String, String)>,
    /// Decode only these types (`pkg/msg/Type` or `pkg/Type`); `None`: all.
    /// Messages of other types are counted in [`ReadReport::skipped`].
    pub only_types: Option<Vec<String>>,
}

/// One problem found in lenient mode.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Damage {
    /// The `.mcap` file.
    pub file: PathBuf,
    /// Byte offset of the bad record (0 when not tied to one).
    pub offset: u64,
    /// What was wrong and what was lost.
    pub message: String,
}

/// What reading found besides the messages.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct ReadReport {
    /// The `.mcap` files read, in order.
    pub files: Vec<PathBuf>,
    /// Whether every file had a summary section (false: read by recovery).
    pub summary_present: bool,
    /// Messages decoded.
    pub messages: u64,
    /// Messages not decoded because of their type or encoding, per topic
    /// (after remapping): not `cdr`/`ros2msg`, or not in `only_types`.
    pub skipped: BTreeMap<String, u64>,
    /// Problems tolerated in lenient mode (empty in strict mode).
    pub damage: Vec<Damage>,
}

/// One decoded message.
#[derive(Debug, Clone, PartialEq)]
pub struct BagMessage {
    /// Topic (after remapping).
    pub topic: String,
    /// Type as the bag names it (`pkg/msg/Type`).
    pub type_name: String,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// Publish time, ns.
    pub publish_time_ns: u64,
    /// The decoded message.
    pub value: Value,
}

/// A topic in the bag.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicInfo {
    /// Topic (after remapping).
    pub topic: String,
    /// Type name (schema name).
    pub type_name: String,
    /// Message encoding (`cdr`).
    pub message_encoding: String,
    /// Channel metadata (`offered_qos_profiles`, ...).
    pub metadata: BTreeMap<String, String>,
}

/// A bag read into memory.
#[derive(Debug, Clone, Default)]
pub struct Bag {
    /// Every decoded message, sorted by log time (ties keep file order).
    pub messages: Vec<BagMessage>,
    /// Topics seen, sorted by topic.
    pub topics: Vec<TopicInfo>,
    /// What was skipped or damaged.
    pub report: ReadReport,
}

struct Channel {
    topic: String,
    type_name: String,
    /// None: skipped (encoding, type filter or a schema that does not parse in lenient mode).
    schema: Option<Arc<Schema>>,
}

struct FileReader<'a> {
    path: &'a Path,
    opts: &'a ReadOptions,
    schemas: BTreeMap<u16, (String, String, Vec<u8>)>,
    channels: BTreeMap<u16, Channel>,
    topics: &'a mut BTreeMap<String, TopicInfo>,
    report: &'a mut ReadReport,
    out: &'a mut Vec<BagMessage>,
}

fn le_u64(b: &[u8]) -> u64 {
    u64::from_le_bytes(b[..8].try_into().expect("8 bytes"))
}

impl FileReader<'_> {
    fn damage(&mut self, offset: u64, message: String) -> Result<(), BagError> {
        if self.opts.lenient {
            self.report.damage.push(Damage { file: self.path.to_path_buf(), offset, message });
            Ok(())
        } else {
            Err(BagError::Format { path: self.path.to_path_buf(), offset, message })
        }
    }

    fn remap(&self, topic: &str) -> String {
        self.opts
            .remap
            .iter()
            .find(|(f, _)| f == topic)
            .map(|(_, t)| t.clone())
            .unwrap_or_else(|| topic.to_string())
    }

    fn wanted(&self, type_name: &str) -> bool {
        match &self.opts.only_types {
            None => true,
            Some(list) => {
                let n = normalize_type_name(type_name);
                list.iter().any(|t| normalize_type_name(t) == n)
            }
        }
    }

    fn add_channel(&mut self, ch: mcap::records::Channel) -> Result<(), BagError> {
        if self.channels.contains_key(&ch.id) {
            return Ok(()); // repeated (summary or per-chunk copies)
        }
        let topic = self.remap(&ch.topic);
        let (type_name, encoding, data) = match self.schemas.get(&ch.schema_id) {
            Some((n, e, d)) => (n.clone(), e.clone(), d.clone()),
            None => (String::new(), String::new(), Vec::new()),
        };
        let decodable = ch.message_encoding == "cdr" && encoding == "ros2msg" && self.wanted(&type_name);
        let schema = if decodable {
            let text = String::from_utf8_lossy(&data);
            match Schema::parse(&type_name, &text) {
                Ok(s) => Some(Arc::new(s)),
                Err(source) => {
                    if !self.opts.lenient {
                        return Err(BagError::Schema {
                            path: self.path.to_path_buf(),
                            topic,
                            schema: type_name,
                            source: Box::new(source),
                        });
                    }
                    self.report.damage.push(Damage {
                        file: self.path.to_path_buf(),
                        offset: 0,
                        message: format!("topic {topic}: schema {type_name} does not parse ({source}); its messages are skipped"),
                    });
                    None
                }
            }
        } else {
            None
        };
        self.topics.entry(topic.clone()).or_insert_with(|| TopicInfo {
            topic: topic.clone(),
            type_name: type_name.clone(),
            message_encoding: ch.message_encoding.clone(),
            metadata: ch.metadata.clone(),
        });
        self.channels.insert(ch.id, Channel { topic, type_name, schema });
        Ok(())
    }

    /// Handles one record; `offset` is where it starts (for errors).
    fn record(&mut self, rec: mcap::records::Record<'_>, offset: u64, in_data: bool) -> Result<(), BagError> {
        use mcap::records::Record;
        match rec {
            Record::Schema { header, data } => {
                self.schemas.entry(header.id).or_insert((header.name, header.encoding, data.into_owned()));
            }
            Record::Channel(ch) => self.add_channel(ch)?,
            Record::Message { header, data } if in_data => {
                let Some(ch) = self.channels.get(&header.channel_id) else {
                    return self.damage(offset, format!("message on unknown channel {}", header.channel_id));
                };
                let Some(schema) = ch.schema.clone() else {
                    *self.report.skipped.entry(ch.topic.clone()).or_insert(0) += 1;
                    return Ok(());
                };
                match cdr::decode(&schema, &data) {
                    Ok(value) => {
                        self.report.messages += 1;
                        self.out.push(BagMessage {
                            topic: ch.topic.clone(),
                            type_name: ch.type_name.clone(),
                            log_time_ns: header.log_time,
                            publish_time_ns: header.publish_time,
                            value,
                        });
                    }
                    Err(e) => {
                        let (topic, log_time_ns) = (ch.topic.clone(), header.log_time);
                        if !self.opts.lenient {
                            return Err(BagError::Decode {
                                path: self.path.to_path_buf(),
                                topic,
                                log_time_ns,
                                message: e.to_string(),
                            });
                        }
                        self.report.damage.push(Damage {
                            file: self.path.to_path_buf(),
                            offset,
                            message: format!(
                                "topic {topic}, message at {log_time_ns} ns does not decode: {e}"
                            ),
                        });
                    }
                }
            }
            _ => {}
        }
        Ok(())
    }

    /// `whole`: the chunk record with its opcode and length; `body`: its content.
    fn chunk(&mut self, whole: &[u8], body: &[u8], offset: u64) -> Result<(), BagError> {
        let header = match mcap::parse_record(OP_CHUNK, body) {
            Ok(mcap::records::Record::Chunk { header, .. }) => header,
            Ok(_) => {
                return self.damage(offset, "chunk record does not parse as a chunk; chunk skipped".into())
            }
            Err(e) => {
                return self.damage(offset, format!("chunk header does not parse ({e}); chunk skipped"))
            }
        };
        // Sizes from a corrupt header must not become huge allocations.
        if header.uncompressed_size > MAX_CHUNK
            || header.uncompressed_size > header.compressed_size.saturating_mul(MAX_RATIO).max(1 << 20)
            || (header.compression.is_empty() && header.uncompressed_size != header.compressed_size)
        {
            return self.damage(
                offset,
                format!("chunk claims {} uncompressed bytes; chunk skipped", header.uncompressed_size),
            );
        }
        // Collect first: a chunk whose CRC fails at its end contributes nothing.
        // mcap's sans-io reader with a record length limit (no record inside
        // a chunk is longer than the chunk), so corrupt lengths never become
        // huge allocations; it decompresses and checks the chunk's CRC.
        let limit = header.uncompressed_size.max(64) as usize;
        let records = match chunk_records(whole, limit) {
            Ok(r) => r,
            Err(e) => return self.damage(offset, format!("chunk is corrupt ({e}); chunk skipped")),
        };
        for rec in records {
            self.record(rec, offset, true)?;
        }
        Ok(())
    }

    /// Walks the whole file. Returns whether it had a summary section.
    fn walk(&mut self, buf: &[u8]) -> Result<bool, BagError> {
        let fmt = |offset: u64, message: &str| BagError::Format {
            path: self.path.to_path_buf(),
            offset,
            message: message.to_string(),
        };
        if buf.is_empty() {
            return Err(fmt(0, "empty file (not an MCAP file)"));
        }
        if buf.len() < 8 || &buf[..8] != MAGIC {
            return Err(fmt(0, "not an MCAP file (bad magic)"));
        }
        let mut pos = 8usize;
        let mut in_data = true;
        loop {
            let left = buf.len() - pos;
            if left == 0 {
                self.damage(
                    pos as u64,
                    "file ends without a footer (truncated; read without a summary)".into(),
                )?;
                return Ok(false);
            }
            if left < 9 {
                self.damage(pos as u64, format!("truncated record header ({left} bytes)"))?;
                return Ok(false);
            }
            let op = buf[pos];
            let len = le_u64(&buf[pos + 1..]);
            if len > (left - 9) as u64 {
                self.damage(
                    pos as u64,
                    format!("record (opcode 0x{op:02x}) of {len} bytes runs past the end of the file ({} left): truncated", left - 9),
                )?;
                return Ok(false);
            }
            let body = &buf[pos + 9..pos + 9 + len as usize];
            match op {
                OP_FOOTER => {
                    let summary = match mcap::parse_record(op, body) {
                        Ok(mcap::records::Record::Footer(f)) => f.summary_start != 0,
                        _ => false,
                    };
                    let end = pos + 9 + len as usize;
                    if buf.len() < end + 8 || &buf[end..end + 8] != MAGIC {
                        self.damage(end as u64, "no closing magic after the footer".into())?;
                    }
                    return Ok(summary);
                }
                OP_DATA_END => in_data = false,
                OP_CHUNK if in_data => self.chunk(&buf[pos..pos + 9 + len as usize], body, pos as u64)?,
                OP_SCHEMA | OP_CHANNEL | OP_MESSAGE => match mcap::parse_record(op, body) {
                    Ok(rec) => self.record(rec, pos as u64, in_data)?,
                    Err(e) => {
                        self.damage(pos as u64, format!("record (opcode 0x{op:02x}) does not parse: {e}"))?
                    }
                },
                _ => {}
            }
            pos += 9 + len as usize;
        }
    }
}

/// The records inside one chunk record (`whole`: opcode, length, body).
fn chunk_records(whole: &[u8], limit: usize) -> Result<Vec<mcap::records::Record<'static>>, String> {
    use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let mut r = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut input = whole;
    let mut out = Vec::new();
    while let Some(ev) = r.next_event() {
        match ev.map_err(|e| e.to_string())? {
            LinearReadEvent::ReadRequest(need) => {
                let n = need.min(input.len());
                r.insert(n).copy_from_slice(&input[..n]);
                r.notify_read(n);
                input = &input[n..];
            }
            LinearReadEvent::Record { opcode, data } => {
                out.push(mcap::parse_record(opcode, data).map_err(|e| e.to_string())?.into_owned());
            }
        }
    }
    Ok(out)
}

/// The `.mcap` files of a rosbag2 directory: those named in `metadata.yaml`
/// (`relative_file_paths`), else every `*.mcap` in it, sorted.
fn directory_files(
    dir: &Path,
    opts: &ReadOptions,
    report: &mut ReadReport,
) -> Result<Vec<PathBuf>, BagError> {
    let meta = dir.join("metadata.yaml");
    if meta.is_file() {
        let text =
            std::fs::read_to_string(&meta).map_err(|e| BagError::Read { path: meta.clone(), source: e })?;
        let parsed: Result<Vec<PathBuf>, String> =
            serde_yaml_ng::from_str::<serde_yaml_ng::Value>(&text).map_err(|e| e.to_string()).and_then(|v| {
                let info = &v["rosbag2_bagfile_information"];
                let storage = info["storage_identifier"].as_str().unwrap_or("mcap");
                if storage != "mcap" {
                    return Err(format!("storage_identifier is '{storage}', only mcap is supported"));
                }
                let list = info["relative_file_paths"].as_sequence().ok_or("no relative_file_paths list")?;
                list.iter()
                    .map(|p| {
                        p.as_str()
                            .map(|s| dir.join(s))
                            .ok_or_else(|| "a file path is not a string".to_string())
                    })
                    .collect()
            });
        match parsed {
            Ok(files) if !files.is_empty() => return Ok(files),
            Ok(_) => {}
            Err(message) if !opts.lenient => {
                return Err(BagError::BadPath { path: meta, message: format!("metadata.yaml: {message}") })
            }
            Err(message) => report.damage.push(Damage {
                file: meta.clone(),
                offset: 0,
                message: format!("metadata.yaml: {message}; reading every .mcap in the directory"),
            }),
        }
    }
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| BagError::Read { path: dir.to_path_buf(), source: e })?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "mcap"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(BagError::BadPath {
            path: dir.to_path_buf(),
            message: "directory holds no .mcap file".into(),
        });
    }
    Ok(files)
}

/// Reads an `.mcap` file or a rosbag2 directory (see the module doc).
pub fn read_bag(path: &Path, opts: &ReadOptions) -> Result<Bag, BagError> {
    let mut report = ReadReport { summary_present: true, ..ReadReport::default() };
    let files =
        if path.is_dir() { directory_files(path, opts, &mut report)? } else { vec![path.to_path_buf()] };
    let mut topics = BTreeMap::new();
    let mut messages = Vec::new();
    for file in &files {
        let buf = match std::fs::read(file) {
            Ok(b) => b,
            Err(e) if opts.lenient && files.len() > 1 => {
                report.damage.push(Damage {
                    file: file.clone(),
                    offset: 0,
                    message: format!("cannot read: {e}"),
                });
                continue;
            }
            Err(e) => return Err(BagError::Read { path: file.clone(), source: e }),
        };
        let mut r = FileReader {
            path: file,
            opts,
            schemas: BTreeMap::new(),
            channels: BTreeMap::new(),
            topics: &mut topics,
            report: &mut report,
            out: &mut messages,
        };
        match r.walk(&buf) {
            Ok(summary) => report.summary_present &= summary,
            Err(e @ BagError::Format { offset: 0, .. }) if opts.lenient && files.len() > 1 => {
                report.summary_present = false;
                report.damage.push(Damage { file: file.clone(), offset: 0, message: e.to_string() });
            }
            Err(e) => return Err(e),
        }
        report.files.push(file.clone());
    }
    messages.sort_by_key(|m| m.log_time_ns); // stable: ties keep file order
    Ok(Bag { messages, topics: topics.into_values().collect(), report })
}
