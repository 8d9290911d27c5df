//! Properties of scene parsing on mutated valid scenes (the default scene and every file in
//! `scenes/`): fields deleted, duplicated, given random values of every type, enum variants
//! swapped. `Scene::parse` must return a scene or a clean error, never panic; a scene that
//! parses must build and run briefly (in a clamped small domain, under a wall-clock limit)
//! or return an error, never panic or abort.

use std::path::Path;
use std::time::Instant;

use proptest::prelude::*;
use saltus_coupling::{BuildOptions, Built, DEFAULT_SCENE, Scene, build_resumable};

/// The valid scenes the mutations start from.
fn seeds() -> Vec<String> {
    let mut out = vec![DEFAULT_SCENE.to_string()];
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../scenes");
    let mut files: Vec<_> = std::fs::read_dir(&root)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "ron"))
        .collect();
    files.sort();
    for f in files {
        out.push(std::fs::read_to_string(f).unwrap());
    }
    assert!(out.len() >= 5, "{} seed scenes", out.len());
    for s in &out {
        Scene::parse(s).expect("seed scenes are valid");
    }
    out
}

/// A `name: value` field: byte offsets of the name, and of the value's start and end.
#[derive(Debug, Clone, Copy)]
struct Field {
    key: usize,
    value: usize,
    end: usize,
}

/// Every `name: value` field of a RON text (outside comments and strings).
fn fields(t: &str) -> Vec<Field> {
    let b = t.as_bytes();
    let skip = |mut i: usize| -> usize {
        // skips a comment or string starting at i; returns the index after it
        if b[i] == b'/' && b.get(i + 1) == Some(&b'/') {
            while i < b.len() && b[i] != b'\n' {
                i += 1;
            }
        } else if b[i] == b'"' {
            i += 1;
            while i < b.len() && b[i] != b'"' {
                i += if b[i] == b'\\' { 2 } else { 1 };
            }
            i += 1;
        }
        i
    };
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'"' || (b[i] == b'/' && b.get(i + 1) == Some(&b'/')) {
            i = skip(i);
            continue;
        }
        if b[i].is_ascii_alphabetic() || b[i] == b'_' {
            let key = i;
            while i < b.len() && (b[i].is_ascii_alphanumeric() || b[i] == b'_') {
                i += 1;
            }
            let mut k = i;
            while k < b.len() && b[k] == b' ' {
                k += 1;
            }
            if b.get(k) == Some(&b':') {
                let mut v = k + 1;
                while v < b.len() && b[v].is_ascii_whitespace() {
                    v += 1;
                }
                // the value ends at a comma or an unmatched closing bracket at its depth
                let mut depth = 0i32;
                let mut e = v;
                while e < b.len() {
                    match b[e] {
                        b'"' => {
                            e = skip(e);
                            continue;
                        }
                        b'/' if b.get(e + 1) == Some(&b'/') => {
                            e = skip(e);
                            continue;
                        }
                        b'(' | b'[' | b'{' => depth += 1,
                        b')' | b']' | b'}' if depth == 0 => break,
                        b')' | b']' | b'}' => depth -= 1,
                        b',' if depth == 0 => break,
                        _ => {}
                    }
                    e += 1;
                }
                let mut end = e;
                while end > v && b[end - 1].is_ascii_whitespace() {
                    end -= 1;
                }
                out.push(Field { key, value: v, end });
            }
            continue;
        }
        i += 1;
    }
    out
}

/// Enum variant names of the scene format (swapped for one another).
const VARIANTS: [&str; 17] = [
    "Dimensionless",
    "Planet",
    "Dimensional",
    "Spherical",
    "StokesOnly",
    "RarefiedKnudsen",
    "MixingLengthDamped",
    "Prandtl",
    "TwoWay",
    "OneWay",
    "Conservative",
    "DuranS1",
    "Linear",
    "HertzMindlin",
    "ViscousCoulomb",
    "Spring",
    "Prepare",
];

fn value() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("0".to_string()),
        Just("-1".to_string()),
        Just("1e308".to_string()),
        Just("-1e308".to_string()),
        Just("1e-308".to_string()),
        Just("NaN".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("1.5".to_string()),
        Just("18446744073709551615".to_string()),
        Just("18446744073709551616".to_string()),
        Just("\"text\"".to_string()),
        Just("\"\"".to_string()),
        Just("true".to_string()),
        Just("None".to_string()),
        Just("Some(1.0)".to_string()),
        Just("Some(-1.0)".to_string()),
        Just("(a: 1)".to_string()),
        Just("()".to_string()),
        Just("[1, 2]".to_string()),
        Just("File(\"x.bin\")".to_string()),
        Just("earth".to_string()),
        any::<f64>().prop_map(|x| format!("{x:?}")),
        (-1e3f64..1e3).prop_map(|x| format!("{x:?}")),
        (0.0f64..2.0).prop_map(|x| format!("{x:?}")),
        any::<i64>().prop_map(|x| x.to_string()),
        "[a-z_]{1,8}".prop_map(|s| s),
        proptest::sample::select(VARIANTS.to_vec()).prop_map(String::from),
    ]
}

#[derive(Debug, Clone)]
enum Mutation {
    Delete(usize),
    Duplicate(usize),
    Replace(usize, String),
    SwapVariant(usize, usize),
    /// Multiplies a numeric value by a factor (milder: keeps most scenes valid).
    Scale(usize, f64),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        1 => any::<usize>().prop_map(Mutation::Delete),
        1 => any::<usize>().prop_map(Mutation::Duplicate),
        3 => (any::<usize>(), value()).prop_map(|(k, v)| Mutation::Replace(k, v)),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(k, v)| Mutation::SwapVariant(k, v)),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let fs = fields(text);
    let pick = |k: usize| fs[k % fs.len()];
    match m {
        Mutation::Delete(k) => {
            let f = pick(*k);
            let mut end = f.end;
            let rest = &text[end..];
            if let Some(stripped) = rest.strip_prefix(',') {
                end = text.len() - stripped.len();
            }
            format!("{}{}", &text[..f.key], &text[end..])
        }
        Mutation::Duplicate(k) => {
            let f = pick(*k);
            format!(
                "{}{}, {}",
                &text[..f.key],
                &text[f.key..f.end],
                &text[f.key..]
            )
        }
        Mutation::Replace(k, v) => {
            let f = pick(*k);
            format!("{}{v}{}", &text[..f.value], &text[f.end..])
        }
        Mutation::Scale(k, factor) => {
            let numeric: Vec<Field> = fs
                .iter()
                .copied()
                .filter(|f| text[f.value..f.end].parse::<f64>().is_ok())
                .collect();
            let f = numeric[k % numeric.len()];
            let x: f64 = text[f.value..f.end].parse().unwrap();
            let is_int = !text[f.value..f.end].contains(['.', 'e']);
            let v = if is_int {
                format!("{}", (x * factor).round().max(0.0) as u64)
            } else {
                format!("{:?}", x * factor)
            };
            format!("{}{v}{}", &text[..f.value], &text[f.end..])
        }
        Mutation::SwapVariant(k, v) => {
            let found: Vec<(usize, &str)> = VARIANTS
                .iter()
                .flat_map(|name| {
                    text.match_indices(name)
                        .filter(|(i, _)| {
                            let before = text[..*i].chars().next_back();
                            let after = text[i + name.len()..].chars().next();
                            !before.is_some_and(|c| c.is_alphanumeric() || c == '_')
                                && !after.is_some_and(|c| c.is_alphanumeric() || c == '_')
                        })
                        .collect::<Vec<_>>()
                })
                .collect();
            if found.is_empty() {
                return text.to_string();
            }
            let (at, name) = found[k % found.len()];
            let to = VARIANTS[v % VARIANTS.len()];
            format!("{}{to}{}", &text[..at], &text[at + name.len()..])
        }
    }
}

/// One mild mutation: a numeric value scaled by 0.3–3, a field deleted, or a variant
/// swapped (many of these scenes stay valid, so they reach the build and the run).
fn mild() -> impl Strategy<Value = Mutation> {
    prop_oneof![
        3 => (any::<usize>(), 0.3f64..3.0).prop_map(|(k, f)| Mutation::Scale(k, f)),
        1 => any::<usize>().prop_map(Mutation::Delete),
        1 => (any::<usize>(), any::<usize>()).prop_map(|(k, v)| Mutation::SwapVariant(k, v)),
    ]
}

fn mutated() -> impl Strategy<Value = String> {
    mutated_by(proptest::collection::vec(mutation(), 1..4).boxed())
}

fn mutated_by(ms: BoxedStrategy<Vec<Mutation>>) -> impl Strategy<Value = String> {
    let seeds = seeds();
    (0..seeds.len(), ms).prop_map(move |(s, ms)| {
        let mut t = seeds[s].clone();
        for m in &ms {
            t = apply(&t, m);
        }
        t
    })
}

/// A parsed scene made small and short for a quick run: length ≤ 20 d, ≤ 2 layers,
/// height ≤ 40 d, no spin-up, 0.05 of averaging, a 3 s wall-clock limit, fluid cells
/// ≥ 0.02 d, no snapshots or plots.
fn clamped(mut s: Scene) -> Scene {
    s.domain.length = s.domain.length.min(20.0);
    s.domain.bed_layers = s.domain.bed_layers.min(2.0);
    s.domain.height = s.domain.height.min(40.0);
    if let Some(f) = s.flow.as_mut() {
        f.grid.dz = f.grid.dz.max(0.02);
    }
    s.time.spin_up = 0.0;
    s.time.duration = s.time.duration.min(0.05);
    s.time.max_wall_seconds = Some(3.0);
    s.outputs.snapshots_every = None;
    s.outputs.plots = false;
    s
}

/// Every field name of the seed scenes (`length`, `stiffness`, ...), at least 3 characters
/// (so that a match is not an accident of the message's prose).
fn field_names() -> Vec<String> {
    let mut names: Vec<String> = seeds()
        .iter()
        .flat_map(|t| {
            fields(t)
                .into_iter()
                .map(|f| {
                    t[f.key..f.value]
                        .trim_end_matches([':', ' '])
                        .trim()
                        .to_string()
                })
                .collect::<Vec<_>>()
        })
        .filter(|n| n.len() >= 3)
        .collect();
    names.sort();
    names.dedup();
    names
}

/// Whether `msg` holds a `line:column` position (digits, ':', digits).
fn has_position(msg: &str) -> bool {
    let b = msg.as_bytes();
    (1..b.len().saturating_sub(1))
        .any(|i| b[i] == b':' && b[i - 1].is_ascii_digit() && b[i + 1].is_ascii_digit())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Parsing never panics; errors name something (a field, a position or a value).
    #[test]
    fn mutated_scenes_parse_or_fail_cleanly(text in mutated()) {
        match Scene::parse(&text) {
            Ok(s) => {
                // what parses also writes back and parses to the same scene
                prop_assert_eq!(Scene::parse(&s.to_ron()).unwrap(), s);
            }
            Err(e) => {
                let msg = e.to_string();
                // an error says where: a line:column position in the text (syntax), or the
                // name of a scene field (values, missing or unknown fields)
                let names = field_names();
                prop_assert!(
                    has_position(&msg) || names.iter().any(|n| msg.contains(n.as_str())),
                    "error names neither a position nor a field: {}", msg
                );
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// A mutated scene that parses builds and runs briefly, or stops with an error: never
    /// a panic, never an abort.
    #[test]
    fn mutated_scenes_that_parse_run_or_fail_cleanly(
        text in mutated_by(proptest::collection::vec(mild(), 1..3).boxed())
    ) {
        let Ok(scene) = Scene::parse(&text) else {
            return Ok(());
        };
        let scene = clamped(scene);
        if scene.validate().is_err() {
            return Ok(());
        }
        let opts = BuildOptions {
            base: Path::new("."),
            threads: Some(1),
            started: Instant::now(),
            bed_checkpoint: None,
        };
        match build_resumable(scene, opts, &mut ()) {
            Ok(Built::Ready(mut sim)) => {
                let _stop = sim.run(&mut ());
                let _report = sim.report();
            }
            Ok(Built::Stopped { .. }) | Err(_) => {}
        }
    }
}

/// The field scanner sees the fields of the default scene (the mutations need them).
#[test]
fn the_scanner_finds_nested_fields() {
    let known = field_names();
    for want in [
        "length",
        "stiffness",
        "restitution",
        "bed_layers",
        "fluid_every",
    ] {
        assert!(known.iter().any(|n| n == want), "{want} not in {known:?}");
    }
    assert!(has_position("1:23: Expected comma") && !has_position("a: b"));
    let fs = fields(DEFAULT_SCENE);
    let names: Vec<&str> = fs
        .iter()
        .map(|f| {
            let t = &DEFAULT_SCENE[f.key..];
            &t[..t.find(':').unwrap()]
        })
        .collect();
    for want in [
        "version",
        "seed",
        "dz",
        "stretch",
        "bed_layers",
        "plots",
        "damping_ratio",
    ] {
        assert!(names.contains(&want), "{want} not in {names:?}");
    }
    // deleting a required field gives the RON error, naming the field
    let k = names.iter().position(|n| *n == "bed_layers").unwrap();
    let err = Scene::parse(&apply(DEFAULT_SCENE, &Mutation::Delete(k))).unwrap_err();
    assert!(err.to_string().contains("bed_layers"), "{err}");
}
