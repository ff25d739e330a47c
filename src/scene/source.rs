//! Where a scene's text comes from (a file or the built-in catalogue), and how it becomes a
//! [`Scene`]: JSON, `--set KEY=VALUE` overrides by dotted key, then deserialisation.

use super::spec::Scene;
use crate::error::SceneError;
use serde_json::Value;

include!(concat!(env!("OUT_DIR"), "/scenes.rs"));

/// Where a scene came from: a built-in name or a file.
pub fn load_text(name_or_path: &str) -> Result<String, SceneError> {
    let path = std::path::Path::new(name_or_path);
    if path.is_file() {
        return std::fs::read_to_string(path)
            .map_err(|e| SceneError::new("scene", name_or_path, format!("a readable file ({e})")));
    }
    let key = name_or_path.trim_end_matches(".json");
    if let Some((_, text)) = BUILTIN_SCENES.iter().find(|(n, _)| *n == key) {
        return Ok((*text).to_string());
    }
    Err(SceneError::new(
        "scene",
        name_or_path,
        "a scene file or a built-in scene (see `demix scenes`)",
    ))
}

/// Parses scene text, applies `KEY=VALUE` overrides by dotted path, and deserialises.
pub fn parse(text: &str, overrides: &[String]) -> Result<Scene, SceneError> {
    let mut value: Value = serde_json::from_str(text)
        .map_err(|e| SceneError::new("scene", "(file)", format!("valid JSON ({e})")))?;
    for o in overrides {
        apply_override(&mut value, o)?;
    }
    default_fluctuating_method(&mut value);
    // From a borrow of the tree, so that an error can show the value it failed at.
    serde_path_to_error::deserialize(&value).map_err(|e| {
        let key = e.path().to_string();
        let shown = value_at(&value, e.path()).map_or_else(|| "(as given)".into(), shown);
        SceneError::new(&key, shown, allowed(&e.inner().to_string()))
    })
}

/// A fluctuating scene (`fluctuations.k_B > 0`) that names no `solver.method` gets
/// `metropolis_pairs`, the scheme whose equilibrium is exact at any step, in place of the
/// deterministic default `cvode` (which integrates ordinary differential equations only,
/// so with fluctuations it could only be refused). A method the scene or a `--set` names
/// is kept as given. Written into the tree, so the run's `scene.json` records the method
/// used. (The built-in scenes name no method, so `--set fluctuations.k_B=1` is enough.)
fn default_fluctuating_method(root: &mut Value) {
    let fluctuating = root
        .get("fluctuations")
        .and_then(|f| f.get("k_B"))
        .and_then(Value::as_f64)
        .is_some_and(|k| k > 0.0);
    if !fluctuating {
        return;
    }
    let Value::Object(map) = root else {
        return;
    };
    let solver = map
        .entry("solver")
        .or_insert_with(|| Value::Object(Default::default()));
    if let Value::Object(s) = solver {
        s.entry("method")
            .or_insert_with(|| Value::String("metropolis_pairs".into()));
    }
}

/// The value at `path` in `root`, if there is one.
fn value_at<'a>(root: &'a Value, path: &serde_path_to_error::Path) -> Option<&'a Value> {
    use serde_path_to_error::Segment;
    path.iter().try_fold(root, |node, segment| match segment {
        Segment::Map { key } => node.get(key),
        Segment::Seq { index } => node.get(index),
        Segment::Enum { .. } | Segment::Unknown => None,
    })
}

/// A value as JSON, cut short past 60 characters (a whole section or list is long).
fn shown(v: &Value) -> String {
    let text = v.to_string();
    match text.char_indices().nth(60) {
        Some((cut, _)) => format!("{}...", &text[..cut]),
        None => text,
    }
}

/// What a value of the wrong kind should have been, from serde's message (`invalid type:
/// string "nan", expected f64`): the expected kind, its Rust type named in words. Other
/// messages (unknown fields and variants, with the ones allowed) as they are.
fn allowed(message: &str) -> String {
    let wrong = message.starts_with("invalid type") || message.starts_with("invalid value");
    match message.rsplit_once(", expected ") {
        Some((_, expected)) if wrong => match expected {
            "f64" | "f32" => "a number (finite, as JSON writes it)".into(),
            "usize" | "u64" | "u32" | "u16" | "u8" => "a whole number, 0 or more".into(),
            "i64" | "i32" => "a whole number".into(),
            other if other.starts_with("struct ") => "a section: a JSON object of its keys".into(),
            other => other.to_string(),
        },
        _ => message.to_string(),
    }
}

/// Sets `key.path=value` in a JSON tree. The value is read as JSON, else as a string.
pub fn apply_override(root: &mut Value, assignment: &str) -> Result<(), SceneError> {
    let Some((key, raw)) = assignment.split_once('=') else {
        return Err(SceneError::new(
            "--set",
            assignment,
            "KEY=VALUE with a dotted key, e.g. initial.temperature=0.95",
        ));
    };
    let key = key.trim();
    let value: Value =
        serde_json::from_str(raw.trim()).unwrap_or_else(|_| Value::String(raw.trim().into()));
    let parts: Vec<&str> = key.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(SceneError::new(
            "--set",
            assignment,
            "a dotted key such as run.t_end",
        ));
    }
    let mut node = root;
    for p in &parts[..parts.len() - 1] {
        let Value::Object(map) = node else {
            return Err(SceneError::new(key, raw, "a key inside a section"));
        };
        node = map
            .entry(p.to_string())
            .or_insert_with(|| Value::Object(Default::default()));
    }
    let Value::Object(map) = node else {
        return Err(SceneError::new(key, raw, "a key inside a section"));
    };
    let last = parts[parts.len() - 1].to_string();
    // Giving one of the two initial-energy keys replaces the other.
    if parts.len() == 2 && parts[0] == "initial" {
        match last.as_str() {
            "temperature" => {
                map.remove("energy_per_molecule");
            }
            "energy_per_molecule" => {
                map.remove("temperature");
            }
            _ => {}
        }
    }
    map.insert(last, value);
    Ok(())
}
