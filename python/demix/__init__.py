"""demix from Python: scenes, runs in process with their fields as NumPy arrays, the
command line's studies, and every output read back without the engine.

>>> import demix
>>> scene = demix.Scene.builtin("quickstart").with_(**{"lattice.particles_per_side": 16})
>>> sim = demix.Simulation(scene)
>>> trace = sim.run(callback=lambda s: print(s.t))     # a pandas DataFrame
>>> x = sim.fields()["x"]                               # float64, shape (16, 16)
>>> out = demix.load("runs/quickstart")                 # any run, sampler or study

``demix.load`` (module ``demix.load``) is pure Python (NumPy and pandas): it works where the
native module ``demix._demix`` is not built.
"""

from ._errors import DemixError, SceneError
from .load import Output, Snapshots, load

__version__ = "0.1.0"

__all__ = [
    "DemixError",
    "SceneError",
    "Output",
    "Snapshots",
    "load",
    "Scene",
    "Simulation",
    "run",
    "sample",
    "resume",
    "study",
    "ensemble",
    "critical",
    "relaxation",
    "tolerance",
    "fss",
    "cli_path",
]

_ENGINE = {
    "Scene": ".scene",
    "Simulation": ".simulation",
    "run": ".studies",
    "sample": ".studies",
    "resume": ".studies",
    "study": ".studies",
    "ensemble": ".studies",
    "critical": ".studies",
    "relaxation": ".studies",
    "tolerance": ".studies",
    "fss": ".studies",
    "cli_path": ".studies",
}


def __getattr__(name):
    # The engine's parts on first use, so that `import demix` and `demix.load` work without
    # the native module.
    if name in _ENGINE:
        import importlib

        value = getattr(importlib.import_module(_ENGINE[name], __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'demix' has no attribute {name!r}")
