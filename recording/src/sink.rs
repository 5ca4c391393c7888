//! The MCAP side: one schema and one channel per service, LZ4-compressed
//! chunks, the system's description as an attachment and a metadata record.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use anyhow::{Context, Result};

use crate::sample::{ChannelDef, Codecs, Item, Timing};
use crate::schema::{MESSAGE_ENCODING, SCHEMA_ENCODING};
use crate::system::{METADATA_NAME, SYSTEM_ATTACHMENT, SystemInfo};

/// Uncompressed bytes per chunk before it is compressed and written.
const CHUNK_SIZE: u64 = 4 << 20;

/// An MCAP file being written.
pub struct Sink {
    writer: mcap::Writer<BufWriter<File>>,
    channel_ids: Vec<u16>,
    sequence: Vec<u32>,
    joints: Vec<String>,
    buf: Vec<u8>,
}

fn log_time_rule(t: Timing) -> &'static str {
    match t {
        Timing::Own => "the sample's device_time_ns",
        Timing::AnswersReadings => "device_time_ns of the readings answered (readings_seq)",
        Timing::AnswersSensors => "device_time_ns of the sensors answered (sensor_seq)",
        Timing::Newest => "device_time_ns of the newest sensors when the recorder took it",
    }
}

impl Sink {
    /// Creates `path` with a channel for each selected service of `defs`
    /// and the system's description.
    pub fn create(
        path: &Path,
        defs: &[ChannelDef],
        selected: &[bool],
        info: &SystemInfo,
    ) -> Result<Sink> {
        let file =
            File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
        let mut writer = mcap::WriteOptions::new()
            // LZ4 compresses in the writer's own thread (no worker
            // threads): the loop's CPUs are not ours.
            .compression(Some(mcap::Compression::Lz4))
            .chunk_size(Some(CHUNK_SIZE))
            .library(concat!("pliant-record ", env!("CARGO_PKG_VERSION")))
            .create(BufWriter::new(file))?;
        let mut channel_ids = Vec::with_capacity(defs.len());
        for (d, &sel) in defs.iter().zip(selected) {
            if !sel {
                channel_ids.push(u16::MAX);
                continue;
            }
            let schema = serde_json::to_vec(&(d.schema)(&info.joints))?;
            let sid = writer.add_schema(d.type_name, SCHEMA_ENCODING, &schema)?;
            let mut meta = BTreeMap::new();
            meta.insert("log_time".to_string(), log_time_rule(d.timing).to_string());
            meta.insert(
                "publish_time".to_string(),
                "the sample's stamp_ns (CLOCK_MONOTONIC)".to_string(),
            );
            channel_ids.push(writer.add_channel(sid, &d.service, MESSAGE_ENCODING, &meta)?);
        }
        writer.attach(&mcap::Attachment {
            log_time: 0,
            create_time: 0,
            name: SYSTEM_ATTACHMENT.into(),
            media_type: "application/json".into(),
            data: serde_json::to_vec_pretty(info)?.into(),
        })?;
        writer.write_metadata(&mcap::records::Metadata {
            name: METADATA_NAME.into(),
            metadata: info.metadata(),
        })?;
        Ok(Sink {
            writer,
            sequence: vec![0; channel_ids.len()],
            channel_ids,
            joints: info.joints.clone(),
            buf: Vec::with_capacity(4096),
        })
    }

    /// Writes one message.
    pub fn write(&mut self, item: &Item) -> Result<()> {
        self.buf.clear();
        item.sample
            .encode(&Codecs::default(), &self.joints, &mut self.buf);
        let seq = &mut self.sequence[item.channel];
        *seq = seq.wrapping_add(1);
        self.writer.write_to_known_channel(
            &mcap::records::MessageHeader {
                channel_id: self.channel_ids[item.channel],
                sequence: *seq,
                log_time: item.log_time,
                publish_time: item.publish_time,
            },
            &self.buf,
        )?;
        Ok(())
    }

    /// Writes one more metadata record `name`.
    pub fn write_metadata(&mut self, name: &str, metadata: BTreeMap<String, String>) -> Result<()> {
        self.writer.write_metadata(&mcap::records::Metadata {
            name: name.into(),
            metadata,
        })?;
        Ok(())
    }

    /// Writes the summary and closes the file.
    pub fn finish(mut self) -> Result<()> {
        self.writer.finish()?;
        Ok(())
    }
}
