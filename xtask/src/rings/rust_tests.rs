use super::*;
use crate::rings::rings;
use crate::rings::tests::TempTree;

fn idents(src: &str) -> Vec<String> {
    tokenize(src)
        .into_iter()
        .filter_map(|t| match t {
            Tok::Ident(s) => Some(s),
            _ => None,
        })
        .collect()
}

#[test]
fn the_tokenizer_drops_comments_strings_chars_and_lifetimes() {
    let src = r####"
        // crate::a::line
        /* crate::b /* nested */ crate::c */
        fn f<'a>(x: &'a str) -> char { let _ = "crate::d \" q"; let _ = r#"crate::e "x""#; 'z' }
        let _ = b'\''; let _ = '\u{1F600}'; let r#type = 1;
    "####;
    assert_eq!(
        idents(src),
        [
            "fn", "f", "x", "str", "char", "let", "_", "let", "_", "let", "_", "let", "_", "let",
            "type"
        ]
    );
    let toks = tokenize("crate::x::Y");
    assert_eq!(toks.len(), 5);
    assert_eq!(toks[1], Tok::PathSep);
}

fn uses(src: &str) -> Vec<(Vec<String>, Option<String>, bool)> {
    let toks = tokenize(src);
    let mut i = 1;
    let mut out = Vec::new();
    use_tree(&toks, &mut i, Vec::new(), &mut out);
    assert_eq!(i, toks.len(), "the tree ends after its `;`");
    out
}

fn segs(s: &str) -> Vec<String> {
    s.split("::").map(String::from).collect()
}

#[test]
fn use_trees_expand() {
    assert_eq!(
        uses("use crate::{a::B as C, d::{self, e::*}, F};"),
        [
            (segs("crate::a::B"), Some("C".into()), false),
            (segs("crate::d::self"), None, false),
            (segs("crate::d::e"), None, true),
            (segs("crate::F"), None, false),
        ]
    );
    assert_eq!(
        uses("use ::std::io;"),
        [(vec!["::".into(), "std".into(), "io".into()], None, false)]
    );
}

#[test]
fn raw_paths_anchor() {
    let p = raw_path(3, segs("super::super::a::B"), false).expect("path");
    assert_eq!((p.anchor, p.up, p.segs), (Anchor::Current, 2, segs("a::B")));
    let p = raw_path(3, segs("self::a"), true).expect("path");
    assert_eq!((p.anchor, p.up, p.glob), (Anchor::Current, 0, true));
    let p = raw_path(3, segs("crate::a"), false).expect("path");
    assert_eq!((p.anchor, p.segs), (Anchor::Crate, segs("a")));
    assert!(raw_path(3, vec!["::".into(), "std".into()], false).is_none());
}

/// The edges of a crate written into a temp tree, as `from -> to: names` lines.
fn edges(t: &TempTree, files: &[(&str, &str)]) -> Vec<String> {
    for (path, text) in files {
        t.write(path, text);
    }
    let krate = Crate::load(&t.0.join("src/lib.rs")).expect("crate");
    let g = krate.graph(&t.0, "test".into());
    g.edges
        .iter()
        .map(|((a, b), names)| {
            let names: Vec<&str> = names.iter().map(String::as_str).collect();
            format!("{} -> {}: {}", g.files[*a], g.files[*b], names.join(", "))
        })
        .collect()
}

#[test]
fn paths_resolve_to_the_files_they_name() {
    let t = TempTree::new("rust-resolve");
    let mut found = edges(
        &t,
        &[
            (
                "src/lib.rs",
                "mod plan;\npub mod run;\n#[path = \"odd_name.rs\"]\nmod odd;\npub struct Error;\npub use run::Record;\n",
            ),
            (
                "src/plan.rs",
                "pub struct Plan;\nfn f() { let _ = super::odd::g(); }\n",
            ),
            ("src/odd_name.rs", "pub fn g() {}\n"),
            (
                "src/run/mod.rs",
                "mod record;\nmod survey_loop;\npub use record::Record;\npub struct Run;\n",
            ),
            (
                "src/run/record.rs",
                "use crate::{Error, plan::{self, Plan}};\npub struct Record;\nfn f() -> crate::run::Run { plan::helper() }\n",
            ),
            (
                "src/run/survey_loop.rs",
                "use super::Record;\nuse crate::Record as Again;\nuse std::io;\nmod inner {\n    use super::super::record::Record;\n}\n#[cfg(test)]\nmod tests {\n    use crate::plan::Plan;\n}\n#[cfg(test)]\nmod more_tests;\n",
            ),
        ],
    );
    found.sort();
    assert_eq!(
        found,
        [
            "src/plan.rs -> src/odd_name.rs: g",
            "src/run/record.rs -> src/plan.rs: Plan, helper, mod plan",
            "src/run/survey_loop.rs -> src/run/record.rs: Record",
        ]
    );
}

#[test]
fn a_ring_of_cousins_and_a_tree_without_one() {
    let t = TempTree::new("rust-ring");
    let files = [
        (
            "src/lib.rs",
            "mod plan;\nmod run;\nuse run::position::Fix;\n",
        ),
        (
            "src/plan.rs",
            "pub struct Plan(crate::run::position::Fix);\n",
        ),
        ("src/run.rs", "pub mod position;\npub mod record;\n"),
        (
            "src/run/position.rs",
            "pub struct Fix;\nfn f(r: &super::record::Record) {}\n",
        ),
        (
            "src/run/record.rs",
            "use crate::plan::Plan;\npub struct Record;\n",
        ),
    ];
    edges(&t, &files);
    let krate = Crate::load(&t.0.join("src/lib.rs")).expect("crate");
    let found = rings(&krate.graph(&t.0, "test".into()));
    assert_eq!(found.len(), 1);
    assert_eq!(
        found[0].files,
        ["src/plan.rs", "src/run/position.rs", "src/run/record.rs"]
    );
    t.write("src/run/record.rs", "pub struct Record;\n");
    let krate = Crate::load(&t.0.join("src/lib.rs")).expect("crate");
    assert!(rings(&krate.graph(&t.0, "test".into())).is_empty());
}
