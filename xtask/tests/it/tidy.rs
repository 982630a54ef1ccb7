//! Tidy: project rules that neither rustc nor clippy checks, run by `cargo test`.
//!
//! In the spirit of rust-analyzer's `xtask/src/tidy.rs`. Each test walks the tree (sources,
//! manifests or Markdown) and fails with every offending `file:line` at once, so one run shows
//! the whole list. The rules:
//!
//! 1. every `.rs` file under `crates/` and `xtask/` begins with a `//!` header;
//! 2. `anyhow` belongs to `xtask` alone: no other member has it in any dependency table, and no
//!    source outside `xtask/` names an `anyhow` path;
//! 3. heavy libraries stay in their crate: polars in `dataset`, candle in `lstmed`, plotters in
//!    `metrics`. Every dependency table counts, dev-dependencies included: a heavy dev-dependency
//!    costs the same build in `cargo test -p`, and a test that knows polars is a second place
//!    that knows polars. Source paths (`polars::…`, `use plotters;`) are checked too;
//! 4. the workspace-internal edges of normal `[dependencies]` are exactly the table under
//!    `## Dependency rules` in ARCHITECTURE.md, one row per member. Dev-dependencies are not
//!    edges (`dataset`'s tests use `edm`, and ARCHITECTURE.md says why);
//! 5. relative links in README.md, ARCHITECTURE.md, `docs/*.md` and `crates/*/README.md` point
//!    at files that exist and, for `#anchor`s into Markdown, at headings that exist;
//! 6. no `todo!`, `unimplemented!` or `dbg!` in code;
//! 7. `fn check` returns the checked type, never `Result<()>`; no `Deref` impl for a type named
//!    `…Config` or `…Params` (a raw type is checked into its own type, not wrapped);
//! 8. each member's integration tests are one test binary, `tests/it/main.rs` with a module per
//!    concern: no other `.rs` file directly in `tests/` (each would be one more binary to
//!    compile and link against the whole dependency graph; docs/build.md measures it), and every
//!    `.rs` file in `tests/it/` is declared in its `main.rs`, so none is silently left out.
//!
//! Source rules 2, 3, 6 and 7 look at code only: a small lexer blanks comments and string and
//! char literals first, so docs may mention `anyhow::Error` and this file may name the macros it
//! forbids.

use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::fs;
use std::path::{Component, Path, PathBuf};

// ---------------------------------------------------------------------------------------------
// The tests.

#[test]
fn rust_files_have_a_doc_header() {
    let mut bad = Vec::new();
    for f in rust_files() {
        let Some(text) = read(&f) else { continue };
        let first = text.lines().enumerate().find(|(_, l)| !l.trim().is_empty());
        match first {
            Some((_, l)) if l.trim_start().starts_with("//!") => {}
            Some((i, _)) => bad.push(format!(
                "{}:{}: the file must begin with a `//!` header saying what it is",
                rel(&f),
                i + 1
            )),
            None => bad.push(format!("{}:1: empty file; give it a `//!` header", rel(&f))),
        }
    }
    report("every .rs file begins with a `//!` header", bad);
}

#[test]
fn anyhow_only_in_xtask() {
    let ws = Workspace::load();
    let mut bad = Vec::new();
    for m in ws.members.iter().filter(|m| m.name != "xtask") {
        for d in ws.deps(m).iter().filter(|d| d.package == "anyhow") {
            bad.push(format!(
                "{}:{}: `{}` depends on anyhow in [{}]; only xtask may (libraries use thiserror)",
                m.manifest_rel(),
                d.line,
                m.name,
                d.table
            ));
        }
    }
    for f in rust_files() {
        if ws.owner_of(&f) == "xtask" {
            continue;
        }
        let Some(text) = read(&f) else { continue };
        for (line, ident) in crate_paths(&code_only(&text), |i| i == "anyhow") {
            bad.push(format!(
                "{}:{line}: `{ident}` outside xtask; return the crate's error type",
                rel(&f)
            ));
        }
    }
    report("anyhow only in xtask", bad);
}

#[test]
fn heavy_dependencies_stay_in_their_crate() {
    let ws = Workspace::load();
    let mut bad = Vec::new();
    for m in &ws.members {
        for d in ws.deps(m) {
            if let Some(owner) = heavy_owner(&d.package)
                && owner != m.name
            {
                bad.push(format!(
                    "{}:{}: `{}` depends on {} in [{}]; only `{owner}` may",
                    m.manifest_rel(),
                    d.line,
                    m.name,
                    d.package,
                    d.table
                ));
            }
        }
    }
    for f in rust_files() {
        let krate = ws.owner_of(&f);
        let Some(text) = read(&f) else { continue };
        let code = code_only(&text);
        for (line, ident) in crate_paths(&code, |i| heavy_owner(i).is_some()) {
            let owner = heavy_owner(&ident).expect("filtered above");
            if owner != krate {
                bad.push(format!(
                    "{}:{line}: `{ident}` in `{krate}`; only `{owner}` may use it",
                    rel(&f)
                ));
            }
        }
    }
    report("polars, candle and plotters each in one crate", bad);
}

#[test]
fn dependency_edges_match_architecture_md() {
    let ws = Workspace::load();
    let arch = root().join("ARCHITECTURE.md");
    let text = read(&arch).expect("ARCHITECTURE.md exists");
    let rules = match parse_dependency_rules(&text) {
        Ok(r) => r,
        Err(errors) => {
            let bad = errors
                .into_iter()
                .map(|(line, e)| format!("ARCHITECTURE.md:{line}: {e}"));
            return report("ARCHITECTURE.md's dependency table", bad.collect());
        }
    };
    let names: BTreeSet<&str> = ws.members.iter().map(|m| m.name.as_str()).collect();
    let mut bad = Vec::new();
    let mut rows: BTreeMap<&str, &Row> = BTreeMap::new();
    for row in &rules.rows {
        if rows.insert(&row.krate, row).is_some() {
            bad.push(format!(
                "ARCHITECTURE.md:{}: second row for `{}`",
                row.line, row.krate
            ));
        }
        if !names.contains(row.krate.as_str()) {
            bad.push(format!(
                "ARCHITECTURE.md:{}: row for `{}`, which is not a workspace member",
                row.line, row.krate
            ));
        }
    }
    for m in &ws.members {
        // Workspace-internal normal edges, with the manifest line that draws each.
        let actual: BTreeMap<String, usize> = ws
            .deps(m)
            .into_iter()
            .filter(|d| d.normal && names.contains(d.package.as_str()))
            .map(|d| (d.package, d.line))
            .collect();
        let Some(row) = rows.get(m.name.as_str()) else {
            let deps: Vec<&str> = actual.keys().map(String::as_str).collect();
            bad.push(format!(
                "ARCHITECTURE.md:{}: no row for `{}`; its Cargo.toml says `| {} | {} |`",
                rules.header_line,
                m.name,
                m.name,
                deps.join(", ")
            ));
            continue;
        };
        for (dep, line) in &actual {
            if !row.deps.contains(dep) {
                bad.push(format!(
                    "{}:{line}: `{}` depends on `{dep}`, an edge ARCHITECTURE.md:{} does not draw",
                    m.manifest_rel(),
                    m.name,
                    row.line
                ));
            }
        }
        for dep in &row.deps {
            if !names.contains(dep.as_str()) {
                bad.push(format!(
                    "ARCHITECTURE.md:{}: `{}` depends on `{dep}`, which is not a workspace member",
                    row.line, m.name
                ));
            } else if !actual.contains_key(dep) {
                bad.push(format!(
                    "ARCHITECTURE.md:{}: `{}` depends on `{dep}` by the table, but {} has no \
                     such [dependencies] entry",
                    row.line,
                    m.name,
                    m.manifest_rel()
                ));
            }
        }
    }
    report("dependency edges match ARCHITECTURE.md", bad);
}

#[test]
fn markdown_links_resolve() {
    let root = root();
    let mut files = vec![root.join("README.md"), root.join("ARCHITECTURE.md")];
    files.extend(files_in(&root.join("docs"), "md"));
    for dir in subdirs(&root.join("crates")) {
        let readme = dir.join("README.md");
        if readme.is_file() {
            files.push(readme);
        }
    }
    let mut bad = Vec::new();
    let mut slugs_of: HashMap<PathBuf, Vec<String>> = HashMap::new();
    for f in &files {
        let Some(text) = read(f) else { continue };
        for link in extract_links(&text) {
            if let Err(e) = check_link(f, &link.target, &mut slugs_of) {
                bad.push(format!("{}:{}: `{}`: {e}", rel(f), link.line, link.target));
            }
        }
    }
    report("relative Markdown links resolve", bad);
}

#[test]
fn one_integration_test_binary_per_member() {
    let mut bad = Vec::new();
    let mut members = subdirs(&root().join("crates"));
    members.push(root().join("xtask"));
    for member in members {
        let tests = member.join("tests");
        for f in files_in(&tests, "rs") {
            bad.push(format!(
                "{}: a test binary of its own; make it a module of tests/it/main.rs",
                rel(&f)
            ));
        }
        let it = tests.join("it");
        let Some(main) = read(&it.join("main.rs")) else {
            continue;
        };
        let declared: BTreeSet<String> = code_only(&main)
            .lines()
            .filter_map(|l| l.trim().strip_prefix("mod "))
            .filter_map(|l| l.strip_suffix(';'))
            .map(|m| m.trim().to_owned())
            .collect();
        for f in files_in(&it, "rs") {
            let stem = f.file_stem().and_then(|s| s.to_str()).unwrap_or_default();
            if stem != "main" && !declared.contains(stem) {
                bad.push(format!("{}: not declared in tests/it/main.rs", rel(&f)));
            }
        }
    }
    report("integration tests in one binary per member", bad);
}

#[test]
fn no_debugging_macros() {
    let mut bad = Vec::new();
    for f in rust_files() {
        let Some(text) = read(&f) else { continue };
        for (line, name) in debug_macros(&code_only(&text)) {
            bad.push(format!("{}:{line}: `{name}!`", rel(&f)));
        }
    }
    report("no todo!, unimplemented! or dbg!", bad);
}

#[test]
fn check_returns_the_checked_type() {
    let mut bad = Vec::new();
    for f in rust_files() {
        let Some(text) = read(&f) else { continue };
        let code = code_only(&text);
        for (line, ret) in unit_checks(&code) {
            bad.push(format!(
                "{}:{line}: `fn check` returns `{ret}`; `check()` returns the checked type \
                 (rename a plain validation, e.g. `validate`)",
                rel(&f)
            ));
        }
        for (line, ty) in config_derefs(&code) {
            bad.push(format!(
                "{}:{line}: `Deref for {ty}`; expose the checked fields instead",
                rel(&f)
            ));
        }
    }
    report(
        "check() returns the checked type; no Deref for configs",
        bad,
    );
}

// ---------------------------------------------------------------------------------------------
// Files.

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .expect("xtask sits in the workspace root")
        .to_path_buf()
}

/// `path` relative to the workspace root, with `/`, as the messages print it.
fn rel(path: &Path) -> String {
    let p = path.strip_prefix(root()).unwrap_or(path);
    p.components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

/// The file's text; `None` if it vanished since the walk (others edit the tree meanwhile).
fn read(path: &Path) -> Option<String> {
    match fs::read_to_string(path) {
        Ok(t) => Some(t),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => panic!("tidy: cannot read {}: {e}", rel(path)),
    }
}

fn rust_files() -> Vec<PathBuf> {
    let mut out = Vec::new();
    for top in ["crates", "xtask"] {
        walk(&root().join(top), "rs", &mut out);
    }
    out.sort();
    out
}

fn walk(dir: &Path, ext: &str, out: &mut Vec<PathBuf>) {
    let Ok(entries) = fs::read_dir(dir) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name();
        let name = name.to_string_lossy();
        if name.starts_with('.') || name == "target" {
            continue;
        }
        let p = e.path();
        if p.is_dir() {
            walk(&p, ext, out);
        } else if p.extension().is_some_and(|x| x == ext) {
            out.push(p);
        }
    }
}

fn files_in(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_file() && p.extension().is_some_and(|x| x == ext))
        .collect();
    out.sort();
    out
}

fn subdirs(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| p.is_dir())
        .collect();
    out.sort();
    out
}

fn report(rule: &str, violations: Vec<String>) {
    assert!(
        violations.is_empty(),
        "tidy: {rule}: {} violation(s):\n  {}\n",
        violations.len(),
        violations.join("\n  ")
    );
}

// ---------------------------------------------------------------------------------------------
// Manifests.

#[derive(Debug)]
struct Member {
    name: String,
    /// Relative to the root, e.g. `crates/edm`.
    dir: PathBuf,
    manifest: toml::Table,
    text: String,
}

impl Member {
    fn manifest_rel(&self) -> String {
        rel(&root().join(&self.dir).join("Cargo.toml"))
    }
}

#[derive(Debug)]
struct Workspace {
    members: Vec<Member>,
    /// `[workspace.dependencies]`, to resolve `package = …` renames behind `workspace = true`.
    shared: toml::Table,
}

#[derive(Debug)]
struct Dep {
    /// The package depended on (after `package = …` renames).
    package: String,
    /// `dependencies`, `dev-dependencies`, `target.<cfg>.build-dependencies`, …
    table: String,
    /// A normal (not dev, not build) dependency.
    normal: bool,
    line: usize,
}

impl Workspace {
    fn load() -> Self {
        let root = root();
        let text = read(&root.join("Cargo.toml")).expect("the root Cargo.toml exists");
        let manifest: toml::Table = toml::from_str(&text).expect("the root Cargo.toml parses");
        let ws = manifest["workspace"].as_table().expect("[workspace]");
        let strings = |key: &str| -> Vec<String> {
            ws.get(key)
                .and_then(toml::Value::as_array)
                .into_iter()
                .flatten()
                .filter_map(|v| v.as_str().map(str::to_owned))
                .collect()
        };
        let exclude: BTreeSet<PathBuf> = strings("exclude").iter().map(PathBuf::from).collect();
        let mut dirs = Vec::new();
        for pattern in strings("members") {
            if let Some(parent) = pattern.strip_suffix("/*") {
                for d in subdirs(&root.join(parent)) {
                    // Cargo skips directories without a manifest in a glob, so does tidy.
                    if d.join("Cargo.toml").is_file() {
                        dirs.push(d.strip_prefix(&root).expect("under root").to_path_buf());
                    }
                }
            } else {
                assert!(
                    !pattern.contains(['*', '?', '[']),
                    "tidy understands only `dir/*` member globs, not `{pattern}`"
                );
                dirs.push(PathBuf::from(pattern));
            }
        }
        let members = dirs
            .into_iter()
            .filter(|d| !exclude.contains(d))
            .filter_map(|dir| {
                let text = read(&root.join(&dir).join("Cargo.toml"))?;
                let manifest: toml::Table = toml::from_str(&text)
                    .unwrap_or_else(|e| panic!("tidy: {}/Cargo.toml: {e}", dir.display()));
                let name = manifest["package"]["name"]
                    .as_str()
                    .expect("package.name")
                    .to_owned();
                Some(Member {
                    name,
                    dir,
                    manifest,
                    text,
                })
            })
            .collect();
        let shared = ws
            .get("dependencies")
            .and_then(toml::Value::as_table)
            .cloned()
            .unwrap_or_default();
        Self { members, shared }
    }

    /// Every dependency of `m`, from every table, target-specific ones included.
    fn deps(&self, m: &Member) -> Vec<Dep> {
        const KINDS: [&str; 3] = ["dependencies", "dev-dependencies", "build-dependencies"];
        let mut tables: Vec<(String, &toml::Table)> = Vec::new();
        for kind in KINDS {
            if let Some(t) = m.manifest.get(kind).and_then(toml::Value::as_table) {
                tables.push((kind.to_owned(), t));
            }
        }
        if let Some(targets) = m.manifest.get("target").and_then(toml::Value::as_table) {
            for (cfg, t) in targets {
                for kind in KINDS {
                    if let Some(t) = t.get(kind).and_then(toml::Value::as_table) {
                        tables.push((format!("target.{cfg}.{kind}"), t));
                    }
                }
            }
        }
        let mut out = Vec::new();
        for (table, t) in tables {
            let normal = table.ends_with(".dependencies") || table == "dependencies";
            for (key, spec) in t {
                let inherited = spec.get("workspace").and_then(toml::Value::as_bool) == Some(true);
                let package = spec
                    .get("package")
                    .or_else(|| match inherited {
                        true => self.shared.get(key)?.get("package"),
                        false => None,
                    })
                    .and_then(toml::Value::as_str)
                    .unwrap_or(key);
                out.push(Dep {
                    package: package.to_owned(),
                    line: manifest_line(&m.text, &table, key),
                    table: table.clone(),
                    normal,
                });
            }
        }
        out
    }

    /// The package a file belongs to: the member whose directory holds it, else (a crate
    /// directory that has no manifest yet) the directory's name.
    fn owner_of(&self, file: &Path) -> String {
        let r = file.strip_prefix(root()).unwrap_or(file);
        self.members
            .iter()
            .filter(|m| r.starts_with(&m.dir))
            .max_by_key(|m| m.dir.components().count())
            .map(|m| m.name.clone())
            .unwrap_or_else(|| {
                let mut c = r.components().filter_map(|c| match c {
                    Component::Normal(s) => Some(s.to_string_lossy().into_owned()),
                    _ => None,
                });
                match c.next().as_deref() {
                    Some("crates") => c.next().unwrap_or_default(),
                    other => other.unwrap_or_default().to_owned(),
                }
            })
    }
}

/// The 1-based line of `key` in `[table]` (or of a `[table.key]` header); 1 when not found,
/// which only loses the line number, not the violation.
fn manifest_line(text: &str, table: &str, key: &str) -> usize {
    let lines: Vec<&str> = text.lines().collect();
    let header = format!("[{table}]");
    let sub_header = format!("[{table}.{key}]");
    if let Some(i) = lines.iter().position(|l| l.trim() == sub_header) {
        return i + 1;
    }
    let start = lines.iter().position(|l| l.trim() == header).unwrap_or(0);
    let is_key = |l: &str| {
        let l = l.trim_start();
        let rest = l
            .strip_prefix(key)
            .or_else(|| l.strip_prefix(&format!("\"{key}\"")));
        rest.is_some_and(|r| r.trim_start().starts_with(['.', '=']))
    };
    lines[start..]
        .iter()
        .position(|l| is_key(l))
        .map_or(1, |i| start + i + 1)
}

/// The heavy libraries and the one crate each may live in.
const HEAVY: [(&str, &str); 3] = [
    ("polars", "dataset"),
    ("candle", "lstmed"),
    ("plotters", "metrics"),
];

/// The crate allowed to depend on `package` (`polars`, `candle-core`, …) or to name it in code
/// (`polars`, `candle_nn`, …), if it is heavy.
fn heavy_owner(package: &str) -> Option<&'static str> {
    HEAVY.iter().find_map(|&(family, owner)| {
        let hit = package == family
            || package
                .strip_prefix(family)
                .is_some_and(|r| r.starts_with('-') || r.starts_with('_'));
        hit.then_some(owner)
    })
}

// ---------------------------------------------------------------------------------------------
// ARCHITECTURE.md's dependency table.

#[derive(Debug)]
struct Rules {
    /// The line of the `## Dependency rules` heading.
    header_line: usize,
    rows: Vec<Row>,
}

#[derive(Debug, PartialEq)]
struct Row {
    krate: String,
    deps: Vec<String>,
    line: usize,
}

/// The `| crate | depends on |` table of the `## Dependency rules` section; errors carry a
/// 1-based line.
fn parse_dependency_rules(md: &str) -> Result<Rules, Vec<(usize, String)>> {
    let lines: Vec<&str> = md.lines().collect();
    let Some(start) = lines.iter().position(|l| l.trim() == "## Dependency rules") else {
        return Err(vec![(1, "no `## Dependency rules` section".to_owned())]);
    };
    let end = lines[start + 1..]
        .iter()
        .position(|l| l.starts_with("# ") || l.starts_with("## "))
        .map_or(lines.len(), |i| start + 1 + i);
    // The first run of `|` lines in the section is the table.
    let table: Vec<(usize, &str)> = (start + 1..end)
        .map(|i| (i, lines[i].trim()))
        .skip_while(|(_, l)| !l.starts_with('|'))
        .take_while(|(_, l)| l.starts_with('|'))
        .collect();
    let here = start + 1;
    if table.len() < 2 {
        return Err(vec![(
            here,
            "the section has no `| crate | depends on |` table".into(),
        )]);
    }
    let mut errors = Vec::new();
    let header: Vec<String> = cells(table[0].1).iter().map(|c| c.to_lowercase()).collect();
    if header != ["crate", "depends on"] {
        errors.push((
            table[0].0 + 1,
            "the header must be `| crate | depends on |`".into(),
        ));
    }
    let is_rule = |c: &String| {
        let c = c.trim_matches(':');
        !c.is_empty() && c.chars().all(|ch| ch == '-')
    };
    if !cells(table[1].1).iter().all(is_rule) {
        errors.push((table[1].0 + 1, "the second line must be `|---|---|`".into()));
    }
    let mut rows = Vec::new();
    for &(i, l) in &table[2..] {
        let c = cells(l);
        let name = |s: &str| s.trim().trim_matches('`').trim().to_owned();
        if c.len() != 2 || name(&c[0]).is_empty() {
            errors.push((
                i + 1,
                format!("expected `| crate | dep, dep |`, found `{l}`"),
            ));
            continue;
        }
        let mut deps: Vec<String> = c[1]
            .split(',')
            .map(name)
            .filter(|d| !d.is_empty())
            .collect();
        let n = deps.len();
        deps.sort();
        deps.dedup();
        if deps.len() != n {
            errors.push((i + 1, "a dependency listed twice".into()));
        }
        rows.push(Row {
            krate: name(&c[0]),
            deps,
            line: i + 1,
        });
    }
    if errors.is_empty() {
        Ok(Rules {
            header_line: start + 1,
            rows,
        })
    } else {
        Err(errors)
    }
}

/// The cells of a Markdown table line, trimmed; the outer pipes are optional.
fn cells(line: &str) -> Vec<String> {
    let l = line.trim();
    let l = l.strip_prefix('|').unwrap_or(l);
    let l = l.strip_suffix('|').unwrap_or(l);
    l.split('|').map(|c| c.trim().to_owned()).collect()
}

// ---------------------------------------------------------------------------------------------
// Markdown.

#[derive(Debug, PartialEq)]
struct Link {
    line: usize,
    target: String,
}

/// Inline link and image targets (`[t](x)`, `![a](x)`) and reference definitions (`[r]: x`),
/// outside code fences and inline code.
fn extract_links(md: &str) -> Vec<Link> {
    let mut out = Vec::new();
    let mut fence: Option<(char, usize)> = None;
    for (i, raw) in md.lines().enumerate() {
        if let Some(f) = fence_of(raw) {
            match fence {
                None => fence = Some(f),
                Some((c, n)) if f.0 == c && f.1 >= n && raw.trim()[f.1..].trim().is_empty() => {
                    fence = None;
                }
                Some(_) => {}
            }
            continue;
        }
        if fence.is_some() {
            continue;
        }
        let line = strip_inline_code(raw);
        let indent = line.len() - line.trim_start().len();
        if indent <= 3
            && let Some(rest) = line.trim_start().strip_prefix('[')
            && let Some(close) = rest.find("]:")
            && rest.find(']') == Some(close)
        {
            let target = rest[close + 2..].split_whitespace().next().unwrap_or("");
            let target = target.trim_start_matches('<').trim_end_matches('>');
            if !target.is_empty() {
                out.push(Link {
                    line: i + 1,
                    target: target.to_owned(),
                });
            }
            continue;
        }
        let mut from = 0;
        while let Some(p) = line[from..].find("](") {
            let start = from + p + 2;
            let (target, len) = link_destination(&line[start..]);
            if !target.is_empty() {
                out.push(Link {
                    line: i + 1,
                    target,
                });
            }
            from = start + len;
        }
    }
    out
}

/// `(char, run length)` if the line opens or closes a code fence.
fn fence_of(line: &str) -> Option<(char, usize)> {
    let indent = line.len() - line.trim_start().len();
    let t = line.trim_start();
    let c = t.chars().next().filter(|c| *c == '`' || *c == '~')?;
    let n = t.chars().take_while(|x| *x == c).count();
    (indent <= 3 && n >= 3).then_some((c, n))
}

/// The line with every inline code span (and its backticks) blanked to spaces.
fn strip_inline_code(line: &str) -> String {
    let b = line.as_bytes();
    let mut out = line.as_bytes().to_vec();
    let run_at = |i: usize| b[i..].iter().take_while(|&&c| c == b'`').count();
    let mut i = 0;
    while i < b.len() {
        if b[i] != b'`' {
            i += 1;
            continue;
        }
        let n = run_at(i);
        // The span closes at the next run of exactly n backticks; an unclosed run is literal.
        let mut j = i + n;
        let mut close = None;
        while j < b.len() {
            if b[j] == b'`' {
                let m = run_at(j);
                if m == n {
                    close = Some(j + m);
                    break;
                }
                j += m;
            } else {
                j += 1;
            }
        }
        match close {
            Some(end) => {
                out[i..end].fill(b' ');
                i = end;
            }
            None => i += n,
        }
    }
    // Only ASCII bytes were replaced, by ASCII: still UTF-8, and the same length.
    String::from_utf8(out).expect("blanking whole ASCII runs keeps UTF-8")
}

/// The destination at the start of `s` (just after `](`) and the bytes it spans: `<…>`, or up
/// to whitespace (a title follows) or the `)` that closes the link.
fn link_destination(s: &str) -> (String, usize) {
    let lead = s.len() - s.trim_start().len();
    let t = &s[lead..];
    if let Some(inner) = t.strip_prefix('<') {
        return match inner.find('>') {
            Some(e) => (inner[..e].to_owned(), lead + e + 2),
            None => (String::new(), lead),
        };
    }
    let mut depth = 0usize;
    for (i, c) in t.char_indices() {
        match c {
            '(' => depth += 1,
            ')' if depth == 0 => return (t[..i].to_owned(), lead + i),
            ')' => depth -= 1,
            c if c.is_whitespace() => return (t[..i].to_owned(), lead + i),
            _ => {}
        }
    }
    (t.to_owned(), s.len())
}

/// Checks one link target of `from`; `slugs_of` caches each Markdown file's anchors.
fn check_link(
    from: &Path,
    target: &str,
    slugs_of: &mut HashMap<PathBuf, Vec<String>>,
) -> Result<(), String> {
    let has_scheme = target
        .split_once(':')
        .is_some_and(|(s, _)| !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric()));
    if has_scheme || target.starts_with("//") {
        return Ok(()); // http(s), mailto, …: not ours to check offline
    }
    let (path, anchor) = target.split_once('#').unwrap_or((target, ""));
    let path = path.split_once('?').map_or(path, |(p, _)| p);
    let file = if path.is_empty() {
        from.to_path_buf()
    } else if let Some(abs) = path.strip_prefix('/') {
        root().join(percent_decode(abs))
    } else {
        from.parent()
            .expect("a file has a parent")
            .join(percent_decode(path))
    };
    if !file.exists() {
        return Err(format!("no such file {}", rel(&normalize(&file))));
    }
    if anchor.is_empty() || file.extension().is_none_or(|e| e != "md") {
        return Ok(());
    }
    let slugs = slugs_of
        .entry(file.clone())
        .or_insert_with(|| heading_slugs(&read(&file).unwrap_or_default()));
    if slugs.iter().any(|s| s == anchor) {
        Ok(())
    } else {
        Err(format!(
            "no heading in {} has the anchor `#{anchor}`",
            rel(&normalize(&file))
        ))
    }
}

/// `a/b/../c` → `a/c`, for messages only.
fn normalize(p: &Path) -> PathBuf {
    let mut out = PathBuf::new();
    for c in p.components() {
        match c {
            Component::ParentDir => {
                out.pop();
            }
            Component::CurDir => {}
            c => out.push(c),
        }
    }
    out
}

fn percent_decode(s: &str) -> String {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = if b[i] == b'%' {
            b.get(i + 1..i + 3)
                .and_then(|h| std::str::from_utf8(h).ok())
                .and_then(|h| u8::from_str_radix(h, 16).ok())
        } else {
            None
        };
        match hex {
            Some(byte) => {
                out.push(byte);
                i += 3;
            }
            None => {
                out.push(b[i]);
                i += 1;
            }
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The anchors GitHub gives the ATX headings of a document, in order (outside code fences;
/// setext headings are not recognised, the docs do not use them).
fn heading_slugs(md: &str) -> Vec<String> {
    let mut seen: HashMap<String, usize> = HashMap::new();
    let mut out = Vec::new();
    let mut fence: Option<(char, usize)> = None;
    for line in md.lines() {
        if let Some(f) = fence_of(line) {
            match fence {
                None => fence = Some(f),
                Some((c, n)) if f.0 == c && f.1 >= n => fence = None,
                Some(_) => {}
            }
            continue;
        }
        if fence.is_some() {
            continue;
        }
        let Some(text) = atx_heading(line) else {
            continue;
        };
        // github-slugger: a taken slug gets `-1`, `-2`, … and the result is taken in turn.
        let base = slug(&heading_text(text));
        let mut s = base.clone();
        while seen.contains_key(&s) {
            let n = seen.get_mut(&base).expect("base was taken first");
            *n += 1;
            s = format!("{base}-{n}");
        }
        seen.insert(s.clone(), 0);
        out.push(s);
    }
    out
}

/// The raw text of an ATX heading line (`## Text ##` → `Text`).
fn atx_heading(line: &str) -> Option<&str> {
    let indent = line.len() - line.trim_start_matches(' ').len();
    let t = &line[indent..];
    let level = t.chars().take_while(|c| *c == '#').count();
    if indent > 3 || level == 0 || level > 6 {
        return None;
    }
    let rest = &t[level..];
    if !(rest.is_empty() || rest.starts_with([' ', '\t'])) {
        return None;
    }
    let rest = rest.trim();
    // An optional closing run of `#`, if set off by a space (or the whole text).
    let closed = rest.trim_end_matches('#');
    let rest = if closed.is_empty() || closed.ends_with([' ', '\t']) {
        closed
    } else {
        rest
    };
    Some(rest.trim())
}

/// Heading text as rendered, near enough for a slug: code spans keep their content, links keep
/// their text (the destination goes). Emphasis markers are punctuation the slug drops anyway.
fn heading_text(raw: &str) -> String {
    let masked = strip_inline_code(raw);
    let mut out = String::new();
    let mut i = 0;
    while i < raw.len() {
        if masked[i..].starts_with("](") {
            let (_, len) = link_destination(&masked[i + 2..]);
            let close = i + 2 + len;
            i = if masked[close..].starts_with(')') {
                close + 1
            } else {
                close
            };
            continue;
        }
        let c = raw[i..].chars().next().expect("in bounds");
        if c != '`' {
            out.push(c);
        }
        i += c.len_utf8();
    }
    out
}

/// GitHub's anchor for a heading's text: lowercase; letters, digits, `-` and `_` kept (any
/// script); each space becomes `-`; everything else dropped.
fn slug(text: &str) -> String {
    text.trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            '-' | '_' => Some(c),
            c if c.is_alphanumeric() => Some(c),
            _ => None,
        })
        .collect()
}

// ---------------------------------------------------------------------------------------------
// Rust source.

/// `src` with comments and string, byte-string, raw-string and char literals blanked to spaces,
/// newlines kept, so line numbers still hold and only code is left to search.
fn code_only(src: &str) -> String {
    let s: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let blank = |out: &mut String, c: char| out.push(if c == '\n' { '\n' } else { ' ' });
    let mut i = 0;
    while i < s.len() {
        let c = s[i];
        let next = s.get(i + 1).copied();
        if c == '/' && next == Some('/') {
            while i < s.len() && s[i] != '\n' {
                out.push(' ');
                i += 1;
            }
        } else if c == '/' && next == Some('*') {
            let mut depth = 0;
            while i < s.len() {
                if s[i] == '/' && s.get(i + 1) == Some(&'*') {
                    depth += 1;
                    out.push_str("  ");
                    i += 2;
                } else if s[i] == '*' && s.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    out.push_str("  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    blank(&mut out, s[i]);
                    i += 1;
                }
            }
        } else if c == '"' {
            out.push('"');
            i += 1;
            while i < s.len() && s[i] != '"' {
                if s[i] == '\\' && i + 1 < s.len() {
                    out.push(' ');
                    i += 1;
                }
                blank(&mut out, s[i]);
                i += 1;
            }
            if i < s.len() {
                out.push('"');
                i += 1;
            }
        } else if c == '\'' {
            // A char literal ('x', '\n', '\u{..}', '"'), else a lifetime or label.
            let end = if next == Some('\\') {
                (i + 3..s.len()).find(|&j| s[j] == '\'')
            } else if s.get(i + 2) == Some(&'\'') {
                Some(i + 2)
            } else {
                None
            };
            match end {
                Some(e) => {
                    out.push('\'');
                    (i + 1..e).for_each(|j| blank(&mut out, s[j]));
                    out.push('\'');
                    i = e + 1;
                }
                None => {
                    out.push('\'');
                    i += 1;
                }
            }
        } else if c.is_alphanumeric() || c == '_' {
            let start = i;
            while i < s.len() && (s[i].is_alphanumeric() || s[i] == '_') {
                i += 1;
            }
            let word: String = s[start..i].iter().collect();
            out.push_str(&word);
            // A raw string: r"…", r#"…"#, br"…", cr"…" (but not a raw identifier r#type).
            if matches!(word.as_str(), "r" | "br" | "cr") {
                let hashes = s[i..].iter().take_while(|&&h| h == '#').count();
                if s.get(i + hashes) == Some(&'"') {
                    let close: Vec<char> = std::iter::once('"')
                        .chain(std::iter::repeat_n('#', hashes))
                        .collect();
                    (0..=hashes).for_each(|_| out.push(' '));
                    i += hashes + 1;
                    while i < s.len() && !s[i..].starts_with(&close) {
                        blank(&mut out, s[i]);
                        i += 1;
                    }
                    let n = close.len().min(s.len() - i);
                    (0..n).for_each(|_| out.push(' '));
                    i += n;
                }
            }
        } else {
            out.push(c);
            i += 1;
        }
    }
    out
}

/// Identifiers of `code` with their 1-based line and byte range.
fn idents(code: &str) -> Vec<(usize, usize, usize)> {
    let is_id = |c: char| c.is_alphanumeric() || c == '_';
    let mut out = Vec::new();
    let mut line = 1;
    let mut start: Option<usize> = None;
    for (i, c) in code.char_indices() {
        if is_id(c) {
            start.get_or_insert(i);
            continue;
        }
        if let Some(st) = start.take() {
            out.push((line, st, i));
        }
        if c == '\n' {
            line += 1;
        }
    }
    if let Some(st) = start {
        out.push((line, st, code.len()));
    }
    // A number is not an identifier.
    out.retain(|&(_, st, _)| !code[st..].starts_with(|c: char| c.is_ascii_digit()));
    out
}

/// `(line, name)` of each identifier used as a crate root: `name::…` not itself after `::`,
/// `use name;` or `extern crate name`.
fn crate_paths(code: &str, wanted: impl Fn(&str) -> bool) -> Vec<(usize, String)> {
    let ids = idents(code);
    let mut out = Vec::new();
    for (k, &(line, st, en)) in ids.iter().enumerate() {
        let name = &code[st..en];
        if !wanted(name) {
            continue;
        }
        let before = code[..st].trim_end();
        let after = code[en..].trim_start();
        let prev_word = k
            .checked_sub(1)
            .map(|p| ids[p])
            .filter(|&(_, _, pe)| code[pe..st].trim().is_empty())
            .map(|(_, ps, pe)| &code[ps..pe]);
        let as_root = after.starts_with("::") && !before.ends_with("::");
        if as_root || matches!(prev_word, Some("use" | "crate")) {
            out.push((line, name.to_owned()));
        }
    }
    out
}

/// `(line, name)` of each `todo!`, `unimplemented!` and `dbg!` invocation.
fn debug_macros(code: &str) -> Vec<(usize, String)> {
    idents(code)
        .into_iter()
        .filter_map(|(line, st, en)| {
            let name = &code[st..en];
            let after = code[en..].trim_start();
            let bang = after.starts_with('!') && !after.starts_with("!=");
            (bang && matches!(name, "todo" | "unimplemented" | "dbg"))
                .then(|| (line, name.to_owned()))
        })
        .collect()
}

/// `(line, return type)` of each `fn check` whose return type is `Result<()>` or
/// `Result<(), E>` (under any path: `io::Result<()>` too).
fn unit_checks(code: &str) -> Vec<(usize, String)> {
    let ids = idents(code);
    let mut out = Vec::new();
    for w in ids.windows(2) {
        let [(line, f0, f1), (_, c0, c1)] = [w[0], w[1]];
        if &code[f0..f1] != "fn" || &code[c0..c1] != "check" || !code[f1..c0].trim().is_empty() {
            continue;
        }
        if !code[c1..].trim_start().starts_with(['(', '<']) {
            continue;
        }
        let sig_end = code[c1..].find(['{', ';']).map_or(code.len(), |e| c1 + e);
        let sig = &code[c1..sig_end];
        let Some(arrow) = sig.find("->") else {
            continue;
        };
        let ret = sig[arrow + 2..].split(" where").next().unwrap_or("").trim();
        if returns_unit_result(ret) {
            out.push((line, ret.split_whitespace().collect::<Vec<_>>().join(" ")));
        }
    }
    out
}

fn returns_unit_result(ret: &str) -> bool {
    let r: String = ret.chars().filter(|c| !c.is_whitespace()).collect();
    let Some(p) = r.find("Result<") else {
        return false;
    };
    let prefix_is_path = p == 0 || r[..p].ends_with("::");
    let args = &r[p + "Result<".len()..];
    prefix_is_path && (args.starts_with("()>") || args.starts_with("(),"))
}

/// `(line, type)` of each `impl … Deref for T` or `DerefMut for T` where `T` ends in `Config`
/// or `Params`.
fn config_derefs(code: &str) -> Vec<(usize, String)> {
    let ids = idents(code);
    let mut out = Vec::new();
    for w in ids.windows(3) {
        let [(line, d0, d1), (_, f0, f1), (_, t0, _)] = [w[0], w[1], w[2]];
        let gap_blank = code[d1..f0].trim().is_empty();
        if !matches!(&code[d0..d1], "Deref" | "DerefMut") || &code[f0..f1] != "for" || !gap_blank {
            continue;
        }
        if !code[f1..t0].trim().is_empty() {
            continue; // `Deref for<'a> …`, a bound, not an impl
        }
        let path: String = code[t0..]
            .chars()
            .take_while(|c| c.is_alphanumeric() || *c == '_' || *c == ':')
            .collect();
        let ty = path.rsplit("::").next().unwrap_or("");
        if ty.ends_with("Config") || ty.ends_with("Params") {
            out.push((line, ty.to_owned()));
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// The helpers' own tests.

#[test]
fn slugs_follow_github() {
    assert_eq!(slug("Bird's-eye view"), "birds-eye-view");
    assert_eq!(
        slug("Closed loop: how it fails, and what helps"),
        "closed-loop-how-it-fails-and-what-helps"
    );
    assert_eq!(slug("A  B"), "a--b");
    assert_eq!(slug("snake_case & Co."), "snake_case--co");
    assert_eq!(slug("Größe über Ω"), "größe-über-ω");
    assert_eq!(
        slug(&heading_text(
            "Verification (`cargo test -p lstmed --release`, about a second)"
        )),
        "verification-cargo-test--p-lstmed---release-about-a-second"
    );
    assert_eq!(slug(&heading_text("`train_log.csv`")), "train_logcsv");
    assert_eq!(
        slug(&heading_text("See [the docs](a.md#x) now")),
        "see-the-docs-now"
    );
}

#[test]
fn heading_slugs_number_duplicates_and_skip_fences() {
    let md = "# Title\n## Speed\n### Speed ###\n```sh\n# not a heading\n```\n## Speed-1\n\
              ## Speed\n#nospace\n    #### indented four is code\n";
    assert_eq!(
        heading_slugs(md),
        ["title", "speed", "speed-1", "speed-1-1", "speed-2"]
    );
    assert_eq!(atx_heading("## Closing #s ##"), Some("Closing #s"));
    assert_eq!(atx_heading("## C#"), Some("C#"));
    assert_eq!(atx_heading("#hashtag"), None);
}

#[test]
fn dependency_table_parses() {
    let md = "# A\n\n## Dependency rules\n\nSome words.\n\n| crate | depends on |\n|---|---|\n\
              | traces | |\n| edm | traces, `calibrate` |\n\n| other | table |\n## Next\n| x | y |\n";
    let rules = parse_dependency_rules(md).expect("parses");
    assert_eq!(rules.header_line, 3);
    assert_eq!(
        rules.rows,
        [
            Row {
                krate: "traces".into(),
                deps: vec![],
                line: 9
            },
            Row {
                krate: "edm".into(),
                deps: vec!["calibrate".into(), "traces".into()],
                line: 10
            },
        ]
    );
    let missing = parse_dependency_rules("# A\n## Code map\n").unwrap_err();
    assert_eq!(
        missing,
        [(1, "no `## Dependency rules` section".to_owned())]
    );
    let bad = "## Dependency rules\n| crate | uses |\n|---|---|\n| a | b | c |\n";
    let lines: Vec<usize> = parse_dependency_rules(bad)
        .unwrap_err()
        .iter()
        .map(|e| e.0)
        .collect();
    assert_eq!(lines, [2, 4]);
}

#[test]
fn links_are_found_outside_code() {
    let md = "See [a](docs/a.md) and ![img](img/x.png \"title\").\n\
              `[not](inline.md)` but [yes](b.md#sec) and [p](c_(1).md).\n\
              ```\n[fenced](no.md)\n```\n\
              ~~~~\n```\n[still fenced](no.md)\n~~~~\n\
              [ref]: <refs/r.md>\n\
              [web](https://example.com) [self](#top)\n";
    let links = extract_links(md);
    let got: Vec<(usize, &str)> = links.iter().map(|l| (l.line, l.target.as_str())).collect();
    assert_eq!(
        got,
        [
            (1, "docs/a.md"),
            (1, "img/x.png"),
            (2, "b.md#sec"),
            (2, "c_(1).md"),
            (10, "refs/r.md"),
            (11, "https://example.com"),
            (11, "#top"),
        ]
    );
    assert_eq!(strip_inline_code("a ``b ` c`` d `e"), "a           d `e");
}

#[test]
fn links_resolve_against_the_tree() {
    let readme = root().join("README.md");
    let mut cache = HashMap::new();
    let mut check = |t: &str| check_link(&readme, t, &mut cache);
    assert_eq!(check("ARCHITECTURE.md"), Ok(()));
    assert_eq!(check("ARCHITECTURE.md#code-map"), Ok(()));
    assert_eq!(check("#set-up-and-run"), Ok(()));
    assert_eq!(check("https://example.com/missing"), Ok(()));
    assert!(check("ARCHITECTURE.md#no-such-heading").is_err());
    assert!(check("docs/no-such-file.md").is_err());
}

#[test]
fn lexer_blanks_comments_and_literals() {
    let src = "let a = \"todo!()\"; // dbg!(x)\n/* outer /* inner */ still */ b\n\
               let c = '\"'; let d = '\\''; fn f<'a>(x: &'a str) {}\n\
               let e = r#\"anyhow::x \"quoted\" \"#; let r#type = 1;\n";
    let code = code_only(src);
    assert_eq!(code.lines().count(), src.lines().count());
    assert!(!code.contains("todo") && !code.contains("dbg") && !code.contains("inner"));
    assert!(!code.contains("anyhow") && !code.contains("quoted"));
    assert!(code.contains(" b\n") && code.contains("fn f<'a>(x: &'a str)"));
    assert!(code.contains("let r#type = 1;"));
}

#[test]
fn source_patterns_are_found() {
    let code = code_only(
        "use anyhow::Context;\nfn f() -> anyhow::Result<()> { todo!() }\nuse crate::anyhow::x;\n\
         extern crate polars;\nlet x = y.dbg != 1; dbg !(z);\n",
    );
    let roots = crate_paths(&code, |i| i == "anyhow" || i == "polars");
    assert_eq!(
        roots,
        [
            (1, "anyhow".into()),
            (2, "anyhow".into()),
            (4, "polars".into())
        ]
    );
    assert_eq!(debug_macros(&code), [(2, "todo".into()), (5, "dbg".into())]);
    assert_eq!(heavy_owner("candle-nn"), Some("lstmed"));
    assert_eq!(heavy_owner("polars_core"), Some("dataset"));
    assert_eq!(heavy_owner("polarsx"), None);

    let checks = code_only(
        "pub fn check(&self) -> Result<(), E> {}\nfn check(&self)\n  -> io::Result< () > {}\n\
         pub fn check(&self) -> Result<Checked, E> {}\nfn check_all() -> Result<(), E> {}\n\
         fn check<T>(t: T) -> Result<(), E> where T: Copy {}\n",
    );
    let lines: Vec<usize> = unit_checks(&checks).iter().map(|c| c.0).collect();
    assert_eq!(lines, [1, 2, 6]);
    assert!(!returns_unit_result("Result<Vec<()>, E>"));
    assert!(!returns_unit_result("MyResult<()>"));

    let derefs = code_only(
        "impl std::ops::Deref for LstmedConfig {}\nimpl<T> DerefMut for a::EdmParams<T> {}\n\
         impl Deref for Wrapper {}\nfn f<T: Deref>() where for<'a> T: Fn() {}\n",
    );
    assert_eq!(
        config_derefs(&derefs),
        [(1, "LstmedConfig".into()), (2, "EdmParams".into())]
    );
}
