//! Embeds the bundled tasks (`tasks/scenes/*.toml` and the plans their `[task] plan` names,
//! in `tasks/plans/`) into the library, so that an installed `trex-host demo` needs no files
//! beside it. A new task is a scene and a plan dropped into those folders: this script lists
//! whatever is there. Two scenes may name one plan (the same task in another start state).

use std::fmt::Write;
use std::path::Path;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("tasks");
    println!("cargo::rerun-if-changed={}", root.display());
    let mut table = String::from("&[\n");
    for (name, scene) in files(&root.join("scenes"), "toml") {
        let plan = named_plan(&scene).map(|p| scene.parent().expect("a scene's folder").join(p));
        let plan = if let Some(plan) = plan.filter(|p| p.is_file()) {
            format!("Some(include_str!({:?}))", plan.display().to_string())
        } else {
            "None".to_string()
        };
        let scene = format!("include_str!({:?})", scene.display().to_string());
        writeln!(
            table,
            "    Bundled {{ name: {name:?}, scene: {scene}, plan: {plan} }},"
        )
        .expect("writing to a String");
    }
    table.push(']');
    let out = Path::new(&std::env::var("OUT_DIR").expect("cargo sets OUT_DIR")).join("tasks.rs");
    std::fs::write(out, table).expect("cannot write the bundled-task table");
}

/// The plan a scene's `[task] plan` names, relative to the scene file.
fn named_plan(scene: &Path) -> Option<String> {
    let text =
        std::fs::read_to_string(scene).unwrap_or_else(|e| panic!("{}: {e}", scene.display()));
    let value: toml::Table =
        toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", scene.display()));
    Some(value.get("task")?.get("plan")?.as_str()?.to_string())
}

/// `(stem, path)` of every `*.ext` in `dir`, sorted by name.
fn files(dir: &Path, ext: &str) -> Vec<(String, std::path::PathBuf)> {
    let mut files: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == ext))
        .filter_map(|p| Some((p.file_stem()?.to_str()?.to_string(), p)))
        .collect();
    files.sort();
    files
}
