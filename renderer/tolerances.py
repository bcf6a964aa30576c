"""The default tolerances of every image comparison (compare, `renderer compare`, the pytest
plugin), in a module of their own so that the command's help can show them without importing
the comparison (and NumPy's work) at every start."""

# 2 levels of 255 per channel on pixels covered in both (float32 GPU arithmetic against float64
# covers 1; one more for rounding ties), and coverage differences on 0.1 % of the pixels.
DEFAULT_MAX_ABS = 2
DEFAULT_MAX_COVERAGE_FRACTION = 0.001
# Pixels allowed over max_abs, as a fraction of the compared pixels: none unless a tolerance says so.
DEFAULT_MAX_OUTLIER_FRACTION = 0.0

# The GPU against the NumPy reference, per texture filter of a frame's draws: (max_abs, fraction
# of the compared pixels allowed over it), as docs/lighting.md and tests/test_textures.py hold
# llvmpipe to them. mipmap: 3/255 at the 99.9th percentile (llvmpipe's level selection is
# matched, its rounding inside the blend of two levels is not). nearest and linear: within the
# untextured tolerance everywhere (a nearest texel coordinate within float32 rounding of a texel
# boundary, where the GPU may take the neighbouring texel, is in the reference's exclusion mask).
TEXTURE_TOLERANCES = {"mipmap": (3, 0.001), "nearest": (DEFAULT_MAX_ABS, 0.0), "linear": (DEFAULT_MAX_ABS, 0.0)}
