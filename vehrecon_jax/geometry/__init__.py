"""Geometry: stereo camera, ground frame G, vehicle frame V, KITTI label conversion."""
