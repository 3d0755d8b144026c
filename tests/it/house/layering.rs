//! The layering, as a test: every path of `src/**.rs` that names the crate's own modules
//! (`use crate::…`, `super::…`, `self::…`, and `crate::…` written inline, in macro bodies too)
//! is read with `syn`, resolved to the module it names, and checked against the floors and
//! arrows of `docs/architecture.md` (its `layers` block is the one place they are written; this
//! test reads it):
//!
//! - an import from a module on one floor to a module on a higher floor fails, and so does a
//!   sideways import (same floor) that the document does not list;
//! - inside every folder (the child modules of one module), the imports between siblings must
//!   form no cycle. A module's use of its parent's own items (`super::Error` in `ml/model.rs`)
//!   is not a sibling import; an import through a parent's re-export counts as an import of the
//!   parent, so it is not one either (the test reads paths as written, without name
//!   resolution).
//!
//! A cycle can be allowed by name below while the work that removes it is under way; the test
//! still prints it, and fails when an entry no longer matches a cycle.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use syn::visit::Visit;

/// Cycles known and being removed elsewhere: (folder, its members in the cycle). Printed, not
/// failed. Drop an entry when its cycle is gone (the test fails on an entry that no longer
/// matches a cycle, so the list cannot go stale).
const ALLOWED_CYCLES: &[(&str, &[&str])] = &[];

type ModPath = Vec<String>;

fn show(m: &[String]) -> String {
    if m.is_empty() {
        "crate".into()
    } else {
        m.join("::")
    }
}

/// The floors and sideways arrows, from the `layers` block of `docs/architecture.md`.
#[derive(Debug)]
struct Layers {
    floor: BTreeMap<String, usize>,
    sideways: BTreeSet<(String, String)>,
}

fn layers_from(doc: &str) -> Layers {
    let block = doc
        .split("```layers\n")
        .nth(1)
        .and_then(|rest| rest.split("```").next())
        .expect("docs/architecture.md has a ```layers block");
    let mut floor = BTreeMap::new();
    let mut sideways = BTreeSet::new();
    for line in block.lines().map(str::trim).filter(|l| !l.is_empty()) {
        if let Some(rest) = line.strip_prefix("floor ") {
            let (n, modules) = rest.split_once(':').expect("`floor N: modules`");
            let n: usize = n.trim().parse().expect("a floor number");
            for m in modules.split_whitespace() {
                assert!(
                    floor.insert(m.to_string(), n).is_none(),
                    "{m} on two floors"
                );
            }
        } else if let Some(rest) = line.strip_prefix("sideways:") {
            let (from, to) = rest.split_once("->").expect("`sideways: a -> b`");
            sideways.insert((from.trim().to_string(), to.trim().to_string()));
        } else {
            panic!("docs/architecture.md layers block: cannot read `{line}`");
        }
    }
    Layers { floor, sideways }
}

/// One reference from a module to another, with the text and file it was read from.
#[derive(Debug, Clone)]
struct Edge {
    from: ModPath,
    to: ModPath,
    file: PathBuf,
    text: String,
}

/// The crate's module tree: every file module, and the inline modules found while parsing.
#[derive(Default)]
struct Modules {
    known: BTreeSet<ModPath>,
}

impl Modules {
    /// The longest known module that `path` starts with.
    fn module_of(&self, path: &[String]) -> ModPath {
        (0..=path.len())
            .rev()
            .map(|n| path[..n].to_vec())
            .find(|p| self.known.contains(p))
            .unwrap_or_default()
    }
}

/// The module path of a source file under `src/` (`src/core/identify/ml.rs` ->
/// `core::identify::ml`; `mod.rs` and `lib.rs` name their folder).
fn file_module(src: &Path, file: &Path) -> ModPath {
    let rel = file.strip_prefix(src).expect("under src");
    let mut parts: Vec<String> = rel
        .components()
        .map(|c| c.as_os_str().to_string_lossy().into_owned())
        .collect();
    let last = parts.pop().expect("a file name");
    let stem = last.trim_end_matches(".rs");
    if stem != "mod" && stem != "lib" {
        parts.push(stem.to_string());
    }
    parts
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).expect("read src") {
        let path = entry.expect("dir entry").path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Collects the paths of one file, resolved against the module they are written in.
struct Collector<'a> {
    file: PathBuf,
    module: ModPath,
    raw: &'a mut Vec<(ModPath, Vec<String>, PathBuf)>,
    inline: &'a mut BTreeSet<ModPath>,
}

impl Collector<'_> {
    /// `crate`/`super`/`self` paths, made absolute; others (external crates, locals) are not
    /// the crate's modules.
    fn push(&mut self, segments: Vec<String>) {
        let Some(first) = segments.first() else {
            return;
        };
        let mut base = match first.as_str() {
            "crate" => Vec::new(),
            "super" | "self" => self.module.clone(),
            _ => return,
        };
        let mut rest = &segments[..];
        if first == "crate" {
            rest = &rest[1..];
        }
        while let Some(head) = rest.first() {
            match head.as_str() {
                "super" => {
                    base.pop();
                }
                "self" => {}
                _ => break,
            }
            rest = &rest[1..];
        }
        base.extend(rest.iter().cloned());
        self.raw
            .push((self.module.clone(), base, self.file.clone()));
    }

    fn use_tree(&mut self, prefix: &mut Vec<String>, tree: &syn::UseTree) {
        match tree {
            syn::UseTree::Path(p) => {
                prefix.push(p.ident.to_string());
                self.use_tree(prefix, &p.tree);
                prefix.pop();
            }
            syn::UseTree::Name(n) => {
                let mut full = prefix.clone();
                full.push(n.ident.to_string());
                self.push(full);
            }
            syn::UseTree::Rename(r) => {
                let mut full = prefix.clone();
                full.push(r.ident.to_string());
                self.push(full);
            }
            syn::UseTree::Glob(_) => self.push(prefix.clone()),
            syn::UseTree::Group(g) => {
                for t in &g.items {
                    self.use_tree(prefix, t);
                }
            }
        }
    }

    /// Paths inside a macro's tokens (`tokio::select!`, `format!`, `matches!`): every run
    /// `crate :: a :: b`, `super :: …`, `self :: …`.
    fn tokens(&mut self, tokens: proc_macro2::TokenStream) {
        let trees: Vec<proc_macro2::TokenTree> = tokens.into_iter().collect();
        let mut i = 0;
        while i < trees.len() {
            match &trees[i] {
                proc_macro2::TokenTree::Group(g) => self.tokens(g.stream()),
                proc_macro2::TokenTree::Ident(id)
                    if ["crate", "super", "self"].contains(&id.to_string().as_str()) =>
                {
                    let mut segments = vec![id.to_string()];
                    let mut j = i + 1;
                    // `::` is two `:` puncts, then an ident.
                    loop {
                        let colons = matches!((&trees.get(j), &trees.get(j + 1)),
                            (Some(proc_macro2::TokenTree::Punct(a)), Some(proc_macro2::TokenTree::Punct(b)))
                                if a.as_char() == ':' && b.as_char() == ':');
                        match (colons, trees.get(j + 2)) {
                            (true, Some(proc_macro2::TokenTree::Ident(next))) => {
                                segments.push(next.to_string());
                                j += 3;
                            }
                            _ => break,
                        }
                    }
                    if segments.len() > 1 {
                        self.push(segments);
                    }
                    i = j;
                    continue;
                }
                _ => {}
            }
            i += 1;
        }
    }
}

impl<'ast> Visit<'ast> for Collector<'_> {
    fn visit_item_mod(&mut self, m: &'ast syn::ItemMod) {
        self.module.push(m.ident.to_string());
        if m.content.is_some() {
            self.inline.insert(self.module.clone());
        }
        syn::visit::visit_item_mod(self, m);
        self.module.pop();
    }

    fn visit_item_use(&mut self, u: &'ast syn::ItemUse) {
        self.use_tree(&mut Vec::new(), &u.tree);
    }

    fn visit_path(&mut self, p: &'ast syn::Path) {
        self.push(p.segments.iter().map(|s| s.ident.to_string()).collect());
        syn::visit::visit_path(self, p);
    }

    fn visit_macro(&mut self, m: &'ast syn::Macro) {
        self.tokens(m.tokens.clone());
        syn::visit::visit_macro(self, m);
    }
}

/// Every reference between the crate's modules in `src/`.
fn edges(src: &Path) -> (Modules, Vec<Edge>) {
    let mut files = Vec::new();
    rust_files(src, &mut files);
    files.sort();
    // The binary is a crate of its own (`scpcal::…`), not a module of the library.
    files.retain(|f| f.file_name().is_none_or(|n| n != "main.rs") || f.parent() != Some(src));
    let mut modules = Modules::default();
    for f in &files {
        modules.known.insert(file_module(src, f));
    }
    let mut raw = Vec::new();
    let mut inline = BTreeSet::new();
    for f in &files {
        let text = std::fs::read_to_string(f).expect("read a source file");
        let ast = syn::parse_file(&text).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
        let mut c = Collector {
            file: f.clone(),
            module: file_module(src, f),
            raw: &mut raw,
            inline: &mut inline,
        };
        c.visit_file(&ast);
    }
    modules.known.extend(inline);
    let edges = raw
        .into_iter()
        .map(|(from, path, file)| Edge {
            to: modules.module_of(&path),
            from,
            file,
            text: show(&path),
        })
        .filter(|e| e.from != e.to)
        .collect();
    (modules, edges)
}

/// Arrows up a floor, or sideways without the document's leave.
fn layer_violations(layers: &Layers, edges: &[Edge]) -> Vec<String> {
    let mut out = BTreeSet::new();
    for e in edges {
        let (Some(a), Some(b)) = (e.from.first(), e.to.first()) else {
            continue;
        };
        if a == b {
            continue;
        }
        let floor = |m: &String| {
            *layers
                .floor
                .get(m)
                .unwrap_or_else(|| panic!("module `{m}` is on no floor of docs/architecture.md"))
        };
        let (fa, fb) = (floor(a), floor(b));
        let allowed = fb < fa || (fb == fa && layers.sideways.contains(&(a.clone(), b.clone())));
        if !allowed {
            let why = if fb > fa {
                "up a floor"
            } else {
                "sideways, not listed"
            };
            out.insert(format!(
                "{a} (floor {fa}) -> {b} (floor {fb}), {why}: `{}` in {}",
                e.text,
                e.file.display()
            ));
        }
    }
    out.into_iter().collect()
}

/// The cycles among siblings: per folder, the strongly connected components of more than one
/// member, as (folder, members, the edges inside with one example each).
fn sibling_cycles(edges: &[Edge]) -> Vec<(String, Vec<String>, Vec<String>)> {
    // folder -> (child -> (child -> example))
    let mut graphs: BTreeMap<ModPath, BTreeMap<String, BTreeMap<String, String>>> = BTreeMap::new();
    for e in edges {
        let common = e.from.iter().zip(&e.to).take_while(|(a, b)| a == b).count();
        if common >= e.from.len() || common >= e.to.len() {
            continue; // to an ancestor's own items, or into its own subtree
        }
        let folder = e.from[..common].to_vec();
        let (a, b) = (e.from[common].clone(), e.to[common].clone());
        graphs
            .entry(folder)
            .or_default()
            .entry(a)
            .or_default()
            .entry(b)
            .or_insert_with(|| format!("`{}` in {}", e.text, e.file.display()));
    }
    let mut out = Vec::new();
    for (folder, graph) in graphs {
        for component in strongly_connected(&graph) {
            if component.len() < 2 {
                continue;
            }
            let members: BTreeSet<&String> = component.iter().collect();
            let mut inside = Vec::new();
            for a in &component {
                for (b, example) in graph.get(a).into_iter().flatten() {
                    if members.contains(b) {
                        inside.push(format!("{a} -> {b}: {example}"));
                    }
                }
            }
            let mut sorted = component.clone();
            sorted.sort();
            out.push((show(&folder), sorted, inside));
        }
    }
    out
}

/// Tarjan's algorithm over a small graph of names.
fn strongly_connected(graph: &BTreeMap<String, BTreeMap<String, String>>) -> Vec<Vec<String>> {
    struct State<'g> {
        graph: &'g BTreeMap<String, BTreeMap<String, String>>,
        index: BTreeMap<&'g str, usize>,
        low: BTreeMap<&'g str, usize>,
        stack: Vec<&'g str>,
        on_stack: BTreeSet<&'g str>,
        out: Vec<Vec<String>>,
    }
    fn visit<'g>(s: &mut State<'g>, v: &'g str) {
        let n = s.index.len();
        s.index.insert(v, n);
        s.low.insert(v, n);
        s.stack.push(v);
        s.on_stack.insert(v);
        for w in s.graph.get(v).into_iter().flat_map(|m| m.keys()) {
            let w = w.as_str();
            if !s.index.contains_key(w) {
                visit(s, w);
                let lw = s.low[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(lw);
            } else if s.on_stack.contains(w) {
                let iw = s.index[w];
                let lv = s.low.get_mut(v).expect("visited");
                *lv = (*lv).min(iw);
            }
        }
        if s.low[v] == s.index[v] {
            let mut component = Vec::new();
            while let Some(w) = s.stack.pop() {
                s.on_stack.remove(w);
                component.push(w.to_string());
                if w == v {
                    break;
                }
            }
            s.out.push(component);
        }
    }
    let mut s = State {
        graph,
        index: BTreeMap::new(),
        low: BTreeMap::new(),
        stack: Vec::new(),
        on_stack: BTreeSet::new(),
        out: Vec::new(),
    };
    for v in graph.keys() {
        if !s.index.contains_key(v.as_str()) {
            visit(&mut s, v);
        }
    }
    s.out
}

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

#[test]
fn no_import_runs_up_a_floor_and_no_folder_has_a_cycle() {
    let layers = layers_from(
        &std::fs::read_to_string(root().join("docs/architecture.md")).expect("the document"),
    );
    let (modules, edges) = edges(&root().join("src"));
    assert!(modules.known.len() > 100, "the module tree was read");
    // Every top-level module is on a floor (a new one must be placed in the document).
    for m in modules.known.iter().filter(|m| m.len() == 1) {
        assert!(
            layers.floor.contains_key(&m[0]),
            "module `{}` is on no floor of docs/architecture.md",
            m[0]
        );
    }
    let violations = layer_violations(&layers, &edges);
    let cycles = sibling_cycles(&edges);
    let mut failures: Vec<String> = violations;
    let mut allowed_seen = BTreeSet::new();
    for (folder, members, inside) in &cycles {
        let allowed = ALLOWED_CYCLES
            .iter()
            .position(|(f, m)| f == folder && m.iter().eq(members.iter()));
        let text = format!(
            "cycle in {folder}: {}\n      {}",
            members.join(", "),
            inside.join("\n      ")
        );
        match allowed {
            Some(i) => {
                allowed_seen.insert(i);
                println!("allowed for now (being removed): {text}");
            }
            None => failures.push(text),
        }
    }
    for (i, (folder, members)) in ALLOWED_CYCLES.iter().enumerate() {
        if !allowed_seen.contains(&i) {
            failures.push(format!(
                "ALLOWED_CYCLES lists {folder}: {} but that cycle is gone: drop the entry",
                members.join(", ")
            ));
        }
    }
    println!(
        "{} references read, {} cycles ({} allowed by name)",
        edges.len(),
        cycles.len(),
        allowed_seen.len()
    );
    assert!(failures.is_empty(), "\n  {}\n", failures.join("\n  "));
}

/// The checker itself finds what it is for: an upward import, an unlisted sideways one and a
/// cycle, on edges made up for the purpose.
#[test]
fn the_checker_finds_an_upward_import_and_a_cycle() {
    let layers = layers_from(
        "```layers\nfloor 0: core\nfloor 1: format report\nfloor 2: daemon\nsideways: format -> report\n```",
    );
    let edge = |from: &str, to: &str| Edge {
        from: from.split("::").map(String::from).collect(),
        to: to.split("::").map(String::from).collect(),
        file: PathBuf::from("src/made_up.rs"),
        text: to.into(),
    };
    let fine = [
        edge("daemon::store", "core::pose"),
        edge("format::dataset", "report::svg"),
    ];
    assert!(layer_violations(&layers, &fine).is_empty());
    let up = layer_violations(&layers, &[edge("core::pose", "daemon::store")]);
    assert_eq!(up.len(), 1, "{up:?}");
    assert!(up[0].contains("up a floor"), "{up:?}");
    let sideways = layer_violations(&layers, &[edge("report::svg", "format::dataset")]);
    assert!(sideways[0].contains("sideways"), "{sideways:?}");
    let cycle = sibling_cycles(&[
        edge("core::identify::ml::model", "core::identify::prior"),
        edge("core::identify::prior", "core::identify::ml"),
        edge("core::identify::ml::model", "core::identify::ml"),
        edge("core::identify::seed", "core::identify"),
    ]);
    assert_eq!(cycle.len(), 1, "{cycle:?}");
    assert_eq!(cycle[0].0, "core::identify");
    assert_eq!(cycle[0].1, ["ml", "prior"]);
}
