"""Rendered KITTI-like stereo scenes with full ground truth (``vehrecon synth``)."""
