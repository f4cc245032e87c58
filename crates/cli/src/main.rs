//! `sprintsim`: the command-line interface. One module per subcommand under `commands/`, each a
//! thin `exec` over one library call (cargo's layout). Exit codes: 0 success, 1 solved but not
//! converged (results written and flagged), 2 bad input or usage, 130 stopped by Ctrl-C (the
//! best iterate written and flagged, as for 1).

mod commands;
mod shell;

use clap::Parser;
use shell::{Shell, Verbosity};

#[derive(Parser)]
#[command(
    name = "sprintsim",
    version,
    about = "Musculoskeletal optimal-control simulation of sprint running"
)]
struct Cli {
    /// Print nothing but results and errors.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// Print more detail.
    #[arg(short, long, global = true, conflicts_with = "quiet")]
    verbose: bool,
    #[command(subcommand)]
    command: commands::Command,
}

fn main() {
    // The process-wide tuning of the libraries under IPOPT, once, before any other thread
    // starts; a study's `[ipopt] blas_threads` is applied by its command before it solves.
    ocp::process::tune(&ocp::process::ProcessTuning::default());
    let cli = Cli::parse();
    let verbosity = if cli.quiet {
        Verbosity::Quiet
    } else if cli.verbose {
        Verbosity::Verbose
    } else {
        Verbosity::Normal
    };
    let mut shell = Shell::new(verbosity);
    let code = match commands::exec(cli.command, &mut shell) {
        Ok(code) => code,
        Err(e) => {
            drop(shell);
            eprintln!("error: {}", error_chain(&e));
            2
        }
    };
    std::process::exit(code);
}

/// The error and its causes joined by `: `, each cause said once: the libraries' messages
/// often end with their cause's text already (so that a library user printing one error sees
/// the reason), and anyhow's `{:#}` would repeat it.
fn error_chain(e: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in e.chain() {
        let part = cause.to_string();
        if text.contains(&part) {
            continue;
        }
        if !text.is_empty() {
            text.push_str(": ");
        }
        text.push_str(&part);
    }
    text
}
