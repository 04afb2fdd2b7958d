//! Architecture checks: modules depend only downward in the layer order, and
//! every equation label cited in the code is defined in docs/theory.md.

use std::path::Path;

/// Layer rank of each top-level module: a module may use only lower ranks.
/// `pnm` and `particles` share a rank, so neither can use the other; they
/// meet only in `coupling`, above both and below the application layer.
const RANKS: [(&str, u32); 25] = [
    ("error", 0),
    // Not modules: `crate::Error` / `crate::Result` re-exported by lib.rs.
    ("Error", 0),
    ("Result", 0),
    ("tensor", 1),
    ("cputime", 1),
    ("textio", 1),
    ("parallel", 1),
    ("rng", 0),
    ("fvca", 2),
    ("mesh", 2),
    ("delaunay", 2),
    ("sparse", 2),
    ("pnm", 3),
    ("particles", 3),
    ("quadrature", 3),
    ("discretization", 4),
    ("problem", 4),
    ("assembly", 5),
    ("solve", 6),
    ("postprocess", 6),
    ("cases", 7),
    ("vtu", 7),
    ("coupling", 8),
    ("app", 9),
    ("lib", 10),
];

fn rank_of(m: &str) -> u32 {
    RANKS
        .iter()
        .find(|(n, _)| *n == m)
        .unwrap_or_else(|| panic!("module {m} has no layer rank in tests/layering.rs"))
        .1
}

/// The code of a source file without its comments (line comments and doc
/// comments; paths in prose are not dependencies), lines kept in place.
fn code_of(text: &str) -> Vec<String> {
    text.lines()
        .map(|l| match l.find("//") {
            Some(k) => l[..k].to_string(),
            None => l.to_string(),
        })
        .collect()
}

/// The top-level modules named by every `crate::` path in `code` (grouped
/// imports `crate::{a, b::c}` included, over several lines), with the line
/// (0-based) where each path starts.
fn crate_paths(code: &[String]) -> Vec<(usize, String)> {
    let ident = |s: &str| -> String {
        s.chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_')
            .collect()
    };
    let mut out = Vec::new();
    for (i, line) in code.iter().enumerate() {
        let mut rest = line.as_str();
        while let Some(k) = rest.find("crate::") {
            let before = rest[..k].chars().last();
            rest = &rest[k + "crate::".len()..];
            if before.is_some_and(|c| c.is_alphanumeric() || c == '_') {
                continue; // e.g. `seepage_crate::`
            }
            if let Some(group) = rest.strip_prefix('{') {
                // Top-level names of the group, up to its closing brace.
                let mut text = group.to_string();
                let mut j = i + 1;
                while !balanced(&text) && j < code.len() {
                    text.push_str(&code[j]);
                    j += 1;
                }
                let mut depth = 0;
                let mut start = true;
                for (p, c) in text.char_indices() {
                    match c {
                        '{' => depth += 1,
                        '}' if depth == 0 => break,
                        '}' => depth -= 1,
                        ',' if depth == 0 => start = true,
                        c if start && depth == 0 && !c.is_whitespace() => {
                            out.push((i, ident(&text[p..])));
                            start = false;
                        }
                        _ => {}
                    }
                }
            } else {
                out.push((i, ident(rest)));
            }
        }
    }
    out
}

/// Whether the group text has reached its closing brace.
fn balanced(text: &str) -> bool {
    let mut depth = 0i32;
    for c in text.chars() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => return true,
            '}' => depth -= 1,
            _ => {}
        }
    }
    false
}

fn sources(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            sources(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn module_of(src: &Path, file: &Path) -> String {
    let rel = file.strip_prefix(src).unwrap();
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy()
        .to_string();
    first.trim_end_matches(".rs").to_string()
}

#[test]
fn layers_depend_only_downward() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut violations = Vec::new();
    let mut paths = 0;
    for f in &files {
        let m = module_of(&src, f);
        if m == "main" {
            continue; // the CLI sits above everything
        }
        let rank = rank_of(&m);
        let code = code_of(&std::fs::read_to_string(f).unwrap());
        for (i, dep) in crate_paths(&code) {
            paths += 1;
            if dep == m || dep == "self" {
                continue;
            }
            let dr = rank_of(&dep);
            if dr >= rank {
                violations.push(format!(
                    "{}:{}: {m} (rank {rank}) uses {dep} (rank {dr})",
                    f.display(),
                    i + 1
                ));
            }
        }
    }
    assert!(paths > 150, "only {paths} crate:: paths found");
    assert!(
        violations.is_empty(),
        "upward dependencies:\n{}",
        violations.join("\n")
    );
}

#[test]
fn pnm_and_particles_meet_only_in_coupling() {
    assert_eq!(rank_of("pnm"), rank_of("particles"));
    assert!(rank_of("coupling") > rank_of("pnm"));
    assert!(rank_of("coupling") > rank_of("solve"));
    assert!(rank_of("coupling") < rank_of("app"));
}

#[test]
fn the_path_scanner_sees_grouped_and_inline_paths() {
    let code: Vec<String> = [
        "use crate::{error::Error, mesh::{Mesh, NO_CELL},",
        "    solve};",
        "    let x = crate::pnm::build(); // crate::vtu in a comment",
        "fn f() -> crate::Result<()> { seepage_crate::x() }",
    ]
    .iter()
    .map(|l| l.to_string())
    .collect();
    let code: Vec<String> = code_of(&code.join("\n"));
    let found: Vec<String> = crate_paths(&code).into_iter().map(|p| p.1).collect();
    assert_eq!(found, ["error", "mesh", "solve", "pnm", "Result"]);
}

/// Labels are cited as `[E2]`, in doc comments as `\[E2]` (the backslash
/// keeps rustdoc from reading a link; an escaped `\]` is read as `]`).
#[test]
fn cited_equation_labels_exist_in_theory() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let theory = std::fs::read_to_string(root.join("docs/theory.md")).unwrap();
    let mut files = Vec::new();
    sources(&root.join("src"), &mut files);
    let mut cited = 0;
    let mut missing = Vec::new();
    for f in &files {
        let text = std::fs::read_to_string(f).unwrap();
        for (i, line) in text.lines().enumerate() {
            if !line.trim_start().starts_with("//") {
                continue;
            }
            let line = line.replace("\\]", "]");
            let b = line.as_bytes();
            for k in 0..b.len().saturating_sub(3) {
                if b[k] == b'[' && b"EDPQCSNMF".contains(&b[k + 1]) && b[k + 2].is_ascii_digit() {
                    let end = line[k..].find(']').map(|e| k + e + 1).unwrap_or(k);
                    let label = &line[k..end];
                    if label.len() < 3
                        || !label[2..label.len() - 1]
                            .chars()
                            .all(|c| c.is_ascii_digit())
                    {
                        continue;
                    }
                    cited += 1;
                    if !theory.contains(&format!("**{label}")) {
                        missing.push(format!("{}:{}: {label}", f.display(), i + 1));
                    }
                }
            }
        }
    }
    assert!(cited >= 10, "only {cited} equation labels cited in src/");
    assert!(
        missing.is_empty(),
        "labels cited but not defined in docs/theory.md:\n{}",
        missing.join("\n")
    );
}
