//! Every RON snippet in README.md, in `docs/` and in the doc comments of `src/` and
//! `systems/` parses as what it shows, so documentation cannot drift from the format.
//!
//! A snippet is a fenced block tagged `ron` (in Rust files, inside `//!` or `///` comments).
//! A block that starts with `Scene(` is a whole scene (parsed and validated), `LightFile(` a
//! light file; any other block is a list of `key: value` entries (one per line, a value may
//! span lines), each value parsed as the type its key names.

use dibl_ecs::scene::{parse_ron, CameraConfig, EnvironmentConfig, GeometryConfig, SceneFile, ScheduleConfig};
use dibl_ecs::systems::clustering::ClustererConfig;
use dibl_ecs::systems::lights::LightFile;
use dibl_ecs::systems::sampling::SamplerConfig;
use dibl_ecs::systems::shading::ShadingConfig;
use std::path::{Path, PathBuf};

fn files(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for e in entries.flatten() {
        let p = e.path();
        if p.is_dir() {
            files(&p, ext, out);
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
}

/// The `ron` blocks of a file: `(first line number, text)`.
fn blocks(path: &Path) -> Vec<(usize, String)> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let rust = path.extension().is_some_and(|x| x == "rs");
    let mut out = Vec::new();
    let mut current: Option<(usize, String)> = None;
    for (k, line) in text.lines().enumerate() {
        let body = if rust {
            match line.trim_start().strip_prefix("//!").or_else(|| line.trim_start().strip_prefix("///")) {
                Some(b) => b.strip_prefix(' ').unwrap_or(b),
                None => continue,
            }
        } else {
            line
        };
        match &mut current {
            None if body.trim_start() == "```ron" => current = Some((k + 2, String::new())),
            Some(_) if body.trim_start().starts_with("```") => out.extend(current.take()),
            Some((_, s)) => {
                s.push_str(body);
                s.push('\n');
            }
            None => {}
        }
    }
    out
}

/// Strip a `//` comment that is not inside a string.
fn strip_comment(line: &str) -> &str {
    let mut in_str = false;
    let b = line.as_bytes();
    for i in 0..b.len() {
        match b[i] {
            b'"' => in_str = !in_str,
            b'/' if !in_str && b.get(i + 1) == Some(&b'/') => return &line[..i],
            _ => {}
        }
    }
    line
}

/// Check one `key: value` entry.
fn check_entry(key: &str, value: &str) -> Result<(), String> {
    let v = value.trim().trim_end_matches(',');
    let parse = |e: ron::error::SpannedError| format!("`{key}: {v}`: {e}");
    let check = |r: Result<(), (String, String)>| r.map_err(|(field, m)| format!("`{key}: {v}`: {field}: {m}"));
    match key {
        "sampler" => check(parse_ron::<SamplerConfig>(v).map_err(parse)?.validate("sampler", 1)),
        "clusterer" => check(parse_ron::<ClustererConfig>(v).map_err(parse)?.validate("clusterer")),
        "shading" => check(parse_ron::<ShadingConfig>(v).map_err(parse)?.validate("shading")),
        "environment" => parse_ron::<EnvironmentConfig>(v).map(drop).map_err(parse),
        "geometry" => parse_ron::<Vec<GeometryConfig>>(v).map(drop).map_err(parse),
        "camera" => parse_ron::<CameraConfig>(v).map(drop).map_err(parse),
        "schedule" => parse_ron::<ScheduleConfig>(v).map(drop).map_err(parse),
        other => Err(format!("no rule for a snippet entry `{other}:`")),
    }
}

/// Check one block.
fn check_block(text: &str) -> Result<(), String> {
    let t = text.trim_start();
    if t.starts_with("Scene(") {
        let f: SceneFile = parse_ron(text).map_err(|e| e.to_string())?;
        return dibl_ecs::scene::validate::validate(&f).map_err(|(field, m)| format!("{field}: {m}"));
    }
    if t.starts_with("LightFile(") {
        // As `load_lights` reads it: plain RON.
        return ron::Options::default().from_str::<LightFile>(text).map(drop).map_err(|e| e.to_string());
    }
    // `key: value` entries; a value continues while its brackets are open.
    let mut entry = String::new();
    let mut depth = 0i32;
    for line in text.lines() {
        let line = strip_comment(line);
        if line.trim().is_empty() && depth == 0 {
            continue;
        }
        entry.push_str(line);
        entry.push(' ');
        depth += line.matches(['(', '[']).count() as i32 - line.matches([')', ']']).count() as i32;
        if depth == 0 {
            let (key, value) = entry.split_once(':').ok_or_else(|| format!("not a `key: value` entry: `{}`", entry.trim()))?;
            check_entry(key.trim(), value)?;
            entry.clear();
        }
    }
    if entry.trim().is_empty() {
        Ok(())
    } else {
        Err(format!("unbalanced entry `{}`", entry.trim()))
    }
}

#[test]
fn every_ron_snippet_in_the_docs_parses() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut paths = vec![root.join("README.md")];
    files(&root.join("docs"), "md", &mut paths);
    files(&root.join("src"), "rs", &mut paths);
    files(&root.join("systems"), "rs", &mut paths);
    let mut checked = 0;
    let mut failures = Vec::new();
    for p in &paths {
        for (line, text) in blocks(p) {
            checked += 1;
            if let Err(e) = check_block(&text) {
                failures.push(format!("{}:{line}: {e}", p.strip_prefix(root).unwrap_or(p).display()));
            }
        }
    }
    assert!(failures.is_empty(), "snippets that do not parse:\n{}", failures.join("\n"));
    eprintln!("{checked} RON snippets checked");
    assert!(checked >= 10, "only {checked} snippets found: is the extraction broken?");
}

#[test]
fn a_broken_snippet_is_caught() {
    // The checker itself must fail on a misspelt field or variant.
    assert!(check_block("sampler: Importance(samples: 64, xii: Halton),\n").is_err());
    assert!(check_block("clusterer: KMean(k: 4),\n").is_err());
    assert!(check_block("unknown: 3,\n").is_err());
    assert!(check_block("clusterer: FrameKMeans(k: 0),\n").is_err(), "values are validated too");
    assert!(check_block("shading: Tiles(tile_size: 16),   // a comment (with parentheses)\n").is_ok());
}
