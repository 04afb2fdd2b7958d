//! Architecture checks: modules depend only downward in the layer order, and
//! every equation label cited in the code is defined in docs/theory.md.

use std::collections::BTreeMap;
use std::path::Path;

/// Layer rank of each top-level module: a module may use only lower ranks.
const RANKS: [(&str, u32); 22] = [
    ("error", 0),
    ("rng", 0),
    ("tensor", 0),
    ("cputime", 0),
    ("textio", 0),
    ("parallel", 0),
    ("mesh", 1),
    ("delaunay", 1),
    ("pnm", 6),
    ("particles", 1),
    ("quadrature", 2),
    ("discretization", 3),
    ("problem", 3),
    ("assembly", 4),
    ("solve", 5),
    ("postprocess", 5),
    ("cases", 6),
    ("vtu", 7),
    ("bench", 8),
    ("scene", 8),
    ("dem_scene", 8),
    ("lib", 9),
];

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
    let ranks: BTreeMap<&str, u32> = RANKS.into_iter().collect();
    let mut files = Vec::new();
    sources(&src, &mut files);
    let mut violations = Vec::new();
    for f in &files {
        let m = module_of(&src, f);
        if m == "main" {
            continue; // the CLI sits above everything
        }
        let rank = *ranks
            .get(m.as_str())
            .unwrap_or_else(|| panic!("module {m} has no layer rank in tests/layering.rs"));
        let text = std::fs::read_to_string(f).unwrap();
        for (i, line) in text.lines().enumerate() {
            let t = line.trim_start();
            let Some(rest) = t
                .strip_prefix("use crate::")
                .or_else(|| t.strip_prefix("pub use crate::"))
            else {
                continue;
            };
            let dep: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            if dep == m {
                continue;
            }
            let dr = *ranks.get(dep.as_str()).unwrap_or(&99);
            if dr >= rank {
                violations.push(format!(
                    "{}:{}: {m} (rank {rank}) uses {dep} (rank {dr})",
                    f.display(),
                    i + 1
                ));
            }
        }
    }
    assert!(
        violations.is_empty(),
        "upward dependencies:\n{}",
        violations.join("\n")
    );
}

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
            let b = line.as_bytes();
            for k in 0..b.len().saturating_sub(3) {
                if b[k] == b'[' && b"EDPQCSNM".contains(&b[k + 1]) && b[k + 2].is_ascii_digit() {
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
