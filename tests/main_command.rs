//! The main command (`cargo run --release`: the `segway-fmu` binary with no subcommand) run as a user runs it, into
//! a folder of its own, and what it prints compared with the block the documentation shows of it: the README's
//! table of the paper's scenario is the command's output, digit for digit.

use std::path::{Path, PathBuf};
use std::process::Command;

/// The pages a user reads: README.md and every Markdown page under docs/.
fn pages() -> Vec<PathBuf> {
    fn walk(folder: &Path, out: &mut Vec<PathBuf>) {
        let mut entries: Vec<PathBuf> = std::fs::read_dir(folder).unwrap().map(|e| e.unwrap().path()).collect();
        entries.sort();
        for path in entries {
            if path.is_dir() {
                walk(&path, out);
            } else if path.extension().is_some_and(|e| e == "md") {
                out.push(path);
            }
        }
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut pages = vec![root.join("README.md")];
    walk(&root.join("docs"), &mut pages);
    pages
}

/// The fenced ```text block of the documentation whose table header (a line that begins with `quantity` and
/// names `this run`) is the main command's: there must be exactly one such header, inside such a block.
fn documented_block() -> (PathBuf, Vec<String>) {
    let mut found = vec![];
    for page in pages() {
        let text = std::fs::read_to_string(&page).unwrap();
        let lines: Vec<String> = text.lines().map(str::to_string).collect();
        for (i, line) in lines.iter().enumerate() {
            if line.trim_start().starts_with("quantity") && line.contains("this run") {
                found.push((page.clone(), lines.clone(), i));
            }
        }
    }
    assert_eq!(found.len(), 1, "the main command's table is documented once: {:?}", found.iter().map(|f| &f.0).collect::<Vec<_>>());
    let (page, lines, header) = found.pop().unwrap();
    let open = (0..header).rev().find(|&i| lines[i].starts_with("```")).expect("a fence before the table");
    assert_eq!(lines[open], "```text", "{}: the table is in a ```text block", page.display());
    let close = (header..lines.len()).find(|&i| lines[i].starts_with("```")).expect("a fence after the table");
    (page, lines[open + 1..close].to_vec())
}

/// A size as the command prints it: "(477 KiB)" or "(3.8 MiB)".
fn is_size(text: &str) -> bool {
    let Some(inner) = text.strip_prefix('(').and_then(|t| t.strip_suffix(')')) else { return false };
    let Some((number, unit)) = inner.split_once(' ') else { return false };
    ["KiB", "MiB"].contains(&unit) && number.parse::<f64>().is_ok_and(|n| n > 0.0)
}

/// "wrote FILE (SIZE)": the file and "(SIZE)", where SIZE is a size.
fn written(line: &str) -> Option<(&str, String)> {
    let (file, size) = line.strip_prefix("wrote ")?.rsplit_once(" (")?;
    let size = format!("({size}");
    is_size(&size).then_some((file, size))
}

/// The platform folders of "FMI 2.0 linux64, win64; FMI 3.0 x86_64-linux", by standard.
fn folders(line: &str) -> Vec<Vec<String>> {
    line.split("; ")
        .map(|part| part.splitn(3, ' ').nth(2).unwrap_or("").split(", ").map(str::to_string).collect())
        .collect()
}

#[test]
fn the_main_command_prints_the_block_the_readme_shows() {
    let (page, documented) = documented_block();
    let out = std::env::temp_dir().join(format!("segway-fmu-main-command-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&out);
    // The page shows what a fresh clone prints: the host's binary only. An empty cache folder gives that view on a
    // machine that has cross-built these sources (scripts/platforms.sh), which would pack more archives.
    let empty_cache = out.join("empty-cache");
    std::fs::create_dir_all(&empty_cache).unwrap();
    let run = Command::new(env!("CARGO_BIN_EXE_segway-fmu"))
        .arg("--out")
        .arg(&out)
        .env("XDG_CACHE_HOME", &empty_cache)
        .output()
        .expect("the main command runs");
    let stdout = String::from_utf8(run.stdout).unwrap();
    assert!(run.status.success(), "{stdout}\n{}", String::from_utf8_lossy(&run.stderr));
    std::fs::remove_dir_all(&out).unwrap();
    // The page shows the default output folder; this run wrote into its own.
    let printed: Vec<String> =
        stdout.lines().map(|l| l.replace(&out.display().to_string(), "target/fmu").trim_end().to_string()).collect();
    // What comes before the block ("not packed: ...", on a machine without every platform's binary) is the text's.
    let first = printed.iter().position(|l| l.starts_with("binaries: ")).unwrap_or_else(|| panic!("{stdout}"));
    let printed = &printed[first..];
    let documented: Vec<&str> = documented.iter().map(|l| l.trim_end()).collect();
    assert_eq!(printed.len(), documented.len(), "{}:\n{}\nprinted:\n{}", page.display(), documented.join("\n"), printed.join("\n"));
    let mut exact = 0;
    for (got, want) in printed.iter().zip(&documented) {
        if let Some(platforms) = want.strip_prefix("binaries: ") {
            // The platforms packed are the host's and those built for these sources (scripts/platforms.sh): the
            // page shows a fresh clone's; every one it names must be among them.
            let got = got.strip_prefix("binaries: ").unwrap_or_else(|| panic!("{got}"));
            let (got, shown) = (folders(got), folders(platforms));
            assert_eq!(shown.len(), 2, "{want}");
            for (standard, (got, shown)) in ["FMI 2.0", "FMI 3.0"].iter().zip(got.iter().zip(&shown)) {
                assert!(shown.iter().all(|f| got.contains(f)), "{standard}: the page names {shown:?}, the command packed {got:?}");
            }
        } else if let Some((file, size)) = written(want) {
            // Sizes change with the sources and the platforms packed: compared by shape only.
            let (got_file, got_size) = written(got).unwrap_or_else(|| panic!("{got}: the page shows {want}"));
            assert_eq!(got_file, file, "{}: {want}", page.display());
            assert!(is_size(&got_size), "{got}: {size} on the page");
        } else {
            // Everything else, the table's digits above all, as printed.
            assert_eq!(got, want, "{}", page.display());
            exact += 1;
        }
    }
    // The scenario's line, the table's header and its nine rows at least.
    assert!(exact >= 13, "{exact} lines compared exactly");
}
