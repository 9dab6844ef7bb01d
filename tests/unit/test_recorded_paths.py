"""Results, benchmark tables and shipped model metadata never record one machine's absolute path."""
import json
import re

import pytest

from intersection_manager.checkpoint import SHIPPED_MODELS_DIR, read_checkpoint_metadata
from minicity_experiments.ros_session import ROOT
from minicity_learning.recorded_paths import recorded_path

# roots of one machine's file system (ROS topics such as /car1/pose are not paths and do not match)
MACHINE_PATH = re.compile(r"(?<![\w.])/(?:work|root|home|tmp|Users|mnt|var|opt|srv|data|media|private)/[^\s\"'`)]*")


def machine_paths(text: str) -> list:
    found = MACHINE_PATH.findall(text)
    for root in {str(ROOT), str(ROOT.parent)}:
        if root in text:
            found.append(root)
    return found


def shipped_text_files():
    files = [p for p in (ROOT / "results").rglob("*") if p.suffix in (".json", ".md", ".yaml", ".csv", ".txt")]
    files += [p for p in SHIPPED_MODELS_DIR.rglob("*") if p.suffix in (".json", ".yaml")]   # figure8/ too
    files.append(ROOT / "bench" / "RESULTS.md")
    return sorted(files)


def test_results_and_model_files_record_no_absolute_path():
    files = shipped_text_files()
    assert any(p.parent.name == "results" for p in files) and any(p.suffix == ".yaml" for p in files)
    bad = {str(p.relative_to(ROOT)): machine_paths(p.read_text()) for p in files}
    assert not {k: v for k, v in bad.items() if v}


def test_checkpoint_metadata_records_no_absolute_path():
    checkpoints = sorted(SHIPPED_MODELS_DIR.rglob("*.safetensors"))
    assert checkpoints
    for path in checkpoints:
        meta = read_checkpoint_metadata(path)
        assert not machine_paths(json.dumps(meta)), path.name
        # the shipped ones: make detection-benchmark's; figure8/: make table2's
        expected = "data/table2/dataset" if path.parent.name == "figure8" else "data/benchmark/trainval"
        assert meta["training"]["dataset"] == expected, path


@pytest.mark.parametrize("text, found", [
    ('"bag": "/work/main/data/x.bag"', True), ("of /root/ds", True), ("--overlay /tmp/overlay", True),
    ("/vrpn_client_node/car1/pose and /car1/failure_status", False), ("data/table2/dataset", False),
])
def test_the_scan_tells_paths_from_topics(text, found):
    assert bool(machine_paths(text)) == found


def test_recorded_path_is_relative_to_the_repository_or_a_name(tmp_path, monkeypatch):
    monkeypatch.setenv("MINICITY_ROOT", str(ROOT))
    assert recorded_path(ROOT / "data" / "table2" / "dataset") == "data/table2/dataset"
    assert recorded_path(tmp_path / "run.bag") == "run.bag"
    monkeypatch.chdir(ROOT)
    assert recorded_path("data/drive1/x.bag") == "data/drive1/x.bag"
