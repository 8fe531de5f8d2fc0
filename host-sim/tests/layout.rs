//! The layout's rules, from every `crate::` path outside the modules' tests:
//! the table builder does not reach the simulated plant — from the
//! builder's modules (`bake`, `commissioning`, `calibrate`, `load_points`,
//! `oil_points`, `trim_design`, `provisional`, `sessions`, `recording`) no
//! module of the
//! simulation is reached, so a table is built from a crane's description
//! and its session recordings alone, whoever recorded them; and no module
//! circle in crane-sim or crane-core.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// The modules of the simulation the builder must not reach.
const SIMULATION: [&str; 9] = [
    "plant",
    "hydraulics",
    "rigid_body",
    "cranes",
    "conditions",
    "replay",
    "sensors",
    "scene",
    "sim_sessions",
];

/// The builder's modules.
const BUILDER: [&str; 9] = [
    "bake",
    "commissioning",
    "calibrate",
    "load_points",
    "oil_points",
    "trim_design",
    "provisional",
    "sessions",
    "recording",
];

/// Each module of `src` (a crate's source folder, relative to host-sim)
/// with the modules its code (not its tests, not its comments) names as
/// `crate::NAME`.
fn imports(src: &str) -> BTreeMap<String, BTreeSet<String>> {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join(src);
    let mut names = BTreeSet::new();
    let mut texts = BTreeMap::new();
    for entry in std::fs::read_dir(&src).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "rs") {
            let name = path.file_stem().unwrap().to_string_lossy().into_owned();
            let text = std::fs::read_to_string(&path).unwrap();
            let code = text
                .split("#[cfg(test)]\nmod tests")
                .next()
                .unwrap()
                .lines()
                .filter(|l| !l.trim_start().starts_with("//"))
                .collect::<Vec<_>>()
                .join("\n");
            names.insert(name.clone());
            texts.insert(name, code);
        }
    }
    texts
        .into_iter()
        .map(|(name, code)| {
            let mut deps = BTreeSet::new();
            // `crate::a::…` and the names in `use crate::{a, b::c}`
            for (i, _) in code.match_indices("crate::") {
                let rest = &code[i + "crate::".len()..];
                // `crate::{a, b::c}` names several modules, `crate::a::…` one
                let group = match rest.strip_prefix('{') {
                    Some(g) => &g[..g.find('}').unwrap_or(g.len())],
                    None => &rest[..rest.find("::").unwrap_or(rest.len())],
                };
                for part in group.split(',') {
                    let word: String = part
                        .trim()
                        .chars()
                        .take_while(|c| c.is_ascii_lowercase() || *c == '_')
                        .collect();
                    if names.contains(&word) && word != name {
                        deps.insert(word);
                    }
                }
            }
            (name, deps)
        })
        .collect()
}

#[test]
fn the_table_builder_does_not_reach_the_simulated_plant() {
    let graph = imports("src");
    for m in BUILDER {
        assert!(graph.contains_key(m), "no module {m}");
    }
    // breadth first, remembering how each module was reached
    let mut via: BTreeMap<String, String> = BUILDER
        .iter()
        .map(|m| (m.to_string(), String::new()))
        .collect();
    let mut todo: Vec<String> = BUILDER.iter().map(|m| m.to_string()).collect();
    while let Some(m) = todo.pop() {
        for d in &graph[&m] {
            if !via.contains_key(d) {
                via.insert(d.clone(), m.clone());
                todo.push(d.clone());
            }
        }
    }
    for sim in SIMULATION {
        if via.contains_key(sim) {
            let mut path = vec![sim.to_string()];
            while let Some(p) = via.get(path.last().unwrap()).filter(|p| !p.is_empty()) {
                path.push(p.clone());
            }
            path.reverse();
            panic!("the builder reaches {sim}: {}", path.join(" → "));
        }
    }
    // the check sees imports: the simulator's side does reach the plant
    assert!(graph["sim_sessions"].contains("plant"));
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
    graph.get_mut("sessions").unwrap().insert("bake".into());
    assert!(circle(&graph).is_some());
}
