//! The repository stands alone: no tracked file refers to the specification
//! or design notes that lived outside it (a folder beside the checkout, and
//! the document the code once cited by section). The specification the code
//! follows is docs/spec.md; code and docs cite "docs/spec.md §n" or the
//! paper's sections and equations.
//!
//! The patterns are assembled at run time, so this file does not match
//! itself and nothing needs excluding.

use std::path::Path;
use std::process::Command;

/// Whether `text` mentions `word` as a word of its own (so that
/// identifiers that merely contain it, like an aspect-ratio constant, do
/// not count).
fn mentions_word(text: &str, word: &str) -> bool {
    let is_word = |c: char| c.is_alphanumeric() || c == '_';
    text.match_indices(word).any(|(k, _)| {
        let before = text[..k].chars().next_back();
        let after = text[k + word.len()..].chars().next();
        !before.is_some_and(is_word) && !after.is_some_and(is_word)
    })
}

#[test]
fn no_tracked_file_refers_outside_the_repository() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let listed = Command::new("git")
        .args(["ls-files", "-z"])
        .current_dir(root)
        .output();
    let listed = match listed {
        Ok(o) if o.status.success() => o.stdout,
        other => {
            eprintln!(
                "skipping: not a git checkout ({other:?}), so there is no list of tracked files"
            );
            return;
        }
    };
    let folder = ["sha", "red/"].concat();
    let document = ["S", "PEC"].concat();
    let mut lines = Vec::new();
    for name in listed.split(|&b| b == 0).filter(|n| !n.is_empty()) {
        let name = String::from_utf8_lossy(name).to_string();
        let Ok(bytes) = std::fs::read(root.join(&name)) else {
            continue; // deleted in the work tree
        };
        let text = String::from_utf8_lossy(&bytes);
        for (n, line) in text.lines().enumerate() {
            if line.contains(&folder) || mentions_word(line, &document) {
                lines.push(format!("{name}:{}: {}", n + 1, line.trim()));
            }
        }
    }
    assert!(
        lines.is_empty(),
        "tracked files refer outside the repository; cite docs/spec.md §n or the paper instead:\n{}",
        lines.join("\n")
    );
}

#[test]
fn word_matching_skips_identifiers() {
    let word = ["S", "PEC"].concat();
    assert!(mentions_word(&format!("see {word} §2"), &word));
    assert!(mentions_word(&format!("{word}'s table"), &word));
    assert!(!mentions_word(&format!("MAX_A{word}T_RATIO"), &word));
    assert!(!mentions_word(&format!("{word}_END"), &word));
}
