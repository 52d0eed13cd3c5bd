"""File formats and dataset access (KITTI object / stereo 2015 layouts)."""
