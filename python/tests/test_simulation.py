"""demix.Simulation: the same run as `demix run`, fields, callbacks, interrupts, resume."""

import os
import signal
import subprocess
import threading

import numpy as np
import pandas as pd
import pytest

import demix
from conftest import run_cli, tiny, without_timing

METHODS = {
    "cvode": {},
    "rk4": {"solver.method": "rk4"},
    "euler_maruyama": {"solver.method": "euler_maruyama", "fluctuations.k_B": 0.01},
    "metropolis_pairs": {"fluctuations.k_B": 0.01},
    "trapezoidal": {"solver.method": "trapezoidal", "fluctuations.k_B": 0.01},
}


@pytest.mark.parametrize("method", sorted(METHODS))
def test_the_trace_is_demix_runs_to_the_bit(method, cli, tmp_path):
    scene = tiny(**METHODS[method])
    run_cli(cli, scene, tmp_path / "cli")
    sim = demix.Simulation(scene, out=tmp_path / "api")
    trace = sim.run()
    cli_trace = demix.load(tmp_path / "cli").trace
    assert len(trace) == len(sim.output_times) == 11
    pd.testing.assert_frame_equal(without_timing(trace), without_timing(cli_trace), check_exact=True)
    # The text itself, timing columns aside: the same numbers in the same form.
    a = pd.read_csv(tmp_path / "api" / "trace.csv", dtype=str)
    b = pd.read_csv(tmp_path / "cli" / "trace.csv", dtype=str)
    assert without_timing(a).equals(without_timing(b))
    assert os.path.isfile(tmp_path / "api" / "summary.json")
    sim.close()


def test_ida_with_fixed_baths_is_demix_runs_to_the_bit(cli, tmp_path):
    scene = demix.Scene.builtin("fig11").with_(
        **{"lattice.particles_per_side": 16, "run.t_end": 200, "run.outputs": [100, 200],
           "run.snapshots": 0}
    )
    assert scene.to_dict()["solver"]["method"] == "ida"
    run_cli(cli, scene, tmp_path / "cli")
    trace = demix.Simulation(scene, out=tmp_path / "api").run()
    assert len(trace) == 3 and "heat_cold_middle" in trace.columns
    cli_trace = demix.load(tmp_path / "cli").trace
    pd.testing.assert_frame_equal(without_timing(trace), without_timing(cli_trace), check_exact=True)


def test_fields_shape_dtype_and_mass(tmp_path):
    sim = demix.Simulation(tiny())
    f0 = sim.fields()
    sim.advance(100)
    assert sim.t == 100
    f1 = sim.fields()
    for name in ("x", "T", "U"):
        assert f1[name].shape == (16, 16) and f1[name].dtype == np.float64
    # A-mass (the sum of x over equal particles) kept to round-off.
    assert abs(f1["x"].sum() - f0["x"].sum()) <= 1e-12 * f0["x"].size
    assert not np.array_equal(f0["x"], f1["x"])
    # Copies: changing them changes nothing in the run.
    f1["x"][:] = 0
    assert sim.fields()["x"].min() > 0
    row = sim.observe()
    assert row["t"] == 100 and abs(row["mass_a"] - sim.trace["mass_a"].iloc[0]) < 1e-9


def test_callback_count_and_exception(tmp_path):
    sim = demix.Simulation(tiny())
    seen = []
    sim.run(100, callback=lambda s: seen.append(s.t))
    assert seen == [20, 40, 60, 80, 100]
    seen.clear()
    sim.run(200, every=40, callback=lambda s: seen.append(s.t))
    assert seen == [140, 180]

    class Stop(Exception):
        pass

    def fail(s):
        if s.t >= 60:
            raise Stop(s.t)

    sim = demix.Simulation(tiny())
    with pytest.raises(Stop):
        sim.run(callback=fail)
    assert sim.t == 60
    rest = sim.run()
    assert sim.done and rest["t"].iloc[-1] == 200


def test_interrupt_then_resume_equals_the_uninterrupted_run(cli, tmp_path):
    # Euler-Maruyama: thousands of steps an output, its noise keyed on the step.
    scene = tiny(**{"solver.method": "euler_maruyama", "fluctuations.k_B": 0.01,
                    "run.t_end": 4000, "run.outputs": 4})
    whole = demix.Simulation(scene).run()
    sim = demix.Simulation(scene)
    timers = []

    def interrupt_soon(s):
        # SIGINT from another thread while the engine integrates the next output.
        if not timers:
            timers.append(threading.Timer(0.1, os.kill, (os.getpid(), signal.SIGINT)))
            timers[0].start()

    with pytest.raises(KeyboardInterrupt):
        sim.run(callback=interrupt_soon)
    timers[0].join()
    assert 1000 <= sim.t < 4000
    saved = sim.save(tmp_path / "saved")
    by_cli = sim.save(tmp_path / "by-cli")
    with pytest.raises(FileExistsError):
        sim.save(tmp_path / "saved")
    # The interrupted run goes on in process too, to the same trace.
    sim.run()
    pd.testing.assert_frame_equal(without_timing(sim.trace), without_timing(whole), check_exact=True)
    sim.close()
    resumed = demix.Simulation.resume(saved)
    resumed.run()
    pd.testing.assert_frame_equal(
        without_timing(resumed.trace), without_timing(whole), check_exact=True
    )
    np.testing.assert_array_equal(resumed.fields()["x"], demix.load(saved).snapshots[-1]["x"])
    # `demix resume` continues a saved Simulation as well.
    subprocess.run([cli, "resume", str(by_cli), "--quiet"], check=True, capture_output=True)
    pd.testing.assert_frame_equal(
        without_timing(demix.load(by_cli).trace), without_timing(whole), check_exact=True
    )


def test_structure_factor(tmp_path):
    sim = demix.Simulation(tiny())
    sim.advance(200)
    sf = sim.structure_factor()
    last = demix.load(sim.dir).structure
    last = last[last["t"] == 200].reset_index(drop=True)
    np.testing.assert_array_equal(sf["S"].to_numpy(), last["S"].to_numpy())
    assert list(sf.columns) == ["k", "S", "count"]
