import os

# Plots are written to files only; never try to open a window.
os.environ.setdefault("MPLBACKEND", "Agg")
