"""A run in process: ``demix.Simulation``.

Its clock moves from output to output of the scene (``run.t_end``, ``run.outputs``,
``run.spacing``), through the same driver as ``demix run``, which writes the run's
directory as it goes: so its trace is ``demix run``'s, bit for bit. Choose the outputs in the
scene, e.g. ``scene.with_(**{"run.outputs": 50, "run.spacing": "linear"})``.
"""

import io
import math
import os
import shutil
import tempfile

import pandas as pd

from . import _demix
from .load import load as _load
from .load import read_csv as _read_csv

# The trace's columns that time the run (they differ between any two runs).
TIMING_COLUMNS = ("cpu_s", "wall_s")


class Simulation:
    """A run of ``scene`` held in process.

    ``out``: the run directory (as ``demix run --out``); by default a temporary one, removed
    with the Simulation (``save`` copies it). ``force`` and ``init`` are ``demix run``'s
    ``--force`` and ``--init``. The integrator runs on a thread of its own with the GIL
    released; Ctrl-C (SIGINT) stops it at its next step with ``KeyboardInterrupt``, the
    state left there (a consistent, resumable state: go on, or ``save``).
    """

    def __init__(self, scene, out=None, force=False, init=None, *, _session=None):
        self._tmp = None
        if _session is not None:
            self._s = _session
        else:
            if out is None:
                self._tmp = tempfile.TemporaryDirectory(prefix="demix-")
                out = os.path.join(self._tmp.name, "run")
            init = None if init is None else os.fspath(init)
            self._s = _demix.Session.start(scene._text, scene._sets, os.fspath(out), force, init)
        # Output 0 is the start (t = 0), output k the scene's k-th output time.
        self._times = [0.0] + list(self._s.output_times())

    @classmethod
    def resume(cls, dir):
        """The run in ``dir`` (``demix run``'s, or a ``save``d Simulation's) from its
        checkpoint, as ``demix resume DIR`` continues it: it writes on into ``dir``."""
        return cls(None, _session=_demix.Session.resume(os.fspath(dir)))

    # -- where the run is

    @property
    def t(self):
        """The time of the state."""
        return self._s.t()

    @property
    def dir(self):
        """The run directory the driver writes."""
        return self._s.dir()

    @property
    def output_times(self):
        """The times of the outputs, the start (t = 0) first: the trace's rows."""
        return list(self._times)

    @property
    def t_end(self):
        return self._times[-1]

    @property
    def done(self):
        """Whether every output is written."""
        return self._s.next_output() >= len(self._times)

    @property
    def trace(self):
        """The whole trace so far (``trace.csv``) as a DataFrame."""
        return _read_csv(os.path.join(self.dir, "trace.csv"))

    @property
    def summary(self):
        """``summary.json`` once the run is complete (else None)."""
        return _load(self.dir).summary

    @property
    def scene(self):
        """The run's scene as ``scene.json`` holds it (a dict)."""
        import json

        return json.loads(self._s.scene_json())

    # -- integrating

    def _next_time(self):
        k = self._s.next_output()
        return self._times[k] if k < len(self._times) else math.inf

    def advance(self, t):
        """Integrates through every output time up to ``t`` (each written to the trace),
        stopping at the last of them: ``sim.t`` is then the output time at or below ``t``.
        Returns ``sim.t``."""
        self._check_until(t)
        while self._next_time() <= t:
            self._s.step()
        return self.t

    def run(self, t_end=None, every=None, callback=None):
        """Integrates through the outputs up to ``t_end`` (default: the scene's
        ``run.t_end``) and returns their trace rows as a DataFrame with ``trace.csv``'s
        columns (the rows this call wrote).

        ``callback(sim)`` runs after each output past the call's start (``every=None``),
        or after the first output at or past each multiple of ``every`` from there. An
        exception it raises propagates with the state at that output; the run can go on.
        """
        if t_end is None:
            t_end = self.t_end
        self._check_until(t_end)
        if every is not None and not every > 0:
            raise ValueError(f"`every` = {every}; allowed: > 0 (a time interval)")
        start = self._s.next_output()
        t0 = self.t
        due = t0 + every if every is not None else None
        while self._next_time() <= t_end:
            what = self._s.step()
            if what is None or what[0] != "output":
                continue
            t = what[2]
            if callback is not None and t > t0 and (due is None or t >= due * (1 - 1e-12)):
                if due is not None:
                    while due <= t * (1 + 1e-12):
                        due += every
                callback(self)
        rows = self.trace
        return rows.iloc[start:].reset_index(drop=True) if start > 0 else rows

    def _check_until(self, t):
        if not t <= self.t_end:
            raise ValueError(
                f"`t` = {t}; allowed: <= run.t_end = {self.t_end} (the scene's last output; "
                "set run.t_end to run longer)"
            )

    # -- looking at the state

    def fields(self):
        """The fields now, each a new float64 array shaped like the lattice (``a[iy, ix]``
        in 2D, ``a[iz, iy, ix]`` in 3D, as npy snapshots): ``x`` (mass fraction of A),
        ``U`` (internal energy), ``T``, ``mu`` and, with surface tension, ``mu_hat``."""
        return self._s.fields()

    def observe(self):
        """The trace row of the state now (a dict of ``trace.csv``'s columns), computed
        without writing anything."""
        row = _read_csv(io.StringIO(self._s.trace_row()))
        return {k: v for k, v in row.iloc[0].items()}

    def structure_factor(self):
        """The radially averaged ``S(k)`` of ``x`` now: a DataFrame of ``k``, ``S``,
        ``count`` (the wavevectors in each shell), as ``structure.csv`` has it per output."""
        k, s, count = self._s.structure_factor()
        return pd.DataFrame({"k": k, "S": s, "count": count})

    # -- keeping the run

    def save(self, dir):
        """Writes a checkpoint of the state now and makes ``dir`` a run directory holding
        it, which ``demix resume DIR`` or ``Simulation.resume(dir)`` continues. ``dir`` must
        not exist or be empty (nothing is overwritten); it appears whole or not at all.
        Returns its path."""
        self._s.checkpoint()
        src = os.path.abspath(self.dir)
        dst = os.path.abspath(os.fspath(dir))
        if dst == src:
            return dst
        if os.path.exists(dst) and (not os.path.isdir(dst) or os.listdir(dst)):
            raise FileExistsError(f"{dst}: exists and is not empty; save into a new directory")
        parent = os.path.dirname(dst)
        os.makedirs(parent, exist_ok=True)
        part = tempfile.mkdtemp(prefix=".demix-save-", dir=parent)
        try:
            tree = os.path.join(part, "run")
            shutil.copytree(src, tree, ignore=shutil.ignore_patterns(".demix.lock", "*.tmp"))
            if os.path.isdir(dst):
                os.rmdir(dst)
            os.rename(tree, dst)
        finally:
            shutil.rmtree(part, ignore_errors=True)
        return dst

    def close(self):
        """Ends the run's thread and releases its directory (and removes a temporary one)."""
        self._s.close()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def __repr__(self):
        return f"<demix.Simulation t={self.t} of {self.t_end} in {self.dir}>"
