//! `skillbase`: the command-line interface. It parses arguments, wires the crates and prints;
//! the work itself lives in the library crates (see docs/architecture.md).

mod cmd;

use clap::Parser;
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = cmd::Cli::parse();
    match cmd::run(cli) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
