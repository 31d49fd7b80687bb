"""Atomic `.npz` + JSON sidecar bundles (no pickle) for datasets and models."""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from rcnav.errors import ConfigError, FileFormatError

_HEADER = ("kind", "format_version", "npz_sha256", "meta_sha256")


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


def atomic_write_bytes(path: str | Path, data: bytes) -> None:
    """Write `data` to `path` through a temporary file and a rename."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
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
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp.npz")
    os.close(fd)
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
        fd, sidecar_tmp = tempfile.mkstemp(
            dir=path.parent, prefix=f".{sidecar.name}.", suffix=".tmp"
        )
        os.close(fd)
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


def load_bundle(
    path: str | Path, kind: str, version: int | tuple[int, ...], required: tuple[str, ...] = ()
) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
    """Load a bundle written by `save_bundle`, checking kind, version, hash and required arrays.

    `path` names the `.npz`; without that suffix it gets it, as in `save_bundle`. `version`: the
    format version, or the versions, this rcnav reads.
    """
    versions = (version,) if isinstance(version, int) else tuple(version)
    path = npz_path(path)
    sidecar = sidecar_path(path)
    if not path.is_file():
        raise FileFormatError(f"{path}: file not found")
    if not sidecar.is_file():
        raise FileFormatError(f"{sidecar}: JSON sidecar not found (needed beside {path.name})")
    try:
        meta = json.loads(sidecar.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise FileFormatError(f"{sidecar}: not valid JSON ({e})") from None
    if not isinstance(meta, dict):
        raise FileFormatError(f"{sidecar}: top level must be a JSON object")
    if meta.get("kind") != kind:
        raise FileFormatError(f"{sidecar}: field 'kind' is {meta.get('kind')!r}, expected {kind!r}")
    if meta.get("format_version") not in versions:
        raise FileFormatError(
            f"{sidecar}: field 'format_version' is {meta.get('format_version')!r}, "
            f"this rcnav reads version {' or '.join(map(str, versions))}"
        )
    if meta.get("npz_sha256") != file_sha256(path):
        raise FileFormatError(
            f"{path}: contents do not match 'npz_sha256' in {sidecar.name} "
            "(corrupt or replaced file)"
        )
    # (sidecars written before the body had a hash of its own have none to check)
    if "meta_sha256" in meta and meta["meta_sha256"] != _meta_sha256(
        {k: v for k, v in meta.items() if k not in _HEADER}
    ):
        raise FileFormatError(
            f"{sidecar}: contents do not match its field 'meta_sha256' (the sidecar was edited "
            "or damaged; its configuration no longer describes the arrays)"
        )
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
    except Exception as e:  # zipfile, zlib, and numpy's header parser all raise their own types
        raise FileFormatError(f"{path}: cannot read npz ({e})") from None
    missing = [k for k in required if k not in arrays]
    if missing:
        raise FileFormatError(f"{path}: missing array(s) {', '.join(missing)}")
    return arrays, meta
