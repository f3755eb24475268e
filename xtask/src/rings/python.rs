//! The modules of a Python package and the imports between them.
//!
//! The source is cut into logical lines (comments and string literals dropped, bracketed and
//! backslash continuations joined, `;` separating statements); a line that starts with `from`
//! or `import` is an import wherever it stands, at the top of the file or deferred into a
//! function.

use super::{Graph, shown, skipped_dir};
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One import statement.
#[derive(Debug, PartialEq)]
enum Import {
    /// `from <dots><module> import <name> [as <alias>], ...` (`level`: the number of dots).
    From {
        level: usize,
        module: Vec<String>,
        names: Vec<(String, Option<String>)>,
    },
    /// `import <module>[ as <alias>], ...`
    Plain(Vec<Vec<String>>),
}

/// The logical lines of Python source, without comments and string literals (each string
/// leaves `""`).
fn logical_lines(src: &str) -> Vec<String> {
    let c: Vec<char> = src.chars().collect();
    let mut lines = Vec::new();
    let mut line = String::new();
    let mut depth = 0usize;
    let mut i = 0;
    while i < c.len() {
        let ch = c[i];
        match ch {
            '#' => {
                while i < c.len() && c[i] != '\n' {
                    i += 1;
                }
                continue;
            }
            '"' | '\'' => {
                let triple = c.get(i + 1) == Some(&ch) && c.get(i + 2) == Some(&ch);
                let quote = if triple { 3 } else { 1 };
                i += quote;
                while i < c.len() {
                    if c[i] == '\\' {
                        i += 2;
                    } else if c[i] == ch && (!triple || c[i..].iter().take(3).all(|&q| q == ch)) {
                        i += quote;
                        break;
                    } else if c[i] == '\n' && !triple {
                        break;
                    } else {
                        i += 1;
                    }
                }
                line.push_str("\"\"");
                continue;
            }
            '\\' if c.get(i + 1) == Some(&'\n') => {
                line.push(' ');
                i += 2;
                continue;
            }
            '(' | '[' | '{' => depth += 1,
            ')' | ']' | '}' => depth = depth.saturating_sub(1),
            '\n' | ';' if depth == 0 => {
                lines.push(std::mem::take(&mut line));
                i += 1;
                continue;
            }
            '\n' => {
                line.push(' ');
                i += 1;
                continue;
            }
            _ => {}
        }
        line.push(ch);
        i += 1;
    }
    lines.push(line);
    lines
}

/// The import a logical line makes, if it is one.
fn parse_import(line: &str) -> Option<Import> {
    let words: Vec<&str> = line
        .split(|c: char| c.is_whitespace() || matches!(c, ',' | '(' | ')'))
        .filter(|w| !w.is_empty())
        .collect();
    match words.first().copied() {
        Some("from") => {
            let spec = *words.get(1)?;
            if words.get(2) != Some(&"import") {
                return None;
            }
            let level = spec.chars().take_while(|&c| c == '.').count();
            let module = spec[level..]
                .split('.')
                .filter(|s| !s.is_empty())
                .map(String::from)
                .collect();
            let mut names = Vec::new();
            let mut k = 3;
            while k < words.len() {
                let alias = (words.get(k + 1) == Some(&"as")).then(|| words.get(k + 2));
                names.push((words[k].to_string(), alias.flatten().map(|a| a.to_string())));
                k += if alias.is_some() { 3 } else { 1 };
            }
            Some(Import::From {
                level,
                module,
                names,
            })
        }
        Some("import") => {
            let mut modules = Vec::new();
            let mut k = 1;
            while k < words.len() {
                modules.push(words[k].split('.').map(String::from).collect());
                k += if words.get(k + 1) == Some(&"as") {
                    3
                } else {
                    1
                };
            }
            Some(Import::Plain(modules))
        }
        _ => None,
    }
}

/// One module file of the package.
#[derive(Debug)]
struct Module {
    path: PathBuf,
    /// The dotted name (`pkg.sub.mod`; `pkg.sub` for `pkg/sub/__init__.py`).
    name: Vec<String>,
    is_package: bool,
    imports: Vec<Import>,
}

impl Module {
    /// The package its relative imports start from.
    fn package(&self) -> &[String] {
        if self.is_package {
            &self.name
        } else {
            &self.name[..self.name.len() - 1]
        }
    }
}

/// The module files below the package directory `dir` (subpackages included, `tests` not).
fn module_files(dir: &Path, name: &[String], out: &mut Vec<Module>) -> Result<()> {
    let mut entries: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("listing {}", dir.display()))?
        .map(|e| e.map(|e| e.path()))
        .collect::<std::io::Result<_>>()
        .with_context(|| format!("listing {}", dir.display()))?;
    entries.sort();
    for path in entries {
        let file_name = path.file_name().and_then(|n| n.to_str()).unwrap_or("");
        if path.is_dir() {
            if !skipped_dir(file_name) && path.join("__init__.py").is_file() {
                let mut sub = name.to_vec();
                sub.push(file_name.to_string());
                module_files(&path, &sub, out)?;
            }
            continue;
        }
        let Some(stem) = file_name.strip_suffix(".py") else {
            continue;
        };
        let text = std::fs::read_to_string(&path)
            .with_context(|| format!("reading {}", path.display()))?;
        let mut module_name = name.to_vec();
        let is_package = stem == "__init__";
        if !is_package {
            module_name.push(stem.to_string());
        }
        out.push(Module {
            path,
            name: module_name,
            is_package,
            imports: logical_lines(&text)
                .iter()
                .filter_map(|l| parse_import(l.trim()))
                .collect(),
        });
    }
    Ok(())
}

/// The import graph of the Python package at `dir`.
pub fn package_graph(root: &Path, dir: &Path) -> Result<Graph> {
    let top = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let mut modules = Vec::new();
    module_files(dir, std::slice::from_ref(&top), &mut modules)?;
    let by_name: BTreeMap<Vec<String>, usize> = modules
        .iter()
        .enumerate()
        .map(|(k, m)| (m.name.clone(), k))
        .collect();
    let package = Package {
        top,
        modules: &modules,
        by_name,
    };
    let mut g = Graph::new(format!("Python package {}", shown(root, dir)));
    g.files = modules.iter().map(|m| shown(root, &m.path)).collect();
    for (from, m) in modules.iter().enumerate() {
        for import in &m.imports {
            for (to, name) in package.targets(from, import) {
                if !package.is_ancestor(to, from) && !package.is_ancestor(from, to) {
                    g.add_edge(from, to, name);
                }
            }
        }
    }
    Ok(g)
}

struct Package<'a> {
    top: String,
    modules: &'a [Module],
    by_name: BTreeMap<Vec<String>, usize>,
}

impl Package<'_> {
    /// True when module `a` is a package (`__init__.py`) that holds module `b`.
    fn is_ancestor(&self, a: usize, b: usize) -> bool {
        let (a, b) = (&self.modules[a], &self.modules[b]);
        a.is_package && a.name != b.name && b.name.starts_with(&a.name)
    }

    /// The absolute module an import names (None when it is not of this package).
    fn base(&self, from: usize, level: usize, module: &[String]) -> Option<Vec<String>> {
        if level == 0 {
            return (module.first() == Some(&self.top)).then(|| module.to_vec());
        }
        let package = self.modules[from].package();
        let keep = package.len().checked_sub(level - 1).filter(|&k| k > 0)?;
        let mut out = package[..keep].to_vec();
        out.extend(module.iter().cloned());
        Some(out)
    }

    /// The module files an import takes names from, and the names.
    fn targets(&self, from: usize, import: &Import) -> Vec<(usize, String)> {
        match import {
            Import::Plain(modules) => modules
                .iter()
                .filter_map(|dotted| {
                    let base = self.base(from, 0, dotted)?;
                    let found = (1..=base.len())
                        .rev()
                        .find_map(|k| self.by_name.get(&base[..k]))?;
                    Some((*found, dotted.join(".")))
                })
                .collect(),
            Import::From {
                level,
                module,
                names,
            } => {
                let Some(base) = self.base(from, *level, module) else {
                    return Vec::new();
                };
                names
                    .iter()
                    .filter_map(|(name, _)| self.name_in(from, base.clone(), name, 0))
                    .collect()
            }
        }
    }

    /// Where `name` of module `module` comes from, seen from `from`: a submodule of that name,
    /// else the module itself, or (when the module is a package above `from` that imported
    /// the name) the module it re-exports the name from.
    fn name_in(
        &self,
        from: usize,
        mut module: Vec<String>,
        name: &str,
        hops: usize,
    ) -> Option<(usize, String)> {
        module.push(name.to_string());
        if let Some(&sub) = self.by_name.get(&module) {
            return Some((sub, name.to_string()));
        }
        module.pop();
        let &at = self.by_name.get(&module)?;
        if hops < 8 && self.is_ancestor(at, from) {
            for import in &self.modules[at].imports {
                if let Import::From {
                    level,
                    module: m,
                    names,
                } = import
                    && let Some((original, _)) = names
                        .iter()
                        .find(|(n, alias)| alias.as_deref().unwrap_or(n) == name)
                    && let Some(base) = self.base(at, *level, m)
                {
                    return self.name_in(from, base, original, hops + 1);
                }
            }
        }
        Some((at, name.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rings::rings;
    use crate::rings::tests::TempTree;

    #[test]
    fn logical_lines_join_brackets_and_drop_strings_and_comments() {
        let src = "\"\"\"Doc: from .x import y\n\"\"\"\nfrom .a import (\n    b,  # c\n    d as e,\n)\nx = 'from .q import r'; import pkg.m\ny = 1 + \\\n  2\n";
        let lines: Vec<String> = logical_lines(src)
            .into_iter()
            .map(|l| l.trim().to_string())
            .filter(|l| !l.is_empty())
            .collect();
        assert_eq!(
            lines,
            [
                "\"\"",
                "from .a import (     b,       d as e, )",
                "x = \"\"",
                "import pkg.m",
                "y = 1 +    2"
            ]
        );
    }

    #[test]
    fn imports_parse() {
        assert_eq!(
            parse_import("from ..a.b import c as d, e"),
            Some(Import::From {
                level: 2,
                module: vec!["a".into(), "b".into()],
                names: vec![("c".into(), Some("d".into())), ("e".into(), None)],
            })
        );
        assert_eq!(
            parse_import("from . import x"),
            Some(Import::From {
                level: 1,
                module: vec![],
                names: vec![("x".into(), None)],
            })
        );
        assert_eq!(
            parse_import("import pkg.a as b, os"),
            Some(Import::Plain(vec![
                vec!["pkg".into(), "a".into()],
                vec!["os".into()]
            ]))
        );
        assert_eq!(parse_import("imported = 1"), None);
        assert_eq!(parse_import("from_x = 2"), None);
    }

    fn ring_files(root: &Path, dir: &str) -> Vec<Vec<String>> {
        let g = package_graph(root, &root.join(dir)).expect("graph");
        rings(&g).into_iter().map(|r| r.files).collect()
    }

    #[test]
    fn a_deferred_import_closes_a_ring() {
        let t = TempTree::new("py-ring");
        t.write("pkg/__init__.py", "from .c import C\nLIMIT = 3\n");
        t.write("pkg/a.py", "from . import LIMIT\nfrom .b import helper\n");
        t.write("pkg/b.py", "def helper():\n    import pkg.a\n");
        t.write("pkg/c.py", "from . import LIMIT\nC = 1\n");
        t.write("pkg/sub/__init__.py", "");
        t.write("pkg/sub/d.py", "from .. import C\nfrom ..a import x\n");
        t.write("pkg/tests/test_a.py", "from pkg.b import helper\n");
        assert_eq!(ring_files(&t.0, "pkg"), [["pkg/a.py", "pkg/b.py"]]);
        let g = package_graph(&t.0, &t.0.join("pkg")).expect("graph");
        let names = |a: &str, b: &str| {
            let ia = g.files.iter().position(|f| f == a).expect("from");
            let ib = g.files.iter().position(|f| f == b).expect("to");
            g.edges.get(&(ia, ib)).cloned().unwrap_or_default()
        };
        // Through the package's re-export, to the file that defines the name.
        assert_eq!(names("pkg/sub/d.py", "pkg/c.py").len(), 1);
        assert_eq!(names("pkg/sub/d.py", "pkg/a.py").len(), 1);
        assert!(names("pkg/b.py", "pkg/a.py").contains("pkg.a"));
        // A name defined in the package's `__init__.py` ties no ring.
        assert!(names("pkg/a.py", "pkg/__init__.py").is_empty());
        assert!(!g.files.iter().any(|f| f.contains("tests")));
    }

    #[test]
    fn a_package_without_a_ring() {
        let t = TempTree::new("py-tree");
        t.write("pkg/__init__.py", "");
        t.write("pkg/low.py", "X = 1\n");
        t.write("pkg/a.py", "from .low import X\n");
        t.write("pkg/b.py", "from pkg.low import X\nfrom .a import *\n");
        t.write(
            "pkg/c.py",
            "\"\"\"from .b import y\"\"\"\n# from .b import z\n",
        );
        assert!(ring_files(&t.0, "pkg").is_empty());
    }
}
