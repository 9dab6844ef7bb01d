"""Where this package's per-node yaml files live (catkin relays __init__, so not there)."""
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"
