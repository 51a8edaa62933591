//! The ROS 1 bag v2.0 container, read front to back without its index.
//!
//! A bag is `#ROSBAG V2.0\n` and then records: `u32 header_len`, header fields (each `u32 len` +
//! `name=value`, the `op` field naming the record), `u32 data_len`, data. Messages live in chunks
//! (`none`, `bz2` or `lz4`-framed), each preceded inside the chunk by the connections it uses.
//! The index at the end is not needed: reading front to back works the same on a `.bag.active`
//! that a dying recorder left without one. A chunk is all-or-nothing, as in MCAP: a cut or
//! damaged chunk yields none of its messages, and what came before it is kept.
//!
//! ```
//! let mut bag = b"#ROSBAG V2.0\n".to_vec();
//! let report = rosmsg::bag::read_bag(&bag[..], |_| {});
//! assert!(report.truncated && report.problems.is_empty()); // no bag header record
//! ```

use std::collections::HashMap;
use std::io::Read;

/// The 13 bytes every bag v2.0 starts with.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// Record opcodes.
mod op {
    pub const MESSAGE: u8 = 0x02;
    pub const BAG_HEADER: u8 = 0x03;
    pub const INDEX: u8 = 0x04;
    pub const CHUNK: u8 = 0x05;
    pub const CHUNK_INFO: u8 = 0x06;
    pub const CONNECTION: u8 = 0x07;
}

/// Largest record header or data this reader allocates (a damaged length is an error, not an abort).
const MAX_RECORD: usize = 1 << 30;

/// A connection: one topic with one message type.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Connection {
    /// Connection id.
    pub id: u32,
    /// Topic.
    pub topic: String,
    /// Message type, `pkg/Name`.
    pub msg_type: String,
    /// The type's MD5 sum.
    pub md5sum: String,
    /// The full message definition (with `MSG:` sections).
    pub definition: String,
    /// The publishing node, if recorded.
    pub callerid: Option<String>,
    /// Latched topic.
    pub latching: bool,
}

/// One item of a bag, in file order.
#[derive(Debug)]
pub enum BagItem<'a> {
    /// A message.
    Message {
        /// Its connection.
        conn: &'a Connection,
        /// Receive time (ns since the epoch).
        time_ns: u64,
        /// ROS 1 serialized payload.
        data: &'a [u8],
    },
}

/// A problem with its byte offset in the file.
#[derive(Debug, Clone, PartialEq)]
pub struct BagProblem {
    /// Offset of the record concerned.
    pub offset: u64,
    /// What is wrong.
    pub message: String,
}

/// How reading a bag ended.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct BagReport {
    /// Bytes read.
    pub bytes: u64,
    /// The file ended inside a record, before its index, or was never closed (index position 0).
    pub truncated: bool,
    /// The header's index position was 0: a recorder that never closed the bag (`.bag.active`).
    pub unindexed: bool,
    /// Offset just past the last whole record.
    pub valid_until: u64,
    /// Damage found (the file is unreadable past the first unframed record).
    pub problems: Vec<BagProblem>,
    /// Chunks read whole.
    pub chunks: u64,
}

/// Whether `head` starts like a bag v2.0.
pub fn is_bag(head: &[u8]) -> bool {
    head.starts_with(MAGIC)
}

/// Reads `src` to the end, calling `visit` for every message of every intact chunk.
pub fn read_bag<R: Read>(src: R, mut visit: impl FnMut(BagItem<'_>)) -> BagReport {
    let mut r = Bag { src, report: BagReport::default(), conns: HashMap::new(), index_pos: None, scratch: vec![] };
    let mut magic = [0u8; 13];
    match r.fill(&mut magic) {
        Ok(true) if magic == MAGIC => {}
        Ok(true) => {
            r.problem(0, "not a ROS bag v2.0 (no `#ROSBAG V2.0` magic)".into());
            return r.report;
        }
        Ok(false) => {
            r.report.truncated = true;
            return r.report;
        }
        Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => {
            r.report.truncated = true;
            return r.report;
        }
        Err(e) => {
            r.problem(0, format!("read error: {e}"));
            return r.report;
        }
    }
    r.report.valid_until = 13;
    loop {
        let at = r.report.bytes;
        match r.record() {
            Ok(None) => break,
            Ok(Some(rec)) => {
                r.report.valid_until = r.report.bytes;
                if let Err(message) = r.handle(&rec, &mut visit) {
                    r.problem(at, message);
                }
            }
            Err(Stop::Eof) => {
                r.report.truncated = true;
                break;
            }
            Err(Stop::Bad(message)) => {
                r.problem(at, message);
                break;
            }
        }
    }
    match r.index_pos {
        Some(0) => {
            r.report.unindexed = true;
            r.report.truncated = true;
        }
        Some(p) if r.report.valid_until < p => r.report.truncated = true,
        None if r.report.problems.is_empty() => r.report.truncated = true,
        _ => {}
    }
    r.report
}

/// The topics of a closed bag's connections, from its index (the records after the header's
/// index position), without reading its chunks. `None` when the bag has no index to read (a
/// `.bag.active`, a cut or damaged file): then only a full read tells. Leaves `src` at offset 0.
///
/// ```
/// let bag = b"#ROSBAG V2.0\n".to_vec();
/// assert_eq!(rosmsg::bag::indexed_topics(&mut std::io::Cursor::new(bag)), None);
/// ```
pub fn indexed_topics<R: Read + std::io::Seek>(src: &mut R) -> Option<Vec<String>> {
    use std::io::SeekFrom;
    let topics = (|| {
        src.seek(SeekFrom::Start(0)).ok()?;
        let mut r = Bag {
            src: &mut *src,
            report: BagReport::default(),
            conns: HashMap::new(),
            index_pos: None,
            scratch: vec![],
        };
        let mut magic = [0u8; 13];
        if !r.fill(&mut magic).ok()? || magic != MAGIC {
            return None;
        }
        let header = r.record().ok()??;
        if header.op() != Some(op::BAG_HEADER) {
            return None;
        }
        let index_pos = le_u64(header.field("index_pos"), "").ok().filter(|p| *p > 13)?;
        let conn_count = le_u32(header.field("conn_count"), "").ok()?;
        r.src.seek(SeekFrom::Start(index_pos)).ok()?;
        let mut topics = vec![];
        for _ in 0..conn_count {
            let rec = r.record().ok()??;
            if rec.op() != Some(op::CONNECTION) {
                return None;
            }
            topics.push(String::from_utf8_lossy(rec.field("topic").unwrap_or_default()).into_owned());
        }
        Some(topics)
    })();
    let _ = src.seek(SeekFrom::Start(0));
    topics
}

/// Why reading stopped.
enum Stop {
    /// The file ended inside a record.
    Eof,
    /// A record that cannot be framed.
    Bad(String),
}

/// One record: its header fields and data.
struct Record {
    fields: Vec<(String, Vec<u8>)>,
    data: Vec<u8>,
}

impl Record {
    fn field(&self, name: &str) -> Option<&[u8]> {
        self.fields.iter().find(|(n, _)| n == name).map(|(_, v)| v.as_slice())
    }

    fn op(&self) -> Option<u8> {
        self.field("op").and_then(|v| v.first().copied())
    }
}

struct Bag<R> {
    src: R,
    report: BagReport,
    conns: HashMap<u32, Connection>,
    index_pos: Option<u64>,
    scratch: Vec<u8>,
}

impl<R: Read> Bag<R> {
    fn problem(&mut self, offset: u64, message: String) {
        self.report.problems.push(BagProblem { offset, message });
    }

    /// Fills `buf`; Ok(false) at a clean end of file before the first byte.
    fn fill(&mut self, buf: &mut [u8]) -> std::io::Result<bool> {
        let mut got = 0;
        while got < buf.len() {
            match self.src.read(&mut buf[got..]) {
                Ok(0) => break,
                Ok(n) => got += n,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => {}
                Err(e) => return Err(e),
            }
        }
        self.report.bytes += got as u64;
        if got == buf.len() {
            Ok(true)
        } else if got == 0 {
            Ok(false)
        } else {
            Err(std::io::ErrorKind::UnexpectedEof.into())
        }
    }

    /// A length-prefixed block of the outer stream.
    fn block(&mut self, what: &str) -> Result<Option<Vec<u8>>, Stop> {
        let mut len = [0u8; 4];
        match self.fill(&mut len) {
            Ok(true) => {}
            Ok(false) => return Ok(None),
            Err(e) if e.kind() == std::io::ErrorKind::UnexpectedEof => return Err(Stop::Eof),
            Err(e) => return Err(Stop::Bad(format!("read error: {e}"))),
        }
        let n = u32::from_le_bytes(len) as usize;
        if n > MAX_RECORD {
            return Err(Stop::Bad(format!("record {what} claims {n} bytes")));
        }
        // grown as the bytes arrive: a damaged length costs the bytes the file really has
        let mut buf = Vec::new();
        buf.try_reserve_exact(n.min(1 << 20)).map_err(|e| Stop::Bad(format!("record {what} of {n} bytes: {e}")))?;
        let got =
            (&mut self.src).take(n as u64).read_to_end(&mut buf).map_err(|e| Stop::Bad(format!("read error: {e}")))?;
        self.report.bytes += got as u64;
        if got < n {
            return Err(Stop::Eof);
        }
        Ok(Some(buf))
    }

    /// The next record of the outer stream; None at a clean end of file.
    fn record(&mut self) -> Result<Option<Record>, Stop> {
        let Some(header) = self.block("header")? else { return Ok(None) };
        let data = self.block("data")?.ok_or(Stop::Eof)?;
        let fields = parse_fields(&header).map_err(Stop::Bad)?;
        Ok(Some(Record { fields, data }))
    }

    fn handle(&mut self, rec: &Record, visit: &mut impl FnMut(BagItem<'_>)) -> Result<(), String> {
        match rec.op() {
            Some(op::BAG_HEADER) => {
                self.index_pos = Some(le_u64(rec.field("index_pos"), "bag header index_pos")?);
                Ok(())
            }
            Some(op::CHUNK) => {
                let records = self.chunk(rec)?;
                // all-or-nothing: the whole chunk is framed before any of it is visited
                self.report.chunks += 1;
                for inner in &records {
                    self.inner(inner, visit)?;
                }
                Ok(())
            }
            Some(op::CONNECTION) => self.connection(rec),
            Some(op::MESSAGE) => self.message(rec, visit),
            Some(op::INDEX | op::CHUNK_INFO) => Ok(()),
            Some(other) => Err(format!("unknown record op {other:#04x} skipped")),
            None => Err("record without an op field skipped".into()),
        }
    }

    fn inner(&mut self, rec: &Record, visit: &mut impl FnMut(BagItem<'_>)) -> Result<(), String> {
        match rec.op() {
            Some(op::CONNECTION) => self.connection(rec),
            Some(op::MESSAGE) => self.message(rec, visit),
            other => Err(format!("record op {other:?} inside a chunk")),
        }
    }

    /// A chunk's records, decompressed and framed (an error rejects the whole chunk).
    fn chunk(&mut self, rec: &Record) -> Result<Vec<Record>, String> {
        let compression = rec.field("compression").map(String::from_utf8_lossy).unwrap_or_default().into_owned();
        let size = le_u32(rec.field("size"), "chunk size")? as usize;
        let bytes: &[u8] = match compression.as_str() {
            "none" => &rec.data,
            "bz2" => self.inflate(bzip2::read::BzDecoder::new(&rec.data[..]), size, "bz2")?,
            "lz4" => self.inflate(lz4_flex::frame::FrameDecoder::new(&rec.data[..]), size, "lz4")?,
            other => return Err(format!("corrupt chunk skipped: unknown compression {other:?}")),
        };
        if bytes.len() != size {
            return Err(format!("corrupt chunk skipped: holds {} bytes, its header says {size}", bytes.len()));
        }
        let mut out = vec![];
        let mut pos = 0;
        while pos < bytes.len() {
            let (rec, next) = frame(bytes, pos).map_err(|e| format!("corrupt chunk skipped: {e}"))?;
            out.push(rec);
            pos = next;
        }
        Ok(out)
    }

    fn inflate(&mut self, mut d: impl Read, size: usize, what: &str) -> Result<&[u8], String> {
        self.scratch.clear();
        self.scratch
            .try_reserve(size.min(1 << 26))
            .map_err(|e| format!("corrupt chunk skipped: size {size} cannot be allocated ({e})"))?;
        let mut limited = (&mut d).take(size as u64 + 1);
        limited.read_to_end(&mut self.scratch).map_err(|e| format!("corrupt chunk skipped: {what}: {e}"))?;
        Ok(&self.scratch)
    }

    fn connection(&mut self, rec: &Record) -> Result<(), String> {
        let id = le_u32(rec.field("conn"), "connection id")?;
        let topic = String::from_utf8_lossy(rec.field("topic").unwrap_or_default()).into_owned();
        let fields = parse_fields(&rec.data)?;
        let text = |n: &str| fields.iter().find(|(k, _)| k == n).map(|(_, v)| String::from_utf8_lossy(v).into_owned());
        let conn = Connection {
            id,
            topic,
            msg_type: text("type").unwrap_or_default(),
            md5sum: text("md5sum").unwrap_or_default(),
            definition: text("message_definition").unwrap_or_default(),
            callerid: text("callerid"),
            latching: text("latching").is_some_and(|l| l == "1"),
        };
        self.conns.entry(id).or_insert(conn);
        Ok(())
    }

    fn message(&mut self, rec: &Record, visit: &mut impl FnMut(BagItem<'_>)) -> Result<(), String> {
        let id = le_u32(rec.field("conn"), "message connection id")?;
        let time = le_u64(rec.field("time"), "message time")?;
        let time_ns = (time & 0xffff_ffff) * 1_000_000_000 + (time >> 32);
        let conn = self.conns.get(&id).ok_or_else(|| format!("message on connection {id}, which is not declared"))?;
        visit(BagItem::Message { conn, time_ns, data: &rec.data });
        Ok(())
    }
}

/// The record starting at `pos` of an in-memory buffer, and where the next one starts.
fn frame(bytes: &[u8], pos: usize) -> Result<(Record, usize), String> {
    let block = |at: usize| -> Result<(&[u8], usize), String> {
        let len = bytes.get(at..at + 4).ok_or_else(|| format!("record length cut off at chunk byte {at}"))?;
        let n = u32::from_le_bytes(len.try_into().expect("4 bytes")) as usize;
        let body = bytes
            .get(at + 4..(at + 4).saturating_add(n))
            .ok_or_else(|| format!("record of {n} bytes at chunk byte {at} runs past the end"))?;
        Ok((body, at + 4 + n))
    };
    let (header, at) = block(pos)?;
    let (data, next) = block(at)?;
    Ok((Record { fields: parse_fields(header)?, data: data.to_vec() }, next))
}

/// `u32 len` + `name=value` fields.
fn parse_fields(mut b: &[u8]) -> Result<Vec<(String, Vec<u8>)>, String> {
    let mut out = vec![];
    while !b.is_empty() {
        let len = b.get(..4).ok_or("header field length cut off")?;
        let n = u32::from_le_bytes(len.try_into().expect("4 bytes")) as usize;
        let f = b
            .get(4..4usize.saturating_add(n))
            .ok_or_else(|| format!("header field of {n} bytes runs past its header"))?;
        let eq = f.iter().position(|&c| c == b'=').ok_or("header field without `=`")?;
        out.push((String::from_utf8_lossy(&f[..eq]).into_owned(), f[eq + 1..].to_vec()));
        b = &b[4 + n..];
    }
    Ok(out)
}

fn le_u32(v: Option<&[u8]>, what: &str) -> Result<u32, String> {
    v.and_then(|v| v.try_into().ok()).map(u32::from_le_bytes).ok_or_else(|| format!("{what} missing or not 4 bytes"))
}

fn le_u64(v: Option<&[u8]>, what: &str) -> Result<u64, String> {
    v.and_then(|v| v.try_into().ok()).map(u64::from_le_bytes).ok_or_else(|| format!("{what} missing or not 8 bytes"))
}
