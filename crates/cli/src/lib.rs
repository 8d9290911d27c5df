//! Library part of the `saltus` command-line program (its subcommands), so that integration
//! tests and benches can call them.
#![warn(missing_docs)]

/// `println!` that never panics: a closed stdout (e.g. `saltus predict | head`) ends the
/// program quietly instead of panicking on the broken pipe.
#[macro_export]
macro_rules! outln {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        if let Err(e) = writeln!(std::io::stdout(), $($t)*) {
            if e.kind() == std::io::ErrorKind::BrokenPipe {
                std::process::exit(0);
            }
            eprintln!("error: writing to stdout: {e}");
            std::process::exit(1);
        }
    }};
}

pub mod analyze;
pub mod bench;
pub mod fit;
pub mod predict;
pub mod run;
pub mod sweep;
