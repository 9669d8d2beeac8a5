//! The crate's layout reads one way: each module uses only modules on its own floor or
//! below, geometry at the ground and the command line at the top.
//!
//! | floor | modules | what lives there |
//! |---|---|---|
//! | 0 | `geom`, `error`, `rng`, `cells`, `scan`, `point_map`, `segment` | geometry, errors and the plain data types |
//! | 1 | `io`, `output`, `synth`, `grid`, `segment_index` | logs in and files out, the simulator, the occupancy grid, segment look-ups |
//! | 2 | `extract`, `scan_lines`, `merge` | line extraction, per scan and global, and merging |
//! | 3 | `report`, `render`, `export`, `register` | figures, pictures and exports of a map; registration (built on the per-scan extractors) |
//! | 4 | `config`, `pipeline`, `eval`, `tiles` | the whole run: its configuration, the pipeline, truth-based evaluation, a map built in tiles |
//! | 5 | `compare`, `cluster` | the comparison of methods; a batch split into the tasks of a job array |
//! | 6 | `cli`, `main`, `lib` | the command line and the crate root |
//!
//! The test reads every `src/**/*.rs`, takes a file's module from its first path
//! component (`src/extract/em.rs` is `extract`), strips `//` comments (doc links are not
//! dependencies), collects every `crate::<module>` path and `use crate::{a, b}` group,
//! and fails when a module reaches a higher floor, or when a module is missing from the
//! table (a new module must be given a floor). A name that is not a module (a re-export
//! of the crate root, `crate::Method`) fails too: code inside the crate names the module.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The floor of each top-level module of `src/`.
const FLOORS: &[(&str, u32)] = &[
    ("geom", 0),
    ("error", 0),
    ("rng", 0),
    ("cells", 0),
    ("progress", 0),
    ("scan", 0),
    ("point_map", 0),
    ("segment", 0),
    ("io", 1),
    ("output", 1),
    ("synth", 1),
    ("grid", 1),
    ("segment_index", 1),
    ("extract", 2),
    ("scan_lines", 2),
    ("merge", 2),
    ("report", 3),
    ("render", 3),
    ("export", 3),
    ("register", 3),
    ("config", 4),
    ("pipeline", 4),
    ("eval", 4),
    ("tiles", 4),
    ("compare", 5),
    ("cluster", 5),
    ("cli", 6),
    ("main", 6),
    ("lib", 6),
];

/// Known upward references, `(module, module it uses)`: none. An entry names a
/// reference being removed on another branch; the test fails once it is unused.
const ALLOWED: &[(&str, &str)] = &[];

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// The top-level module a file under `src/` belongs to.
fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The modules named by `crate::` paths in `code` (comments already stripped).
fn crate_refs(code: &str) -> BTreeSet<String> {
    let mut refs = BTreeSet::new();
    let mut rest = code;
    while let Some(k) = rest.find("crate::") {
        // Not the tail of a longer name (`my_crate::x`) nor a macro's `$crate::`.
        let before = rest[..k].chars().next_back();
        rest = &rest[k + "crate::".len()..];
        if before.is_some_and(|c| is_ident(c) || c == '$') {
            continue;
        }
        if let Some(group) = rest.strip_prefix('{') {
            // `crate::{a::b, c, d::{e, f}}`: the first name of each top-level item.
            let mut depth = 0;
            let mut item_start = true;
            for (i, c) in group.char_indices() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => item_start = true,
                    c if item_start && is_ident(c) => {
                        let name: String =
                            group[i..].chars().take_while(|&c| is_ident(c)).collect();
                        refs.insert(name);
                        item_start = false;
                    }
                    _ => {}
                }
            }
        } else {
            let name: String = rest.chars().take_while(|&c| is_ident(c)).collect();
            if !name.is_empty() {
                refs.insert(name);
            }
        }
    }
    refs
}

fn strip_comments(text: &str) -> String {
    text.lines()
        .map(|l| l.find("//").map_or(l, |k| &l[..k]))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Module -> modules it references, over all of `src/`.
fn dependencies() -> BTreeMap<String, BTreeSet<String>> {
    let src = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    let mut deps: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for f in files {
        let m = module_of(&src, &f);
        let code = strip_comments(&std::fs::read_to_string(&f).unwrap());
        let refs: Vec<String> = crate_refs(&code).into_iter().filter(|r| *r != m).collect();
        deps.entry(m).or_default().extend(refs);
    }
    deps
}

#[test]
fn crate_refs_finds_paths_and_groups() {
    let code = "use crate::geom::Point2;\nuse crate::{error::Result, io, segment::{Segment, x}};\n\
                let g = crate::grid::build(); my_crate::nope::f(); $crate::macro_path";
    let got: Vec<String> = crate_refs(code).into_iter().collect();
    assert_eq!(got, ["error", "geom", "grid", "io", "segment"]);
    assert_eq!(
        strip_comments("a // crate::cli\n/// [`crate::cli`]\nb"),
        "a \n\nb"
    );
}

#[test]
fn modules_use_only_their_floor_and_below() {
    let floor: BTreeMap<&str, u32> = FLOORS.iter().copied().collect();
    let deps = dependencies();
    let mut problems = Vec::new();
    let mut allowed_seen = BTreeSet::new();
    for (m, refs) in &deps {
        let Some(&fm) = floor.get(m.as_str()) else {
            problems.push(format!("module `{m}` has no floor in tests/layout.rs"));
            continue;
        };
        for r in refs {
            let Some(&fr) = floor.get(r.as_str()) else {
                problems.push(format!("`{m}` uses `crate::{r}`, which has no floor"));
                continue;
            };
            if fr > fm {
                if ALLOWED.contains(&(m.as_str(), r.as_str())) {
                    allowed_seen.insert((m.as_str(), r.as_str()));
                } else {
                    problems.push(format!(
                        "`{m}` (floor {fm}) uses `crate::{r}` (floor {fr}): move the shared \
                         code down, or the module up"
                    ));
                }
            }
        }
    }
    // An allowance that is no longer needed is removed from the list.
    for a in ALLOWED {
        if !allowed_seen.contains(a) {
            problems.push(format!(
                "allow-list entry {a:?} is no longer used: remove it"
            ));
        }
    }
    for (m, _) in FLOORS {
        if !deps.contains_key(*m) {
            problems.push(format!(
                "floor table names `{m}`, which has no file in src/"
            ));
        }
    }
    assert!(problems.is_empty(), "layout:\n{}", problems.join("\n"));
}

/// Lines of `text` before its `#[cfg(test)]` module, and its functions longer than
/// `max_fn` lines (a function runs from its `fn` line to the `}` at its indentation).
fn code_size(text: &str, max_fn: usize) -> (usize, Vec<String>) {
    let code: Vec<&str> = text
        .lines()
        .take_while(|l| !l.starts_with("#[cfg(test)]"))
        .collect();
    let mut long = Vec::new();
    for (i, line) in code.iter().enumerate() {
        let body = line.trim_start();
        let indent = line.len() - body.len();
        let is_fn = ["fn ", "pub fn ", "pub(super) fn ", "pub(crate) fn "]
            .iter()
            .any(|p| body.starts_with(p));
        // A declaration without a body (a trait's) ends on its own line.
        if !is_fn || body.ends_with(';') {
            continue;
        }
        let end = code[i..]
            .iter()
            .position(|l| {
                l.len() > indent && l[..indent].trim().is_empty() && l[indent..].starts_with('}')
            })
            .map_or(code.len() - i, |k| k + 1);
        if end > max_fn {
            long.push(format!(
                "{} ({end} lines)",
                body.split('(').next().unwrap_or(body)
            ));
        }
    }
    (code.len(), long)
}

/// The command line stays in rooms one can hold in the head (issue 35): no file of
/// `src/cli/` over 700 lines of non-test code, no function there over 100 lines.
#[test]
fn cli_files_and_functions_stay_small() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src/cli");
    let mut files = Vec::new();
    rust_files(&dir, &mut files);
    assert!(files.len() > 10, "src/cli/ holds one file per command");
    let mut problems = Vec::new();
    for f in files {
        let (lines, long) = code_size(&std::fs::read_to_string(&f).unwrap(), 100);
        if lines > 700 {
            problems.push(format!("{}: {lines} lines of non-test code", f.display()));
        }
        for l in long {
            problems.push(format!("{}: {l}", f.display()));
        }
    }
    assert!(problems.is_empty(), "{}", problems.join("\n"));
    // The measure itself: a 101-line function is found, a 100-line one is not.
    let body = |n: usize| format!("fn f() {{\n{}}}\n", "    x;\n".repeat(n - 2));
    assert_eq!(code_size(&body(101), 100).1.len(), 1);
    assert!(code_size(&body(100), 100).1.is_empty());
}
