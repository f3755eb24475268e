//! `cargo xtask rings`: fails when the modules of a crate or of a Python package import each
//! other in a ring.
//!
//! The check reads the source only (never `target/`, `.venv/` or test directories) and builds
//! one graph of module files per unit:
//!
//! - each Rust crate of the Cargo packages under `runtime/`, `crates/*`, `plugins/*` and
//!   `xtask/` (the library `src/lib.rs`, and each binary `src/main.rs`, `src/bin/*.rs`), its
//!   module files found through their `mod` declarations ([`rust`]);
//! - each Python package of the repository (a directory with an `__init__.py` whose parent has
//!   none), with every `.py` file below it ([`python`]).
//!
//! An edge `a -> b` is a file `a` naming something of the module file `b`: in Rust through
//! `use crate::b::...`, `crate::b::` / `super::b::` / `self::b::` paths, or a child module's
//! name; in Python through `from .b import ...`, `from pkg.b import ...` or `import pkg.b`,
//! wherever the import stands (an import deferred into a function still ties the files).
//!
//! The module tree itself is not an import: a file and its ancestors (the crate root, a parent
//! `mod.rs` or `x.rs` of `x/`, a package's `__init__.py`) are tied by the tree, so an edge
//! between them does not count. A name that a child reaches through an ancestor's re-export
//! (`use super::Plan` where the parent has `pub use plan::Plan`) counts for the file it is
//! re-exported from. What remains are the imports between sibling and cousin files, and a
//! ring among those (a strongly connected component of more than one file) is reported with
//! the names that tie it.

mod python;
mod rust;

use anyhow::{Context, Result, bail};
use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The module files of one crate or package and the names each file takes from another.
#[derive(Debug, Default)]
pub struct Graph {
    /// What the graph is of, as the report names it.
    pub label: String,
    /// The module files, as the report names them (relative to the repository root).
    pub files: Vec<String>,
    /// `(from, to)` file indices and the names `from` takes from `to`.
    pub edges: BTreeMap<(usize, usize), BTreeSet<String>>,
}

impl Graph {
    fn new(label: String) -> Self {
        Graph {
            label,
            ..Graph::default()
        }
    }

    fn add_edge(&mut self, from: usize, to: usize, name: String) {
        if from != to {
            self.edges.entry((from, to)).or_default().insert(name);
        }
    }
}

/// One ring: its files and the imports between them.
#[derive(Debug, PartialEq)]
pub struct Ring {
    pub label: String,
    pub files: Vec<String>,
    /// `(from, to, names)` for each edge inside the ring.
    pub ties: Vec<(String, String, Vec<String>)>,
}

/// The rings of a graph: its strongly connected components of more than one file (Tarjan).
pub fn rings(graph: &Graph) -> Vec<Ring> {
    let n = graph.files.len();
    let mut out_edges = vec![Vec::new(); n];
    for &(a, b) in graph.edges.keys() {
        out_edges[a].push(b);
    }
    let mut tarjan = Tarjan {
        out_edges: &out_edges,
        index: vec![None; n],
        low: vec![0; n],
        on_stack: vec![false; n],
        stack: Vec::new(),
        next: 0,
        components: Vec::new(),
    };
    for v in 0..n {
        if tarjan.index[v].is_none() {
            tarjan.visit(v);
        }
    }
    let mut found: Vec<Ring> = tarjan
        .components
        .into_iter()
        .filter(|c| c.len() > 1)
        .map(|mut members| {
            members.sort_by(|&a, &b| graph.files[a].cmp(&graph.files[b]));
            let inside: BTreeSet<usize> = members.iter().copied().collect();
            let ties = graph
                .edges
                .iter()
                .filter(|((a, b), _)| inside.contains(a) && inside.contains(b))
                .map(|((a, b), names)| {
                    (
                        graph.files[*a].clone(),
                        graph.files[*b].clone(),
                        shown_names(names),
                    )
                })
                .collect::<BTreeSet<_>>()
                .into_iter()
                .collect();
            Ring {
                label: graph.label.clone(),
                files: members.iter().map(|&m| graph.files[m].clone()).collect(),
                ties,
            }
        })
        .collect();
    found.sort_by(|a, b| a.files.cmp(&b.files));
    found
}

/// The names of an edge for the report: a bare module import (`mod x`) only when the edge
/// names nothing else.
fn shown_names(names: &BTreeSet<String>) -> Vec<String> {
    let items: Vec<String> = names
        .iter()
        .filter(|n| !n.starts_with("mod "))
        .cloned()
        .collect();
    if items.is_empty() {
        names.iter().cloned().collect()
    } else {
        items
    }
}

struct Tarjan<'a> {
    out_edges: &'a [Vec<usize>],
    index: Vec<Option<usize>>,
    low: Vec<usize>,
    on_stack: Vec<bool>,
    stack: Vec<usize>,
    next: usize,
    components: Vec<Vec<usize>>,
}

impl Tarjan<'_> {
    fn visit(&mut self, v: usize) {
        self.index[v] = Some(self.next);
        self.low[v] = self.next;
        self.next += 1;
        self.stack.push(v);
        self.on_stack[v] = true;
        for &w in &self.out_edges[v] {
            match self.index[w] {
                None => {
                    self.visit(w);
                    self.low[v] = self.low[v].min(self.low[w]);
                }
                Some(iw) if self.on_stack[w] => self.low[v] = self.low[v].min(iw),
                Some(_) => {}
            }
        }
        if Some(self.low[v]) == self.index[v] {
            let mut component = Vec::new();
            while let Some(w) = self.stack.pop() {
                self.on_stack[w] = false;
                component.push(w);
                if w == v {
                    break;
                }
            }
            self.components.push(component);
        }
    }
}

/// The graphs of every crate and Python package of the repository at `root`.
pub fn graphs(root: &Path) -> Result<Vec<Graph>> {
    let mut out = Vec::new();
    for package in cargo_packages(root)? {
        out.extend(rust::package_graphs(root, &package)?);
    }
    for package in python_packages(root)? {
        out.push(python::package_graph(root, &package)?);
    }
    Ok(out)
}

/// The Cargo package directories the check reads: `runtime/`, `crates/*`, `plugins/*` and
/// `xtask/`, each with a `Cargo.toml` that has a `[package]`.
fn cargo_packages(root: &Path) -> Result<Vec<PathBuf>> {
    let mut dirs = vec![root.join("runtime"), root.join("xtask")];
    for parent in ["crates", "plugins"] {
        dirs.extend(sorted_dirs(&root.join(parent))?);
    }
    let mut out = Vec::new();
    for dir in dirs {
        let manifest = dir.join("Cargo.toml");
        if manifest.is_file() {
            let text = std::fs::read_to_string(&manifest)
                .with_context(|| format!("reading {}", manifest.display()))?;
            if text.lines().any(|l| l.trim() == "[package]") {
                out.push(dir);
            }
        }
    }
    Ok(out)
}

/// Directory names the walk for Python packages never enters.
fn skipped_dir(name: &str) -> bool {
    name.starts_with('.')
        || name.starts_with("target")
        || matches!(name, "tests" | "node_modules" | "__pycache__" | "dist")
}

/// The top-level Python packages below `root`: directories with an `__init__.py` whose parent
/// has none.
fn python_packages(root: &Path) -> Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    let mut todo = vec![root.to_path_buf()];
    while let Some(dir) = todo.pop() {
        for sub in sorted_dirs(&dir)? {
            let name = sub.file_name().and_then(|n| n.to_str()).unwrap_or("");
            if skipped_dir(name) {
                continue;
            }
            if sub.join("__init__.py").is_file() {
                out.push(sub);
            } else {
                todo.push(sub);
            }
        }
    }
    out.sort();
    Ok(out)
}

/// The subdirectories of `dir` (none when it does not exist), sorted.
fn sorted_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    if !dir.is_dir() {
        return Ok(Vec::new());
    }
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let entry = entry.with_context(|| format!("listing {}", dir.display()))?;
        if entry.file_type()?.is_dir() {
            out.push(entry.path());
        }
    }
    out.sort();
    Ok(out)
}

/// `path` relative to `root`, with `/` separators, for the report.
fn shown(root: &Path, path: &Path) -> String {
    let rel = path.strip_prefix(root).unwrap_or(path);
    rel.components()
        .map(|c| c.as_os_str().to_string_lossy())
        .collect::<Vec<_>>()
        .join("/")
}

/// The report of the rings found (empty when there are none).
pub fn report(found: &[Ring]) -> String {
    let mut text = String::new();
    for ring in found {
        text += &format!(
            "import ring in {} ({} files): {}\n",
            ring.label,
            ring.files.len(),
            ring.files.join(", ")
        );
        for (a, b, names) in &ring.ties {
            text += &format!("  {a} -> {b}: {}\n", names.join(", "));
        }
    }
    text
}

/// `cargo xtask rings [DIR]`: prints each ring of the repository (`DIR`, another checkout,
/// when given) and fails when there is one.
pub fn command(root: &Path, args: &[String]) -> Result<()> {
    let root = match args {
        [] => root.to_path_buf(),
        [dir] => PathBuf::from(dir),
        _ => bail!("usage: cargo xtask rings [DIR]"),
    };
    let graphs = graphs(&root)?;
    let found: Vec<Ring> = graphs.iter().flat_map(rings).collect();
    let files: usize = graphs.iter().map(|g| g.files.len()).sum();
    if found.is_empty() {
        eprintln!(
            "xtask: rings: no import ring among {files} module files of {} crates and packages",
            graphs.len()
        );
        return Ok(());
    }
    print!("{}", report(&found));
    bail!(
        "{} import ring(s) among the module files (see above): move what both sides need into a module they both import",
        found.len()
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh empty directory under the system temp dir, removed on drop.
    pub(super) struct TempTree(pub PathBuf);

    impl TempTree {
        pub(super) fn new(tag: &str) -> TempTree {
            use std::sync::atomic::{AtomicUsize, Ordering};
            static NEXT: AtomicUsize = AtomicUsize::new(0);
            let n = NEXT.fetch_add(1, Ordering::SeqCst);
            let dir =
                std::env::temp_dir().join(format!("xtask-rings-{tag}-{}-{n}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).expect("temp dir");
            TempTree(dir)
        }

        pub(super) fn write(&self, rel: &str, text: &str) {
            let path = self.0.join(rel);
            std::fs::create_dir_all(path.parent().expect("parent")).expect("dirs");
            std::fs::write(path, text).expect("write");
        }
    }

    impl Drop for TempTree {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    fn graph(files: &[&str], edges: &[(usize, usize)]) -> Graph {
        let mut g = Graph::new("test".into());
        g.files = files.iter().map(|f| f.to_string()).collect();
        for &(a, b) in edges {
            g.add_edge(a, b, format!("n{a}{b}"));
        }
        g
    }

    #[test]
    fn a_chain_has_no_ring() {
        let g = graph(&["a", "b", "c"], &[(0, 1), (1, 2), (0, 2)]);
        assert!(rings(&g).is_empty());
    }

    #[test]
    fn two_rings_and_a_file_outside_them() {
        // a <-> b, c -> d -> e -> c, and f that imports into both rings.
        let g = graph(
            &["a", "b", "c", "d", "e", "f"],
            &[
                (0, 1),
                (1, 0),
                (2, 3),
                (3, 4),
                (4, 2),
                (5, 0),
                (5, 2),
                (1, 2),
            ],
        );
        let found = rings(&g);
        assert_eq!(found.len(), 2);
        assert_eq!(found[0].files, ["a", "b"]);
        assert_eq!(
            found[0].ties,
            [
                ("a".into(), "b".into(), vec!["n01".into()]),
                ("b".into(), "a".into(), vec!["n10".into()])
            ]
        );
        assert_eq!(found[1].files, ["c", "d", "e"]);
        assert_eq!(found[1].ties.len(), 3);
        let text = report(&found);
        assert!(text.contains("import ring in test (2 files): a, b\n  a -> b: n01\n"));
    }

    #[test]
    fn a_self_import_is_no_ring() {
        let g = graph(&["a", "b"], &[(0, 0), (0, 1)]);
        assert!(g.edges.len() == 1 && rings(&g).is_empty());
    }

    #[test]
    fn a_bare_module_name_shows_only_when_nothing_else_ties() {
        let names: BTreeSet<String> = ["mod b".to_string(), "Plan".to_string()].into();
        assert_eq!(shown_names(&names), ["Plan"]);
        let names: BTreeSet<String> = ["mod b".to_string()].into();
        assert_eq!(shown_names(&names), ["mod b"]);
    }

    #[test]
    fn the_whole_check_over_a_made_up_repository() {
        let t = TempTree::new("repo");
        t.write("crates/a/Cargo.toml", "[package]\nname = \"a\"\n");
        t.write("crates/a/src/lib.rs", "mod x;\nmod y;\n");
        t.write("crates/a/src/x.rs", "use crate::y::Y;\npub struct X;\n");
        t.write("crates/a/src/y.rs", "pub struct Y(crate::x::X);\n");
        t.write("crates/b/Cargo.toml", "[package]\nname = \"b\"\n");
        t.write("crates/b/src/main.rs", "mod x;\nmod y;\n");
        t.write("crates/b/src/x.rs", "use crate::y::Y;\n");
        t.write("crates/b/src/y.rs", "pub struct Y;\n");
        t.write("tools/pkg/__init__.py", "");
        t.write("tools/pkg/p.py", "def f():\n    from .q import g\n");
        t.write("tools/pkg/q.py", "from pkg.p import f\n");
        t.write("tests/pkg2/__init__.py", "");
        t.write(".venv/lib/site/__init__.py", "");
        let graphs = graphs(&t.0).expect("graphs");
        let labels: Vec<&str> = graphs.iter().map(|g| g.label.as_str()).collect();
        assert_eq!(
            labels,
            [
                "crate a (crates/a/src/lib.rs)",
                "crate b (crates/b/src/main.rs)",
                "Python package tools/pkg"
            ]
        );
        let found: Vec<Ring> = graphs.iter().flat_map(rings).collect();
        let text = report(&found);
        assert_eq!(found.len(), 2, "{text}");
        assert!(
            text.contains("  crates/a/src/x.rs -> crates/a/src/y.rs: Y\n"),
            "{text}"
        );
        assert!(
            text.contains("  crates/a/src/y.rs -> crates/a/src/x.rs: X\n"),
            "{text}"
        );
        assert!(
            text.contains("  tools/pkg/p.py -> tools/pkg/q.py: g\n"),
            "{text}"
        );
        assert!(
            text.contains("  tools/pkg/q.py -> tools/pkg/p.py: f\n"),
            "{text}"
        );
        assert!(command(Path::new("/nonexistent"), &[t.0.display().to_string()]).is_err());
        t.write("crates/a/src/y.rs", "pub struct Y;\n");
        t.write("tools/pkg/q.py", "def g():\n    pass\n");
        assert!(command(&t.0, &[]).is_ok());
    }
}
