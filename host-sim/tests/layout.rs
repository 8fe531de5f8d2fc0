//! The layout's rules, from every `crate::` path outside the modules' tests:
//! the table builder does not reach the simulated crane — from the
//! modules of `src/build/` no module of `src/sim/`, `src/replays/` or
//! `src/studies/` is reached, so a table is built from a crane's
//! description and its session recordings alone, whoever recorded them;
//! and no module circle in crane-sim or crane-core.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The job folders the builder must not reach: the simulated crane, the
/// replays on it, the studies.
const SIMULATION: [&str; 3] = ["sim", "replays", "studies"];

/// The builder's folder.
const BUILDER: &str = "build";

/// Every `.rs` file under `dir` with its module path below the crate root
/// (`build::bake` for `src/build/bake.rs`, `build` for `src/build/mod.rs`,
/// `error` for `src/error.rs`; the crate roots `lib` and `main` too).
fn modules(dir: &Path, prefix: &str, out: &mut BTreeMap<String, String>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        let stem = path.file_stem().unwrap().to_string_lossy().into_owned();
        let id = if prefix.is_empty() {
            stem.clone()
        } else {
            format!("{prefix}::{stem}")
        };
        if path.is_dir() {
            modules(&path, &id, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            let id = if stem == "mod" {
                prefix.to_string()
            } else {
                id
            };
            out.insert(id, std::fs::read_to_string(&path).unwrap());
        }
    }
}

/// The code of a module's file: not its tests, not its comments.
fn code_of(text: &str) -> String {
    text.split("#[cfg(test)]\nmod tests")
        .next()
        .unwrap()
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Each module of `src` (a crate's source folder, relative to host-sim)
/// with the modules its code names as `crate::PATH` (the longest module
/// path that PATH starts with).
fn imports(src: &str) -> BTreeMap<String, BTreeSet<String>> {
    let mut texts = BTreeMap::new();
    modules(
        &Path::new(env!("CARGO_MANIFEST_DIR")).join(src),
        "",
        &mut texts,
    );
    let ids: BTreeSet<String> = texts.keys().cloned().collect();
    texts
        .iter()
        .map(|(id, text)| {
            let code = code_of(text);
            let mut deps = BTreeSet::new();
            // `crate::a::b::…` and the paths in `use crate::{a, b::c}`
            for (i, _) in code.match_indices("crate::") {
                let rest = &code[i + "crate::".len()..];
                let group = match rest.strip_prefix('{') {
                    Some(g) => &g[..g.find('}').unwrap_or(g.len())],
                    None => rest,
                };
                for part in group.split(',') {
                    let path: String = part
                        .trim()
                        .chars()
                        .take_while(|c| c.is_ascii_lowercase() || *c == '_' || *c == ':')
                        .collect();
                    let words: Vec<&str> = path.split("::").filter(|w| !w.is_empty()).collect();
                    let found = (1..=words.len())
                        .rev()
                        .map(|n| words[..n].join("::"))
                        .find(|p| ids.contains(p));
                    if let Some(dep) = found.filter(|d| d != id) {
                        deps.insert(dep);
                    }
                }
            }
            (id.clone(), deps)
        })
        .collect()
}

/// Whether module `id` lies in job folder `folder`.
fn in_folder(id: &str, folder: &str) -> bool {
    id == folder || id.starts_with(&format!("{folder}::"))
}

#[test]
fn the_table_builder_does_not_reach_the_simulated_plant() {
    let graph = imports("src");
    let builder: Vec<String> = graph
        .keys()
        .filter(|m| in_folder(m, BUILDER))
        .cloned()
        .collect();
    assert!(builder.len() > 10, "{} builder modules", builder.len());
    // breadth first, remembering how each module was reached
    let mut via: BTreeMap<String, String> =
        builder.iter().map(|m| (m.clone(), String::new())).collect();
    let mut todo = builder.clone();
    while let Some(m) = todo.pop() {
        for d in &graph[&m] {
            if !via.contains_key(d) {
                via.insert(d.clone(), m.clone());
                todo.push(d.clone());
            }
        }
    }
    for reached in via.keys() {
        if let Some(folder) = SIMULATION.iter().find(|f| in_folder(reached, f)) {
            let mut path = vec![reached.to_string()];
            while let Some(p) = via.get(path.last().unwrap()).filter(|p| !p.is_empty()) {
                path.push(p.clone());
            }
            path.reverse();
            panic!("the builder reaches {folder}/: {}", path.join(" → "));
        }
    }
    // the check sees imports: the simulator's side does reach the plant
    assert!(graph["sim::sim_sessions"].contains("sim::plant"));
    assert!(graph["sim::sim_sessions"].contains("build::sessions"));
}

/// A module circle of `graph`, if there is one (depth first: a module met
/// again while on the path closes a circle).
fn circle(graph: &BTreeMap<String, BTreeSet<String>>) -> Option<Vec<String>> {
    fn visit(
        m: &str,
        graph: &BTreeMap<String, BTreeSet<String>>,
        path: &mut Vec<String>,
        done: &mut BTreeSet<String>,
    ) -> Option<Vec<String>> {
        if let Some(i) = path.iter().position(|p| p == m) {
            let mut c = path[i..].to_vec();
            c.push(m.to_string());
            return Some(c);
        }
        if done.contains(m) {
            return None;
        }
        path.push(m.to_string());
        for d in &graph[m] {
            if let Some(c) = visit(d, graph, path, done) {
                return Some(c);
            }
        }
        path.pop();
        done.insert(m.to_string());
        None
    }
    let mut done = BTreeSet::new();
    graph
        .keys()
        .find_map(|m| visit(m, graph, &mut Vec::new(), &mut done))
}

#[test]
fn no_module_circle_in_crane_sim_or_crane_core() {
    for src in ["src", "../core/src"] {
        let graph = imports(src);
        assert!(graph.len() > 10, "{src}: {} modules", graph.len());
        if let Some(c) = circle(&graph) {
            panic!("{src}: module circle {}", c.join(" → "));
        }
    }
    // the check finds a circle where there is one
    let mut graph = imports("src");
    graph
        .get_mut("build::sessions")
        .unwrap()
        .insert("build::bake".into());
    assert!(circle(&graph).is_some());
}
