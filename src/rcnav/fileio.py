"""Atomic `.npz` + JSON sidecar bundles (no pickle) for datasets and models."""

from __future__ import annotations

import hashlib
import json
import os
import re
import tempfile
import zipfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from rcnav.errors import ConfigError, FileFormatError

_HEADER = ("kind", "format_version", "npz_sha256", "meta_sha256")
#: Deepest nesting of lists and objects a sidecar may have.
MAX_JSON_DEPTH = 32
#: Integers in a sidecar must be smaller than this in magnitude.
MAX_JSON_INT = 2**63
# rcnav's temporary files: `.{target name}.rcnav-{writer's pid}.{random}.tmp[.npz]`
_TMP_TAG = "rcnav-"
_TMP_NAME = re.compile(r"^\..+\.rcnav-(\d+)\.[^.]+\.tmp(\.npz)?$")


def sidecar_path(path: str | Path) -> Path:
    """The JSON sidecar that belongs to an `.npz` file."""
    return Path(path).with_suffix(".json")


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _meta_sha256(body: dict[str, Any]) -> str:
    """SHA-256 of a sidecar's body (all but its header) as canonical JSON."""
    plain = json.loads(json.dumps(body, default=_json_default))  # as it reads back: str keys
    text = json.dumps(plain, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def _umask_mode() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return 0o666 & ~mask


def _alive(pid: int) -> bool:
    """Whether a process with this id exists (one of another user's counts)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except (PermissionError, OverflowError):
        return pid < 2**31
    return True


def remove_stale_temporaries(directory: str | Path) -> list[Path]:
    """Remove rcnav's temporary files in `directory` whose writing process no longer exists (a
    write killed half-way); returns the removed paths."""
    removed = []
    try:
        entries = list(os.scandir(directory))
    except OSError:
        return removed
    for entry in entries:
        m = _TMP_NAME.match(entry.name)
        if m and int(m.group(1)) != os.getpid() and not _alive(int(m.group(1))):
            try:
                os.unlink(entry.path)
                removed.append(Path(entry.path))
            except OSError:
                pass  # removed by another writer meanwhile, or not ours to remove
    return removed


def _temporary(path: Path, suffix: str) -> str:
    """A new temporary file beside `path`, named after it and this process's id."""
    fd, tmp = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.{_TMP_TAG}{os.getpid()}.", suffix=suffix
    )
    os.close(fd)
    return tmp


@contextmanager
def _writing(path: Path) -> Iterator[None]:
    """Context of writing `path`: stale temporaries beside it removed first, and an OSError
    naming `path` (what the user gave) in place of a temporary file."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        remove_stale_temporaries(path.parent)
        yield
    except OSError as e:
        raise OSError(e.errno, e.strerror or str(e), str(path)) from None


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file and a rename."""
    path = Path(path)
    with _writing(path):
        tmp = _temporary(path, ".tmp")
        try:
            with open(tmp, "wb") as f:
                f.write(data)
            os.chmod(tmp, _umask_mode())
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def npz_path(path: str | Path) -> Path:
    """`path` ending in `.npz` (appended to any other name: `d/e1.seed1` -> `d/e1.seed1.npz`)."""
    path = Path(path)
    return path if path.suffix == ".npz" else path.with_name(path.name + ".npz")


def save_bundle(
    path: str | Path, kind: str, version: int, arrays: dict[str, np.ndarray], meta: dict[str, Any]
) -> Path:
    """Save `arrays` to `path` (.npz, compressed) and `meta` to its JSON sidecar, atomically.

    The sidecar records `kind`, `format_version`, the SHA-256 of the npz and that of its own body
    (`meta` as canonical JSON), so a pair that does not belong together (an interrupted write, a
    copied file) or an edited sidecar is rejected on load.
    """
    if Path(path).is_dir():
        raise ConfigError(f"{path}: is a directory; give the name of the .npz file to write")
    path = npz_path(path)
    with _writing(path):
        tmp = _temporary(path, ".tmp.npz")
        sidecar_tmp = ""
        try:
            np.savez_compressed(tmp, **{k: np.asarray(v) for k, v in arrays.items()})
            body = {k: v for k, v in meta.items() if k not in _HEADER}
            header = {
                "kind": kind,
                "format_version": version,
                "npz_sha256": file_sha256(Path(tmp)),
                "meta_sha256": _meta_sha256(body),
            }
            text = json.dumps({**header, **body}, indent=2, sort_keys=False, default=_json_default)
            sidecar = sidecar_path(path)
            sidecar_tmp = _temporary(sidecar, ".tmp")
            Path(sidecar_tmp).write_text(text)
            os.chmod(tmp, _umask_mode())
            os.chmod(sidecar_tmp, _umask_mode())
            os.replace(tmp, path)
            os.replace(sidecar_tmp, sidecar)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            if sidecar_tmp:
                Path(sidecar_tmp).unlink(missing_ok=True)
            raise
    return path


def atomic_write_json(path: str | Path, obj: Any) -> None:
    """Write `obj` as indented JSON atomically (numpy scalars and arrays allowed)."""
    atomic_write_bytes(path, (json.dumps(obj, indent=2, default=_json_default) + "\n").encode())


def _json_default(obj: Any) -> Any:
    if isinstance(obj, np.integer):
        return int(obj)
    if isinstance(obj, np.floating):
        return float(obj)
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serialisable: {type(obj).__name__}")


def _depth(obj: Any) -> int:
    """Nesting depth of lists and dicts in parsed JSON (0 for a scalar), without recursion."""
    deepest, stack = 0, [(obj, 1)]
    while stack:
        o, d = stack.pop()
        if isinstance(o, dict | list):
            deepest = max(deepest, d)
            stack.extend((v, d + 1) for v in (o.values() if isinstance(o, dict) else o))
    return deepest


def _read_sidecar(sidecar: Path) -> dict[str, Any]:
    """A sidecar's JSON object; FileFormatError naming it if it is none."""

    def integer(text: str) -> int:
        v = int(text) if len(text) < 30 else MAX_JSON_INT
        if abs(v) >= MAX_JSON_INT:
            shown = text if len(text) < 30 else text[:26] + "..."
            raise FileFormatError(f"{sidecar}: integer {shown} too large (limit 2**63)")
        return v

    try:
        meta = json.loads(sidecar.read_text(encoding="utf-8"), parse_int=integer)
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise FileFormatError(f"{sidecar}: not valid JSON ({e})") from None
    except RecursionError:
        meta = deep = MAX_JSON_DEPTH + 1
    else:
        deep = _depth(meta)
    if deep > MAX_JSON_DEPTH:
        raise FileFormatError(
            f"{sidecar}: lists and objects nested more than {MAX_JSON_DEPTH} levels deep"
        )
    if not isinstance(meta, dict):
        raise FileFormatError(f"{sidecar}: top level must be a JSON object")
    return meta


def _check_header(
    meta: dict[str, Any], sidecar: Path, kind: str, version: int, legacy: tuple[int, ...]
) -> None:
    """Kind, format version and body hash of a sidecar (required from the current version on)."""
    if meta.get("kind") != kind:
        raise FileFormatError(
            f"{sidecar}: field 'kind' is {_short(meta.get('kind'))}, expected {kind!r}"
        )
    got = meta.get("format_version")
    if got != version and (isinstance(got, bool) or got not in legacy):
        known = ", ".join(str(v) for v in (*legacy, version))
        raise FileFormatError(
            f"{sidecar}: field 'format_version' is {_short(got)}, this rcnav reads version(s) "
            f"{known}"
        )
    # (sidecars of the versions from before the body had a hash of its own may have none)
    if "meta_sha256" not in meta and got == version:
        raise FileFormatError(
            f"{sidecar}: field 'meta_sha256' is missing (a version {version} sidecar has one; "
            "the sidecar was edited or damaged)"
        )
    if "meta_sha256" in meta and meta["meta_sha256"] != _meta_sha256(
        {k: v for k, v in meta.items() if k not in _HEADER}
    ):
        raise FileFormatError(
            f"{sidecar}: contents do not match its field 'meta_sha256' (the sidecar was edited "
            "or damaged; its configuration no longer describes the arrays)"
        )


def _short(value: Any) -> str:
    """repr of a value from a file, at most 60 characters."""
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _read_npz(path: Path) -> dict[str, np.ndarray]:
    """The arrays of an npz archive; FileFormatError naming it and the array at fault."""
    if not zipfile.is_zipfile(path):
        raise FileFormatError(f"{path}: not an npz archive (not a zip file)")
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile, zlib, and numpy's header parser all raise their own types
        raise FileFormatError(f"{path}: cannot read npz ({e})") from None
    for k, a in arrays.items():
        if a.dtype.kind in "fc" and not np.all(np.isfinite(a)):
            raise FileFormatError(f"{path}: array '{k}' has non-finite values (NaN or inf)")
    return arrays


def load_bundle(
    path: str | Path,
    kind: str,
    version: int,
    required: tuple[str, ...] = (),
    legacy: tuple[int, ...] = (),
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load a bundle written by `save_bundle`, checking kind, version, hashes, that the float
    arrays are finite, and that the required arrays are there.

    `path` names the `.npz`; without that suffix it gets it, as in `save_bundle`. `legacy`: older
    format versions also read, whose sidecars may lack the body hash 'meta_sha256'.
    """
    given = Path(path)
    path = npz_path(given)
    sidecar = sidecar_path(path)
    if not path.is_file():
        also = "" if path == given else f" (nor {path.name})"
        raise FileFormatError(f"{given}: file not found{also}")
    if not sidecar.is_file():
        raise FileFormatError(f"{sidecar}: JSON sidecar not found (needed beside {path.name})")
    meta = _read_sidecar(sidecar)
    _check_header(meta, sidecar, kind, version, legacy)
    if meta.get("npz_sha256") != file_sha256(path):
        raise FileFormatError(
            f"{path}: contents do not match 'npz_sha256' in {sidecar.name} "
            "(corrupt or replaced file)"
        )
    arrays = _read_npz(path)
    missing = [k for k in required if k not in arrays]
    if missing:
        raise FileFormatError(f"{path}: missing array(s) {', '.join(missing)}")
    return arrays, meta


def writable_dir(out: str | Path) -> Path:
    """Create output folder `out` and check that files can be written there, before any work;
    ConfigError if it is a file."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"{out}: exists and is not a directory (--out names the output folder)")
    out.mkdir(parents=True, exist_ok=True)
    fd, probe = tempfile.mkstemp(dir=out, prefix=".rcnav-write-check.")
    os.close(fd)
    os.unlink(probe)
    return out
