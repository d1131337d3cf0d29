//! TensorBoard event files: the metrics log again, in the format
//! `tensorboard --logdir` reads.
//!
//! A file is a sequence of TFRecords (`u64` length, masked CRC-32C of the
//! length, the bytes, masked CRC-32C of the bytes; little-endian), each the
//! serialized `Event` proto of TensorFlow's `event.proto`; the first event
//! names the format (`brain.Event:2`), the rest each carry one `Summary` of
//! `simple_value` scalars. Only the fields nudge writes are declared below
//! (prost derives their encoding; field numbers are TensorFlow's), so no
//! `.proto` file or `protoc` is needed.
//!
//! Each learner stint writes its own file (the name holds its start time,
//! host and process id), so a learner killed mid-record leaves a torn tail
//! on a file nobody appends to again, and TensorBoard reads every stint.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use prost::Message as _;

use crate::CoreError;

/// TensorFlow's `Summary.Value`, the scalar case only.
#[derive(Clone, PartialEq, prost::Message)]
struct SummaryValue {
    #[prost(string, tag = "1")]
    tag: String,
    #[prost(float, optional, tag = "2")]
    simple_value: Option<f32>,
}

/// TensorFlow's `Summary`.
#[derive(Clone, PartialEq, prost::Message)]
struct Summary {
    #[prost(message, repeated, tag = "1")]
    value: Vec<SummaryValue>,
}

/// TensorFlow's `Event`: `file_version` and `summary` are members of its
/// `what` oneof; at most one is set, as in TensorFlow's own writer.
#[derive(Clone, PartialEq, prost::Message)]
struct Event {
    #[prost(double, tag = "1")]
    wall_time: f64,
    #[prost(int64, tag = "2")]
    step: i64,
    #[prost(string, optional, tag = "3")]
    file_version: Option<String>,
    #[prost(message, optional, tag = "5")]
    summary: Option<Summary>,
}

/// The CRC-32C (Castagnoli) table, built at compile time.
const CRC32C_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut crc = i as u32;
        let mut bit = 0;
        while bit < 8 {
            crc = if crc & 1 != 0 {
                (crc >> 1) ^ 0x82F6_3B78
            } else {
                crc >> 1
            };
            bit += 1;
        }
        table[i] = crc;
        i += 1;
    }
    table
};

/// CRC-32C of `bytes`.
fn crc32c(bytes: &[u8]) -> u32 {
    let mut crc = !0u32;
    for &b in bytes {
        crc = CRC32C_TABLE[((crc ^ b as u32) & 0xFF) as usize] ^ (crc >> 8);
    }
    !crc
}

/// The TFRecord mask over a CRC (so a CRC of CRCs does not collide).
fn masked_crc(bytes: &[u8]) -> u32 {
    let crc = crc32c(bytes);
    (crc.rotate_right(15)).wrapping_add(0xA282_EAD8)
}

/// Appends one TFRecord holding `data` to `out`.
fn push_record(out: &mut Vec<u8>, data: &[u8]) {
    let length = (data.len() as u64).to_le_bytes();
    out.extend_from_slice(&length);
    out.extend_from_slice(&masked_crc(&length).to_le_bytes());
    out.extend_from_slice(data);
    out.extend_from_slice(&masked_crc(data).to_le_bytes());
}

/// One stint's event file, open for appending.
pub struct EventFile {
    path: PathBuf,
    file: std::fs::File,
    /// The record being written (reused).
    buffer: Vec<u8>,
}

impl EventFile {
    /// Creates a new event file in `folder` (made if missing), named as
    /// TensorBoard looks for them, and writes the format's first event.
    pub fn create(folder: &Path) -> Result<Self, CoreError> {
        std::fs::create_dir_all(folder)
            .map_err(crate::io(format!("creating {}", folder.display())))?;
        let now = unix_seconds();
        let name = format!(
            "events.out.tfevents.{}.{}.{}",
            now as u64,
            sanitized(&super::host_name()),
            std::process::id()
        );
        let path = folder.join(name);
        let file = std::fs::OpenOptions::new()
            .create_new(true)
            .append(true)
            .open(&path)
            .map_err(crate::io(format!("creating {}", path.display())))?;
        let mut events = EventFile {
            path,
            file,
            buffer: Vec::new(),
        };
        events.write(&Event {
            wall_time: now,
            step: 0,
            file_version: Some("brain.Event:2".into()),
            summary: None,
        })?;
        Ok(events)
    }

    /// The file's path.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Appends one event holding `scalars` (tag, value) at `step`. Values
    /// are stored as `f32`, TensorBoard's scalar type.
    pub fn write_scalars(&mut self, step: u64, scalars: &[(String, f64)]) -> Result<(), CoreError> {
        let summary = Summary {
            value: scalars
                .iter()
                .map(|(tag, value)| SummaryValue {
                    tag: tag.clone(),
                    simple_value: Some(*value as f32),
                })
                .collect(),
        };
        self.write(&Event {
            wall_time: unix_seconds(),
            step: i64::try_from(step).unwrap_or(i64::MAX),
            file_version: None,
            summary: Some(summary),
        })
    }

    fn write(&mut self, event: &Event) -> Result<(), CoreError> {
        self.buffer.clear();
        push_record(&mut self.buffer, &event.encode_to_vec());
        self.file
            .write_all(&self.buffer)
            .map_err(crate::io(format!("writing {}", self.path.display())))?;
        Ok(())
    }
}

fn unix_seconds() -> f64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs_f64())
        .unwrap_or(0.0)
}

/// A host name fit for a file name.
fn sanitized(name: &str) -> String {
    let s: String = name
        .chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' {
                c
            } else {
                '_'
            }
        })
        .take(64)
        .collect();
    if s.is_empty() { "host".into() } else { s }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc32c_matches_the_standard_check_value() {
        // RFC 3720's check value for the nine ASCII digits.
        assert_eq!(crc32c(b"123456789"), 0xE306_9283);
        assert_eq!(crc32c(b""), 0);
    }

    #[test]
    fn records_frame_and_decode() {
        let dir = std::env::temp_dir().join(format!("nudge-tb-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let mut events = EventFile::create(&dir).unwrap();
        events
            .write_scalars(
                42,
                &[("policy_loss".into(), 0.25), ("entropy".into(), -1.5)],
            )
            .unwrap();
        let bytes = std::fs::read(events.path()).unwrap();
        let mut records = Vec::new();
        let mut rest = &bytes[..];
        while !rest.is_empty() {
            let length = u64::from_le_bytes(rest[..8].try_into().unwrap()) as usize;
            assert_eq!(
                u32::from_le_bytes(rest[8..12].try_into().unwrap()),
                masked_crc(&rest[..8])
            );
            let data = &rest[12..12 + length];
            assert_eq!(
                u32::from_le_bytes(rest[12 + length..16 + length].try_into().unwrap()),
                masked_crc(data)
            );
            records.push(Event::decode(data).unwrap());
            rest = &rest[16 + length..];
        }
        assert_eq!(records.len(), 2);
        assert_eq!(records[0].file_version.as_deref(), Some("brain.Event:2"));
        assert_eq!(records[1].step, 42);
        let values = &records[1].summary.as_ref().unwrap().value;
        assert_eq!(values[0].tag, "policy_loss");
        assert_eq!(values[1].simple_value, Some(-1.5));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
