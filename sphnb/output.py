"""Run output (one HDF5 file per run plus an XDMF index) and atomic, verified checkpoints.

Run file layout (format "sphnb-run", version 1)::

    /                 attrs: format, format_version, case_toml, dimension, caller metadata
    /frames/000000    attrs: t, step, scalar diagnostics
                      datasets: x, v (N x dim float64), rho, p, m (N float64),
                                kind (N int8), id (N int64), surface (N int8)
    /frames/000001    ...

The XDMF file next to the run file (same stem, ``.xdmf``) is rewritten atomically after
every frame, so ParaView can open a run that was cut off part-way, or one in progress.

Reading a run while it runs
---------------------------
A :class:`RunFile` does not keep the HDF5 file open.  Each frame is written in one short
session -- open ``r+``, write the group and its datasets, flush, close -- and between
frames the file on disk is complete and closed, so readers (``sphnb info/plot/render``,
h5py, ParaView) can open it read-only at any time and see every frame written so far.
Exclusion during the short write uses HDF5's own advisory file lock: the writer holds it
exclusively while it writes one frame, readers hold it shared while they read.  A reader
therefore either opens the file before a frame or after it, never half-way through; a
reader that meets a frame being written at that very moment gets "unable to lock file",
and the readers here (:func:`open_readonly` and everything built on it) retry for up to
``READ_LOCK_WAIT`` seconds.  The XDMF index is rewritten only after the frame's session
is closed, so it only ever lists complete frames.

SWMR was not used: once ``start_swmr_write`` is called no group or dataset may be
created, and format 1 stores every frame as a new group with new datasets; SWMR would
also need ``libver="latest"`` files and readers that open with ``swmr=True``, which
plain ``h5py.File(path, "r")`` and ParaView do not.

Details that make this robust:

* A frame that fails half-way (ENOSPC, ...) is deleted again in the same session before
  the file is closed, so earlier frames stay readable and the next frame reuses its name.
* ``RunFile.create`` builds the new file under a temporary name and renames it into
  place, because HDF5 truncates an existing file *before* it checks the lock: a plain
  ``h5py.File(path, "w")`` would wipe a run that a reader has open.
* The writer waits for readers to let go (they hold the file for milliseconds).  A reader
  that keeps the file open for long (an h5py session left open) must not stop a run: after
  ``WRITE_LOCK_WAIT`` seconds the frame is written without the lock and a RuntimeWarning
  is issued (that reader may then see stale data or errors; the file itself stays
  consistent, as read-only opens never write).  It does so only when every holder is a
  reader (a shared lock; it then keeps one of its own, so no other writer can start): it
  never writes alongside another writer.  While that goes on, later frames wait only
  ``WRITE_LOCK_WAIT_AFTER_FALLBACK`` seconds.
* Tools that open a run file directly should use :func:`open_readonly` rather than a
  plain ``h5py.File(path, "r")``, which does not retry.
* A crash (SIGKILL, power loss) can only hurt the frame being written, not a file held
  open for the whole run; the kernel drops the lock of a dead process.
* With file locking switched off (``HDF5_USE_FILE_LOCKING=FALSE``, or a file system
  without locks) there is no exclusion, and a reader can meet a frame being written.

Checkpoint layout (format "sphnb-checkpoint", version 1): the caller's arrays as root
datasets, the caller's attrs as root attributes, and ``sha256`` over a canonical
serialisation of both (see ``_checkpoint_digest``).
"""
from __future__ import annotations

import contextlib
import errno
import hashlib
import math
import os
import re
import struct
import time
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import h5py
import numpy as np

RUN_FORMAT = "sphnb-run"
RUN_FORMAT_VERSION = 1
CHECKPOINT_FORMAT = "sphnb-checkpoint"
CHECKPOINT_FORMAT_VERSION = 1

#: Frames with t > after_time + TIME_TOLERANCE are dropped by RunFile.open_append.
TIME_TOLERANCE = 1e-12

#: Datasets a frame may hold and the dtype each is stored with.
FRAME_FIELDS = {
    "x": np.dtype(np.float64),
    "v": np.dtype(np.float64),
    "rho": np.dtype(np.float64),
    "p": np.dtype(np.float64),
    "m": np.dtype(np.float64),
    "kind": np.dtype(np.int8),
    "id": np.dtype(np.int64),
    "surface": np.dtype(np.int8),
}
_VECTOR_FIELDS = ("x", "v")
_SCALAR_FIELDS = ("rho", "p", "m", "kind", "id", "surface")
_FRAME_RESERVED_ATTRS = ("t", "step")
_RUN_RESERVED_ATTRS = ("format", "format_version", "case_toml")
_CHECKPOINT_RESERVED_ATTRS = ("format", "format_version", "sha256")
_MAX_ATTR_ARRAY_SIZE = 4096
_FRAME_NAME = re.compile(r"^\d{6}$")
_TEMPORARY_NAME = re.compile(r"\.tmp-\d+$")

#: Seconds a reader retries while another process holds the run file locked for writing.
READ_LOCK_WAIT = 10.0
#: Seconds the writer waits for readers to close the file before writing without the lock.
WRITE_LOCK_WAIT = 10.0
#: The same, for the frames after one that had to be written without the lock.
WRITE_LOCK_WAIT_AFTER_FALLBACK = 0.5
_LOCK_ERRNOS = {errno.EAGAIN, errno.EWOULDBLOCK, errno.EACCES}
_LOCK_MESSAGE_ERRNO = re.compile(r"unable to lock file, errno = (\d+)")


class OutputError(Exception):
    """A run file or checkpoint could not be written, or a run file could not be read."""


class CheckpointError(Exception):
    """A checkpoint was refused on load (missing, corrupt, wrong format or incomplete)."""


def _one_line(text) -> str:
    return " ".join(str(text).split())


def _error(cls, path, message):
    """Build an exception of class ``cls`` whose one-line message starts with ``path``."""
    return cls(f"{path}: {_one_line(message)}")


# --------------------------------------------------------------------------- attributes


def _normalise_attr(key, value, path, *, allow_arrays=True):
    """Convert an attribute value to a python scalar, str or native 1-D numeric array."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str):
        return value
    if allow_arrays and isinstance(value, (list, tuple, np.ndarray)):
        arr = np.asarray(value)
        if arr.ndim != 1 or arr.dtype.kind not in "biuf" or arr.size > _MAX_ATTR_ARRAY_SIZE:
            raise _error(OutputError, path,
                        f"attribute {key!r} must be a small 1-D numeric array, "
                        f"got shape {arr.shape} dtype {arr.dtype}")
        return _native(arr)
    kinds = "str, int, float, bool or a small 1-D array" if allow_arrays else "a scalar"
    raise _error(OutputError, path,
                f"attribute {key!r} has unsupported type {type(value).__name__} (expected {kinds})")


def _normalise_attrs(attrs, path, reserved, *, allow_arrays=True):
    """Validate a caller's attribute dict; returns a new dict of normalised values."""
    result = {}
    for key, value in (attrs or {}).items():
        if not isinstance(key, str) or not key:
            raise _error(OutputError, path, f"attribute name {key!r} is not a non-empty str")
        if key in reserved:
            raise _error(OutputError, path, f"attribute name {key!r} is reserved")
        result[key] = _normalise_attr(key, value, path, allow_arrays=allow_arrays)
    return result


def _from_attr(value):
    """Convert a value read from h5py attributes to a python scalar, str or numpy array."""
    if isinstance(value, bytes):
        return value.decode("utf-8")
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return np.array(value)
    return value


def _native(arr: np.ndarray) -> np.ndarray:
    """C-contiguous copy-if-needed of ``arr`` in native byte order (keeps 0-d arrays 0-d)."""
    arr = np.asarray(arr, order="C")
    if arr.dtype.byteorder not in "=|":
        arr = arr.astype(arr.dtype.newbyteorder("="))
    return arr


# --------------------------------------------------------------------------- file locks


def _is_lock_conflict(exc: BaseException) -> bool:
    """Whether an h5py open failed only because another process holds the file lock."""
    if not isinstance(exc, OSError):
        return False
    message = str(exc)
    if "unable to lock file" not in message:
        return False
    match = _LOCK_MESSAGE_ERRNO.search(message)
    code = int(match.group(1)) if match else exc.errno
    return code in _LOCK_ERRNOS or isinstance(exc, BlockingIOError)


def _open_waiting(path, mode: str, wait: float, max_delay: float = 0.05) -> h5py.File:
    """``h5py.File(path, mode)``, retried for up to ``wait`` seconds on lock conflicts
    (backing off from 1 ms to ``max_delay`` between tries).

    Any other error, or a conflict that outlasts ``wait``, is raised as h5py raised it.
    """
    deadline = time.monotonic() + max(0.0, wait)
    delay = 0.001
    while True:
        try:
            return h5py.File(path, mode)
        except OSError as exc:
            left = deadline - time.monotonic()
            if not _is_lock_conflict(exc) or left <= 0:
                raise
        time.sleep(min(delay, left))
        delay = min(2 * delay, max_delay)


def open_readonly(path, wait: float | None = None) -> h5py.File:
    """Open an HDF5 file read-only (``h5py.File(path, "r")``), retrying for up to ``wait``
    seconds (default ``READ_LOCK_WAIT``) while another process is writing it.

    Use this instead of a plain ``h5py.File(path, "r")`` on a run file that may belong to
    a run in progress.  Errors are h5py's OSError, unchanged.
    """
    return _open_waiting(path, "r", READ_LOCK_WAIT if wait is None else wait)


def _shared_lock(path) -> int | None:
    """Take a shared advisory lock on ``path``, as HDF5 readers hold (HDF5 locks with
    flock(2)); returns its file descriptor, or None when an exclusive lock (a writer) is
    in the way, or where there is no flock to tell readers from writers.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        return None
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


# --------------------------------------------------------------------------- run file


@dataclass(frozen=True)
class _FrameInfo:
    """What the XDMF index needs to know about one frame."""

    name: str
    t: float
    step: int
    fields: dict  # dataset name -> (dtype, shape)


def _describe_frame(name: str, group: h5py.Group) -> _FrameInfo:
    fields = {key: (obj.dtype, obj.shape) for key, obj in group.items()
              if isinstance(obj, h5py.Dataset)}
    return _FrameInfo(name, float(group.attrs["t"]), int(group.attrs["step"]), fields)


def _frame_names(frames: h5py.Group) -> list[str]:
    return sorted(name for name in frames if _FRAME_NAME.match(name))


def _check_run_format(f: h5py.File, path) -> None:
    fmt = _from_attr(f.attrs.get("format"))
    if fmt != RUN_FORMAT:
        raise _error(OutputError, path, f"not a sphnb run file (format {fmt!r})")
    version = _from_attr(f.attrs.get("format_version"))
    if not isinstance(version, int) or not 1 <= version <= RUN_FORMAT_VERSION:
        raise _error(OutputError, path,
                    f"unsupported run file format_version {version!r} "
                    f"(this sphnb reads up to {RUN_FORMAT_VERSION})")
    if not isinstance(f.get("frames"), h5py.Group):
        raise _error(OutputError, path, "run file has no /frames group")


class RunFile:
    """A run file being written. Build with ``RunFile.create`` or ``RunFile.open_append``.

    The HDF5 file is opened only while a frame is written (see the module docstring), so
    the run can be read while it runs.
    """

    def __init__(self, path: Path, dim: int, frames: list[_FrameInfo]):
        self._path = path
        self._dim = dim
        self._frames = frames
        self._closed = False
        self._write_wait = WRITE_LOCK_WAIT

    # construction -------------------------------------------------------------------

    @classmethod
    def create(cls, path, *, case_toml: str, dim: int, attrs: dict | None = None) -> "RunFile":
        """Create (or replace) a run file; its parent directory must exist.

        The new file is written under a temporary name and renamed into place, so a reader
        of an earlier run at ``path`` is not disturbed and never sees a partial file.
        """
        path = Path(path)
        if dim not in (2, 3):
            raise _error(OutputError, path, f"cannot create run file: dim must be 2 or 3, got {dim!r}")
        if not isinstance(case_toml, str):
            raise _error(OutputError, path, "cannot create run file: case_toml must be a str")
        root_attrs = _normalise_attrs(attrs, path, _RUN_RESERVED_ATTRS)
        if root_attrs.setdefault("dimension", dim) != dim:
            raise _error(OutputError, path,
                        f"cannot create run file: attrs['dimension']={root_attrs['dimension']!r} "
                        f"contradicts dim={dim}")
        if not path.parent.is_dir():
            raise _error(OutputError, path,
                        f"cannot create run file: directory {path.parent} does not exist")
        tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
        try:
            with h5py.File(tmp, "w") as h5file:
                h5file.attrs["format"] = RUN_FORMAT
                h5file.attrs["format_version"] = RUN_FORMAT_VERSION
                h5file.attrs["case_toml"] = case_toml
                for key, value in root_attrs.items():
                    h5file.attrs[key] = value
                h5file.create_group("frames")
            os.replace(tmp, path)
        except Exception as exc:
            _remove_quietly(tmp)
            raise _error(OutputError, path, f"cannot create run file: {exc}") from exc
        run = cls(path, dim, [])
        run._write_index()
        return run

    @classmethod
    def open_append(cls, path, *, after_time: float) -> "RunFile":
        """Reopen a run file to continue a resumed run.

        Frames with ``t > after_time + TIME_TOLERANCE`` (written after the checkpoint
        being resumed) are deleted; the rest are kept with consecutive names.
        """
        path = Path(path)
        if not path.is_file():
            raise _error(OutputError, path, "cannot append: no such run file")
        run = cls(path, 2, [])
        with run._write_session("cannot append") as h5file:
            try:
                _check_run_format(h5file, path)
                frames_group = h5file["frames"]
                kept = []
                for name in _frame_names(frames_group):
                    if float(frames_group[name].attrs["t"]) > after_time + TIME_TOLERANCE:
                        del frames_group[name]
                    else:
                        kept.append(name)
                infos = []
                for index, name in enumerate(kept):
                    wanted = f"{index:06d}"
                    if name != wanted:
                        frames_group.move(name, wanted)
                    infos.append(_describe_frame(wanted, frames_group[wanted]))
                dim = _from_attr(h5file.attrs.get("dimension"))
                if dim not in (2, 3):
                    dim = infos[0].fields["x"][1][1] if infos else 2
                h5file.flush()
            except OutputError:
                raise
            except Exception as exc:
                raise _error(OutputError, path, f"cannot append: {exc}") from exc
        run._dim = int(dim)
        run._frames = infos
        run._write_index()
        return run

    def _open_for_writing(self, action: str) -> tuple[h5py.File, int | None]:
        """Open the run file ``r+`` for one write session, waiting for readers to let go.

        Returns the file and, when the session goes ahead without the HDF5 lock, the
        descriptor of a shared lock of our own (to be closed after the session).  Without
        the lock it only goes ahead when every holder is a reader (holds a shared lock),
        and the shared lock it keeps meanwhile stops any other writer from starting.
        """
        guard = None
        try:
            try:
                h5file = _open_waiting(self._path, "r+", self._write_wait, max_delay=0.01)
            except OSError as exc:
                if not _is_lock_conflict(exc):
                    raise
                guard = _shared_lock(self._path)
                if guard is None:  # another writer holds it
                    raise
                try:
                    h5file = h5py.File(self._path, "r+", locking=False)
                except (TypeError, ValueError):  # an HDF5 too old to open without the lock
                    raise exc from None
                warnings.warn(
                    f"{self._path}: another process has kept the run file open for more than "
                    f"{self._write_wait:g} s; writing without the HDF5 file lock "
                    f"(that reader may see stale data or errors)", RuntimeWarning, stacklevel=4)
                self._write_wait = WRITE_LOCK_WAIT_AFTER_FALLBACK
            else:
                self._write_wait = WRITE_LOCK_WAIT
        except OSError as exc:
            if guard is not None:
                os.close(guard)
            what = ("locked by another process writing it" if _is_lock_conflict(exc)
                    else "not a readable HDF5 file")
            raise _error(OutputError, self._path, f"{action}: {what}: {exc}") from exc
        return h5file, guard

    @contextlib.contextmanager
    def _write_session(self, action: str):
        """One write session: open ``r+``, yield the file, close it (which flushes)."""
        h5file, guard = self._open_for_writing(action)
        try:
            try:
                yield h5file
            except BaseException:
                with contextlib.suppress(Exception):
                    h5file.close()
                raise
            try:
                h5file.close()
            except Exception as exc:
                raise _error(OutputError, self._path, f"{action}: {exc}") from exc
        finally:
            if guard is not None:
                os.close(guard)

    # properties ---------------------------------------------------------------------

    @property
    def path(self) -> Path:
        """Path of the HDF5 run file."""
        return self._path

    @property
    def xdmf_path(self) -> Path:
        """Path of the XDMF index kept next to the run file."""
        return self._path.with_suffix(".xdmf")

    @property
    def dim(self) -> int:
        return self._dim

    @property
    def n_frames(self) -> int:
        return len(self._frames)

    @property
    def closed(self) -> bool:
        return self._closed

    # writing ------------------------------------------------------------------------

    def write_frame(self, *, t: float, step: int, arrays: dict, attrs: dict | None = None) -> str:
        """Append one frame (open, write, flush, close the file), then rewrite the XDMF
        index; returns the frame name.

        A frame that fails half-way is removed again and OutputError is raised; the
        frames before it stay as they were.
        """
        self._require_open()
        try:
            t = float(t)
            step = int(step)
        except (TypeError, ValueError) as exc:
            raise _error(OutputError, self._path, f"cannot write frame: bad t or step: {exc}") from exc
        if not math.isfinite(t):
            raise _error(OutputError, self._path, f"cannot write frame: t={t} is not finite")
        if self._frames and t < self._frames[-1].t - TIME_TOLERANCE:
            raise _error(OutputError, self._path,
                        f"cannot write frame: t={t!r} is earlier than the last frame "
                        f"(t={self._frames[-1].t!r})")
        data = self._checked_frame_arrays(arrays)
        frame_attrs = _normalise_attrs(attrs, self._path, _FRAME_RESERVED_ATTRS, allow_arrays=False)

        name = f"{len(self._frames):06d}"
        with self._write_session(f"cannot write frame {name}") as h5file:
            frames_group = None
            try:
                frames_group = h5file["frames"]
                if name in frames_group:  # left over from a session that could not clean up
                    del frames_group[name]
                group = frames_group.create_group(name)
                _write_group(group, {"t": t, "step": step, **frame_attrs}, data)
                h5file.flush()
            except Exception as exc:
                # roll back in this same session, so the file is closed without the frame
                with contextlib.suppress(Exception):
                    if frames_group is not None and name in frames_group:
                        del frames_group[name]
                raise _error(OutputError, self._path, f"cannot write frame {name}: {exc}") from exc
        fields = {key: (arr.dtype, arr.shape) for key, arr in data.items()}
        self._frames.append(_FrameInfo(name, t, step, fields))
        self._write_index()
        return name

    def _checked_frame_arrays(self, arrays: dict) -> dict:
        """Validate names, dtypes and shapes of a frame's arrays; returns stored-dtype arrays."""
        unknown = sorted(set(arrays) - set(FRAME_FIELDS))
        if unknown:
            raise _error(OutputError, self._path,
                        f"cannot write frame: unknown arrays {unknown} "
                        f"(allowed: {', '.join(FRAME_FIELDS)})")
        if "x" not in arrays:
            raise _error(OutputError, self._path, "cannot write frame: positions 'x' are required")
        data = {}
        for key, value in arrays.items():
            arr = np.asarray(value)
            target = FRAME_FIELDS[key]
            if arr.dtype.kind not in "biuf" or not np.can_cast(arr.dtype, target, "same_kind"):
                raise _error(OutputError, self._path,
                            f"cannot write frame: array {key!r} of dtype {arr.dtype} "
                            f"cannot be stored as {target}")
            data[key] = np.asarray(arr, dtype=target, order="C")
        n = data["x"].shape[0] if data["x"].ndim == 2 else -1
        for key, arr in data.items():
            expected = (n, self._dim) if key in _VECTOR_FIELDS else (n,)
            if arr.shape != expected:
                raise _error(OutputError, self._path,
                            f"cannot write frame: array {key!r} has shape {arr.shape}, "
                            f"expected {expected}")
        ids = data.get("id")
        if ids is not None and np.any(ids[1:] <= ids[:-1]):
            raise _error(OutputError, self._path,
                        "cannot write frame: rows must be in strictly increasing 'id' order")
        return data

    def _write_index(self) -> None:
        _write_xdmf_file(self.xdmf_path, self._path, self._frames)

    def flush(self) -> None:
        """Make sure every frame written is on disk.

        Nothing is buffered between frames (each frame is flushed and the file closed as
        it is written), so this only checks that the run file is not closed.
        """
        self._require_open()

    def close(self) -> None:
        """Close the run file (idempotent). The HDF5 file itself is already closed."""
        self._closed = True

    def _require_open(self) -> None:
        if self._closed:
            raise _error(OutputError, self._path, "run file is closed")

    def __enter__(self) -> "RunFile":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def __repr__(self) -> str:
        state = "closed" if self.closed else f"{self.n_frames} frames"
        return f"RunFile({str(self._path)!r}, {state})"


# --------------------------------------------------------------------------- reading


@contextlib.contextmanager
def _open_run(path):
    """Open a run file read-only after checking its format; errors become OutputError.

    While a run in progress writes a frame the file is locked; the open is retried for up
    to ``READ_LOCK_WAIT`` seconds, so readers see the frames written so far.
    """
    path = Path(path)
    if not path.is_file():
        raise _error(OutputError, path, "no such run file")
    try:
        h5file = open_readonly(path)
    except OSError as exc:
        if _is_lock_conflict(exc):
            raise _error(OutputError, path,
                        f"cannot read run file: another process has kept it locked for writing "
                        f"for more than {READ_LOCK_WAIT:g} s: {exc}") from exc
        raise _error(OutputError, path, f"not a readable HDF5 file: {exc}") from exc
    with h5file:
        _check_run_format(h5file, path)
        try:
            yield h5file
        except (OSError, KeyError, RuntimeError) as exc:
            raise _error(OutputError, path, f"cannot read run file: {exc}") from exc


def list_frames(path) -> list[tuple[str, float, int]]:
    """(name, t, step) of every frame of a run file, in frame order."""
    with _open_run(path) as h5file:
        frames_group = h5file["frames"]
        return [(name, float(frames_group[name].attrs["t"]), int(frames_group[name].attrs["step"]))
                for name in _frame_names(frames_group)]


def read_frame(path, name_or_index) -> dict:
    """Arrays of one frame (by name such as "000003" or by index, negative allowed).

    The frame's attributes (t, step, diagnostics) are under the key "attrs".
    """
    with _open_run(path) as h5file:
        frames_group = h5file["frames"]
        names = _frame_names(frames_group)
        if isinstance(name_or_index, (int, np.integer)) and not isinstance(name_or_index, bool):
            try:
                name = names[int(name_or_index)]
            except IndexError:
                raise _error(OutputError, path,
                            f"no frame with index {name_or_index} ({len(names)} frames)") from None
        else:
            name = str(name_or_index)
            if name not in names:
                raise _error(OutputError, path, f"no frame named {name!r}")
        group = frames_group[name]
        result = {key: np.asarray(obj[()]) for key, obj in group.items()
                  if isinstance(obj, h5py.Dataset)}
        result["attrs"] = {key: _from_attr(value) for key, value in group.attrs.items()}
        return result


def read_run_attrs(path) -> dict:
    """Root attributes of a run file (format, format_version, case_toml, metadata)."""
    with _open_run(path) as h5file:
        return {key: _from_attr(value) for key, value in h5file.attrs.items()}


# --------------------------------------------------------------------------- XDMF


def _xdmf_number_type(dtype: np.dtype) -> tuple[str, str]:
    """XDMF (NumberType, Precision) for a numpy dtype."""
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return "Float", str(dtype.itemsize)
    if dtype.kind in "ib":
        return ("Char" if dtype.itemsize == 1 else "Int"), str(dtype.itemsize)
    if dtype.kind == "u":
        return ("UChar" if dtype.itemsize == 1 else "UInt"), str(dtype.itemsize)
    raise ValueError(f"no XDMF number type for dtype {dtype}")


def _hdf_item(parent, h5_ref: str, frame: str, field: str, dtype, shape) -> ET.Element:
    number_type, precision = _xdmf_number_type(dtype)
    item = ET.SubElement(parent, "DataItem", {
        "Dimensions": " ".join(str(s) for s in shape),
        "NumberType": number_type,
        "Precision": precision,
        "Format": "HDF",
    })
    item.text = f"{h5_ref}:/frames/{frame}/{field}"
    return item


def _column_item(parent, h5_ref: str, frame: str, field: str, dtype, shape, column: int):
    """HyperSlab DataItem selecting one column of an (N, k) dataset."""
    n = shape[0]
    slab = ET.SubElement(parent, "DataItem", {
        "ItemType": "HyperSlab", "Dimensions": f"{n} 1", "Type": "HyperSlab"})
    selection = ET.SubElement(slab, "DataItem", {
        "Dimensions": "3 2", "NumberType": "Int", "Format": "XML"})
    selection.text = f"0 {column} 1 1 {n} 1"  # start, stride, count
    _hdf_item(slab, h5_ref, frame, field, dtype, shape)


def _xdmf_text(h5_ref: str, frames: list[_FrameInfo]) -> str:
    """XDMF 2 document: a temporal collection with one Polyvertex grid per frame."""
    root = ET.Element("Xdmf", {"Version": "2.0"})
    domain = ET.SubElement(root, "Domain")
    collection = ET.SubElement(domain, "Grid", {
        "Name": "particles", "GridType": "Collection", "CollectionType": "Temporal"})
    for frame in frames:
        if "x" not in frame.fields:
            continue
        x_dtype, x_shape = frame.fields["x"]
        n, dim = x_shape
        grid = ET.SubElement(collection, "Grid", {"Name": frame.name, "GridType": "Uniform"})
        ET.SubElement(grid, "Time", {"Value": repr(frame.t)})
        ET.SubElement(grid, "Information", {"Name": "step", "Value": str(frame.step)})
        ET.SubElement(grid, "Topology", {
            "TopologyType": "Polyvertex", "NumberOfElements": str(n), "NodesPerElement": "1"})
        geometry = ET.SubElement(grid, "Geometry", {"GeometryType": "XYZ" if dim == 3 else "XY"})
        _hdf_item(geometry, h5_ref, frame.name, "x", x_dtype, x_shape)
        if "v" in frame.fields:
            v_dtype, v_shape = frame.fields["v"]
            if dim == 3:
                attribute = ET.SubElement(grid, "Attribute", {
                    "Name": "v", "AttributeType": "Vector", "Center": "Node"})
                _hdf_item(attribute, h5_ref, frame.name, "v", v_dtype, v_shape)
            else:
                for column, label in enumerate("xyz"[:dim]):
                    attribute = ET.SubElement(grid, "Attribute", {
                        "Name": f"v{label}", "AttributeType": "Scalar", "Center": "Node"})
                    _column_item(attribute, h5_ref, frame.name, "v", v_dtype, v_shape, column)
        for field in _SCALAR_FIELDS:
            if field in frame.fields:
                dtype, shape = frame.fields[field]
                attribute = ET.SubElement(grid, "Attribute", {
                    "Name": field, "AttributeType": "Scalar", "Center": "Node"})
                _hdf_item(attribute, h5_ref, frame.name, field, dtype, shape)
    ET.indent(root)
    return '<?xml version="1.0" ?>\n' + ET.tostring(root, encoding="unicode") + "\n"


def _write_xdmf_file(xdmf_path: Path, h5_path: Path, frames: list[_FrameInfo]) -> None:
    """Write the XDMF index atomically (temp file + os.replace)."""
    h5_ref = Path(os.path.relpath(h5_path.resolve(), xdmf_path.resolve().parent)).as_posix()
    tmp = xdmf_path.with_name(f"{xdmf_path.name}.tmp-{os.getpid()}")
    try:
        tmp.write_text(_xdmf_text(h5_ref, frames), encoding="utf-8")
        os.replace(tmp, xdmf_path)
    except OSError as exc:
        _remove_quietly(tmp)
        raise _error(OutputError, xdmf_path, f"cannot write XDMF index: {exc}") from exc


def write_xdmf(h5_path, xdmf_path=None) -> Path:
    """(Re)write the XDMF index of a run file; default path: same stem, ``.xdmf``.

    Returns the path written. Data paths are referenced relative to the XDMF file.
    """
    h5_path = Path(h5_path)
    xdmf_path = h5_path.with_suffix(".xdmf") if xdmf_path is None else Path(xdmf_path)
    with _open_run(h5_path) as h5file:
        frames_group = h5file["frames"]
        frames = [_describe_frame(name, frames_group[name]) for name in _frame_names(frames_group)]
    _write_xdmf_file(xdmf_path, h5_path, frames)
    return xdmf_path


# --------------------------------------------------------------------------- checkpoints


def _feed(digest, data) -> None:
    """Length-prefixed update, so that concatenated fields cannot be confused."""
    view = memoryview(data).cast("B")
    digest.update(struct.pack("<Q", view.nbytes))
    digest.update(view)


def _attr_repr(value) -> str:
    if isinstance(value, np.ndarray):
        return f"array(dtype={value.dtype.str}, shape={value.shape}, data={value.tobytes().hex()})"
    return repr(value)


def _checkpoint_digest(arrays: dict, attrs: dict) -> str:
    """sha256 hex digest of the arrays (sorted by name: name, dtype.str, shape, raw bytes)
    followed by the attrs (sorted by key: key, repr of value)."""
    digest = hashlib.sha256()
    for name in sorted(arrays):
        arr = _native(arrays[name])
        _feed(digest, name.encode("utf-8"))
        _feed(digest, arr.dtype.str.encode("ascii"))
        _feed(digest, repr(tuple(int(s) for s in arr.shape)).encode("ascii"))
        _feed(digest, arr.reshape(-1).view(np.uint8))
    _feed(digest, b"attrs")
    for key in sorted(attrs):
        _feed(digest, key.encode("utf-8"))
        _feed(digest, _attr_repr(attrs[key]).encode("utf-8"))
    return digest.hexdigest()


def _checkpoint_arrays(arrays: dict, path: Path) -> dict:
    result = {}
    for name, value in arrays.items():
        if not isinstance(name, str) or not name or "/" in name or name in (".", ".."):
            raise _error(OutputError, path, f"cannot write checkpoint: bad array name {name!r}")
        arr = np.asarray(value)
        if arr.dtype.kind not in "biufc":
            raise _error(OutputError, path,
                        f"cannot write checkpoint: array {name!r} has unsupported dtype {arr.dtype}")
        result[name] = _native(arr)
    return result


def _write_group(group, attrs: dict, arrays: dict) -> None:
    """Attributes and one dataset per array into an HDF5 group (or file)."""
    for key, value in attrs.items():
        group.attrs[key] = value
    for key, arr in arrays.items():
        group.create_dataset(key, data=arr)


def _fsync_path(path: Path, *, directory: bool = False) -> None:
    flags = os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0)
    fd = os.open(path, flags)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _remove_quietly(path: Path) -> None:
    with contextlib.suppress(OSError):
        os.unlink(path)


def save_checkpoint(path, arrays: dict, attrs: dict) -> None:
    """Write a checkpoint atomically: temp file in the same directory, fsync, os.replace.

    On any failure the temp file is removed, the previous checkpoint at ``path`` is left
    untouched and OutputError is raised.
    """
    path = Path(path)
    data = _checkpoint_arrays(arrays, path)
    meta = _normalise_attrs(attrs, path, _CHECKPOINT_RESERVED_ATTRS)
    digest = _checkpoint_digest(data, meta)
    tmp = path.with_name(f"{path.name}.tmp-{os.getpid()}")
    try:
        with h5py.File(tmp, "w") as h5file:
            _write_group(h5file, {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_FORMAT_VERSION,
                                  **meta, "sha256": digest}, data)
        _fsync_path(tmp)
        os.replace(tmp, path)
        if os.name == "posix":
            _fsync_path(path.parent if str(path.parent) else Path("."), directory=True)
    except BaseException as exc:
        _remove_quietly(tmp)
        if isinstance(exc, Exception):
            raise _error(OutputError, path, f"cannot write checkpoint: {exc}") from exc
        raise


def load_checkpoint(path, required=()) -> tuple[dict, dict]:
    """Read and verify a checkpoint; returns (arrays, attrs).

    Raises CheckpointError (one line, starting with the path) for a missing, unreadable,
    wrong-format, newer-version, incomplete or corrupt (checksum mismatch) file.
    """
    path = Path(path)
    if not path.exists():
        raise _error(CheckpointError, path, "no such checkpoint file")
    if not path.is_file():
        raise _error(CheckpointError, path, "checkpoint path is not a regular file")
    try:
        h5file = h5py.File(path, "r")
    except OSError as exc:
        raise _error(CheckpointError, path,
                    f"not a readable HDF5 file (truncated or corrupt): {exc}") from exc
    with h5file:
        try:
            fmt = _from_attr(h5file.attrs.get("format"))
            if fmt == RUN_FORMAT:
                raise _error(CheckpointError, path, "is a run file, not a checkpoint")
            if fmt != CHECKPOINT_FORMAT:
                raise _error(CheckpointError, path,
                            f"not a sphnb checkpoint (format {fmt!r}, expected {CHECKPOINT_FORMAT!r})")
            version = _from_attr(h5file.attrs.get("format_version"))
            if not isinstance(version, int) or isinstance(version, bool) or version < 1:
                raise _error(CheckpointError, path, f"unknown checkpoint format_version {version!r}")
            if version > CHECKPOINT_FORMAT_VERSION:
                raise _error(CheckpointError, path,
                            f"checkpoint format_version {version} is newer than this sphnb "
                            f"supports ({CHECKPOINT_FORMAT_VERSION})")
            stored_digest = _from_attr(h5file.attrs.get("sha256"))
            arrays = {name: np.asarray(obj[()]) for name, obj in h5file.items()
                      if isinstance(obj, h5py.Dataset)}
            attrs = {key: _from_attr(value) for key, value in h5file.attrs.items()
                     if key not in _CHECKPOINT_RESERVED_ATTRS}
        except (OSError, KeyError, RuntimeError, ValueError, TypeError) as exc:
            raise _error(CheckpointError, path, f"cannot read checkpoint (corrupt?): {exc}") from exc
    if not isinstance(stored_digest, str):
        raise _error(CheckpointError, path, "checkpoint has no sha256 checksum")
    if _checkpoint_digest(arrays, attrs) != stored_digest:
        raise _error(CheckpointError, path, "checksum mismatch: the file is corrupt")
    missing = [name for name in required if name not in arrays and name not in attrs]
    if missing:
        raise _error(CheckpointError, path, f"checkpoint lacks required entries: {', '.join(missing)}")
    return arrays, attrs


def stale_temporaries(directory) -> list[Path]:
    """Leftover ``*.tmp-<pid>`` files in ``directory`` (from writes that were cut off)."""
    directory = Path(directory)
    return sorted(p for p in directory.iterdir()
                  if _TEMPORARY_NAME.search(p.name) and p.is_file())
