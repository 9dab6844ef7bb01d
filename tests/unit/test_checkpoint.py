"""Checkpoints: round trip with identical outputs; corrupt or mismatched files are refused."""
import json
import struct

import numpy as np
import pytest
import torch

from intersection_manager.checkpoint import (CheckpointError, NetworkDetector, load_checkpoint, load_detector,
                                             save_checkpoint)
from intersection_manager.models import build_model
from intersection_manager.preprocessing import Preprocessor

torch.set_num_threads(1)
RNG = np.random.default_rng(0)
X = np.cumsum(RNG.normal(0, 0.1, (16, 20, 3)), axis=1)


def saved(tmp_path, kind="gru", L=20, name=None):
    torch.manual_seed(0)
    featurizer = {"gru": "sequence", "lstm": "sequence", "cfc": "sequence", "mlp": "flat"}[kind]
    pre = Preprocessor(featurizer, L=L).fit(X if L == 20 else X[:, :L])
    model = build_model(kind, L=L)
    path = save_checkpoint(tmp_path / (name or f"{kind}.safetensors"), model, kind, {}, pre, "abc123")
    return path, model, pre


def rewrite_metadata(path, out, change):
    """Copy a safetensors file with its json header edited by ``change(header_dict)``."""
    raw = path.read_bytes()
    n = struct.unpack("<Q", raw[:8])[0]
    header = json.loads(raw[8:8 + n])
    change(header)
    new = json.dumps(header).encode()
    out.write_bytes(struct.pack("<Q", len(new)) + new + raw[8 + n:])
    return out


def rewrite_meta(path, out, change):
    """Copy a checkpoint with its MiniCity metadata document edited by ``change(meta_dict)``."""
    def edit(header):
        meta = json.loads(header["__metadata__"]["minicity"])
        change(meta)
        header["__metadata__"]["minicity"] = json.dumps(meta)
    return rewrite_metadata(path, out, edit)


@pytest.mark.parametrize("kind", ["gru", "cfc", "mlp"])
def test_round_trip_gives_identical_outputs(kind, tmp_path):
    path, model, pre = saved(tmp_path, kind)
    original = NetworkDetector(model, pre, kind).predict_proba(X)
    det = load_detector(path)
    np.testing.assert_array_equal(det.predict_proba(X), original)
    assert det.L == 20 and det.rate_hz == 2.0 and det.meta["data_sha256"] == "abc123"
    assert det.predict_proba(X).shape == (16,) and det.predict_proba(X[:0]).shape == (0,)


def test_truncated_file_is_refused(tmp_path):
    path, _, _ = saved(tmp_path)
    cut = tmp_path / "cut.safetensors"
    cut.write_bytes(path.read_bytes()[:-100])
    with pytest.raises(CheckpointError, match="cut.safetensors"):
        load_checkpoint(cut)
    garbage = tmp_path / "garbage.safetensors"
    garbage.write_bytes(b"\x00" * 5)
    with pytest.raises(CheckpointError, match="garbage.safetensors.*truncated or corrupt"):
        load_checkpoint(garbage)


def test_wrong_model_type_is_refused(tmp_path):
    path, _, _ = saved(tmp_path)

    def set_kind(header):
        meta = json.loads(header["__metadata__"]["minicity"])
        meta["kind"] = "transformer"
        header["__metadata__"]["minicity"] = json.dumps(meta)

    bad = rewrite_metadata(path, tmp_path / "bad.safetensors", set_kind)
    with pytest.raises(CheckpointError, match="bad.safetensors: unknown model type 'transformer'"):
        load_checkpoint(bad)


def test_wrong_L_and_version_and_shape_are_refused(tmp_path):
    path, _, _ = saved(tmp_path, "mlp")
    with pytest.raises(CheckpointError, match="L=20 poses, caller uses L=30"):
        load_detector(path, expected_L=30)
    with pytest.raises(CheckpointError, match="4.0 Hz"):
        load_detector(path, expected_rate_hz=4.0)

    def edit(field, value):
        def change(header):
            meta = json.loads(header["__metadata__"]["minicity"])
            meta[field] = value
            header["__metadata__"]["minicity"] = json.dumps(meta)
        return change

    v2 = rewrite_metadata(path, tmp_path / "v2.safetensors", edit("version", 2))
    with pytest.raises(CheckpointError, match="v2.safetensors: checkpoint format version 2"):
        load_checkpoint(v2)
    # an MLP for L=10 windows has 30 inputs: its weights cannot go into a 60-input model
    small, _, _ = saved(tmp_path, "mlp", L=10, name="small.safetensors")

    def pretend_L20(header):
        meta = json.loads(header["__metadata__"]["minicity"])
        meta["L"] = 20
        meta["preprocessing"] = Preprocessor("flat", L=20).fit(X).to_dict()
        header["__metadata__"]["minicity"] = json.dumps(meta)

    lying = rewrite_metadata(small, tmp_path / "lying.safetensors", pretend_L20)
    with pytest.raises(CheckpointError, match="lying.safetensors: weights do not match"):
        load_checkpoint(lying)


def test_detector_refuses_wrong_window_shape_and_unknown_names(tmp_path):
    path, _, _ = saved(tmp_path)
    with pytest.raises(ValueError, match="L=20"):
        load_detector(path).predict_proba(np.zeros((3, 19, 3)))
    with pytest.raises(FileNotFoundError, match="no model file or shipped model named 'nope'"):
        load_detector("nope", models_dir=tmp_path)
    assert load_detector("gru", models_dir=tmp_path).name == "FailureNet-GRU"  # lookup by name


def test_non_finite_weights_are_refused(tmp_path):
    """Issue 14 hole 6: NaN weights made every probability NaN, which compares as "safe"."""
    for bad in (float("nan"), float("inf")):
        torch.manual_seed(0)
        pre = Preprocessor("sequence", L=20).fit(X)
        model = build_model("gru", L=20)
        with torch.no_grad():
            next(model.parameters()).view(-1)[3] = bad
        path = save_checkpoint(tmp_path / "poisoned.safetensors", model, "gru", {}, pre, "abc123")
        with pytest.raises(CheckpointError, match="poisoned.safetensors.*non-finite"):
            load_detector(path)


def test_non_finite_statistics_are_refused(tmp_path):
    path, _, _ = saved(tmp_path)
    bad = rewrite_meta(path, tmp_path / "nan_stats.safetensors",
                       lambda meta: meta["preprocessing"]["std"].__setitem__(0, float("nan")))
    with pytest.raises(CheckpointError, match="nan_stats.safetensors.*finite"):
        load_checkpoint(bad)


def test_unknown_architecture_key_is_refused(tmp_path):
    path, _, _ = saved(tmp_path)
    bad = rewrite_meta(path, tmp_path / "typo.safetensors",
                       lambda meta: meta.__setitem__("architecture", {"hiden_size": 64}))
    with pytest.raises(CheckpointError, match="typo.safetensors.*unknown architecture key.*hiden_size"):
        load_checkpoint(bad)


def test_shipped_checkpoints_still_load():
    from intersection_manager.checkpoint import shipped_model_files

    from intersection_manager.checkpoint import SHIPPED_MODELS_DIR

    files = [p for d in (None, SHIPPED_MODELS_DIR / "figure8") for p in shipped_model_files(d) if p.suffix == ".safetensors"]
    assert len(files) == 12, files     # six networks shipped, six figure-eight ones
    for p in files:
        det = load_detector(p)
        assert np.isfinite(det.predict_proba(X)).all()
