//! One line of text to stderr in one `write(2)`.

/// `eprintln!` as one `write(2)`: the processes of a system share their
/// supervisor's stderr, and `eprintln!` writes a formatted line in pieces,
/// so lines of two processes stopping at once came out interleaved (and a
/// test reading a summary line failed). A line up to `PIPE_BUF` (4096
/// bytes) written at once stays whole.
#[macro_export]
macro_rules! log_line {
    ($($arg:tt)*) => {{
        use ::std::io::Write as _;
        let mut line = ::std::format!($($arg)*);
        line.push('\n');
        let _ = ::std::io::stderr().lock().write_all(line.as_bytes());
    }};
}
