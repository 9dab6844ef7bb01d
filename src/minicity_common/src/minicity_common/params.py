"""Loading a parameter dataclass from its yaml: unknown keys are errors naming the file, missing
keys keep the dataclass defaults, and the class's own ``validate(source)`` checks the values.
Used by every SIL and batch-SIL parameter file (vehicle, mocap, lane observation, generate)."""
from dataclasses import fields
from pathlib import Path

import yaml


def load_params_yaml(cls, path: Path, what: str, ignore=(), overrides=None):
    """An instance of dataclass ``cls`` from the yaml at ``path`` (``what`` names it in errors).

    ``ignore``: top-level keys that are documentation only; ``overrides``: values that replace the
    file's (None values are skipped), e.g. from command-line flags.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} file not found: {path}")
    try:
        doc = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as exc:
        raise ValueError(f"{path}: not valid yaml: {exc}") from None
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a mapping")
    doc = {k: v for k, v in doc.items() if k not in ignore}
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; known: {sorted(known)}")
    doc.update({k: v for k, v in (overrides or {}).items() if v is not None})
    params = cls.__new__(cls)
    for f in fields(cls):
        setattr(params, f.name, doc.get(f.name, f.default))
    params.validate(str(path))
    return params
