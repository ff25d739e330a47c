//! Bad input to the real `demix` binary: every class of invalid scene, unknown keys, bad
//! `--set` overrides, an existing output directory, an RK4 step above its stability limit,
//! bad `--init` snapshots, an unknown built-in scene and a bad `thermo` argument.
//!
//! Every invalid input must give a clean error (exit status 2 for input the user can fix,
//! and never a panic) whose message names the key and the offending value.

use demix::app::summary::{Derived, SolverReport, Status, Summary};
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::Command;
use tempfile::TempDir;

/// What one run of the binary gave.
struct Outcome {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

/// Runs `demix args...` and checks that it did not panic, whatever else it did.
fn demix<S: AsRef<std::ffi::OsStr>>(args: &[S]) -> Outcome {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_demix"));
    cmd.args(args);
    outcome(cmd, args)
}

/// Runs `cmd` (demix with `args`, perhaps behind a wrapper) and checks that it did not
/// panic, whatever else it did.
fn outcome<S: AsRef<std::ffi::OsStr>>(mut cmd: Command, args: &[S]) -> Outcome {
    let out = cmd.output().expect("the demix binary starts");
    let o = Outcome {
        code: out.status.code(),
        stdout: String::from_utf8_lossy(&out.stdout).into_owned(),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
    };
    assert!(
        !o.stderr.contains("panicked"),
        "demix panicked on {:?}:\n{}",
        args.iter().map(|a| a.as_ref()).collect::<Vec<_>>(),
        o.stderr
    );
    o
}

/// Asserts exit status 2 and that stderr contains every one of `needles`.
#[track_caller]
fn assert_exit2(o: &Outcome, needles: &[&str]) {
    assert_eq!(
        o.code,
        Some(2),
        "expected exit status 2; stdout:\n{}\nstderr:\n{}",
        o.stdout,
        o.stderr
    );
    assert!(
        o.stderr.contains("demix: error:"),
        "no error line in stderr:\n{}",
        o.stderr
    );
    for n in needles {
        assert!(o.stderr.contains(n), "stderr lacks {n:?}:\n{}", o.stderr);
    }
}

#[track_caller]
fn assert_success(o: &Outcome) {
    assert_eq!(
        o.code,
        Some(0),
        "expected success; stdout:\n{}\nstderr:\n{}",
        o.stdout,
        o.stderr
    );
}

/// A small valid scene: 8x8 particles, T = 0.6, a run of t_end = 1 with two outputs.
fn base_scene() -> Value {
    json!({
        "name": "tiny",
        "description": "bad-input test scene",
        "lattice": { "dim": 2, "particles_per_side": 8, "box": 40, "overlap": 2.5 },
        "fluid": { "density": 0.3, "alpha": 1, "delta": 0 },
        "transport": { "diffusion": 0.01, "soret": 0, "conductivity": 0.45 },
        "surface_tension": 0,
        "initial": { "mass_fraction": 0.5, "temperature": 0.6, "noise": 0.002, "seed": 1 },
        "run": { "t_end": 1, "outputs": 2, "spacing": "linear", "snapshots": 1 },
        "solver": { "method": "rk4" }
    })
}

/// Sets the dotted key `path` of `scene` to `value`, creating sections as needed.
fn set(scene: &mut Value, path: &str, value: Value) {
    let mut node = scene;
    let parts: Vec<&str> = path.split('.').collect();
    for p in &parts[..parts.len() - 1] {
        node = node
            .as_object_mut()
            .expect("a section")
            .entry(p.to_string())
            .or_insert_with(|| json!({}));
    }
    node.as_object_mut()
        .expect("a section")
        .insert(parts[parts.len() - 1].to_string(), value);
}

/// Removes the dotted key `path` of `scene`.
fn remove(scene: &mut Value, path: &str) {
    let (section, key) = path.rsplit_once('.').expect("a dotted key");
    scene[section]
        .as_object_mut()
        .expect("a section")
        .remove(key)
        .expect("the key was there");
}

/// Writes `text` as `scene.json` in `dir`.
fn write_text(dir: &Path, text: &str) -> PathBuf {
    let p = dir.join("scene.json");
    std::fs::write(&p, text).expect("write scene");
    p
}

fn write_scene(dir: &Path, scene: &Value) -> PathBuf {
    write_text(dir, &serde_json::to_string_pretty(scene).unwrap())
}

/// `demix run SCENE --out OUT --quiet`.
fn run_into(scene: &Path, out: &Path) -> Outcome {
    demix(&[
        "run".as_ref(),
        scene.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ])
}

/// `demix check` on `scene`.
fn check(scene: &Value, extra: &[&str]) -> Outcome {
    let dir = TempDir::new().unwrap();
    let p = write_scene(dir.path(), scene);
    let mut args = vec!["check".to_string(), p.to_string_lossy().into_owned()];
    args.extend(extra.iter().map(|s| s.to_string()));
    demix(&args)
}

/// The base scene with the given keys replaced must be refused by `demix check` with exit
/// status 2 and a message containing every one of `needles`.
#[track_caller]
fn assert_refused(changes: &[(&str, Value)], needles: &[&str]) {
    let mut s = base_scene();
    for (k, v) in changes {
        set(&mut s, k, v.clone());
    }
    let o = check(&s, &[]);
    assert_exit2(&o, needles);
    assert!(
        o.stderr.contains("invalid scene"),
        "not reported as an invalid scene:\n{}",
        o.stderr
    );
}

/// The base scene with the given keys replaced must pass `demix check`.
/// The `summary.json` of the run in `out`.
fn read_summary(out: &Path) -> Summary {
    serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap()
}

#[track_caller]
fn assert_accepted(changes: &[(&str, Value)]) -> Derived {
    let mut s = base_scene();
    for (k, v) in changes {
        set(&mut s, k, v.clone());
    }
    let o = check(&s, &[]);
    assert_success(&o);
    serde_json::from_str(&o.stdout).expect("check prints JSON")
}

/// Run arguments that keep quickstart tiny: t_end = 10, two outputs, one snapshot.
const TINY_QUICKSTART: &[&str] = &[
    "--quiet",
    "--set",
    "run.t_end=10",
    "--set",
    "run.outputs=2",
    "--set",
    "run.snapshots=1",
    // quickstart's first_output is 100, beyond t_end = 10: use linear spacing instead.
    "--set",
    "run.spacing=linear",
];

fn run_quickstart(out: &Path, extra: &[&str]) -> Outcome {
    let mut args = vec![
        "run".to_string(),
        "quickstart".into(),
        "--out".into(),
        out.to_string_lossy().into_owned(),
    ];
    args.extend(TINY_QUICKSTART.iter().map(|s| s.to_string()));
    args.extend(extra.iter().map(|s| s.to_string()));
    demix(&args)
}

// ---------------------------------------------------------------------------------------
// The control: the base scene is valid, so every refusal below is due to its one change.

#[test]
fn base_scene_is_valid() {
    let info = assert_accepted(&[]);
    assert_eq!(info.particles, 64);
    assert_eq!(info.name, "tiny");
}

// ---------------------------------------------------------------------------------------
// 1. Each class of invalid scene.

#[test]
fn density_outside_unit_interval() {
    assert_refused(
        &[("fluid.density", json!(0))],
        &["`fluid.density` = 0;", "(0, 1)"],
    );
    assert_refused(
        &[("fluid.density", json!(1.2))],
        &["`fluid.density` = 1.2;", "(0, 1)"],
    );
    assert_refused(
        &[("fluid.density", json!(-0.3))],
        &["`fluid.density` = -0.3;"],
    );
    assert_refused(&[("fluid.density", json!(1))], &["`fluid.density` = 1;"]);
}

#[test]
fn mass_fraction_outside_unit_interval() {
    assert_refused(
        &[("initial.mass_fraction", json!(0))],
        &["`initial.mass_fraction` = 0;", "(0, 1)"],
    );
    assert_refused(
        &[("initial.mass_fraction", json!(1))],
        &["`initial.mass_fraction` = 1;"],
    );
    assert_refused(
        &[("initial.mass_fraction", json!(1.5))],
        &["`initial.mass_fraction` = 1.5;"],
    );
}

#[test]
fn temperature_not_positive() {
    assert_refused(
        &[("initial.temperature", json!(0))],
        &["`initial.temperature` = 0;", "> 0"],
    );
    assert_refused(
        &[("initial.temperature", json!(-0.5))],
        &["`initial.temperature` = -0.5;"],
    );
}

#[test]
fn alpha_outside_0_2() {
    assert_refused(
        &[("fluid.alpha", json!(0))],
        &["`fluid.alpha` = 0;", "(0, 2)"],
    );
    assert_refused(&[("fluid.alpha", json!(2))], &["`fluid.alpha` = 2;"]);
    assert_refused(&[("fluid.alpha", json!(2.5))], &["`fluid.alpha` = 2.5;"]);
}

#[test]
fn delta_outside_minus1_1() {
    assert_refused(
        &[("fluid.delta", json!(-1))],
        &["`fluid.delta` = -1;", "(-1, 1)"],
    );
    assert_refused(&[("fluid.delta", json!(1))], &["`fluid.delta` = 1;"]);
    assert_refused(&[("fluid.delta", json!(1.5))], &["`fluid.delta` = 1.5;"]);
}

#[test]
fn negative_diffusion() {
    assert_refused(
        &[("transport.diffusion", json!(-0.01))],
        &["`transport.diffusion` = -0.01;", ">= 0"],
    );
}

#[test]
fn negative_conductivity() {
    assert_refused(
        &[("transport.conductivity", json!(-0.45))],
        &["`transport.conductivity` = -0.45;", ">= 0"],
    );
}

#[test]
fn negative_surface_tension() {
    assert_refused(
        &[("surface_tension", json!(-0.5))],
        &["`surface_tension` = -0.5;", ">= 0"],
    );
}

#[test]
fn lattice_dim_4() {
    assert_refused(
        &[("lattice.dim", json!(4))],
        &["`lattice.dim` = 4;", "2 or 3"],
    );
    assert_refused(&[("lattice.dim", json!(1))], &["`lattice.dim` = 1;"]);
}

#[test]
fn overlap_not_above_one() {
    assert_refused(
        &[("lattice.overlap", json!(1))],
        &["`lattice.overlap` = 1;", "> 1"],
    );
    assert_refused(
        &[("lattice.overlap", json!(0.5))],
        &["`lattice.overlap` = 0.5;"],
    );
}

#[test]
fn lattice_too_small_for_its_overlap() {
    // 2 * overlap = 5: n = 5 puts a particle's periodic image inside its kernel range.
    assert_refused(
        &[("lattice.particles_per_side", json!(5))],
        &["`lattice.particles_per_side` = 5;", "2 * overlap = 5"],
    );
    let info = assert_accepted(&[("lattice.particles_per_side", json!(6))]);
    assert_eq!(info.particles, 36);
    // The same through --set on the built-in quickstart (overlap 2.5 too).
    let o = demix(&[
        "check",
        "quickstart",
        "--set",
        "lattice.particles_per_side=5",
    ]);
    assert_exit2(&o, &["`lattice.particles_per_side` = 5;"]);
    let o = demix(&[
        "check",
        "quickstart",
        "--set",
        "lattice.particles_per_side=6",
    ]);
    assert_success(&o);
}

#[test]
fn soret_violating_entropy_bound() {
    // 4 D0 kappa = 0.018 and T = 0.6: |S0| <= sqrt(0.03) = 0.173.
    assert_refused(
        &[("transport.soret", json!(0.5))],
        &["`transport.soret` = 0.5;", "S0^2 T <= 4 D0 kappa"],
    );
    assert_refused(
        &[("transport.soret", json!(-0.5))],
        &["`transport.soret` = -0.5;"],
    );
    // With no conductivity, any non-zero Soret coefficient violates the bound.
    assert_refused(
        &[
            ("transport.soret", json!(0.01)),
            ("transport.conductivity", json!(0)),
        ],
        &["`transport.soret` = 0.01;"],
    );
    let info = assert_accepted(&[("transport.soret", json!(0.1))]);
    assert!(info.terms.soret);
}

#[test]
fn noise_so_large_x_leaves_unit_interval() {
    // x (1 + 2 * 0.6) = 1.1 > 1 for mass_fraction 0.5.
    assert_refused(
        &[("initial.noise", json!(0.6))],
        &["`initial.noise` = 0.6;", "stays in (0, 1)"],
    );
    assert_refused(&[("initial.noise", json!(1))], &["`initial.noise` = 1;"]);
    assert_refused(
        &[("initial.noise", json!(-0.1))],
        &["`initial.noise` = -0.1;"],
    );
    // Near the edge a noise that is fine at x = 0.5 is not.
    assert_accepted(&[("initial.noise", json!(0.3))]);
    assert_refused(
        &[
            ("initial.noise", json!(0.3)),
            ("initial.mass_fraction", json!(0.9)),
        ],
        &["`initial.noise` = 0.3;"],
    );
}

#[test]
fn energy_per_molecule_too_low() {
    // alpha = 1, delta = 0: T = e + g(x) with g(1/2) = 1/2, so e = -0.6 gives T = -0.1.
    let mut s = base_scene();
    remove(&mut s, "initial.temperature");
    set(&mut s, "initial.energy_per_molecule", json!(-0.6));
    let o = check(&s, &[]);
    assert_exit2(&o, &["`initial.energy_per_molecule` = -0.6;", "T > 0"]);
    // And e = 0.1 is fine (T = 0.6).
    set(&mut s, "initial.energy_per_molecule", json!(0.1));
    assert_success(&check(&s, &[]));
}

#[test]
fn both_temperature_and_energy_given() {
    assert_refused(
        &[("initial.energy_per_molecule", json!(0.1))],
        &[
            "`initial` = both temperature and energy_per_molecule",
            "exactly one",
        ],
    );
}

#[test]
fn neither_temperature_nor_energy_given() {
    let mut s = base_scene();
    remove(&mut s, "initial.temperature");
    let o = check(&s, &[]);
    assert_exit2(
        &o,
        &[
            "`initial` = neither temperature nor energy_per_molecule",
            "exactly one",
        ],
    );
}

#[test]
fn t_end_not_positive() {
    assert_refused(&[("run.t_end", json!(0))], &["`run.t_end` = 0;", "> 0"]);
    assert_refused(&[("run.t_end", json!(-5))], &["`run.t_end` = -5;"]);
}

#[test]
fn output_times_not_increasing() {
    assert_refused(
        &[("run.outputs", json!([0.5, 0.5, 1]))],
        &["`run.outputs[1]` = 0.5;", "strictly increasing"],
    );
    assert_refused(
        &[("run.outputs", json!([0.8, 0.3, 1]))],
        &["`run.outputs[1]` = 0.3;"],
    );
    // Beyond t_end = 1.
    assert_refused(
        &[("run.outputs", json!([0.5, 2]))],
        &["`run.outputs[1]` = 2;"],
    );
    assert_refused(&[("run.outputs", json!([]))], &["`run.outputs`"]);
    let info = assert_accepted(&[("run.outputs", json!([0.25, 0.5, 1]))]);
    assert_eq!(info.output_times, 3);
}

#[test]
fn solver_dt_not_positive() {
    assert_refused(&[("solver.dt", json!(0))], &["`solver.dt` = 0;", "> 0"]);
    assert_refused(&[("solver.dt", json!(-0.1))], &["`solver.dt` = -0.1;"]);
}

#[test]
fn rtol_out_of_range() {
    assert_refused(
        &[("solver.rtol", json!(0))],
        &["`solver.rtol` = 0;", "(0, 1)"],
    );
    assert_refused(&[("solver.rtol", json!(1.5))], &["`solver.rtol` = 1.5;"]);
}

#[test]
fn atol_above_rtol_refused() {
    // The pair that cannot deliver its rtol: the absolute tolerance would decide.
    assert_refused(
        &[("solver.rtol", json!(1e-11)), ("solver.atol", json!(1e-9))],
        &[
            "demix: error: invalid scene: `solver.atol` = 1e-9; allowed: <= solver.rtol = \
           1e-11: a larger absolute tolerance decides the error test on x (which is O(1)) \
           and the run is no more accurate than at rtol = atol; leave solver.atol out to \
           get 0.001 * rtol\n",
        ],
    );
    assert_refused(
        &[("solver.atol", json!(0))],
        &["demix: error: invalid scene: `solver.atol` = 0; allowed: > 0\n"],
    );
    assert_accepted(&[("solver.rtol", json!(1e-9)), ("solver.atol", json!(1e-9))]);
}

#[test]
fn atol_left_out_follows_rtol_and_is_recorded() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    assert_success(&run_quickstart(&out, &["--set", "solver.rtol=1e-11"]));
    let written: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("scene.json")).unwrap()).unwrap();
    assert_eq!(written["solver"]["rtol"], json!(1e-11));
    assert_eq!(
        written["solver"]["atol"],
        json!(1e-14),
        "atol = 1e-3 rtol, recorded"
    );
}

#[test]
fn ida_not_wired_in() {
    assert_accepted(&[("solver.method", json!("cvode"))]);
    assert_refused(
        &[("solver.method", json!("ida"))],
        &["`solver.method` = ida;"],
    );
    // A method that does not exist at all is a parse error naming the key.
    assert_refused(
        &[("solver.method", json!("euler"))],
        &["`solver.method`", "euler"],
    );
}

#[test]
fn non_number_for_a_number_key() {
    assert_refused(
        &[("fluid.density", json!("thick"))],
        &["`fluid.density`", "thick"],
    );
    assert_refused(
        &[("lattice.particles_per_side", json!(8.5))],
        &["`lattice.particles_per_side`"],
    );
    assert_refused(&[("run.t_end", json!(null))], &["`run.t_end`"]);
    // And through --set: a value that is not JSON is read as a string.
    let o = check(&base_scene(), &["--set", "run.t_end=soon"]);
    assert_exit2(&o, &["`run.t_end`", "soon"]);
}

#[test]
fn malformed_json() {
    let dir = TempDir::new().unwrap();
    let p = write_text(
        dir.path(),
        "{ \"name\": \"tiny\", \"lattice\": { \"dim\": 2 ",
    );
    let o = demix(&["check".as_ref(), p.as_os_str()]);
    assert_exit2(&o, &["invalid scene", "valid JSON", "line 1"]);
    let p = write_text(dir.path(), "{ name: tiny }");
    let o = demix(&["check".as_ref(), p.as_os_str()]);
    assert_exit2(&o, &["valid JSON"]);
}

#[test]
fn invalid_scene_refused_by_run_before_any_output() {
    let dir = TempDir::new().unwrap();
    let mut s = base_scene();
    set(&mut s, "fluid.density", json!(1.2));
    let p = write_scene(dir.path(), &s);
    let out = dir.path().join("out");
    let o = run_into(&p, &out);
    assert_exit2(&o, &["`fluid.density` = 1.2;"]);
    assert!(!out.exists(), "an invalid scene created its output dir");
}

// ---------------------------------------------------------------------------------------
// 2. Unknown keys.

#[test]
fn unknown_top_level_key() {
    assert_refused(&[("colour", json!("red"))], &["`colour`", "unknown field"]);
}

#[test]
fn unknown_key_in_a_section() {
    assert_refused(
        &[("lattice.foo", json!(1))],
        &["`lattice.foo`", "unknown field `foo`"],
    );
    assert_refused(
        &[("initial.temprature", json!(0.6))],
        &["`initial.temprature`", "unknown field"],
    );
    // A section that does not exist.
    assert_refused(&[("bath.temperature", json!(0.6))], &["`bath`"]);
}

#[test]
fn unknown_key_by_set() {
    let o = check(&base_scene(), &["--set", "lattice.foo=1"]);
    assert_exit2(&o, &["`lattice.foo`", "unknown field"]);
}

// ---------------------------------------------------------------------------------------
// 3. --set overrides.

#[test]
fn set_out_of_range_value() {
    let o = demix(&["check", "quickstart", "--set", "fluid.density=2"]);
    assert_exit2(&o, &["`fluid.density` = 2;", "(0, 1)"]);
    // A file scene too.
    let o = check(&base_scene(), &["--set", "fluid.density=2"]);
    assert_exit2(&o, &["`fluid.density` = 2;"]);
}

#[test]
fn set_value_of_the_wrong_kind_names_itself() {
    let o = demix(&[
        "check",
        "quickstart",
        "--set",
        "lattice.particles_per_side=-3",
    ]);
    assert_exit2(
        &o,
        &[
            "`lattice.particles_per_side` = -3;",
            "a whole number, 0 or more",
        ],
    );
    // Not a JSON number: read as a string, and refused as one.
    let o = demix(&["check", "quickstart", "--set", "run.t_end=nan"]);
    assert_exit2(&o, &["`run.t_end` = \"nan\";", "a number"]);
    let o = demix(&["check", "quickstart", "--set", "initial.temperature=2e308"]);
    assert_exit2(&o, &["`initial.temperature` = \"2e308\";", "a number"]);
    // A whole section in place of a number is shown cut short.
    let o = demix(&[
        "check",
        "quickstart",
        "--set",
        "fluid.density={\"a\": [1, 2, 3]}",
    ]);
    assert_exit2(&o, &["`fluid.density` = {\"a\":[1,2,3]};", "a number"]);
    let long = format!("fluid.density=[{}]", vec!["1000"; 40].join(","));
    let o = demix(&["check", "quickstart", "--set", &long]);
    assert_exit2(
        &o,
        // Cut at 60 characters: the bracket, eleven "1000," and one more "1000".
        &[&format!(
            "`fluid.density` = [{}1000...;",
            "1000,".repeat(11)
        )],
    );
    // A number in place of a section.
    let o = demix(&["check", "quickstart", "--set", "baths=[1]"]);
    assert_exit2(&o, &["`baths[0]` = 1;", "a section: a JSON object"]);
}

#[test]
fn set_without_equals() {
    let o = demix(&["check", "quickstart", "--set", "bogus"]);
    assert_exit2(&o, &["invalid argument: `--set` = bogus;", "KEY=VALUE"]);
    let o = demix(&["check", "quickstart", "--set", "fluid..density=0.3"]);
    assert_exit2(&o, &["`--set`", "dotted key"]);
}

#[test]
fn set_temperature_replaces_energy_per_molecule() {
    let mut s = base_scene();
    remove(&mut s, "initial.temperature");
    set(&mut s, "initial.energy_per_molecule", json!(0.1));
    // Without the override the scene has no temperature, so no Fickian diffusivity at it.
    let o = check(&s, &[]);
    assert_success(&o);
    let info: Derived = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(info.fickian_diffusivity_at_t_init, None);
    // With it, T = 0.9 replaces e (rather than clashing with it): D0 T / n0 = 0.03.
    let o = check(&s, &["--set", "initial.temperature=0.9"]);
    assert_success(&o);
    let info: Derived = serde_json::from_str(&o.stdout).unwrap();
    let d = info
        .fickian_diffusivity_at_t_init
        .expect("a diffusivity at the given temperature");
    assert!((d - 0.01 * 0.9 / 0.3).abs() < 1e-12, "D = {d}");
    // The reverse replacement works too, on a scene that gives a temperature.
    let o = check(&base_scene(), &["--set", "initial.energy_per_molecule=0.1"]);
    assert_success(&o);
    let info: Derived = serde_json::from_str(&o.stdout).unwrap();
    assert_eq!(info.fickian_diffusivity_at_t_init, None);
}

// ---------------------------------------------------------------------------------------
// 4. An existing non-empty output directory.

#[test]
fn existing_output_dir_is_not_overwritten() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let keep = out.join("keep.txt");
    std::fs::write(&keep, "precious\n").unwrap();

    let o = run_quickstart(&out, &[]);
    assert_exit2(&o, &["--force", &out.display().to_string()]);
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "precious\n");
    assert!(!out.join("trace.csv").exists(), "trace.csv was written");
    assert!(
        !out.join("summary.json").exists(),
        "summary.json was written"
    );
    assert!(!out.join("scene.json").exists(), "scene.json was written");
    let names: Vec<_> = std::fs::read_dir(&out).unwrap().collect();
    assert_eq!(names.len(), 1, "the refused run left files in {out:?}");
}

#[test]
fn force_replaces_only_demix_outputs() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir_all(out.join("snapshots")).unwrap();
    let keep = out.join("keep.txt");
    std::fs::write(&keep, "precious\n").unwrap();
    // Outputs of an "earlier run", which --force replaces.
    std::fs::write(out.join("trace.csv"), "stale\n").unwrap();
    std::fs::write(out.join("snapshots").join("9999.csv"), "stale\n").unwrap();

    let o = run_quickstart(&out, &["--force"]);
    assert_success(&o);
    assert_eq!(std::fs::read_to_string(&keep).unwrap(), "precious\n");
    let trace = std::fs::read_to_string(out.join("trace.csv")).unwrap();
    assert!(trace.starts_with("t,entropy,"), "trace.csv:\n{trace}");
    // Header, t = 0 and two outputs.
    assert_eq!(trace.lines().count(), 4, "trace.csv:\n{trace}");
    assert!(
        !out.join("snapshots").join("9999.csv").exists(),
        "a stale snapshot of the earlier run survived --force"
    );
    let summary = read_summary(&out);
    assert_eq!(summary.status, Status::Complete);
    assert_eq!(summary.t, Some(10.0));
}

#[test]
fn empty_existing_output_dir_is_used() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    std::fs::create_dir(&out).unwrap();
    let o = run_quickstart(&out, &[]);
    assert_success(&o);
    assert!(out.join("trace.csv").is_file());
}

// ---------------------------------------------------------------------------------------
// 5. RK4 step above its stability limit.

#[test]
fn rk4_dt_above_stability_limit() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    let o = run_quickstart(
        &out,
        &["--set", "solver.method=rk4", "--set", "solver.dt=1000"],
    );
    assert_exit2(&o, &["`solver.dt` = 1000;", "rk4_dt_max", "--force"]);
    assert!(!out.exists(), "the refused run created its output dir");
    // A step below the limit runs.
    let o = run_quickstart(
        &out,
        &["--set", "solver.method=rk4", "--set", "solver.dt=1"],
    );
    assert_success(&o);
    let summary = read_summary(&out);
    let Some(SolverReport::Rk4 { dt, steps, .. }) = summary.solver else {
        panic!("an RK4 run reports RK4: {:?}", summary.solver)
    };
    assert_eq!((dt, steps), (1.0, 10));
}

// ---------------------------------------------------------------------------------------
// 6. `--init` snapshots.

/// Runs the base scene with `n` particles per side into `dir/name` and returns the path of
/// its final snapshot.
fn snapshot_of(dir: &Path, n: usize) -> PathBuf {
    let mut s = base_scene();
    set(&mut s, "lattice.particles_per_side", json!(n));
    let sub = dir.join(format!("scene{n}"));
    std::fs::create_dir(&sub).unwrap();
    let p = write_scene(&sub, &s);
    let out = sub.join("out");
    let o = run_into(&p, &out);
    assert_success(&o);
    let snap = out.join("snapshots").join("0002.csv");
    assert!(snap.is_file(), "no final snapshot at {snap:?}");
    snap
}

/// `demix run` of the base scene (n = 8) from `init`, into `dir/out`.
fn run_from(dir: &Path, init: &Path) -> (Outcome, PathBuf) {
    let p = write_scene(dir, &base_scene());
    let out = dir.join("out");
    let o = demix(&[
        "run".as_ref(),
        p.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
        "--init".as_ref(),
        init.as_os_str(),
    ]);
    (o, out)
}

#[test]
fn init_snapshot_of_the_right_size_runs() {
    let dir = TempDir::new().unwrap();
    let snap = snapshot_of(dir.path(), 8);
    let (o, out) = run_from(dir.path(), &snap);
    assert_success(&o);
    assert!(out.join("trace.csv").is_file());
}

#[test]
fn init_snapshot_with_too_few_particles() {
    let dir = TempDir::new().unwrap();
    let snap = snapshot_of(dir.path(), 6);
    let (o, out) = run_from(dir.path(), &snap);
    assert_ne!(
        o.code,
        Some(0),
        "ran from a 36-particle snapshot:\n{}",
        o.stderr
    );
    assert!(o.code.is_some(), "killed by a signal");
    for n in ["reading snapshot", "missing", "64 particles"] {
        assert!(o.stderr.contains(n), "stderr lacks {n:?}:\n{}", o.stderr);
    }
    assert!(!out.exists(), "the refused run created its output dir");
}

#[test]
fn init_snapshot_with_too_many_particles() {
    let dir = TempDir::new().unwrap();
    let snap = snapshot_of(dir.path(), 10);
    let (o, out) = run_from(dir.path(), &snap);
    assert_ne!(
        o.code,
        Some(0),
        "ran from a 100-particle snapshot:\n{}",
        o.stderr
    );
    assert!(o.code.is_some(), "killed by a signal");
    for n in ["reading snapshot", "out of range", "64 particles"] {
        assert!(o.stderr.contains(n), "stderr lacks {n:?}:\n{}", o.stderr);
    }
    assert!(!out.exists(), "the refused run created its output dir");
}

#[test]
fn init_snapshot_missing_file() {
    let dir = TempDir::new().unwrap();
    let missing = dir.path().join("no_such_snapshot.csv");
    let (o, out) = run_from(dir.path(), &missing);
    assert_ne!(o.code, Some(0), "ran from a missing snapshot");
    assert!(o.code.is_some(), "killed by a signal");
    assert!(
        o.stderr.contains("no_such_snapshot.csv"),
        "stderr does not name the file:\n{}",
        o.stderr
    );
    assert!(!out.exists(), "the refused run created its output dir");
}

#[test]
fn init_snapshot_without_columns() {
    let dir = TempDir::new().unwrap();
    let bad = dir.path().join("bad.csv");
    std::fs::write(&bad, "i,px,py\n0,0,0\n").unwrap();
    let (o, _) = run_from(dir.path(), &bad);
    assert_ne!(o.code, Some(0));
    assert!(o.code.is_some(), "killed by a signal");
    assert!(o.stderr.contains("no column `x`"), "stderr:\n{}", o.stderr);
}

/// A copy of `snap` with `column` of particle 5 (data row 6) set to `value`, or with its
/// last two rows dropped when `column` is `None`.
fn spoiled(snap: &Path, column: Option<&str>, value: &str) -> PathBuf {
    let text = std::fs::read_to_string(snap).unwrap();
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    match column {
        Some(c) => {
            let k = lines[0].split(',').position(|h| h == c).unwrap();
            let mut row: Vec<String> = lines[6].split(',').map(str::to_string).collect();
            row[k] = value.to_string();
            lines[6] = row.join(",");
        }
        None => lines.truncate(lines.len() - 2),
    }
    let p = snap.with_file_name(format!("spoiled_{}_{value}.csv", column.unwrap_or("rows")));
    std::fs::write(&p, lines.join("\n") + "\n").unwrap();
    p
}

#[test]
fn init_snapshot_with_an_unphysical_or_non_finite_state() {
    let dir = TempDir::new().unwrap();
    let snap = snapshot_of(dir.path(), 8);
    for (column, value, says) in [
        (
            "x",
            "NaN",
            "particle 5 has x = NaN; allowed: a mass fraction in (0, 1)",
        ),
        (
            "x",
            "inf",
            "particle 5 has x = inf; allowed: a mass fraction in (0, 1)",
        ),
        (
            "x",
            "1.5",
            "particle 5 has x = 1.5; allowed: a mass fraction in (0, 1)",
        ),
        (
            "x",
            "-0.1",
            "particle 5 has x = -0.1; allowed: a mass fraction in (0, 1)",
        ),
        (
            "U",
            "NaN",
            "particle 5 has U = NaN; allowed: a finite energy",
        ),
        (
            "U",
            "-inf",
            "particle 5 has U = -inf; allowed: a finite energy",
        ),
    ] {
        let bad = spoiled(&snap, Some(column), value);
        let sub = dir.path().join(format!("run_{column}_{value}"));
        std::fs::create_dir(&sub).unwrap();
        let (o, out) = run_from(&sub, &bad);
        assert_exit2(&o, &["reading snapshot", says]);
        assert!(!out.exists(), "the refused run created its output dir");
    }
    let bad = spoiled(&snap, None, "");
    let (o, out) = run_from(dir.path(), &bad);
    assert_exit2(
        &o,
        &["it holds 62 particles, but the scene has 64 particles (particle 62 is missing)"],
    );
    assert!(!out.exists(), "the refused run created its output dir");
}

// ---------------------------------------------------------------------------------------
// Output directories that cannot be used, and scenes that are empty or out of range.

#[test]
fn output_path_that_is_a_file_or_cannot_be_created() {
    let dir = TempDir::new().unwrap();
    let p = write_scene(dir.path(), &base_scene());
    let file = dir.path().join("a_file");
    std::fs::write(&file, "not a directory").unwrap();
    let o = run_into(&p, &file);
    assert_exit2(
        &o,
        &[
            "`--out` = ",
            "a_file: a file is in the way, not a directory; allowed: a directory demix can \
             create and write",
        ],
    );
    assert_eq!(std::fs::read_to_string(&file).unwrap(), "not a directory");
    // /proc takes no new directories, even from root.
    let o = demix(&[
        "run".as_ref(),
        p.as_os_str(),
        "--out".as_ref(),
        "/proc/demix-out".as_ref(),
        "--quiet".as_ref(),
    ]);
    assert_exit2(
        &o,
        &[
            "`--out` = /proc/demix-out",
            "allowed: a directory demix can create and write",
        ],
    );
    let study_out = dir.path().join("a_file");
    let o = demix(&[
        "study".as_ref(),
        p.as_os_str(),
        "--out".as_ref(),
        study_out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert_exit2(&o, &["a file is in the way, not a directory"]);
}

/// `setpriv` running a command as the unprivileged user nobody (65534), no groups.
fn as_nobody() -> Command {
    let mut c = Command::new("setpriv");
    c.args(["--reuid=65534", "--regid=65534", "--clear-groups"]);
    c
}

/// `--out` inside a directory the user may not write (0555, the run as nobody: root
/// writes anywhere, whatever the permission bits) is refused with exit 2, naming `--out`
/// and the reason, before any work and without creating anything. Skipped, saying so, only
/// where `setpriv` cannot run demix as nobody or nobody can write there anyway.
#[test]
fn output_dir_whose_parent_cannot_be_written() {
    use std::os::unix::fs::PermissionsExt;
    let dir = TempDir::new().unwrap();
    let mode = |p: &Path, m: u32| std::fs::set_permissions(p, std::fs::Permissions::from_mode(m));
    mode(dir.path(), 0o755).unwrap();
    let p = write_scene(dir.path(), &base_scene());
    mode(&p, 0o644).unwrap();
    let ro = dir.path().join("read_only");
    std::fs::create_dir(&ro).unwrap();
    mode(&ro, 0o555).unwrap();
    let runs = as_nobody()
        .arg(env!("CARGO_BIN_EXE_demix"))
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    let writes = as_nobody()
        .arg("touch")
        .arg(ro.join("probe"))
        .status()
        .is_ok_and(|s| s.success());
    if !runs || writes {
        eprintln!(
            "SKIPPED output_dir_whose_parent_cannot_be_written: setpriv cannot run demix as \
             nobody here (runs: {runs}), or nobody can write a 0555 directory (writes: {writes})"
        );
        return;
    }
    let out = ro.join("out");
    let args = [
        "run".as_ref(),
        p.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ];
    let mut cmd = as_nobody();
    cmd.arg(env!("CARGO_BIN_EXE_demix")).args(args);
    let o = outcome(cmd, &args);
    assert_exit2(
        &o,
        &[
            &format!("`--out` = {}: Permission denied", out.display()),
            "allowed: a directory demix can create and write",
        ],
    );
    assert!(!out.exists(), "the refused run created its output dir");
    assert_eq!(
        std::fs::read_dir(&ro).unwrap().count(),
        0,
        "left something behind"
    );
}

/// `demix study` on a scene with a fixed bath is refused up front, saying that study does
/// not support fixed baths (not by the RK4 cross-check's bath-mode validation halfway).
#[test]
fn study_refuses_a_fixed_bath() {
    let dir = TempDir::new().unwrap();
    let mut s = base_scene();
    set(&mut s, "solver.method", json!("cvode"));
    set(
        &mut s,
        "baths",
        json!([{ "shape": { "point": { "position": [20, 20] } }, "temperature": 0.5, "mode": "fixed" }]),
    );
    let p = write_scene(dir.path(), &s);
    let out = dir.path().join("study");
    let o = demix(&[
        "study".as_ref(),
        p.as_os_str(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert_exit2(
        &o,
        &[
            "`baths[0].mode` = fixed;",
            "allowed: penalty: `demix study` does not support fixed baths",
        ],
    );
    assert!(!o.stderr.contains("solver.method = rk4"), "{}", o.stderr);
    assert!(!out.exists(), "the refused study created its output dir");
}

/// A lattice far too big for this machine (256^3 particles at overlap 5: 484
/// neighbours each) is refused up front with its memory estimate, by `check` and by `run`,
/// before anything is allocated or written.
#[test]
fn a_scene_too_big_for_the_machine_is_refused_with_its_estimate() {
    let dir = TempDir::new().unwrap();
    let mut s = base_scene();
    set(&mut s, "lattice.dim", json!(3));
    set(&mut s, "lattice.particles_per_side", json!(256));
    set(&mut s, "lattice.box", json!(1440));
    set(&mut s, "lattice.overlap", json!(5));
    let p = write_scene(dir.path(), &s);
    let o = demix(&["check".as_ref(), p.as_os_str()]);
    assert_exit2(
        &o,
        &[
            "the scene needs ",
            "GB of memory (an upper bound; 16777216 particles with 484 neighbours each",
            "GB available",
            "allowed: a scene that fits",
        ],
    );
    let out = dir.path().join("out");
    let o = run_into(&p, &out);
    assert_exit2(&o, &["the scene needs ", "GB available"]);
    assert!(!out.exists(), "the refused run created its output dir");
}

/// `demix check` itemises the estimate, and the parts add up to the total.
#[test]
fn check_prints_the_memory_estimate() {
    let o = check(&base_scene(), &[]);
    assert_success(&o);
    let d: Derived = serde_json::from_str(&o.stdout).unwrap();
    let m = d.memory_estimate.expect("an estimate");
    assert_eq!((m.particles, m.neighbours), (64, 20));
    assert_eq!(
        m.total_bytes,
        m.model_bytes + m.integrator_bytes + m.newton_bytes + m.output_bytes + m.fixed_bytes
    );
    assert!(m.total_bytes >= 64 * 176, "{m:?}");
}

#[test]
fn empty_scene_file() {
    let dir = TempDir::new().unwrap();
    let p = write_text(dir.path(), "");
    let o = demix(&["check".as_ref(), p.as_os_str()]);
    assert_exit2(
        &o,
        &["invalid scene: `scene` = (file); allowed: valid JSON (EOF while parsing a value"],
    );
}

#[test]
fn output_count_zero_or_absurd_and_an_empty_lattice() {
    assert_refused(
        &[("run.outputs", json!(0))],
        &["`run.outputs` = 0; allowed: a count in 1..=1000000 or a list of times"],
    );
    assert_refused(
        &[("run.outputs", json!(100_000_000_000u64))],
        &["`run.outputs` = 100000000000; allowed: a count in 1..=1000000 or a list of times"],
    );
    assert_refused(
        &[("lattice.particles_per_side", json!(0))],
        &["`lattice.particles_per_side` = 0; allowed: an integer in 1..=4096 for dim 2"],
    );
}

// ---------------------------------------------------------------------------------------
// 7. Unknown built-in scene.

#[test]
fn unknown_builtin_scene() {
    let o = demix(&["check", "no_such_scene"]);
    assert_exit2(&o, &["`scene` = no_such_scene;", "demix scenes"]);
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("out");
    let o = demix(&[
        "run".as_ref(),
        "no_such_scene".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
        "--quiet".as_ref(),
    ]);
    assert_exit2(&o, &["no_such_scene"]);
    assert!(!out.exists());
}

// ---------------------------------------------------------------------------------------
// 8. `demix thermo`.

#[test]
fn thermo_alpha_out_of_range() {
    let o = demix(&["thermo", "--alpha", "3"]);
    assert_exit2(&o, &["`--alpha` = 3;", "(0, 2)"]);
    assert!(o.stdout.is_empty(), "printed a table:\n{}", o.stdout);
    let o = demix(&["thermo", "--alpha", "1.5", "--points", "3"]);
    assert_success(&o);
    assert_eq!(o.stdout.lines().count(), 4, "stdout:\n{}", o.stdout);
}

#[test]
fn cvode_settings_out_of_range() {
    assert_refused(
        &[("solver.max_order", json!(0))],
        &["`solver.max_order` = 0;", "1 to 5"],
    );
    assert_refused(
        &[("solver.max_order", json!(6))],
        &["`solver.max_order` = 6;"],
    );
    assert_refused(
        &[("solver.max_steps", json!(0))],
        &["`solver.max_steps` = 0;"],
    );
    assert_refused(
        &[("solver.initial_step", json!(-1))],
        &["`solver.initial_step` = -1;"],
    );
    assert_refused(
        &[("solver.krylov_dim", json!(0))],
        &["`solver.krylov_dim` = 0;"],
    );
    assert_refused(
        &[("solver.max_gamma_change", json!(0))],
        &["`solver.max_gamma_change` = 0;"],
    );
    for bad in [json!(0), json!(1.5)] {
        assert_refused(
            &[("solver.eps_lin", bad.clone())],
            &[&format!("`solver.eps_lin` = {bad};"), "> 0 and <= 1"],
        );
    }
    assert_refused(
        &[("solver.prec_gamma_ratio", json!(0.5))],
        &["`solver.prec_gamma_ratio` = 0.5;"],
    );
    assert_refused(
        &[("solver.linear", json!("lapack"))],
        &["`solver.linear`", "lapack"],
    );
    // Dense LU is for cross-checks: refused above 4096 particles.
    assert_refused(
        &[
            ("solver.method", json!("cvode")),
            ("solver.linear", json!("dense")),
            ("lattice.particles_per_side", json!(65)),
            ("lattice.box", json!(365)),
        ],
        &["`solver.linear` = dense;", "8192"],
    );
    assert_accepted(&[("solver.linear", json!("gmres"))]);
}

#[test]
fn zero_threads_are_refused() {
    let o = demix(&["--threads", "0", "check", "quickstart"]);
    assert_exit2(&o, &["`--threads` = 0", ">= 1"]);
}

/// A reader that closes the pipe before demix writes (`demix scenes | head -0`) ends it
/// quietly with status 0: no panic, no message.
#[test]
fn a_closed_standard_output_ends_quietly() {
    for args in [
        &["scenes"][..],
        &["thermo"][..],
        &["check", "quickstart"][..],
    ] {
        let mut child = Command::new(env!("CARGO_BIN_EXE_demix"))
            .args(args)
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap();
        drop(child.stdout.take());
        let out = child.wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(0), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

// ---------------------------------------------------------------------------------------
// Fluctuations: every new key and flag refused by name.

#[test]
fn negative_kb_is_refused() {
    assert_refused(
        &[("fluctuations.k_B", json!(-0.5))],
        &["`fluctuations.k_B` = -0.5", ">= 0"],
    );
}

#[test]
fn fluctuations_with_an_ode_integrator_are_refused_by_name() {
    for method in ["rk4", "cvode"] {
        assert_refused(
            &[
                ("fluctuations.k_B", json!(0.1)),
                ("solver.method", json!(method)),
            ],
            &[
                &format!("`solver.method` = {method}"),
                "euler_maruyama or trapezoidal",
            ],
        );
    }
    // IDA: with a fixed bath, which IDA needs.
    assert_refused(
        &[
            ("fluctuations.k_B", json!(0.1)),
            ("solver.method", json!("ida")),
            (
                "baths",
                json!([{ "shape": { "point": { "position": [20, 20] } }, "temperature": 0.5, "mode": "fixed" }]),
            ),
        ],
        &["`solver.method` = ida", "ordinary differential equations"],
    );
}

#[test]
fn fluctuations_with_a_bath_are_refused() {
    assert_refused(
        &[
            ("fluctuations.k_B", json!(0.1)),
            ("solver.method", json!("euler_maruyama")),
            (
                "baths",
                json!([{ "shape": { "point": { "position": [20, 20] } }, "temperature": 0.5 }]),
            ),
        ],
        &["`baths`", "no baths with fluctuations.k_B = 0.1 > 0"],
    );
    // A fixed bath needs IDA, which a stochastic method is not.
    assert_refused(
        &[
            ("solver.method", json!("trapezoidal")),
            (
                "baths",
                json!([{ "shape": { "point": { "position": [20, 20] } }, "temperature": 0.5, "mode": "fixed" }]),
            ),
        ],
        &["`baths[0].mode` = fixed", "solver.method = trapezoidal"],
    );
}

#[test]
fn the_trapezoidal_scheme_refuses_the_solvers_it_does_not_use() {
    for linear in ["dense", "gmres"] {
        assert_refused(
            &[
                ("solver.method", json!("trapezoidal")),
                ("solver.linear", json!(linear)),
            ],
            &[
                &format!("`solver.linear` = {linear}"),
                "faer, gmres_fft or auto",
            ],
        );
    }
}

#[test]
fn an_unknown_fluctuations_key_or_a_bad_seed_is_refused_by_name() {
    let mut s = base_scene();
    set(&mut s, "fluctuations.kB", json!(1));
    let o = check(&s, &[]);
    assert_exit2(&o, &["fluctuations", "kB"]);
    let mut s = base_scene();
    set(&mut s, "fluctuations.seed", json!(-3));
    let o = check(&s, &[]);
    assert_exit2(&o, &["fluctuations.seed"]);
}

#[test]
fn an_average_window_outside_the_run_is_refused() {
    for t0 in [-1.0, 5.0] {
        assert_refused(
            &[("run.average_from", json!(t0))],
            &["`run.average_from`", "in [0, 1]"],
        );
    }
}

#[test]
fn an_euler_maruyama_step_above_its_limit_is_refused_unless_forced() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("em");
    let o = run_quickstart(
        &out,
        &[
            "--set",
            "fluctuations.k_B=0.1",
            "--set",
            "solver.method=euler_maruyama",
            "--set",
            "solver.dt=100",
        ],
    );
    assert_exit2(&o, &["`solver.dt` = 100", "euler_dt_max", "--force"]);
    assert!(
        !out.join("trace.csv").exists(),
        "a refused run wrote outputs"
    );
}

#[test]
fn bad_sample_flags_are_refused_by_name() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("s");
    let sample = |extra: &[&str]| {
        let mut args = vec!["sample", "quickstart", "--quiet", "--out"];
        let o = out.to_string_lossy().into_owned();
        args.push(&o);
        args.extend_from_slice(extra);
        demix(&args)
    };
    let kb = ["--set", "fluctuations.k_B=0.1"];
    assert_exit2(
        &sample(&[&kb[..], &["--sweeps", "0"]].concat()),
        &["`--sweeps` = 0", ">= 1"],
    );
    assert_exit2(
        &sample(&[&kb[..], &["--sweeps", "10", "--burn-in", "10"]].concat()),
        &["`--burn-in` = 10", "< --sweeps = 10"],
    );
    assert_exit2(
        &sample(&[&kb[..], &["--sweeps", "10", "--every", "0"]].concat()),
        &["`--every` = 0", "in 1..=10"],
    );
    assert_exit2(
        &sample(&["--sweeps", "10"]),
        &["`fluctuations.k_B` = 0", "> 0 for demix sample"],
    );
    let bath = r#"baths=[{"shape":{"point":{"position":[100,100]}},"temperature":0.5}]"#;
    assert_exit2(
        &sample(&[
            "--sweeps",
            "10",
            "--set",
            "fluctuations.k_B=0.1",
            "--set",
            bath,
        ]),
        &["`baths`"],
    );
    assert!(
        !out.join("trace.csv").exists(),
        "a refused sampler wrote outputs"
    );
}

#[test]
fn zero_jobs_are_refused_by_every_study() {
    // `--jobs 0` used to start demix critical (issue 41); every study with --jobs refuses
    // it by name before anything runs.
    let dir = tempfile::TempDir::new().unwrap();
    let o = dir.path().join("never");
    let o = o.to_str().unwrap();
    let kb = ["--set", "fluctuations.k_B=1"];
    for args in [
        &[
            "critical",
            "quickstart",
            kb[0],
            kb[1],
            "--temperatures",
            "0.7,0.8",
        ][..],
        &["relaxation", "quickstart", "--temperatures", "0.8"][..],
        &["ensemble", "quickstart", "--seeds", "2"][..],
        &[
            "fss",
            "quickstart",
            kb[0],
            kb[1],
            "--sizes",
            "8,16",
            "--temperatures",
            "0.6,0.7",
        ][..],
    ] {
        let mut a: Vec<&str> = args.to_vec();
        a.extend(["--jobs", "0", "--out", o]);
        let out = demix(&a);
        assert_exit2(&out, &["`--jobs` = 0", ">= 1"]);
        assert!(!Path::new(o).exists(), "{args:?} made {o}");
    }
}
