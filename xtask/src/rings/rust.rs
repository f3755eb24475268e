//! The module files of a Rust crate and the paths by which they name each other.
//!
//! A small tokenizer (comments, strings, char literals and lifetimes dropped) feeds a scan of
//! `mod` declarations (file and inline modules, `#[path]`), `use` trees and `crate::`,
//! `super::`, `self::` or child-module paths. Items under `#[cfg(test)]` are test code and are
//! skipped, with the module files they declare.

use super::{Graph, shown};
use anyhow::{Context, Result};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
enum Tok {
    Ident(String),
    Punct(char),
    /// `::`
    PathSep,
    Str(String),
}

/// The tokens of Rust source, without comments, numbers, char literals and lifetimes.
fn tokenize(src: &str) -> Vec<Tok> {
    let c: Vec<char> = src.chars().collect();
    let at = |i: usize| c.get(i).copied().unwrap_or('\0');
    let mut out = Vec::new();
    let mut i = 0;
    while i < c.len() {
        let ch = c[i];
        if ch.is_whitespace() {
            i += 1;
        } else if ch == '/' && at(i + 1) == '/' {
            while i < c.len() && c[i] != '\n' {
                i += 1;
            }
        } else if ch == '/' && at(i + 1) == '*' {
            let mut depth = 0;
            while i < c.len() {
                if c[i] == '/' && at(i + 1) == '*' {
                    depth += 1;
                    i += 2;
                } else if c[i] == '*' && at(i + 1) == '/' {
                    depth -= 1;
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    i += 1;
                }
            }
        } else if ch == '"' {
            let (s, next) = string(&c, i + 1);
            out.push(Tok::Str(s));
            i = next;
        } else if ch == '\'' {
            i = char_or_lifetime(&c, i);
        } else if ch.is_alphabetic() || ch == '_' {
            let start = i;
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
            let word: String = c[start..i].iter().collect();
            let hashes = c[i..].iter().take_while(|&&h| h == '#').count();
            if matches!(word.as_str(), "r" | "br" | "cr") && at(i + hashes) == '"' {
                let (s, next) = raw_string(&c, i + hashes + 1, hashes);
                out.push(Tok::Str(s));
                i = next;
            } else if matches!(word.as_str(), "b" | "c") && at(i) == '"' {
                let (s, next) = string(&c, i + 1);
                out.push(Tok::Str(s));
                i = next;
            } else if word == "b" && at(i) == '\'' {
                i = char_or_lifetime(&c, i);
            } else if word == "r" && hashes == 1 {
                // A raw identifier: `r#type`.
                let start = i + 1;
                i = start;
                while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                    i += 1;
                }
                out.push(Tok::Ident(c[start..i].iter().collect()));
            } else {
                out.push(Tok::Ident(word));
            }
        } else if ch.is_ascii_digit() {
            while i < c.len() && (c[i].is_alphanumeric() || c[i] == '_') {
                i += 1;
            }
        } else if ch == ':' && at(i + 1) == ':' {
            out.push(Tok::PathSep);
            i += 2;
        } else {
            out.push(Tok::Punct(ch));
            i += 1;
        }
    }
    out
}

/// A string's text from just after its opening quote; returns it and the index after the
/// closing quote.
fn string(c: &[char], mut i: usize) -> (String, usize) {
    let start = i;
    while i < c.len() && c[i] != '"' {
        i += if c[i] == '\\' { 2 } else { 1 };
    }
    let end = i.min(c.len());
    (c[start..end].iter().collect(), end + 1)
}

/// A raw string's text from just after its opening quote, closed by `"` and `hashes` `#`s.
fn raw_string(c: &[char], start: usize, hashes: usize) -> (String, usize) {
    let mut i = start;
    while i < c.len() {
        if c[i] == '"'
            && c[i + 1..]
                .iter()
                .take(hashes)
                .filter(|&&h| h == '#')
                .count()
                == hashes
        {
            return (c[start..i].iter().collect(), i + 1 + hashes);
        }
        i += 1;
    }
    (c[start..].iter().collect(), c.len())
}

/// Skips a char literal (`'a'`, `'\n'`, `'\u{1F600}'`) or a lifetime / label (`'a`) at `i`.
fn char_or_lifetime(c: &[char], i: usize) -> usize {
    let at = |j: usize| c.get(j).copied().unwrap_or('\0');
    if at(i + 1) == '\\' {
        let mut j = i + 3;
        while j < c.len() && c[j] != '\'' {
            j += 1;
        }
        j + 1
    } else if at(i + 2) == '\'' {
        i + 3
    } else {
        let mut j = i + 1;
        while j < c.len() && (c[j].is_alphanumeric() || c[j] == '_') {
            j += 1;
        }
        j
    }
}

/// Where a path starts.
#[derive(Debug, Clone, PartialEq)]
enum Anchor {
    /// `crate::`
    Crate,
    /// `self::` (`super::` counted in `up`)
    Current,
    /// A name in scope: a child module or a name a `use` bound.
    Named,
}

/// A path as written in module `module`.
#[derive(Debug, Clone, PartialEq)]
struct RawPath {
    module: usize,
    anchor: Anchor,
    /// Leading `super::`s.
    up: usize,
    segs: Vec<String>,
    glob: bool,
}

#[derive(Debug)]
struct Module {
    path: Vec<String>,
    file: usize,
    /// Where the files of its `mod x;` children are.
    dir: PathBuf,
    children: BTreeMap<String, usize>,
    /// The names its `use` declarations bind.
    binds: BTreeMap<String, RawPath>,
}

/// The modules of one crate, the files they are in and the paths written in them.
#[derive(Debug, Default)]
struct Crate {
    modules: Vec<Module>,
    /// Each file and its (file-level) module.
    files: Vec<(PathBuf, usize)>,
    paths: Vec<RawPath>,
}

/// One graph per crate of the Cargo package at `dir`: the library and each binary.
pub fn package_graphs(root: &Path, dir: &Path) -> Result<Vec<Graph>> {
    let src = dir.join("src");
    let mut roots = vec![src.join("lib.rs"), src.join("main.rs")];
    let bin = src.join("bin");
    if bin.is_dir() {
        let mut bins = Vec::new();
        for entry in
            std::fs::read_dir(&bin).with_context(|| format!("listing {}", bin.display()))?
        {
            let path = entry?.path();
            if path.extension().is_some_and(|e| e == "rs") {
                bins.push(path);
            } else if path.join("main.rs").is_file() {
                bins.push(path.join("main.rs"));
            }
        }
        bins.sort();
        roots.extend(bins);
    }
    let name = package_name(dir)?;
    let mut out = Vec::new();
    for crate_root in roots.into_iter().filter(|r| r.is_file()) {
        let krate = Crate::load(&crate_root)?;
        let label = format!("crate {name} ({})", shown(root, &crate_root));
        out.push(krate.graph(root, label));
    }
    Ok(out)
}

/// The `name` of the `[package]` of `dir/Cargo.toml` (the directory name when it has none).
fn package_name(dir: &Path) -> Result<String> {
    let manifest = dir.join("Cargo.toml");
    let text = std::fs::read_to_string(&manifest)
        .with_context(|| format!("reading {}", manifest.display()))?;
    let mut in_package = false;
    for line in text.lines().map(str::trim) {
        if line.starts_with('[') {
            in_package = line == "[package]";
        } else if let Some(value) = line.strip_prefix("name").map(str::trim_start)
            && in_package
            && let Some(value) = value.strip_prefix('=')
        {
            return Ok(value.trim().trim_matches('"').to_string());
        }
    }
    Ok(dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default())
}

/// What the attributes before an item say.
#[derive(Debug, Default)]
struct Attrs {
    cfg_test: bool,
    path: Option<String>,
}

impl Crate {
    /// Reads the crate whose root file is `root_file` and every module file it declares.
    fn load(root_file: &Path) -> Result<Crate> {
        let mut krate = Crate::default();
        let dir = root_file
            .parent()
            .map(Path::to_path_buf)
            .unwrap_or_default();
        let top = krate.add_module(Vec::new(), 0, dir);
        let mut todo = vec![(top, root_file.to_path_buf())];
        while let Some((module, file)) = todo.pop() {
            let text = std::fs::read_to_string(&file)
                .with_context(|| format!("reading {}", file.display()))?;
            let index = krate.files.len();
            krate.files.push((file.clone(), module));
            krate.modules[module].file = index;
            todo.extend(krate.scan(module, &file, &tokenize(&text)));
        }
        Ok(krate)
    }

    fn add_module(&mut self, path: Vec<String>, file: usize, dir: PathBuf) -> usize {
        self.modules.push(Module {
            path,
            file,
            dir,
            children: BTreeMap::new(),
            binds: BTreeMap::new(),
        });
        self.modules.len() - 1
    }

    /// Adds child `name` of `parent`; returns its index.
    fn add_child(&mut self, parent: usize, name: &str, file: usize, dir: PathBuf) -> usize {
        let mut path = self.modules[parent].path.clone();
        path.push(name.to_string());
        let child = self.add_module(path, file, dir);
        self.modules[parent]
            .children
            .insert(name.to_string(), child);
        child
    }

    /// Scans the tokens of `file` (module `top`): records its inline modules, `use` bindings
    /// and paths; returns the module files it declares, to be read next.
    fn scan(&mut self, top: usize, file: &Path, toks: &[Tok]) -> Vec<(usize, PathBuf)> {
        let file_dir = file.parent().map(Path::to_path_buf).unwrap_or_default();
        let file_index = self.files.len() - 1;
        let mut declared = Vec::new();
        // (module, brace depth its block closes at)
        let mut scopes: Vec<(usize, usize)> = vec![(top, usize::MAX)];
        let mut depth = 0usize;
        let mut attrs = Attrs::default();
        let mut i = 0;
        while i < toks.len() {
            let module = scopes.last().map(|s| s.0).unwrap_or(top);
            match &toks[i] {
                Tok::Punct('#') => {
                    i = attribute(toks, i, &mut attrs);
                    continue;
                }
                _ if attrs.cfg_test => {
                    i = skip_item(toks, i);
                    attrs = Attrs::default();
                    continue;
                }
                Tok::Ident(w) if w == "mod" => {
                    if let (Some(Tok::Ident(name)), Some(next)) = (toks.get(i + 1), toks.get(i + 2))
                    {
                        if *next == Tok::Punct(';') {
                            let inline = module != top;
                            let base = if inline {
                                self.modules[module].dir.clone()
                            } else {
                                file_dir.clone()
                            };
                            if let Some(child_file) =
                                child_file(&self.modules[module].dir, &base, name, &attrs)
                            {
                                let dir = children_dir(&child_file, attrs.path.is_some());
                                let child = self.add_child(module, name, usize::MAX, dir);
                                declared.push((child, child_file));
                            }
                            i += 3;
                        } else if *next == Tok::Punct('{') {
                            let dir = self.modules[module].dir.join(name);
                            let child = self.add_child(module, name, file_index, dir);
                            scopes.push((child, depth));
                            depth += 1;
                            i += 3;
                        } else {
                            i += 1;
                        }
                    } else {
                        i += 1;
                    }
                    attrs = Attrs::default();
                    continue;
                }
                Tok::Ident(w) if w == "use" => {
                    let mut trees = Vec::new();
                    i += 1;
                    use_tree(toks, &mut i, Vec::new(), &mut trees);
                    for (segs, alias, glob) in trees {
                        self.add_use(module, segs, alias, glob);
                    }
                    attrs = Attrs::default();
                    continue;
                }
                Tok::Punct('{') => depth += 1,
                Tok::Punct('}') => {
                    depth = depth.saturating_sub(1);
                    while scopes.len() > 1 && scopes.last().is_some_and(|s| s.1 == depth) {
                        scopes.pop();
                    }
                }
                Tok::Ident(first)
                    if toks.get(i + 1) == Some(&Tok::PathSep)
                        && !matches!(
                            i.checked_sub(1).map(|p| &toks[p]),
                            Some(Tok::PathSep | Tok::Punct('$'))
                        ) =>
                {
                    let mut segs = vec![first.clone()];
                    let mut j = i + 1;
                    while toks.get(j) == Some(&Tok::PathSep) {
                        match toks.get(j + 1) {
                            Some(Tok::Ident(s)) => {
                                segs.push(s.clone());
                                j += 2;
                            }
                            _ => break,
                        }
                    }
                    if let Some(raw) = raw_path(module, segs, false) {
                        self.paths.push(raw);
                    }
                    i = j;
                    continue;
                }
                _ => {}
            }
            if matches!(toks[i], Tok::Punct(';' | '{' | '}')) {
                attrs = Attrs::default();
            }
            i += 1;
        }
        declared
    }

    /// Records one path of a `use` tree: the name it binds and the path itself.
    fn add_use(&mut self, module: usize, mut segs: Vec<String>, alias: Option<String>, glob: bool) {
        if segs.last().is_some_and(|s| s == "self") && segs.len() > 1 {
            segs.pop();
        }
        let bound = alias.or_else(|| segs.last().cloned());
        if let Some(raw) = raw_path(module, segs, glob) {
            if let Some(name) = bound.filter(|n| !glob && n != "_" && n != "self") {
                self.modules[module].binds.insert(name, raw.clone());
            }
            self.paths.push(raw);
        }
    }

    /// The absolute module path a raw path stands for (None for another crate's path).
    fn absolute(&self, raw: &RawPath, hops: usize) -> Option<Vec<String>> {
        let module = &self.modules[raw.module];
        let mut base = match raw.anchor {
            Anchor::Crate => Vec::new(),
            Anchor::Current => module.path.clone(),
            Anchor::Named => {
                let first = raw.segs.first()?;
                if module.children.contains_key(first) {
                    module.path.clone()
                } else {
                    let bound = module.binds.get(first).filter(|b| *b != raw && hops < 8)?;
                    let mut out = self.absolute(bound, hops + 1)?;
                    out.extend(raw.segs[1..].iter().cloned());
                    return Some(out);
                }
            }
        };
        if raw.up > base.len() {
            return None;
        }
        base.truncate(base.len() - raw.up);
        base.extend(raw.segs.iter().cloned());
        Some(base)
    }

    /// The module an absolute path falls in (its longest module prefix) and what it names
    /// there: the item, `*`, or `mod <name>` for the module itself.
    fn target(&self, abs: &[String], glob: bool) -> (usize, Option<String>) {
        let mut module = 0;
        let mut k = 0;
        while k < abs.len() {
            match self.modules[module].children.get(&abs[k]) {
                Some(&child) => {
                    module = child;
                    k += 1;
                }
                None => break,
            }
        }
        let name = if k < abs.len() {
            Some(abs[k].clone())
        } else if glob {
            Some("*".to_string())
        } else {
            abs.last().map(|m| format!("mod {m}"))
        };
        (module, name)
    }

    /// True when file `a`'s module is an ancestor of file `b`'s.
    fn file_is_ancestor(&self, a: usize, b: usize) -> bool {
        let pa = &self.modules[self.files[a].1].path;
        let pb = &self.modules[self.files[b].1].path;
        a != b && pb.starts_with(pa)
    }

    /// Where a path leads from its file: following the re-exports of ancestor modules to the
    /// file the name comes from. None when it leaves the crate or names nothing.
    fn resolve(&self, raw: &RawPath) -> Option<(usize, String)> {
        let from = self.modules[raw.module].file;
        let mut abs = self.absolute(raw, 0)?;
        for _ in 0..8 {
            let (module, name) = self.target(&abs, raw.glob);
            let name = name?;
            let to = self.modules[module].file;
            let matched = self.modules[module].path.len();
            let reexport = abs
                .get(matched)
                .filter(|_| self.file_is_ancestor(to, from))
                .and_then(|item| self.modules[module].binds.get(item));
            match reexport {
                Some(bound) => {
                    let mut next = self.absolute(bound, 0)?;
                    next.extend(abs[matched + 1..].iter().cloned());
                    abs = next;
                }
                _ => return Some((to, name)),
            }
        }
        None
    }

    /// The import graph of the crate's files.
    fn graph(&self, root: &Path, label: String) -> Graph {
        let mut g = Graph::new(label);
        g.files = self.files.iter().map(|(p, _)| shown(root, p)).collect();
        for raw in &self.paths {
            let from = self.modules[raw.module].file;
            if let Some((to, name)) = self.resolve(raw)
                && !self.file_is_ancestor(to, from)
                && !self.file_is_ancestor(from, to)
            {
                g.add_edge(from, to, name);
            }
        }
        g
    }
}

/// The file of `mod name;` declared in a module whose children live in `dir` (`base` for a
/// `#[path]`), when it exists.
fn child_file(dir: &Path, base: &Path, name: &str, attrs: &Attrs) -> Option<PathBuf> {
    if let Some(p) = &attrs.path {
        let file = base.join(p);
        return file.is_file().then_some(file);
    }
    [
        dir.join(format!("{name}.rs")),
        dir.join(name).join("mod.rs"),
    ]
    .into_iter()
    .find(|f| f.is_file())
}

/// Where the children of a module file live: beside a `mod.rs` (or a `#[path]` file), else
/// in the directory named after the file.
fn children_dir(file: &Path, by_path: bool) -> PathBuf {
    let parent = file.parent().map(Path::to_path_buf).unwrap_or_default();
    if by_path || file.file_name().is_some_and(|n| n == "mod.rs") {
        parent
    } else {
        parent.join(file.file_stem().unwrap_or_default())
    }
}

/// Reads the attribute at `i` (`#[...]` or `#![...]`) into `attrs`; returns the index after it.
fn attribute(toks: &[Tok], mut i: usize, attrs: &mut Attrs) -> usize {
    i += 1;
    if toks.get(i) == Some(&Tok::Punct('!')) {
        i += 1;
    }
    if toks.get(i) != Some(&Tok::Punct('[')) {
        return i;
    }
    let start = i + 1;
    let mut depth = 0;
    while i < toks.len() {
        match toks[i] {
            Tok::Punct('[') => depth += 1,
            Tok::Punct(']') => {
                depth -= 1;
                if depth == 0 {
                    break;
                }
            }
            _ => {}
        }
        i += 1;
    }
    let body = &toks[start.min(i)..i];
    let is = |k: usize, w: &str| matches!(body.get(k), Some(Tok::Ident(x)) if x == w);
    // `cfg(test)` or `cfg(all(test, ...))`: test code only.
    if is(0, "cfg") && (is(2, "test") || (is(2, "all") && is(4, "test"))) {
        attrs.cfg_test = true;
    }
    if is(0, "path")
        && body.get(1) == Some(&Tok::Punct('='))
        && let Some(Tok::Str(p)) = body.get(2)
    {
        attrs.path = Some(p.clone());
    }
    i + 1
}

/// Skips the item (or field, or statement) that starts at `i`: to its `;` or `,`, or to the
/// end of its first brace block; never past the end of the block around it.
fn skip_item(toks: &[Tok], mut i: usize) -> usize {
    let mut depth = 0i32;
    while i < toks.len() {
        match toks[i] {
            Tok::Punct('{' | '(' | '[') => depth += 1,
            Tok::Punct('}' | ')' | ']') => {
                depth -= 1;
                if depth < 0 {
                    return i;
                }
                if depth == 0 && toks[i] == Tok::Punct('}') {
                    return i + 1;
                }
            }
            Tok::Punct(';' | ',') if depth == 0 => return i + 1,
            _ => {}
        }
        i += 1;
    }
    i
}

/// Reads a `use` tree from `i` (after `use`, or inside braces) into `(path, alias, glob)`s;
/// leaves `i` after the tree (after the `;` at the top level).
fn use_tree(
    toks: &[Tok],
    i: &mut usize,
    prefix: Vec<String>,
    out: &mut Vec<(Vec<String>, Option<String>, bool)>,
) {
    let top = prefix.is_empty();
    let mut segs = prefix;
    if toks.get(*i) == Some(&Tok::PathSep) {
        // `use ::other_crate::...`
        segs.push("::".into());
        *i += 1;
    }
    loop {
        match toks.get(*i) {
            Some(Tok::Ident(s)) => {
                segs.push(s.clone());
                *i += 1;
                if toks.get(*i) == Some(&Tok::PathSep) {
                    *i += 1;
                    continue;
                }
                let mut alias = None;
                if toks.get(*i) == Some(&Tok::Ident("as".into())) {
                    if let Some(Tok::Ident(a)) = toks.get(*i + 1) {
                        alias = Some(a.clone());
                    }
                    *i += 2;
                }
                out.push((segs, alias, false));
                break;
            }
            Some(Tok::Punct('*')) => {
                *i += 1;
                out.push((segs, None, true));
                break;
            }
            Some(Tok::Punct('{')) => {
                *i += 1;
                while *i < toks.len() && toks[*i] != Tok::Punct('}') {
                    use_tree(toks, i, segs.clone(), out);
                    if toks.get(*i) == Some(&Tok::Punct(',')) {
                        *i += 1;
                    } else if toks.get(*i) != Some(&Tok::Punct('}')) {
                        // Not a use tree after all: stop at what follows.
                        break;
                    }
                }
                *i += 1;
                break;
            }
            _ => break,
        }
    }
    if top {
        while *i < toks.len() && toks[*i] != Tok::Punct(';') {
            *i += 1;
        }
        *i += 1;
    }
}

/// A path written in `module` (None for a path of another crate: `::x`, `$crate`).
fn raw_path(module: usize, mut segs: Vec<String>, glob: bool) -> Option<RawPath> {
    let (anchor, skip) = match segs.first().map(String::as_str) {
        Some("crate") => (Anchor::Crate, 1),
        Some("self") => (Anchor::Current, 1),
        Some("super") => (Anchor::Current, 0),
        Some("::") | None => return None,
        Some(_) => (Anchor::Named, 0),
    };
    segs.drain(..skip);
    let up = segs.iter().take_while(|s| *s == "super").count();
    segs.drain(..up);
    Some(RawPath {
        module,
        anchor,
        up,
        segs,
        glob,
    })
}

#[cfg(test)]
#[path = "rust_tests.rs"]
mod tests;
