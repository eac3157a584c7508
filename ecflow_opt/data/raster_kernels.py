"""The kinematic renderer's rasteriser compiled by numba: the rule of :func:`ecflow_opt.data.masks.rasterize`,
one triangle at a time, link by link.

Per triangle: the line (A, B, C) of each edge, normalised and signed so that A u + B v + C is the signed
distance to it, positive inside. It covers the pixel centres of its square box (scanned by size groups, as
the numpy rasteriser scans them) whose distance to every edge is at least −``COVER_PX`` (compared in float32,
as there). The depth there is 1/z = Σ_k b_k / z_k over the barycentric weights b_k = clip(d_k ℓ_k / |2A|, 0, 1),
kept within the triangle's own depths; the z-buffer keeps the nearest, a later triangle winning a tie.
Importing this module imports numba (the ``robosuite`` or ``jit`` extra); :mod:`ecflow_opt.data.masks` falls
back to numpy without it.
"""

from __future__ import annotations

import math

import numpy as np

from ..optional import require

numba = require("numba", "jit")
kernel = numba.njit(cache=True, nogil=True)


@kernel
def _edge(p0, p1, q0, q1):
    """The normalised line (A, B, C) through p and q, positive on the inside of a triangle turned towards the
    camera (its signed area negative), and its length."""
    e0, e1 = q0 - p0, q1 - p1
    length = max(math.hypot(e0, e1), 1e-12)
    A, B = e1 / length, -e0 / length
    return A, B, -(A * p0 + B * p1), length


@kernel
def project_vertices(vertices, vertex_range, drawn, poses, T_wc, K, uv, z):
    """The link-frame vertices (V, 3) of each ``drawn`` link l (``vertex_range[l]``: its [start, stop)) posed
    by its pose ``poses[l]`` (4x4 world), then seen by the camera at ``T_wc`` (4x4) of intrinsics K: pixels into
    ``uv`` (V, 2) and camera-frame depths into ``z`` (V,), as :meth:`ecflow_opt.camera.Camera.project` computes
    them (NaN pixels behind the camera)."""
    for link in range(vertex_range.shape[0]):
        if drawn[link]:
            _project_link(vertices, vertex_range[link, 0], vertex_range[link, 1], poses[link], T_wc, K, uv, z)


@kernel
def _project_link(vertices, start, stop, T, T_wc, K, uv, z):
    for i in range(start, stop):
        x0, x1, x2 = vertices[i, 0], vertices[i, 1], vertices[i, 2]
        d0 = T[0, 0] * x0 + T[0, 1] * x1 + T[0, 2] * x2 + T[0, 3] - T_wc[0, 3]
        d1 = T[1, 0] * x0 + T[1, 1] * x1 + T[1, 2] * x2 + T[1, 3] - T_wc[1, 3]
        d2 = T[2, 0] * x0 + T[2, 1] * x1 + T[2, 2] * x2 + T[2, 3] - T_wc[2, 3]
        c0 = d0 * T_wc[0, 0] + d1 * T_wc[1, 0] + d2 * T_wc[2, 0]
        c1 = d0 * T_wc[0, 1] + d1 * T_wc[1, 1] + d2 * T_wc[2, 1]
        c2 = d0 * T_wc[0, 2] + d1 * T_wc[1, 2] + d2 * T_wc[2, 2]
        z[i] = c2
        if c2 <= 0.0:
            uv[i, 0], uv[i, 1] = np.nan, np.nan
            continue
        x, y = c0 / c2, c1 / c2
        uv[i, 0] = K[0, 0] * x + K[0, 1] * y + K[0, 2]
        uv[i, 1] = K[1, 1] * y + K[1, 2]


@kernel
def render(uv, z, faces, face_range, drawn, near, cover_px, groups, labels, zbuf):
    """Rasterise the triangles ``faces`` (F, 3) of vertex pixels ``uv`` (V, 2) and depths ``z`` (V,) of each
    ``drawn`` link l (``face_range[l]``: its faces' [start, stop)), labelled l, into ``labels`` (H, W, int32,
    -1 preset) and ``zbuf`` (H, W, float32, +inf preset), in link order; faces with a vertex nearer than
    ``near`` or turned away from the camera (e₁ × e₂ ≥ 0 in pixels) are skipped. A triangle whose box
    spans s pixels is scanned over the first of the box sizes ``groups`` (ascending) not below s (s where
    none is), as the numpy rasteriser scans its size groups."""
    L, scale = np.empty((3, 3)), np.empty(3)
    for link in range(face_range.shape[0]):
        if drawn[link]:
            for f in range(face_range[link, 0], face_range[link, 1]):
                _triangle(uv, z, faces[f], link, near, cover_px, groups, labels, zbuf, L, scale)


@kernel
def _triangle(uv, z, face, label, near, cover_px, groups, labels, zbuf, L, scale):
    """One triangle of :func:`render`; ``L`` (3, 3) and ``scale`` (3,) are scratch."""
    a, b, c = face[0], face[1], face[2]
    za, zb, zc = z[a], z[b], z[c]
    if not (za > near and zb > near and zc > near):
        return
    ua, va, ub, vb, uc, vc = uv[a, 0], uv[a, 1], uv[b, 0], uv[b, 1], uv[c, 0], uv[c, 1]
    area = (ub - ua) * (vc - va) - (vb - va) * (uc - ua)
    if not area < 0.0 or abs(area) <= 1e-9:  # turned away, or degenerate
        return
    px, py = (ua, ub, uc), (va, vb, vc)
    for k in range(3):
        i, j = (k + 1) % 3, (k + 2) % 3
        A, B, C, length = _edge(px[i], py[i], px[j], py[j])
        L[k, 0], L[k, 1], L[k, 2] = A, B, C
        scale[k] = length / -area
    lo_u, lo_v = int(math.ceil(min(ua, ub, uc) - cover_px)), int(math.ceil(min(va, vb, vc) - cover_px))
    span = max(int(math.floor(max(ua, ub, uc) + cover_px)) - lo_u,
               int(math.floor(max(va, vb, vc) + cover_px)) - lo_v) + 1
    size = span
    for g in groups:
        if g >= span:
            size = g
            break
    _fill(L, scale, lo_u, lo_v, size, za, zb, zc, np.float32(-cover_px), label, labels, zbuf)


@kernel
def _fill(L, scale, lo_u, lo_v, size, za, zb, zc, c32, label, labels, zbuf):
    """The pixel centres of the ``size`` x ``size`` box from (lo_u, lo_v) that the triangle of edge lines L
    covers: their depths, z-buffered."""
    height, width = labels.shape
    zmin, zmax = min(za, zb, zc), max(za, zb, zc)
    for v in range(max(lo_v, 0), min(lo_v + size, height)):
        for u in range(max(lo_u, 0), min(lo_u + size, width)):
            fu, fv = np.float32(u), np.float32(v)
            inside = True
            for k in range(3):
                if np.float32(L[k, 0]) * fu + np.float32(L[k, 1]) * fv + np.float32(L[k, 2]) < c32:
                    inside = False
                    break
            if not inside:
                continue
            w0 = min(max((L[0, 0] * u + L[0, 1] * v + L[0, 2]) * scale[0], 0.0), 1.0)
            w1 = min(max((L[1, 0] * u + L[1, 1] * v + L[1, 2]) * scale[1], 0.0), 1.0)
            w2 = min(max((L[2, 0] * u + L[2, 1] * v + L[2, 2]) * scale[2], 0.0), 1.0)
            depth = (w0 + w1 + w2) / max(w0 * (1.0 / za) + w1 * (1.0 / zb) + w2 * (1.0 / zc), 1e-12)
            d = np.float32(min(max(depth, zmin), zmax))
            if d <= zbuf[v, u]:
                zbuf[v, u] = d
                labels[v, u] = label
