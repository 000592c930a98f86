//! MCAP bags, the rosbag2 way (issue 8): writing what shatter publishes and
//! reads, and reading bags written by anyone (`ros2 bag record`, the Python
//! `rosbags` writer, Foxglove, us).
//!
//! - [`msgdef`]: the `.msg` grammar and rosbag2's `ros2msg` schema encoding
//!   (the type's text, then each dependency after 80 `=` and `MSG: pkg/Type`).
//! - [`cdr`]: CDR payloads (`00 01 00 00` header): serde mirrors in, and a
//!   dynamic, schema-driven decoder to a [`cdr::Value`] tree out.
//! - [`write`]: [`BagWriter`] (profile `ros2`, `ros2msg` schemas, `cdr`
//!   channels with `offered_qos_profiles`, zstd chunks, message indexes,
//!   summary; periodic flush for live recording; optional rosbag2 directory
//!   with `metadata.yaml`); [`record`]: [`Recorder`], the writer on its own
//!   thread behind a bounded queue, for recording live.
//! - [`read`]: [`read_bag`] (an `.mcap` file or a rosbag2 directory; strict
//!   or lenient; files without a summary read chunk by chunk) and
//!   [`extract`]: our inputs (`shatter/msg/Impact`, `shatter/msg/Projectile`)
//!   by field name from any schema.
//!
//! Times are ns since the epoch of the recording's clock (shatter: simulated
//! time from 0). This module reads and writes only the bag paths it is given.

pub mod cdr;
pub mod extract;
pub mod msgdef;
pub mod qos;
pub mod read;
pub mod record;
pub mod write;

use std::path::{Path, PathBuf};

pub use extract::{inputs, Inputs, Stamped};
pub use qos::Qos;
pub use read::{read_bag, Bag, BagMessage, Damage, ReadOptions, ReadReport};
pub use record::{Recorder, RecorderReport};
pub use write::{BagSummary, BagWriter, ChunkCompression, Encoded, Layout, WriterOptions};

/// Any bag problem: every message names the file (and offset or topic).
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// Writing failed (disk full, permission denied, ...): the writer is
    /// closed; what was flushed before stays readable.
    #[error("cannot write bag {}: {source}", path.display())]
    Write {
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Reading a file failed at the OS level.
    #[error("cannot read bag {}: {source}", path.display())]
    Read {
        /// The file or directory.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The path is not usable as a bag.
    #[error("bag {}: {message}", path.display())]
    BadPath {
        /// The path.
        path: PathBuf,
        /// Why.
        message: String,
    },
    /// The file is not valid MCAP at `offset` (truncated, corrupt chunk, bad CRC, ...).
    #[error("bag {} at byte {offset}: {message}", path.display())]
    Format {
        /// The `.mcap` file.
        path: PathBuf,
        /// Byte offset of the bad record.
        offset: u64,
        /// What is wrong.
        message: String,
    },
    /// A channel's schema text does not parse.
    #[error("bag {}, topic {topic}: schema {schema}: {source}", path.display())]
    Schema {
        /// The `.mcap` file.
        path: PathBuf,
        /// The topic using the schema.
        topic: String,
        /// The schema's name.
        schema: String,
        /// The parse error (type and line).
        source: Box<msgdef::MsgDefError>,
    },
    /// A message payload does not decode with its channel's schema.
    #[error("bag {}, topic {topic}, message at {log_time_ns} ns: {message}", path.display())]
    Decode {
        /// The `.mcap` file.
        path: PathBuf,
        /// Topic.
        topic: String,
        /// Log time of the message, ns.
        log_time_ns: u64,
        /// What is wrong.
        message: String,
    },
    /// A message could not be serialized.
    #[error("topic {topic}, message at {log_time_ns} ns: {source}")]
    Cdr {
        /// Topic.
        topic: String,
        /// Log time, ns.
        log_time_ns: u64,
        /// The serializer's error.
        source: cdr::CdrError,
    },
    /// A topic was written with two types.
    #[error("topic {topic} has type {existing}, cannot write a {new} on it")]
    TopicType {
        /// Topic.
        topic: String,
        /// Its type.
        existing: String,
        /// The other type.
        new: String,
    },
    /// The writer was finished or stopped by an earlier write error.
    #[error("bag {} is closed (finished, or stopped by an earlier error)", path.display())]
    Closed {
        /// The file.
        path: PathBuf,
    },
    /// A bug, not the input.
    #[error("internal bag error: {0}")]
    Internal(String),
}

impl BagError {
    fn from_mcap(path: &Path, e: mcap::McapError) -> BagError {
        match e {
            mcap::McapError::Io(source) => BagError::Write { path: path.to_path_buf(), source },
            other => BagError::Internal(format!("{}: {other}", path.display())),
        }
    }

    /// True for input problems (exit code 2), false for environment ones.
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            BagError::BadPath { .. }
                | BagError::Format { .. }
                | BagError::Schema { .. }
                | BagError::Decode { .. }
        )
    }

    /// True if the disk (or quota) is full.
    pub fn is_disk_full(&self) -> bool {
        matches!(self, BagError::Write { source, .. } if source.kind() == std::io::ErrorKind::StorageFull || source.raw_os_error() == Some(28))
    }
}
