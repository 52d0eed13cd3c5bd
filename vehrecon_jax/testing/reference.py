"""NumPy float64 reference implementations of every energy term, written independently.

Plain loops and textbook formulas, no JAX and no code shared with ``vehrecon_jax.energy``: the
closest point on a triangle follows Ericson's *Real-Time Collision Detection* (5.1.5, barycentric
region tests), the overlap clips the rectangle with each cell one edge at a time
(Sutherland-Hodgman on Python lists), projections and frame changes are spelled out here.
Only the input containers (ShapeModel, Observation, VehicleState) are shared.
"""

from __future__ import annotations

import math

import numpy as np

SIDES = 4
EPS_HEAT = 1e-6
EPS_BC = 1e-6
EPS_RHO = 1e-6
EPS_PROB = 1e-6
MIN_DEPTH = 0.1


def _np(x):
    return np.asarray(x, dtype=np.float64)


# --- geometry -------------------------------------------------------------------------------


def closest_point_on_triangle(p, a, b, c):
    """Ericson's region-by-region closest point (degenerate triangles handled by brute force)."""
    p, a, b, c = map(_np, (p, a, b, c))
    if np.linalg.norm(np.cross(b - a, c - a)) < 1e-12 * max(
        np.sum((b - a) ** 2), np.sum((c - a) ** 2), np.sum((c - b) ** 2), 1e-300
    ):
        candidates = [closest_point_on_segment(p, s, e) for s, e in ((a, b), (b, c), (c, a))]
        return min(candidates, key=lambda q: np.sum((p - q) ** 2))
    ab, ac, ap = b - a, c - a, p - a
    d1, d2 = ab @ ap, ac @ ap
    if d1 <= 0 and d2 <= 0:
        return a
    bp = p - b
    d3, d4 = ab @ bp, ac @ bp
    if d3 >= 0 and d4 <= d3:
        return b
    vc = d1 * d4 - d3 * d2
    if vc <= 0 and d1 >= 0 and d3 <= 0:
        return a + d1 / (d1 - d3) * ab
    cp = p - c
    d5, d6 = ab @ cp, ac @ cp
    if d6 >= 0 and d5 <= d6:
        return c
    vb = d5 * d2 - d1 * d6
    if vb <= 0 and d2 >= 0 and d6 <= 0:
        return a + d2 / (d2 - d6) * ac
    va = d3 * d6 - d5 * d4
    if va <= 0 and (d4 - d3) >= 0 and (d5 - d6) >= 0:
        return b + (d4 - d3) / ((d4 - d3) + (d5 - d6)) * (c - b)
    denom = 1.0 / (va + vb + vc)
    return a + ab * (vb * denom) + ac * (vc * denom)


def closest_point_on_segment(p, s, e):
    d = e - s
    length_sq = d @ d
    if length_sq == 0:
        return s
    t = min(1.0, max(0.0, (p - s) @ d / length_sq))
    return s + t * d


def mesh_distance(points, triangles):
    """(P,) distances of points to the nearest of the triangles (F, 3, 3)."""
    out = np.empty(len(points))
    for i, p in enumerate(_np(points)):
        best = math.inf
        for a, b, c in _np(triangles):
            q = closest_point_on_triangle(p, a, b, c)
            best = min(best, float(np.sum((p - q) ** 2)))
        out[i] = math.sqrt(best)
    return out


def shoelace(vertices):
    area = 0.0
    n = len(vertices)
    for k in range(n):
        x0, y0 = vertices[k]
        x1, y1 = vertices[(k + 1) % n]
        area += x0 * y1 - x1 * y0
    return 0.5 * area


def clip_polygon(vertices, inside, intersect):
    """Sutherland-Hodgman against one edge, with Python lists."""
    out = []
    n = len(vertices)
    for k in range(n):
        current, previous = vertices[k], vertices[k - 1]
        if inside(current):
            if not inside(previous):
                out.append(intersect(previous, current))
            out.append(current)
        elif inside(previous):
            out.append(intersect(previous, current))
    return out


def rectangle_cell_overlap(vertices, x0, y0, x1, y1):
    """Area of a convex polygon (list of (x, y)) inside [x0, x1] x [y0, y1]."""

    def cut_x(limit, keep_below):
        def inside(v):
            return v[0] <= limit if keep_below else v[0] >= limit

        def intersect(p, q):
            t = (limit - p[0]) / (q[0] - p[0])
            return (limit, p[1] + t * (q[1] - p[1]))

        return inside, intersect

    def cut_y(limit, keep_below):
        def inside(v):
            return v[1] <= limit if keep_below else v[1] >= limit

        def intersect(p, q):
            t = (limit - p[1]) / (q[1] - p[1])
            return (p[0] + t * (q[0] - p[0]), limit)

        return inside, intersect

    poly = [tuple(map(float, v)) for v in vertices]
    for inside, intersect in (cut_x(x0, False), cut_x(x1, True), cut_y(y0, False), cut_y(y1, True)):
        if not poly:
            return 0.0
        poly = clip_polygon(poly, inside, intersect)
    return abs(shoelace(poly)) if len(poly) >= 3 else 0.0


# --- frames and camera ----------------------------------------------------------------------


def keypoints_of(model, gamma):
    mean, basis = _np(model.mean), _np(model.basis)
    out = mean.copy()
    for s, g in enumerate(_np(gamma)):
        out += g * basis[s]
    return out


def vehicle_to_camera(obs, t, theta, points_v):
    rot, origin = _np(obs.ground.rotation), _np(obs.ground.origin)
    c, s = math.cos(theta), math.sin(theta)
    out = []
    for x, y, z in _np(points_v):
        g = np.array([c * x - s * y + t[0], s * x + c * y + t[1], z])
        out.append(rot @ g + origin)
    return np.array(out).reshape(-1, 3)


def camera_to_vehicle(obs, t, theta, points_c):
    rot, origin = _np(obs.ground.rotation), _np(obs.ground.origin)
    c, s = math.cos(theta), math.sin(theta)
    out = []
    for p in _np(points_c):
        g = rot.T @ (p - origin)
        dx, dy = g[0] - t[0], g[1] - t[1]
        out.append([c * dx + s * dy, -s * dx + c * dy, g[2]])
    return np.array(out).reshape(-1, 3)


def project(obs, point, right=False):
    fx, fy, cx, cy, b = (
        float(obs.rig.fx),
        float(obs.rig.fy),
        float(obs.rig.cx),
        float(obs.rig.cy),
        float(obs.rig.baseline),
    )
    x, y, z = point
    u = fx * (x - (b if right else 0.0)) / z + cx
    return np.array([u, fy * y / z + cy])


def viewpoint(t, theta):
    return (math.pi + math.atan2(t[1], t[0]) - theta) % (2 * math.pi)


def view_bins(model, obs, t, theta):
    n_az = model.visibility_keypoints.shape[1]
    az = int(round(math.degrees(viewpoint(t, theta)) * n_az / 360.0)) % n_az
    elev = math.atan2(float(obs.camera_height), math.hypot(t[0], t[1]))
    e = int(np.argmin(np.abs(_np(model.elevations) - elev)))
    return e, az


def state_values(state):
    return _np(state.translation), float(state.heading), _np(state.shape)


# --- terms ----------------------------------------------------------------------------------


def e_3d(state, obs, model):
    t, theta, gamma = state_values(state)
    mask = np.asarray(obs.point_mask)
    if not mask.any():
        return 0.0
    points_v = camera_to_vehicle(obs, t, theta, _np(obs.points)[mask])
    triangles = keypoints_of(model, gamma)[np.asarray(model.faces)]
    d = mesh_distance(points_v, triangles)
    sigma = _np(obs.point_sigma)[mask]
    total = 0.0
    for di, si in zip(d, sigma, strict=True):
        huber = di**2 if di <= si else 2 * si * di - si**2
        total += huber / (2 * si**2)
    return total / mask.sum()


def bilinear(heatmap, x, y):
    """Heatmap value at continuous heatmap coordinates (pixel centres at integers), 0 outside."""
    h, w = heatmap.shape
    total = 0.0
    for row in (math.floor(y), math.floor(y) + 1):
        for col in (math.floor(x), math.floor(x) + 1):
            weight = (1 - abs(x - col)) * (1 - abs(y - row))
            if 0 <= row < h and 0 <= col < w and weight > 0:
                total += weight * heatmap[row, col]
    return total


def to_heatmap(u, v, box, shape):
    h, w = shape
    return (u - box[0]) / (box[2] - box[0]) * w - 0.5, (v - box[1]) / (box[3] - box[1]) * h - 0.5


def inside(uv, box):
    return box[0] <= uv[0] <= box[2] and box[1] <= uv[1] <= box[3]


def e_keypoint(state, obs, model):
    t, theta, gamma = state_values(state)
    appearance = np.asarray(model.appearance)
    kps_c = vehicle_to_camera(obs, t, theta, keypoints_of(model, gamma)[appearance])
    e, az = view_bins(model, obs, t, theta)
    table = np.asarray(model.visibility_keypoints)[e, az]
    heat = _np(obs.keypoint_heatmaps)
    boxes = [_np(obs.box_left), _np(obs.box_right)]
    crops = _np(obs.heatmap_boxes)
    total, count = 0.0, 0
    for c, (point, k) in enumerate(zip(kps_c, appearance, strict=True)):
        if not table[k] or point[2] <= MIN_DEPTH:
            continue
        uvs = [project(obs, point), project(obs, point, right=True)]
        if not (inside(uvs[0], boxes[0]) and inside(uvs[1], boxes[1])):
            continue
        count += 1
        for i in range(2):
            x, y = to_heatmap(*uvs[i], crops[i], heat.shape[2:])
            value = min(max(bilinear(heat[i, c], x, y), 0.0), 1 - EPS_HEAT)
            total += math.log(1 - value)
    return total / (2 * count) if count else 0.0


def e_wireframe(state, obs, model, sigma_model=0.10):
    t, theta, gamma = state_values(state)
    kps_c = vehicle_to_camera(obs, t, theta, keypoints_of(model, gamma))
    e, az = view_bins(model, obs, t, theta)
    table = np.asarray(model.visibility_edges)[e, az]
    edges, sides = np.asarray(model.edges), np.asarray(model.edge_sides)
    heat = _np(obs.wireframe_heatmaps)
    h, w = heat.shape[2:]
    fx = float(obs.rig.fx)
    total = 0.0
    for i in range(2):
        box = _np(obs.heatmap_boxes)[i]
        for side in range(SIDES):
            blurred = np.zeros((h, w))
            members = [
                k
                for k in range(len(edges))
                if sides[k, side]
                and table[k]
                and kps_c[edges[k, 0], 2] > MIN_DEPTH
                and kps_c[edges[k, 1], 2] > MIN_DEPTH
            ]
            for row in range(h):
                for col in range(w):
                    u = box[0] + (col + 0.5) * (box[2] - box[0]) / w
                    v = box[1] + (row + 0.5) * (box[3] - box[1]) / h
                    best = 0.0
                    for k in members:
                        a3, b3 = kps_c[edges[k, 0]], kps_c[edges[k, 1]]
                        s = fx * sigma_model / ((a3[2] + b3[2]) / 2)
                        a2, b2 = project(obs, a3, i == 1), project(obs, b3, i == 1)
                        q = closest_point_on_segment(np.array([u, v]), a2, b2)
                        d_sq = (u - q[0]) ** 2 + (v - q[1]) ** 2
                        best = max(best, math.exp(-d_sq / (2 * s**2)))
                    blurred[row, col] = best
            heatmap = heat[i, side]
            if blurred.sum() == 0 or heatmap.sum() == 0:
                bc = 0.0
            else:
                bc = float(np.sum(np.sqrt(blurred / blurred.sum() * heatmap / heatmap.sum())))
            total += math.log(1 - min(max(bc, 0.0), 1 - EPS_BC))
    return 0.5 * total


def e_position(state, obs, model):
    t, theta, gamma = state_values(state)
    kps = keypoints_of(model, gamma)
    x_lo, x_hi = kps[:, 0].min(), kps[:, 0].max()
    y_lo, y_hi = kps[:, 1].min(), kps[:, 1].max()
    c, s = math.cos(theta), math.sin(theta)
    corners = [
        (c * x - s * y + t[0], s * x + c * y + t[1])
        for x, y in ((x_lo, y_lo), (x_hi, y_lo), (x_hi, y_hi), (x_lo, y_hi))
    ]
    area = (x_hi - x_lo) * (y_hi - y_lo)
    rho, unknown = _np(obs.freespace_rho), np.asarray(obs.freespace_unknown)
    ox, oy = _np(obs.freespace_origin)
    cell = float(obs.freespace_cell_size)
    total = 0.0
    for ix in range(rho.shape[0]):
        for iy in range(rho.shape[1]):
            r = 0.0 if unknown[ix, iy] else min(max(rho[ix, iy], 0.0), 1 - EPS_RHO)
            if r == 0.0:
                continue
            x0, y0 = ox + ix * cell, oy + iy * cell
            total += math.log(1 - r) * rectangle_cell_overlap(corners, x0, y0, x0 + cell, y0 + cell)
    origin_c = vehicle_to_camera(obs, t, theta, np.zeros((1, 3)))[0]
    depth = max(origin_c[2], MIN_DEPTH)
    sigma = depth**2 / (float(obs.rig.fx) * float(obs.rig.baseline))
    lam = min(1.0, cell / sigma)
    return -lam / area * total


def e_orientation(state, obs):
    t, theta, _ = state_values(state)
    vp = viewpoint(t, theta)
    probs = _np(obs.viewpoint_probs)
    width = 2 * math.pi / len(probs)
    p = probs[int(vp // width) % len(probs)]
    agreement = (1 + math.cos(float(obs.viewpoint_mode) - vp)) / 2
    return -math.log(max(p, EPS_PROB)) - math.log(max(agreement, EPS_PROB))


def e_shape(state, obs, model):
    gamma = _np(state.shape)
    total = 0.0
    for tau, prob in enumerate(_np(obs.type_probs)):
        for s_index, g in enumerate(gamma):
            total += prob * (g - float(model.type_modes[tau, s_index])) ** 2 / 2
    return total / len(gamma)


def e_shape_mean(state):
    gamma = _np(state.shape)
    return sum(g * g / 2 for g in gamma) / len(gamma)


VARIANTS = {
    "base": ("3d", "shape_mean"),
    "base_s": ("3d", "shape"),
    "base_s_p_o": ("3d", "shape", "position", "orientation"),
    "base_k_w": ("3d", "keypoint", "wireframe", "shape_mean"),
    "full": ("3d", "keypoint", "wireframe", "position", "orientation", "shape"),
}


def term_value(name, state, obs, model, sigma_model=0.10):
    return {
        "3d": lambda: e_3d(state, obs, model),
        "keypoint": lambda: e_keypoint(state, obs, model),
        "wireframe": lambda: e_wireframe(state, obs, model, sigma_model),
        "position": lambda: e_position(state, obs, model),
        "orientation": lambda: e_orientation(state, obs),
        "shape": lambda: e_shape(state, obs, model),
        "shape_mean": lambda: e_shape_mean(state),
    }[name]()
