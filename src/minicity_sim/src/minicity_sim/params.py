"""Loading a parameter dataclass from its yaml: unknown keys are errors naming the file, missing
keys keep the dataclass defaults, and the class's own ``validate(source)`` checks the values."""
from dataclasses import fields
from pathlib import Path

import yaml


def load_params_yaml(cls, path: Path, what: str):
    """An instance of dataclass ``cls`` from the yaml at ``path`` (``what`` names it in errors)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} file not found: {path}")
    with open(path) as f:
        doc = yaml.safe_load(f) or {}
    if not isinstance(doc, dict):
        raise ValueError(f"{path}: expected a mapping")
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(doc) - known)
    if unknown:
        raise ValueError(f"{path}: unknown key(s) {unknown}; known: {sorted(known)}")
    params = cls.__new__(cls)
    for f in fields(cls):
        setattr(params, f.name, doc.get(f.name, f.default))
    params.validate(str(path))
    return params
