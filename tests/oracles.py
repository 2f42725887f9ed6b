"""Independent reference implementations (NumPy / SciPy), used only by the tests."""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

from tolerances import AMBIGUITY


def voxel_grid_dict(points: np.ndarray, leaf: float) -> dict[tuple[int, int, int], np.ndarray]:
    """PCL VoxelGrid by a Python dict: voxel floor(p * (1.0f / leaf)) in float32 -> centroid (float64)."""
    pts = np.asarray(points, np.float32)
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    inv = np.float32(1.0) / np.float32(leaf)
    idx = np.floor(pts * inv).astype(np.int64)
    groups: dict[tuple[int, int, int], list] = {}
    for key, p in zip(map(tuple, idx), pts.astype(np.float64)):
        groups.setdefault(key, []).append(p)
    return {k: np.mean(v, axis=0) for k, v in groups.items()}




def ambiguous_balls(points: np.ndarray, radius: float, valid: np.ndarray | None = None) -> np.ndarray:
    """(N,) True where some point lies so near the ball's sphere that float32 rounding decides it.

    The kernel tests |p - X|^2 <= rho^2 in float32 (as PCL does); this oracle works in float64.
    Both are right; they can differ only for such balls, so comparisons skip them.
    """
    pts = np.asarray(points, np.float64)
    use = np.all(np.isfinite(pts), axis=1)
    if valid is not None:
        use &= valid
    out = np.zeros(len(pts), bool)
    if use.any():
        tree = cKDTree(pts[use])
        hi = tree.query_ball_point(pts[use], radius * (1 + AMBIGUITY), return_length=True)
        lo = tree.query_ball_point(pts[use], radius * (1 - AMBIGUITY), return_length=True)
        out[use] = hi != lo
    return out


def ball_zms(points: np.ndarray, radius: float, valid: np.ndarray | None = None):
    """ZMS by SciPy cKDTree ball queries in float64: (shift (N,3), count (N,)); zeros where invalid."""
    pts = np.asarray(points, np.float64)
    use = np.all(np.isfinite(pts), axis=1)
    if valid is not None:
        use &= valid
    shift = np.zeros_like(pts)
    count = np.zeros(len(pts), np.int64)
    if not use.any():
        return shift, count
    sub = pts[use]
    tree = cKDTree(sub)
    # Membership is decided in float64 here and in float32 by the kernel: they can differ only
    # for a point within ~1e-7 relative of the sphere, which random data practically never has.
    lists = tree.query_ball_point(sub, radius)
    sh = np.array([sub[ix].mean(axis=0) for ix in lists]) - sub
    shift[use] = sh
    count[use] = [len(ix) for ix in lists]
    return shift, count


def brute_zms(points: np.ndarray, radius: float):
    """ZMS by N x N distances in float64 (small clouds only)."""
    pts = np.asarray(points, np.float64)
    d2 = np.sum((pts[:, None, :] - pts[None, :, :]) ** 2, axis=-1)
    inside = d2 <= radius**2
    count = inside.sum(1)
    moment = (inside[:, :, None] * pts[None]).sum(1) / count[:, None]
    return moment - pts, count


_HASH_PRIMES = (73856093, 19349663, 83492791)  # Teschner et al. 2003, as the cell grid documents


def cell_grid(points: np.ndarray, radius: float, valid: np.ndarray | None = None):
    """The ball walks' hashed cell grid, rebuilt in NumPy from its documented layout.

    As `jaxzms.kernels.cellgrid` describes it: cells of side radius * (1 + margin) from the
    valid points' minimum, margin = 1/256 + 8 eps32 * span / radius (float32 throughout, as
    the kernel computes it); cell (i, j, k) lives in slot (i & 3) | (j & 3) << 2 | (k & 3) << 4
    | h(i >> 2, j >> 2, k >> 2) << 6 of a table of max(64, pow2 >= 2 N) slots, h the
    xor-of-primes hash with MurmurHash3's finaliser. Returns (cell (N, 3) int64, slot (N,)
    int64 with -1 for unused rows, table_size).
    """
    pts = np.asarray(points, np.float32)
    use = np.all(np.isfinite(pts), axis=1)
    if valid is not None:
        use &= np.asarray(valid, bool)
    n = len(pts)
    table = 16
    while table < 2 * n:
        table *= 2
    table = max(64, table)
    cell = np.zeros((n, 3), np.int64)
    slot = np.full(n, -1, np.int64)
    if use.any():
        origin = pts[use].min(axis=0)
        span = np.float32((pts[use] - origin).max())
        r = np.float32(radius)
        eps = np.float32(np.finfo(np.float32).eps)
        margin = np.float32(1 / 256) + np.float32(8 * eps) * span / r
        size = r * (np.float32(1) + margin)
        cell[use] = np.floor((pts[use] - origin) / size).astype(np.int64)
        slot[use] = slot_of(cell[use], table)
    return cell, slot, table


def slot_of(cell: np.ndarray, table_size: int) -> np.ndarray:
    """Slot of cells (..., 3) in a table of `table_size` slots (see `cell_grid`)."""
    c = np.asarray(cell, np.int64).astype(np.int32)
    i, j, k = c[..., 0], c[..., 1], c[..., 2]
    low = (i & 3) | ((j & 3) << 2) | ((k & 3) << 4)
    h = np.zeros(i.shape, np.uint32)
    for comp, prime in zip((i >> 2, j >> 2, k >> 2), _HASH_PRIMES):
        h ^= comp.astype(np.uint32) * np.uint32(prime)
    h ^= h >> np.uint32(16)
    h *= np.uint32(0x85EBCA6B)
    h ^= h >> np.uint32(13)
    high = (h & np.uint32(table_size // 64 - 1)).astype(np.int64)
    return low.astype(np.int64) | (high << 6)


_NEIGHBOURS = np.array([(a, b, c) for a in (-1, 0, 1) for b in (-1, 0, 1) for c in (-1, 0, 1)])


def neighbour_fullest(points: np.ndarray, radius: float, valid: np.ndarray | None = None):
    """(slot_max, cell_max): (N,) the most points in one of the 27 slots, and in one of the 27
    cells (hash aside), around each point's cell of `cell_grid`; 0 for unused rows.

    A ball walk scans those 27 slots, so it cuts a row's sums exactly where slot_max exceeds
    its cell capacity; cell_max <= slot_max (cells sharing a slot add up).
    """
    cell, slot, table = cell_grid(points, radius, valid)
    use = slot >= 0
    slot_count = np.bincount(slot[use], minlength=table)
    cells, cell_count = np.unique(cell[use], axis=0, return_counts=True)
    by_cell = dict(zip(map(tuple, cells.tolist()), cell_count.tolist()))
    around = cell[use][:, None, :] + _NEIGHBOURS  # (M, 27, 3)
    slot_max = np.zeros(len(slot), np.int64)
    cell_max = np.zeros(len(slot), np.int64)
    slot_max[use] = slot_count[slot_of(around, table)].max(axis=1)
    cell_max[use] = [max(by_cell.get(c, 0) for c in map(tuple, row)) for row in around.tolist()]
    return slot_max, cell_max


def lzf_compress(data: bytes) -> bytes:
    """A small greedy LZF compressor (liblzf's format) to make binary_compressed test files."""
    out = bytearray()
    lit = bytearray()
    i, n = 0, len(data)
    table: dict[bytes, int] = {}

    def flush():
        while lit:
            chunk = lit[:32]
            out.append(len(chunk) - 1)
            out.extend(chunk)
            del lit[:32]

    while i < n:
        key = data[i : i + 3]
        ref = table.get(key) if len(key) == 3 else None
        table[key] = i
        if ref is not None and i - ref - 1 < 8192:
            length = 3
            while i + length < n and length < 264 and data[ref + length] == data[i + length]:
                length += 1
            flush()
            off = i - ref - 1
            l2 = length - 2
            if l2 < 7:
                out.append((l2 << 5) | (off >> 8))
            else:
                out.append((7 << 5) | (off >> 8))
                out.append(l2 - 7)
            out.append(off & 255)
            i += length
        else:
            lit.append(data[i])
            i += 1
    flush()
    return bytes(out)


def ur5_dh_fk(q, d, a, alpha) -> np.ndarray:
    """4x4 transform of DH frame 6 in DH frame 0 by the textbook standard-DH product."""
    out = np.eye(4)
    for t, di, ai, al in zip(q, d, a, alpha):
        ct, st, ca, sa = np.cos(t), np.sin(t), np.cos(al), np.sin(al)
        out = out @ np.array([[ct, -st * ca, st * sa, ai * ct], [st, ct * ca, -ct * sa, ai * st],
                              [0, sa, ca, di], [0, 0, 0, 1]])
    return out


def pca_normals(points: np.ndarray, radius: float):
    """PCA normals by cKDTree ball lists + np.linalg.eigh in float64: (normal (N,3), count (N,)).

    The normal is the eigenvector of the smallest eigenvalue of the ball's (biased) covariance;
    zeros where the ball holds < 3 points. Signs are arbitrary (compare |n . n_ref|)."""
    pts = np.asarray(points, np.float64)
    tree = cKDTree(pts)
    lists = tree.query_ball_point(pts, radius)
    normal = np.zeros_like(pts)
    count = np.array([len(ix) for ix in lists])
    gap = np.zeros(len(pts))
    for i, ix in enumerate(lists):
        if len(ix) < 3:
            continue
        q = pts[ix]
        w, v = np.linalg.eigh(np.cov(q.T, bias=True))
        normal[i] = v[:, 0]
        gap[i] = (w[1] - w[0]) / max(w[2], 1e-300)
    return normal, count, gap


def _under_pad(loc, w, finger: int, hw, hh, ny, nz, clearance, contact_depth):
    """Points (in the grasp frame, `loc`) under pad `finger` (0 at x = -w/2 facing +x, 1 at
    x = +w/2), and their (iy, iz) cells of the pad's ny x nz grid."""
    sign = 1.0 if finger else -1.0
    depth_in = sign * (sign * w / 2 - loc[:, 0])
    under = ((np.abs(loc[:, 1]) <= hw) & (np.abs(loc[:, 2]) <= hh)
             & (depth_in >= -clearance) & (depth_in <= contact_depth))
    iy = np.clip(np.floor((loc[under, 1] + hw) / (2 * hw) * ny).astype(int), 0, ny - 1)
    iz = np.clip(np.floor((loc[under, 2] + hh) / (2 * hh) * nz).astype(int), 0, nz - 1)
    return under, iy, iz


def locomo_grasps(points, shift, valid, first, second, gripper, *, rotations, max_tilt,
                  contact_depth, clearance, min_contacts, bench_z, weights, sigma, pad_shift,
                  open_margin):
    """LoCoMo candidates and scores by plain NumPy loops over (pair, rotation), float64.

    Same definitions as jaxzms.kernels.locomo, written independently: per candidate the gripper
    frame, brute-force point-in-box tests over the whole cloud, C_rho = exp(-|eps|^2 / 2 sigma^2),
    C_i the mean over the points under pad i, R = C_1^w1 C_2^w2. Returns dict of arrays (M, R).
    """
    pts = np.asarray(points, np.float64)
    sh = np.asarray(shift, np.float64)
    g = gripper
    m = len(first)
    out = {k: np.zeros((m, rotations)) for k in ("score", "c1", "c2")}
    out["valid"] = np.zeros((m, rotations), bool)
    out["n1"] = np.zeros((m, rotations), int)
    out["n2"] = np.zeros((m, rotations), int)
    theta = np.linspace(-max_tilt, max_tilt, rotations) if rotations > 1 else np.zeros(1)
    ny, nz = pad_shift.shape[1:3]
    hw, hh = g.pad_width / 2, g.pad_height / 2
    use = np.asarray(valid, bool)
    for pi in range(m):
        p1, p2 = pts[first[pi]], pts[second[pi]]
        w = np.linalg.norm(p2 - p1)
        a = (p2 - p1) / w
        c = (p1 + p2) / 2
        reach = min(w / 2 + open_margin, g.stroke / 2) + g.finger_thickness  # pre-grasp opening
        down = np.array([0.0, 0.0, -1.0])
        b0 = down - (a @ down) * a
        if np.linalg.norm(b0) < 1e-6:
            continue
        b0 /= np.linalg.norm(b0)
        for r, t in enumerate(theta):
            z = np.cos(t) * b0 + np.sin(t) * np.cross(a, b0)
            y = np.cross(z, a)
            rot = np.stack([a, y, z], axis=1)
            if np.degrees(np.arccos(np.clip(-z[2], -1, 1))) > np.degrees(max_tilt) + 1e-4:
                continue
            loc = (pts[use] - c) @ rot
            # bench: the lowest corner of the finger and palm boxes
            corners = []
            for lo, hi in (((-reach, -hw, -g.finger_length), (reach, hw, hh)),
                           ((-g.palm_size[0] / 2, -g.palm_size[1] / 2, -g.finger_length - g.palm_size[2]),
                            (g.palm_size[0] / 2, g.palm_size[1] / 2, -g.finger_length))):
                for cx in (lo[0], hi[0]):
                    for cy in (lo[1], hi[1]):
                        for cz in (lo[2], hi[2]):
                            corners.append(c + rot @ np.array([cx, cy, cz]))
            if min(k[2] for k in corners) < bench_z + clearance:
                continue
            ax = np.abs(loc[:, 0])
            finger = ((ax >= w / 2 + clearance) & (ax <= reach) & (np.abs(loc[:, 1]) <= hw + clearance)
                      & (loc[:, 2] >= -g.finger_length) & (loc[:, 2] <= hh + clearance))
            palm = ((ax <= g.palm_size[0] / 2) & (np.abs(loc[:, 1]) <= g.palm_size[1] / 2)
                    & (loc[:, 2] <= -g.finger_length + clearance)
                    & (loc[:, 2] >= -g.finger_length - g.palm_size[2]))
            if np.any(finger | palm):
                continue
            cs, ns = [], []
            for f in (0, 1):
                under, iy, iz = _under_pad(loc, w, f, hw, hh, ny, nz, clearance, contact_depth)
                nf = pad_shift[f][iy, iz] @ rot.T
                eps = sh[use][under] - nf
                c_rho = np.exp(-0.5 * np.sum(eps * eps, axis=1) / sigma**2)
                ns.append(int(under.sum()))
                cs.append(c_rho.mean() if under.any() else 0.0)
            out["c1"][pi, r], out["c2"][pi, r] = cs
            out["n1"][pi, r], out["n2"][pi, r] = ns
            if min(ns) < min_contacts:
                continue
            out["valid"][pi, r] = True
            out["score"][pi, r] = cs[0] ** weights[0] * cs[1] ** weights[1]
    return out



def away_from_spheres(points: np.ndarray, radius: float, margin: float) -> np.ndarray:
    """(N,) bool: a greedy subset of rows in which no two points lie at a distance within
    `margin` of `radius`, so moving each point by less than margin / 2 changes no ball."""
    pts = np.asarray(points, np.float64)
    pairs = cKDTree(pts).query_pairs(radius + margin, output_type="ndarray")
    dist = np.linalg.norm(pts[pairs[:, 0]] - pts[pairs[:, 1]], axis=1)
    keep = np.ones(len(pts), bool)
    for a, b in pairs[dist >= radius - margin]:
        if keep[a] and keep[b]:
            keep[b] = False
    return keep


def ball_index_matrix(points: np.ndarray, radius: float):
    """Closed-ball neighbour lists by cKDTree in float64, padded: (idx (N, K) int, mask (N, K))."""
    pts = np.asarray(points, np.float64)
    lists = cKDTree(pts).query_ball_point(pts, radius)
    k = max(len(ix) for ix in lists)
    idx = np.zeros((len(pts), k), int)
    mask = np.zeros((len(pts), k), bool)
    for i, ix in enumerate(lists):
        idx[i, : len(ix)] = ix
        mask[i, : len(ix)] = True
    return idx, mask


def zms_vjp(points: np.ndarray, radius: float, cotangent: np.ndarray) -> np.ndarray:
    """d/dx of sum_i g_i . n_rho(x_i) with the balls held fixed, float64 brute force:
    sum over the balls B_i holding x_j of g_i / |B_i|, minus g_j."""
    idx, mask = ball_index_matrix(points, radius)
    g = np.asarray(cotangent, np.float64)
    share = g / mask.sum(1)[:, None]
    out = -g.copy()
    for i in range(len(g)):
        np.add.at(out, idx[i, mask[i]], share[i])
    return out


def fixed_ball_normals(points: np.ndarray, idx: np.ndarray, mask: np.ndarray):
    """PCA normals and curvatures over given (fixed) neighbour lists, float64 np.linalg.eigh:
    (normal (N, 3), curvature (N,) = lambda_0 / sum lambda). Signs are arbitrary."""
    pts = np.asarray(points, np.float64)
    w = mask / mask.sum(1, keepdims=True)
    q = pts[idx]
    mean = np.einsum("nk,nkd->nd", w, q)
    d = q - mean[:, None]
    cov = np.einsum("nk,nka,nkb->nab", w, d, d)
    evals, evecs = np.linalg.eigh(cov)
    return evecs[..., 0], evals[:, 0] / evals.sum(1)


def central_differences(fn, x: np.ndarray, step: float, entries=None) -> np.ndarray:
    """Gradient of a scalar float64 function of an array by central differences, at every
    entry (or only at `entries`, a list of index tuples; NaN elsewhere)."""
    x = np.asarray(x, np.float64)
    out = np.zeros_like(x) if entries is None else np.full_like(x, np.nan)
    for k in np.ndindex(x.shape) if entries is None else entries:
        e = np.zeros_like(x)
        e[k] = step
        out[k] = (fn(x + e) - fn(x - e)) / (2 * step)
    return out


def smooth_central_differences(fn, x: np.ndarray, step: float, entries) -> np.ndarray:
    """`central_differences` at `entries`, NaN where the function jumps between x - step and
    x + step (a point crossing a hard window edge): there the difference grows like 1/step, so
    it is taken again with step / 4 and kept only where the two agree to 1 %."""
    coarse = central_differences(fn, x, step, entries)
    fine = central_differences(fn, x, step / 4, entries)
    scale = np.nanmax(np.abs(fine)) if np.isfinite(fine).any() else 1.0
    jump = np.abs(coarse - fine) > 0.01 * np.maximum(np.abs(fine), 1e-3 * scale)
    return np.where(jump, np.nan, coarse)


def pose_contact_scores(points, shift, centre, rotation, width, pad_shift, sigma_inv, gripper, *,
                        contact_depth, clearance, weights):
    """LoCoMo's R = C_1^w1 C_2^w2 of given poses by NumPy loops in float64 (the pad part of
    `locomo_grasps`, for any pose; no feasibility tests): (K,) scores."""
    pts, sh = np.asarray(points, np.float64), np.asarray(shift, np.float64)
    hw, hh = gripper.pad_width / 2, gripper.pad_height / 2
    ny, nz = pad_shift.shape[1:3]
    out = np.zeros(len(centre))
    for k, (c, rot, w) in enumerate(zip(np.asarray(centre, np.float64), np.asarray(rotation, np.float64),
                                        np.asarray(width, np.float64))):
        loc = (pts - c) @ rot
        cs = []
        for f in (0, 1):
            under, iy, iz = _under_pad(loc, w, f, hw, hh, ny, nz, clearance, contact_depth)
            eps = sh[under] - pad_shift[f][iy, iz] @ rot.T
            c_rho = np.exp(-0.5 * np.einsum("ni,ij,nj->n", eps, sigma_inv, eps))
            cs.append(c_rho.mean() if under.any() else 0.0)
        out[k] = cs[0] ** weights[0] * cs[1] ** weights[1]
    return out


def soft_pose_contact_scores(points, shift, centre, rotation, width, sigma_inv, gripper, *, contact_depth,
                             clearance, weights, softness, min_contacts=1):
    """LoCoMo's R with soft pad windows for flat pads, float64 loops: each point weighs the
    product of logistic sigmoids of its distances inside the window's four faces over
    `softness`, and C_i is the weighted mean of exp(-eps' S eps / 2) (eps: the point's ZMS);
    0 where a pad's hard window holds fewer than `min_contacts` points."""
    pts, sh = np.asarray(points, np.float64), np.asarray(shift, np.float64)
    hw, hh = gripper.pad_width / 2, gripper.pad_height / 2
    c_rho = np.exp(-0.5 * np.einsum("ni,ij,nj->n", sh, sigma_inv, sh))
    out = np.zeros(len(centre))
    for k, (c, rot, w) in enumerate(zip(np.asarray(centre, np.float64), np.asarray(rotation, np.float64),
                                        np.asarray(width, np.float64))):
        loc = (pts - c) @ rot
        cs = []
        for sign in (-1.0, 1.0):  # finger 0's pad at x = -w/2 faces +x, finger 1's at +w/2 faces -x
            depth = w / 2 - sign * loc[:, 0]
            faces = (hw - np.abs(loc[:, 1]), hh - np.abs(loc[:, 2]), depth + clearance, contact_depth - depth)
            wt = np.prod([1 / (1 + np.exp(-d / softness)) for d in faces], axis=0)
            hard = np.all(np.array(faces) >= 0, axis=0).sum()
            cs.append(np.sum(wt * c_rho) / np.sum(wt) if hard >= min_contacts else 0.0)
        out[k] = cs[0] ** weights[0] * cs[1] ** weights[1]
    return out


def lowest_finger_point(position, rotation, width, config) -> np.ndarray:
    """(K,) lowest height of the open fingers' boxes of each grasp (independent of the kernel:
    the corners of each finger box moved by the grasp frame)."""
    g = config.gripper
    out = []
    for p, r, w in zip(position, rotation, width):
        outer = min(w / 2 + config.open_margin, g.stroke / 2) + g.finger_thickness
        corners = np.array([[sx * x, sy * g.pad_width / 2, z] for sx in (-1, 1) for x in (w / 2, outer)
                            for sy in (-1, 1) for z in (-g.finger_length, g.pad_height / 2)])
        out.append((corners @ r.T + p)[:, 2].min())
    return np.array(out)


def look_at(eye, target) -> np.ndarray:
    """4x4 optical (x right, y down, z forward) -> base_link of a camera at eye seeing target."""
    z = np.asarray(target, float) - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, [0.0, 0.0, 1.0])
    x /= np.linalg.norm(x)
    pose = np.eye(4)
    pose[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    pose[:3, 3] = eye
    return pose
