//! Recorder crash safety: a file cut off at any byte yields exactly the invocations whose end
//! events lie in completed chunks, with both the `mcap` crate's streaming reader and ours.

// Test code: a failed unwrap is a failed test.
#![allow(clippy::unwrap_used)]

use schema::example::{write_example, ExampleOptions};
use schema::format::{bundled_design, bundled_graph};
use schema::log::{self, ChannelKind, InvocationEnd};
use schema::logread::{read_log, read_log_with, read_summary_declarations, summarize, LogItem};
use schema::recorder::RecorderOptions;
use std::io::Cursor;

fn record(chunk_size: u64, fail_at: Option<u32>, design: &str) -> Vec<u8> {
    let (g, cell) = bundled_graph();
    let d = bundled_design(design, &cell.library).unwrap();
    let opts = ExampleOptions {
        rate_hz: 20,
        fail_at,
        recorder: RecorderOptions { chunk_size, ..Default::default() },
        ..Default::default()
    };
    let mut buf = Cursor::new(Vec::new());
    write_example(&mut buf, &g, &d, &opts).unwrap();
    buf.into_inner()
}

/// For each chunk of the complete file: (end offset, invocation end events inside it).
fn chunk_ends(bytes: &[u8]) -> Vec<(u64, usize)> {
    let summary = mcap::Summary::read(bytes).unwrap().expect("complete file has a summary");
    let end_channels: Vec<u16> = summary
        .channels
        .values()
        .filter(|c| c.topic == log::topic(ChannelKind::InvocationEnd, ""))
        .map(|c| c.id)
        .collect();
    summary
        .chunk_indexes
        .iter()
        .map(|idx| {
            let n = summary
                .stream_chunk(bytes, idx)
                .unwrap()
                .filter(|m| end_channels.contains(&m.as_ref().unwrap().channel.id))
                .count();
            (idx.chunk_start_offset + idx.chunk_length, n)
        })
        .collect()
}

fn ends_with_mcap_reader(bytes: &[u8]) -> usize {
    let opts = mcap::sans_io::LinearReaderOptions::default().with_prevalidate_chunk_crcs(true);
    mcap::io::MessageReader::new_with_options(Cursor::new(bytes), opts)
        .map_while(Result::ok)
        .filter(|m| m.channel.topic == log::topic(ChannelKind::InvocationEnd, ""))
        .count()
}

fn ends_with_logread(bytes: &[u8]) -> (usize, schema::logread::ReadReport) {
    let mut n = 0;
    let report = read_log(Cursor::new(bytes), |item| {
        if let LogItem::Message { channel, data, .. } = item {
            if channel.kind == Some(ChannelKind::InvocationEnd) {
                serde_json::from_slice::<InvocationEnd>(data).expect("end events parse");
                n += 1;
            }
        }
    });
    (n, report)
}

#[test]
fn truncation_at_many_offsets_recovers_exactly_the_completed_invocations() {
    let bytes = record(16 * 1024, None, "hanger");
    let chunks = chunk_ends(&bytes);
    let total: usize = chunks.iter().map(|c| c.1).sum();
    assert!(chunks.len() > 10, "enough chunks to make the test meaningful: {}", chunks.len());
    assert!(total >= 30, "invocations recorded: {total}");
    // every 61st byte plus both sides of every chunk boundary
    let mut offsets: Vec<usize> = (0..bytes.len()).step_by(61).collect();
    for (end, _) in &chunks {
        let e = *end as usize;
        offsets.extend([e - 1, e, e + 1]);
    }
    // and every byte of the footer and the closing magic
    offsets.extend(bytes.len().saturating_sub(40)..bytes.len());
    offsets.retain(|o| *o <= bytes.len());
    offsets.sort();
    offsets.dedup();
    for cut in offsets {
        let expected: usize = chunks.iter().filter(|(end, _)| *end as usize <= cut).map(|c| c.1).sum();
        let data = &bytes[..cut];
        assert_eq!(ends_with_mcap_reader(data), expected, "mcap reader, cut at {cut}");
        let (n, report) = ends_with_logread(data);
        assert_eq!(n, expected, "logread, cut at {cut}");
        if cut < bytes.len() {
            assert!(report.truncated && !report.complete, "cut at {cut} must be reported as truncated");
        }
    }
    let (n, report) = ends_with_logread(&bytes);
    assert_eq!(n, total);
    assert!(report.complete && !report.truncated && report.problems.is_empty());
}

#[test]
fn every_invocation_end_is_durable_once_written() {
    // flush_on_invocation_end: each end event closes its chunk, so no chunk ends with an open
    // invocation whose end is buffered; the number of chunks is at least the number of ends.
    let bytes = record(1024 * 1024, None, "tower");
    let chunks = chunk_ends(&bytes);
    let ends: usize = chunks.iter().map(|c| c.1).sum();
    assert!(chunks.iter().all(|c| c.1 <= 1), "one end event per chunk at most: {chunks:?}");
    assert!(chunks.len() >= ends);
}

#[test]
fn corrupt_chunk_is_reported_with_offset_and_skipped() {
    let mut bytes = record(16 * 1024, None, "tower");
    let chunks = chunk_ends(&bytes);
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let victim = &summary.chunk_indexes[3];
    let flip = (victim.chunk_start_offset + victim.chunk_length - 10) as usize;
    bytes[flip] ^= 0xff;
    // Without the summary, channels first declared in the lost chunk are unknown afterwards.
    let (_, bare) = ends_with_logread(&bytes);
    assert!(bare.problems.iter().any(|p| p.message.contains("unknown channel")), "{:?}", bare.problems);
    // With the summary's declarations (what `inspect` and ingest do for files), only the chunk is lost.
    let mut cur = Cursor::new(&bytes[..]);
    let decl = read_summary_declarations(&mut cur).expect("complete file has a summary");
    let mut n = 0;
    let report = read_log_with(cur, decl, |item| {
        if let LogItem::Message { channel, .. } = item {
            n += (channel.kind == Some(ChannelKind::InvocationEnd)) as usize;
        }
    });
    let total: usize = chunks.iter().map(|c| c.1).sum();
    assert_eq!(n, total - chunks[3].1, "only the damaged chunk is lost");
    assert_eq!(report.problems.len(), 1, "{:?}", report.problems);
    assert_eq!(report.problems[0].offset, victim.chunk_start_offset);
    assert!(report.problems[0].message.contains("corrupt chunk"), "{}", report.problems[0].message);
}

#[test]
fn same_seed_gives_identical_bytes() {
    assert_eq!(record(64 * 1024, Some(3), "hanger"), record(64 * 1024, Some(3), "hanger"));
}

#[test]
fn summary_counts_outcomes_and_run_end() {
    let bytes = record(64 * 1024, Some(3), "tower");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("run.mcap");
    std::fs::write(&p, &bytes).unwrap();
    let s = summarize(&p).unwrap();
    assert_eq!(s.run["design"], "tower");
    assert_eq!(s.run["log_format_version"], "1");
    assert_eq!(s.run_end["survival_length"], "2");
    let ev = s.run_end_event.unwrap();
    assert_eq!(ev.survival_length, Some(2));
    // steps 1-2: 5 atomic each; step 3 fails at its Place-Down (4th atomic)
    assert_eq!(s.ended.get(&("atomic".to_string(), "success".to_string())), Some(&13));
    assert_eq!(s.ended.get(&("atomic".to_string(), "failure".to_string())), Some(&1));
    assert_eq!(s.ended.get(&("meta".to_string(), "failure".to_string())), Some(&1));
    assert_eq!(s.attachments.len(), 2);
    assert!(s.channels.iter().any(|c| c.schema_name == "foxglove.JointStates" && c.messages > 0));
    assert!(s.bad_payloads.is_empty());
}

/// The same messages rewritten by the `mcap` writer into uncompressed chunks.
fn uncompressed_copy(bytes: &[u8]) -> Vec<u8> {
    let mut out = Cursor::new(Vec::new());
    let mut w = mcap::WriteOptions::new().compression(None).chunk_size(Some(16 * 1024)).create(&mut out).unwrap();
    for m in mcap::MessageStream::new(bytes).unwrap() {
        w.write(&m.unwrap()).unwrap();
    }
    w.finish().unwrap();
    drop(w);
    out.into_inner()
}

#[test]
fn uncompressed_chunks_read_like_the_mcap_reader_and_a_flipped_byte_fails_their_crc() {
    let bytes = uncompressed_copy(&record(16 * 1024, Some(2), "tower"));
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    assert!(summary.chunk_indexes.iter().all(|c| c.compression.is_empty()), "the copy's chunks are uncompressed");
    assert!(summary.chunk_indexes.len() > 3);
    let theirs = mcap::MessageStream::new(&bytes).unwrap().count();
    let mut ours = 0;
    let report = read_log(Cursor::new(&bytes), |item| ours += matches!(item, LogItem::Message { .. }) as usize);
    assert!(report.problems.is_empty(), "{:?}", report.problems);
    assert_eq!((ours, report.chunks), (theirs, summary.chunk_indexes.len() as u64));
    assert_eq!(ends_with_logread(&bytes).0, ends_with_mcap_reader(&bytes));

    // a byte inside the third chunk's records: its CRC no longer matches, and only it is lost
    let mut damaged = bytes.clone();
    let victim = &summary.chunk_indexes[2];
    let in_chunk = summary.stream_chunk(&bytes, victim).unwrap().count();
    damaged[(victim.chunk_start_offset + victim.chunk_length / 2) as usize] ^= 0x01;
    assert_only_chunk_lost(&damaged, victim.chunk_start_offset, "CRC mismatch", theirs - in_chunk);
}

/// Reads `damaged` as ingest does (declarations from the summary, so the channels a lost chunk
/// declared stay known) and checks that exactly one problem, at `offset` and saying `says`, was
/// reported and `messages` messages were still read.
fn assert_only_chunk_lost(damaged: &[u8], offset: u64, says: &str, messages: usize) {
    let mut cur = Cursor::new(damaged);
    let decl = read_summary_declarations(&mut cur).unwrap();
    let mut n = 0;
    let report = read_log_with(cur, decl, |item| n += matches!(item, LogItem::Message { .. }) as usize);
    assert_eq!(report.problems.len(), 1, "{:?}", report.problems);
    assert_eq!(report.problems[0].offset, offset);
    assert!(report.problems[0].message.contains(says), "{}", report.problems[0].message);
    assert_eq!(n, messages, "only the damaged chunk is lost");
}

#[test]
fn a_chunk_header_claiming_a_petabyte_is_reported_not_allocated() {
    let bytes = record(16 * 1024, Some(2), "tower");
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let victim = &summary.chunk_indexes[1];
    assert_eq!(victim.compression, "zstd");
    let in_chunk = summary.stream_chunk(&bytes, victim).unwrap().count();
    let total = mcap::MessageStream::new(&bytes).unwrap().count();
    // chunk record: opcode, length, message start and end times, then the uncompressed size
    let at = (victim.chunk_start_offset + 1 + 8 + 16) as usize;
    let mut damaged = bytes.clone();
    damaged[at..at + 8].copy_from_slice(&(1u64 << 50).to_le_bytes());
    assert_only_chunk_lost(&damaged, victim.chunk_start_offset, "a chunk may hold here", total - in_chunk);
}

/// A recorder made by `Recorder::create` syncs the file at every invocation end, and its file is
/// whole on the disk when `end_run` returns (before it used a `BufWriter`, whose last bytes, the
/// summary and footer, waited for the drop, and no flush reached the disk).
#[test]
fn a_created_recorder_syncs_each_invocation_end_and_its_file_is_whole_at_end_run() {
    use schema::log::{InvocationInfo, InvocationKind, Outcome};
    use schema::recorder::{Recorder, RunEnd, RunInfo};
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("run.mcap");
    let mut rec = Recorder::create(&path, RecorderOptions::default()).unwrap();
    let info = RunInfo { run_id: "r1".into(), robots: vec!["left_arm".into()], ..Default::default() };
    rec.begin_run(&info, &Default::default()).unwrap();
    let after_begin = rec.syncs();
    assert!(after_begin >= 1, "the run start is synced");
    for k in 0..3u64 {
        let inv = InvocationInfo {
            run_id: String::new(),
            invocation_id: 0,
            parent_id: None,
            step_index: Some(1),
            kind: InvocationKind::Atomic,
            skill: "Pick".into(),
            verb: "pick".into(),
            meta_skill: None,
            robots: vec!["left_arm".into()],
            object: None,
            brick: None,
            policy: None,
            params: Default::default(),
            predicted_p_fail: None,
            context: Default::default(),
        };
        let id = rec.begin_invocation(10 + k * 10, inv, vec![]).unwrap();
        rec.end_invocation(15 + k * 10, id, Outcome::Success, None, None, vec![]).unwrap();
        assert_eq!(rec.syncs(), after_begin + k + 1, "invocation end {k} synced");
    }
    let end = RunEnd { outcome: Outcome::Success, survival_length: 1, steps_total: 1, reason: "done".into() };
    rec.end_run(100, &end).unwrap();
    assert_eq!(rec.syncs(), after_begin + 4, "and the finished file");
    // read while the recorder is still alive: nothing waits in a buffer
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("the summary is on the disk");
    assert_eq!(summary.stats.unwrap().message_count, 8);
    drop(rec);
    assert_eq!(std::fs::read(&path).unwrap(), bytes, "dropping it writes nothing more");

    // without sync, nothing is synced, and the file is still whole at end_run
    let path = dir.path().join("unsynced.mcap");
    let mut rec = Recorder::create(&path, RecorderOptions { sync: false, ..Default::default() }).unwrap();
    rec.begin_run(&info, &Default::default()).unwrap();
    rec.end_run(1, &end).unwrap();
    assert_eq!(rec.syncs(), 0);
    assert!(mcap::Summary::read(&std::fs::read(&path).unwrap()).unwrap().is_some());
}
