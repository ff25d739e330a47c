"""The exceptions of demix (pure Python: ``demix.load`` needs no engine)."""


class DemixError(RuntimeError):
    """A failure of the engine or a refusal (the command line's ``demix: error:``).

    ``exit_code`` is the status ``demix`` would exit with.
    """

    exit_code = 1


class SceneError(ValueError):
    """Invalid input: the message names the field, the value and what is allowed,
    word for word as the command line says it."""

    exit_code = 2
