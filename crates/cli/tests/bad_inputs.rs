//! The bad-input corpus (`tests/bad_inputs/`, README there): every case runs the real
//! `saltus` binary and must end with its documented exit code (1 for errors, 2 for usage
//! errors), print the expected fragments (field, value, what is allowed) on stderr, and
//! never panic.

mod common;

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;

use saltus_dem_core::bed::{Polydispersity, Uniform, glued_layer};
use saltus_dem_core::{DVec2, io::save_bed};

fn corpus() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/bad_inputs")
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("saltus-bad-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A finished run of `base.ron` (made once), for the cases that damage a run directory.
fn valid_run() -> &'static Path {
    static RUN: OnceLock<PathBuf> = OnceLock::new();
    RUN.get_or_init(|| {
        let d = scratch("valid-run");
        let run = d.join("run");
        let base = corpus().join("base.ron");
        let (code, out, err) = common::saltus(&[
            "run",
            base.to_str().unwrap(),
            "--out",
            run.to_str().unwrap(),
            "--quiet",
        ]);
        assert_eq!(code, 0, "base.ron must run cleanly:\n{out}\n{err}");
        run
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            copy_dir(&p, &to.join(e.file_name()));
        } else {
            std::fs::copy(&p, to.join(e.file_name())).unwrap();
        }
    }
}

/// A valid bed file for a 30 d x 40 d domain (a glued layer and a loose layer above it).
fn write_valid_bed(path: &Path) {
    let poly = Polydispersity::default();
    let mut rng = Uniform::new(3);
    let mut g = glued_layer(30.0, &poly, &mut rng, 0);
    let n0 = g.len() as u32;
    for k in 0..25u32 {
        let x = 0.6 + 1.2 * k as f64;
        g.push(n0 + k, DVec2::new(x, 2.0), DVec2::ZERO, 0.0, 1.0, false);
    }
    save_bed(path, &g, 30.0, 40.0).unwrap();
}

/// One corpus case: directives from its leading comment lines, and its body.
struct Case {
    path: PathBuf,
    args: Vec<String>,
    exit: i32,
    expect: Vec<String>,
    ops: Vec<(String, String)>,
    body: String,
}

const KEYS: [&str; 11] = [
    "expect", "exit", "args", "setup", "write", "truncate", "flip", "replace", "copy", "remove",
    "note",
];

fn parse_case(path: &Path) -> Case {
    let text = std::fs::read_to_string(path).unwrap();
    let ext = path.extension().unwrap().to_string_lossy().into_owned();
    let marker = if ext == "ron" { "//" } else { "#" };
    let mut c = Case {
        path: path.to_path_buf(),
        args: Vec::new(),
        exit: 1,
        expect: Vec::new(),
        ops: Vec::new(),
        body: String::new(),
    };
    let mut body_start = 0;
    for (k, line) in text.lines().enumerate() {
        let Some(rest) = line.strip_prefix(marker) else {
            break;
        };
        let rest = rest.trim();
        let directive = rest
            .split_once(':')
            .filter(|(key, _)| KEYS.contains(&key.trim()));
        match directive {
            Some((key, value)) => {
                let value = value.trim().to_string();
                match key.trim() {
                    "expect" => c.expect.push(value),
                    "exit" => c.exit = value.parse().unwrap(),
                    "args" => c.args = value.split_whitespace().map(String::from).collect(),
                    "note" => {}
                    other => c.ops.push((other.to_string(), value)),
                }
            }
            // the first line describes the case
            None if k == 0 => {}
            None => break,
        }
        body_start = k + 1;
    }
    c.body = text
        .lines()
        .skip(body_start)
        .map(|l| format!("{l}\n"))
        .collect();
    if c.args.is_empty() {
        c.args = match ext.as_str() {
            "ron" => "run {case} --out {dir}/out --quiet",
            "csv" => "fit {case}",
            _ => panic!("{}: no `args:` directive", path.display()),
        }
        .split_whitespace()
        .map(String::from)
        .collect();
    }
    assert!(
        !c.expect.is_empty(),
        "{}: no `expect:` directive",
        path.display()
    );
    c
}

/// Sets up the case's directory, runs it, and returns a description of any failure.
fn run_case(c: &Case, dir: &Path) -> Result<(), String> {
    let ext = c.path.extension().unwrap().to_string_lossy().into_owned();
    let mut case_file = dir.join(format!("case.{ext}"));
    for (op, value) in &c.ops {
        let (a, b) = value
            .split_once("=>")
            .map_or((value.as_str(), ""), |(a, b)| (a.trim(), b.trim()));
        let mut words = a.split_whitespace();
        let target = dir.join(words.next().unwrap_or(""));
        match op.as_str() {
            "setup" => match a {
                "run" => copy_dir(valid_run(), &dir.join("run")),
                "bed" => write_valid_bed(&dir.join("bed.bin")),
                "bed-scene" => {
                    let base = std::fs::read_to_string(corpus().join("base.ron")).unwrap();
                    let scene = base.replace(
                        "bed_layers: 4.0)",
                        "bed_layers: 4.0, bed: File(\"bed.bin\"))",
                    );
                    std::fs::write(dir.join("scene.ron"), scene).unwrap();
                }
                other => panic!("unknown setup {other}"),
            },
            "write" => case_file = target,
            "truncate" => {
                let n: usize = words.next().unwrap().parse().unwrap();
                let bytes = std::fs::read(&target).unwrap();
                std::fs::write(&target, &bytes[..n.min(bytes.len())]).unwrap();
            }
            "flip" => {
                let at: usize = words.next().unwrap().parse().unwrap();
                let mut bytes = std::fs::read(&target).unwrap();
                // a file shorter than the case expects is the case's own error: say which
                assert!(
                    at < bytes.len(),
                    "{}: flip at byte {at}, but {} holds {} bytes",
                    c.path.display(),
                    target.display(),
                    bytes.len()
                );
                bytes[at] ^= 0x5a;
                std::fs::write(&target, &bytes).unwrap();
            }
            "replace" => {
                // `replace: FILE OLD => NEW`: OLD is the rest of the line after FILE
                let (file, old) = a.split_once(' ').unwrap();
                let p = dir.join(file);
                let text = std::fs::read_to_string(&p).unwrap();
                assert!(
                    text.contains(old.trim()),
                    "{}: {old} not in {file}",
                    c.path.display()
                );
                std::fs::write(&p, text.replacen(old.trim(), b, 1)).unwrap();
            }
            "copy" => {
                std::fs::copy(&target, dir.join(b)).unwrap();
            }
            "remove" => std::fs::remove_file(&target).unwrap(),
            other => panic!("unknown directive {other}"),
        }
    }
    if !c.body.is_empty() || c.ops.iter().any(|(o, _)| o == "write") {
        std::fs::write(&case_file, &c.body).unwrap();
    }
    let args: Vec<String> = c
        .args
        .iter()
        .map(|a| {
            a.replace("{case}", case_file.to_str().unwrap())
                .replace("{dir}", dir.to_str().unwrap())
        })
        .collect();
    let out = Command::new(env!("CARGO_BIN_EXE_saltus"))
        .args(&args)
        .output()
        .expect("run saltus");
    let code = out.status.code().unwrap_or(-1);
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    let show = || {
        format!(
            "saltus {}\nexit {code}\nstdout:\n{stdout}\nstderr:\n{stderr}",
            args.join(" ")
        )
    };
    if stderr.contains("panicked") || stdout.contains("panicked") {
        return Err(format!("panicked\n{}", show()));
    }
    if code != c.exit {
        return Err(format!("exit code {code}, expected {}\n{}", c.exit, show()));
    }
    if c.exit == 1 && !stderr.lines().any(|l| l.starts_with("error: ")) {
        return Err(format!(
            "an error must be a line starting with 'error: '\n{}",
            show()
        ));
    }
    for e in &c.expect {
        if !stderr.contains(e.as_str()) {
            return Err(format!("stderr lacks {e:?}\n{}", show()));
        }
    }
    Ok(())
}

/// Every case in every folder of the corpus (scenes, command lines, checkpoints, LAMMPS data,
/// fit inputs, campaign files); every folder holds cases.
#[test]
fn every_bad_input_gives_its_documented_error() {
    let mut cases = Vec::new();
    for group in std::fs::read_dir(corpus()).unwrap().flatten() {
        if !group.path().is_dir() {
            continue;
        }
        let before = cases.len();
        for f in std::fs::read_dir(group.path()).unwrap().flatten() {
            let p = f.path();
            if p.extension().is_some_and(|e| e != "md") {
                cases.push(p);
            }
        }
        assert!(
            cases.len() > before,
            "corpus folder {} holds no case",
            group.path().display()
        );
    }
    cases.sort();
    assert!(cases.len() >= 40, "only {} cases", cases.len());
    let root = scratch("cases");
    let mut failures = Vec::new();
    for (k, p) in cases.iter().enumerate() {
        let c = parse_case(p);
        let dir = root.join(format!("{k:03}"));
        std::fs::create_dir_all(&dir).unwrap();
        if let Err(e) = run_case(&c, &dir) {
            failures.push(format!(
                "--- {}\n{e}",
                p.strip_prefix(corpus()).unwrap().display()
            ));
        }
    }
    let _ = std::fs::remove_dir_all(&root);
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}
