"""demix.ensemble, critical, relaxation and tolerance through the Python API: tiny studies,
each table read back by demix.load and held against numbers recomputed here from the
children's own files."""

import math

import numpy as np

import demix


def coarsening():
    """The quickstart on 16 x 16 to t = 2000, eight log-spaced outputs, no snapshots."""
    return demix.Scene.builtin("quickstart").with_(
        **{"lattice.particles_per_side": 16, "lattice.box": 90, "run.t_end": 2000,
           "run.spacing": "log", "run.outputs": 8, "run.first_output": 10, "run.snapshots": 0}
    )


def close(a, b, rel=1e-12):
    """`a` is `b` to `rel` (arrays alike, NaN where both are)."""
    np.testing.assert_allclose(np.asarray(a, float), np.asarray(b, float), rtol=rel, atol=0)


def log_slope(t, v):
    """The least-squares slope of ln v against ln t."""
    x, y = np.log(t), np.log(v)
    return float(((x - x.mean()) * (y - y.mean())).sum() / ((x - x.mean()) ** 2).sum())


ENSEMBLE_QS = ["L1", "L2", "interface_density", "domains", "entropy"]


def test_ensemble_means_are_the_seeds_own(tmp_path):
    o = demix.ensemble(coarsening(), tmp_path / "ens", seeds=2, first_seed=3, jobs=2)
    assert o.kind == "study"
    assert sorted(o.children) == ["seed-0003", "seed-0004"]
    runs = list(o.children.values())
    assert [r.scene["initial"]["seed"] for r in runs] == [3, 4]
    e = o.ensemble
    means = [f"{q}_{s}" for q in ENSEMBLE_QS for s in ("mean", "stderr")]
    assert list(e.columns) == ["t", "seeds"] + means
    traces = [r.trace for r in runs]
    assert len(e) == len(traces[0]) == 9
    assert (e["seeds"] == 2).all()
    close(e["t"], traces[0]["t"], rel=0)
    for q in ENSEMBLE_QS:
        v = np.stack([tr[q].to_numpy(float) for tr in traces])
        every = ~np.isnan(v).any(axis=0)
        assert every.sum() >= 3, q
        # Where a seed has no value the mean is left empty, not taken over the others.
        assert e[f"{q}_mean"][~every].isna().all()
        close(e[f"{q}_mean"][every], v[:, every].mean(axis=0))
        close(e[f"{q}_stderr"][every], v[:, every].std(axis=0, ddof=1) / math.sqrt(2), rel=1e-9)
    s = o.ensemble_structure
    assert list(s.columns) == ["t", "k", "S_mean", "S_stderr", "count"]
    per = [r.structure for r in runs]
    close(s["S_mean"], (per[0]["S"] + per[1]["S"]) / 2)


def test_critical_rows_are_the_samplers_own(tmp_path):
    scene = coarsening().with_(**{"fluctuations.k_B": 0.1})
    o = demix.critical(
        scene, tmp_path / "crit", temperatures=[0.7, 0.5], sweeps=400, every=20, jobs=2
    )
    c = o.critical
    # Block sizes: the powers of two from 2 to a quarter of the side.
    head = "T_start,T,T_err,x_l,x_l_err,x_d,x_d_err,width,width_err,mean_field_x_d,mean_field_x_l"
    binders = [f"binder_{l}{e}" for l in (2, 4) for e in ("", "_err")]
    assert list(c.columns) == head.split(",") + binders
    assert c["T_start"].tolist() == [0.5, 0.7]  # in increasing T
    assert np.isfinite(c.to_numpy(float)).all()
    for row, name in zip(c.itertuples(), ["T-0.5", "T-0.7"]):
        child = o.children[name]
        assert child.kind == "sample"
        assert child.summary["settings"] == {"sweeps": 400, "burn_in": 40, "every": 20}
        # The equilibrium's temperature: the sampler's own mean over its samples.
        close(row.T, child.summary["mean_t"], rel=1e-12)
        assert row.T_err > 0
        assert row.x_d < row.x_l and row.width == row.x_l - row.x_d
        # The largest blocks' peaks, as the child's block_moments.csv has them.
        big = child.block_moments.iloc[-1]
        assert big["l"] == 4 and (big["x_l"], big["x_d"]) == (row.x_l, row.x_d)
        # delta = 0: the van der Waals coexistence is symmetric about x = 1/2.
        close(row.mean_field_x_d + row.mean_field_x_l, 1.0, rel=1e-9)


def test_relaxation_times_are_fits_of_the_runs_own_entropy(tmp_path):
    scene = demix.Scene.builtin("near_critical").with_(
        **{"lattice.particles_per_side": 16, "lattice.box": 90, "run.snapshots": 0,
           "run.outputs": 30}
    )
    o = demix.relaxation(scene, tmp_path / "rel", temperatures=[0.9, 0.95], jobs=2)
    r = o.relaxation
    head = ("T_init,Tc_minus_T,tau,tau_stderr,t_F,equilibrated,residual,fit_points,fit_t0,"
            "fit_t1,S_initial,S_eq,run")
    assert list(r.columns) == head.split(",")
    assert r["T_init"].tolist() == [0.9, 0.95] and r["run"].tolist() == ["T-0.9", "T-0.95"]
    close(r["Tc_minus_T"], 1.0 - r["T_init"])  # the fluid's mean-field T_c = 1
    fitted = 0
    for row in r.itertuples():
        trace = o.children[row.run].trace
        s = trace["entropy"].to_numpy()
        assert row.S_initial == s[0] and row.S_eq == s[-1]
        assert row.equilibrated in ("yes", "no") and row.t_F > 0
        if not math.isnan(row.tau):
            # An exponential fit of the deficit S_eq - S over the window the row names.
            t = trace["t"].to_numpy()
            w = (t >= row.fit_t0) & (t <= row.fit_t1)
            assert w.sum() == row.fit_points >= 3
            x, y = t[w], np.log(row.S_eq - s[w])
            tau = -((x - x.mean()) ** 2).sum() / ((x - x.mean()) * (y - y.mean())).sum()
            close(row.tau, tau, rel=1e-9)
            assert 0 < row.tau_stderr < row.tau
            fitted += 1
    assert fitted >= 1


def test_tolerance_rows_hold_each_run_against_the_tightest(tmp_path):
    o = demix.tolerance(coarsening(), tmp_path / "tol", rtols=[1e-3, 1e-5], window_t=[100, 2000])
    tol = o.tolerance
    head = ("rtol,atol,run,steps,wall_s,cpu_s,energy_drift,l1_dev_window,l1_dev_all,a,a_stderr,"
            "a_shift,a_shift_in_stderr")
    assert list(tol.columns) == head.split(",")
    assert tol["rtol"].tolist() == [1e-3, 1e-5]
    assert tol["run"].tolist() == ["rtol-1e-3", "rtol-1e-5"]
    runs = [o.children[name] for name in tol["run"]]
    ref = runs[1].trace
    t = ref["t"].to_numpy()
    window = (t >= 100) & (t <= 2000)
    a_ref = log_slope(t[window], ref["L1"].to_numpy()[window])
    for row, run in zip(tol.itertuples(), runs):
        assert run.scene["solver"]["rtol"] == row.rtol
        assert row.steps == run.summary["solver"]["statistics"]["steps"]
        close(row.energy_drift, run.summary["invariants"]["energy_drift_relative"])
        l1 = run.trace["L1"].to_numpy()
        assert (run.trace["t"].to_numpy() == t).all()
        dev = np.abs(l1 / ref["L1"].to_numpy() - 1)
        close(row.l1_dev_all, np.nanmax(dev[t > 0]))
        close(row.l1_dev_window, np.nanmax(dev[window]))
        a = log_slope(t[window], l1[window])
        assert abs(row.a - a) < 1e-12 and abs(row.a_shift - (a - a_ref)) < 1e-12
    # The tightest is the reference: nothing between it and itself.
    assert (tol.l1_dev_window[1], tol.l1_dev_all[1], tol.a_shift[1]) == (0, 0, 0)
    assert tol.l1_dev_all[0] > 0 and tol.steps[0] < tol.steps[1]
