//! Every relative link and image in the project's Markdown resolves to a
//! file (README.md, models/README.md, docs/**): moved or renamed files must
//! take their links with them.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn markdown_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let p = entry.unwrap().path();
        if p.is_dir() {
            markdown_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "md") {
            out.push(p);
        }
    }
}

/// The targets of `[text](target)` and `![alt](target)` in `text`.
fn link_targets(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (n, line) in text.lines().enumerate() {
        let mut rest = line;
        while let Some(i) = rest.find("](") {
            let after = &rest[i + 2..];
            let Some(end) = after.find(')') else { break };
            out.push((n + 1, after[..end].trim().to_string()));
            rest = &after[end..];
        }
    }
    out
}

#[test]
fn every_relative_link_in_the_docs_resolves() {
    let root = root();
    let mut files = vec![root.join("README.md"), root.join("models/README.md")];
    markdown_files(&root.join("docs"), &mut files);
    let (mut checked, mut broken) = (0, Vec::new());
    for file in &files {
        let text = std::fs::read_to_string(file)
            .unwrap_or_else(|e| panic!("reading {}: {e}", file.display()));
        for (line, target) in link_targets(&text) {
            if target.starts_with("http://") || target.starts_with("https://") {
                continue;
            }
            let path = target.split('#').next().unwrap_or("");
            if path.is_empty() {
                continue; // an anchor in the same file
            }
            checked += 1;
            let resolved = file.parent().unwrap().join(path);
            if !resolved.exists() {
                broken.push(format!("{}:{line}: {target}", file.display()));
            }
        }
    }
    assert!(
        broken.is_empty(),
        "links to nothing:\n{}",
        broken.join("\n")
    );
    assert!(checked >= 10, "only {checked} relative links found");
}

#[test]
fn link_targets_are_found_in_links_and_images() {
    let t = link_targets("see [a](docs/a.md) and ![b](b.png#x)\n[c](http://x) (not) a](link");
    let targets: Vec<&str> = t.iter().map(|(_, s)| s.as_str()).collect();
    assert_eq!(targets, ["docs/a.md", "b.png#x", "http://x"]);
}

/// The README is a manual, not a log: detail goes to docs/ (issue #23).
#[test]
fn the_readme_stays_within_350_lines() {
    let path = root().join("README.md");
    let text = std::fs::read_to_string(&path)
        .unwrap_or_else(|e| panic!("reading {}: {e}", path.display()));
    let lines = text.lines().count();
    assert!(
        lines <= 350,
        "README.md has {lines} lines; move detail into docs/ (at most 350)"
    );
}
