//! A streaming, damage-tolerant reader of MCAP run logs.
//!
//! Reads any `Read` source record by record (memory bounded by the largest chunk), tracks byte
//! offsets, and treats each chunk as all-or-nothing: a chunk whose CRC does not match or that is
//! cut off yields none of its records. A file cut off at any byte therefore yields exactly the
//! records of its completed chunks (and the non-chunk records before the cut). Problems are
//! reported with their byte offset instead of aborting.

use crate::log::{self, ChannelKind, InvocationEnd, InvocationKind, InvocationStart, RunEvent};
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::{BTreeMap, HashMap};
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;
use std::sync::Arc;

/// A channel as declared in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelInfo {
    /// Channel id.
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Schema name ("" when the channel has no schema).
    pub schema_name: String,
    /// Schema encoding.
    pub schema_encoding: String,
    /// Schema bytes.
    pub schema_data: Vec<u8>,
    /// Message encoding.
    pub message_encoding: String,
    /// The channel's metadata map.
    pub metadata: std::collections::BTreeMap<String, String>,
    /// The log-format-v1 kind, if this is a skillbase channel.
    pub kind: Option<ChannelKind>,
}

/// One item of a log, in file order.
#[derive(Debug)]
pub enum LogItem<'a> {
    /// A Metadata record.
    Metadata {
        /// Record name.
        name: &'a str,
        /// Key/value pairs.
        map: &'a BTreeMap<String, String>,
    },
    /// An Attachment record.
    Attachment {
        /// Attachment name.
        name: &'a str,
        /// Media type.
        media_type: &'a str,
        /// Contents.
        data: &'a [u8],
    },
    /// A Message record.
    Message {
        /// Its channel.
        channel: &'a Arc<ChannelInfo>,
        /// Log time (ns).
        log_time: u64,
        /// Publish time (ns).
        publish_time: u64,
        /// Sequence number.
        sequence: u32,
        /// Payload.
        data: &'a [u8],
    },
}

/// A problem found while reading, with the byte offset of the record it concerns.
#[derive(Debug, Clone, PartialEq)]
pub struct ReadProblem {
    /// Byte offset of the record (or of the cut).
    pub offset: u64,
    /// What went wrong.
    pub message: String,
}

/// How reading ended.
#[derive(Debug, Clone, Default)]
pub struct ReadReport {
    /// Bytes consumed from the source.
    pub bytes: u64,
    /// The footer and closing magic were reached.
    pub complete: bool,
    /// The file ended early (cut off); `truncated_at` is where the last whole record ended.
    pub truncated: bool,
    /// Offset just past the last whole record read.
    pub valid_until: u64,
    /// Corruption found (bad CRC, bad record, unknown channel, …).
    pub problems: Vec<ReadProblem>,
    /// Chunks read whole.
    pub chunks: u64,
}

/// Schemas and channels declared in a file, keyed by id.
#[derive(Debug, Clone, Default)]
pub struct Declarations {
    schemas: HashMap<u16, (String, String, Vec<u8>)>,
    channels: HashMap<u16, Arc<ChannelInfo>>,
    /// The file's size, when known: no record can be longer.
    file_size: Option<u64>,
    /// Read from the file's summary: the file is complete, so a record running past its end is
    /// corruption, not a cut.
    from_summary: bool,
}

impl Declarations {
    /// Every channel's topic, when the declarations come from the file's summary (which lists
    /// all of them); `None` when only a full read can tell.
    pub fn summary_topics(&self) -> Option<Vec<&str>> {
        self.from_summary.then(|| self.channels.values().map(|c| c.topic.as_str()).collect())
    }

    /// Every channel, when the declarations come from the file's summary; `None` when only a
    /// full read can tell.
    pub fn summary_channels(&self) -> Option<Vec<&ChannelInfo>> {
        self.from_summary.then(|| self.channels.values().map(|c| c.as_ref()).collect())
    }
}

/// The declarations of a file's summary section (see [`read_summary_declarations`]), or none
/// when it has no readable summary; either way with the file's size, which bounds every record
/// length. Leaves `src` at offset 0.
pub fn read_declarations<R: Read + Seek>(src: &mut R) -> Declarations {
    let mut decl = read_summary_declarations(src).unwrap_or_default();
    decl.file_size = src.seek(SeekFrom::End(0)).ok();
    let _ = src.seek(SeekFrom::Start(0));
    decl
}

/// Reads the schemas and channels of a complete file's summary section, so messages stay
/// readable after a chunk that first declared their channel is lost. `None` when the file has
/// no readable footer/summary (e.g. it was cut off). Leaves `src` at offset 0.
pub fn read_summary_declarations<R: Read + Seek>(src: &mut R) -> Option<Declarations> {
    let result = (|| {
        let len = src.seek(SeekFrom::End(0)).ok()?;
        if len < 8 + 37 {
            return None;
        }
        let mut tail = [0u8; 37];
        src.seek(SeekFrom::Start(len - 37)).ok()?;
        src.read_exact(&mut tail).ok()?;
        if tail[0] != op::FOOTER || &tail[29..] != mcap::MAGIC {
            return None;
        }
        let summary_start = u64::from_le_bytes(tail[9..17].try_into().ok()?);
        let footer_at = len - 37;
        if summary_start < 8 || summary_start > footer_at {
            return None;
        }
        let mut buf = vec![0u8; (footer_at - summary_start) as usize];
        src.seek(SeekFrom::Start(summary_start)).ok()?;
        src.read_exact(&mut buf).ok()?;
        let mut decl = Declarations { from_summary: true, ..Declarations::default() };
        let mut dummy = ReadReport::default();
        for framed in framed_records(&buf) {
            let (opcode, body) = match framed {
                Ok((_, opcode, body)) => (opcode, body),
                // fewer than a header's bytes left over: ignored, as before
                Err((at, _)) if buf.len() - at < 9 => break,
                Err(_) => return None,
            };
            if let Ok(r) = parse_record(opcode, body) {
                if matches!(r, Record::Schema { .. } | Record::Channel(_)) {
                    handle(r, 0, &mut decl, &mut dummy, &mut |_| {});
                }
            }
        }
        Some(decl)
    })();
    let _ = src.seek(SeekFrom::Start(0));
    result
}

/// Reads `src` to the end, calling `visit` for every item of every intact record.
pub fn read_log<R: Read>(src: R, visit: impl FnMut(LogItem<'_>)) -> ReadReport {
    read_log_with(src, Declarations::default(), visit)
}

/// Like [`read_log`], with schemas and channels known in advance (see
/// [`read_summary_declarations`]).
pub fn read_log_with<R: Read>(mut src: R, preloaded: Declarations, mut visit: impl FnMut(LogItem<'_>)) -> ReadReport {
    let mut report = ReadReport::default();
    let mut options = LinearReaderOptions::default().with_emit_chunks(true);
    if let Some(size) = preloaded.file_size {
        // a damaged length field cannot make the reader allocate more than the file holds
        options = options.with_record_length_limit(usize::try_from(size).unwrap_or(usize::MAX));
    }
    let mut reader = LinearReader::new_with_options(options);
    let from_summary = preloaded.from_summary;
    let mut decl = preloaded;
    let mut chunks = ChunkDecoder::default();
    let mut offset: u64 = 8; // after the leading magic
    let mut eof = false;
    while let Some(ev) = reader.next_event() {
        match ev {
            Err(e) => {
                // a record longer than the whole file runs past its end, as a cut one does
                let past_end = matches!(e, mcap::McapError::RecordTooLarge { .. } | mcap::McapError::ChunkTooLarge(_));
                let cut = eof || past_end || matches!(e, mcap::McapError::UnexpectedEof);
                if cut && from_summary {
                    report.problems.push(ReadProblem {
                        offset,
                        message: "the record's length runs past the end of the file, whose summary says it is \
                                  complete"
                            .into(),
                    });
                } else if cut {
                    report.truncated = true;
                } else {
                    let at = if report.bytes < 8 || (offset == 8 && matches!(e, mcap::McapError::BadMagic)) {
                        0
                    } else {
                        offset
                    };
                    report.problems.push(ReadProblem { offset: at, message: format!("unreadable record: {e}") });
                }
                break;
            }
            Ok(LinearReadEvent::ReadRequest(n)) => {
                let buf = reader.insert(n);
                let got = loop {
                    match src.read(buf) {
                        Ok(g) => break g,
                        Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                        Err(e) => {
                            report
                                .problems
                                .push(ReadProblem { offset: report.bytes, message: format!("read error: {e}") });
                            break 0;
                        }
                    }
                };
                if got == 0 {
                    eof = true;
                }
                report.bytes += got as u64;
                reader.notify_read(got);
            }
            Ok(LinearReadEvent::Record { opcode, data }) => {
                let rec_offset = offset;
                offset += 9 + data.len() as u64;
                let record = match parse_record(opcode, data) {
                    Ok(r) => r,
                    Err(e) => {
                        report.problems.push(ReadProblem {
                            offset: rec_offset,
                            message: format!("bad record (opcode 0x{opcode:02x}): {e}"),
                        });
                        continue;
                    }
                };
                match record {
                    Record::Chunk { header, data } => match chunks.records(&header, &data) {
                        Ok(records) => {
                            report.chunks += 1;
                            for r in records {
                                handle(r, rec_offset, &mut decl, &mut report, &mut visit);
                            }
                        }
                        Err(e) => report
                            .problems
                            .push(ReadProblem { offset: rec_offset, message: format!("corrupt chunk skipped: {e}") }),
                    },
                    Record::Footer(_) => {
                        report.complete = true;
                    }
                    other => handle(other, rec_offset, &mut decl, &mut report, &mut visit),
                }
                report.valid_until = offset;
            }
        }
    }
    if report.complete && (report.truncated || report.bytes < offset + mcap::MAGIC.len() as u64) {
        // the footer was read but the closing magic after it is cut off
        report.complete = false;
        report.truncated = true;
    }
    if report.complete {
        report.valid_until = report.bytes;
    } else if !report.truncated && report.problems.is_empty() {
        report.truncated = true;
    }
    let _ = op::FOOTER;
    report
}

/// Unpacks chunks (uncompressed, zstd, lz4 frames) into their records with one zstd context and
/// one buffer for the whole file.
///
/// `mcap::read::ChunkReader` creates a decompression context per chunk (a `cpuid` probe each,
/// slow under virtualisation), copies the compressed bytes into its reader and every record out
/// of it; here a chunk is decompressed once into a reused buffer and its records borrow from it.
#[derive(Default)]
struct ChunkDecoder {
    zstd: Option<zstd::bulk::Decompressor<'static>>,
    buf: Vec<u8>,
}

impl ChunkDecoder {
    /// All records of a chunk, or why none of them can be trusted (bad compression, CRC
    /// mismatch, a record running past the end).
    fn records<'a>(
        &'a mut self,
        header: &mcap::records::ChunkHeader,
        data: &'a [u8],
    ) -> Result<Vec<Record<'a>>, String> {
        let size =
            usize::try_from(header.uncompressed_size).ok().filter(|&s| s <= MAX_CHUNK_BYTES).ok_or_else(|| {
                format!(
                    "chunk header claims {} bytes uncompressed, over the {MAX_CHUNK_BYTES} a chunk may hold here",
                    header.uncompressed_size
                )
            })?;
        let bytes: &[u8] = match header.compression.as_str() {
            "" => data,
            "zstd" => {
                let z = match &mut self.zstd {
                    Some(z) => z,
                    empty => empty.insert(zstd::bulk::Decompressor::new().map_err(|e| format!("zstd: {e}"))?),
                };
                self.buf.clear();
                // a damaged header can claim any size: failing to reserve it rejects the chunk
                // instead of aborting the process
                self.buf.try_reserve(size).map_err(|e| {
                    format!("chunk header claims {size} bytes uncompressed, which cannot be allocated ({e})")
                })?;
                let n = z.decompress_to_buffer(data, &mut self.buf).map_err(|e| format!("zstd: {e}"))?;
                &self.buf[..n]
            }
            "lz4" => {
                use std::io::Read as _;
                self.buf.clear();
                self.buf.try_reserve(size).map_err(|e| {
                    format!("chunk header claims {size} bytes uncompressed, which cannot be allocated ({e})")
                })?;
                // one byte more than the header claims, so that a longer chunk is caught below
                let mut frames = lz4_flex::frame::FrameDecoder::new(data).take(size as u64 + 1);
                frames.read_to_end(&mut self.buf).map_err(|e| format!("lz4: {e}"))?;
                &self.buf[..]
            }
            other => return Err(format!("unsupported chunk compression {other:?}")),
        };
        if bytes.len() != size {
            return Err(format!("chunk holds {} bytes, its header says {size}", bytes.len()));
        }
        if header.uncompressed_crc != 0 {
            let crc = crc32fast::hash(bytes);
            if crc != header.uncompressed_crc {
                return Err(format!(
                    "CRC mismatch: computed {crc:#010x}, header says {:#010x}",
                    header.uncompressed_crc
                ));
            }
        }
        framed_records(bytes)
            .map(|framed| {
                let (pos, opcode, body) = framed.map_err(|(_, e)| e)?;
                parse_record(opcode, body).map_err(|e| format!("record at chunk byte {pos}: {e}"))
            })
            .collect()
    }
}

/// `mcap::parse_record`, after checking that every length-prefixed string of the record fits in
/// it: the `mcap` crate reserves a string's claimed length (up to 4 GiB) before reading it.
fn parse_record(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    check_strings(opcode, body)?;
    mcap::parse_record(opcode, body).map_err(|e| e.to_string())
}

/// One field of a record's layout, as far as its strings.
#[derive(Clone, Copy)]
enum Field {
    /// Fixed-size fields of this many bytes.
    Fixed(usize),
    /// A u32-length-prefixed string.
    Str,
    /// A u32-byte-length-prefixed map of strings to strings.
    StrMap,
    /// A u32-byte-length-prefixed map of integers, entries of this many bytes (the `mcap` crate
    /// reads whole entries, so a length that is not a multiple of it reads past the map).
    IntMap(usize),
}

/// The fields of each record type, up to its last string (MCAP specification, v0).
fn layout(opcode: u8) -> &'static [Field] {
    use Field::{Fixed, IntMap, Str, StrMap};
    match opcode {
        op::HEADER => &[Str, Str],
        op::SCHEMA => &[Fixed(2), Str, Str],
        op::CHANNEL => &[Fixed(4), Str, Str, StrMap],
        op::CHUNK => &[Fixed(28), Str],
        op::CHUNK_INDEX => &[Fixed(32), IntMap(10), Fixed(8), Str],
        op::ATTACHMENT => &[Fixed(16), Str, Str],
        op::ATTACHMENT_INDEX => &[Fixed(40), Str, Str],
        op::METADATA => &[Str, StrMap],
        op::METADATA_INDEX => &[Fixed(16), Str],
        _ => &[],
    }
}

/// Checks the string and map lengths of a record against its size. A record too short for its
/// fixed fields is left to `mcap::parse_record`, which reports it.
fn check_strings(opcode: u8, body: &[u8]) -> Result<(), String> {
    let len_at = |pos: usize| body.get(pos..pos + 4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize);
    let past_end = |what: &str, pos: usize, len: usize, end: usize| {
        format!("{what} length {len} at record byte {pos} runs past its end ({end} bytes)")
    };
    let mut pos = 0;
    for field in layout(opcode) {
        let len = match field {
            Field::Fixed(n) => {
                pos += n;
                continue;
            }
            _ => match len_at(pos) {
                Some(len) => len,
                None => return Ok(()),
            },
        };
        let end = pos + 4 + len;
        match field {
            Field::IntMap(entry) => pos += 4 + len.div_ceil(*entry) * entry,
            _ if end > body.len() => return Err(past_end("string or map", pos, len, body.len())),
            Field::StrMap => {
                let (mut p, mut strings) = (pos + 4, 0);
                while p < end {
                    // the map's end cuts neither a length prefix nor the string it counts
                    let n = len_at(p).filter(|n| p + 4 + n <= end);
                    let Some(n) = n else {
                        return Err(past_end("map entry", p, len_at(p).unwrap_or(0), end));
                    };
                    p += 4 + n;
                    strings += 1;
                }
                if strings % 2 == 1 {
                    return Err(format!("map at record byte {pos} ends with a key without a value"));
                }
                pos = end;
            }
            _ => pos = end,
        }
    }
    Ok(())
}

/// The largest uncompressed chunk read (1 GiB). Writers use chunks of a few MiB; a damaged
/// header's claim above this is rejected instead of reserved.
pub const MAX_CHUNK_BYTES: usize = 1 << 30;

/// The records packed back to back in `bytes` (a chunk's contents or a summary section) as
/// (offset, opcode, body), each framed by its opcode byte and little-endian u64 length; an error
/// (with the record's offset) where a record runs past the end, and the walk ends there.
fn framed_records(bytes: &[u8]) -> impl Iterator<Item = Result<(usize, u8, &[u8]), (usize, String)>> {
    let mut pos = 0usize;
    std::iter::from_fn(move || {
        if pos >= bytes.len() {
            return None;
        }
        let at = pos;
        pos = bytes.len(); // an error ends the walk
        let Some(head) = bytes.get(at..at + 9) else {
            return Some(Err((at, format!("record header cut off at byte {at}"))));
        };
        let len = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        let Some(body) = usize::try_from(len).ok().and_then(|n| bytes.get(at + 9..(at + 9).checked_add(n)?)) else {
            return Some(Err((at, format!("record of {len} bytes at byte {at} runs past the end"))));
        };
        pos = at + 9 + body.len();
        Some(Ok((at, head[0], body)))
    })
}

fn handle(
    r: Record<'_>,
    at: u64,
    decl: &mut Declarations,
    report: &mut ReadReport,
    visit: &mut impl FnMut(LogItem<'_>),
) {
    let Declarations { schemas, channels, .. } = decl;
    match r {
        Record::Schema { header, data } => {
            schemas.insert(header.id, (header.name, header.encoding, data.into_owned()));
        }
        Record::Channel(c) => {
            let (schema_name, schema_encoding, schema_data) = if c.schema_id == 0 {
                (String::new(), String::new(), vec![])
            } else {
                match schemas.get(&c.schema_id) {
                    Some(s) => s.clone(),
                    None => {
                        report.problems.push(ReadProblem {
                            offset: at,
                            message: format!("channel {} ({}) refers to unknown schema {}", c.id, c.topic, c.schema_id),
                        });
                        return;
                    }
                }
            };
            let kind = log::kind_of(&c.topic, &schema_name);
            channels.insert(
                c.id,
                Arc::new(ChannelInfo {
                    id: c.id,
                    topic: c.topic,
                    schema_name,
                    schema_encoding,
                    schema_data,
                    message_encoding: c.message_encoding,
                    metadata: c.metadata,
                    kind,
                }),
            );
        }
        Record::Message { header, data } => match channels.get(&header.channel_id) {
            Some(ch) => visit(LogItem::Message {
                channel: ch,
                log_time: header.log_time,
                publish_time: header.publish_time,
                sequence: header.sequence,
                data: &data,
            }),
            None => {
                let message = format!("message on unknown channel {}", header.channel_id);
                if !report.problems.iter().any(|p| p.message == message) {
                    report.problems.push(ReadProblem { offset: at, message });
                }
            }
        },
        Record::Metadata(m) => visit(LogItem::Metadata { name: &m.name, map: &m.metadata }),
        Record::Attachment { header, data, .. } => {
            visit(LogItem::Attachment { name: &header.name, media_type: &header.media_type, data: &data })
        }
        _ => {}
    }
}

/// Per-channel statistics of a log.
#[derive(Debug, Clone, PartialEq)]
pub struct ChannelStats {
    /// Topic.
    pub topic: String,
    /// Schema name.
    pub schema_name: String,
    /// Message encoding.
    pub message_encoding: String,
    /// Messages read.
    pub messages: u64,
}

/// What `skillbase inspect` shows about one run log.
#[derive(Debug, Clone, Default)]
pub struct RunSummary {
    /// File size in bytes.
    pub file_bytes: u64,
    /// How reading went.
    pub report: ReadReport,
    /// The `skillbase.run` metadata (empty for foreign files).
    pub run: BTreeMap<String, String>,
    /// The `skillbase.run_end` metadata, if written.
    pub run_end: BTreeMap<String, String>,
    /// Attachments: (name, media type, bytes).
    pub attachments: Vec<(String, String, usize)>,
    /// Channels by id order.
    pub channels: Vec<ChannelStats>,
    /// Invocation start events read.
    pub started: u64,
    /// Invocation end events by (kind, outcome).
    pub ended: BTreeMap<(String, String), u64>,
    /// The run end event, if read.
    pub run_end_event: Option<RunEvent>,
    /// First and last message log time (ns).
    pub time_range: Option<(u64, u64)>,
    /// Payloads that do not parse as their schema's type: (topic, log time, error).
    pub bad_payloads: Vec<(String, u64, String)>,
}

impl RunSummary {
    /// Invocation end events of atomic skills.
    pub fn atomic_ended(&self) -> u64 {
        self.ended.iter().filter(|((k, _), _)| k == "atomic").map(|(_, n)| n).sum()
    }
}

/// Reads a log file and summarizes it.
pub fn summarize(path: &Path) -> std::io::Result<RunSummary> {
    let mut f = std::fs::File::open(path)?;
    let file_bytes = f.metadata()?.len();
    let decl = read_declarations(&mut f);
    let mut s = RunSummary { file_bytes, ..Default::default() };
    let mut order: Vec<u16> = vec![];
    let mut counts: HashMap<u16, ChannelStats> = HashMap::new();
    let report = read_log_with(std::io::BufReader::with_capacity(1 << 20, f), decl, |item| match item {
        LogItem::Metadata { name, map } => {
            if name == log::RUN_METADATA {
                s.run = map.clone();
            } else if name == log::RUN_END_METADATA {
                s.run_end = map.clone();
            }
        }
        LogItem::Attachment { name, media_type, data } => {
            s.attachments.push((name.to_string(), media_type.to_string(), data.len()))
        }
        LogItem::Message { channel, log_time, data, .. } => {
            let st = counts.entry(channel.id).or_insert_with(|| {
                order.push(channel.id);
                ChannelStats {
                    topic: channel.topic.clone(),
                    schema_name: channel.schema_name.clone(),
                    message_encoding: channel.message_encoding.clone(),
                    messages: 0,
                }
            });
            st.messages += 1;
            s.time_range = Some(match s.time_range {
                None => (log_time, log_time),
                Some((a, b)) => (a.min(log_time), b.max(log_time)),
            });
            let mut bad = |e: serde_json::Error| s.bad_payloads.push((channel.topic.clone(), log_time, e.to_string()));
            match channel.kind {
                Some(ChannelKind::InvocationStart) => match serde_json::from_slice::<InvocationStart>(data) {
                    Ok(_) => s.started += 1,
                    Err(e) => bad(e),
                },
                Some(ChannelKind::InvocationEnd) => match serde_json::from_slice::<InvocationEnd>(data) {
                    Ok(ev) => {
                        let k = match ev.info.kind {
                            InvocationKind::Atomic => "atomic",
                            InvocationKind::Meta => "meta",
                        };
                        *s.ended.entry((k.to_string(), ev.outcome.as_str().to_string())).or_default() += 1;
                    }
                    Err(e) => bad(e),
                },
                Some(ChannelKind::Run) => match serde_json::from_slice::<RunEvent>(data) {
                    Ok(ev) if ev.event == log::RunEventKind::End => s.run_end_event = Some(ev),
                    Ok(_) => {}
                    Err(e) => bad(e),
                },
                _ => {}
            }
        }
    });
    s.report = report;
    s.channels = order.into_iter().filter_map(|id| counts.remove(&id)).collect();
    Ok(s)
}

#[cfg(test)]
mod tests {
    use super::{check_strings, parse_record, ChunkDecoder, MAX_CHUNK_BYTES};
    use mcap::records::op;

    /// A chunk header claiming 0x28000000000000f1 bytes uncompressed (found by the `mcap_log`
    /// fuzzer) is rejected, not reserved.
    #[test]
    fn a_chunk_claiming_more_than_the_limit_is_rejected() {
        let header = mcap::records::ChunkHeader {
            message_start_time: 0,
            message_end_time: 0,
            uncompressed_size: 0x2800_0000_0000_00f1,
            uncompressed_crc: 0,
            compression: "lz4".into(),
            compressed_size: 4,
        };
        let e = ChunkDecoder::default().records(&header, b"\x04\x22\x4d\x18").unwrap_err();
        assert!(e.contains(&format!("over the {MAX_CHUNK_BYTES}")), "{e}");
    }

    /// A chunk record whose compression string claims 3.4 GB (found by the `mcap_log` fuzzer:
    /// `mcap::parse_record` reserved that much before reading it).
    #[test]
    fn a_string_longer_than_its_record_is_an_error_before_any_allocation() {
        let mut body = vec![0u8; 28];
        body.extend_from_slice(&3_459_951_281u32.to_le_bytes());
        body.extend_from_slice(b"zstd");
        let e = parse_record(op::CHUNK, &body).unwrap_err();
        assert!(e.contains("length 3459951281 at record byte 28 runs past its end (36 bytes)"), "{e}");
        // a map entry running past its map
        let mut body = vec![0u8; 4];
        for s in [&b"/t"[..], b"json"] {
            body.extend_from_slice(&(s.len() as u32).to_le_bytes());
            body.extend_from_slice(s);
        }
        body.extend_from_slice(&8u32.to_le_bytes());
        body.extend_from_slice(&100u32.to_le_bytes());
        body.extend_from_slice(b"abcd");
        let e = check_strings(op::CHANNEL, &body).unwrap_err();
        assert!(e.contains("map entry length 100"), "{e}");
        // a key without its value: the `mcap` crate would read the value past the map
        let mut body = vec![0u8; 4];
        for s in [&b"/t"[..], b"json"] {
            body.extend_from_slice(&(s.len() as u32).to_le_bytes());
            body.extend_from_slice(s);
        }
        body.extend_from_slice(&6u32.to_le_bytes());
        body.extend_from_slice(&2u32.to_le_bytes());
        body.extend_from_slice(b"k1");
        body.extend_from_slice(&u32::MAX.to_le_bytes());
        let e = check_strings(op::CHANNEL, &body).unwrap_err();
        assert!(e.contains("key without a value"), "{e}");
        // a chunk index whose offsets map length is not a whole number of entries: the string
        // after it is read where the `mcap` crate reads it
        let mut body = vec![0u8; 32];
        body.extend_from_slice(&5u32.to_le_bytes());
        body.extend_from_slice(&[0u8; 10 + 8]);
        body.extend_from_slice(&1_635_149_288u32.to_le_bytes());
        let e = check_strings(op::CHUNK_INDEX, &body).unwrap_err();
        assert!(e.contains("length 1635149288 at record byte 54"), "{e}");
        // well-formed strings pass
        let mut ok = vec![0u8; 28];
        ok.extend_from_slice(&4u32.to_le_bytes());
        ok.extend_from_slice(b"zstd");
        assert!(check_strings(op::CHUNK, &ok).is_ok());
    }
}
