//! Measurements for `skillbase bench ingest`: the raw-decode ceiling and peak memory.

use std::collections::HashMap;
use std::path::PathBuf;

/// A file a benchmark pass could not read.
#[derive(Debug, thiserror::Error)]
#[error("{path}: {message}")]
pub struct BenchError {
    /// The file.
    pub path: String,
    /// What went wrong.
    pub message: String,
}

fn err(f: &std::path::Path) -> impl Fn(String) -> BenchError + '_ {
    move |message| BenchError { path: f.display().to_string(), message }
}

/// What one pass over a log set read.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Pass {
    /// Files read.
    pub files: usize,
    /// Bytes read.
    pub bytes: u64,
    /// Messages read.
    pub messages: u64,
    /// JSON payloads parsed.
    pub parsed: u64,
}

/// The practical ceiling of any ingest: every file through `mcap::MessageStream` and every JSON
/// payload through `serde_json` (into a `Value`, dropped), nothing written.
pub fn raw_decode(files: &[PathBuf], progress: &dyn Fn(u64)) -> Result<Pass, BenchError> {
    let mut p = Pass::default();
    for f in files {
        let e = err(f);
        let buf = std::fs::read(f).map_err(|x| e(x.to_string()))?;
        let stream = mcap::MessageStream::new(&buf).map_err(|x| e(x.to_string()))?;
        for m in stream {
            let m = m.map_err(|x| e(x.to_string()))?;
            p.messages += 1;
            if m.channel.message_encoding == "json" {
                let v: serde_json::Value =
                    serde_json::from_slice(&m.data).map_err(|x| e(format!("{}: {x}", m.channel.topic)))?;
                std::hint::black_box(&v);
                p.parsed += 1;
            }
        }
        p.files += 1;
        p.bytes += buf.len() as u64;
        progress(p.bytes);
    }
    Ok(p)
}

/// The hash pass alone: every file read and hashed with [`crate::sha256_hex`] (ingest's first
/// pass over each file, to skip what the lake already holds).
pub fn hash_pass(files: &[PathBuf], progress: &dyn Fn(u64)) -> Result<Pass, BenchError> {
    let mut p = Pass::default();
    for f in files {
        let buf = std::fs::read(f).map_err(|x| err(f)(x.to_string()))?;
        std::hint::black_box(crate::sha256_hex(&buf));
        p.files += 1;
        p.bytes += buf.len() as u64;
        progress(p.bytes);
    }
    Ok(p)
}

/// A raw-decode pass ([`raw_decode`] or [`raw_decode_ros`]).
pub type RawPass = fn(&[PathBuf], &dyn Fn(u64)) -> Result<Pass, BenchError>;

/// The ceiling of a ROS ingest: every message of every file (ROS 1 bags, ROS MCAP) read by its
/// container reader and decoded by its schema's plan into values (dropped), nothing written.
pub fn raw_decode_ros(files: &[PathBuf], progress: &dyn Fn(u64)) -> Result<Pass, BenchError> {
    let mut p = Pass::default();
    for f in files {
        let e = err(f);
        let buf = std::fs::read(f).map_err(|x| e(x.to_string()))?;
        // a plan per channel (bag connection), made at its first message
        let mut plans: HashMap<u32, Option<rosmsg::Plan>> = HashMap::new();
        let mut decoded = 0u64;
        let mut visit = |id: u32, schema: &str, encoding: &str, text: &[u8], msg_encoding: &str, data: &[u8]| {
            let plan = plans.entry(id).or_insert_with(|| {
                let dialect = rosmsg::grammar::Dialect::of_mcap(encoding)?;
                let enc = rosmsg::Encoding::of_mcap(msg_encoding)?;
                rosmsg::Plan::from_text(schema, std::str::from_utf8(text).ok()?, dialect, enc).ok()
            });
            if let Some(v) = plan.as_ref().and_then(|pl| pl.decode(data).ok()) {
                std::hint::black_box(&v);
                decoded += 1;
            }
        };
        let messages = if rosmsg::bag::is_bag(&buf) {
            let mut n = 0;
            let r = rosmsg::bag::read_bag(&buf[..], |rosmsg::bag::BagItem::Message { conn, data, .. }| {
                n += 1;
                let (schema_enc, msg_enc) =
                    (rosmsg::grammar::Dialect::ROS1_SCHEMA_ENCODING, rosmsg::Encoding::ROS1_MESSAGE_ENCODING);
                visit(conn.id, &conn.msg_type, schema_enc, conn.definition.as_bytes(), msg_enc, data);
            });
            if let Some(x) = r.problems.first() {
                return Err(e(format!("byte {}: {}", x.offset, x.message)));
            }
            n
        } else {
            let mut n = 0;
            let r = schema::logread::read_log(&buf[..], |item| {
                if let schema::logread::LogItem::Message { channel: c, data, .. } = item {
                    n += 1;
                    visit(
                        u32::from(c.id),
                        &c.schema_name,
                        &c.schema_encoding,
                        &c.schema_data,
                        &c.message_encoding,
                        data,
                    );
                }
            });
            if let Some(x) = r.problems.first() {
                return Err(e(format!("byte {}: {}", x.offset, x.message)));
            }
            n
        };
        p.messages += messages;
        p.parsed += decoded;
        p.files += 1;
        p.bytes += buf.len() as u64;
        progress(p.bytes);
    }
    Ok(p)
}

/// A raw-decode pass on `threads` threads (files dealt round-robin), for a like-for-like ceiling
/// of a parallel ingest.
pub fn raw_decode_parallel(
    files: &[PathBuf],
    threads: usize,
    pass: RawPass,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Pass, BenchError> {
    let done = std::sync::atomic::AtomicU64::new(0);
    let parts: Vec<Vec<PathBuf>> =
        (0..threads.max(1)).map(|k| files.iter().skip(k).step_by(threads.max(1)).cloned().collect()).collect();
    let results: Vec<Result<Pass, BenchError>> = std::thread::scope(|sc| {
        let hs: Vec<_> = parts
            .iter()
            .map(|part| {
                let done = &done;
                sc.spawn(move || {
                    let last = std::cell::Cell::new(0);
                    pass(part, &|n| {
                        let step = n - last.replace(n);
                        progress(done.fetch_add(step, std::sync::atomic::Ordering::Relaxed) + step);
                    })
                })
            })
            .collect();
        hs.into_iter().map(|h| h.join().expect("decode thread panicked")).collect()
    });
    let mut p = Pass::default();
    for r in results {
        let r = r?;
        p.files += r.files;
        p.bytes += r.bytes;
        p.messages += r.messages;
        p.parsed += r.parsed;
    }
    Ok(p)
}

/// Peak resident set size of this process in bytes (`VmHWM`), if the platform reports it.
pub fn peak_rss() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

/// Resets the peak RSS to the current RSS (Linux `clear_refs` 5); false if unsupported.
pub fn reset_peak_rss() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}
