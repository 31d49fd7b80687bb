"""ESN bundles: one or more named modules (reservoir + readout) in one .npz + JSON pair.

Each module's arrays are stored under its name ('<name>.W', '<name>.readout.W', ...) and its
configs in the JSON sidecar; loading rebuilds the weights as stored (`Reservoir.from_arrays`,
`Readout.from_arrays`). The public names here are re-exported by `rcnav.esn.reservoir`.
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rcnav.errors import ConfigError, FileFormatError
from rcnav.esn.readout import Readout
from rcnav.fileio import load_bundle, save_bundle

if TYPE_CHECKING:
    from rcnav.esn.reservoir import Reservoir

ESN_KIND = "rcnav.esn"
#: 2: the sidecar's body hash is required; version 1 files (some without it) are still read.
ESN_FORMAT_VERSION = 2
ESN_LEGACY_VERSIONS = (1,)


_MODULE_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]*$")


def save_modules(
    path: str | Path,
    modules: Mapping[str, tuple[Reservoir, Readout]],
    extra_meta: Mapping[str, Any] | None = None,
) -> Path:
    """Save named (reservoir, readout) modules to one bundle; arrays are '<name>.W', ..."""
    if not modules:
        raise ConfigError("no modules to save")
    arrays: dict[str, np.ndarray] = {}
    meta_modules: dict[str, Any] = {}
    for name, (res, ro) in modules.items():
        if not _MODULE_NAME.match(name):
            raise ConfigError(f"module name must match {_MODULE_NAME.pattern}, got {name!r}")
        if ro.n_features != res.n_units:
            raise ConfigError(
                f"module {name!r}: readout has {ro.n_features} features, reservoir "
                f"{res.n_units} units"
            )
        arrays.update(res.to_arrays(f"{name}."))
        arrays.update(ro.to_arrays(f"{name}.readout."))
        meta_modules[name] = {"reservoir": res.to_meta(), "readout": ro.to_meta()}
    meta = {"modules": meta_modules, "extra": dict(extra_meta or {})}
    return save_bundle(path, ESN_KIND, ESN_FORMAT_VERSION, arrays, meta)


def load_modules(
    path: str | Path,
) -> tuple[dict[str, tuple[Reservoir, Readout]], dict[str, Any]]:
    """Load a bundle from `save_modules`: ({name: (reservoir, readout)}, extra_meta)."""
    # imported here, not above: rcnav.esn.reservoir imports this module to re-export its names
    from rcnav.esn.reservoir import Reservoir

    arrays, meta = load_bundle(path, ESN_KIND, ESN_FORMAT_VERSION, legacy=ESN_LEGACY_VERSIONS)
    src = str(path)
    modules_meta = meta.get("modules")
    if not isinstance(modules_meta, dict) or not modules_meta:
        raise FileFormatError(f"{src}: field 'modules' is missing or empty")
    out: dict[str, tuple[Reservoir, Readout]] = {}
    for name, m in modules_meta.items():
        if not isinstance(m, dict) or not isinstance(m.get("reservoir"), dict):
            raise FileFormatError(f"{src}: field 'modules.{name}.reservoir' is missing")
        if not isinstance(m.get("readout"), dict):
            raise FileFormatError(f"{src}: field 'modules.{name}.readout' is missing")
        res = Reservoir.from_arrays(arrays, m["reservoir"], f"{name}.", f"{src} [{name}]")
        ro = Readout.from_arrays(arrays, m["readout"], f"{name}.readout.", f"{src} [{name}]")
        if ro.n_features != res.n_units:
            raise FileFormatError(
                f"{src} [{name}]: readout has {ro.n_features} features, reservoir "
                f"{res.n_units} units"
            )
        out[name] = (res, ro)
    extra = meta.get("extra", {})
    if not isinstance(extra, dict):
        raise FileFormatError(f"{src}: field 'extra' must be a JSON object")
    return out, extra
