//! The library does not depend on its command line: no module of `src/` but `cli/` and
//! `main.rs` imports `cli`, and neither do the tests, benchmarks and examples.

use std::path::{Path, PathBuf};

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn only_the_command_line_imports_cli() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut files = vec![];
    for d in ["src", "tests", "benches", "examples"] {
        rust_files(&root.join(d), &mut files);
    }
    let cli = root.join("src/cli");
    let mut offenders = vec![];
    let mut checked = 0;
    for f in files
        .iter()
        .filter(|f| !f.starts_with(&cli) && !f.ends_with("src/main.rs"))
    {
        checked += 1;
        let text = std::fs::read_to_string(f).unwrap();
        for (n, line) in text.lines().enumerate() {
            let code = line.split("//").next().unwrap();
            if code.contains("cli::") && !code.contains("\"") {
                offenders.push(format!("{}:{}: {line}", f.display(), n + 1));
            }
        }
    }
    assert!(checked > 30, "only {checked} files found");
    assert!(offenders.is_empty(), "{}", offenders.join("\n"));
}
