"""NumPy z-buffer rendering of textured, shaded triangle meshes (rasteriser, solid textures,
shading, sensor model)."""
