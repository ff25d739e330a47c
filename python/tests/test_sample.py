"""demix.sample in process: the command line's directory to the bit, its refusals word for
word, and Ctrl-C then resume equal to the chain left alone."""

import os
import shutil
import signal
import subprocess
import threading
import time

import pytest

import demix
from demix.studies import command
from conftest import TIMING, assert_same_directory, files_of, run_cli, tiny


def pairs_scene(**extra):
    """The tiny fluid with fluctuations, warm enough to mix: the pair-exchange sampler's."""
    return tiny(**{"fluctuations.k_B": 0.1, "initial.temperature": 1.3, **extra})


def semigrand_scene(**extra):
    """The tiny fluid at k_B = 1, no snapshots: the semigrand sampler's."""
    return tiny(**{"fluctuations.k_B": 1, "run.snapshots": 0, **extra})


def test_pair_exchange_directory_is_the_command_lines(cli, tmp_path):
    scene = pairs_scene(**{"run.snapshots": 2})
    npy = "run.snapshot_format=npy"
    args = ["--sweeps", "300", "--every", "25", "--set", npy]
    run_cli(cli, scene, tmp_path / "cli", *args, command="sample")
    o = demix.sample(scene, tmp_path / "api", sweeps=300, every=25, set=npy)
    assert o.kind == "sample"
    assert o.summary["settings"] == {"sweeps": 300, "burn_in": 30, "every": 25}
    assert len(o.trace) == 300 // 25 + 1 and len(o.snapshots) == 2
    assert o.snapshots.paths[-1].endswith(".npy")
    # The timing columns are there (and set aside): the rest is the same text.
    assert set(TIMING) <= set(o.trace.columns)
    assert o.summary["wall_s"] > 0
    n = assert_same_directory(tmp_path / "cli", tmp_path / "api")
    assert n >= 15, files_of(tmp_path / "api")


def test_semigrand_directory_is_the_command_lines(cli, tmp_path):
    scene = semigrand_scene()
    flags = {"sweeps": 300, "burn_in": 50, "every": 50, "temperature": 0.668}
    args = ["--sweeps", "300", "--burn-in", "50", "--every", "50", "--temperature", "0.668"]
    run_cli(cli, scene, tmp_path / "cli", "--ensemble", "semigrand", *args, command="sample")
    o = demix.sample(scene, tmp_path / "api", ensemble="semigrand", **flags)
    assert o.kind == "semigrand"
    assert o.summary["settings"] == {"sweeps": 300, "burn_in": 50, "every": 50}
    assert o.summary["ensemble"]["temperature"] == 0.668
    assert o.summary["clusters_per_sweep"] > 0  # auto: exact here, so on
    assert len(o.series) == 250
    written = ["checkpoint.bin", "scene.json", "series.csv", "summary.json"]
    assert files_of(tmp_path / "api") == written
    assert_same_directory(tmp_path / "cli", tmp_path / "api")


def _cli_error(scene, out, flags):
    # The same flags to the command line itself (a child process).
    with pytest.raises(Exception) as e:
        command("sample", scene, out, **flags)
    return e.value


BAD = [
    {"foo": 3},
    {"sweeps": 400.0},
    {"sweeps": 0},
    {"sweeps": 400, "burn_in": 400},
    {"every": -3},
    {"clusters": "bogus"},
    {"ensemble": "canonical"},
    {"temperature": 0.9},
    {"field": True},
    {"force": "yes"},
    {"ensemble": "semigrand", "clusters": "on", "field": 0.1, "sweeps": 10},
    {"ensemble": "semigrand", "temperature": float("nan"), "sweeps": 10},
]


def test_bad_flags_are_refused_as_the_command_line_refuses_them(cli, tmp_path):
    scene = pairs_scene(**{"run.snapshots": 0})
    out = tmp_path / "never"
    for flags in BAD:
        with pytest.raises(demix.SceneError) as e:
            demix.sample(scene, out, **flags)
        theirs = _cli_error(scene, out, flags)
        assert type(theirs) is demix.SceneError, (flags, theirs)
        assert str(e.value) == str(theirs), flags
        assert e.value.exit_code == 2
    assert not out.exists(), "nothing was written"
    # A scene the sampler cannot use, by the library's words.
    cold = tiny(**{"run.snapshots": 0})
    with pytest.raises(demix.SceneError, match="fluctuations.k_B") as e:
        demix.sample(cold, out, sweeps=10)
    assert str(e.value) == str(_cli_error(cold, out, {"sweeps": 10}))
    # An earlier chain is kept unless `force`.
    demix.sample(scene, out, sweeps=20, every=10)
    with pytest.raises(demix.DemixError) as e:
        demix.sample(scene, out, sweeps=30, every=10)
    assert str(e.value) == str(_cli_error(scene, out, {"sweeps": 30, "every": 10}))
    again = demix.sample(scene, out, sweeps=30, every=10, force=True)
    assert again.summary["settings"]["sweeps"] == 30


def _interrupt_when(path, lines):
    """SIGINT to this process from another thread once `path` has `lines` lines."""

    def watch():
        while True:
            try:
                with open(path) as f:
                    if sum(1 for _ in f) >= lines:
                        break
            except FileNotFoundError:
                pass
            time.sleep(0.002)
        os.kill(os.getpid(), signal.SIGINT)

    t = threading.Thread(target=watch, daemon=True)
    t.start()
    return t


def test_pair_exchange_interrupted_then_resumed_is_the_whole_chain(tmp_path):
    scene = pairs_scene(**{"run.snapshots": 2})
    flags = {"sweeps": 6000, "every": 600}
    demix.sample(scene, tmp_path / "whole", **flags)
    cut = tmp_path / "cut"
    watcher = _interrupt_when(cut / "trace.csv", 3)
    with pytest.raises(KeyboardInterrupt):
        demix.sample(scene, cut, **flags)
    watcher.join()
    part = demix.load(cut)
    assert part.summary is None and (cut / "checkpoint.bin").exists()
    assert 2 <= len(part.trace) < 11
    o = demix.resume(cut)
    assert len(o.trace) == 11 and o.summary is not None
    assert_same_directory(tmp_path / "whole", cut)


def test_semigrand_interrupted_then_resumed_is_the_whole_chain(cli, tmp_path):
    scene = semigrand_scene()
    flags = {"sweeps": 10000, "burn_in": 100, "every": 500, "ensemble": "semigrand",
             "temperature": 0.668, "clusters": "off"}
    demix.sample(scene, tmp_path / "whole", **flags)
    cut = tmp_path / "cut"
    watcher = _interrupt_when(cut / "series.csv", 2)
    with pytest.raises(KeyboardInterrupt):
        demix.sample(scene, cut, **flags)
    watcher.join()
    part = demix.load(cut)
    assert part.summary is None
    assert 1 <= len(part.series) < 10000 - 100
    shutil.copytree(cut, tmp_path / "by-cli")
    # In process, and by `demix resume`: each the chain left alone.
    assert len(demix.resume(cut).series) == 10000 - 100
    assert_same_directory(tmp_path / "whole", cut)
    subprocess.run([cli, "resume", str(tmp_path / "by-cli"), "--quiet"], check=True)
    assert_same_directory(tmp_path / "whole", tmp_path / "by-cli")
    # A complete chain is not resumed again.
    with pytest.raises(demix.DemixError, match="complete"):
        demix.resume(cut)
