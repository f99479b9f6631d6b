"""The scripts' front door: bad input and missing optional dependencies as one-line errors.

Every script in ``scripts/`` wraps its ``main`` in :func:`main`::

    from reachboom_gym import cli

    @cli.main
    def main(argv: list[str] | None = None) -> int:
        ...

    if __name__ == "__main__":
        raise SystemExit(main())

Inside, a :class:`ValueError` (the library's answer to a bad value: it names the value and what is
accepted) ends the program with ``<script>: error: <message>`` on stderr and exit status 2, as argparse
does for a bad argument; a :class:`ModuleNotFoundError` of an optional dependency (one of
:data:`OPTIONAL_DEPENDENCIES`) ends it with ``<script>: error: ... needs the optional dependency X:
pip install -e ".[extra]"``, also exit 2. Anything else propagates with its traceback (a bug is not a
usage error). ``REACHBOOM_TRACEBACK=1`` in the environment re-raises the caught errors too, for
debugging. Further error types count as user errors where a script says so: ``@cli.main(errors=(E,))``
for the whole run, or ``with cli.user_errors(errors=(TypeError,)):`` around one step (e.g. making an
env from user keyword arguments). Library code that needs an optional dependency imports it with
:func:`require`, so the hint is in the exception itself, whoever catches it.
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from types import ModuleType
from typing import NoReturn, TypeVar, overload

#: Import name -> (distribution on PyPI, extra of ``pyproject.toml`` that installs it).
OPTIONAL_DEPENDENCIES: dict[str, tuple[str, str]] = {
    "torch": ("torch", "rl"),
    "stable_baselines3": ("stable-baselines3", "rl"),
    "rl_zoo3": ("rl_zoo3", "rl"),
    "tensorboard": ("tensorboard", "rl"),
    "rich": ("rich", "rl"),
    "dynamixel_sdk": ("dynamixel-sdk", "hardware"),
    "serial": ("pyserial", "hardware"),
    "ray": ("ray", "cluster"),
}

#: Exit status of a usage error (argparse's).
USAGE_EXIT = 2

F = TypeVar("F", bound=Callable[..., int])


class MissingDependency(ModuleNotFoundError):
    """An optional dependency is not installed; the message ends with the ``pip install`` that brings it."""


def install_hint(module: str | None) -> str | None:
    """``'needs the optional dependency X: pip install -e ".[extra]"'`` for an optional module, else None.

    ``module``: an import name, dotted or not (``"torch.nn"`` counts as ``torch``).
    """
    top = (module or "").split(".")[0]
    if top not in OPTIONAL_DEPENDENCIES:
        return None
    dist, extra = OPTIONAL_DEPENDENCIES[top]
    return f'needs the optional dependency {dist}: pip install -e ".[{extra}]"'


def require(module: str, purpose: str) -> ModuleType:
    """``importlib.import_module(module)``, or :class:`MissingDependency` saying ``<purpose> needs ...``.

    ``purpose``: what needs it, e.g. ``"loading an SB3 model"``. If ``module`` imports but one of its
    own imports fails, the hint is ``module``'s and the missing import is named too.
    """
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        missing = exc.name or module
        hint = install_hint(missing)
        detail = ""
        if hint is None:  # the optional module is there, one of its own imports is not
            hint, detail = install_hint(module), f" (its import of {missing!r} failed)"
        if hint is None:
            raise
        raise MissingDependency(f"{purpose} {hint}{detail}", name=missing) from exc


def _prog() -> str:
    return Path(sys.argv[0]).name if sys.argv and sys.argv[0] else "reachboom"


def error_line(prog: str | None, message: object) -> int:
    """Print ``<prog>: error: <message>`` (whitespace folded onto one line) to stderr; return 2.

    For a ``main`` that returns its exit status (``return error_line(PROG, exc)``).
    """
    print(f"{prog or _prog()}: error: {' '.join(str(message).split())}", file=sys.stderr)
    return USAGE_EXIT


def fail(message: str, prog: str | None = None) -> NoReturn:
    """Print ``<prog>: error: <message>`` (whitespace folded onto one line) to stderr and exit 2."""
    raise SystemExit(error_line(prog, message))


def missing_extra(prog: str | None, exc: ModuleNotFoundError) -> int:
    """:func:`error_line` for a missing optional dependency (its ``pip install`` named); re-raises ``exc``
    when the missing module is not an optional dependency (a broken install is not a usage error)."""
    message = _message(exc)
    if message is None:
        raise exc
    return error_line(prog, message)


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line (``prog: error: ... (see --help)``), exit 2."""

    def error(self, message: str) -> NoReturn:
        self.exit(USAGE_EXIT, f"{self.prog}: error: {message} (see --help)\n")


def _message(exc: BaseException) -> str | None:
    """The one-line message of a user error, or None if ``exc`` is not one."""
    if isinstance(exc, MissingDependency):
        return str(exc)
    if isinstance(exc, ModuleNotFoundError):
        hint = install_hint(exc.name)
        return None if hint is None else f"this command {hint} ({exc})"
    if isinstance(exc, KeyError) and exc.args:  # str(KeyError) is the repr of its argument
        return str(exc.args[0])
    return str(exc)


@contextmanager
def user_errors(prog: str | None = None, errors: tuple[type[BaseException], ...] = ()) -> Iterator[None]:
    """Turn a :class:`ValueError`, a missing optional dependency or one of ``errors`` into :func:`fail`.

    ``prog``: the name in the message (default: the running script's file name).
    """
    caught: tuple[type[BaseException], ...] = (ValueError, ModuleNotFoundError, *errors)
    try:
        yield
    except caught as exc:
        message = _message(exc)
        if message is None or os.environ.get("REACHBOOM_TRACEBACK"):
            raise
        fail(message, prog)


@overload
def main(fn: F) -> F: ...
@overload
def main(fn: None = None, *, errors: tuple[type[BaseException], ...] = ()) -> Callable[[F], F]: ...
def main(fn: F | None = None, *, errors: tuple[type[BaseException], ...] = ()) -> F | Callable[[F], F]:
    """Decorate a script's ``main(argv) -> int`` so it runs inside :func:`user_errors`.

    The message is prefixed with the script's file name (the module defining ``fn``).
    """

    def wrap(f: F) -> F:
        module = sys.modules.get(f.__module__)
        file = getattr(module, "__file__", None)
        prog = Path(file).name if file else None

        @functools.wraps(f)
        def run(*args: object, **kwargs: object) -> int:
            with user_errors(prog, errors):
                return f(*args, **kwargs)

        return run  # type: ignore[return-value]

    return wrap(fn) if fn is not None else wrap
