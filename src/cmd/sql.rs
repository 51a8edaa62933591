//! `skillbase sql` and `skillbase stats`: SQL and the named analyses over the lake.

use clap::{Args, ValueEnum};
use deltalake::arrow::array::RecordBatch;
use query::{AsOf, QueryError, SessionOptions};
use std::io::Write;
use std::path::PathBuf;
use std::process::ExitCode;

/// Output formats.
#[derive(Debug, Clone, Copy, PartialEq, ValueEnum)]
pub enum Format {
    /// An aligned text table (floats to 6 significant digits).
    Table,
    /// CSV with a header row.
    Csv,
    /// One JSON object per line.
    Json,
    /// A Parquet file (needs --out); csv, json and parquet keep every digit.
    Parquet,
}

/// Which lake and which of its runs: shared by `sql`, `stats` and `export`.
#[derive(Debug, Args)]
pub struct LakeSelect {
    /// The lake.
    #[arg(long, default_value = "skillbase-lake", env = "SKILLBASE_LAKE")]
    pub lake: String,
    /// Read the lake as of a Delta version of its `files` registry (each ingest batch is one
    /// version; see `skillbase lake info`) or a time (RFC 3339 or YYYY-MM-DD).
    #[arg(long, value_name = "VERSION|TIME")]
    pub as_of: Option<String>,
    /// Only runs of this design.
    #[arg(long)]
    pub design: Option<String>,
    /// Only runs that started at or after this time (RFC 3339 or YYYY-MM-DD).
    #[arg(long, value_name = "TIME")]
    pub since: Option<String>,
}

impl LakeSelect {
    /// The session options of `--as-of`, `--design`, `--since`.
    pub fn session(&self) -> SessionOptions {
        let as_of = match &self.as_of {
            None => AsOf::Latest,
            Some(s) => match s.parse::<u64>() {
                Ok(v) => AsOf::Version(v),
                Err(_) => AsOf::Timestamp(s.clone()),
            },
        };
        SessionOptions { as_of, design: self.design.clone(), since: self.since.clone() }
    }
}

/// Options shared by `sql` and `stats`.
#[derive(Debug, Args)]
pub struct LakeQueryArgs {
    /// Lake and runs.
    #[command(flatten)]
    pub select: LakeSelect,
    /// Output format.
    #[arg(long, value_enum, default_value_t = Format::Table)]
    pub format: Format,
    /// Write the result to this file instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Arguments of `sql`.
#[derive(Debug, Args)]
pub struct SqlArgs {
    /// The SQL (tables: runs, invocations, conditions, joint_states, wrenches, commands,
    /// perception, logs, messages, files; views: outcomes, skill_outcomes, transitions, bricks, arms;
    /// functions: beta_mean/beta_lower/beta_upper, wilson_lower/wilson_upper). Without it, an
    /// interactive shell starts (statements end with `;`; `\d` lists tables, `\d NAME`
    /// describes one, `\q` quits; history in ~/.skillbase_history).
    pub query: Option<String>,
    #[command(flatten)]
    pub common: LakeQueryArgs,
    /// Allow statements that write (COPY, INSERT, CREATE …). Refused otherwise.
    #[arg(long)]
    pub allow_write: bool,
}

/// Arguments of `stats`.
#[derive(Debug, Args)]
pub struct StatsArgs {
    /// The analysis: transitions (failure probability per s_i → s_j, riskiest first), skills
    /// (success by robot and context), bricks (wear ranking), bandit (arms with posterior and
    /// UCB), runs (success and survival).
    #[arg(value_parser = ["transitions", "skills", "bricks", "bandit", "runs"])]
    pub analysis: String,
    #[command(flatten)]
    pub common: LakeQueryArgs,
}

fn options(a: &LakeQueryArgs) -> SessionOptions {
    a.select.session()
}

fn runtime() -> anyhow::Result<tokio::runtime::Runtime> {
    Ok(tokio::runtime::Builder::new_multi_thread().enable_all().build()?)
}

/// Prints or writes batches in a format.
fn emit(batches: &[RecordBatch], format: Format, out: &Option<PathBuf>) -> anyhow::Result<()> {
    if format == Format::Parquet {
        let Some(p) = out else { anyhow::bail!("--format parquet needs --out FILE") };
        let f = std::fs::File::create(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?;
        let schema = batches
            .first()
            .map(|b| b.schema())
            .unwrap_or_else(|| std::sync::Arc::new(deltalake::arrow::datatypes::Schema::empty()));
        let mut w = deltalake::parquet::arrow::ArrowWriter::try_new(f, schema, None)?;
        for b in batches {
            w.write(b)?;
        }
        w.close()?;
        return Ok(());
    }
    let mut sink: Box<dyn Write> = match out {
        Some(p) => Box::new(std::io::BufWriter::new(
            std::fs::File::create(p).map_err(|e| anyhow::anyhow!("{}: {e}", p.display()))?,
        )),
        None => Box::new(std::io::stdout().lock()),
    };
    match format {
        Format::Table => {
            writeln!(sink, "{}", query::display::table(batches)?)?;
            let n: usize = batches.iter().map(|b| b.num_rows()).sum();
            writeln!(sink, "{n} row(s)")?;
        }
        Format::Csv => {
            let mut w = deltalake::arrow::csv::WriterBuilder::new().with_header(true).build(sink);
            for b in batches {
                w.write(b)?;
            }
        }
        Format::Json => {
            let mut w = deltalake::arrow::json::LineDelimitedWriter::new(sink);
            for b in batches {
                w.write(b)?;
            }
            w.finish()?;
        }
        Format::Parquet => unreachable!("written above"),
    }
    Ok(())
}

/// Maps query errors to exit codes: 2 for bad SQL, refused writes and bad options.
fn fail(e: QueryError) -> anyhow::Result<ExitCode> {
    eprintln!("error: {}", hint(&e));
    Ok(ExitCode::from(2))
}

/// The error with the flag that gets past it, where there is one.
fn hint(e: &QueryError) -> String {
    match e {
        QueryError::ReadOnly(m) => format!("{m} (pass --allow-write to run it)"),
        other => other.to_string(),
    }
}

/// Runs `sql`.
pub fn run_sql(a: SqlArgs) -> anyhow::Result<ExitCode> {
    if a.common.format == Format::Parquet && a.common.out.is_none() {
        anyhow::bail!("--format parquet needs --out FILE");
    }
    let rt = runtime()?;
    let Some(sql) = &a.query else { return shell(&rt, &a) };
    if sql.trim_start().starts_with('\\') {
        // the shell's commands work one-shot too: `skillbase sql '\\d runs'`
        let ctx = match rt.block_on(query::open(&a.common.select.lake, &options(&a.common))) {
            Ok(c) => c,
            Err(e) => return fail(e),
        };
        return match meta_command(&rt, &ctx, sql.trim()) {
            Ok(_) => Ok(ExitCode::SUCCESS),
            Err(e) => {
                eprintln!("error: {e:#}");
                Ok(ExitCode::from(2))
            }
        };
    }
    let result = rt.block_on(async {
        let ctx = query::open(&a.common.select.lake, &options(&a.common)).await?;
        query::run_sql(&ctx, sql, a.allow_write).await
    });
    match result {
        Ok(b) => emit(&b, a.common.format, &a.common.out).map(|_| ExitCode::SUCCESS),
        Err(e) => fail(e),
    }
}

/// Runs `stats`.
pub fn run_stats(a: StatsArgs) -> anyhow::Result<ExitCode> {
    let rt = runtime()?;
    let result = rt.block_on(async {
        let ctx = query::open(&a.common.select.lake, &options(&a.common)).await?;
        query::analysis(&ctx, &a.analysis).await
    });
    match result {
        Ok(b) => emit(&b, a.common.format, &a.common.out).map(|_| ExitCode::SUCCESS),
        Err(e) => fail(e),
    }
}

/// Runs a shell command (`\\d` lists tables and views, `\\d NAME` describes one, `\\q`); false
/// for `\\q`.
fn meta_command(
    rt: &tokio::runtime::Runtime,
    ctx: &deltalake::datafusion::prelude::SessionContext,
    cmd: &str,
) -> anyhow::Result<bool> {
    let mut parts = cmd.split_whitespace();
    match (parts.next(), parts.next()) {
        (Some("\\q"), _) => Ok(false),
        (Some("\\d"), None) => {
            for (name, kind, doc) in query::catalog() {
                println!("  {name:<16} {kind:<6} {doc}");
            }
            Ok(true)
        }
        (Some("\\d"), Some(name)) => {
            let cols = rt.block_on(query::describe(ctx, name))?;
            for (c, t, null) in cols {
                println!("  {c:<22} {t:<40} {}", if null { "null" } else { "not null" });
            }
            Ok(true)
        }
        _ => anyhow::bail!("unknown command {cmd} (\\d, \\d NAME, \\q)"),
    }
}

/// The interactive shell: one session, statements run as they are completed by `;`.
fn shell(rt: &tokio::runtime::Runtime, a: &SqlArgs) -> anyhow::Result<ExitCode> {
    let ctx = match rt.block_on(query::open(&a.common.select.lake, &options(&a.common))) {
        Ok(c) => c,
        Err(e) => return fail(e),
    };
    let mut rl = rustyline::DefaultEditor::new()?;
    let history = std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".skillbase_history"));
    if let Some(h) = &history {
        let _ = rl.load_history(h);
    }
    eprintln!(
        "skillbase sql on {} — end statements with ;  \\d lists tables, \\d NAME describes, \\q quits",
        a.common.select.lake
    );
    let mut buf = String::new();
    loop {
        let prompt = if buf.is_empty() { "skillbase> " } else { "      ...> " };
        let line = match rl.readline(prompt) {
            Ok(l) => l,
            Err(rustyline::error::ReadlineError::Interrupted) => {
                buf.clear();
                continue;
            }
            Err(rustyline::error::ReadlineError::Eof) => break,
            Err(e) => return Err(e.into()),
        };
        let trimmed = line.trim();
        if buf.is_empty() && trimmed.starts_with('\\') {
            let _ = rl.add_history_entry(trimmed);
            match meta_command(rt, &ctx, trimmed) {
                Ok(false) => break,
                Ok(true) => {}
                Err(e) => eprintln!("error: {e:#}"),
            }
            continue;
        }
        buf.push_str(&line);
        buf.push('\n');
        if !trimmed.ends_with(';') {
            continue;
        }
        let sql = std::mem::take(&mut buf);
        let _ = rl.add_history_entry(sql.trim());
        match rt.block_on(query::run_sql(&ctx, &sql, a.allow_write)) {
            Ok(b) => {
                if let Err(e) =
                    emit(&b, if a.common.format == Format::Parquet { Format::Table } else { a.common.format }, &None)
                {
                    eprintln!("error: {e}");
                }
            }
            Err(e) => eprintln!("error: {}", hint(&e)),
        }
    }
    if let Some(h) = &history {
        let _ = rl.save_history(h);
    }
    Ok(ExitCode::SUCCESS)
}
