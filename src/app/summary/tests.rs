use super::*;

#[test]
fn a_solver_report_reads_back_and_refuses_an_unknown_key() {
    let r = SolverReport::Rk4 {
        dt: 0.5,
        steps: 10,
        rhs_evals: 40,
    };
    let text = serde_json::to_string(&r).unwrap();
    assert_eq!(
        text,
        r#"{"method":"rk4","dt":0.5,"steps":10,"rhs_evals":40}"#
    );
    assert_eq!(serde_json::from_str::<SolverReport>(&text).unwrap(), r);
    let typo = text.replace("rhs_evals", "rhs_eval");
    assert!(serde_json::from_str::<SolverReport>(&typo).is_err());
}

#[test]
fn an_unseparated_equilibrium_has_no_phase_keys() {
    let e = Equilibrium::unseparated(1.2, [0.0; 3]);
    let v = serde_json::to_value(&e).unwrap();
    let keys: Vec<&str> = v.as_object().unwrap().keys().map(|k| k.as_str()).collect();
    assert_eq!(
        keys,
        [
            "T_mean",
            "T_spread",
            "mu_spread",
            "mu_total_spread",
            "phase_separated"
        ]
    );
    assert_eq!(serde_json::from_value::<Equilibrium>(v).unwrap(), e);
}
