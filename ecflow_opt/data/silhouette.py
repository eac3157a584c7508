"""The robot's outline in an image, and the arm configuration whose rendered outline lies on it.

A tracker's chain of frame-to-frame fits drifts; the robot's outline against the scene is an absolute cue in
every frame. Frame 0's kinematic mask (the robot's meshes at the known frame-0 joint state) labels the pixels of
frame 0 robot or scene, which gives a colour model of each: P(robot | c) = n_robot(c) / (n_robot(c) + n_scene(c))
over quantised RGB colours c (:class:`ColourModel`). In a later frame, the rendered outline of the fitted arm is
matched to the nearest robot-to-scene transition of that probability along each outline pixel's normal
(:func:`outline_matches`), and the configuration is corrected by Gauss-Newton on the point-to-line distances
(:func:`align_to_outline`): min_q Σ_i ρ(n_iᵀ(π(X_i(q)) − y_i)) + λ‖q − q_start‖², re-rendering and re-matching a
few times (iterative closest point). Outline pixels are lifted onto their links from the render's depth at the
current estimate, so the fit moves the arm's surface, not the image. The fingers' few pixels of closing motion
are judged by the whole of their rendered shape instead (:func:`best_opening`).
"""

from __future__ import annotations

import numpy as np

from ..camera import Camera
from ..errors import InvalidInputError
from ..kinematics import frame_poses, point_jacobians
from ..points import link_coordinates, link_points_to_world
from ..robot import Robot
from .frame_fit import damped_step
from .masks import kinematic_render

COLOUR_LEVELS = 16  # quantisation levels per RGB channel of the colour model
SEARCH_PX = 8.0  # how far along an outline pixel's normal its match is sought, each way
SEARCH_STEP_PX = 0.5
CONTRAST_PX = 2.0  # a match needs P(robot) > 0.7 this far inside and < 0.3 this far outside
PROBABILITY_BLUR_PX = 0.7  # Gaussian σ of the probability image (sub-pixel transitions)
NORMAL_BLUR_PX = 1.5  # Gaussian σ of the rendered mask whose gradient gives the outline's normals
OUTLINE_ITERATIONS = 3  # render-match-fit rounds per frame
GAUSS_NEWTON_STEPS = 6  # per round
CAUCHY_SCALE_PX = 1.0  # robust loss scale of the point-to-line residuals
DAMPING_PX2_PER_RAD2 = 10.0  # λ: a step is damped towards the round's start (Levenberg-Marquardt)
SEPARATION_BAND_PX = 4  # the band each side of a mask's border in which a colour model's separation is measured
PROBABILITY_FLOOR = 1e-3  # P(robot) is kept within [ε, 1 − ε] in a log-likelihood ratio


class ColourModel:
    """P(robot | colour) from one labelled image: quantised RGB histograms of the robot's pixels and the
    scene's (each a pixel away from the mask's border), with one prior count of each per colour."""

    def __init__(self, image: np.ndarray, robot_mask: np.ndarray):
        import cv2

        image, robot_mask = np.asarray(image), np.asarray(robot_mask, dtype=bool)
        if image.ndim != 3 or image.shape[2] != 3 or image.shape[:2] != robot_mask.shape:
            raise InvalidInputError(f"need an RGB image (H, W, 3) and its mask (H, W); got {image.shape} and "
                                    f"{robot_mask.shape}")
        m, k = robot_mask.astype(np.uint8), np.ones((3, 3), np.uint8)
        inside, outside = cv2.erode(m, k).astype(bool), ~cv2.dilate(m, k).astype(bool)
        c = self._bins(image)
        n_robot = np.bincount(c[inside], minlength=COLOUR_LEVELS**3)
        n_scene = np.bincount(c[outside], minlength=COLOUR_LEVELS**3)
        self.table = ((n_robot + 0.5) / (n_robot + n_scene + 1.0)).astype(np.float32)

    def separation(self, image: np.ndarray, robot_mask: np.ndarray) -> float:
        """How well the model tells robot from scene where outlines are matched: the balanced accuracy of
        P(robot) > 0.5 over the pixels within :data:`SEPARATION_BAND_PX` inside and outside the border of
        ``robot_mask`` in ``image``, ½ (P̄_in[P > ½] + P̄_out[P < ½]): 1 separates them, ½ is chance."""
        import cv2

        m, k = np.asarray(robot_mask, dtype=np.uint8), np.ones((3, 3), np.uint8)
        mask = m.astype(bool)
        inner = mask & ~cv2.erode(m, k, iterations=SEPARATION_BAND_PX).astype(bool)
        outer = ~mask & cv2.dilate(m, k, iterations=SEPARATION_BAND_PX).astype(bool)
        if not inner.any() or not outer.any():
            return 0.5
        p = self.probability(image)
        return 0.5 * float(np.mean(p[inner] > 0.5) + np.mean(p[outer] < 0.5))

    @staticmethod
    def _bins(image: np.ndarray) -> np.ndarray:
        c = np.asarray(image).astype(np.int64) * COLOUR_LEVELS // 256
        return (c[..., 0] * COLOUR_LEVELS + c[..., 1]) * COLOUR_LEVELS + c[..., 2]

    def probability(self, image: np.ndarray) -> np.ndarray:
        """P(robot) per pixel (H, W), lightly blurred so that its 0.5 crossing is sub-pixel."""
        import cv2

        return cv2.GaussianBlur(self.table[self._bins(image)], (0, 0), PROBABILITY_BLUR_PX)


def outline_matches(robot: Robot, camera: Camera, q: np.ndarray, gripper, probability: np.ndarray,
                    links: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Outline pixels of ``links`` in the render at ``q`` (every other one) matched to the image's robot outline.

    Returns (link_of (M,), p_link (M, 3), target (M, 2), normal (M, 2)): each matched outline pixel's link and
    link-frame position, the transition it is matched to, and its outward unit normal.
    """
    import cv2

    labels, zbuf = kinematic_render(robot, camera, q, gripper, depth=True)
    robot_px = (labels >= 0).astype(np.uint8)
    edge = robot_px.astype(bool) & ~cv2.erode(robot_px, np.ones((3, 3), np.uint8)).astype(bool)
    v, u = np.nonzero(edge & np.isin(labels, links))
    keep = (u + v) % 2 == 0
    u, v = u[keep], v[keep]
    smooth = cv2.GaussianBlur(robot_px.astype(np.float32), (0, 0), NORMAL_BLUR_PX)
    normal = -np.stack([cv2.Sobel(smooth, cv2.CV_32F, 1, 0)[v, u], cv2.Sobel(smooth, cv2.CV_32F, 0, 1)[v, u]], 1)
    length = np.linalg.norm(normal, axis=1)
    ok = length > 1e-6
    u, v, normal = u[ok], v[ok], normal[ok] / length[ok, None]
    pix = np.stack([u, v], 1).astype(float)
    offset, found = _transition(probability, pix, normal)
    u, v, pix, normal = u[found], v[found], pix[found], normal[found]
    link_of = labels[v, u].astype(int)
    X = camera.unproject(pix, zbuf[v, u].astype(float))
    return link_of, link_coordinates(robot, q, X, link_of), pix + offset[found, None] * normal, normal


def _transition(probability: np.ndarray, pix: np.ndarray, normal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Along each pixel's normal, the signed offset (px) of the nearest robot-to-scene crossing of P = 0.5 with
    clear contrast on both sides; and whether there is one."""
    import cv2

    s = np.arange(-SEARCH_PX, SEARCH_PX + 1e-9, SEARCH_STEP_PX)
    pts = (pix[:, None, :] + s[None, :, None] * normal[:, None, :]).astype(np.float32)
    p = cv2.remap(probability, pts[..., 0], pts[..., 1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE) \
        if len(pix) else np.zeros((0, len(s)), np.float32)
    crossing = (p[:, :-1] > 0.5) & (p[:, 1:] <= 0.5)
    distance = np.where(crossing, np.abs(s[:-1] + SEARCH_STEP_PX / 2), np.inf)
    k = np.argmin(distance, axis=1) if len(pix) else np.zeros(0, dtype=int)
    rows, reach = np.arange(len(pix)), int(round(CONTRAST_PX / SEARCH_STEP_PX))
    found = np.isfinite(distance[rows, k]) if len(pix) else np.zeros(0, dtype=bool)
    found &= (p[rows, np.clip(k - reach, 0, len(s) - 1)] > 0.7) & (p[rows, np.clip(k + 1 + reach, 0, len(s) - 1)] < 0.3)
    a, b = p[rows, k], p[rows, np.minimum(k + 1, len(s) - 1)]
    return s[k] + SEARCH_STEP_PX * (a - 0.5) / np.maximum(a - b, 1e-6), found


def align_to_outline(robot: Robot, camera: Camera, q: np.ndarray, gripper, probability: np.ndarray,
                     links: np.ndarray, rounds: int | None = None) -> np.ndarray:
    """The configuration near ``q`` whose rendered outline of ``links`` lies on the image's robot outline
    (``probability``, from :meth:`ColourModel.probability`); ``q`` itself where nothing matches."""
    q = np.asarray(q, dtype=float)
    for _ in range(OUTLINE_ITERATIONS if rounds is None else rounds):
        link_of, p_link, target, normal = outline_matches(robot, camera, q, gripper, probability, links)
        if len(link_of) < robot.n_dof:
            break
        q = _gauss_newton(robot, camera, q, link_of, p_link, target, normal)
    return q


def _gauss_newton(robot: Robot, camera: Camera, q: np.ndarray, link_of, p_link, target, normal) -> np.ndarray:
    """min_q Σ ρ(n_iᵀ(π(X_i(q)) − y_i)) + λ‖q − q_start‖², Cauchy ρ by iteratively reweighted least squares."""
    start, damping = q.copy(), DAMPING_PX2_PER_RAD2 * np.eye(robot.n_dof)
    for _ in range(GAUSS_NEWTON_STEPS):
        X = link_points_to_world(frame_poses(robot, q), link_of, p_link)
        uv, _ = camera.project(X)
        J = np.einsum("ij,ijk->ik", normal, camera.project_jacobian(X) @ point_jacobians(robot, q, link_of, p_link))
        r = np.einsum("ij,ij->i", uv - target, normal)
        w = 1.0 / (1.0 + (r / CAUCHY_SCALE_PX) ** 2)
        q = np.clip(q + damped_step(J, r, w, damping, q - start), robot.lower, robot.upper)
    return q


def best_opening(robot: Robot, camera: Camera, q: np.ndarray, openings: np.ndarray, probability: np.ndarray,
                 fingers, coarse: int = 1) -> int:
    """The index of the gripper opening (a row of ``openings`` (K, k), ordered by closure) whose fingers on the
    arm at ``q`` best explain the image's colours (``probability``, from :meth:`ColourModel.probability`): the
    most likely labelling of the image, robot where the render at (q, g) has the robot and scene elsewhere.
    Up to a constant shared by all openings its log-likelihood is
    s(g) = Σ_{u ∈ F(g) − A} ln(P(u) / (1 − P(u))), with F(g) the pixels of the ``fingers`` (link indices) and
    A those of every other link, which g does not move. Searched on every ``coarse``-th opening, then on
    every opening around the best."""
    fingers = list(fingers)
    others = np.setdiff1d(np.arange(len(robot.links)), fingers)
    arm = kinematic_render(robot, camera, q, openings[0], links=others)[0] >= 0
    p = np.clip(probability, PROBABILITY_FLOOR, 1.0 - PROBABILITY_FLOOR).astype(float)
    logit = np.where(arm, 0.0, np.log(p) - np.log1p(-p))

    def best(ks: np.ndarray) -> int:
        return int(ks[np.argmax([logit[kinematic_render(robot, camera, q, openings[k], links=fingers)[0] >= 0].sum()
                                 for k in ks])])

    k = best(np.arange(0, len(openings), coarse))
    return best(np.arange(max(k - coarse + 1, 0), min(k + coarse, len(openings))))
