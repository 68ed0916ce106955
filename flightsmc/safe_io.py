"""Safe input and output: the one place where flightsmc checks what it reads and where it writes.

Paths
    :func:`plain_name` refuses a name that could act as a path (a catalogue model, a campaign
    name: no separator, no ``..``); :func:`confined` joins plain names under a root and refuses a
    result that resolves outside it (symbolic links included); :func:`remove_tree` deletes only a
    folder strictly inside the root it is given. Nothing the project deletes or overwrites is
    reached through a catalogue entry or a file's contents alone.
Writes
    :func:`check_output_file` refuses, before any work, an output that is a directory or whose
    folder is missing or not writable; :func:`atomic_path` / :func:`atomic_write` write a file as
    a temporary file beside the target, then rename it over the target (a reader never sees half a
    file, a failure leaves nothing); :class:`StagedOutputs` does that for several files at once,
    renaming them only when all were written; :func:`write_json` / :func:`json_text`: strict JSON
    (numpy values as lists and numbers, non-finite floats as ``"inf"``, ``"-inf"``, ``"nan"``:
    :data:`NON_FINITE_JSON`) for every JSON file flightsmc writes.
Reads
    :func:`read_json` / :func:`parse_json`: JSON with a size and a nesting-depth bound;
    :func:`number`: a finite number (not a boolean) within a range; :func:`check_keys`: unknown keys
    refused with the nearest known one suggested; :func:`cli_number`: the same numeric check as an
    ``argparse`` type.
Folders in use
    :class:`FolderLock`: an exclusive, advisory lock on an output folder (``fcntl.flock``, released
    by the kernel when its holder dies), whose refusal names the holder.
"""

from __future__ import annotations

import argparse
import difflib
import json
import math
import os
import re
import shutil
import socket
import time
import uuid
from collections.abc import Iterable, Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from .errors import FlightSmcError, OutputError

__all__ = [
    "expect",
    "MAX_JSON_BYTES",
    "MAX_JSON_DEPTH",
    "plain_name",
    "confined",
    "remove_tree",
    "check_output_file",
    "check_output_dir",
    "atomic_path",
    "atomic_write",
    "NON_FINITE_JSON",
    "json_number",
    "to_jsonable",
    "json_text",
    "write_json",
    "StagedOutputs",
    "read_json",
    "parse_json",
    "number",
    "integer",
    "check_keys",
    "cli_number",
    "controller_frames",
    "FolderLock",
]

#: Largest JSON file read (bytes): a design or triple is kilobytes; a campaign's trims or designs megabytes.
MAX_JSON_BYTES = 256 * 2**20
#: Deepest nesting of JSON arrays and objects accepted (flightsmc's own files nest at most ~8 deep).
MAX_JSON_DEPTH = 64

_NAME = re.compile(r"[A-Za-z0-9_][A-Za-z0-9_.+-]{0,127}")


# ---------------------------------------------------------------------------------------------
# Paths
# ---------------------------------------------------------------------------------------------

def plain_name(text: Any, what: str, error: type[FlightSmcError] = OutputError) -> str:
    """``text`` if it is a plain name: 1-128 letters, digits, ``_ . + -``, not starting with ``.``
    or ``-`` and not ``..`` anywhere, so that it names one entry of a folder and nothing else.

    Raises
    ------
    error
        Naming ``what``, the value and the rule.
    """
    if not isinstance(text, str) or not _NAME.fullmatch(text) or ".." in text:
        raise error(f"{what} must be a plain name (letters, digits, '_', '.', '+', '-'; no '/', no '..', at most "
                    f"128 characters), got {text!r}")
    return text


def confined(root: str | Path, *parts: str, what: str = "path",
             error: type[FlightSmcError] = OutputError) -> Path:
    """``root / parts...`` after checking that it resolves inside ``root`` (links followed).

    Raises
    ------
    error
        If a part is absolute or climbs out, or a link leads outside ``root``.
    """
    base = Path(root).resolve()
    target = base.joinpath(*parts)
    resolved = target.resolve()
    if any(Path(p).is_absolute() for p in parts) or not resolved.is_relative_to(base):
        raise error(f"{what} {'/'.join(parts)!r} leads outside {base} (to {resolved}); refusing to use it")
    return target


def remove_tree(path: str | Path, root: str | Path, *, what: str = "folder") -> None:
    """Delete the folder ``path``, which must lie strictly inside ``root`` and not be a link.

    Raises
    ------
    OutputError
        If ``path`` is ``root`` itself, outside it, or a symbolic link.
    """
    path, base = Path(path), Path(root).resolve()
    if path.is_symlink():
        raise OutputError(f"{what} {path} is a symbolic link; refusing to delete through it")
    resolved = path.resolve()
    if resolved == base or not resolved.is_relative_to(base):
        raise OutputError(f"{what} {path} is not inside {base}; refusing to delete it")
    if resolved.exists():
        shutil.rmtree(resolved)


# ---------------------------------------------------------------------------------------------
# Writes
# ---------------------------------------------------------------------------------------------

def check_output_file(path: str | Path, option: str = "output", *, parents: bool = False) -> Path:
    """Refuse, before any work, an output file that cannot be written.

    Parameters
    ----------
    path : path
    option : str
        How the user named it (``-o``, ``--metrics`` ...), for the message.
    parents : bool
        Create a missing folder (library callers); the CLI leaves it ``False`` so that a typo in
        a folder name is an error, not a new folder.

    Raises
    ------
    OutputError
        If ``path`` is a directory or not a regular file, or its folder is missing, not a folder
        or not writable.
    """
    path = Path(path)
    if path.is_dir():
        raise OutputError(f"{option} {path}: is a directory; give a file name")
    if path.exists() and not path.is_file():
        raise OutputError(f"{option} {path}: exists and is not a regular file")
    folder = path.parent
    if parents and not folder.exists():
        check_output_dir(folder, option)
    if not folder.exists():
        raise OutputError(f"{option} {path}: the folder {folder} does not exist; create it or choose another")
    if not folder.is_dir():
        raise OutputError(f"{option} {path}: {folder} is not a folder")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: the folder {folder} is not writable; choose another")
    return path


def check_output_dir(path: str | Path, option: str = "output folder") -> Path:
    """Create the output folder ``path`` (and its parents) if missing and check it is writable.

    Raises
    ------
    OutputError
        If it is a file, cannot be created or is not writable.
    """
    path = Path(path)
    if path.exists() and not path.is_dir():
        raise OutputError(f"{option} {path}: exists and is not a folder")
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise OutputError(f"{option} {path}: cannot create the folder ({exc.strerror}); choose a writable "
                          "location") from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"{option} {path}: the folder is not writable; choose another")
    return path


def _temporary_beside(path: Path) -> Path:
    # The target's suffix is kept last, for writers that look at it (.rrd, .json).
    return path.parent / f".{path.stem}.{os.getpid()}-{uuid.uuid4().hex[:8]}.tmp{path.suffix}"


def _fsync(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextmanager
def atomic_path(path: str | Path, option: str = "output", *, parents: bool = False) -> Iterator[Path]:
    """A temporary path beside ``path`` to write to; renamed over ``path`` when the block ends
    without an exception, deleted otherwise (so a failed write leaves nothing behind)::

        with atomic_path(out) as tmp:
            write_recording(tmp, record)

    Raises
    ------
    OutputError
        From :func:`check_output_file`, or when the write or the rename fails (an ``OSError``).
    """
    path = check_output_file(path, option, parents=parents)
    tmp = _temporary_beside(path)
    try:
        yield tmp
        _fsync(tmp)
        os.replace(tmp, path)
    except OSError as exc:
        raise OutputError(f"{option} {path}: cannot write ({exc.strerror or exc})") from None
    finally:
        if tmp.exists():
            try:
                tmp.unlink()
            except OSError:
                pass


def atomic_write(path: str | Path, data: str | bytes, option: str = "output", *, parents: bool = False) -> Path:
    """Write ``data`` (text is UTF-8) to ``path`` atomically (:func:`atomic_path`); returns ``path``."""
    with atomic_path(path, option, parents=parents) as tmp:
        tmp.write_bytes(data.encode() if isinstance(data, str) else data)
    return Path(path)


#: Non-finite floats in flightsmc's JSON files: these strings, so that every file is strict JSON
#: (``allow_nan=False``) and reads back to the same floats, sign included.
NON_FINITE_JSON = {"inf": math.inf, "-inf": -math.inf, "nan": math.nan}


def json_number(v: float) -> float | str:
    """``v`` as written to JSON: the float itself, or ``"inf"``, ``"-inf"``, ``"nan"``."""
    if math.isfinite(v):
        return v
    return "nan" if math.isnan(v) else ("inf" if v > 0 else "-inf")


def to_jsonable(value: Any) -> Any:
    """``value`` ready for strict JSON: numpy arrays and scalars as lists and numbers, complex numbers
    as ``[re, im]`` pairs, non-finite floats as :data:`NON_FINITE_JSON` strings, objects with
    ``to_dict()`` as their dicts."""
    if isinstance(value, Mapping):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        if np.iscomplexobj(value):
            return [[float(v.real), float(v.imag)] for v in value.ravel()]
        return to_jsonable(value.tolist())
    if isinstance(value, (complex, np.complexfloating)):
        return [float(value.real), float(value.imag)]
    if isinstance(value, np.generic):
        return to_jsonable(value.item())
    if isinstance(value, float):
        return json_number(value)
    if hasattr(value, "to_dict"):
        return to_jsonable(value.to_dict())
    return value


def json_text(value: Any, *, indent: int | None = 1) -> str:
    """``value`` (:func:`to_jsonable`) as strict JSON text ending in a newline (one line with ``indent=None``)."""
    return json.dumps(to_jsonable(value), indent=indent, allow_nan=False) + "\n"


def write_json(path: str | Path, value: Any, option: str = "output", *, parents: bool = False) -> Path:
    """Write ``value`` as a strict JSON file (:func:`json_text`), atomically (:func:`atomic_write`)."""
    return atomic_write(path, json_text(value), option, parents=parents)


class StagedOutputs:
    """Several output files written all or none: each is written to a temporary file beside its
    target (:meth:`path`), and all are renamed into place by :meth:`commit` (the ``with`` block's
    end); on an exception every temporary file is deleted and no target is touched::

        with StagedOutputs() as out:
            paths = out.reserve(args.metrics, "--metrics"), out.reserve(args.rrd, "--rrd")  # checked now
            ... work ...
            write_recording(out.path(args.rrd), record)
            out.write(args.metrics, text)
    """

    def __init__(self) -> None:
        self._staged: dict[Path, tuple[Path, str]] = {}

    def reserve(self, target: str | Path | None, option: str = "output", *, parents: bool = False) -> Path | None:
        """Check ``target`` (:func:`check_output_file`) before the work; ``None`` passes through."""
        if target is None:
            return None
        target = check_output_file(target, option, parents=parents)
        key = target.resolve()
        if key in self._staged:
            raise OutputError(f"{option} {target}: the same file is given for two outputs")
        self._staged[key] = (_temporary_beside(target), option)
        return target

    def path(self, target: str | Path) -> Path:
        """The temporary path to write ``target``'s content to (reserving it if needed)."""
        key = Path(target).resolve()
        if key not in self._staged:
            self.reserve(target)
        return self._staged[key][0]

    def write(self, target: str | Path, data: str | bytes) -> None:
        """Stage ``data`` for ``target``."""
        tmp = self.path(target)
        try:
            tmp.write_bytes(data.encode() if isinstance(data, str) else data)
        except OSError as exc:
            raise OutputError(f"{self._staged[Path(target).resolve()][1]} {target}: cannot write "
                              f"({exc.strerror or exc})") from None

    def commit(self) -> None:
        """Rename every staged file into place (targets never written are skipped)."""
        for target, (tmp, option) in self._staged.items():
            if not tmp.exists():
                continue
            try:
                _fsync(tmp)
                os.replace(tmp, target)
            except OSError as exc:
                raise OutputError(f"{option} {target}: cannot write ({exc.strerror or exc})") from None

    def discard(self) -> None:
        """Delete every staged temporary file."""
        for tmp, _ in self._staged.values():
            try:
                tmp.unlink(missing_ok=True)
            except OSError:
                pass

    def __enter__(self) -> StagedOutputs:
        return self

    def __exit__(self, kind: Any, exc: Any, tb: Any) -> None:
        try:
            if kind is None:
                self.commit()
        finally:
            self.discard()


# ---------------------------------------------------------------------------------------------
# Reads
# ---------------------------------------------------------------------------------------------

def _depth_exceeds(data: Any, limit: int) -> bool:
    stack = [(data, 1)]
    while stack:
        value, depth = stack.pop()
        if isinstance(value, dict):
            children: Iterable[Any] = value.values()
        elif isinstance(value, list):
            children = value
        else:
            continue
        if depth > limit:
            return True
        stack.extend((v, depth + 1) for v in children if isinstance(v, (dict, list)))
    return False


def parse_json(text: str, source: str, error: type[FlightSmcError], *, max_depth: int = MAX_JSON_DEPTH) -> Any:
    """``json.loads(text)`` with errors as ``error`` naming ``source``, and nesting bounded by ``max_depth``."""
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise error(f"{source}: not valid JSON (line {exc.lineno}: {exc.msg})") from None
    except RecursionError:
        raise error(f"{source}: JSON nested deeper than {max_depth} levels; not a flightsmc file") from None
    if _depth_exceeds(data, max_depth):
        raise error(f"{source}: JSON nested deeper than {max_depth} levels; not a flightsmc file")
    return data


def read_json(path: str | Path, what: str, error: type[FlightSmcError], *, max_bytes: int = MAX_JSON_BYTES,
              max_depth: int = MAX_JSON_DEPTH) -> Any:
    """Read a JSON file of at most ``max_bytes`` nested at most ``max_depth`` deep.

    Raises
    ------
    error
        On a missing or unreadable file (naming ``what``, e.g. "the design file"), one too large,
        not UTF-8, not JSON or nested too deeply; on a ``path`` that is not a path.
    """
    path = Path(expect(path, (str, os.PathLike), what, error, hint="the path of a JSON file"))
    try:
        size = path.stat().st_size
        if size > max_bytes:
            raise error(f"{path}: {size} bytes is larger than the {max_bytes} bytes accepted for {what}")
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise error(f"{path}: cannot read {what} ({exc.strerror or exc})") from None
    except UnicodeDecodeError:
        raise error(f"{path}: {what} is not UTF-8 text") from None
    return parse_json(text, str(path), error, max_depth=max_depth)


def number(value: Any, name: str, error: type[FlightSmcError], *, lo: float = -math.inf, hi: float = math.inf,
           lo_open: bool = False, hi_open: bool = False) -> float:
    """``value`` as a finite float in the range ``lo`` .. ``hi`` (bounds included unless ``*_open``).

    A boolean, a string or any other type is refused (JSON's ``true`` is not 1).

    Raises
    ------
    error
        Naming ``name`` (line breaks in it escaped: a name may come from a file's keys), the range and the value.
    """
    name = name.replace("\n", "\\n").replace("\r", "\\r")
    ok = isinstance(value, (int, float)) and not isinstance(value, bool)
    try:
        x = float(value) if ok else math.nan  # a huge int overflows
    except OverflowError:
        x, ok = math.nan, False
    if ok and math.isfinite(x):
        ok = (x > lo if lo_open else x >= lo) and (x < hi if hi_open else x <= hi)
    else:
        ok = False
    if not ok:
        raise error(f"{name} must be a finite number {_range_text(lo, hi, lo_open, hi_open)}, got {value!r}")
    return x


def expect(value: Any, kind: type | tuple[type, ...], name: str, error: type[FlightSmcError], *,
           hint: str = "") -> Any:
    """``value`` when it is a ``kind``; otherwise ``error`` naming the argument, what it expected and what came.

    For the library's entry points, so ``design("t.json")`` says ``triple: expected DesignTriple, got the str
    't.json' (load one with ...)`` rather than ``'str' object has no attribute 'A'``. A boolean is not an int
    unless ``kind`` names ``bool``.
    """
    if isinstance(value, kind) and not (isinstance(value, bool) and bool not in _kinds(kind)):
        return value
    wanted = " or ".join("None" if k is type(None) else k.__name__ for k in _kinds(kind))
    shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
    came = "None" if value is None else f"the {type(value).__name__} {shown}"
    raise error(f"{name}: expected {wanted}, got {came}" + (f" ({hint})" if hint else ""))


def _kinds(kind: type | tuple[type, ...]) -> tuple[type, ...]:
    return kind if isinstance(kind, tuple) else (kind,)


def integer(value: Any, name: str, error: type[FlightSmcError], *, lo: int | None = None,
            hi: int | None = None) -> int:
    """``value`` as an int (not a boolean) with ``lo <= value <= hi``."""
    ok = isinstance(value, int) and not isinstance(value, bool)
    if not ok or (lo is not None and value < lo) or (hi is not None and value > hi):
        span = ("" if lo is None else f">= {lo}") + (" and " if lo is not None and hi is not None else "") + (
            "" if hi is None else f"<= {hi}")
        raise error(f"{name} must be an integer {span}, got {value!r}".rstrip())
    return int(value)


def _range_text(lo: float, hi: float, lo_open: bool, hi_open: bool) -> str:
    parts = []
    if lo > -math.inf:
        parts.append(f"{'>' if lo_open else '>='} {lo:g}")
    if hi < math.inf:
        parts.append(f"{'<' if hi_open else '<='} {hi:g}")
    return " and ".join(parts) if parts else "(not NaN or infinite)"


def check_keys(data: Mapping[str, Any], allowed: Iterable[str], where: str, error: type[FlightSmcError]) -> None:
    """Refuse a key of ``data`` not in ``allowed``, suggesting the nearest allowed key.

    Raises
    ------
    error
        ``"<where>: unknown key 'gian'; did you mean 'gain'? (known: ...)"``.
    """
    allowed = list(allowed)
    unknown = sorted(str(k) for k in data if k not in allowed)
    if unknown:
        key = unknown[0]
        lower = {a.lower(): a for a in allowed}
        near = difflib.get_close_matches(key.lower(), list(lower), n=1, cutoff=0.5)
        hint = f"; did you mean {lower[near[0]]!r}?" if near else ""
        raise error(f"{where}: unknown key {key!r}{hint} (known keys: {', '.join(allowed)})")


_FLOAT_TEXT = re.compile(r"[+-]?(\d+(\.\d*)?|\.\d+)([eE][+-]?\d+)?|[+-]?(inf|infinity|nan)", re.IGNORECASE)
_INT_TEXT = re.compile(r"[+-]?\d+")


def strict_float(text: str) -> float:
    """``float(text)`` for a plain decimal number only: Python's own ``float`` also reads ``1_0`` as 10.

    Raises
    ------
    ValueError
        On anything else (underscores, blanks inside, an empty string).
    """
    if not isinstance(text, str) or not _FLOAT_TEXT.fullmatch(text.strip()):
        raise ValueError(f"not a number: {text!r}")
    return float(text)


def cli_number(*, lo: float = -math.inf, hi: float = math.inf, lo_open: bool = False, hi_open: bool = False,
               integer_only: bool = False) -> Any:
    """An ``argparse`` ``type=`` that accepts a finite number in range (an int with ``integer_only``)."""

    def parse(text: str) -> float | int:
        try:
            if integer_only and not _INT_TEXT.fullmatch(text.strip()):
                raise ValueError(text)
            value: float | int = int(text) if integer_only else strict_float(text)
        except ValueError:
            kind = "an integer" if integer_only else "a number"
            raise argparse.ArgumentTypeError(f"expected {kind} {_range_text(lo, hi, lo_open, hi_open)}, "
                                             f"got {text!r}") from None
        try:
            number(value, "value", FlightSmcError, lo=lo, hi=hi, lo_open=lo_open, hi_open=hi_open)
        except FlightSmcError:
            raise argparse.ArgumentTypeError(f"expected a finite number {_range_text(lo, hi, lo_open, hi_open)}, "
                                             f"got {text!r}") from None
        return value

    parse.__name__ = "integer" if integer_only else "number"
    return parse


def controller_frames(controller_hz: Any, dt_s: float, error: type[FlightSmcError], *,
                      option: str = "controller_hz") -> int:
    """Frames of ``dt_s`` per controller period, 1 / (controller_hz dt_s), which must be a whole number: the law
    runs on a frame, so 100 Hz on a 120 Hz model would fly at 120 Hz (it used to, without a word). A rate
    faster than the frame rate 1/dt or slower than one period in 10^6 frames is refused too.

    Raises
    ------
    error
        Naming the option, the rate and the nearest rates that are whole numbers of frames.
    """
    frame_hz = 1.0 / dt_s
    hz = number(controller_hz, option, error, lo=0.0, lo_open=True)
    if not frame_hz * 1e-6 <= hz <= frame_hz * (1 + 1e-9):
        raise error(f"{option} = {hz:g} Hz: expected a rate between {frame_hz * 1e-6:g} Hz and JSBSim's frame rate "
                    f"1/dt = {frame_hz:g} Hz (the law runs at most once per frame)")
    ratio = frame_hz / hz
    frames = max(1, int(round(ratio)))
    if abs(ratio - frames) > 1e-6 * ratio:
        near = sorted({frame_hz / k for k in (math.floor(ratio), math.ceil(ratio)) if k >= 1}, reverse=True)
        raise error(f"{option} = {hz:g} Hz is not a whole number of JSBSim frames (1/dt = {frame_hz:g} Hz, "
                    f"{ratio:.4g} frames a period): the nearest rates that are: "
                    f"{' or '.join(f'{r:.6g} Hz' for r in near)}")
    return frames


# ---------------------------------------------------------------------------------------------
# Folders in use
# ---------------------------------------------------------------------------------------------

class FolderLock:
    """An exclusive lock on a folder: ``<folder>/.lock``, held with ``fcntl.flock`` while the
    holder runs (the kernel releases it when the process ends, however it ends). The file holds
    the holder's ``host:pid``, start time and command, which a refusal quotes.

    Raises
    ------
    error (on :meth:`acquire`)
        If another process holds the lock: ``"<folder> is in use by host:pid (since ..., ...)"``.
    """

    NAME = ".lock"

    def __init__(self, folder: str | Path, what: str, error: type[FlightSmcError], *, command: str = "") -> None:
        self.folder, self.what, self.error, self.command = Path(folder), what, error, command
        self._fd: int | None = None

    @property
    def path(self) -> Path:
        return self.folder / self.NAME

    def acquire(self) -> FolderLock:
        import fcntl

        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise OutputError(f"{self.folder}: cannot create the lock file {self.path} ({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            try:
                holder = os.pread(fd, 4096, 0).decode(errors="replace").strip() or "another process"
            finally:
                os.close(fd)
            raise self.error(f"{self.folder} is in use by {holder.splitlines()[0]}: {self.what} is already running "
                             "there; wait for it to finish or choose another folder") from None
        stamp = time.strftime("%Y-%m-%d %H:%M:%S")
        text = f"{socket.gethostname()}:{os.getpid()} (since {stamp}{', ' + self.command if self.command else ''})\n"
        os.ftruncate(fd, 0)
        os.pwrite(fd, text.encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is None:
            return
        import fcntl

        try:
            os.ftruncate(self._fd, 0)
            fcntl.flock(self._fd, fcntl.LOCK_UN)
        finally:
            os.close(self._fd)
            self._fd = None

    def __enter__(self) -> FolderLock:
        return self.acquire()

    def __exit__(self, *exc: Any) -> None:
        self.release()
