"""Reading what demix wrote, without the engine (NumPy and pandas only).

``demix.load(dir)`` opens any run, sampler or study directory that the command line (or
``demix.Simulation``) wrote:

- ``.trace`` (``trace.csv``), ``.structure`` (``structure.csv``): DataFrames, numbers read
  back bit for bit (demix writes them in shortest round-trip form);
- ``.summary``, ``.scene``, ``.derived``: the JSON files as dicts;
- ``.snapshots``: lazy and indexable, each a ``Snapshot`` of NumPy arrays shaped like the
  lattice, from ``.npy``, ``.csv`` or ``.vti`` files alike;
- every other CSV by its stem: ``out.study``, ``out.critical``, ``out.fss``,
  ``out.block_moments``, ... (``out.tables`` lists them), and ``out.children``, the run or
  sampler directories a study made.
"""

import json
import os
import re
import xml.etree.ElementTree as ET

import numpy as np
import pandas as pd

_SNAPSHOT = re.compile(r"^(\d{4})\.(npy|csv|vti)$")


# pandas 3 parses floats exactly by default (and deprecates asking for it).
_EXACT = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}


def read_csv(path_or_buffer):
    """A CSV demix wrote, as a DataFrame with every float read back exactly."""
    return pd.read_csv(path_or_buffer, **_EXACT)


def _side(count, dim):
    n = round(count ** (1.0 / dim))
    if n**dim != count:
        raise ValueError(f"{count} particles are not a {dim}D lattice")
    return n


class Snapshot:
    """One snapshot: ``snap["x"]`` (and ``U``, ``T``, ``mu``, ``mu_hat`` where written) as
    float64 arrays shaped like the lattice, ``a[iy, ix]`` (``a[iz, iy, ix]`` in 3D);
    ``snap.t`` its time, ``snap.index`` its output index, ``snap.path`` its file."""

    def __init__(self, path, index, t, fields):
        self.path = path
        self.index = index
        self.t = t
        self.fields = fields

    def __getitem__(self, name):
        return self.fields[name]

    def keys(self):
        return self.fields.keys()

    @property
    def shape(self):
        return next(iter(self.fields.values())).shape

    def __repr__(self):
        return f"<Snapshot {self.index:04d} t={self.t} {list(self.fields)} {self.shape}>"


def read_snapshot(path):
    """The fields of one snapshot file (``.npy``, ``.csv`` or ``.vti``): ``{channel:
    array}``, each shaped like the lattice."""
    path = os.fspath(path)
    ext = os.path.splitext(path)[1]
    if ext == ".npy":
        a = np.load(path)
        layout = os.path.join(os.path.dirname(path), "fields.json")
        with open(layout) as f:
            channels = json.load(f)["channels"]
        return {c: np.ascontiguousarray(a[..., k]) for k, c in enumerate(channels)}
    if ext == ".csv":
        df = read_csv(path)
        dim = 3 if "pz" in df.columns else 2
        n = _side(len(df), dim)
        order = np.argsort(df["i"].to_numpy(), kind="stable")
        skip = {"i", "px", "py", "pz"}
        return {
            c: df[c].to_numpy(dtype=np.float64)[order].reshape((n,) * dim)
            for c in df.columns
            if c not in skip
        }
    if ext == ".vti":
        return _read_vti(path)
    raise ValueError(f"{path}: not a snapshot (.npy, .csv or .vti)")


def _read_vti(path):
    with open(path, "rb") as f:
        data = f.read()
    mark = data.index(b"<AppendedData")
    start = data.index(b"_", mark) + 1
    # The XML before the appended block, closed, parses on its own.
    head = data[:mark].decode() + "</VTKFile>"
    root = ET.fromstring(head)
    image = root.find("ImageData")
    extent = [int(v) for v in image.get("WholeExtent").split()]
    sizes = [extent[2 * a + 1] - extent[2 * a] + 1 for a in range(3)]
    dims = [s for s in sizes if s > 1] or [1]
    fields = {}
    for arr in image.iter("DataArray"):
        if arr.get("format") != "appended":
            continue
        off = start + int(arr.get("offset"))
        nbytes = int(np.frombuffer(data, dtype="<u8", count=1, offset=off)[0])
        v = np.frombuffer(data, dtype="<f8", count=nbytes // 8, offset=off + 8)
        # VTK's point order has x fastest: particle ix + n iy (+ n^2 iz).
        fields[arr.get("Name")] = v.astype(np.float64).reshape(tuple(reversed(dims)))
    return fields


class Snapshots:
    """The snapshots of a directory, in output order, read when indexed:
    ``len(snaps)``, ``snaps[k]`` (``snaps[-1]`` the last), iteration, ``snaps.times``."""

    def __init__(self, dir, times=None):
        self.dir = dir
        self._times = times
        found = []
        if os.path.isdir(dir):
            for name in sorted(os.listdir(dir)):
                m = _SNAPSHOT.match(name)
                if m:
                    found.append((int(m.group(1)), os.path.join(dir, name)))
        self._files = found

    def __len__(self):
        return len(self._files)

    def __getitem__(self, k):
        if isinstance(k, slice):
            return [self[i] for i in range(*k.indices(len(self)))]
        index, path = self._files[k]
        return Snapshot(path, index, self._time(index), read_snapshot(path))

    def __iter__(self):
        for k in range(len(self)):
            yield self[k]

    def _time(self, index):
        if self._times is not None and index < len(self._times):
            return float(self._times[index])
        return None

    @property
    def indices(self):
        """The output index of each snapshot."""
        return [i for i, _ in self._files]

    @property
    def times(self):
        """The time of each snapshot (from the trace; None where unknown)."""
        return [self._time(i) for i, _ in self._files]

    @property
    def paths(self):
        return [p for _, p in self._files]

    def __repr__(self):
        return f"<Snapshots {len(self)} in {self.dir}>"


def _json(path):
    if not os.path.isfile(path):
        return None
    with open(path) as f:
        return json.load(f)


class Output:
    """A directory demix wrote (see the module's help). ``kind``: ``"run"``, ``"sample"``,
    ``"semigrand"`` or ``"study"`` (a directory of child runs and their tables)."""

    def __init__(self, path):
        self.path = os.fspath(path)
        if not os.path.isdir(self.path):
            raise FileNotFoundError(f"{self.path}: no such directory")
        self._cache = {}

    def _file(self, name):
        return os.path.join(self.path, name)

    @property
    def kind(self):
        scene = self.scene
        if scene is None:
            return "study"
        if os.path.isfile(self._file("acceptance.csv")):
            return "sample"
        if "binder" in (self.summary or {}):
            return "semigrand"
        return "run"

    @property
    def scene(self):
        return _json(self._file("scene.json"))

    @property
    def summary(self):
        return _json(self._file("summary.json"))

    @property
    def derived(self):
        return _json(self._file("derived.json"))

    def json(self, name):
        """Any JSON file of the directory by name (``blocks.json``, ...), as a dict."""
        return _json(self._file(name if name.endswith(".json") else name + ".json"))

    @property
    def tables(self):
        """The stems of the directory's CSV files (each readable as ``out.<stem>``)."""
        return sorted(n[:-4] for n in os.listdir(self.path) if n.endswith(".csv"))

    def table(self, stem):
        """The CSV ``<stem>.csv`` as a DataFrame (read once)."""
        if stem not in self._cache:
            path = self._file(stem + ".csv")
            if not os.path.isfile(path):
                raise KeyError(f"{path}: no such table; there are {self.tables}")
            self._cache[stem] = read_csv(path)
        return self._cache[stem]

    def __getattr__(self, stem):
        if stem.startswith("_"):
            raise AttributeError(stem)
        if os.path.isfile(os.path.join(self.path, stem + ".csv")):
            return self.table(stem)
        if stem in ("trace", "structure"):
            return None
        raise AttributeError(f"{self.path} has no {stem}.csv (tables: {self.tables})")

    @property
    def snapshots(self):
        times = None
        trace = self.trace
        if trace is not None and "t" in trace.columns:
            times = trace["t"].to_numpy()
        return Snapshots(self._file("snapshots"), times)

    @property
    def children(self):
        """The run and sampler directories inside (a study's children), by name."""
        out = {}
        for name in sorted(os.listdir(self.path)):
            sub = os.path.join(self.path, name)
            if os.path.isfile(os.path.join(sub, "scene.json")):
                out[name] = Output(sub)
        return out

    def __repr__(self):
        return f"<demix output ({self.kind}) {self.path}: {', '.join(self.tables)}>"


def load(path):
    """Opens a directory demix wrote (a run, a sampler, a study): see ``Output``."""
    return Output(path)
