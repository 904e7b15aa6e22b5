//! User-facing output that a closed pipe cannot crash.
//!
//! The standard `println!` panics when stdout is a pipe whose reader has gone
//! (`unibidex sim | head -1`). The crate root shadows `println!`, `print!`, `eprintln!` and
//! `eprint!` with macros that call these functions instead, so every subcommand gets the same
//! behaviour without each one handling it:
//!
//! - stdout closed (EPIPE): the program ends at once, quietly, with the status it would have had
//!   (0, or `128 + signal` after a stop by a signal), as Unix tools do;
//! - stderr failing: the line is dropped (diagnostics never stop the program).
//!
//! SIGPIPE stays ignored (Rust's default) rather than reset to its default action: a session
//! writes to other pipes too (the video encoders' stdin, a trace FIFO), and a reader that goes
//! away there must be an error the recorder handles, not the end of the process with the
//! episode in memory. Sessions print to stdout only after their recording is saved, so the
//! quiet exit never loses data.

use std::io::Write;

/// Writes to stdout; a closed stdout ends the program quietly (see the module docs).
pub fn stdout(args: std::fmt::Arguments<'_>, newline: bool) {
    let mut out = std::io::stdout().lock();
    let r = out.write_fmt(args).and_then(|()| {
        if newline {
            out.write_all(b"\n")
        } else {
            Ok(())
        }
    });
    if let Err(e) = r {
        if e.kind() == std::io::ErrorKind::BrokenPipe {
            std::process::exit(i32::from(unibidex_runtime::stop::exit_status()));
        }
        stderr(format_args!("error: writing to stdout: {e}"), true);
        std::process::exit(1);
    }
}

/// Writes to stderr, dropping the text if stderr is closed or failing.
pub fn stderr(args: std::fmt::Arguments<'_>, newline: bool) {
    let mut err = std::io::stderr().lock();
    let _ = err.write_fmt(args).and_then(|()| {
        if newline {
            err.write_all(b"\n")
        } else {
            Ok(())
        }
    });
}
