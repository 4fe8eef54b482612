import os
import sys
from pathlib import Path

# tests/ mirrors certify/ in subfolders; every test imports the shared helpers from here.
sys.path.insert(0, str(Path(__file__).resolve().parent))

# Plots are written to files only; never try to open a window.
os.environ.setdefault("MPLBACKEND", "Agg")
