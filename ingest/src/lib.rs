//! # ingest
//!
//! MCAP run logs (log format v1, see `schema::log`) into the lake's Delta tables
//! (`schema::tables`): runs, invocations, conditions, signals, logs, and a lossless `messages`
//! table for channels skillbase does not know.
//!
//! **Exactly once, atomically per file.** Files are keyed by sha256: a file already in the
//! `files` registry is skipped; a run id already ingested from another file is reported and not
//! duplicated. A batch first appends its rows to the data tables, then commits its `files` rows:
//! that last commit is the batch's commit point. Rows whose `file_sha256` is not registered
//! (a batch cut off by a crash) are invisible through the registry and are deleted at the start
//! of the next ingest, so rerunning finishes the job. Ingests into one local lake are serialized
//! by an OS file lock on `_skillbase/ingest.lock` (the kernel releases it when its process dies).
//!
//! **Damage.** A truncated file is ingested up to its last complete chunk and marked
//! `truncated`; a corrupt chunk or non-MCAP bytes reject the file with its path and byte offset;
//! payloads that do not parse as their schema are kept in `messages` and reported.

pub mod bench;
pub mod crash;
pub mod decode;
pub mod lake;
pub mod rows;

use deltalake::arrow::array::{AsArray, RecordBatch};
use lake::{results, strings, Lake, LakeError};
use rows::{Rows, Val};
use schema::cellmap::CellMap;
use schema::tables::{self, FILES};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::io::Read;
use std::path::{Path, PathBuf};

/// What happened to one file.
#[derive(Debug, Clone, PartialEq)]
pub enum FileStatus {
    /// Ingested whole.
    Ingested,
    /// Cut off: ingested up to the last complete chunk.
    Truncated(String),
    /// Already in the lake (same sha256).
    Skipped,
    /// The run id was already ingested from another file.
    DuplicateRun(String),
    /// Rejected.
    Failed(String),
}

/// One file's report.
#[derive(Debug, Clone)]
pub struct FileReport {
    /// Path as given.
    pub path: String,
    /// sha256 (empty if unreadable).
    pub sha256: String,
    /// Size in bytes.
    pub size: u64,
    /// Outcome.
    pub status: FileStatus,
    /// Run id.
    pub run_id: Option<String>,
    /// Rows written per table.
    pub rows: BTreeMap<&'static str, usize>,
    /// Payloads kept in `messages` because they did not parse.
    pub malformed: Vec<String>,
    /// sha256 of the truncated copy of the same run this complete file replaced.
    pub supersedes: Option<String>,
}

impl FileReport {
    /// A report of `path` (`size` bytes) with `status` and nothing read yet.
    fn new(path: String, size: u64, status: FileStatus) -> FileReport {
        FileReport {
            path,
            sha256: String::new(),
            size,
            status,
            run_id: None,
            rows: BTreeMap::new(),
            malformed: vec![],
            supersedes: None,
        }
    }
}

/// Progress of an ingest.
#[derive(Debug, Clone, Default)]
pub struct Progress {
    /// Files finished.
    pub files_done: usize,
    /// Files in total.
    pub files_total: usize,
    /// Bytes finished.
    pub bytes_done: u64,
    /// Bytes in total.
    pub bytes_total: u64,
}

/// Settings.
#[derive(Debug, Clone)]
pub struct IngestOptions {
    /// Files per batch (one commit per table per batch).
    pub batch_files: usize,
    /// Rows of a table a decode thread collects before it hands them to the table's writer
    /// (bounds memory per file; commits and files do not depend on it).
    pub max_buffered_rows: usize,
    /// Files decoded in parallel.
    pub threads: usize,
    /// Which ROS topics go to which robot and table.
    pub cell: std::sync::Arc<schema::cellmap::CellMap>,
}

impl Default for IngestOptions {
    fn default() -> Self {
        IngestOptions {
            batch_files: 64,
            max_buffered_rows: 16_384,
            threads: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1).min(4),
            cell: std::sync::Arc::new(schema::cellmap::CellMap::default_cell()),
        }
    }
}

/// Errors that stop an ingest (per-file problems are reported in [`FileReport`]s instead).
#[derive(Debug, thiserror::Error)]
pub enum IngestError {
    /// The lake failed.
    #[error(transparent)]
    Lake(#[from] LakeError),
    /// The lock could not be taken.
    #[error("{0}")]
    Lock(String),
}

/// The sidecar file of skill events next to a recording: `cell.bag` → `cell.skillbase.jsonl`.
pub fn sidecar_path(recording: &Path) -> PathBuf {
    let name = recording.file_name().and_then(|n| n.to_str()).unwrap_or("");
    let stem = name.split('.').next().unwrap_or(name);
    recording.with_file_name(format!("{stem}{SIDECAR_SUFFIX}"))
}

/// How a sidecar file's name ends.
pub const SIDECAR_SUFFIX: &str = ".skillbase.jsonl";

/// The events of a recording's sidecar file (none when there is no such file).
fn read_sidecar(recording: &Path) -> Result<Vec<decode::SidecarEvent>, String> {
    let p = sidecar_path(recording);
    let text = match std::fs::read_to_string(&p) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(vec![]),
        Err(e) => return Err(format!("{}: cannot read: {e}", p.display())),
    };
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| serde_json::from_str(l).map_err(|e| format!("{}: line {}: {e}", p.display(), i + 1)))
        .collect()
}

/// Whether a file found in a directory is a recording ingest reads: `.mcap`, `.bag`, `.bag.active`.
fn is_recording(p: &Path) -> bool {
    let name = p.file_name().and_then(|n| n.to_str()).unwrap_or("");
    name.ends_with(".mcap") || name.ends_with(".bag") || name.ends_with(".bag.active")
}

/// Collects recordings (`.mcap`, `.bag`, `.bag.active`) under `paths` (directories recursively,
/// sorted; a rosbag2 directory's `.mcap` files are found like any other). Each directory is
/// walked once, however many symbolic links lead to it, so a link loop ends the walk there.
pub fn collect_files(paths: &[PathBuf]) -> Vec<PathBuf> {
    let mut out = vec![];
    let mut seen: HashSet<PathBuf> = HashSet::new();
    fn walk(p: &Path, out: &mut Vec<PathBuf>, seen: &mut HashSet<PathBuf>) {
        if p.is_dir() {
            let Ok(real) = std::fs::canonicalize(p) else { return };
            if !seen.insert(real) {
                return; // reached again through a link
            }
            let mut entries: Vec<PathBuf> =
                std::fs::read_dir(p).into_iter().flatten().flatten().map(|e| e.path()).collect();
            entries.sort();
            for e in entries {
                walk(&e, out, seen);
            }
        } else if is_recording(p) {
            out.push(p.to_path_buf());
        }
    }
    for p in paths {
        if p.is_file() {
            out.push(p.clone()); // named explicitly: whatever its extension
        } else {
            walk(p, &mut out, &mut seen);
        }
    }
    out
}

/// The ingest lock while it is held: an OS file lock on `_skillbase/ingest.lock`, released when
/// the file closes, which the kernel also does for a process that dies (even by `kill -9`).
struct LockGuard {
    _file: Option<std::fs::File>,
}

/// Takes the lake's ingest lock (local lakes; waits up to 10 minutes for a running ingest).
///
/// The lock is `flock`-style (`File::try_lock`), not the file's existence: a lock file that only
/// exists could be taken over as "stale" by a second process in the moment between its creation
/// and its holder writing a PID, so two ingests ran at once and registered the same files twice.
/// The PID in the file only names the holder in the error.
fn lock(lake: &Lake) -> Result<LockGuard, IngestError> {
    let Some(root) = &lake.local else { return Ok(LockGuard { _file: None }) };
    let dir = root.join("_skillbase");
    std::fs::create_dir_all(&dir).map_err(|e| IngestError::Lock(format!("{}: {e}", dir.display())))?;
    let path = dir.join("ingest.lock");
    let err = |e: std::io::Error| IngestError::Lock(format!("{}: {e}", path.display()));
    let mut file =
        std::fs::OpenOptions::new().read(true).write(true).create(true).truncate(false).open(&path).map_err(err)?;
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(600);
    loop {
        match file.try_lock() {
            Ok(()) => {
                use std::io::{Seek, Write};
                file.set_len(0).map_err(err)?;
                file.rewind().map_err(err)?;
                let _ = write!(file, "{}", std::process::id());
                return Ok(LockGuard { _file: Some(file) });
            }
            Err(std::fs::TryLockError::WouldBlock) => {
                if std::time::Instant::now() > deadline {
                    let holder = std::fs::read_to_string(&path).unwrap_or_default();
                    return Err(IngestError::Lock(format!(
                        "{}: held by process {} for over 10 minutes",
                        path.display(),
                        holder.trim()
                    )));
                }
                std::thread::sleep(std::time::Duration::from_millis(100));
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(err(e)),
        }
    }
}

/// sha256 (hex) and size of a file, streamed.
pub fn sha256_file(path: &Path) -> std::io::Result<(String, u64)> {
    let mut f = std::fs::File::open(path)?;
    let mut h = schema::sha256::Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        n += k as u64;
        h.update(&buf[..k]);
    }
    Ok((h.finish_hex(), n))
}

/// sha256 (hex) of bytes in memory ([`schema::sha256`]).
pub fn sha256_hex(bytes: &[u8]) -> String {
    schema::sha256::hex(bytes)
}

/// Registered files: sha256 → status.
pub async fn registry(lake: &Lake) -> Result<HashMap<String, String>, LakeError> {
    let sql = "SELECT sha256, status FROM files";
    let b = lake.query(&["files"], sql).await?;
    let (sha, status) = (strings(&b, 0).map_err(results(sql))?, strings(&b, 1).map_err(results(sql))?);
    Ok(sha.into_iter().zip(status).filter_map(|(s, st)| Some((s?, st?))).collect())
}

/// Deletes rows of interrupted batches (their file is not registered); returns how many files' rows.
pub async fn clean_orphans(lake: &Lake) -> Result<usize, LakeError> {
    let mut total = HashSet::new();
    for t in tables::TABLES.iter().filter(|t| t.name != "files") {
        let sql = format!(
            "SELECT DISTINCT file_sha256 FROM {} WHERE file_sha256 NOT IN ({})",
            t.name,
            tables::VISIBLE_FILES_SQL
        );
        let b = lake.query(&[t.name, "files"], &sql).await?;
        let shas: Vec<String> = strings(&b, 0).map_err(results(&sql))?.into_iter().flatten().collect();
        lake.delete_files(t, &shas).await?;
        total.extend(shas);
    }
    Ok(total.len())
}

/// Ingests `files` into the lake at `location`.
pub async fn ingest(
    location: &str,
    files: &[PathBuf],
    opts: &IngestOptions,
    progress: &(dyn Fn(&Progress) + Sync),
) -> Result<Vec<FileReport>, IngestError> {
    let lake = Lake::open(location)?;
    let _guard = lock(&lake)?;
    for t in tables::TABLES {
        lake.table(t).await?;
    }
    clean_orphans(&lake).await?;
    let known = registry(&lake).await?;
    let sql = format!(
        "SELECT run_id, source_file, file_sha256, CAST(truncated AS VARCHAR) FROM runs WHERE file_sha256 IN ({})",
        tables::VISIBLE_FILES_SQL
    );
    let runs = lake.query(&["runs", "files"], &sql).await?;
    // run id → (source file, sha256, truncated)
    let col = |k: usize| strings(&runs, k).map_err(results(&sql));
    let mut known_runs: HashMap<String, (String, String, bool)> = col(0)?
        .into_iter()
        .zip(col(1)?)
        .zip(col(2)?)
        .zip(col(3)?)
        .filter_map(|(((r, f), s), t)| Some((r?, (f?, s?, t.is_some_and(|t| t == "true")))))
        .collect();
    let mut done: HashSet<String> =
        known.iter().filter(|(_, st)| *st == "ingested" || *st == "truncated").map(|(s, _)| s.clone()).collect();
    let sizes: Vec<u64> = files.iter().map(|f| std::fs::metadata(f).map(|m| m.len()).unwrap_or(0)).collect();
    let mut prog = Progress { files_total: files.len(), bytes_total: sizes.iter().sum(), ..Default::default() };
    progress(&prog);
    let mut reports = vec![];
    let batch_id = format!(
        "{}-{}",
        std::process::id(),
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_nanos()).unwrap_or(0)
    );
    let workers = opts.threads.max(1);
    let chunks: Vec<&[PathBuf]> = files.chunks(opts.batch_files.max(1)).collect();
    let chunk_sizes = |k: usize| {
        let from = k * opts.batch_files.max(1);
        sizes[from..from + chunks[k].len()].to_vec()
    };
    // A batch's rows stream into its tables' files as they are decoded; its commit runs while
    // the next batch's files are decoded.
    let mut commits = Commits { lake: lake.clone(), inflight: None };
    let settings = DecodeSettings { max_rows: opts.max_buffered_rows, cell: opts.cell.clone() };
    let mut next_decoder = chunks.first().map(|c| Decoder::start(c, chunk_sizes(0), &done, workers, settings.clone()));
    for k in 0..chunks.len() {
        let mut rows = BatchRows::new(&lake);
        let mut batch_reports: Vec<FileReport> = vec![];
        let mut decoder = next_decoder.take().expect("each batch's decoder is started before it");
        while let Some(event) = decoder.next().await {
            let (mut report, read) = match event {
                DecodeEvent::File(f) => *f,
                DecodeEvent::Rows(t, b) => {
                    rows.push(t, b).await?;
                    continue;
                }
            };
            let size = report.size;
            if let Some(read) = read {
                let name = report.path.clone();
                let sha = report.sha256.clone();
                match (&read.verdict, &read.run_id) {
                    _ if done.contains(&sha) => {} // the same file twice in this batch
                    (decode::Verdict::Corrupt { at, message }, _) => {
                        report.status = FileStatus::Failed(format!("{name}: byte {at}: {message}"))
                    }
                    // a complete copy of a run ingested only up to a cut replaces it
                    (decode::Verdict::Complete, Some(r)) if known_runs.get(r).is_some_and(|k| k.2) => {
                        report.supersedes = Some(known_runs[r].1.clone());
                        report.status = FileStatus::Ingested;
                    }
                    (_, Some(r)) if known_runs.contains_key(r) => {
                        report.status = FileStatus::DuplicateRun(format!(
                            "{name}: run {r} was already ingested from {}",
                            known_runs[r].0
                        ))
                    }
                    _ => report.status = FileStatus::Ingested,
                }
                if report.status == FileStatus::Ingested {
                    if let decode::Verdict::Truncated { at } = read.verdict {
                        report.status = FileStatus::Truncated(format!(
                            "{name}: cut off at byte {size}; ingested what the file held up to byte {at}"
                        ));
                    }
                    report.rows = read.counts;
                    if let Some(r) = &read.run_id {
                        let truncated = matches!(read.verdict, decode::Verdict::Truncated { .. });
                        known_runs.insert(r.clone(), (name.clone(), sha.clone(), truncated));
                    }
                    done.insert(sha);
                    for (t, b) in read.spill {
                        rows.push(t, b).await?;
                    }
                }
            }
            batch_reports.push(report);
            prog.files_done += 1;
            prog.bytes_done += size;
            progress(&prog);
        }
        // the next batch's files start decoding while this one's last rows are written
        if let Some(c) = chunks.get(k + 1) {
            next_decoder = Some(Decoder::start(c, chunk_sizes(k + 1), &done, workers, settings.clone()));
        }
        // the commit point: register the batch's files, after all of its rows are written
        let registry = registry_rows(&batch_reports, &batch_id, &known);
        commits.start(rows, registry).await?;
        reports.extend(batch_reports);
    }
    commits.finish().await?;
    // the replaced truncated copies' rows, and what rejected files wrote before their verdict
    let rejected = |r: &FileReport| matches!(r.status, FileStatus::Failed(_) | FileStatus::DuplicateRun(_));
    if reports.iter().any(|r| r.supersedes.is_some() || rejected(r)) {
        clean_orphans(&lake).await?;
    }
    Ok(reports)
}

/// Batches queued for one table's writer; the ingest waits when they are full.
const QUEUED_BATCHES: usize = 2;

/// A batch of files' rows on their way into the lake: a task per table streams them into
/// Parquet as they come ([`lake::Appender`]), so rows never wait in memory for a write, and
/// each table gets one commit per batch. Dropped before [`BatchRows::close`] (the ingest
/// failed), the tasks stop and commit nothing.
struct BatchRows {
    lake: Lake,
    tables: BTreeMap<&'static str, TableSink>,
}

/// One table's writer task and the channel that feeds it.
struct TableSink {
    tx: tokio::sync::mpsc::Sender<RecordBatch>,
    task: tokio::task::JoinHandle<Result<(), LakeError>>,
}

impl TableSink {
    fn start(lake: &Lake, t: &'static str) -> TableSink {
        let (tx, mut rx) = tokio::sync::mpsc::channel::<RecordBatch>(QUEUED_BATCHES);
        let lake = lake.clone();
        let task = tokio::spawn(async move {
            let mut append = lake.appender(tables::table(t).expect("known table")).await?;
            while let Some(b) = rx.recv().await {
                append.write(b).await?;
            }
            append.commit().await
        });
        TableSink { tx, task }
    }
}

impl BatchRows {
    fn new(lake: &Lake) -> BatchRows {
        BatchRows { lake: lake.clone(), tables: BTreeMap::new() }
    }

    /// Hands `b` to its table's writer (started on the table's first rows), waiting while its
    /// queue is full.
    async fn push(&mut self, t: &'static str, b: RecordBatch) -> Result<(), LakeError> {
        let lake = &self.lake;
        let sink = self.tables.entry(t).or_insert_with(|| TableSink::start(lake, t));
        if sink.tx.send(b).await.is_ok() {
            return Ok(());
        }
        // the writer stopped early: its error says why
        let sink = self.tables.remove(t).expect("the sink just used");
        join(sink.task).await?;
        Err(LakeError::Location(format!("table {t}: its writer stopped")))
    }

    /// Ends the batch's rows: every table's writer commits what it wrote. The future resolves
    /// when all have (the first error, if any).
    fn close(mut self) -> impl std::future::Future<Output = Result<(), LakeError>> {
        let tasks: Vec<_> = std::mem::take(&mut self.tables).into_values().map(|s| s.task).collect();
        async move {
            let mut first = Ok(());
            for h in tasks {
                let r = join(h).await;
                if first.is_ok() {
                    first = r;
                }
            }
            first
        }
    }
}

impl Drop for BatchRows {
    fn drop(&mut self) {
        for s in self.tables.values() {
            s.task.abort();
        }
    }
}

/// The commits of an ingest, one batch at a time: a batch's tables and then its registry rows
/// (its commit point) are committed while the next batch's files are decoded.
struct Commits {
    lake: Lake,
    inflight: Option<tokio::task::JoinHandle<Result<(), LakeError>>>,
}

impl Commits {
    /// Waits for the previous batch's commit, then commits `rows` and, after them, `registry`.
    async fn start(&mut self, rows: BatchRows, registry: Option<RecordBatch>) -> Result<(), LakeError> {
        self.finish().await?;
        let l = self.lake.clone();
        let tables = rows.close();
        self.inflight = Some(tokio::spawn(async move {
            tables.await?;
            if let Some(b) = registry {
                l.append(&FILES, vec![b]).await?;
            }
            Ok(())
        }));
        Ok(())
    }

    /// Waits for the commit in flight.
    async fn finish(&mut self) -> Result<(), LakeError> {
        match self.inflight.take() {
            Some(h) => join(h).await,
            None => Ok(()),
        }
    }
}

/// The `files` rows that register a batch's files (its commit point). A file the registry already
/// holds as failed or duplicate, with the same verdict, is reported again but not registered again
/// (every rerun used to add a row for it).
fn registry_rows(batch_reports: &[FileReport], batch_id: &str, known: &HashMap<String, String>) -> Option<RecordBatch> {
    let mut reg = Rows::new(&FILES);
    let now_us =
        std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_micros() as i64).unwrap_or(0);
    for r in batch_reports {
        let (status, error) = match &r.status {
            FileStatus::Ingested => ("ingested", None),
            FileStatus::Truncated(e) => ("truncated", Some(e.clone())),
            FileStatus::Failed(e) => ("failed", Some(e.clone())),
            FileStatus::DuplicateRun(e) => ("duplicate_run", Some(e.clone())),
            FileStatus::Skipped => continue,
        };
        let rejected = matches!(r.status, FileStatus::Failed(_) | FileStatus::DuplicateRun(_));
        if r.sha256.is_empty() || (rejected && known.get(&r.sha256).is_some_and(|k| k == status)) {
            continue;
        }
        let rows_json = serde_json::to_string(&r.rows).unwrap_or_default();
        reg.push(&[
            Val::Str(Some(&r.sha256)),
            Val::Str(Some(&r.path)),
            Val::Int(Some(r.size as i64)),
            Val::Str(Some(status)),
            Val::String(error),
            Val::Str(r.run_id.as_deref()),
            Val::String(Some(rows_json)),
            Val::Str(Some(batch_id)),
            Val::TimeUs(now_us),
            Val::Str(r.supersedes.as_deref()),
        ]);
    }
    reg.finish()
}

async fn join(h: tokio::task::JoinHandle<Result<(), LakeError>>) -> Result<(), LakeError> {
    h.await.map_err(|e| LakeError::Location(format!("writer task: {e}")))?
}

/// One file read and decoded (before the exactly-once checks).
struct ReadFile {
    verdict: decode::Verdict,
    run_id: Option<String>,
    counts: BTreeMap<&'static str, usize>,
    /// The rows held to the file's end (the others went out as they were made).
    spill: Vec<(&'static str, RecordBatch)>,
}

/// What a decode thread hands back for one file.
type Decoded = (FileReport, Option<ReadFile>);

/// What the decoder hands the consumer: rows that are final before their file's end, or a
/// file's result (in the given file order).
enum DecodeEvent {
    /// Rows of some file of the batch, final as they are.
    Rows(&'static str, RecordBatch),
    /// One file, done.
    File(Box<Decoded>),
}

/// Batches of final rows waiting for the consumer, over all decode threads: the decode threads
/// wait when it is full, so memory stays bounded however large a file is.
const STREAMED_BATCHES: usize = 2;

/// Decodes a batch's files on `workers` threads and hands them out in the given order. A thread
/// takes the next file as soon as it is free (no waiting for the slowest file of a group), and
/// at most `workers + 1` files are decoded ahead of the consumer, so memory stays bounded.
struct Decoder {
    jobs: Option<std::sync::mpsc::Sender<usize>>,
    results: tokio::sync::mpsc::UnboundedReceiver<(usize, Decoded)>,
    rows: tokio::sync::mpsc::Receiver<(&'static str, RecordBatch)>,
    held: BTreeMap<usize, Decoded>,
    next: usize,
    sent: usize,
    n: usize,
}

/// How a batch's decode threads read: rows per flush and the cell map.
#[derive(Clone)]
struct DecodeSettings {
    max_rows: usize,
    cell: std::sync::Arc<CellMap>,
}

impl Decoder {
    /// Starts the threads on `files` (with their `sizes`), skipping the sha256s in `done`.
    fn start(files: &[PathBuf], sizes: Vec<u64>, done: &HashSet<String>, workers: usize, set: DecodeSettings) -> Self {
        let (job_tx, job_rx) = std::sync::mpsc::channel::<usize>();
        let (res_tx, results) = tokio::sync::mpsc::unbounded_channel();
        let (rows_tx, rows) = tokio::sync::mpsc::channel(STREAMED_BATCHES);
        let job_rx = std::sync::Arc::new(std::sync::Mutex::new(job_rx));
        let files = std::sync::Arc::new(files.to_vec());
        let sizes = std::sync::Arc::new(sizes);
        let claimed = std::sync::Arc::new(std::sync::Mutex::new(done.clone()));
        for _ in 0..workers.min(files.len()) {
            let (job_rx, res_tx, rows_tx) = (job_rx.clone(), res_tx.clone(), rows_tx.clone());
            let (files, sizes, claimed, set) = (files.clone(), sizes.clone(), claimed.clone(), set.clone());
            std::thread::spawn(move || loop {
                let Ok(i) = job_rx.lock().map_err(|_| ()).and_then(|rx| rx.recv().map_err(|_| ())) else {
                    return; // the batch is over
                };
                let path = &files[i];
                let sink = |t: &'static str, b: RecordBatch| {
                    let _ = rows_tx.blocking_send((t, b)); // a consumer gone ends the ingest anyway
                };
                let cx = ReadContext { claimed: &claimed, max_rows: set.max_rows, cell: &set.cell, sink: &sink };
                let out = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| read_file(path, sizes[i], &cx)))
                    .unwrap_or_else(|p| {
                        let why = p
                            .downcast_ref::<String>()
                            .cloned()
                            .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                            .unwrap_or_default();
                        let failed = FileStatus::Failed(format!("{}: the decoder crashed: {why}", path.display()));
                        (FileReport::new(path.display().to_string(), sizes[i], failed), None)
                    });
                if res_tx.send((i, out)).is_err() {
                    return;
                }
            });
        }
        let mut d =
            Decoder { jobs: Some(job_tx), results, rows, held: BTreeMap::new(), next: 0, sent: 0, n: files.len() };
        for _ in 0..(workers + 1).min(d.n) {
            d.send_one();
        }
        d
    }

    fn send_one(&mut self) {
        if self.sent < self.n {
            if let Some(j) = &self.jobs {
                let _ = j.send(self.sent);
            }
            self.sent += 1;
        }
        if self.sent == self.n {
            self.jobs = None; // idle threads end
        }
    }

    /// The next event: final rows as they come, files in the given order; `None` after the last
    /// file.
    async fn next(&mut self) -> Option<DecodeEvent> {
        if self.next == self.n {
            return None;
        }
        loop {
            if let Some(r) = self.held.remove(&self.next) {
                self.next += 1;
                self.send_one();
                return Some(DecodeEvent::File(Box::new(r)));
            }
            tokio::select! {
                // rows first: a thread waiting to hand over rows cannot finish its file
                biased;
                Some((t, b)) = self.rows.recv() => return Some(DecodeEvent::Rows(t, b)),
                r = self.results.recv() => {
                    let (i, r) = r.expect("decode threads answer every file they take");
                    self.held.insert(i, r);
                }
            }
        }
    }
}

/// Files up to this size are read into memory once for both the hash and the decode; larger
/// ones are read twice, the second time mostly from the page cache (two decode threads each
/// holding a whole 16 MiB file were ~30 MB of ingest's peak).
const READ_WHOLE_MAX: u64 = 4 << 20;

/// A file's bytes, in memory or on disk.
trait ReadSeek: Read + std::io::Seek {}
impl<T: Read + std::io::Seek> ReadSeek for T {}

/// What a decode thread reads with besides the file: the shas taken (ingested before, or
/// claimed by a thread of this batch), the rows per flush, the cell map, and where rows that are
/// final before the file's end go.
struct ReadContext<'a> {
    claimed: &'a std::sync::Mutex<HashSet<String>>,
    max_rows: usize,
    cell: &'a CellMap,
    sink: &'a (dyn Fn(&'static str, RecordBatch) + Sync),
}

/// Hashes and (unless already ingested or claimed) decodes one file; runs on a decode thread.
///
/// Rows flushed before the file's end go to `sink` as they are made, so memory does not grow
/// with the file; `invocations` and the last rows of each table come back with the file.
fn read_file(path: &Path, size: u64, cx: &ReadContext<'_>) -> (FileReport, Option<ReadFile>) {
    let name = path.display().to_string();
    let mut report = FileReport::new(name.clone(), size, FileStatus::Skipped);
    // a small file is read once, hashed and decoded from memory; a large one is streamed twice
    // (hash, then decode) so memory stays bounded
    let hash = || -> std::io::Result<(String, Option<Vec<u8>>)> {
        if size <= READ_WHOLE_MAX {
            let bytes = std::fs::read(path)?;
            Ok((sha256_hex(&bytes), Some(bytes)))
        } else {
            Ok((sha256_file(path)?.0, None))
        }
    };
    let (sha, whole) = match hash() {
        Err(e) => {
            report.status = FileStatus::Failed(format!("{name}: cannot read: {e}"));
            return (report, None);
        }
        Ok(x) => x,
    };
    report.sha256 = sha.clone();
    // taken once: the same bytes twice in a batch must not stream their rows twice
    if !cx.claimed.lock().map(|mut c| c.insert(sha.clone())).unwrap_or(false) {
        return (report, None);
    }
    let src: Box<dyn ReadSeek> = match whole {
        Some(bytes) => Box::new(std::io::Cursor::new(bytes)),
        None => match std::fs::File::open(path) {
            Ok(f) => Box::new(f),
            Err(e) => {
                report.status = FileStatus::Failed(format!("{name}: cannot read: {e}"));
                return (report, None);
            }
        },
    };
    let mut spill: Vec<(&'static str, RecordBatch)> = vec![];
    let mut flush = |rows: &mut BTreeMap<&'static str, Rows>| {
        for (t, r) in rows.iter_mut() {
            if let Some(b) = r.finish() {
                if *t != tables::INVOCATIONS.name {
                    (cx.sink)(t, b);
                } else {
                    spill.push((t, b));
                }
            }
        }
    };
    let sidecar = match read_sidecar(path) {
        Ok(s) => s,
        Err(e) => {
            report.status = FileStatus::Failed(e);
            return (report, None);
        }
    };
    let opts = decode::DecodeOptions { path: &name, sha256: &sha, max_rows: cx.max_rows, cell: cx.cell, sidecar };
    let mut d = decode::decode(src, opts, &mut flush);
    for (t, r) in d.rows.iter_mut() {
        spill.extend(r.finish().map(|b| (*t, b)));
    }
    if let Err(e) = decode::link_successors(&mut spill) {
        report.status = FileStatus::Failed(format!("{name}: linking invocations to their successors: {e}"));
        return (report, None);
    }
    report.run_id = d.run_id.clone();
    report.malformed = d.malformed;
    (report, Some(ReadFile { verdict: d.verdict, run_id: d.run_id, counts: d.counts, spill }))
}

/// Default target Parquet file size of `compact`, in MiB.
pub const DEFAULT_COMPACT_TARGET_MIB: u64 = 128;

/// Compacts every table of the lake (under the ingest lock, so never during an ingest) into
/// Parquet files of about `target_bytes`; returns (table, files removed, files added).
pub async fn compact(location: &str, target_bytes: u64) -> Result<Vec<(&'static str, u64, u64)>, IngestError> {
    let lake = Lake::open(location)?;
    let _guard = lock(&lake)?;
    let mut out = vec![];
    for t in tables::TABLES {
        let (removed, added) = lake.compact(t, target_bytes).await?;
        out.push((t.name, removed, added));
    }
    Ok(out)
}

/// Vacuums every table of the lake (under the ingest lock): deletes files unreferenced for longer
/// than `retain`; returns (table, deleted or, when `dry_run`, deletable files).
pub async fn vacuum(
    location: &str,
    retain: std::time::Duration,
    dry_run: bool,
) -> Result<Vec<(&'static str, Vec<String>)>, IngestError> {
    let lake = Lake::open(location)?;
    let _guard = lock(&lake)?;
    let mut out = vec![];
    for t in tables::TABLES {
        out.push((t.name, lake.vacuum(t, retain, dry_run).await?));
    }
    Ok(out)
}

/// Row counts of every table's visible rows (files registered as ingested or truncated).
pub async fn row_counts(location: &str) -> Result<Vec<(&'static str, u64)>, LakeError> {
    let lake = Lake::open(location)?;
    let mut out = vec![];
    for t in tables::TABLES {
        let sql = if t.name == "files" {
            "SELECT COUNT(*) FROM files".to_string()
        } else {
            format!("SELECT COUNT(*) FROM {} WHERE file_sha256 IN ({})", t.name, tables::VISIBLE_FILES_SQL)
        };
        let names: &[&str] = if t.name == "files" { &["files"] } else { &[t.name, "files"] };
        let b = lake.query(names, &sql).await?;
        let n = b
            .first()
            .and_then(|b| {
                deltalake::arrow::compute::cast(b.column(0), &deltalake::arrow::datatypes::DataType::Int64).ok()
            })
            .map(|c| c.as_primitive::<deltalake::arrow::datatypes::Int64Type>().value(0) as u64)
            .unwrap_or(0);
        out.push((t.name, n));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::{collect_files, lock, read_file, CellMap, HashSet, Lake, ReadContext, RecordBatch};
    use std::time::{Duration, Instant};

    /// The file hash is SHA-256 (the registry's key, which other tools recompute): the FIPS 180-2
    /// test vector, and a file streamed in several reads hashes as its bytes in memory do.
    #[test]
    fn file_hashes_are_sha256_streamed_or_in_memory() {
        assert_eq!(super::sha256_hex(b"abc"), "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("big.bin");
        let bytes: Vec<u8> = (0..3_500_000u32).map(|i| (i.wrapping_mul(2_654_435_761) >> 11) as u8).collect();
        std::fs::write(&path, &bytes).unwrap();
        let (sha, n) = super::sha256_file(&path).unwrap();
        assert_eq!(n, bytes.len() as u64);
        assert_eq!(sha, super::sha256_hex(&bytes));
        assert_ne!(sha, super::sha256_hex(&bytes[1..]));
    }

    /// A skillbase log's signal rows leave the decode thread as they are made (memory does not
    /// grow with the file); only its invocations wait for the file's end (successor links).
    #[test]
    fn a_files_final_rows_go_out_before_its_end() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("run.mcap");
        let (g, cell) = schema::format::bundled_graph();
        let d = schema::format::bundled_design("tower", &cell.library).unwrap();
        let opts = schema::example::ExampleOptions { seed: 3, rate_hz: 20, ..Default::default() };
        let f = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
        schema::example::write_example(f, &g, &d, &opts).unwrap();
        let out = std::sync::Mutex::new(Vec::new());
        let sink = |t: &'static str, b: RecordBatch| out.lock().unwrap().push((t, b.num_rows()));
        let claimed = std::sync::Mutex::new(HashSet::new());
        let cell = CellMap::default_cell();
        let cx = ReadContext { claimed: &claimed, max_rows: 50, cell: &cell, sink: &sink };
        let size = std::fs::metadata(&path).unwrap().len();
        let (report, read) = read_file(&path, size, &cx);
        let read = read.unwrap();
        let streamed = out.lock().unwrap().clone();
        let sent = |t: &str| streamed.iter().filter(|s| s.0 == t).map(|s| s.1).sum::<usize>();
        let held = |t: &str| read.spill.iter().filter(|s| s.0 == t).map(|s| s.1.num_rows()).sum::<usize>();
        assert!(sent("joint_states") > 0 && sent("wrenches") > 0, "{streamed:?}");
        assert_eq!(sent("invocations"), 0);
        for t in ["joint_states", "wrenches", "invocations", "runs"] {
            assert_eq!(sent(t) + held(t), read.counts.get(t).copied().unwrap_or(0), "{t}: every row once");
        }
        // the same bytes again in the batch: claimed, not decoded (its rows would go out twice)
        let (again, none) = read_file(&path, size, &cx);
        assert!(none.is_none() && again.sha256 == report.sha256);
    }

    /// A link back up the tree used to be followed until the path grew too long, each file found
    /// again at every depth.
    #[test]
    fn a_symlink_loop_under_an_ingest_directory_is_walked_once() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().join("logs");
        std::fs::create_dir_all(d.join("sub")).unwrap();
        std::fs::write(d.join("sub/a.mcap"), b"x").unwrap();
        std::os::unix::fs::symlink(&d, d.join("sub/loop")).unwrap();
        std::os::unix::fs::symlink("..", d.join("sub/up")).unwrap();
        assert_eq!(collect_files(std::slice::from_ref(&d)), vec![d.join("sub/a.mcap")]);
    }

    /// A second taker waits for the holder whatever the lock file says: even when it names a
    /// process that is gone (what the old existence-based lock took over as stale), and it gets
    /// the lock as soon as the holder lets go.
    #[test]
    fn the_ingest_lock_excludes_a_second_taker_until_released() {
        let dir = tempfile::tempdir().unwrap();
        let lake = Lake::open(&dir.path().join("lake").display().to_string()).unwrap();
        let held = lock(&lake).unwrap();
        let file = dir.path().join("lake/_skillbase/ingest.lock");
        assert_eq!(std::fs::read_to_string(&file).unwrap(), std::process::id().to_string());
        std::fs::write(&file, "4194304").unwrap(); // above Linux's pid_max: no such process
        let t0 = Instant::now();
        let waiter = std::thread::spawn(move || {
            let _second = lock(&lake).unwrap();
            t0.elapsed()
        });
        std::thread::sleep(Duration::from_millis(400));
        assert!(!waiter.is_finished(), "the second taker got in while the lock was held");
        drop(held);
        let waited = waiter.join().unwrap();
        assert!(waited >= Duration::from_millis(400), "{waited:?}");
    }
}
