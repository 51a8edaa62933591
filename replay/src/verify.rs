//! The determinism check: re-execute a logged run from its own attachments and seed, and compare
//! the new log with the old one message by message.

use crate::sim::{simulate, Mode, RunSpec};
use crate::world::WorldConfig;
use schema::logread::{read_log, LogItem};
use schema::{log, SkillGraph};
use serde_json::Value;
use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

/// What `replay` found.
#[derive(Debug, Clone, PartialEq)]
pub struct VerifyReport {
    /// Messages compared.
    pub messages: usize,
    /// True when the re-executed file is byte-identical.
    pub byte_identical: bool,
    /// The first difference, if any: (message index, topic, description).
    pub first_difference: Option<(usize, String, String)>,
    /// The run id.
    pub run_id: String,
}

struct Logged {
    attachments: BTreeMap<String, Vec<u8>>,
    run: BTreeMap<String, String>,
    messages: Vec<(String, u64, Vec<u8>)>,
    problems: Vec<String>,
    complete: bool,
}

fn read_all(bytes: &[u8]) -> Logged {
    let mut l = Logged {
        attachments: BTreeMap::new(),
        run: BTreeMap::new(),
        messages: vec![],
        problems: vec![],
        complete: false,
    };
    let report = read_log(Cursor::new(bytes), |item| match item {
        LogItem::Attachment { name, data, .. } => {
            l.attachments.insert(name.to_string(), data.to_vec());
        }
        LogItem::Metadata { name, map } if name == log::RUN_METADATA => l.run = map.clone(),
        LogItem::Message { channel, log_time, data, .. } => {
            l.messages.push((channel.topic.clone(), log_time, data.to_vec()))
        }
        _ => {}
    });
    l.complete = report.complete;
    l.problems = report.problems.iter().map(|p| format!("byte {}: {}", p.offset, p.message)).collect();
    l
}

fn parse<T: serde::de::DeserializeOwned>(l: &Logged, name: &str, file: &str) -> Result<T, VerifyError> {
    let data = l.attachments.get(name).ok_or_else(|| {
        bad(file, format!("no {name} attachment: not a simulated skillbase run (or written by an older version)"))
    })?;
    serde_json::from_slice(data).map_err(|e| bad(file, format!("attachment {name}: {e}")))
}

/// Why a run could not be replayed or reconstructed.
#[derive(Debug, thiserror::Error)]
pub enum VerifyError {
    /// The log file could not be read.
    #[error("{file}: {source}")]
    Read {
        /// The log file.
        file: String,
        /// The cause.
        source: std::io::Error,
    },
    /// The log is not a complete simulated skillbase run.
    #[error("{file}: {message}")]
    Log {
        /// The log file.
        file: String,
        /// What is missing or wrong.
        message: String,
    },
    /// Re-executing the run failed.
    #[error("{file}: re-execution failed: {source}")]
    Sim {
        /// The log file.
        file: String,
        /// The cause.
        source: crate::sim::SimError,
    },
}

fn bad(file: &str, message: String) -> VerifyError {
    VerifyError::Log { file: file.to_string(), message }
}

fn values_close(a: &Value, b: &Value) -> bool {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap_or(f64::NAN), y.as_f64().unwrap_or(f64::NAN));
            x == y || (x - y).abs() <= 1e-9 * (1.0 + x.abs().max(y.abs()))
        }
        (Value::Array(x), Value::Array(y)) => x.len() == y.len() && x.iter().zip(y).all(|(p, q)| values_close(p, q)),
        (Value::Object(x), Value::Object(y)) => {
            x.len() == y.len() && x.iter().all(|(k, v)| y.get(k).is_some_and(|w| values_close(v, w)))
        }
        _ => a == b,
    }
}

/// Re-executes the run logged in `path` and compares.
pub fn verify(path: &Path) -> Result<VerifyReport, VerifyError> {
    let file_name = path.display().to_string();
    let file = file_name.as_str();
    let bytes = std::fs::read(path).map_err(|source| VerifyError::Read { file: file.to_string(), source })?;
    let old = read_all(&bytes);
    if !old.complete || !old.problems.is_empty() {
        return Err(bad(
            file,
            format!(
                "the log is truncated or damaged ({}); replay needs a complete file",
                old.problems.first().cloned().unwrap_or_else(|| "no footer".into())
            ),
        ));
    }
    let graph: SkillGraph = parse(&old, log::ATTACH_SKILL_GRAPH, file)?;
    let design: schema::design::Design = parse(&old, log::ATTACH_TASK, file)?;
    let plan: schema::plan::Plan = parse(&old, log::ATTACH_PLAN, file)?;
    let world: WorldConfig = parse(&old, log::ATTACH_WORLD, file)?;
    let field = |k: &str| old.run.get(k).cloned().ok_or_else(|| bad(file, format!("run metadata lacks {k}")));
    let seed: u64 = field("seed")?.parse().map_err(|_| bad(file, "run metadata seed is not a number".into()))?;
    let tags: BTreeMap<String, String> =
        serde_json::from_str(&field("tags")?).map_err(|e| bad(file, format!("run metadata tags: {e}")))?;
    let mode =
        tags.get("mode").and_then(|m| Mode::parse(m)).ok_or_else(|| bad(file, "run metadata tags lack mode".into()))?;
    let run_index: u32 = tags
        .get("run_index")
        .and_then(|r| r.parse().ok())
        .ok_or_else(|| bad(file, "run metadata tags lack run_index".into()))?;
    let mut buf = Cursor::new(Vec::new());
    simulate(&mut buf, &graph, &design, &plan, &world, &RunSpec { seed, run_index, mode })
        .map_err(|source| VerifyError::Sim { file: file.to_string(), source })?;
    let new_bytes = buf.into_inner();
    let new = read_all(&new_bytes);
    let run_id = field("run_id")?;
    let mut first = None;
    for (i, (a, b)) in old.messages.iter().zip(&new.messages).enumerate() {
        let diff = if a.0 != b.0 {
            Some(format!("topic {} in the log, {} on re-execution", a.0, b.0))
        } else if a.1 != b.1 {
            Some(format!("log time {} in the log, {} on re-execution", a.1, b.1))
        } else if a.2 != b.2 {
            let (va, vb): (Value, Value) = (
                serde_json::from_slice(&a.2).unwrap_or(Value::Null),
                serde_json::from_slice(&b.2).unwrap_or(Value::Null),
            );
            (!values_close(&va, &vb))
                .then(|| format!("payload differs at log time {}: {} vs {}", a.1, short(&va), short(&vb)))
        } else {
            None
        };
        if let Some(d) = diff {
            first = Some((i, a.0.clone(), d));
            break;
        }
    }
    if first.is_none() && old.messages.len() != new.messages.len() {
        first = Some((
            old.messages.len().min(new.messages.len()),
            String::new(),
            format!("{} messages in the log, {} on re-execution", old.messages.len(), new.messages.len()),
        ));
    }
    if std::env::var_os("SKILLBASE_REPLAY_DEBUG").is_some() {
        for (a, b) in old.messages.iter().zip(&new.messages) {
            if a.2 != b.2 {
                eprintln!(
                    "first byte-level payload difference on {}:\n  log: {}\n  now: {}",
                    a.0,
                    String::from_utf8_lossy(&a.2),
                    String::from_utf8_lossy(&b.2)
                );
                break;
            }
        }
        for (k, v) in &old.attachments {
            eprintln!("attachment {k}: {} bytes", v.len());
        }
    }
    Ok(VerifyReport {
        messages: old.messages.len(),
        byte_identical: bytes == new_bytes,
        first_difference: first,
        run_id,
    })
}

fn short(v: &Value) -> String {
    let s = v.to_string();
    if s.chars().count() > 160 {
        format!("{}…", s.chars().take(160).collect::<String>())
    } else {
        s
    }
}

/// What `replay --reconstruct` found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ReconstructReport {
    /// Invocation end events replayed.
    pub invocations: usize,
    /// Pre-condition results checked against the reconstructed state.
    pub checked: usize,
    /// Disagreements: (invocation id, condition, logged, reconstructed).
    pub disagreements: Vec<(u64, String, bool, bool)>,
}

fn literal(name: &str) -> Option<(bool, String, Vec<String>)> {
    let (neg, rest) = match name.strip_prefix('!') {
        Some(r) => (true, r),
        None => (false, name),
    };
    let open = rest.find('(')?;
    let args = rest[open + 1..].strip_suffix(')')?;
    Some((
        neg,
        rest[..open].to_string(),
        args.split(',').map(|a| a.trim().to_string()).filter(|a| !a.is_empty()).collect(),
    ))
}

/// Rebuilds the world state after each invocation from the log alone (the post-conditions each
/// successful invocation logged) and checks every logged pre-condition result against it.
pub fn reconstruct(path: &Path) -> Result<ReconstructReport, VerifyError> {
    let file_name = path.display().to_string();
    let file = file_name.as_str();
    let bytes = std::fs::read(path).map_err(|source| VerifyError::Read { file: file.to_string(), source })?;
    let mut events: Vec<(u64, bool, Value)> = vec![];
    read_log(Cursor::new(&bytes[..]), |item| {
        if let LogItem::Message { channel, log_time, data, .. } = item {
            match channel.kind {
                Some(log::ChannelKind::InvocationStart) => {
                    events.push((log_time, false, serde_json::from_slice(data).unwrap_or(Value::Null)))
                }
                Some(log::ChannelKind::InvocationEnd) => {
                    events.push((log_time, true, serde_json::from_slice(data).unwrap_or(Value::Null)))
                }
                _ => {}
            }
        }
    });
    // state: the set of literals known true, keyed by predicate + args
    let mut truth: BTreeMap<(String, Vec<String>), bool> = BTreeMap::new();
    let mut report = ReconstructReport::default();
    for (_, is_end, ev) in &events {
        if ev.get("kind").and_then(Value::as_str) != Some("atomic") {
            continue;
        }
        let id = ev.get("invocation_id").and_then(Value::as_u64).unwrap_or(0);
        if *is_end {
            report.invocations += 1;
            {
                for c in ev.get("post").and_then(Value::as_array).into_iter().flatten() {
                    let Some((neg, p, args)) = c.get("name").and_then(Value::as_str).and_then(literal) else {
                        continue;
                    };
                    if c.get("passed").and_then(Value::as_bool) == Some(true) {
                        // the literal holds: record the predicate's truth value
                        truth.insert((p.clone(), args.clone()), !neg);
                        if p == "gripper_empty" && !neg {
                            truth.retain(|(q, a), _| !(q == "holding" && a.first() == args.first()));
                        }
                    }
                }
            }
        } else {
            for c in ev.get("pre").and_then(Value::as_array).into_iter().flatten() {
                let Some(name) = c.get("name").and_then(Value::as_str) else { continue };
                let Some((neg, p, args)) = literal(name) else { continue };
                // only predicates the log itself establishes can be reconstructed
                let known = match p.as_str() {
                    "holding" => Some(truth.get(&(p.clone(), args.clone())).copied().unwrap_or(false)),
                    "gripper_empty" => {
                        Some(!truth.iter().any(|((q, a), v)| q == "holding" && a.first() == args.first() && *v))
                    }
                    "placed" | "supported" => Some(truth.get(&(p.clone(), args.clone())).copied().unwrap_or(false)),
                    "in_storage" => Some(truth.get(&(p.clone(), args.clone())).copied().unwrap_or(true)),
                    _ => None,
                };
                if let (Some(k), Some(logged)) = (known, c.get("passed").and_then(Value::as_bool)) {
                    report.checked += 1;
                    let rebuilt = k != neg;
                    if rebuilt != logged {
                        report.disagreements.push((id, name.to_string(), logged, rebuilt));
                    }
                }
            }
        }
    }
    Ok(report)
}
