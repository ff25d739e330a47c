"""The command line's commands from Python, each into a directory, each returning
``demix.load`` of it.

``demix.run`` runs in process (the library's ``run``, as ``demix run``). The sampler and the
studies run the ``demix`` command line itself as a child process, with the flags the
keyword arguments name (``temperatures=[0.6, 0.7]`` is ``--temperatures 0.6,0.7``, ``True``
a bare flag): the same code by construction, the studies' own children included (they are
``demix`` processes in any case). ``cli_path()`` says which ``demix`` that is.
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
        message = stderr.strip().splitlines()
        message = [m for m in message if m.startswith("demix: error:")] or message
        text = message[-1].removeprefix("demix: error: ") if message else f"exit {child.returncode}"
        if child.returncode == 130:
            raise KeyboardInterrupt(text)
        cls = SceneError if child.returncode == 2 else DemixError
        e = cls(text)
        e.exit_code = child.returncode
        raise e
    result = load(out)
    result.stdout = stdout
    return result


def sample(scene, out, sweeps=None, **flags):
    """``demix sample``: ``sweeps``, ``burn_in``, ``every``, ``ensemble="semigrand"``,
    ``temperature``, ``field``, ``clusters``, ``force``."""
    return command("sample", scene, out, sweeps=sweeps, **flags)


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
