"""Make the helpers in this folder importable (pytest runs with --import-mode=importlib)."""
from pathlib import Path
import sys

sys.path.insert(0, str(Path(__file__).resolve().parent))
