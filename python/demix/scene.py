"""Scenes: a built-in scene, a file or a dict, with ``--set`` overrides, validated by the
engine exactly as the command line validates them."""

import json
import os

from . import _demix


def _value_text(value):
    """A Python value as the VALUE of ``--set KEY=VALUE``: strings as they are, anything
    else as JSON (so True is ``true``, None ``null``, a list a JSON array)."""
    if isinstance(value, str):
        return value
    return json.dumps(value)


class Scene:
    """A scene: its JSON text and the ``KEY=VALUE`` overrides applied on top, in order.

    A Scene is immutable; ``with_`` returns a new one. Every constructor and ``with_``
    validates, raising ``demix.SceneError`` with the command line's message.
    """

    def __init__(self, text, sets=(), source=None):
        self._text = text
        self._sets = list(sets)
        self.source = source
        self._json = _demix.validate(self._text, self._sets)

    @classmethod
    def builtin(cls, name="quickstart"):
        """A built-in scene by name (``demix scenes`` lists them; see ``Scene.names``)."""
        return cls(_demix.load_text(name), source=name)

    @classmethod
    def load(cls, path_or_name):
        """A scene file (JSON), or a built-in scene's name, as ``demix run SCENE`` reads it."""
        return cls(_demix.load_text(os.fspath(path_or_name)), source=os.fspath(path_or_name))

    @classmethod
    def from_dict(cls, d):
        """A scene from a dict of its keys (``name`` and whatever differs from the defaults)."""
        return cls(json.dumps(d), source=None)

    @staticmethod
    def names():
        """The built-in scenes: ``{name: description}``."""
        return dict(_demix.builtin_scenes())

    def with_(self, **overrides):
        """This scene with ``--set`` overrides by dotted key, e.g.
        ``scene.with_(**{"lattice.particles_per_side": 32, "solver.method": "rk4"})``."""
        sets = self._sets + [f"{k}={_value_text(v)}" for k, v in overrides.items()]
        return Scene(self._text, sets, self.source)

    def to_dict(self):
        """Every key of the scene, defaults filled in (what a run writes as scene.json)."""
        return json.loads(self._json)

    def to_json(self):
        """The scene as ``scene.json`` text."""
        return self._json

    @property
    def name(self):
        return self.to_dict()["name"]

    def check(self):
        """``demix check``: the derived parameters (particles, spacing, the stability limit,
        ...) and ``memory_estimate``, as a dict."""
        return json.loads(_demix.check(self._text, self._sets))

    def cli_args(self, path):
        """The command line's scene arguments for this scene: ``[SCENE, --set, K=V, ...]``,
        the scene's text written to ``path`` unless it is a built-in or a file."""
        if self.source is not None:
            head = self.source
        else:
            with open(path, "w") as f:
                f.write(self._text)
            head = os.fspath(path)
        args = [head]
        for s in self._sets:
            args += ["--set", s]
        return args

    def __repr__(self):
        src = self.source if self.source is not None else "dict"
        sets = "".join(f", {s!r}" for s in self._sets)
        return f"Scene({src!r}{sets})"
