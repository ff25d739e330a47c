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


# Summary keys that time a chain (they differ between any two runs).
TIMING_KEYS = set(TIMING) | {"updates_per_second"}


def _untimed(value):
    if isinstance(value, dict):
        return {k: _untimed(v) for k, v in value.items() if k not in TIMING_KEYS}
    if isinstance(value, list):
        return [_untimed(v) for v in value]
    return value


def files_of(root):
    """Every file under `root`, by its path relative to it."""
    out = []
    for here, _, names in os.walk(root):
        out += [os.path.relpath(os.path.join(here, n), root) for n in names]
    return sorted(out)


def assert_same_directory(a, b, skip=("checkpoint.bin",)):
    """The same files in `a` and `b`, each the same: CSVs column by column as text (the
    timing columns aside), JSON files as values (the timing keys aside), anything else
    byte for byte. `skip`: files only listed (the checkpoint holds the wall time). Returns
    the number of files compared."""
    import json

    import pandas as pd

    names = files_of(a)
    assert names == files_of(b)
    compared = 0
    for name in names:
        if name in skip:
            continue
        pa, pb = os.path.join(a, name), os.path.join(b, name)
        if name.endswith(".csv"):
            ta = pd.read_csv(pa, dtype=str, keep_default_na=False)
            tb = pd.read_csv(pb, dtype=str, keep_default_na=False)
            assert list(ta.columns) == list(tb.columns), name
            assert len(ta) == len(tb), name
            for c in ta.columns:
                if c not in TIMING:
                    assert ta[c].equals(tb[c]), f"{name}: column {c}"
        elif name.endswith(".json"):
            with open(pa) as fa, open(pb) as fb:
                assert _untimed(json.load(fa)) == _untimed(json.load(fb)), name
        else:
            with open(pa, "rb") as fa, open(pb, "rb") as fb:
                assert fa.read() == fb.read(), name
        compared += 1
    return compared
