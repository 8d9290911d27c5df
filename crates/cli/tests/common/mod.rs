//! Running the `saltus` binary from the integration tests.

use std::process::Command;

/// Runs `saltus ARGS` and returns (exit code, stdout, stderr).
pub fn saltus(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(env!("CARGO_BIN_EXE_saltus"))
        .args(args)
        .output()
        .expect("run saltus");
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}
