"""Batch runs over the frames of a KITTI-layout root: what makes a frame done (its manifest), the
settings a run is made with (its fingerprint), and the exit statuses scripts can rely on."""

#: Exit status of a batch command when every frame was done.
EXIT_OK = 0
#: Exit status for usage and input errors (argparse's own status; one line on stderr).
EXIT_INPUT_ERROR = 2
#: Exit status when some frames failed (the others are written; ``OUT/failures.json`` lists the
#: failed ones with their problem, and the summary line counts them).
EXIT_FRAMES_FAILED = 3
