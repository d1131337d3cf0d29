//! A verb's output on stdout: when its reader stops reading (`nudge status
//! | head -1`), the verb ends quietly with status 141, as a Unix tool killed
//! by SIGPIPE does, instead of panicking in `println!`.
//!
//! Only a verb's results go through here. Servers' and training's progress
//! lines ignore a closed stream (the work goes on; its results are in the
//! store), and nudge never restores SIGPIPE itself: sockets written with
//! `writev` would then kill a server whose peer hung up.

use std::fmt;
use std::io::{self, Write};

/// The exit status of a verb whose stdout was closed: 128 + SIGPIPE.
pub const CLOSED_STDOUT_STATUS: i32 = 141;

/// Ends the process quietly because its stdout's reader went away (for a
/// verb that writes through its own buffered writer).
pub fn closed_stdout() -> ! {
    std::process::exit(CLOSED_STDOUT_STATUS)
}

/// Writes `args` to stdout; a closed stdout ends the process quietly.
pub fn print(args: fmt::Arguments) {
    let mut out = io::stdout().lock();
    if let Err(e) = out.write_fmt(args).and_then(|()| out.flush()) {
        if e.kind() == io::ErrorKind::BrokenPipe {
            closed_stdout();
        }
        // Any other failure (a full disk behind a redirect) is the
        // reader's to see: say it once on stderr and go on.
        let _ = writeln!(io::stderr(), "warning: cannot write to stdout: {e}");
    }
}

/// `println!` through [`print()`].
macro_rules! outln {
    () => { $crate::output::print(format_args!("\n")) };
    ($($arg:tt)*) => { $crate::output::print(format_args!("{}\n", format_args!($($arg)*))) };
}

/// `print!` through [`print()`].
macro_rules! out {
    ($($arg:tt)*) => { $crate::output::print(format_args!($($arg)*)) };
}

pub(crate) use {out, outln};

/// Writes `args` to stdout, ignoring a closed or failing stdout: a
/// server's or a long run's progress line, whose reader going away must
/// not stop the work.
pub fn note(args: fmt::Arguments) {
    let mut out = io::stdout().lock();
    let _ = out.write_fmt(args).and_then(|()| out.flush());
}

/// Writes `args` to stderr, ignoring a closed or failing stderr
/// (`eprintln!` would panic).
pub fn error(args: fmt::Arguments) {
    let _ = io::stderr().lock().write_fmt(args);
}

/// A progress line on stdout through [`note()`].
macro_rules! noteln {
    ($($arg:tt)*) => { $crate::output::note(format_args!("{}\n", format_args!($($arg)*))) };
}

/// `eprintln!` through [`error()`].
macro_rules! errln {
    () => { $crate::output::error(format_args!("\n")) };
    ($($arg:tt)*) => { $crate::output::error(format_args!("{}\n", format_args!($($arg)*))) };
}

/// `eprint!` through [`error()`].
macro_rules! err {
    ($($arg:tt)*) => { $crate::output::error(format_args!($($arg)*)) };
}

pub(crate) use {err, errln, noteln};
