//! RON parse errors that name the scene field being parsed: the error position is mapped to
//! the path of field names enclosing it (`flow.grid.dz`), and fields of a known type get a
//! hint of what they take (`seed: 1.5` → "seed must be a non-negative integer").

/// The field path (`flow.grid.dz`) at 1-based `line`:`col` (in characters, as RON counts)
/// of `text`: the names of the `name: value` fields whose values enclose that position.
/// `None` outside any field.
pub(crate) fn field_at(text: &str, line: usize, col: usize) -> Option<String> {
    // byte offset of (line, col)
    let mut offset = text.len();
    let mut l = 1;
    let mut c = 1;
    for (i, ch) in text.char_indices() {
        if l == line && c == col {
            offset = i;
            break;
        }
        if ch == '\n' {
            if l == line {
                offset = i;
                break;
            }
            l += 1;
            c = 1;
        } else {
            c += 1;
        }
    }
    let src = &text[..offset];
    // one entry per open bracket: the last field name seen at that level
    let mut levels: Vec<Option<String>> = vec![None];
    let bytes = src.as_bytes();
    let mut i = 0;
    while i < bytes.len() {
        let b = bytes[i];
        match b {
            b'/' if bytes.get(i + 1) == Some(&b'/') => {
                while i < bytes.len() && bytes[i] != b'\n' {
                    i += 1;
                }
            }
            b'/' if bytes.get(i + 1) == Some(&b'*') => {
                i += 2;
                while i + 1 < bytes.len() && !(bytes[i] == b'*' && bytes[i + 1] == b'/') {
                    i += 1;
                }
                i += 2;
                continue;
            }
            b'"' => {
                i += 1;
                while i < bytes.len() && bytes[i] != b'"' {
                    if bytes[i] == b'\\' {
                        i += 1;
                    }
                    i += 1;
                }
            }
            b'(' | b'[' | b'{' => levels.push(None),
            b')' | b']' | b'}' if levels.len() > 1 => {
                levels.pop();
            }
            b if b.is_ascii_alphabetic() || b == b'_' => {
                let start = i;
                while i < bytes.len() && (bytes[i].is_ascii_alphanumeric() || bytes[i] == b'_') {
                    i += 1;
                }
                let ident = &src[start..i];
                let mut k = i;
                while k < bytes.len() && bytes[k].is_ascii_whitespace() {
                    k += 1;
                }
                let is_key = bytes.get(k) == Some(&b':') && bytes.get(k + 1) != Some(&b':');
                if is_key && let Some(level) = levels.last_mut() {
                    *level = Some(ident.to_string());
                }
                continue;
            }
            _ => {}
        }
        i += 1;
    }
    let path: Vec<&str> = levels.iter().flatten().map(String::as_str).collect();
    (!path.is_empty()).then(|| path.join("."))
}

/// What a field of a fixed type takes, for fields whose RON errors are otherwise cryptic
/// (`seed: 1.5` reads `1` and then reports "Expected comma").
fn type_hint(path: &str) -> Option<&'static str> {
    let last = path.rsplit('.').next().unwrap_or(path);
    match last {
        "seed" => Some("seed must be a non-negative integer (0 to 2^64 - 1), e.g. seed: 1"),
        "version" => Some("version must be the integer 1"),
        "fluid_every" => Some("fluid_every must be an integer >= 1 (DEM steps per fluid update)"),
        "name" => Some("name must be a string in double quotes"),
        "plots" => Some("plots must be true or false"),
        "dt"
        | "target_error"
        | "max_wall_seconds"
        | "snapshots_every"
        | "checkpoint_every_time"
        | "knudsen"
        | "ustar"
        | "theta" => Some("this optional field takes a number or None"),
        _ => None,
    }
}

/// The message of a RON error in a scene: position, field path, RON's message and a hint.
pub(crate) fn describe(text: &str, e: &ron::error::SpannedError) -> String {
    let pos = e.span.start;
    match field_at(text, pos.line, pos.col) {
        Some(path) => {
            // a hint of the field's type helps with values, not with misplaced fields
            let about_fields = matches!(
                e.code,
                ron::Error::DuplicateStructField { .. }
                    | ron::Error::MissingStructField { .. }
                    | ron::Error::NoSuchStructField { .. }
            );
            let hint = type_hint(&path)
                .filter(|_| !about_fields)
                .map_or(String::new(), |h| format!(" ({h})"));
            format!("{pos}: in field {path}: {}{hint}", e.code)
        }
        None => format!("{pos}: {}", e.code),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paths_of_nested_fields() {
        let t = "// c: x\nScene(\n  seed: 1.5,\n  flow: (drag: Spherical(re_c: \"a\"), grid: (dz: x)),\n)";
        assert_eq!(field_at(t, 3, 10).as_deref(), Some("seed"));
        let col = t.lines().nth(3).unwrap().find("\"a").unwrap() + 1;
        assert_eq!(field_at(t, 4, col).as_deref(), Some("flow.drag.re_c"));
        let col = t.lines().nth(3).unwrap().find("x)").unwrap() + 1;
        assert_eq!(field_at(t, 4, col).as_deref(), Some("flow.grid.dz"));
        assert_eq!(field_at(t, 1, 3), None);
    }
}
