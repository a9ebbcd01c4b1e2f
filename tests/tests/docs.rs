//! The repository's documents against the rules they promise to keep:
//! every "ARCHITECTURE §N" cited anywhere is a section of
//! `docs/ARCHITECTURE.md`, nothing points at a design document outside
//! the repository, the README is a manual (≤ 400 lines, the two commands
//! in its first 40, no dated line) and a study in `docs/` is dated once,
//! at its top.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap().to_path_buf()
}

/// Every text file of the repository (source, docs, scripts, scenes),
/// skipping build outputs, git's own files and binary files.
fn text_files() -> Vec<(PathBuf, String)> {
    let mut out = Vec::new();
    let mut stack = vec![root()];
    while let Some(dir) = stack.pop() {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let path = entry.unwrap().path();
            let name = path.file_name().unwrap().to_string_lossy().to_string();
            if path.is_dir() {
                if !(name == "target" || name.starts_with('.') && name != ".ci") {
                    stack.push(path);
                }
            } else if let Ok(text) = std::fs::read_to_string(&path) {
                out.push((path, text));
            }
        }
    }
    assert!(out.len() > 100, "found only {} text files under {}", out.len(), root().display());
    out
}

/// The numbers N of the `## N. Title` headings of ARCHITECTURE.md.
fn architecture_sections() -> Vec<u32> {
    let text = std::fs::read_to_string(root().join("docs/ARCHITECTURE.md")).unwrap();
    text.lines()
        .filter_map(|l| l.strip_prefix("## "))
        .filter_map(|l| l.split_once(". "))
        .filter_map(|(n, _)| n.parse().ok())
        .collect()
}

/// The section numbers cited as "ARCHITECTURE §N" (or "ARCHITECTURE.md §N") in `text`.
fn citations(text: &str) -> Vec<u32> {
    let mut out = Vec::new();
    for needle in ["ARCHITECTURE §", "ARCHITECTURE.md §"] {
        let mut rest = text;
        while let Some(i) = rest.find(needle) {
            rest = &rest[i + needle.len()..];
            let digits: String = rest.chars().take_while(|c| c.is_ascii_digit()).collect();
            // "§N" in prose about the citations themselves is not one.
            if let Ok(n) = digits.parse() {
                out.push(n);
            }
        }
    }
    out
}

#[test]
fn every_cited_section_is_a_heading_of_architecture_md() {
    let sections = architecture_sections();
    assert_eq!(sections, (1..=sections.len() as u32).collect::<Vec<_>>(), "sections numbered 1, 2, …");
    let mut cited = 0;
    let mut bad = Vec::new();
    for (path, text) in text_files() {
        for n in citations(&text) {
            cited += 1;
            if !sections.contains(&n) {
                bad.push(format!("{} cites ARCHITECTURE §{n}", path.display()));
            }
        }
    }
    assert!(cited > 40, "only {cited} citations found: the scan is broken");
    assert!(bad.is_empty(), "sections that are not headings of docs/ARCHITECTURE.md:\n{}", bad.join("\n"));
}

#[test]
fn nothing_refers_to_a_design_document_outside_the_repository() {
    // Built from pieces so that this file does not match itself.
    let needles = [["DESIGN", ".md"].concat(), ["DESIGN", " §"].concat(), ["shared/", "DESIGN"].concat()];
    let mut bad = Vec::new();
    for (path, text) in text_files() {
        for (i, line) in text.lines().enumerate() {
            if needles.iter().any(|n| line.contains(n.as_str())) {
                bad.push(format!("{}:{}: {line}", path.display(), i + 1));
            }
        }
    }
    assert!(bad.is_empty(), "references to a design document outside the repository:\n{}", bad.join("\n"));
}

/// A line that carries a date (year-month-day, four, two and two digits)
/// or a time of day (hours:minutes followed by UTC).
fn dated(line: &str) -> bool {
    let b = line.as_bytes();
    let digit = |i: usize| b.get(i).is_some_and(u8::is_ascii_digit);
    (0..b.len()).any(|i| {
        let iso = (0..4).all(|k| digit(i + k))
            && b.get(i + 4) == Some(&b'-')
            && digit(i + 5)
            && digit(i + 6)
            && b.get(i + 7) == Some(&b'-')
            && digit(i + 8)
            && digit(i + 9);
        let clock = digit(i) && digit(i + 1) && b.get(i + 2) == Some(&b':') && digit(i + 3) && digit(i + 4);
        iso || clock && line[i..].contains("UTC")
    })
}

#[test]
fn the_date_rule_sees_dates_and_nothing_else() {
    // Built from their parts, so that this file itself carries no date.
    let (year, month, day) = (1999 + 27, 12, 24);
    assert!(dated(&format!("measured on {year}-{month:02}-{day:02} at noon")));
    assert!(dated(&format!("at {}:{:02} {}", 13, 5, "UTC")));
    assert!(!dated("a ratio of 2:1 and 1024-spp"));
    assert!(!dated("commit 8312eda, 4096 × 2048"));
}

#[test]
fn readme_is_a_manual() {
    let text = std::fs::read_to_string(root().join("README.md")).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert!(lines.len() <= 400, "README.md has {} lines (at most 400: studies go to docs/)", lines.len());
    let head = lines[..40.min(lines.len())].join("\n");
    for command in ["cargo run --release -p avis-cli -- render", "cargo test --workspace"] {
        assert!(head.contains(command), "the quick start's `{command}` is not in README's first 40 lines");
    }
    for needle in ["build-essential", "mesa-vulkan-drivers", "cargo install --path cli --locked"] {
        assert!(head.contains(needle), "the install section does not name {needle}");
    }
    let dated_lines: Vec<String> =
        lines.iter().enumerate().filter(|(_, l)| dated(l)).map(|(i, l)| format!("{}: {l}", i + 1)).collect();
    assert!(dated_lines.is_empty(), "dated lines in README.md:\n{}", dated_lines.join("\n"));
    for heading in ["## Install", "## The scene file", "## Subcommands", "## Layout", "## Adding a stage"] {
        assert!(text.contains(heading), "README.md has no `{heading}` section");
    }
}

#[test]
fn each_study_is_dated_once_at_its_top() {
    // docs/history/ is the session-by-session record: each of its
    // sections is dated at its own head, so it is exempt.
    let mut bad = Vec::new();
    let mut studies = 0;
    for entry in std::fs::read_dir(root().join("docs")).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_none_or(|e| e != "md") {
            continue;
        }
        studies += 1;
        let text = std::fs::read_to_string(&path).unwrap();
        let dated_lines: Vec<usize> = text.lines().enumerate().filter(|(_, l)| dated(l)).map(|(i, _)| i + 1).collect();
        if dated_lines.len() > 1 || dated_lines.iter().any(|&n| n > 5) {
            bad.push(format!("{}: dated lines {dated_lines:?}", path.display()));
        }
    }
    assert!(studies >= 8, "only {studies} documents in docs/");
    assert!(bad.is_empty(), "studies dated below their top or more than once:\n{}", bad.join("\n"));
}

/// docs/cli.md's knob table is the knob table's own rendering
/// (`avis_pipeline::quality::markdown_table`): a knob added to the table
/// shows up there. `UPDATE_DOCS=1` rewrites the section.
#[test]
fn the_knob_table_in_the_docs_is_the_schema() {
    let path = root().join("docs/cli.md");
    let text = std::fs::read_to_string(&path).unwrap();
    let start = text.find("## Quality knobs\n").expect("docs/cli.md has a `## Quality knobs` section");
    let body_start = start + "## Quality knobs\n".len();
    let end = text[body_start..].find("\n## ").map_or(text.len(), |i| body_start + i + 1);
    let want = format!(
        "\n`[quality]` takes any of these knobs (the table is `pipeline/src/quality.rs`'s; a preset's value is the\ndefault, a scene's key overrides it, and the stages check their params by the same ranges):\n\n{}\n",
        avis_pipeline::quality::markdown_table()
    );
    if std::env::var_os("UPDATE_DOCS").is_some() {
        std::fs::write(&path, format!("{}{want}{}", &text[..body_start], &text[end..])).unwrap();
        return;
    }
    assert_eq!(
        &text[body_start..end],
        want,
        "docs/cli.md's knob table differs from the schema: rerun with UPDATE_DOCS=1"
    );
}
