"""Files: atomic writes, the checked npz + JSON header of every humanpred file, and output safety.

One module used by every command, so that all of them protect their inputs the same way:

* :func:`atomic_savez` / :func:`atomic_write_text`: write to a temporary file beside the target, then
  rename, so a failed run never leaves half a file. The file mode follows the umask (as ``open`` would).
* :func:`read_npz_header`: open an npz written by humanpred and check everything before any array is
  used: the ``header`` member is a JSON *object*, ``format`` is the expected one, ``format_version`` is an
  integer in [1, max] (also every nested ``format``/``format_version`` pair the caller names), and no
  member has object dtype (which would need pickle).
* :func:`check_outputs`: before any work, refuse an output that is (or resolves to) an input, two outputs
  that are one file, and an output that cannot be written (read-only folder, a path under a file, a folder
  where a file is expected).
* :class:`OutputBatch`: a command that writes several files writes them under a staging folder and
  replaces all of them at the end, or none; files of an earlier run that this run did not rewrite are named.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import zipfile
import zlib
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

import numpy as np

from humanpred.errors import InputError, ModelFileError

#: in an output folder: the files the last run wrote there
MANIFEST = "humanpred_outputs.json"
#: what reading a member of a damaged npz raises (bad CRC, bad deflate stream, short file, bad .npy header)
NPZ_READ_ERRORS = (zipfile.BadZipFile, zlib.error, OSError, EOFError, ValueError)


# ---- atomic writes ------------------------------------------------------------------------------
def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _atomic(path: Path, write: Any, binary: bool) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, _umask_mode())  # mkstemp makes 0600; a written file follows the umask
        with os.fdopen(fd, "wb" if binary else "w", **({} if binary else {"encoding": "utf-8"})) as fh:
            write(fh)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_savez(path: str | os.PathLike[str], arrays: Mapping[str, np.ndarray]) -> Path:
    """``np.savez_compressed`` to a temporary file beside ``path``, then rename: never a half file."""
    return _atomic(Path(path), lambda fh: np.savez_compressed(fh, **arrays), binary=True)


def atomic_write_text(path: str | os.PathLike[str], text: str) -> Path:
    """Write text to ``path`` through a temporary file and a rename."""
    return _atomic(Path(path), lambda fh: fh.write(text), binary=False)


# ---- reading humanpred npz files ----------------------------------------------------------------
def check_format(header: Any, expected_format: str, max_version: int, where: str) -> None:
    """Raise ModelFileError unless ``header`` is a dict with this ``format`` and an int version in [1, max]."""
    if not isinstance(header, dict):
        raise ModelFileError(f"{where}: the header is a JSON {type(header).__name__}, not an object; "
                             "not a humanpred file")
    if header.get("format") != expected_format:
        raise ModelFileError(f"{where}: holds {header.get('format')!r}, expected {expected_format!r}")
    version = header.get("format_version")
    if isinstance(version, bool) or not isinstance(version, int):
        raise ModelFileError(f"{where}: format_version {version!r} is not an integer; the file is damaged or "
                             "was not written by humanpred")
    if version < 1:
        raise ModelFileError(f"{where}: format_version {version} is not valid (versions start at 1)")
    if version > max_version:
        raise ModelFileError(f"{where}: format version {version} is newer than this humanpred reads "
                             f"({max_version}); upgrade humanpred")


def _member_dtypes(path: Path) -> dict[str, np.dtype]:
    """dtype of every ``.npy`` member of an npz, read from the member headers (no data read)."""
    out: dict[str, np.dtype] = {}
    with zipfile.ZipFile(path) as zf:
        for info in zf.infolist():
            if not info.filename.endswith(".npy"):
                continue
            with zf.open(info) as fh:
                version = np.lib.format.read_magic(fh)
                reader = np.lib.format.read_array_header_1_0 if version == (1, 0) else \
                    np.lib.format.read_array_header_2_0
                _, _, dtype = reader(fh)
            out[info.filename[:-4]] = dtype
    return out


def read_npz_header(
    path: str | os.PathLike[str],
    expected_format: str,
    max_version: int,
    nested: Mapping[str, tuple[str, int]] | None = None,
) -> tuple[dict[str, Any], Any]:
    """Open an npz written by humanpred and check it (see the module docstring).

    ``nested`` maps a header key to the (format, max version) of the sub-header it holds, e.g.
    ``{"gp": ("humanpred.trajectory_gp", 1)}`` inside a dynamics model. Returns (header dict, the open
    NpzFile). Raises ModelFileError naming the file and what is wrong.
    """
    path = Path(path)
    if not path.exists():
        raise ModelFileError(f"{path}: no such file")
    if not path.is_file():
        raise ModelFileError(f"{path}: not a regular file")
    try:
        dtypes = _member_dtypes(path)
    except Exception as exc:  # noqa: BLE001 - any failure here means a bad file
        raise ModelFileError(f"{path}: not a readable humanpred file ({type(exc).__name__}: {exc})") from None
    bad = sorted(k for k, dt in dtypes.items() if dt.hasobject)
    if bad:
        raise ModelFileError(f"{path}: member {bad[0]!r} has object dtype (it would need pickle, which humanpred "
                             "never loads); re-save the file with humanpred")
    if "header" not in dtypes:
        raise ModelFileError(f"{path}: no 'header' member; not a humanpred file")
    if dtypes["header"].kind != "U":
        raise ModelFileError(f"{path}: the 'header' member is {dtypes['header']}, not text; not a humanpred file")
    try:
        z = np.load(path, allow_pickle=False)
        header = json.loads(str(z["header"][()]))
    except Exception as exc:  # noqa: BLE001 - any failure here means a bad file
        raise ModelFileError(f"{path}: not a readable humanpred file ({type(exc).__name__}: {exc})") from None
    try:
        check_format(header, expected_format, max_version, str(path))
        for key, (fmt, version) in (nested or {}).items():
            check_format(header.get(key), fmt, version, f"{path}: header[{key!r}]")
    except ModelFileError:
        z.close()
        raise
    return header, z


# ---- output safety ------------------------------------------------------------------------------
def _same(a: Path, b: Path) -> bool:
    try:
        if a.exists() and b.exists():
            return os.path.samefile(a, b)
    except OSError:
        pass
    return a.resolve() == b.resolve()


def _writable_dir(folder: Path, what: str) -> None:
    """Raise InputError unless ``folder`` exists as a folder we can create files in, or can be made."""
    probe = folder
    while not probe.exists():
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        raise InputError(f"{what}: {probe} is a file, so nothing can be written under it; choose another path")
    try:
        fd, tmp = tempfile.mkstemp(dir=probe, prefix=".humanpred-probe-")
        os.close(fd)
        os.unlink(tmp)
    except OSError as exc:
        raise InputError(f"{what}: cannot write in {probe} ({exc.strerror or exc}); choose a writable path") from None


def check_outputs(
    outputs: Mapping[str, str | os.PathLike[str] | None],
    inputs: Iterable[str | os.PathLike[str] | None] = (),
    folders: Iterable[str] = (),
) -> None:
    """Check every output before any work starts.

    Args:
        outputs: flag name (``"--out"``) -> path (None: not given).
        inputs: paths the command reads (None entries and built-in names that are not paths are fine).
        folders: flag names whose path is an output *folder* (the others are files).

    Raises InputError when an output is (or resolves to, e.g. through a link) an input, two outputs are
    one path, a file output is an existing folder, or an output cannot be written.
    """
    folders = set(folders)
    ins = [Path(p) for p in inputs if p is not None and str(p)]
    seen: list[tuple[str, Path]] = []
    for flag, value in outputs.items():
        if value is None:
            continue
        out = Path(value)
        for inp in ins:
            if _same(out, inp):
                raise InputError(f"{flag} {out} is also an input ({inp}); writing it would destroy the input: "
                                 "choose another output path")
        for other_flag, other in seen:
            if _same(out, other):
                raise InputError(f"{flag} and {other_flag} are the same file ({out}); give them different paths")
        seen.append((flag, out))
        if flag in folders:
            if out.exists() and not out.is_dir():
                raise InputError(f"{flag} {out} is a file; the output is a folder: choose another path")
            _writable_dir(out, f"{flag} {out}")
            continue
        if out.exists() and out.is_dir():
            raise InputError(f"{flag} {out} is a folder; give a file name (e.g. {out / 'out.npz'})")
        if out.exists() and not os.access(out, os.W_OK):
            raise InputError(f"{flag} {out} exists and is read-only; choose another path or make it writable")
        _writable_dir(out.parent if str(out.parent) else Path("."), f"{flag} {out}")


def _inside(path: Path, folder: Path) -> bool:
    try:
        path.resolve().relative_to(folder.resolve())
    except ValueError:
        return False
    return True


class OutputBatch:
    """Several output files replaced all together or not at all.

    ``with OutputBatch(folder) as batch:`` gives, for each output, ``batch.stage(target)``: a temporary path
    beside the target to write instead (``target`` relative to ``folder``, or any path when ``folder`` is
    None). On a clean exit every staged file replaces its target (the old targets are kept aside until all
    renames worked, and put back if one fails); on an exception no target changes. With a ``folder``, the
    files an earlier batch wrote there (recorded in ``MANIFEST``, or named in ``owned``) that this batch did not
    rewrite are removed, so
    the folder never mixes two runs; ``batch.stale`` names them for the caller to report.
    """

    def __init__(self, folder: str | os.PathLike[str] | None = None, owned: Iterable[str] = ()) -> None:
        self.folder = None if folder is None else Path(folder)
        self.owned = list(owned)  # names the command writes in folder: a leftover one is stale too
        self.written: list[Path] = []
        self.stale: list[Path] = []
        self._staged: dict[Path, Path] = {}  # target -> temporary

    def __enter__(self) -> OutputBatch:
        if self.folder is not None:
            self.folder.mkdir(parents=True, exist_ok=True)
        return self

    def stage(self, target: str | os.PathLike[str]) -> Path:
        """The temporary path to write the output ``target`` to during the run."""
        target = Path(target)
        if self.folder is not None and not target.is_absolute():
            target = self.folder / target
        if target not in self._staged:
            target.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(dir=target.parent, prefix=f".{target.stem}.staged-", suffix=target.suffix)
            os.close(fd)
            os.unlink(tmp)  # writers create it (some refuse to overwrite)
            self._staged[target] = Path(tmp)
        return self._staged[target]

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        try:
            if exc_type is None:
                self._commit()
        finally:
            for tmp in self._staged.values():
                if tmp.is_dir():
                    shutil.rmtree(tmp, ignore_errors=True)
                else:
                    tmp.unlink(missing_ok=True)

    def _commit(self) -> None:
        staged = {t: tmp for t, tmp in self._staged.items() if tmp.exists()}
        aside: list[tuple[Path, Path]] = []
        done: list[Path] = []
        try:
            for target, tmp in staged.items():
                if target.exists():
                    keep = target.with_name(f".{target.name}.old-{os.getpid()}")
                    os.replace(target, keep)
                    aside.append((keep, target))
                os.replace(tmp, target)
                done.append(target)
        except BaseException:
            for target in done:
                target.unlink(missing_ok=True)
            for keep, target in aside:
                os.replace(keep, target)
            raise
        for keep, _ in aside:
            keep.unlink(missing_ok=True)
        self.written = list(staged)
        if self.folder is None:
            return
        folder = self.folder.resolve()
        names = [str(t.resolve().relative_to(folder)) for t in staged if _inside(t, folder)]
        self.stale = [self.folder / n for n in dict.fromkeys(self._read_manifest() + self.owned)
                      if n not in names and (self.folder / n).is_file()]
        for p in self.stale:
            p.unlink()
        atomic_write_text(self.folder / MANIFEST, json.dumps({"files": names}, indent=1) + "\n")

    def _read_manifest(self) -> list[str]:
        assert self.folder is not None
        try:
            names = json.loads((self.folder / MANIFEST).read_text(encoding="utf-8"))["files"]
        except (OSError, ValueError, KeyError, TypeError):
            return []
        folder = self.folder.resolve()
        return [n for n in names if isinstance(n, str) and _inside(folder / n, folder)]
