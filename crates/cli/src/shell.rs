//! The one place the CLI talks to the user: results to stdout, status and progress to stderr,
//! silenced by `--quiet` (cargo's `Shell`, simplified).

use std::io::{IsTerminal, Write};

/// How much the CLI says on stderr.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Verbosity {
    Quiet,
    Normal,
    Verbose,
}

pub struct Shell {
    verbosity: Verbosity,
    progress_shown: bool,
    is_tty: bool,
}

impl Shell {
    pub fn new(verbosity: Verbosity) -> Self {
        Self {
            verbosity,
            progress_shown: false,
            is_tty: std::io::stderr().is_terminal(),
        }
    }

    fn clear_progress(&mut self) {
        if self.progress_shown {
            eprint!("\r\x1b[2K");
            self.progress_shown = false;
        }
    }

    /// A status line: a right-aligned 12-column word, then the message (`   Loading model.osim`).
    pub fn status(&mut self, word: &str, message: impl std::fmt::Display) {
        if self.verbosity == Verbosity::Quiet {
            return;
        }
        self.clear_progress();
        if self.is_tty {
            eprintln!("\x1b[1;32m{word:>12}\x1b[0m {message}");
        } else {
            eprintln!("{word:>12} {message}");
        }
    }

    /// A warning, shown unless quiet.
    pub fn warn(&mut self, message: impl std::fmt::Display) {
        if self.verbosity == Verbosity::Quiet {
            return;
        }
        self.clear_progress();
        eprintln!("{:>12} {message}", "warning:");
    }

    /// A progress line that the next message replaces on a terminal (one line per update
    /// elsewhere, so logs keep every iteration).
    pub fn progress(&mut self, message: impl std::fmt::Display) {
        if self.verbosity == Verbosity::Quiet {
            return;
        }
        if self.is_tty {
            eprint!("\r\x1b[2K{:>12} {message}", "Progress");
            self.progress_shown = true;
            let _ = std::io::stderr().flush();
        } else {
            eprintln!("{:>12} {message}", "Progress");
        }
    }
}

impl Drop for Shell {
    fn drop(&mut self) {
        if self.progress_shown {
            eprintln!();
        }
    }
}
