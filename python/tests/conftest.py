"""Shared fixtures: tiny scenes, and the `demix` command line the tests compare against."""

import os
import subprocess

import pytest

import demix

# Timing columns differ between any two runs; everything else must be the same bits.
TIMING = ["cpu_s", "wall_s"]


def tiny(**extra):
    """The quickstart fluid on 16 x 16 to t = 200, ten linear outputs."""
    sets = {
        "lattice.particles_per_side": 16,
        "lattice.box": 90,
        "run.t_end": 200,
        "run.outputs": 10,
        "run.spacing": "linear",
        "run.snapshots": 3,
    }
    sets.update(extra)
    return demix.Scene.builtin("quickstart").with_(**sets)


@pytest.fixture(scope="session")
def cli():
    """The `demix` binary (skipped where there is none)."""
    try:
        return demix.cli_path()
    except demix.DemixError as e:
        pytest.skip(str(e))


def run_cli(cli, scene, out, *extra, command="run"):
    args = [cli, command] + scene.cli_args(os.path.join(os.path.dirname(out), "scene-in.json"))
    args += ["--out", str(out), "--quiet", *extra]
    subprocess.run(args, check=True, capture_output=True, text=True)
    return out


def without_timing(df):
    return df.drop(columns=[c for c in TIMING if c in df.columns])
