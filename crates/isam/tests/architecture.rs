//! The modules of `crates/isam/src` form layers that point one way, with no circle.
//!
//! Every `.rs` file under `src/` (but `lib.rs`, the root) belongs to its top-level module
//! (`src/foo.rs` or `src/foo/**`). Its `crate::` references in code (`use crate::x::..`,
//! `use crate::{a, b::c}` groups, `pub use`, inline `crate::x::y` paths) are its imports; comments
//! (`//`, `//!`, `///`, `/* */`, so doc links too) and string literals are ignored. A root
//! re-export (`crate::Isam`, `crate::Error`, from `pub use solver::{.., Isam, ..}` in lib.rs) counts
//! as an import of the module it re-exports.
//!
//! The rule: a module imports only modules of strictly lower layers ([`LAYERS`]), so the graph has
//! no cycle; every top-level module present must be placed in the table. All violations are
//! collected and reported at once (file, line and the import). Show the graph with
//! `scripts/module-graph.sh` (this test with `--nocapture`).

use std::collections::{BTreeMap, BTreeSet, VecDeque};
use std::path::{Path, PathBuf};

/// The intended layers of the top-level modules, bottom up. A module may import only modules of a
/// strictly lower layer. Modules listed here need not exist yet (`registry`).
const LAYERS: &[(&str, usize)] = &[
    ("testing", 0),
    ("key", 0),
    ("error", 1),
    ("files", 2),
    ("geometry", 2),
    ("sparse", 2),
    ("ordering", 3),
    ("noise", 3),
    ("values", 3),
    ("factors", 4),
    ("registry", 5),
    ("solver", 6),
    ("io", 7),
    ("covariance", 7),
    ("evaluation", 7),
    ("simulation", 7),
    ("initialization", 7),
    ("association", 8),
    ("runner", 9),
];

/// Modules held to a stricter rule than their layer: the only modules they may import. `sparse`
/// holds rows, columns and numbers only (architecture issue).
/// (`testing`, the seeded generator, is imported by sparse's unit tests only.)
const ONLY: &[(&str, &[&str])] = &[("sparse", &["error", "testing"])];

fn layer(module: &str) -> Option<usize> {
    LAYERS.iter().find(|(m, _)| *m == module).map(|&(_, l)| l)
}

// ---------------------------------------------------------------------------------------------
// Parsing.

/// One `crate::` reference in code.
#[derive(Clone, Debug, PartialEq)]
struct Reference {
    /// 1-based line of the referenced name.
    line: usize,
    /// The first path segment after `crate::` (a module, or a name the root re-exports).
    name: String,
    /// The path as written, whitespace removed (`crate::factors::Linearization`).
    text: String,
}

fn is_ident(c: char) -> bool {
    c.is_alphanumeric() || c == '_'
}

/// The source with comments and the contents of string and char literals replaced by spaces;
/// newlines are kept, so line numbers stay right.
fn strip(src: &str) -> String {
    let c: Vec<char> = src.chars().collect();
    let mut out = String::with_capacity(src.len());
    let blank = |out: &mut String, ch: char| out.push(if ch == '\n' { '\n' } else { ' ' });
    let mut i = 0;
    while i < c.len() {
        let prev_ident = i > 0 && is_ident(c[i - 1]);
        if c[i] == '/' && c.get(i + 1) == Some(&'/') {
            while i < c.len() && c[i] != '\n' {
                out.push(' ');
                i += 1;
            }
        } else if c[i] == '/' && c.get(i + 1) == Some(&'*') {
            // Block comments nest in Rust.
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && c.get(i + 1) == Some(&'*') {
                    depth += 1;
                    out.push_str("  ");
                    i += 2;
                } else if c[i] == '*' && c.get(i + 1) == Some(&'/') {
                    depth -= 1;
                    out.push_str("  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            }
        } else if c[i] == 'r' && !prev_ident && matches!(c.get(i + 1), Some('"') | Some('#')) {
            // Raw string r"..", r#".."#, or an identifier starting with r followed by `#`?
            let mut j = i + 1;
            while c.get(j) == Some(&'#') {
                j += 1;
            }
            if c.get(j) != Some(&'"') {
                out.push(c[i]);
                i += 1;
                continue;
            }
            let hashes = j - i - 1;
            out.push('r');
            for _ in 0..=hashes {
                out.push(' ');
            }
            i = j + 1;
            while i < c.len() {
                if c[i] == '"' && (0..hashes).all(|h| c.get(i + 1 + h) == Some(&'#')) {
                    for _ in 0..=hashes {
                        out.push(' ');
                    }
                    i += 1 + hashes;
                    break;
                }
                blank(&mut out, c[i]);
                i += 1;
            }
        } else if c[i] == '"' {
            out.push(' ');
            i += 1;
            while i < c.len() {
                if c[i] == '\\' {
                    blank(&mut out, c[i]);
                    if let Some(&n) = c.get(i + 1) {
                        blank(&mut out, n);
                    }
                    i += 2;
                } else if c[i] == '"' {
                    out.push(' ');
                    i += 1;
                    break;
                } else {
                    blank(&mut out, c[i]);
                    i += 1;
                }
            }
        } else if c[i] == '\'' {
            // A char literal ('x', '\n', '\''), else a lifetime or label ('a).
            if c.get(i + 1) == Some(&'\\') {
                let mut j = i + 3;
                while j < c.len() && c[j] != '\'' {
                    j += 1;
                }
                for _ in i..=j.min(c.len() - 1) {
                    out.push(' ');
                }
                i = j + 1;
            } else if c.get(i + 2) == Some(&'\'') {
                out.push_str("   ");
                i += 3;
            } else {
                out.push('\'');
                i += 1;
            }
        } else {
            out.push(c[i]);
            i += 1;
        }
    }
    out
}

/// The `crate::` references of a source file (after [`strip`]).
fn references(src: &str) -> Vec<Reference> {
    let s: Vec<char> = strip(src).chars().collect();
    let line_at = |pos: usize| 1 + s[..pos].iter().filter(|&&ch| ch == '\n').count();
    let skip_ws = |mut i: usize| {
        while i < s.len() && s[i].is_whitespace() {
            i += 1;
        }
        i
    };
    let ident_at = |i: usize| -> String { s[i..].iter().take_while(|&&ch| is_ident(ch)).collect() };
    let mut out = Vec::new();
    let mut i = 0;
    while i + 5 <= s.len() {
        let word: String = s[i..i + 5].iter().collect();
        let before_ok = i == 0 || !(is_ident(s[i - 1]) || s[i - 1] == '$');
        let after_ok = s.get(i + 5).map_or(true, |&ch| !is_ident(ch));
        if word != "crate" || !before_ok || !after_ok {
            i += 1;
            continue;
        }
        let mut j = skip_ws(i + 5);
        if !(s.get(j) == Some(&':') && s.get(j + 1) == Some(&':')) {
            i += 5; // `pub(crate)`, `crate` as a path end, ...
            continue;
        }
        j = skip_ws(j + 2);
        if s.get(j) == Some(&'{') {
            // A group: the first segment of each top-level item.
            let mut depth = 0usize;
            let mut item_start = j + 1;
            let mut k = j;
            while k < s.len() {
                match s[k] {
                    '{' => depth += 1,
                    '}' | ',' if depth == 1 => {
                        let start = skip_ws(item_start);
                        let name = ident_at(start);
                        if !name.is_empty() && name != "self" {
                            let text: String = s[start..k].iter().filter(|ch| !ch.is_whitespace()).collect();
                            out.push(Reference { line: line_at(start), name, text: format!("crate::{text}") });
                        }
                        item_start = k + 1;
                        if s[k] == '}' {
                            break;
                        }
                    }
                    '}' => depth -= 1,
                    _ => {}
                }
                k += 1;
            }
            i = k.max(i + 5);
        } else {
            let name = ident_at(j);
            if !name.is_empty() {
                // The path as written: identifiers joined by `::`, up to a group or an end.
                let mut k = j;
                while k < s.len() && (is_ident(s[k]) || s[k] == ':') {
                    k += 1;
                }
                let text: String = s[j..k].iter().collect();
                out.push(Reference { line: line_at(j), name, text: format!("crate::{}", text.trim_end_matches(':')) });
            }
            i = j.max(i + 5);
        }
    }
    out
}

/// Names the root re-exports (`pub use solver::{Isam, ..};` in lib.rs) and the module of each.
fn root_reexports(lib: &str) -> BTreeMap<String, String> {
    let mut out = BTreeMap::new();
    for stmt in strip(lib).split(';') {
        // One statement, whitespace normalized; attributes or a preceding item may come first.
        let stmt = format!(" {}", stmt.split_whitespace().collect::<Vec<_>>().join(" ").replace(" ::", "::").replace(":: ", "::"));
        let Some(at) = stmt.find(" pub use ").or_else(|| stmt.find("]pub use ")) else { continue };
        let rest = stmt[at + " pub use ".len()..].trim();
        let rest = rest.trim_start_matches("crate::").trim_start_matches("self::");
        let Some((module, items)) = rest.split_once("::") else { continue };
        let items = items.trim().trim_start_matches('{').trim_end_matches('}');
        for item in items.split(',').map(str::trim).filter(|x| !x.is_empty()) {
            let name = match item.split_once(" as ") {
                Some((_, alias)) => alias.trim(),
                None => item.rsplit("::").next().unwrap(),
            };
            out.insert(name.to_string(), module.to_string());
        }
    }
    out
}

/// The modules lib.rs declares (`mod x;`, `pub mod x;`, `pub(crate) mod x;`).
fn declared_modules(lib: &str) -> BTreeSet<String> {
    let s = strip(lib);
    let words: Vec<&str> = s.split(|ch: char| !is_ident(ch) && ch != ';').filter(|w| !w.is_empty()).collect();
    let mut out = BTreeSet::new();
    for w in words.windows(2) {
        // `mod x;` only: an inline `mod x { .. }` has no file of its own.
        if let (true, Some(name)) = (w[0] == "mod", w[1].strip_suffix(';')) {
            out.insert(name.to_string());
        }
    }
    out
}

// ---------------------------------------------------------------------------------------------
// The graph and its checks.

/// A reference of a file, resolved to its top-level module.
#[derive(Clone, Debug)]
struct Import {
    file: String,
    from: String,
    to: String,
    line: usize,
    text: String,
}

struct Scan {
    /// Top-level modules present under src/ (from the files).
    modules: BTreeSet<String>,
    imports: Vec<Import>,
    /// References that resolve to no module: `file:line: path`.
    unresolved: Vec<String>,
    files: usize,
}

impl Scan {
    /// module -> the modules it imports (itself excluded).
    fn graph(&self) -> BTreeMap<String, BTreeSet<String>> {
        let mut g: BTreeMap<String, BTreeSet<String>> = self.modules.iter().map(|m| (m.clone(), BTreeSet::new())).collect();
        for imp in &self.imports {
            if imp.from != imp.to {
                g.entry(imp.from.clone()).or_default().insert(imp.to.clone());
            }
        }
        g
    }
    fn site(&self, from: &str, to: &str) -> String {
        let imp = self.imports.iter().find(|i| i.from == from && i.to == to).unwrap();
        format!("{}:{}: {}", imp.file, imp.line, imp.text)
    }
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    let mut entries: Vec<_> = std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())).map(|e| e.unwrap().path()).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|e| e == "rs") {
            out.push(p);
        }
    }
}

/// The top-level module of a path relative to src/ (`foo.rs`, `foo/..` -> foo); None for lib.rs.
fn module_of(rel: &Path) -> Option<String> {
    let first = rel.components().next()?.as_os_str().to_str()?.to_string();
    if rel.components().count() == 1 {
        let stem = first.strip_suffix(".rs")?;
        (stem != "lib").then(|| stem.to_string())
    } else {
        Some(first)
    }
}

/// Resolve the references of files (relative path, source) given the root re-exports.
fn resolve(files: &[(String, String)], reexports: &BTreeMap<String, String>) -> Scan {
    let modules: BTreeSet<String> = files.iter().filter_map(|(f, _)| module_of(Path::new(f))).collect();
    let mut scan = Scan { modules, imports: Vec::new(), unresolved: Vec::new(), files: files.len() };
    for (file, src) in files {
        let Some(from) = module_of(Path::new(file)) else { continue };
        for r in references(src) {
            let to = if scan.modules.contains(&r.name) { Some(r.name.clone()) } else { reexports.get(&r.name).cloned() };
            match to {
                Some(to) => scan.imports.push(Import { file: format!("src/{file}"), from: from.clone(), to, line: r.line, text: r.text }),
                None => scan.unresolved.push(format!("src/{file}:{}: {}", r.line, r.text)),
            }
        }
    }
    scan
}

fn scan_crate() -> (Scan, BTreeSet<String>) {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut paths = Vec::new();
    rs_files(&src, &mut paths);
    let lib = std::fs::read_to_string(src.join("lib.rs")).expect("src/lib.rs");
    let files: Vec<(String, String)> = paths
        .iter()
        .map(|p| {
            let rel = p.strip_prefix(&src).unwrap().to_str().unwrap().replace('\\', "/");
            (rel, std::fs::read_to_string(p).unwrap())
        })
        .collect();
    (resolve(&files, &root_reexports(&lib)), declared_modules(&lib))
}

/// One cycle per strongly connected component of more than one module (`a -> b -> a`).
fn cycles(g: &BTreeMap<String, BTreeSet<String>>) -> Vec<Vec<String>> {
    let reach = |start: &str| -> BTreeSet<String> {
        let mut seen = BTreeSet::new();
        let mut queue: VecDeque<&str> = VecDeque::from([start]);
        while let Some(m) = queue.pop_front() {
            for n in g.get(m).into_iter().flatten() {
                if seen.insert(n.clone()) {
                    queue.push_back(n);
                }
            }
        }
        seen
    };
    let reaches: BTreeMap<&String, BTreeSet<String>> = g.keys().map(|m| (m, reach(m))).collect();
    let mut done = BTreeSet::new();
    let mut out = Vec::new();
    for m in g.keys() {
        if done.contains(m) || !reaches[m].contains(m) {
            continue;
        }
        let scc: BTreeSet<String> = g.keys().filter(|n| reaches[m].contains(*n) && reaches[*n].contains(m)).cloned().collect();
        done.extend(scc.iter().cloned());
        // The shortest way back to m inside its component (breadth first).
        let mut parent: BTreeMap<String, String> = BTreeMap::new();
        let mut queue = VecDeque::from([m.clone()]);
        'bfs: while let Some(a) = queue.pop_front() {
            for b in g.get(&a).into_iter().flatten().filter(|b| scc.contains(*b)) {
                if b == m {
                    // a, parent(a), ..., m, reversed: m -> ... -> a, then back to m.
                    let mut path = vec![a.clone()];
                    let mut cur = a.clone();
                    while &cur != m {
                        cur = parent[&cur].clone();
                        path.push(cur.clone());
                    }
                    path.reverse();
                    path.push(m.clone());
                    out.push(path);
                    break 'bfs;
                }
                if !parent.contains_key(b) {
                    parent.insert(b.clone(), a.clone());
                    queue.push_back(b.clone());
                }
            }
        }
    }
    out
}

/// The imports that break the layer rule (to a module of the same or a higher layer).
fn layer_violations(scan: &Scan) -> Vec<String> {
    let mut out = Vec::new();
    for imp in &scan.imports {
        if imp.from == imp.to {
            continue;
        }
        if let (Some(lf), Some(lt)) = (layer(&imp.from), layer(&imp.to)) {
            if lt >= lf {
                out.push(format!("{}:{}: {} ({} is layer {lf}, {} is layer {lt})", imp.file, imp.line, imp.text, imp.from, imp.to));
            }
        }
    }
    out
}

fn format_graph(scan: &Scan) -> String {
    let mut s = String::from("module import graph of crates/isam/src (module [layer] -> modules it imports):\n");
    for (m, deps) in scan.graph() {
        let l = layer(&m).map_or("?".to_string(), |l| l.to_string());
        let deps: Vec<&str> = deps.iter().map(|d| d.as_str()).collect();
        s.push_str(&format!("  {m} [{l}] -> [{}]\n", deps.join(", ")));
    }
    s
}

// ---------------------------------------------------------------------------------------------
// The checks on the crate.

/// Prints the graph (see `scripts/module-graph.sh`), and checks that the scan saw the crate: the
/// modules lib.rs declares are the ones found under src/, and every `crate::` path resolves.
#[test]
fn module_graph() {
    let (scan, declared) = scan_crate();
    println!("{}", format_graph(&scan));
    assert!(scan.files > 10 && !scan.imports.is_empty(), "scanned {} files, {} imports", scan.files, scan.imports.len());
    assert_eq!(declared, scan.modules, "the modules lib.rs declares vs the top-level modules found under src/");
    assert!(scan.unresolved.is_empty(), "crate:: paths naming no module nor root re-export:\n{}", scan.unresolved.join("\n"));
}

#[test]
fn every_module_is_in_the_layer_table() {
    let (scan, _) = scan_crate();
    let missing: Vec<&String> = scan.modules.iter().filter(|m| layer(m).is_none()).collect();
    assert!(missing.is_empty(), "top-level modules missing from the layer table in tests/architecture.rs (place them in LAYERS): {missing:?}");
}

#[test]
fn module_graph_has_no_cycle() {
    let (scan, _) = scan_crate();
    let found = cycles(&scan.graph());
    let report: Vec<String> = found
        .iter()
        .map(|c| {
            let sites: Vec<String> = c.windows(2).map(|w| format!("    {} -> {}: {}", w[0], w[1], scan.site(&w[0], &w[1]))).collect();
            format!("  {}\n{}", c.join(" -> "), sites.join("\n"))
        })
        .collect();
    assert!(found.is_empty(), "{} module cycle(s):\n{}", found.len(), report.join("\n"));
}

#[test]
fn sparse_imports_only_error() {
    let (scan, _) = scan_crate();
    let graph = scan.graph();
    for (module, allowed) in ONLY {
        let deps = graph.get(*module).cloned().unwrap_or_default();
        let extra: Vec<&String> = deps.iter().filter(|d| !allowed.contains(&d.as_str())).collect();
        assert!(extra.is_empty(), "{module} may import only {allowed:?}, but imports {extra:?}");
    }
}

#[test]
fn modules_import_only_lower_layers() {
    let (scan, _) = scan_crate();
    let v = layer_violations(&scan);
    assert!(v.is_empty(), "{} imports break the layer rule (a module imports only modules of strictly lower layers):\n{}", v.len(), v.join("\n"));
}

// ---------------------------------------------------------------------------------------------
// The checker checked on small inputs, so that it can fail.

fn names(src: &str) -> Vec<(usize, String)> {
    references(src).into_iter().map(|r| (r.line, r.name)).collect()
}

#[test]
fn parser_reads_use_groups() {
    assert_eq!(names("use crate::{a, b::c};"), [(1, "a".into()), (1, "b".into())]);
    let r = references("use crate::{\n    key::Key,\n    sparse::{givens, qr},\n    self,\n};\n");
    let got: Vec<(usize, &str, &str)> = r.iter().map(|r| (r.line, r.name.as_str(), r.text.as_str())).collect();
    assert_eq!(got, [(2, "key", "crate::key::Key"), (3, "sparse", "crate::sparse::{givens,qr}")]);
    assert_eq!(names("pub use crate::values::Variable;"), [(1, "values".into())]);
}

#[test]
fn parser_reads_inline_paths() {
    let r = references("fn f() {\n    let x = crate::factors::linearize(a, &b)?;\n}\nimpl crate::Isam {}\n");
    let got: Vec<(usize, &str, &str)> = r.iter().map(|r| (r.line, r.name.as_str(), r.text.as_str())).collect();
    assert_eq!(got, [(2, "factors", "crate::factors::linearize"), (4, "Isam", "crate::Isam")]);
    assert_eq!(names("x: crate :: sparse :: Row"), [(1, "sparse".into())]);
}

#[test]
fn parser_ignores_comments_strings_and_non_paths() {
    let src = r##"
// use crate::a;
//! see [`crate::b`]
/// [`crate::c::D`]
/* crate::d /* nested crate::e */ crate::f */
let s = "crate::g"; let t = r#"crate::h "quoted" "#; let c = '"'; let q = '\'';
pub(crate) fn f<'a>(x: &'a str) {} // crate::i
mycrate::j; $crate::k; crate_name::l;
use crate::m; // trailing comment
"##;
    assert_eq!(names(src), [(9, "m".into())]);
}

#[test]
fn reexports_resolve_to_their_module() {
    let lib = "pub mod solver;\n/// doc: pub use nothing::X;\npub use error::{Error, Result};\npub use key::Key;\npub use solver::{Isam, IsamParams as Params};\n";
    let m = root_reexports(lib);
    assert_eq!(m.get("Error").map(String::as_str), Some("error"));
    assert_eq!(m.get("Result").map(String::as_str), Some("error"));
    assert_eq!(m.get("Key").map(String::as_str), Some("key"));
    assert_eq!(m.get("Params").map(String::as_str), Some("solver"));
    assert_eq!(m.get("X"), None);
    assert_eq!(declared_modules("pub mod a;\nmod b;\npub(crate) mod c;\n// mod d;\n#[cfg(test)]\nmod e {}\n"), ["a", "b", "c"].iter().map(|s| s.to_string()).collect());
}

/// A tiny crate with an upward import and a circle: both are found, with file and line.
#[test]
fn checks_catch_a_cycle_and_an_upward_import() {
    let files: Vec<(String, String)> = [
        ("error.rs", "use crate::Key;\n"),          // error (1) -> key (0): fine
        ("key.rs", "use crate::error::Error;\n"),   // key (0) -> error (1): up, and a circle
        ("sparse/mod.rs", "mod chol;\n"),
        ("sparse/chol.rs", "\n\nfn f(l: &crate::factors::Linearization) {}\n"), // up
        ("factors/mod.rs", "use crate::{error, key::Key};\n"),                    // fine
        ("lib.rs", "use crate::runner;\n"),                                       // the root: not checked
    ]
    .iter()
    .map(|(f, s)| (f.to_string(), s.to_string()))
    .collect();
    let reexports = root_reexports("pub use key::Key;");
    let scan = resolve(&files, &reexports);
    assert_eq!(scan.modules, ["error", "factors", "key", "sparse"].iter().map(|s| s.to_string()).collect());
    assert!(scan.unresolved.is_empty(), "{:?}", scan.unresolved);
    let v = layer_violations(&scan);
    assert_eq!(v.len(), 2, "{v:?}");
    assert!(v[0].starts_with("src/key.rs:1: crate::error::Error"), "{}", v[0]);
    assert!(v[1].starts_with("src/sparse/chol.rs:3: crate::factors::Linearization"), "{}", v[1]);
    assert_eq!(cycles(&scan.graph()), vec![vec!["error".to_string(), "key".into(), "error".into()]]);
    // A longer circle, and a graph without one.
    let g = |edges: &[(&str, &str)]| {
        let mut g: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
        for (a, b) in edges {
            g.entry(a.to_string()).or_default().insert(b.to_string());
            g.entry(b.to_string()).or_default();
        }
        g
    };
    assert_eq!(cycles(&g(&[("a", "b"), ("b", "c"), ("c", "a"), ("c", "d")])), vec![vec!["a".to_string(), "b".into(), "c".into(), "a".into()]]);
    assert!(cycles(&g(&[("a", "b"), ("b", "c"), ("a", "c")])).is_empty());
    // A module missing from the table is seen as such.
    assert_eq!(layer("registry"), Some(5));
    assert_eq!(layer("nonexistent"), None);
    assert!(format_graph(&scan).contains("  sparse [2] -> [factors]"));
}
