//! Embeds every scene under `data/scenes/` into the binary as the built-in catalogue.
//!
//! The catalogue is a sorted list of `(name, json)` pairs, where `name` is the path of the
//! file relative to `data/scenes/` without its `.json` extension (`e3`, `stiff/deep_quench`).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn collect(dir: &Path, base: &Path, out: &mut Vec<(String, PathBuf)>) {
    let entries = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("reading the scene directory {}: {e}", dir.display()));
    for entry in entries.flatten() {
        let path = entry.path();
        if path.is_dir() {
            collect(&path, base, out);
        } else if path.extension().is_some_and(|e| e == "json") {
            let rel = path
                .strip_prefix(base)
                .expect("scene path under data/scenes");
            let name = rel
                .with_extension("")
                .components()
                .map(|c| c.as_os_str().to_string_lossy().into_owned())
                .collect::<Vec<_>>()
                .join("/");
            out.push((name, path.canonicalize().expect("scene file path")));
        }
    }
}

fn natural_key(name: &str) -> Vec<(String, u64)> {
    let mut key = Vec::new();
    let mut text = String::new();
    let mut digits = String::new();
    for ch in name.chars().chain(std::iter::once('\0')) {
        if ch.is_ascii_digit() {
            digits.push(ch);
        } else {
            if !digits.is_empty() || ch == '\0' {
                key.push((std::mem::take(&mut text), digits.parse().unwrap_or(0)));
                digits.clear();
            }
            text.push(ch);
        }
    }
    key
}

fn main() {
    // The manifest's directory as cargo gives it to this run, not as it was when this
    // script was compiled (`env!`): a checkout moved or copied with its `target/` reruns
    // the old script binary, which must read the scenes of where it now stands.
    let manifest = std::env::var("CARGO_MANIFEST_DIR").expect("CARGO_MANIFEST_DIR");
    let base = Path::new(&manifest).join("data/scenes");
    println!("cargo:rerun-if-changed=data/scenes");
    let mut scenes = Vec::new();
    collect(&base, &base, &mut scenes);
    assert!(
        !scenes.is_empty(),
        "no scene under {}: the built-in catalogue would be empty",
        base.display()
    );
    // Natural order, so that e2 comes before e10.
    scenes.sort_by_key(|(name, _)| natural_key(name));
    let mut code = String::from("/// Built-in scenes: `(name, JSON text)`, sorted by name.\n");
    code.push_str("pub static BUILTIN_SCENES: &[(&str, &str)] = &[\n");
    for (name, path) in &scenes {
        println!("cargo:rerun-if-changed={}", path.display());
        writeln!(
            code,
            "    ({name:?}, include_str!({:?})),",
            path.display().to_string()
        )
        .unwrap();
    }
    code.push_str("];\n");
    let out = PathBuf::from(std::env::var("OUT_DIR").expect("OUT_DIR")).join("scenes.rs");
    std::fs::write(out, code).expect("write scenes.rs");
}
