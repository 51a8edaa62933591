//! `skillbase inspect RUN.mcap…`.

use clap::Args;
use schema::logread::summarize;
use std::path::PathBuf;
use std::process::ExitCode;

/// Arguments of `inspect`.
#[derive(Debug, Args)]
pub struct InspectArgs {
    /// MCAP files to summarize.
    #[arg(value_name = "RUN.mcap", required = true)]
    pub files: Vec<PathBuf>,
}

/// Prints a summary of each file; exit code 1 if a file is unreadable or corrupt (truncated files
/// are summarized as far as they go and are not an error).
pub fn run(a: InspectArgs) -> anyhow::Result<ExitCode> {
    let mut bad = false;
    for (i, f) in a.files.iter().enumerate() {
        if i > 0 {
            println!();
        }
        let s = match summarize(f) {
            Ok(s) => s,
            Err(e) => {
                eprintln!("error: {}: {e}", f.display());
                bad = true;
                continue;
            }
        };
        let state = if s.report.complete {
            "complete".to_string()
        } else if s.report.truncated {
            format!(
                "TRUNCATED: file ends at byte {} mid-record; everything up to byte {} was read",
                s.file_bytes, s.report.valid_until
            )
        } else {
            "incomplete".to_string()
        };
        println!("{}  ({} bytes, {} chunks, {state})", f.display(), s.file_bytes, s.report.chunks);
        for p in &s.report.problems {
            println!("  CORRUPT at byte {}: {}", p.offset, p.message);
            bad = true;
        }
        if s.run.is_empty() {
            println!("  no skillbase run metadata (foreign MCAP file?)");
        } else {
            let get = |k: &str| s.run.get(k).map(String::as_str).unwrap_or("?");
            println!(
                "  run {}  design {}  plan {}  seed {}  robots {}",
                get("run_id"),
                get("design"),
                get("plan_id"),
                get("seed"),
                get("robots")
            );
            println!(
                "  log format v{}  written by skillbase {}  skill graph {}",
                get("log_format_version"),
                get("software_version"),
                &get("skill_graph_hash")[..get("skill_graph_hash").len().min(16)]
            );
        }
        if let Some((a, b)) = s.time_range {
            println!("  duration {:.3} s", (b - a) as f64 / 1e9);
        }
        match (&s.run_end_event, s.run_end.get("outcome")) {
            (Some(ev), _) => println!(
                "  outcome {}  survival {} / {} bricks  ({})",
                ev.outcome.map(|o| o.as_str()).unwrap_or("?"),
                ev.survival_length.unwrap_or(0),
                ev.steps_total.unwrap_or(0),
                ev.reason.as_deref().unwrap_or("")
            ),
            (None, _) if !s.run.is_empty() => println!("  run end not recorded (the run was cut off)"),
            _ => {}
        }
        if !s.attachments.is_empty() {
            let at: Vec<String> = s.attachments.iter().map(|(n, _, b)| format!("{n} ({b} B)")).collect();
            println!("  attachments: {}", at.join(", "));
        }
        println!("  channels:");
        println!("    {:<32} {:<28} {:>9}", "topic", "schema", "messages");
        for c in &s.channels {
            println!("    {:<32} {:<28} {:>9}", c.topic, c.schema_name, c.messages);
        }
        let ended: u64 = s.ended.values().sum();
        println!("  invocations: {} started, {ended} ended", s.started);
        for ((kind, outcome), n) in &s.ended {
            println!("    {kind:<7} {outcome:<8} {n:>6}");
        }
        if !s.bad_payloads.is_empty() {
            bad = true;
            println!(
                "  {} payload(s) do not match their schema; first: {} at {} ns: {}",
                s.bad_payloads.len(),
                s.bad_payloads[0].0,
                s.bad_payloads[0].1,
                s.bad_payloads[0].2
            );
        }
    }
    Ok(if bad { ExitCode::from(1) } else { ExitCode::SUCCESS })
}
