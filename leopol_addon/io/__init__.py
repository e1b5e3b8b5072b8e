"""Input/output: atomic file writes, plots, CSV/JSON/NPZ reports (and EXR, PNG previews)."""
