"""Scenes: overrides, check, and bad input as SceneError with the command line's words."""

import subprocess

import pytest

import demix
from conftest import tiny


def test_check_gives_the_derived_parameters():
    c = tiny().check()
    assert c["particles"] == 256 and c["dim"] == 2
    assert c["memory_estimate"] is not None


def test_bad_value_names_the_key(cli):
    with pytest.raises(demix.SceneError) as e:
        tiny(**{"initial.temperature": -1})
    assert "initial.temperature" in str(e.value)
    assert isinstance(e.value, ValueError)
    # The command line's message, word for word.
    p = subprocess.run(
        [cli, "check", "quickstart", "--set", "initial.temperature=-1"], capture_output=True, text=True
    )
    assert p.returncode == 2
    assert p.stderr.strip() == f"demix: error: {e.value}"


def test_unknown_method():
    with pytest.raises(demix.SceneError, match="solver.method"):
        tiny(**{"solver.method": "leapfrog"})


def test_unknown_key_and_scene():
    with pytest.raises(demix.SceneError, match="lattice.sides"):
        tiny(**{"lattice.sides": 3})
    with pytest.raises(demix.SceneError, match="scene"):
        demix.Scene.builtin("no_such_scene")


def test_from_dict_and_with():
    sc = demix.Scene.from_dict({"name": "mine", "lattice": {"particles_per_side": 8}, "initial": {"temperature": 0.6}})
    assert sc.to_dict()["lattice"]["particles_per_side"] == 8
    assert sc.with_(**{"lattice.particles_per_side": 12}).to_dict()["lattice"]["particles_per_side"] == 12
    assert sc.name == "mine"
