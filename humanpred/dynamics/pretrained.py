"""The pretrained models of the repository's ``models/pretrained`` (installed as the package data
``humanpred.models``) and the one resolver that turns what a user gives as a model (a file path or a
pretrained model's name) into a file.

Every model-loading path (:meth:`humanpred.dynamics.gp.GPDynamics.load`, hence ``humanpred predict``,
``evaluate --model``, ``stream`` and :class:`humanpred.online.OnlinePredictor`) goes through
:func:`resolve_model`: an existing file of the given name wins; otherwise a pretrained model's name gives its
packaged file; otherwise ModelFileError lists the pretrained names. When a pretrained model's name was given,
a :class:`PretrainedModelNotice` (a UserWarning: the command line prints it as one line) says which was used.

Each pretrained model ``<name>.npz`` has a model card ``<name>.md`` and a manifest ``<name>.json`` (the recipe:
the data, the preset, the hash of the training windows and the predictions on 10 windows that CI checks;
benchmarks/build_pretrained.py writes all three).
"""

from __future__ import annotations

import json
import os
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from humanpred.errors import ModelFileError

__all__ = ["PRETRAINED_FOLDER", "PretrainedModel", "PretrainedModelNotice", "pretrained_dir", "pretrained_models",
           "resolve_model"]

#: The pretrained models' folder inside ``models/`` (the package ``humanpred.models``).
PRETRAINED_FOLDER = "pretrained"


def pretrained_dir() -> Path:
    """The folder of the pretrained models: ``models/pretrained`` of the source tree this humanpred was imported
    from (beside its ``humanpred/`` folder), else the installed package data ``humanpred.models``."""
    import humanpred

    checkout = Path(humanpred.__file__).resolve().parents[1] / "models"
    if (checkout / "upper_body.urdf").is_file():
        return checkout / PRETRAINED_FOLDER
    from importlib.resources import files

    return Path(str(files("humanpred.models"))) / PRETRAINED_FOLDER


class PretrainedModelNotice(UserWarning):
    """Says which model a pretrained model's name resolved to (the packaged file, or a file of that name)."""


@dataclass(frozen=True)
class PretrainedModel:
    """One packaged model: its name, file, model card and manifest (the recipe it was built by)."""

    name: str
    path: Path
    card: Path
    manifest: dict[str, Any]

    @property
    def summary(self) -> str:
        """One line: representation, preset, data and size."""
        m = self.manifest
        size_mb = self.path.stat().st_size / 2**20
        return (f"{m.get('representation', '?')}, preset {m.get('preset', '?')}, {m.get('n_windows', '?')} windows "
                f"of {m.get('data', '?')}, {size_mb:.1f} MB")


def _model_files(folder: str | os.PathLike[str] | None = None) -> dict[str, Path]:
    """{name: file} of the models in ``folder`` (default :func:`pretrained_dir`), without reading their manifests."""
    root = Path(folder) if folder is not None else pretrained_dir()
    return {path.stem: path for path in sorted(root.glob("*.npz"))} if root.is_dir() else {}


def pretrained_models(folder: str | os.PathLike[str] | None = None) -> dict[str, PretrainedModel]:
    """{name: PretrainedModel} of the models in ``folder`` (default :func:`pretrained_dir`), by name."""
    out: dict[str, PretrainedModel] = {}
    for path in _model_files(folder).values():
        manifest_file = path.with_suffix(".json")
        try:
            manifest = json.loads(manifest_file.read_text()) if manifest_file.is_file() else {}
        except (OSError, ValueError) as exc:
            raise ModelFileError(f"{manifest_file}: unreadable manifest of a pretrained model ({exc}); reinstall "
                                 "humanpred or rebuild it with benchmarks/build_pretrained.py") from None
        out[path.stem] = PretrainedModel(path.stem, path, path.with_suffix(".md"), manifest)
    return out


def resolve_model(model: str | os.PathLike[str]) -> Path:
    """The model file that ``model`` names: an existing file of that name, else the pretrained model of that
    name (ModelFileError when neither: the message lists the pretrained names)."""
    path = Path(model)
    known = _model_files()  # the names only: every model load comes here, the manifests are not needed
    name = str(model)
    if path.is_file():
        if name in known:
            warnings.warn(f"{name}: using the file {path.resolve()}, not the pretrained model of that name (rename "
                          "the file to use the pretrained one)", PretrainedModelNotice, stacklevel=2)
        return path
    if name in known:
        card = known[name].with_suffix(".md").name
        warnings.warn(f"{name}: using the pretrained model {known[name]} (its card: {card})", PretrainedModelNotice,
                      stacklevel=2)
        return known[name]
    names = ", ".join(known) or "none installed"
    raise ModelFileError(f"{model}: no such file, and no pretrained model of that name (pretrained: {names}; "
                         "`humanpred models` lists them); give a file written by `humanpred fit`")
