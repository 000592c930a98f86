//! README.md, checked: it starts with the two commands a new user runs; every
//! other shatter command in its ```sh blocks runs and exits 0; the rclpy
//! example compiles and its imports and message constructions work in the
//! provisioned venv; its relative links (files, headings of BENCHMARKS.md)
//! exist.
//!
//! Conventions of README.md these tests rely on:
//! - a ```sh line that starts with `shatter `, `./target/release/shatter ` or
//!   `cargo run --release -- ` is run with the built binary, except `demo`
//!   (tests/it/cli.rs runs it), lines marked `# needs a ROS graph` (DDS; the
//!   node is tested in tests/it/ros.rs; a `node` line must carry the mark)
//!   and lines marked `# slow`; other lines (`ros2 ...`, `colcon ...`) are
//!   not run;
//! - a ```yaml block whose first line is `# file: NAME` is written to NAME
//!   before the commands run;
//! - commands run in README order in a scratch directory that holds a
//!   symlink to each top-level entry of the repository (so `scene/...` and
//!   `tests/data/...` resolve as from the repository root); their `--out`
//!   paths must be new relative paths, so that outputs stay in it.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use crate::common::{run, shatter};

/// The prefixes of a README line that runs shatter.
const PREFIXES: [&str; 3] = ["shatter ", "./target/release/shatter ", "cargo run --release -- "];
/// The mark of README lines that need DDS (not run here).
const ROS_GRAPH: &str = "# needs a ROS graph";
/// The mark of README lines too slow for the tests (not run here).
const SLOW: &str = "# slow";

/// Runs the import statements of a script, then every call of an imported
/// message type (e.g. `Impact(object="tile", ...)`) with rosidl's field
/// checks on: the fields it names must exist and have the right types.
/// Nothing else of the script runs (no DDS).
const PY_CHECK: &str = r#"import ast
import os
import sys

os.environ["ROS_PYTHON_CHECK_FIELDS"] = "1"

path = sys.argv[1]
tree = ast.parse(open(path).read(), path)
imports = [n for n in tree.body if isinstance(n, (ast.Import, ast.ImportFrom))]
ns = {}
exec(compile(ast.Module(body=imports, type_ignores=[]), path, "exec"), ns)
msgs = {a.asname or a.name for n in imports if isinstance(n, ast.ImportFrom) and (n.module or "").endswith(".msg")
        for a in n.names}
calls = [n for n in ast.walk(tree) if isinstance(n, ast.Call) and isinstance(n.func, ast.Name) and n.func.id in msgs]
for c in calls:
    eval(compile(ast.Expression(body=c), path, "eval"), ns)
print(f"{path}: {len(imports)} imports, {len(calls)} message constructions ok")
"#;

fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn readme() -> String {
    std::fs::read_to_string(repo().join("README.md")).expect("read README.md")
}

/// A fenced code block of a Markdown text.
#[derive(Debug)]
struct Block {
    /// The info string after the opening fence (`sh`, `python`, ...).
    lang: String,
    /// 1-based line of the opening fence.
    line: usize,
    /// The lines between the fences.
    lines: Vec<String>,
}

/// The fenced code blocks of `text`, in order.
fn blocks(text: &str) -> Vec<Block> {
    let mut out = vec![];
    let mut open: Option<Block> = None;
    for (i, l) in text.lines().enumerate() {
        match (l.trim_start().strip_prefix("```"), open.take()) {
            (Some(_), Some(b)) => out.push(b),
            (Some(info), None) => {
                open = Some(Block { lang: info.trim().to_string(), line: i + 1, lines: vec![] })
            }
            (None, Some(mut b)) => {
                b.lines.push(l.to_string());
                open = Some(b);
            }
            (None, None) => {}
        }
    }
    assert!(open.is_none(), "README.md: a ``` block is not closed");
    out
}

/// A command line's command and its trailing comment (from ` #` on).
fn split_comment(line: &str) -> (&str, &str) {
    let t = line.trim();
    if t.starts_with('#') {
        return ("", t);
    }
    match t.find(" #") {
        Some(i) => (t[..i].trim_end(), t[i + 1..].trim()),
        None => (t, ""),
    }
}

/// The words of a plain command line: split at whitespace, with '...' and
/// "..." quoting; anything else the shell would interpret is refused.
fn words(cmd: &str) -> Result<Vec<String>, String> {
    let mut out = vec![];
    let mut cur = String::new();
    let mut in_word = false;
    let mut quote: Option<char> = None;
    for c in cmd.chars() {
        match quote {
            Some(q) if c == q => quote = None,
            Some(_) => cur.push(c),
            None => match c {
                '\'' | '"' => {
                    quote = Some(c);
                    in_word = true;
                }
                '|' | '&' | ';' | '<' | '>' | '$' | '`' | '\\' | '*' | '?' | '(' | ')' | '~' => {
                    return Err(format!("shell syntax '{c}' (keep README commands to plain words)"));
                }
                _ if c.is_whitespace() => {
                    if in_word {
                        out.push(std::mem::take(&mut cur));
                        in_word = false;
                    }
                }
                _ => {
                    cur.push(c);
                    in_word = true;
                }
            },
        }
    }
    if quote.is_some() {
        return Err("unclosed quote".into());
    }
    if in_word {
        out.push(cur);
    }
    Ok(out)
}

/// The subcommand of shatter's arguments (global options may come first).
fn subcommand(args: &[String]) -> Option<&str> {
    let mut i = 0;
    while i < args.len() {
        let a = args[i].as_str();
        if a == "--config" || a == "--package" {
            i += 2;
        } else if a.starts_with('-') {
            i += 1;
        } else {
            return Some(a);
        }
    }
    None
}

/// A directory that looks like the repository root (a symlink to each
/// top-level entry but `.git`, `target` and `demo_out`) and takes what the
/// README's commands write. Removed on drop (the links, not their targets).
struct Scratch {
    dir: PathBuf,
    linked: BTreeSet<String>,
}

impl Scratch {
    fn new(tag: &str) -> Scratch {
        let dir = std::env::temp_dir().join(format!("shatter-readme-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("create the scratch directory");
        let mut linked = BTreeSet::new();
        for e in std::fs::read_dir(repo()).expect("list the repository") {
            let name = e.expect("a repository entry").file_name().to_string_lossy().into_owned();
            if [".git", "target", "demo_out"].contains(&name.as_str()) {
                continue;
            }
            std::os::unix::fs::symlink(repo().join(&name), dir.join(&name))
                .unwrap_or_else(|e| panic!("symlink {name} into {}: {e}", dir.display()));
            linked.insert(name);
        }
        Scratch { dir, linked }
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// `--out` paths must stay in the scratch directory: relative, and not
/// through one of its links into the repository.
fn check_outputs(at: &str, args: &[String], scratch: &Scratch) {
    let mut outs = 0;
    for (i, a) in args.iter().enumerate() {
        let v = if a == "--out" { args.get(i + 1).map(String::as_str) } else { a.strip_prefix("--out=") };
        let Some(v) = v else { continue };
        outs += 1;
        let p = Path::new(v);
        let first = p.components().next().map(|c| c.as_os_str().to_string_lossy().into_owned());
        assert!(
            p.is_relative() && !v.contains("..") && !first.is_some_and(|f| scratch.linked.contains(&f)),
            "{at}: --out {v} would write outside the scratch directory (use a new relative path)"
        );
    }
    if subcommand(args) == Some("assets") {
        assert!(outs > 0, "{at}: `assets` without --out writes into the repository's scene/meshes");
    }
}

#[test]
fn readme_starts_with_the_two_commands() {
    let text = readme();
    let first = text.lines().position(|l| l.trim_start().starts_with("```")).expect("README.md has no code");
    for l in text.lines().take(first) {
        assert!(
            l.trim().is_empty() || l.starts_with("# "),
            "README.md: '{l}' comes before the first commands"
        );
    }
    let all = blocks(&text);
    assert_eq!(all[0].lang, "sh", "README.md's first code block is not ```sh");
    let cmds: Vec<&str> = all[0].lines.iter().map(|l| split_comment(l).0).filter(|c| !c.is_empty()).collect();
    assert_eq!(cmds, ["cargo run --release -- demo", "cargo test --release"], "README.md's first commands");
}

#[test]
fn readme_commands_run() {
    let all = blocks(&readme());
    let scratch = Scratch::new("commands");
    for b in all.iter().filter(|b| b.lang == "yaml") {
        let Some(name) = b.lines.first().and_then(|l| l.trim().strip_prefix("# file:")) else { continue };
        let name = name.trim();
        assert!(
            !name.is_empty() && !name.contains('/') && !scratch.linked.contains(name),
            "README.md:{}: '# file: {name}' must name a new plain file",
            b.line
        );
        std::fs::write(scratch.dir.join(name), b.lines.join("\n") + "\n").expect("write a README file");
    }
    let (mut ran, mut skipped) = (0, 0);
    for b in all.iter().filter(|b| b.lang == "sh").skip(1) {
        for (k, raw) in b.lines.iter().enumerate() {
            let at = format!("README.md:{}", b.line + 1 + k);
            let (cmd, comment) = split_comment(raw);
            let Some(rest) = PREFIXES.iter().find_map(|p| cmd.strip_prefix(*p)) else { continue };
            let args = words(rest).unwrap_or_else(|e| panic!("{at}: {e}: {raw}"));
            let sub = subcommand(&args);
            if comment.contains(ROS_GRAPH) {
                skipped += 1;
                continue;
            }
            assert_ne!(sub, Some("node"), "{at}: a node command without '{ROS_GRAPH}': {raw}");
            if comment.contains(SLOW) || sub == Some("demo") {
                skipped += 1;
                continue;
            }
            check_outputs(&at, &args, &scratch);
            let mut c = shatter();
            c.args(&args).current_dir(&scratch.dir);
            let t0 = Instant::now();
            let (code, stdout, stderr) = run(c);
            assert_eq!(
                code, 0,
                "{at}: `{cmd}` exited with {code}\n--- stdout\n{stdout}\n--- stderr\n{stderr}"
            );
            eprintln!("{at}: `{cmd}`: {:.1} s", t0.elapsed().as_secs_f64());
            ran += 1;
        }
    }
    eprintln!("README.md: {ran} commands ran, {skipped} skipped (demo, DDS, slow)");
    assert!(ran >= 5, "only {ran} README commands ran");
}

#[test]
fn readme_rclpy_example_compiles_and_its_imports_and_messages_work() {
    let all = blocks(&readme());
    let py: Vec<&Block> = all.iter().filter(|b| b.lang == "python").collect();
    assert_eq!(py.len(), 1, "README.md: expected one ```python block (the rclpy example)");
    let body = py[0].lines.join("\n") + "\n";
    assert!(
        body.contains("Impact") && body.contains("FractureEvent"),
        "README.md: the example lost its messages"
    );
    let provisioned =
        Command::new(repo().join("tests/ros/provision.sh")).status().map(|s| s.success()).unwrap_or(false);
    assert!(provisioned, "tests/ros/provision.sh failed");
    let scratch = Scratch::new("python");
    let example = scratch.dir.join("readme_example.py");
    std::fs::write(&example, body).expect("write the example");
    let check = scratch.dir.join("readme_check.py");
    std::fs::write(&check, PY_CHECK).expect("write the checker");
    let script = format!(
        ". '{env}' && python3 -m py_compile '{ex}' && exec python3 '{check}' '{ex}'",
        env = repo().join("target/ros/env.sh").display(),
        ex = example.display(),
        check = check.display(),
    );
    let out = Command::new("bash")
        .arg("-c")
        .arg(&script)
        .current_dir(repo())
        .env_remove("PYTHONPATH")
        .output()
        .expect("run bash");
    assert!(
        out.status.success(),
        "README.md:{}: the rclpy example does not check out\n--- stdout\n{}\n--- stderr\n{}",
        py[0].line,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// GitHub's anchor of a heading: lower case, spaces to '-', punctuation dropped.
fn slug(heading: &str) -> String {
    heading
        .trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            _ if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// The anchors of a Markdown text's headings (repeats numbered as GitHub does).
fn anchors(md: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut code = false;
    for l in md.lines() {
        if l.trim_start().starts_with("```") {
            code = !code;
            continue;
        }
        let t = l.trim_start_matches('#');
        if code || t.len() == l.len() || !t.starts_with(' ') {
            continue;
        }
        let base = slug(t);
        let (mut s, mut k) = (base.clone(), 0);
        while out.contains(&s) {
            k += 1;
            s = format!("{base}-{k}");
        }
        out.insert(s);
    }
    out
}

#[test]
fn readme_links_resolve() {
    let text = readme();
    let mut prose = String::new();
    let mut code = false;
    for l in text.lines() {
        if l.trim_start().starts_with("```") {
            code = !code;
        } else if !code {
            prose.push_str(l);
            prose.push('\n');
        }
    }
    let mut links = 0;
    let mut rest = prose.as_str();
    while let Some(i) = rest.find("](") {
        rest = &rest[i + 2..];
        let Some(j) = rest.find(')') else { break };
        let target = &rest[..j];
        rest = &rest[j..];
        if target.starts_with("http://") || target.starts_with("https://") {
            continue;
        }
        let (file, anchor) = target.split_once('#').unwrap_or((target, ""));
        let path = repo().join(if file.is_empty() { "README.md" } else { file });
        assert!(path.exists(), "README.md links to {target}: no such file");
        if !anchor.is_empty() {
            let known = anchors(&std::fs::read_to_string(&path).expect("read a linked file"));
            assert!(
                known.contains(anchor),
                "README.md links to {target}: no such heading; there are {known:?}"
            );
        }
        links += 1;
    }
    assert!(links > 0, "README.md: no links found");
}
