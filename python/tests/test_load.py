"""demix.load on the command line's outputs: every snapshot format, a sampler, a study."""

import subprocess
import sys

import numpy as np
import pytest

import demix
from conftest import run_cli, tiny


@pytest.mark.parametrize("fmt", ["npy", "csv", "vti"])
def test_snapshots_in_every_format(fmt, cli, tmp_path):
    scene = tiny(**{"run.snapshot_format": fmt, "run.snapshots": 3})
    out = run_cli(cli, scene, tmp_path / fmt)
    o = demix.load(out)
    assert o.kind == "run"
    assert len(o.trace) == 11 and o.summary is not None
    snaps = o.snapshots
    assert len(snaps) >= 2
    last = snaps[-1]
    assert last["x"].shape == (16, 16) and last["x"].dtype == np.float64
    assert set(last.keys()) >= {"x", "U", "T", "mu"}
    assert last.t == o.trace["t"].iloc[last.index]
    # The same state whatever the format: the final fields of the in-process run.
    sim = demix.Simulation(scene)
    sim.advance(last.t)
    np.testing.assert_array_equal(sim.fields()["x"], last["x"])
    np.testing.assert_array_equal(sim.fields()["T"], last["T"])
    assert not o.structure.empty


def test_load_needs_no_engine(cli, tmp_path):
    out = run_cli(cli, tiny(**{"run.snapshot_format": "vti"}), tmp_path / "r")
    code = (
        "import sys; sys.modules['demix._demix'] = None\n"
        "import demix\n"
        f"o = demix.load({str(out)!r}); print(len(o.trace), o.snapshots[-1]['x'].shape)\n"
    )
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    assert p.stdout.split() == ["11", "(16,"] or "(16, 16)" in p.stdout


def test_sampler_directory(tmp_path):
    scene = tiny(**{"fluctuations.k_B": 0.1, "initial.temperature": 1.3})
    o = demix.sample(scene, tmp_path / "s", sweeps=400)
    assert o.kind == "sample"
    assert len(o.trace) > 0 and not o.acceptance.empty
    assert o.summary is not None and len(o.snapshots) > 0


def test_a_study(tmp_path):
    scene = tiny(**{"run.t_end": 50, "run.outputs": 2, "run.snapshots": 0})
    o = demix.study(scene, tmp_path / "study", rtols=[1e-4, 1e-6])
    assert o.kind == "study"
    assert "study" in o.tables and len(o.study) >= 2


def test_run_into_a_directory(tmp_path):
    o = demix.run(tiny(), tmp_path / "r")
    assert o.kind == "run" and len(o.trace) == 11
    with pytest.raises(demix.DemixError):
        demix.run(tiny(), tmp_path / "r")


def test_a_semigrand_chain_and_an_fss_study(tmp_path):
    # The semigrand sampler's directory and a finite-size-scaling study through the API,
    # read back by demix.load: the chain's series for reweighting, the study's curves.
    scene = tiny(**{"fluctuations.k_B": 1, "run.snapshots": 0})
    o = demix.sample(scene, tmp_path / "sg", sweeps=300, ensemble="semigrand", temperature=0.668)
    assert o.kind == "semigrand"
    assert list(o.series.columns) == ["sweep", "m", "abs_m", "m2", "m4", "E", "H", "S_kmin"]
    assert len(o.series) == 300 - 30 and (o.series["m2"] >= 0).all()
    assert o.summary["kind"] == "semigrand"
    f = demix.fss(scene, tmp_path / "fss", sizes=[8, 16], temperatures=[0.64, 0.70], sweeps=300)
    assert f.kind == "study"
    assert len(f.fss) == 2 * 41
    # The cumulant between a disordered 0 and the ordered 2/3, within noise.
    assert f.fss["U"].between(-0.3, 2 / 3 + 0.05).all()
    assert f.json("fss.json")["k_b"] == 1
