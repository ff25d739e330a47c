"""The command line's commands from Python, each into a directory, each returning
``demix.load`` of it.

``demix.run``, ``demix.sample`` and ``demix.resume`` run in process (the library's ``run``,
samplers and continuations, as ``demix run``, ``demix sample`` and ``demix resume``), with
the GIL released; Ctrl-C checkpoints them and raises ``KeyboardInterrupt``. The studies run
the ``demix`` command line itself as a child process, with the flags the keyword arguments
name (``temperatures=[0.6, 0.7]`` is ``--temperatures 0.6,0.7``, ``True`` a bare flag): the
same code by construction, the studies' own children included (they are ``demix``
processes in any case). ``cli_path()`` says which ``demix`` that is.
"""

import os
import shutil
import signal
import subprocess
import sys
import tempfile

from . import _demix
from ._errors import DemixError, SceneError
from .load import load


def cli_path():
    """The ``demix`` command line the sampler and the studies run: ``$DEMIX_CLI``, else
    the one beside this Python (the venv's ``bin/demix``, which ``make python`` links to
    the build's), else the first on ``PATH``."""
    env = os.environ.get("DEMIX_CLI")
    if env:
        return env
    here = os.path.join(os.path.dirname(sys.executable), "demix")
    if os.path.isfile(here) and os.access(here, os.X_OK):
        return here
    found = shutil.which("demix")
    if found:
        return found
    raise DemixError(
        "no `demix` command line found: set DEMIX_CLI to its path (e.g. target/release/demix "
        "after `cargo build --release`), or run `make python`, which links it into the venv"
    )


def run(scene, out, force=False, init=None):
    """``demix run SCENE --out OUT``, in process; returns ``demix.load(out)``. Ctrl-C
    checkpoints the run (``demix resume`` or ``demix.Simulation.resume`` continue it) and
    raises ``KeyboardInterrupt``."""
    init = None if init is None else os.fspath(init)
    _demix.run(scene._text, scene._sets, os.fspath(out), force, init)
    return load(out)


def _flag(key, value):
    name = "--" + key.replace("_", "-")
    if value is True:
        return [name]
    if value is False or value is None:
        return []
    if isinstance(value, (list, tuple)):
        value = ",".join(str(v) for v in value)
    return [name, str(value)]


def _error_text(stderr):
    """The command line's error message on ``stderr``: its last ``demix: error:`` line, or
    else its argument parser's ``error:`` paragraph (the lines to the first blank one),
    each without the prefix."""
    lines = stderr.strip().splitlines()
    ours = [m for m in lines if m.startswith("demix: error: ")]
    if ours:
        return ours[-1].removeprefix("demix: error: ")
    for k, line in enumerate(lines):
        if line.startswith("error: "):
            para = [line.removeprefix("error: ")]
            for more in lines[k + 1 :]:
                if not more.strip():
                    break
                para.append(more)
            return "\n".join(para)
    return lines[-1] if lines else ""


def command(name, scene, out, **flags):
    """Runs ``demix NAME SCENE --set ... --out OUT --quiet --flag value ...`` and returns
    ``demix.load(out)``. Invalid input raises ``SceneError`` with the command line's message
    (any exit status 2), another failure ``DemixError``; Ctrl-C stops the child (which
    checkpoints) and raises ``KeyboardInterrupt``."""
    with tempfile.TemporaryDirectory(prefix="demix-scene-") as tmp:
        args = [cli_path(), name] + scene.cli_args(os.path.join(tmp, "scene.json"))
        args += ["--out", os.fspath(out), "--quiet"]
        for k, v in flags.items():
            args += _flag(k, v)
        child = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            stdout, stderr = child.communicate()
        except KeyboardInterrupt:
            child.send_signal(signal.SIGINT)
            child.communicate()
            raise
    if child.returncode != 0:
        text = _error_text(stderr) or f"exit {child.returncode}"
        if child.returncode == 130:
            raise KeyboardInterrupt(text)
        cls = SceneError if child.returncode == 2 else DemixError
        e = cls(text)
        e.exit_code = child.returncode
        raise e
    result = load(out)
    result.stdout = stdout
    return result


def _pairs(key, value):
    """A keyword argument as the command line's flags: ``(name, value)`` pairs, the value
    ``None`` for a bare flag (``True``), none at all for ``False`` or ``None``, a list
    joined by commas (``set``'s each a ``--set`` of its own)."""
    name = key.replace("_", "-")
    if value is True:
        return [(name, None)]
    if value is False or value is None:
        return []
    if name == "set":
        return [(name, str(v)) for v in ([value] if isinstance(value, str) else value)]
    if isinstance(value, (list, tuple)):
        value = ",".join(str(v) for v in value)
    return [(name, str(value))]


def sample(scene, out, sweeps=None, **flags):
    """``demix sample SCENE --out OUT``, in process; returns ``demix.load(out)``.

    The keyword arguments are ``demix sample``'s flags, with the same names (``_`` for
    ``-``) and meanings: ``sweeps``, ``burn_in``, ``every``, ``ensemble="semigrand"``,
    ``temperature``, ``field``, ``clusters``, ``force``, ``set`` (more overrides, a string
    or a list) and ``quiet`` (a no-op here). A flag the command line refuses raises
    ``demix.SceneError`` with its words. The directory is the command line's bit for bit
    (timings aside). Ctrl-C checkpoints the chain (``demix.resume`` or ``demix resume``
    continue it) and raises ``KeyboardInterrupt``.
    """
    pairs = []
    for k, v in dict(flags, sweeps=sweeps).items():
        pairs += _pairs(k, v)
    _demix.sample(scene._text, scene._sets, os.fspath(out), pairs)
    result = load(out)
    result.stdout = ""
    return result


def resume(dir):
    """``demix resume DIR``, in process: continues the run or the sampler in ``dir`` from
    its checkpoint to its end; returns ``demix.load(dir)``. Ctrl-C checkpoints it again
    and raises ``KeyboardInterrupt``. (``demix.Simulation.resume`` holds a run in process
    instead, output by output.)"""
    _demix.resume(os.fspath(dir))
    return load(dir)


def study(scene, out, **flags):
    """``demix study`` (the accuracy study): ``rtols``, ``dts``, ``linear``, ``repeat``."""
    return command("study", scene, out, **flags)


def ensemble(scene, out, **flags):
    """``demix ensemble``: ``seeds``, ``first_seed``, ``jobs``, the window's flags."""
    return command("ensemble", scene, out, **flags)


def critical(scene, out, **flags):
    """``demix critical``: ``temperatures``, ``sweeps``, ``method``, ``fit``, ``jobs``."""
    return command("critical", scene, out, **flags)


def relaxation(scene, out, **flags):
    """``demix relaxation``: ``temperatures``, ``fraction``, ``sizes``, ``jobs``."""
    return command("relaxation", scene, out, **flags)


def tolerance(scene, out, **flags):
    """``demix tolerance``: ``rtols``, the window's flags."""
    return command("tolerance", scene, out, **flags)


def fss(scene, out, **flags):
    """``demix fss``: ``sizes``, ``temperatures``, ``sweeps``, ``burn_in``, ``jobs``."""
    return command("fss", scene, out, **flags)
