"""The gripper's opening in every frame of a video, from its depth images and the fitted arm.

The fingers' closing motion is a few pixels, which neither their raw tracks nor their colours resolve on
robosuite's Panda (docs/robosuite.md). A depth sensor sees it. At the opening g, the fingers'
pixels that no nearer link covers should show the fingers' own depth r(u; q, g). Per frame and candidate
opening the evidence is

    s_t(g) = #{|z − r| ≤ τ} − #{z > r + τ} − λ #{z < r − τ}.

Pixels where the sensor sees past the fingers count against g (open fingers over the table). Those where it
sees something nearer count λ against it: fingers closed into the object they hold. An occluder in front
costs every g alike. Frame by frame that evidence is noisy: where the fingers hide, every closure ties. The
fingers move at a bounded speed, so the opening path maximises Σ_t s_t(g_t) with the separation changing by
at most v_max / fps per frame, by dynamic programming (Viterbi).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..errors import InvalidInputError
from ..robot import Robot
from .masks import kinematic_render

DEPTH_TOLERANCE_M = 0.01
"""τ: about 2σ of a D400-class sensor's axial noise at 1 m (4.6 mm, :mod:`ecflow_opt.sim.depth_noise`)."""
NEARER_WEIGHT = 0.5  # λ
FINGER_SPEED_M_S = 0.25
"""The fingers' separation changes at most this fast (robosuite's Panda closed 3 cm in 0.16 s in the recorded
training demos)."""


def depth_scores(robot: Robot, camera: Camera, q: np.ndarray, openings: np.ndarray, depth: np.ndarray,
                 fingers, tol_m: float = DEPTH_TOLERANCE_M, nearer_weight: float = NEARER_WEIGHT) -> np.ndarray:
    """s(g) of each opening (a row of ``openings`` (K, k)) on the arm at ``q``, against the sensor's ``depth``
    (H, W), m, 0 where it reports nothing; ``fingers``: the finger link indices."""
    fingers = list(fingers)
    others = np.setdiff1d(np.arange(len(robot.links)), fingers)
    arm, arm_z = kinematic_render(robot, camera, q, openings[0], links=others, depth=True)
    scores = np.zeros(len(openings))
    for k, g in enumerate(openings):
        labels, r = kinematic_render(robot, camera, q, g, links=fingers, depth=True)
        seen = (labels >= 0) & ~((arm >= 0) & (arm_z < r)) & (depth > 0)
        z, r = depth[seen], r[seen]
        scores[k] = (np.sum(np.abs(z - r) <= tol_m) - np.sum(z > r + tol_m)
                     - nearer_weight * np.sum(z < r - tol_m))
    return scores


def bounded_speed_path(scores: np.ndarray, separations: np.ndarray, max_step_m: float, start: int) -> np.ndarray:
    """The opening indices (F,) that maximise Σ_t scores[t, k_t] (scores (F, K), row 0 unused) from k_0 =
    ``start``, each step changing the separation (``separations`` (K,), m) by at most ``max_step_m``."""
    scores = np.asarray(scores, dtype=float)
    n_frames, n = scores.shape
    if len(separations) != n or not 0 <= start < n or not max_step_m >= 0:
        raise InvalidInputError("bounded_speed_path needs K separations, a start index in range and "
                                "max_step_m >= 0")
    allowed = np.abs(separations[:, None] - separations[None, :]) <= max_step_m + 1e-12
    value = np.full(n, -np.inf)
    value[start] = 0.0
    back = np.zeros((n_frames, n), dtype=int)
    for t in range(1, n_frames):
        reach = np.where(allowed, value[:, None], -np.inf)  # from k' (rows) to k (columns)
        back[t] = np.argmax(reach, axis=0)
        value = reach[back[t], np.arange(n)] + scores[t]
    path = np.zeros(n_frames, dtype=int)
    path[-1] = int(np.argmax(value))
    for t in range(n_frames - 1, 0, -1):
        path[t - 1] = back[t, path[t]]
    return path
