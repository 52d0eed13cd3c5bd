"""Rendered KITTI-like stereo scenes with full ground truth (``vehrecon synth``)."""

#: The light layouts of :class:`~vehrecon_jax.synth.frame.SynthConfig` (default first). Kept here,
#: free of imports, so that the commands' ``--light-layout`` choices read it cheaply.
LIGHT_LAYOUTS = ("one_colour", "front_rear")
#: How template vehicles' faces get their parts (:func:`vehrecon_jax.synth.vehicles.
#: template_vehicle_library`): "geometric" (default: the CAD meshes' rules of
#: :func:`~vehrecon_jax.synth.vehicles.label_parts`, which miss panes and lights on some
#: exemplars; the shipped CNN's crops and every table) or "topology" (glass and lights from the
#: shape topology, :func:`~vehrecon_jax.synth.vehicles.template_parts`; docs/results.md Part 0n).
TEMPLATE_PARTS = ("geometric", "topology")
