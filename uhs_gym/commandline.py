"""The one error discipline of the project's command lines (``python -m uhs_lab ...``,
``python -m agents.train`` and the others, ``python -m uhs_gym.dataset_convert``).

* Every argument and every output path is checked before any compute
  (:func:`output_file`, :func:`output_dir`, :func:`input_file`, :func:`input_dir`; they
  create nothing).
* A user error — a bad argument, a missing or unreadable file, a missing optional
  dependency — ends the command with exit status 2 and one line,
  ``PROG: error: MESSAGE``, naming the argument or the file and what is allowed
  (:func:`run`); ``--debug`` shows the traceback instead.
* Anything else is a bug, and keeps its traceback.
"""

from __future__ import annotations

import argparse
import json
import os
import pickle
import tempfile
import zipfile
from collections.abc import Callable
from pathlib import Path

#: exceptions that are the user's to fix: bad values, files, formats, missing extras
USER_ERRORS = (ValueError, ImportError, OSError, EOFError, zipfile.BadZipFile,
               pickle.UnpicklingError)


class ArgumentParser(argparse.ArgumentParser):
    """``argparse.ArgumentParser`` whose usage errors are one line, like every other user
    error (``--help`` shows the usage)."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


class HelpFormatter(argparse.RawDescriptionHelpFormatter):
    """``--help`` with the module docstring as written (its example commands on their own
    lines) and each option's default, unless its help already says it or there is none."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if ("default" in text or any(action.default is v for v in (None, False,
                                                                  argparse.SUPPRESS))
                or not action.option_strings and action.nargs in ("?", "*")):
            return text
        return text + " (default: %(default)s)"


def add_debug(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    """Give ``parser`` the ``--debug`` flag :func:`run` reads."""
    parser.add_argument("--debug", action="store_true",
                        help="on an error, show its traceback instead of one line")
    return parser


def run(parser: argparse.ArgumentParser, main: Callable[[argparse.Namespace], int],
        argv: list[str] | None = None) -> int:
    """Parse ``argv`` and call ``main(args)``; a user error (:data:`USER_ERRORS`) exits 2
    with one line unless ``--debug`` was given (``parser`` must have it,
    :func:`add_debug`)."""
    args = parser.parse_args(argv)
    try:
        return main(args)
    except USER_ERRORS as exc:
        if getattr(args, "debug", False):
            raise
        parser.exit(2, f"{parser.prog}: error: {one_line(exc)}\n")


def one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line, with the file an ``OSError`` names."""
    if isinstance(exc, OSError) and exc.filename is not None and str(exc.filename) not in str(
            exc.args[-1] if exc.args else ""):
        text = f"{exc.filename}: {exc.strerror or exc}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def _nearest_existing(path: Path) -> Path:
    p = path
    while not p.exists() and p != p.parent:
        p = p.parent
    return p


def output_dir(option: str, path: str | os.PathLike, *, shown: Path | None = None) -> Path:
    """A folder a command will create or write into: not a file, and the nearest existing
    folder on its path writable. Nothing is created (``shown``: the path the messages
    name, a file in this folder)."""
    path = Path(path)
    shown = path if shown is None else shown
    if path.exists() and not path.is_dir():
        raise ValueError(f"{option} {str(shown)!r}: {str(path)!r} is a file, not a folder"
                         if shown != path else f"{option} {str(path)!r} is a file, not a folder")
    base = _nearest_existing(path)
    if not base.is_dir():
        raise ValueError(f"{option} {str(shown)!r}: {str(base)!r} on its path is a file, not "
                         "a folder")
    try:  # the one reliable test (permissions say nothing to root): write, then remove
        fd, probe = tempfile.mkstemp(dir=base, prefix=".uhs-gym-probe-")
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise ValueError(f"{option} {str(shown)!r}: cannot write in {str(base)!r} "
                         f"({exc.strerror or exc})") from None
    return path


def output_file(option: str, path: str | os.PathLike,
                suffixes: tuple[str, ...] | None = None) -> Path:
    """A file a command will write: not a folder, with one of ``suffixes`` (if given),
    its folder creatable and writable. Nothing is created."""
    path = Path(path)
    if suffixes is not None and path.suffix.lower() not in suffixes:
        raise ValueError(f"{option} {str(path)!r} must end in one of {list(suffixes)}")
    if path.is_dir():
        raise ValueError(f"{option} {str(path)!r} is a folder, not a file")
    output_dir(option, path.parent, shown=path)
    if path.exists() and not os.access(path, os.W_OK):
        raise ValueError(f"{option} {str(path)!r}: the file cannot be written")
    return path


def _existing(option: str, path: str | os.PathLike, folder: bool) -> Path:
    path = Path(path)
    if not path.exists():
        raise ValueError(f"{option} {str(path)!r} does not exist")
    if folder and not path.is_dir():
        raise ValueError(f"{option} {str(path)!r} is a file, not a folder")
    if not folder and not path.is_file():
        raise ValueError(f"{option} {str(path)!r} is not a file")
    return path


def input_file(option: str, path: str | os.PathLike) -> Path:
    """A file a command will read: it exists and is a file."""
    return _existing(option, path, folder=False)


def input_dir(option: str, path: str | os.PathLike) -> Path:
    """A folder a command will read: it exists and is a folder."""
    return _existing(option, path, folder=True)


def json_object(option: str, text: str) -> dict:
    """An argument holding a JSON object (e.g. ``--env-kwargs '{"k": 1}'``), parsed."""
    try:
        value = json.loads(text)
    except json.JSONDecodeError as exc:
        raise ValueError(f"{option} is not JSON: {exc}") from None
    if not isinstance(value, dict):
        raise ValueError(f"{option} must be a JSON object, got {text!r}")
    return value


__all__ = ["USER_ERRORS", "ArgumentParser", "HelpFormatter", "add_debug", "input_dir",
           "input_file", "json_object", "one_line", "output_dir", "output_file", "run"]
