"""``lk+kinematic``: raw point tracks refined through the robot's own kinematics.

A tracker such as Lucas-Kanade drifts on smooth, uniformly coloured links and loses points behind others. The
robot explains its own points' motion with a handful of joint angles, so the refinement fits them:

1. **Lift** each query pixel onto the robot's surface at frame 0 from the robot model, the camera calibration
   and the frame-0 joint state alone (:func:`~ecflow_opt.data.masks.kinematic_render`'s depth), giving its link
   j and link-frame coordinates p_i. No depth sensor is needed.
2. **Fit** the arm's joint trajectory q_1..q_{F−1} with ``solve_horizon``'s multi-horizon NLP (robust Cauchy
   loss, visibility weights, link balance), window by window of ``window`` frames, each window starting from
   the previous one's last configuration: min Σ_t Σ_i w_{i,t} ρ(‖π(T_j(q_t) p_i) − uv^raw_{i,t}‖²). What it
   fits are not the query points but the robot's own well-textured features (corners inside the silhouette of
   its moving links at the window's start, lifted like the queries), tracked by the base tracker through the
   window: a tracker slides along a smooth link, not at a corner, and restarting every window keeps its drift
   within one window. Beside them, anchors: corners of frame 0 (lifted at its known configuration) tracked
   through the whole video for as long as the tracker's forward-backward check holds, so that the chain of
   windows cannot wander off frame 0's configuration.
3. **Refit each frame** to the window's features at that frame with a prior that the hand keeps frame 0's
   world orientation where the image does not say otherwise (:mod:`.frame_fit`): the hand's roll is seen by
   few features, and by none while it hides behind the arm.
4. **Lay on the depth, or on the outline**: a chain of relative fits drifts, and the distal joints are weakly
   seen by a few features. Where the video has depth, each frame's fit is corrected so that the arm's rendered
   surface lies on the sensor's (:mod:`.depth_fit`): the depth also fixes how far along the camera's rays the
   arm stands, which pixels cannot. (On robosuite's training videos the outline step below, run after the
   features' fit, turned fits within 1 cm into 5-15 cm misses; docs/robosuite.md.) Without depth, the robot's
   outline against the scene is seen in every frame: each frame's fit is corrected so
   that the rendered outline of the arm lies on the image's (:mod:`.silhouette`: a colour model of robot and
   scene from frame 0's kinematic mask, less what the video's depth shows hidden where it has depth; outline
   pixels matched along their normals, Gauss-Newton), starting from the corrected previous frame moved by the
   window fit's step; the next window starts from there. Only where frame 0's colours tell robot from scene
   along its outline (:meth:`~.silhouette.ColourModel.separation` ≥ :data:`MIN_OUTLINE_SEPARATION`): a grey
   arm over a grey scene has no outline to lay it on.
5. **Re-project** every point through the fitted kinematics, uv_{i,t} = π(T_j(q_t) p_i), visible where it is
   in the image and no nearer part of the robot covers it (the fitted model's own depth order).

The fingers, which the arm model (gripper joints locked) cannot explain, ride on the fitted hand at the opening
the video's depth shows (:mod:`.finger_depth`), or without depth at the one whose rendered shape best explains the
frame's colours (:meth:`KinematicRefinedTracker._outline_openings`), or, where frame 0's colours do not show the
outline either, their raw tracks (:meth:`KinematicRefinedTracker._track_openings`);
without a gripper state they, like points off the model's silhouette, keep their raw tracks. Only frame 0's joint and
gripper state is read: later joint states would be the actions the videos do not carry.
"""

from __future__ import annotations

import numpy as np

from ..errors import InvalidInputError
from ..flow import Flow
from ..gripper import closing_directions, finger_links, finger_separation
from ..kinematics import frame_poses, link_poses
from ..points import NO_LINK, PointFilter, link_coordinates, link_points_to_world, project_link_points
from ..robot import Robot
from ..robot_loading import load_robot
from ..solve import solve_horizon
from .depth_fit import align_to_depth
from .finger_depth import FINGER_SPEED_M_S, bounded_speed_path, depth_scores
from .frame_fit import ORIENTATION_PRIOR_PX2, fit_frame, hand_axes
from .masks import kinematic_mask, kinematic_render
from .silhouette import ColourModel, align_to_outline, best_opening
from .trackers import LucasKanadeTracker
from .video import Video

WINDOW_FRAMES = 8  # frames per fitted window (the solver's horizon T)
MAX_FEATURES = 300  # features the fit tracks per window
MIN_FEATURES = 12  # fewer, and the window holds the arm still
FEATURE_QUALITY = 0.01  # of the strongest corner's minimum eigenvalue (cv2.goodFeaturesToTrack)
FEATURE_SPACING_PX = 3
FEATURE_MARGIN_PX = 2  # features keep this far inside a link's silhouette (its border slides over the background)
OPENING_STEP_M = 0.001  # grid step of the fingers' closure
COARSE_OPENINGS = 4  # the outline's opening search first tries every this many grid steps
DEPTH_OPENING_STRIDE = 2  # the depth's opening search tries every this many grid steps (2 mm)
FINGER_ROBUST_PX = 5.0  # a raw finger track further off than this counts as this far
MIN_OUTLINE_SEPARATION = 0.7  # balanced accuracy of frame 0's colour model at the outline (0.5 = chance)
"""On the training videos (frame 0's kinematic mask less what the depth shows hidden): Meta-World's Sawyer
0.92-0.94; robosuite's Panda 0.77-0.88 on Door, Lift and Stack, 0.50 on PickPlaceCan, whose tracks the outline step
took from 1.4-1.9 px to 39 px median on moving points (docs/robosuite.md)."""
ORIENTATION_PRIOR_ON_DEPTH_PX2 = 10.0
"""λ of the hand's orientation prior where each frame's fit is then laid on the depth: the depth sees a turned
hand, and the default λ = 100 held robosuite Door's rolling hand back by up to 15° (p90 12°, against 6° at this
λ; chosen on robosuite training videos against their recorded joint states, docs/perception.md)."""
DEPTH_TOLERANCE_M = 0.01  # a point is hidden where the robot's own surface lies this much nearer
# every tracked point counts, moving or not, and a window is fitted even where the raw tracks leave residuals
# a plan would refuse: the fit's role is to explain the tracks, not to be executed
FIT_FILTER = PointFilter(min_consistent_pairs=0, min_motion_px=0.0)
FIT_OPTIONS = {"point_filter": FIT_FILTER, "link_balance": 1.0, "max_residual_px": np.inf}


class KinematicRefinedTracker:
    """Tracks of a base tracker (default Lucas-Kanade) refined through the robot's kinematics.

    Args:
        robot: the robot in the video (name, URDF or :class:`Robot`).
        base: the tracker whose raw tracks are refined (default :class:`LucasKanadeTracker`).
        anchors: also fit frame-0 features tracked through the whole video while the base tracker trusts them
            (its forward-backward check): they tie the window chain to frame 0's known configuration.
        outline: correct every frame's fit on the robot's outline in the image (:mod:`.silhouette`), where the
            depth does not correct it.
        orientation_prior: λ of the hand's orientation prior in each frame's refit (:mod:`.frame_fit`; 0: none);
            default :data:`~.frame_fit.ORIENTATION_PRIOR_PX2`, or :data:`ORIENTATION_PRIOR_ON_DEPTH_PX2` where
            the fit is laid on the depth (:meth:`orientation_prior_for`).
        depth_fit: lay every frame's fit on the video's depth instead, where the video has depth (:mod:`.depth_fit`).
        fit_options: ``solve_horizon`` options of the fit, over :data:`FIT_OPTIONS`.
        window: frames per fitted window.
        depth_tolerance_m: the self-occlusion test's tolerance.
    """

    name = "lk+kinematic"

    def __init__(self, robot: str | Robot, base=None, window: int = WINDOW_FRAMES,
                 depth_tolerance_m: float = DEPTH_TOLERANCE_M, anchors: bool = True, outline: bool = True,
                 orientation_prior: float | None = None, depth_fit: bool = True, **fit_options):
        if window < 1:
            raise InvalidInputError(f"window must be >= 1 frames, got {window}")
        self.robot, self.base = load_robot(robot), base or LucasKanadeTracker()
        self.window, self.depth_tolerance_m = int(window), float(depth_tolerance_m)
        self.fit_options = {**FIT_OPTIONS, **fit_options}
        if orientation_prior is not None and not orientation_prior >= 0:  # NaN too
            raise InvalidInputError(f"orientation_prior must be >= 0 (px²), got {orientation_prior}")
        self.anchors, self.outline = anchors, outline
        self.orientation_prior = None if orientation_prior is None else float(orientation_prior)
        self.depth_fit = bool(depth_fit)
        self.last_fit: np.ndarray | None = None  # the fitted joint trajectory (F, n) of the last video
        self.last_openings: np.ndarray | None = None  # and its gripper joint positions (F, k)
        self.last_separation: float | None = None  # frame 0's colour separation at the outline (outline on)

    def track(self, video: Video, queries: np.ndarray) -> np.ndarray:
        if video.camera is None or video.q is None:
            raise InvalidInputError(f"the {self.name} tracker needs the camera calibration and the frame-0 joint "
                                    f"state; video {video.name!r} lacks {'camera' if video.camera is None else 'q'}")
        robot, cam = self.robot, video.camera
        q0 = robot.check_configuration(np.clip(video.q[0], robot.lower, robot.upper), "q0")
        g0 = None if video.gripper is None else video.gripper[0]
        queries = np.asarray(queries, dtype=float)
        a_uv, a_link, a_p = self.features(video.frames[0], cam, q0, g0) if self.anchors else (np.zeros((0, 2)),) * 3
        tracked = self.base.track(video, np.vstack([queries, a_uv]))  # one pass: the base tracks points apart
        raw, anchors = tracked[: len(queries)], None
        if self.anchors:  # visible only until the tracker first distrusts them
            a_tracks = tracked[len(queries) :]
            a_tracks[:, :, 2] = np.cumprod(a_tracks[:, :, 2] > 0.5, axis=1)
            anchors = (a_tracks, a_link, a_p)
        link_of, p_link = self._lift(raw[:, 0, :2], cam, q0, g0)
        colours = self._colours(video, q0, g0)
        qs = self._fit(video, q0, g0, anchors, colours)
        on = link_of != NO_LINK
        gs = None
        if g0 is not None and robot.gripper is not None:
            if video.depth is not None:
                gs = self._depth_openings(qs, g0, video)
            elif colours is None:
                gs = self._track_openings(qs, g0, raw, link_of, p_link, cam)
            else:
                gs = self._outline_openings(qs, g0, video, colours)
        self.last_fit, self.last_openings = qs, gs
        out = raw.copy()
        if gs is None:  # no gripper state: the fingers keep their raw tracks
            on &= ~np.isin(link_of, list(finger_links(robot)))
        for t in range(1, video.n_frames):
            out[on, t, :2], out[on, t, 2] = self._seen(qs[t], None if gs is None else gs[t], link_of[on], p_link[on],
                                                       cam)
        return out

    def _lift(self, uv0: np.ndarray, cam, q0: np.ndarray, g0) -> tuple[np.ndarray, np.ndarray]:
        """Each query's link and link-frame coordinates, from the robot's own surface at frame 0."""
        labels, zbuf = kinematic_render(self.robot, cam, q0, g0, depth=True)
        u = np.clip(np.rint(uv0[:, 0]).astype(int), 0, cam.width - 1)
        v = np.clip(np.rint(uv0[:, 1]).astype(int), 0, cam.height - 1)
        link_of, z = labels[v, u].astype(int), zbuf[v, u].astype(float)
        link_of[~np.isfinite(z)] = NO_LINK
        X = np.full((len(uv0), 3), np.nan)
        on = link_of != NO_LINK
        if on.any():
            X[on] = cam.unproject(uv0[on], z[on])
        return link_of, link_coordinates(self.robot, q0, X, link_of, g0)  # the fingers at frame 0's opening

    def _track_openings(self, qs: np.ndarray, g0: np.ndarray, raw: np.ndarray, link_of: np.ndarray,
                        p_link: np.ndarray, cam) -> np.ndarray:
        """The gripper's joint positions per frame (F, k) where the outline is not seen: each frame's closure is
        the one whose fingers, on the fitted hand, best explain the raw finger tracks,
        min_c Σ_i min(‖π(X_i(q_t, g(c))) − uv_i‖², ρ²), on :meth:`_opening_grid`."""
        fingers = np.isin(link_of, list(finger_links(self.robot)))
        candidates = self._opening_grid(g0)
        gs = np.tile(np.asarray(g0, dtype=float), (len(qs), 1))
        for t in range(1, len(qs)):
            seen = fingers & (raw[:, t, 2] > 0.5)
            if not seen.any():
                gs[t] = gs[t - 1]
                continue
            cost = [np.sum(np.minimum(np.sum((self._project(qs[t], g, link_of[seen], p_link[seen], cam)
                                              - raw[seen, t, :2]) ** 2, axis=1), FINGER_ROBUST_PX**2))
                    for g in candidates]
            gs[t] = candidates[int(np.argmin(cost))]
        return gs

    def _depth_openings(self, qs: np.ndarray, g0: np.ndarray, video: Video) -> np.ndarray:
        """The gripper's joint positions per frame (F, k) that the video's depth shows on the fitted arm, the
        fingers' speed bounded (:mod:`.finger_depth`; Lift seed 102: the outline's estimate closed 0.6 s after
        the fingers did, the depth's within a frame)."""
        grid = self._opening_grid(g0)[::DEPTH_OPENING_STRIDE]
        fingers = finger_links(self.robot)
        separations = np.array([finger_separation(self.robot, g) for g in grid])
        scores = np.zeros((len(qs), len(grid)))
        for t in range(1, len(qs)):
            scores[t] = depth_scores(self.robot, video.camera, qs[t], grid, video.depth[t], fingers)
        start = int(np.argmin(np.abs(separations - finger_separation(self.robot, g0))))
        gs = grid[bounded_speed_path(scores, separations, FINGER_SPEED_M_S / video.fps, start)]
        gs[0] = g0
        return gs

    def _opening_grid(self, g0: np.ndarray) -> np.ndarray:
        """The gripper joint positions (K, k) of closures c on an :data:`OPENING_STEP_M` grid over the gripper's
        travel, g = g_0 + σ c / 2 (σ_k toward joint k's closed end) within the joint limits, each once."""
        grip = self.robot.gripper
        travel = 2.0 * float(np.max(grip.upper - grip.lower))
        c = np.arange(-travel, travel + 1e-12, OPENING_STEP_M)
        g = np.clip(np.asarray(g0, dtype=float) + closing_directions(self.robot) * c[:, None] / 2.0, grip.lower,
                    grip.upper)
        return g[np.r_[True, np.any(np.abs(np.diff(g, axis=0)) > 1e-9, axis=1)]]

    def _outline_openings(self, qs: np.ndarray, g0: np.ndarray, video: Video, colours: ColourModel) -> np.ndarray:
        """The gripper's joint positions per frame (F, k): on the fitted arm, the opening whose rendered fingers
        best explain the frame's colours (:func:`~.silhouette.best_opening`), searched on a grid of every
        :data:`COARSE_OPENINGS`-th closure over the whole travel, then at every closure around the best.
        The fingers' closing motion is a few pixels against the hand's tens, which their raw tracks do not
        resolve (docs/perception.md); their whole shape against the scene does."""
        grid, fingers = self._opening_grid(g0), finger_links(self.robot)
        gs = np.tile(np.asarray(g0, dtype=float), (len(qs), 1))
        for t in range(1, len(qs)):
            gs[t] = grid[best_opening(self.robot, video.camera, qs[t], grid, colours.probability(video.frames[t]),
                                      fingers, COARSE_OPENINGS)]
        return gs

    def _project(self, q: np.ndarray, g, link_of: np.ndarray, p_link: np.ndarray, cam) -> np.ndarray:
        return cam.project(link_points_to_world(link_poses(self.robot, q, g), link_of, p_link))[0]

    def fit(self, video: Video, q0: np.ndarray, g0, anchors=None) -> np.ndarray:
        """The joint trajectory (F, n) whose projections explain the base tracker's tracks of the robot's own
        features, chosen afresh at each window's start (see :meth:`features`), each frame then refitted to its
        features with the hand's orientation prior (:mod:`.frame_fit`) and laid on the video's depth where
        ``depth_fit`` is on and the video has depth, else on the robot's outline where
        ``outline`` is on and frame 0's colours show the outline."""
        return self._fit(video, q0, g0, anchors, self._colours(video, q0, g0))

    def _fit(self, video: Video, q0: np.ndarray, g0, anchors, colours: ColourModel | None) -> np.ndarray:
        robot, cam, F = self.robot, video.camera, video.n_frames
        qs, hand0 = [q0], hand_axes(robot, q0)
        for start in range(0, F - 1, self.window):
            end = min(start + self.window, F - 1)
            q_s = qs[-1]
            uv0, link_of, p_link = self.features(video.frames[start], cam, q_s, g0)
            sol = raw = None
            if len(uv0) >= MIN_FEATURES:
                piece = Video(video.frames[start : end + 1], video.fps, name=video.name, camera=cam)
                raw = self.base.track(piece, uv0)
                if anchors is not None:  # those still trusted at the window's end
                    a_tracks, a_link, a_p = anchors
                    a = a_tracks[:, start : end + 1].copy()
                    keep = a[:, -1, 2] > 0
                    a[:, 0, :2], a[:, 0, 2] = project_link_points(robot, cam, q_s, a_link, a_p), 1.0
                    raw = np.concatenate([raw, a[keep]])
                    link_of, p_link = np.concatenate([link_of, a_link[keep]]), np.concatenate([p_link, a_p[keep]])
                X_s = link_points_to_world(frame_poses(robot, q_s), link_of, p_link)
                flow = Flow(raw[..., :2].astype(float), np.clip(raw[..., 2], 0.0, 1.0), cam, q_s, points_3d=X_s)
                sol = solve_horizon(flow, robot, **self.fit_options)
            solved = sol is not None and (sol.status == "solved" or sol.status.startswith("untrustworthy"))
            window = sol.q if solved else np.tile(q_s, (end - start, 1))  # an unexplainable window holds still
            features = (raw, link_of, p_link, hand0) if solved else None
            qs.extend(self._refine(video, start, q_s, window, g0, features, colours))
        return np.asarray(qs)

    def _colours(self, video: Video, q0: np.ndarray, g0) -> ColourModel | None:
        """Frame 0's colour model of robot and scene, where ``outline`` is on, the depth does not replace it and it
        tells them apart along the outline (its separation in ``last_separation``, else None)."""
        self.last_separation = None
        if not self.outline or self._on_depth(video):
            return None
        depth0 = None if video.depth is None else video.depth[0]  # what the sensor shows hidden is scene
        mask0 = kinematic_mask(self.robot, video.camera, q0, g0, depth=depth0)[0]
        colours = ColourModel(video.frames[0], mask0)
        self.last_separation = colours.separation(video.frames[0], mask0)
        return colours if self.last_separation >= MIN_OUTLINE_SEPARATION else None

    def orientation_prior_for(self, video: Video) -> float:
        """λ of the hand's orientation prior on ``video``: the one given, else the default for how its frames
        are corrected (laid on the depth or not, :meth:`_on_depth`)."""
        if self.orientation_prior is not None:
            return self.orientation_prior
        return ORIENTATION_PRIOR_ON_DEPTH_PX2 if self._on_depth(video) else ORIENTATION_PRIOR_PX2

    def _on_depth(self, video: Video) -> bool:
        """Whether each frame's fit is laid on the video's depth (``depth_fit`` and a video with depth)."""
        return self.depth_fit and video.depth is not None

    def _refine(self, video: Video, start: int, q_s: np.ndarray, window: np.ndarray, g0, features,
                colours: ColourModel | None) -> list[np.ndarray]:
        """The window's fit corrected frame by frame, each frame starting from the corrected previous one moved
        by the window fit's step: refitted to the window's features at that frame under the hand's orientation
        prior (``features``: the window's tracks, their links, link-frame points and the reference hand axes;
        None where the window held still), then laid on the depth (:meth:`_on_depth`) or else on the outline
        (``colours``, if any)."""
        robot, cam, links = self.robot, video.camera, self._fitted_links()
        out, prev_fit, prev = [], q_s, q_s
        raw, link_of, p_link, hand0 = features if features is not None else (None,) * 4
        prior = self.orientation_prior_for(video)
        for k, q in enumerate(window, start=1):
            q_c = prev + (q - prev_fit)
            if features is not None:
                q_c = fit_frame(robot, cam, q_c, raw[:, k, :2], raw[:, k, 2], link_of, p_link, hand0, prior)
            if self._on_depth(video):
                q_c = align_to_depth(robot, cam, q_c, g0, video.depth[start + k], links)
            elif colours is not None:
                q_c = align_to_outline(robot, cam, q_c, g0, colours.probability(video.frames[start + k]), links)
            prev_fit, prev = q, np.clip(q_c, robot.lower, robot.upper)  # the outline may not carry a joint past it
            out.append(prev)
        return out

    def _fitted_links(self) -> np.ndarray:
        """The links the arm fit moves: those behind a joint, fingers excepted."""
        moving = np.flatnonzero(self.robot.link_joints > 0)
        return np.setdiff1d(moving, list(finger_links(self.robot)))

    def features(self, image: np.ndarray, cam, q: np.ndarray, g0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Well-textured pixels inside the silhouette of the robot's moving, non-finger links at ``q`` (corners a
        tracker follows without sliding along a smooth link), their links and link-frame coordinates."""
        import cv2

        labels, zbuf = kinematic_render(self.robot, cam, q, g0, depth=True)
        usable = np.isin(labels, self._fitted_links())
        usable = cv2.erode(usable.astype(np.uint8), np.ones((3, 3), np.uint8), iterations=FEATURE_MARGIN_PX)
        gray = cv2.cvtColor(np.ascontiguousarray(image), cv2.COLOR_RGB2GRAY)
        found = cv2.goodFeaturesToTrack(gray, MAX_FEATURES, FEATURE_QUALITY, FEATURE_SPACING_PX, mask=usable)
        if found is None:
            return np.zeros((0, 2)), np.zeros(0, dtype=int), np.zeros((0, 3))
        uv = found.reshape(-1, 2).astype(float)
        u, v = np.rint(uv).astype(int).T
        link_of = labels[v, u].astype(int)
        X = cam.unproject(uv, zbuf[v, u].astype(float))
        return uv, link_of, link_coordinates(self.robot, q, X, link_of)

    def _seen(self, q: np.ndarray, g, link_of: np.ndarray, p_link: np.ndarray, cam) -> tuple[np.ndarray, np.ndarray]:
        """Pixels (N, 2) of the points at (q, g) and whether each is inside the image and not behind another
        part of the fitted robot (N,)."""
        X = link_points_to_world(link_poses(self.robot, q, g), link_of, p_link)
        uv, z = cam.project(X)
        inside = cam.in_image(uv)
        _, zbuf = kinematic_render(self.robot, cam, q, g, depth=True)
        u = np.clip(np.rint(uv[inside, 0]).astype(int), 0, cam.width - 1)
        v = np.clip(np.rint(uv[inside, 1]).astype(int), 0, cam.height - 1)
        seen = np.zeros(len(link_of))
        seen[inside] = z[inside] <= zbuf[v, u] + self.depth_tolerance_m
        return uv, seen
