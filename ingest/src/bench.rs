//! Measurements for `skillbase bench ingest`: the raw-decode ceiling and peak memory.

use std::path::PathBuf;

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
pub fn raw_decode(files: &[PathBuf], progress: &dyn Fn(u64)) -> Result<Pass, String> {
    let mut p = Pass::default();
    for f in files {
        let buf = std::fs::read(f).map_err(|e| format!("{}: {e}", f.display()))?;
        let stream = mcap::MessageStream::new(&buf).map_err(|e| format!("{}: {e}", f.display()))?;
        for m in stream {
            let m = m.map_err(|e| format!("{}: {e}", f.display()))?;
            p.messages += 1;
            if m.channel.message_encoding == "json" {
                let v: serde_json::Value = serde_json::from_slice(&m.data)
                    .map_err(|e| format!("{}: {}: {e}", f.display(), m.channel.topic))?;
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
pub fn hash_pass(files: &[PathBuf], progress: &dyn Fn(u64)) -> Result<Pass, String> {
    let mut p = Pass::default();
    for f in files {
        let buf = std::fs::read(f).map_err(|e| format!("{}: {e}", f.display()))?;
        std::hint::black_box(crate::sha256_hex(&buf));
        p.files += 1;
        p.bytes += buf.len() as u64;
        progress(p.bytes);
    }
    Ok(p)
}

/// [`raw_decode`] on `threads` threads (files dealt round-robin), for a like-for-like ceiling
/// of a parallel ingest.
pub fn raw_decode_parallel(files: &[PathBuf], threads: usize, progress: &(dyn Fn(u64) + Sync)) -> Result<Pass, String> {
    let done = std::sync::atomic::AtomicU64::new(0);
    let parts: Vec<Vec<PathBuf>> =
        (0..threads.max(1)).map(|k| files.iter().skip(k).step_by(threads.max(1)).cloned().collect()).collect();
    let results: Vec<Result<Pass, String>> = std::thread::scope(|sc| {
        let hs: Vec<_> = parts
            .iter()
            .map(|part| {
                let done = &done;
                sc.spawn(move || {
                    let last = std::cell::Cell::new(0);
                    raw_decode(part, &|n| {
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
