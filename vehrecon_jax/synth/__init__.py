"""Rendered KITTI-like stereo scenes with full ground truth (``vehrecon synth``)."""

#: The light layouts of :class:`~vehrecon_jax.synth.frame.SynthConfig` (default first). Kept here,
#: free of imports, so that the commands' ``--light-layout`` choices read it cheaply.
LIGHT_LAYOUTS = ("one_colour", "front_rear")
