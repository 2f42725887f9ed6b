"""The tests' tolerances, in one place, each with the reason for its value.

Lengths are in metres. float32 has eps = 1.19e-7, so a coordinate near 1 m carries a rounding of
~6e-8 m (half an ulp) and one near 2 m ~1.2e-7 m; ZMS shifts are millimetres, so their own
rounding is ~1e-10 m and what they carry is the rounding of the coordinates they are
differences of. Comparisons against float64 oracles (tests/oracles.py) allow for that;
comparisons of two float32 runs of the same sums allow only for summation order.
"""

# ----------------------------------------------------------------------------- float32 rounding

FLOAT32_ULP_ATOL = 1e-7
"""A float32 result that is exact up to about one rounding of an O(1 m) value (ulp(1 m) =
1.2e-7): a stored float32 read back as float64, a ray through the principal point, the mean of
points a power of two apart."""

FLOAT32_RTOL = 1e-6
"""Relative: a float32 evaluation against the same formula in float64, or against itself in
another batching: a few roundings (~8 eps)."""

FLOAT64_ATOL = 1e-12
"""A float64 computation against another float64 formula of the same quantity (a quaternion
and its matrix): rounding only."""

# ----------------------------------------------------------------------------- ZMS and ball walks

AMBIGUITY = 1e-6
"""Relative shell |d - rho| <= AMBIGUITY * rho where float32 and float64 may disagree on a
point's ball membership: the kernel tests |p - X|^2 <= rho^2 in float32 (differences of nearby
float32 points are exact; the squares and their sum round d^2 by ~2e-7 relative, ~1e-7 in d),
so 1e-6 covers it with a margin. Balls with a point in the shell are skipped by the oracle
comparisons (`oracles.ambiguous_balls`)."""

ZMS_ORACLE_ATOL = 1e-6
"""ZMS shift or moment (float32 kernel) against the float64 oracles (cKDTree, brute force):
the issue's bound. The kernel sums float32 differences p - X (exact for nearby points), so a
shift is off by ~1e-10 m; a moment X + n rounds to its coordinates' ulp (~2.4e-7 m at a few
metres); 1e-6 leaves a margin over both."""

ZMS_SAME_SUMS_ATOL = 1e-7
"""Two float32 runs of the same ball sums (another walk backend, vmapped against looped, the
scan pipeline against `jaxzms.zms`): only the summation order may differ, which moves
millimetre shifts by ~1e-10 m; 1e-7 (an ulp of the O(1 m) coordinates) is the margin."""

WALK_S1_ORACLE_ATOL = 1e-5
"""Ball sums of d = p - q (metres) from the float32 walks against float64 brute force: the
sums reach ~0.1 m over ~100s of terms, and each float32 add rounds by up to ~1e-8 m, a few
1e-7 m in all; 1e-5 leaves a wide margin."""

WALK_S2_ORACLE_ATOL = 1e-7
"""Ball sums of d d^T (m^2: d <= 8 mm, so terms <= 6.4e-5 m^2 and sums ~1e-3 m^2) from the
float32 walks against float64 brute force: relative float32 rounding of the sums, ~1e-10
absolute, with margin."""

WALK_S1_SAME_ATOL = 1e-6
"""Ball sums of d from two float32 walks (fused or blocked against per-query XLA) that scan the
same points in another order: summation-order rounding of sums of up to ~0.1 m."""

RAYLEIGH_RTOL = 1e-4
"""A float32 normal's Rayleigh quotient v^T C v above the float64 smallest eigenvalue of its
ball's covariance C, relative to trace(C): float32 covariances (sums of squares minus the
squared mean) lose ~1e-4 relative to cancellation on flat balls."""

RAYLEIGH_ATOL = 1e-12
"""Absolute floor of the Rayleigh check (m^2), for balls with a (near) zero covariance."""

TRANSLATION_ATOL = 2e-6
"""ZMS of a float32 cloud against the same cloud translated by up to 5 m: translating rounds
each point by up to 2.4e-7 m, which moves shifts by that much and decides the membership of
points within that of a ball's sphere; pairs within TRANSLATION_ATOL of rho are skipped and
shifts agree to it."""

PLANE_SHIFT_ATOL = 1e-6
"""|n_rho| on a symmetric lattice in a rotated plane, and the normal part of the shift on a
random plane sample: analytically zero, left with the float32 rounding of the rotated
coordinates summed over the ball (the issue's ZMS bound)."""

PLANE_MEAN_SHIFT_ATOL = 1e-5
"""|mean shift| over the interior of a random 60 k point plane sample: zero in expectation; each
pair of points within rho adds opposite terms (q - p) / n(p) and (p - q) / n(q), so the mean
cancels up to the fluctuation of the ball counts n; 1e-5 m (0.1 % of rho) bounds that."""

SPHERE_MEDIAN_RTOL = 0.03
"""Median |n_rho| on a Fibonacci sphere against rho^2 / (4 R), relative: the spiral lattice's
discreteness leaves a tangential residual of a few per cent in the norm."""

SPHERE_RADIAL_RTOL = 0.02
"""Mean radial part of n_rho on a Fibonacci sphere against rho^2 / (4 R), relative: the
tangential residual is orthogonal and averages out; the radial part has only the lattice's
sampling error."""

SPHERE_NOISY_RTOL = 0.05
"""Mean radial part of n_rho on a random sample of the sphere against rho^2 / (4 R), relative:
the sampling noise of ~100 points per ball averages over the cloud's points to a few per cent."""

SPHERE_MIN_RADIAL_FRACTION = 0.98
"""Median fraction of |n_rho| that lies along the inward radial direction on a Fibonacci sphere:
the tangential residual is ~6 % of the signal, so the radial part is ~0.998 of the norm."""

SWEEP_PERCENTILE_ATOL = 1e-5
"""A sweep row's |n_rho| percentiles against the oracle's: a few balls are ambiguous (float32
membership), and one of them at a percentile moves it by up to a ball's shift change."""

SWEEP_ROW_RTOL = 1e-6
"""Relative: sweep rows from a shared capacity against per-scene capacities (the same sums,
other padded table sizes, so other summation orders)."""

# ----------------------------------------------------------------------------- voxel grids

CENTROID_ATOL = 2e-7
"""Voxel centroids (float32 sums) against the float64 dict oracle: float32 rounding of
coordinates up to ~2 m (ulp 2.4e-7) and of their running sums."""

FEATURE_MEAN_ATOL = 1e-6
"""Per-voxel means of O(1) per-point features (float32 segment sums of a few terms) against
float64 means: a few roundings of O(1) values."""

FEATURE_MEAN_RTOL = 1e-5
"""Per-voxel means of a float32 field written to a file and read back (float32 sums of a few
terms, relative): a few roundings."""

PCL_CENTROID_ATOL = 1.2e-7
"""Voxel centroids against PCL's pcl_voxel_grid: both float32, so they differ only in the
summation order of the centroid, by about an ulp of sub-metre coordinates."""

CENTROID_REPEAT_ATOL = 1e-7
"""Voxel centroids of two runs of the same grid (vmapped against looped, run twice): bitwise on
CPU, a few ulps on a GPU, whose centroid sums are atomic adds in any order."""

# ----------------------------------------------------------------------------- cameras, rendering, poses

DEPROJECT_RTOL = 2e-6
"""Deprojected points (float32 (u - cx) / fx * z) against the float64 pinhole formula,
relative: two float32 roundings of the ray and one of the product, ~16 eps with margin."""

DEPROJECT_ATOL = 1e-6
"""Absolute floor of the deprojection check, for the x / y coordinates near the principal point
(values near 0 m that carry the rounding of z up to 12 m)."""

TRANSFORM_ATOL = 1e-6
"""Points within 1.7 m of a pose's origin moved by a random rigid pose (float32) against
float64: results up to ~3 m, ulp 2.4e-7, three products and sums per coordinate."""

FOV_DEG_ATOL = 1e-6
"""D435 presets' vertical field of view (degrees) against its 58 degree data sheet value:
fy is derived from it in float64, so only the round trip's rounding remains."""

KINEMATICS_POS_ATOL = 1e-9
"""MuJoCo's (C, float64) site positions and axes against the float64 UR5 DH product: rounding
of ~1 m chains only (the model's constants are the same)."""

KINEMATICS_ROT_ATOL = 1e-8
"""MuJoCo's site rotation matrix against the float64 DH product: MuJoCo's frames pass through
quaternions and normalisations along the six joints, a few roundings more than the positions."""

RENDER_NORMAL_OFFSET_M = 2e-6
"""float32 renderers (MJX, Warp) against C MuJoCo's float64 rays: a hit's offset normal to the
surface, |delta depth| / cos(axis angle) * cos(incidence). The camera pose in float32 turns the
rays by ~1e-7 rad, which at ~0.5 m offsets a hit by ~1e-7 m off the surface: 2e-6 is margin
over that and the float32 ray-primitive intersection."""

BENCH_SIDE_BAND_M = 1e-4
"""Rendered bench hits within this of the bench's vertical side planes count as side hits (not
the top): ten times BENCH_TOP_ATOL, the float32 accuracy of a deprojected hit."""

RENDER_DEPTH_MEDIAN_M = 1e-6
"""Median |delta depth| between a float32 renderer and C MuJoCo: most pixels are not grazing,
where the float32 depth of ~0.5 m rounds to ~1e-7."""

BENCH_TOP_ATOL = 1e-5
"""Bench-top hits (rendered, deprojected, transformed to base_link in float32) against z = 0:
float32 depths of ~1 m and the pose's rotation round the height by ~1e-7 per step, and grazing
rays magnify the depth's rounding."""

LOOK_AT_DIST_ATOL = 1e-4
"""Camera-to-target distance of look-at views against the asked 0.4 m: the views' damped least
squares IK accepts a residual up to 1e-5; 1e-4 m is the margin."""

LOOK_AT_AZIMUTH_ATOL = 1e-3
"""Azimuth step (radians) between look-at views against the asked 60 degrees: an IK position
error of up to 0.1 mm at 0.4 m turns the azimuth by ~2.5e-4 rad."""

LOOK_AT_MIN_COS = 0.9999
"""cos(angle) between a look-at view's optical axis and the direction to the target (0.8
degree): the IK solves the axis to its 1e-5 residual; this is the margin."""

# ----------------------------------------------------------------------------- captures and files

CAPTURE_POINT_ATOL = 1e-6
"""A capture (bag, depth PNGs, exported views) run through `jaxzms cloud` against the scan
pipeline on the same depths: the same float32 stages, with poses through tf (float64
quaternions) instead of the simulator, so centroids near 1 m differ by a few ulps."""

CLOUD_FILES_P99_M = 1e-4
"""99th percentile of the nearest-neighbour distance between a cloud built from per-view
point files and the depth path's cloud: XLA fuses the transform differently, so a point on a
voxel face may change voxel and move a few centroids by up to a leaf; most move by nothing."""

COLOUR_ATOL = 1e-6
"""Colours read by Open3D (float64 in [0, 1]) against uint8 / 255: Open3D's own conversion
rounds differently in the last bits."""

ZMS_ARRAY_TEXT_ATOL = 1e-9
"""zms_array.txt (written with %.9g) read back against the float32 shifts: 9 significant
digits of millimetre values, ~1e-12 m, with margin."""

# ----------------------------------------------------------------------------- normals and grasps

SPHERE_NORMAL_MAX_ERR = 1e-2
"""|n + radial| of the oriented normals on a 20 k point Fibonacci sphere, worst point: the
spiral's spacing is uneven near its poles, which tilts those balls' planes by up to ~0.5 degree."""

SPHERE_NORMAL_MEDIAN_ERR = 2e-3
"""|n + radial| of the oriented normals on a Fibonacci sphere, median point: the lattice is
near-uniform away from the poles."""

NORMAL_ALIGN_TOL = 1e-4
"""1 - |n . n_ref| between float32 PCA normals and float64 eigh normals where the smallest
eigenvalue is well separated (gap > 0.05): ~1e-2 degree."""

UNIT_NORMAL_ATOL = 1e-5
"""|n| - 1 of float32 normals (normalised eigenvectors of a float32 3 x 3 solve)."""

FLAT_PAD_REL = 2e-3
"""|ZMS| on a flat gripper pad relative to rho: zero but for grid points exactly on a ball's
sphere, which float32 rounding admits on one side and not the other."""

LOCOMO_RTOL = 2e-4
"""Relative: LoCoMo scores and contact terms (float32 exp of |eps|^2 / 2 sigma^2 averaged over
contacts, raised to weights) against the float64 NumPy loops."""

LOCOMO_ATOL = 1e-6
"""Absolute floor of the LoCoMo check, for scores near zero."""

ANTIPODAL_ATOL = 1e-5
"""Antipodal pair quality (cosines of float32 unit vectors) against float64: ~100 eps."""

ROTATION_ATOL = 1e-5
"""Grasp rotations' orthonormality and their quaternions' matrices: float32 frames built from
cross products and normalisations."""

BATCH_SCORE_RTOL = 1e-5
"""Relative: scores of a batched grasp ranking against one-by-one rankings: ZMS sums may differ
in their last bits (summation order follows the padded table size)."""

# ----------------------------------------------------------------------------- settled worlds

SETTLE_PENETRATION_M = 1e-3
"""Deepest interpenetration of two collision geoms in a settled world: the issue's bound.
Settled worlds measure ~2e-5 m (one object on the bench) to ~2e-4 m (15-object piles)."""

REST_SPEED_M_S = 1e-3
"""Fastest point of any object of a settled world over a re-run from its poses at rest: the
issue's bound (measured: <= 5e-4 m/s over 80 random 4- and 5-object worlds)."""

SCAN_TO_TRIAL_DRIFT_M = 1e-3
"""How far a settled object may move in the grasp trials' own physics over their settle time
(the trials have no damping and no no-slip solver): what is scanned is what is grasped to a
millimetre (measured: <= 1.6e-4 m over 80 random 4- and 5-object worlds)."""

MJX_SETTLE_POS_M = 5e-3
"""A cube dropped and settled by MJX (float32, no no-slip solver) against C MuJoCo: a flat drop
lands 1.4e-6 m apart; a tilted one tips over on an edge, where float32 rounding moves where it
lands by ~2 mm (randomly turned cubes: up to 3 mm)."""

MJX_SETTLE_ANGLE_DEG = 3.0
"""The same drops' final orientations: 0.004 degrees apart for the flat and tilted cubes;
randomly turned cubes came to rest up to 1.3 degrees apart."""

# ----------------------------------------------------------------------------- gradients

GRAD_ORACLE_ATOL = 1e-5
"""A float32 gradient of ZMS (jaxzms.kernels.ball_grad) against the float64 fixed-ball oracle,
relative to its largest entry: each entry is a sum of ~50 terms g_i / |B_i| rounded in float32
(~1e-7 each), so 1e-5 of the largest is a wide margin."""

GRAD_JVP_RTOL = 1e-4
"""<grad, v> against jvp along v, relative to sum |grad * v|: the two are transposes of one
linear map, computed by different float32 walks (scatter against gather order)."""

GRAD_FD_RTOL = 1e-3
"""<grad, v> against central differences of the float32 ZMS itself with a step of rho / 400
(no ball changes: the test cloud keeps every pair 0.01 rho off the sphere): ZMS is linear in the
points with the balls fixed, so what remains is float32 rounding of the loss (~1e-8 of ~1)
over the step (2.5e-5 m), ~1e-4; 1e-3 is the margin."""

NORMAL_GRAD_RTOL = 1e-3
"""A float32 gradient of a loss of PCA normals and curvatures against float64 central
differences of the same loss over the same (fixed) balls, relative to its largest entry: the
float32 covariance of a flat ball (thickness 0.03 rho) loses ~1e-4 relative to cancellation
(RAYLEIGH_RTOL), and the eigenvector's derivative divides by the eigenvalue gap."""
