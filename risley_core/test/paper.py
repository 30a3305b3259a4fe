"""Where the core's tests find the repository and the paper's system (config/risley.yaml)."""

from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]  # the repository: risley_core/test/paper.py
CONFIG = ROOT / 'config' / 'risley.yaml'
SIM_CONFIG = ROOT / 'config' / 'sim.yaml'  # the simulated bench's own keys
