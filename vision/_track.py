"""Tracking the ball over time: association across cameras and frames, segments at contacts.

Each instant (one frame per camera) the tracker measures the ball where its track predicts it
— a small window per camera, at full resolution — and otherwise searches whole frames for new
candidates. A candidate becomes *the ball* only when its motion is a ball's: fast (no player's
head or carried object moves at 7 m/s), or falling with gravity's acceleration, or rolling on
the ground, and always moving, with an image size that matches its distance. A stationary
second ball, a ghost left in the background and a round object carried across the goal are
none of these.

The prediction comes from a local kinematic fit of the current segment (constant acceleration
with gravity as its prior, generalised least squares over the points' full covariances). A
point that its segment cannot explain (a 5-sigma innovation) starts a new segment once the next
point confirms it: a bounce, a post, the net, a keeper's hands or a clearance. Points just
before the break that the new segment explains better move over to it, so nothing is smoothed
across a contact.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from kickopt._presets import GRAVITY_MPS2

from ._calibration import Camera
from ._camera import pinhole_radius_px, project
from ._detect import BallDetector, Blob
from ._goal import GoalFrame
from ._linalg import inv, solve
from ._reconstruct import Point3, point_from_size, point_with_prior, triangulate_blobs
from ._video import Frame, instant_rate

# The fastest kick (35 m/s) with room to spare, m/s.
MAX_SPEED_MPS = 45.0
# The cameras disagree (out of sync, or miscalibrated) when of the latest RAY_WINDOW instants
# at which the followed ball's blobs in two cameras were paired, RAY_DISAGREE or more had rays
# that missed each other. Out of sync or miscalibrated, a moving ball's rays miss at instant
# after instant; a degraded video's wrong blob misses now and then (benchmarks/README.md,
# "Cameras out of sync"). Six is what a 240 frames/s rig's clip never reached in all when it
# was in sync; a rig whose second camera is slower pairs at only some instants
# and needs as many fewer (three at least).
RAY_WINDOW = 24
RAY_DISAGREE = 6
# No player's head or carried object moves this fast; a kicked ball does.
FAST_SPEED_MPS = 7.0
# Prior standard deviation of the acceleration beyond gravity (drag and Magnus reach about
# 10 m/s^2 at 30 m/s), m/s^2.
ACCEL_PRIOR_MPS2 = 8.0
# The vertical speed of a ball on the ground (rolling, or bouncing too little to see), m/s.
GROUND_VZ_SIGMA_MPS = 0.2
BREAK_CHI2 = 25.0  # a 5-sigma innovation
BREAK_MIN_M = 0.01
HISTORY = 100
# The most a ball's mean chroma (|dU| + |dV|, grey levels) changes between frames.
COLOUR_TOLERANCE = 25.0
# A followed ball farther than REPLACE_FAR_M from the goal box gives way to a candidate within
# REPLACE_NEAR_M of it, m.
REPLACE_FAR_M = 3.0
REPLACE_NEAR_M = 1.5
# The most observations one track keeps (about a minute at 240 frames/s).
MAX_TRACK_OBSERVATIONS = 15000
# Closer to the goal box than this, m, the ball is measured with every refinement.
NEAR_GOAL_M = 2.0
# A re-acquired pair that contradicts a lone camera's track corrects it only with another
# such pair within this time, s (see Tracker._corrects_lone): at 240 frames/s re-acquisitions
# come every fourth instant, 17 ms apart.
LONE_CORRECTION_S = 0.1
# A ray's standard error along itself where it stands for a lone camera's measurement, m
# (none, in effect).
RAY_ONLY_SIGMA_M = 1e3
# The most of the lone camera's latest rays the correction's motion passes along.
LONE_CORRECTION_RAYS = 48
# The smallest part of the ball (its blob's radius over the expected one) that is taken for
# it where a disc of the expected radius runs through the part's visible edge.
EDGE_FIT_MIN_RATIO = 0.2
# Two cameras' parts of a ball whose rays meet this closely (m) are taken for it even where
# no disc runs through a part's edge: on heavily compressed video the codec leaves of a
# ball only its lit cap, 0.3-0.5 of its radius, in both cameras, and so no pair passed the
# size test and the ball was never followed (crf34 lob-501, bar-502 and stopped-700: their
# rays met within 1-4 mm; benchmarks/README.md, "Parts of the ball in both cameras"). Two
# unrelated blobs' rays meet that closely only by chance, and a track must still move like
# a kicked ball before it is confirmed. (The gate `_hypotheses` puts on every pair, at its
# floor: a part's centre error, grown by what it misses, would loosen that gate to decimetres.)
PARTS_RAY_GAP_M = 0.03
# The smallest such part, as a share of the ball's radius: a sliver's centre may be most of
# a radius off (2cam-240 shot-1601: camera 1's part of 0.23 off by 7.5 px of 11.3, its
# pair 94 mm from the ball, moved the goal's crossing by 31 mm; the crf34 parts that matter
# are 0.3-0.5).
PARTS_MIN_RATIO = 0.3
# A whole ball's blob reads this share of its radius or more (the threshold eats its blurred
# rim: 0.89 median on the 2cam-240 plan, _fit.WHOLE_BLOB_RATIO); the centre of a blob that
# reads less lies within the rest of the radius of the ball's.
PART_SLACK_RATIO = 0.9
# The lowest a ball's centre reads, as a share of its radius: a ball on the ground reads
# 0.24 of its radius low at most (its darkest side where it meets the grass: the bright stop
# 4 cm over, benchmarks/README.md "A ball on the ground reads low"); a bounce compresses it
# by less. Half its radius leaves room for both; two rays that meet lower meet on the ground.
LOWEST_CENTRE_RADII = 0.5
# The fastest a kicked ball spins, rad/s: about 10 rev/s on curled kicks (Asai et al. 2007).
MAX_SPIN_RADPS = 2.0 * math.pi * 10.0
# A ball's bounce off the ground. Its speed along the ground: with no spin, a hollow sphere
# (I = 2/3 m r^2) that grips the ground leaves rolling at 3/5 of it, one that slides
# throughout keeps more of it, at most all (Cross, "Grip-slip behavior of a bouncing ball",
# Am. J. Phys. 70, 2002): 0.6-1.0, the middle and half the range as 1 sigma; spin adds or
# takes up to 2/5 of its rim's speed (at SPIN_PRIOR_RADPS, 1 sigma). Its vertical speed
# reversed times the restitution: a ball dropped from 2 m rebounds 0.6-0.85 m off football
# turf (FIFA Quality Programme, vertical ball rebound), 0.55-0.65, held as 0.6 +- 0.1.
BOUNCE_ALONG = (0.8, 0.2)
BOUNCE_SPIN_RADPS = 30.0
BOUNCE_RESTITUTION = (0.6, 0.1)
# A ball landing slower than this rolls on (its bounce under three times
# GROUND_VZ_SIGMA_MPS: too little to see), m/s.
ROLL_ON_VZ_MPS = 1.2


def bounce_prior(v_in_mps: np.ndarray, radius_m: float = 0.11):
    """The velocity a ball leaves the ground with after landing at ``v_in_mps``: ``(mean,
    sigma)`` per axis, m/s (see BOUNCE_*)."""
    v = np.asarray(v_in_mps, float)
    along, along_sigma = BOUNCE_ALONG
    e, e_sigma = BOUNCE_RESTITUTION
    spin = 0.4 * BOUNCE_SPIN_RADPS * radius_m
    h = np.hypot(v[0], v[1])
    mean = np.array([along * v[0], along * v[1], e * abs(v[2])])
    sigma_h = math.hypot(along_sigma * h, spin)
    return mean, np.array([sigma_h, sigma_h, math.hypot(e_sigma * abs(v[2]), 0.2)])


# A candidate off the ground is a ball in flight when its vertical acceleration is gravity's
# within this many standard errors and none (a carried object's) is this many away.
FALL_SIGMAS = 3.0


@dataclass
class Observation:
    """The ball at one instant of a track.

    Attributes:
        t_s: time, s.
        frame: the instant's frame number (of the first camera that saw it).
        blobs: camera index -> blob.
        frame_times: camera index -> that camera's frame time, s.
        point: the 3D position.
        segment: the segment it belongs to.
    """

    t_s: float
    frame: int
    blobs: dict[int, Blob]
    frame_times: dict[int, float]
    point: Point3
    segment: int = 0
    # One camera's observation as what it measured: its ray (see :func:`ray_only`), set
    # where the tracker placed the point from its prediction in a segment after a contact
    # two cameras placed (see Track.kinematics; None elsewhere).
    ray: Point3 | None = None
    # Where other cameras showed their background alone about this point (a lone camera's,
    # its depth the prediction's): see :class:`EmptyDisc`.
    empty: tuple[EmptyDisc, ...] = ()


class EmptyDisc(NamedTuple):
    """A part of one camera's frame that showed its background alone where the ball would
    have been (:meth:`BallDetector.shows_background`): no ball centre was within
    ``reach_px`` of ``(u_px, v_px)`` in that camera's frame at ``t_s``."""

    camera: int
    t_s: float
    u_px: float
    v_px: float
    reach_px: float


@dataclass
class Segment:
    """Observations of the ball between two contacts (``first``..``last``, inclusive)."""

    index: int
    first: int
    last: int
    closed: bool = False
    # The (first, last) it had when :meth:`Tracker.refine` last found no contact in it.
    refined: tuple[int, int] | None = None
    # The contact that began it, placed by the segment before where two cameras saw the
    # ball there (see :meth:`Tracker._contact`): ``(point, velocity_prior, on_ground)``.
    contact: tuple | None = None

    def __len__(self) -> int:
        return self.last - self.first + 1


_ROWS3 = np.arange(3)


@dataclass
class Kinematics:
    """A local constant-acceleration fit: state at ``t_s`` and its covariance."""

    t_s: float
    position_m: np.ndarray
    velocity_mps: np.ndarray
    acceleration_mps2: np.ndarray
    covariance: np.ndarray  # 9x9 (p, v, a)
    on_ground: bool

    def predict(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Position and its covariance at a time."""
        tau = t_s - self.t_s
        # [I, tau I, tau^2/2 I] (its entries set, not three identities stacked).
        a = np.zeros((3, 9))
        a[_ROWS3, _ROWS3] = 1.0
        a[_ROWS3, _ROWS3 + 3] = tau
        a[_ROWS3, _ROWS3 + 6] = 0.5 * tau * tau
        p = self.position_m + tau * self.velocity_mps + 0.5 * tau * tau * self.acceleration_mps2
        return p, a @ self.covariance @ a.T

    def at(self, t_s: float) -> Kinematics:
        """The same motion with its state at another time."""
        tau = t_s - self.t_s
        f = np.eye(9)
        f[_ROWS3, _ROWS3 + 3] = tau
        f[_ROWS3, _ROWS3 + 6] = 0.5 * tau * tau
        f[_ROWS3 + 3, _ROWS3 + 6] = tau
        theta = f @ np.concatenate([self.position_m, self.velocity_mps, self.acceleration_mps2])
        return Kinematics(t_s, theta[:3], theta[3:6], theta[6:], f @ self.covariance @ f.T,
                          self.on_ground)


def kinematic_fit(points: list[Point3], radius_m: float, t_ref: float | None = None,
                  on_ground: bool | None = None, speed_sigma_mps: float | None = None,
                  velocity_prior=None, ground_slack_m: float = 0.0) -> Kinematics:
    """Fit ``p0 + v tau + a tau^2 / 2`` to points (GLS with their covariances), with the
    acceleration's prior: gravity in the air, none for a ball on the ground (``on_ground``;
    None: as :func:`on_the_ground` finds the points, with ``ground_slack_m``), and where
    given a prior of the velocity at ``t_ref``: zero mean and ``speed_sigma_mps`` standard
    deviation per axis (the most a ball can move at, where its points leave the velocity
    along some direction free), or ``velocity_prior``, ``(mean_mps, sigma_mps)`` per axis."""
    t_ref = points[-1].t_s if t_ref is None else t_ref
    pos = np.array([p.position_m for p in points])
    cov = np.array([p.covariance for p in points])
    tau = np.array([p.t_s for p in points]) - t_ref
    if on_ground is None:
        on_ground = on_the_ground(pos, cov, radius_m, ground_slack_m)
    prior = np.array([0.0, 0.0, 0.0 if on_ground else -GRAVITY_MPS2])
    sig_a = np.array([ACCEL_PRIOR_MPS2, ACCEL_PRIOR_MPS2, 0.3 if on_ground else ACCEL_PRIOR_MPS2])
    w = np.array([p.information for p in points])  # (n, 3, 3)
    # The design of point i is [I, tau_i I, tau_i^2/2 I]: its blocks of A^T W A are
    # c_j c_k W_i with c = (1, tau, tau^2/2).
    c = np.stack([np.ones_like(tau), tau, 0.5 * tau * tau], axis=1)  # (n, 3)
    cc = c[:, :, None] * c[:, None, :]
    n = len(points)
    blocks = (cc.reshape(n, 9).T @ w.reshape(n, 9)).reshape(3, 3, 3, 3).transpose(0, 2, 1, 3) \
        .reshape(9, 9)
    wp = np.matmul(w, pos[:, :, None])[:, :, 0]  # (n, 3)
    rhs = (c.T @ wp).reshape(9)
    info = blocks
    info[6:, 6:] += np.diag(1.0 / sig_a**2)
    rhs[6:] += prior / sig_a**2
    if on_ground:
        # A ball on the ground does not move up or down either: without this, one camera's
        # points (the prediction gives their depth along the ray) can walk along the ray
        # at any speed that keeps them near the ground within their errors.
        info[5, 5] += 1.0 / GROUND_VZ_SIGMA_MPS**2
    if len(points) == 1:
        # One point: no velocity yet (a broad prior of the fastest kick).
        info[3:6, 3:6] += np.eye(3) / MAX_SPEED_MPS**2
    if speed_sigma_mps is not None:
        info[3:6, 3:6] += np.eye(3) / speed_sigma_mps**2
    if velocity_prior is not None:
        mean, sigma = (np.asarray(x, float) for x in velocity_prior)
        info[3:6, 3:6] += np.diag(1.0 / sigma**2)
        rhs[3:6] += mean / sigma**2
    covariance = inv(info + 1e-12 * np.eye(9))
    theta = covariance @ rhs
    return Kinematics(t_ref, theta[:3], theta[3:6], theta[6:], covariance, on_ground)


def on_the_ground(pos: np.ndarray, cov: np.ndarray, radius_m: float,
                  slack_m: float = 0.0) -> bool:
    """Whether points are of a ball on the ground: their heights scatter about the radius
    within their errors (a robust test: the median and most of them).

    Arguments:
        pos, cov: ``(N, 3)`` points and ``(N, 3, 3)`` their covariances, m.
        radius_m: the ball's radius, m.
        slack_m: how far the points may read above or below the radius besides their errors
            (the centres of blobs that are parts of the ball), m.
    """
    if len(pos) < 3:
        return False
    dz = pos[:, 2] - radius_m
    sz = np.sqrt(np.maximum(cov[:, 2, 2], 1e-8))
    close = np.abs(dz) < np.maximum(3.0 * sz, 0.03) + slack_m
    return bool(abs(_median(dz)) < max(_median(sz), 0.015) * 1.5 + slack_m
                and close.mean() >= 0.8 and float(np.max(dz)) < 0.25)


def _median(values: np.ndarray) -> float:
    # np.median's own overhead is 100 us a call here, on a handful of values, many times an
    # instant: a sort is microseconds.
    v = np.sort(values)
    n = len(v)
    return 0.5 * float(v[(n - 1) // 2] + v[n // 2])


def best_split(points: list[Point3], radius_m: float, min_side: int = 4,
               within: tuple[int, int] | None = None) -> tuple[int, float] | None:
    """Where a run of points is best cut into two segments (a contact), by the likelihood
    ratio of two local kinematic fits against one.

    ``within``: ``(lo, hi)``, search only the cuts at indices ``lo..hi`` (where a contact is
    known to be, e.g. just before the ball came to rest).

    The generalised least-squares problem of :func:`kinematic_fit` is additive over points, so
    prefix sums of its normal equations give every cut's chi-square at once.

    Returns:
        ``(index of the first point after the cut, chi-square gain)``, or None when the points
        are too few.
    """
    n = len(points)
    if n < 2 * min_side:
        return None
    t_ref = points[n // 2].t_s
    pos = np.array([p.position_m for p in points])
    cov = np.array([p.covariance for p in points]) + 1e-10 * np.eye(3)
    tau = np.array([p.t_s for p in points]) - t_ref
    w = np.linalg.inv(cov)
    c = np.stack([np.ones_like(tau), tau, 0.5 * tau * tau], axis=1)
    blocks = np.einsum("nj,nk,nab->njakb", c, c, w).reshape(n, 9, 9)
    wp = np.einsum("nab,nb->na", w, pos)
    rhs = np.einsum("nj,na->nja", c, wp).reshape(n, 9)
    pwp = np.einsum("na,na->n", pos, wp)
    zero = np.zeros((1,) + blocks.shape[1:])
    cb = np.concatenate([zero, np.cumsum(blocks, axis=0)])
    cr = np.concatenate([np.zeros((1, 9)), np.cumsum(rhs, axis=0)])
    cp = np.concatenate([[0.0], np.cumsum(pwp)])

    def chi2(lo: int, hi: int) -> float:
        ground = on_the_ground(pos[lo:hi], cov[lo:hi], radius_m)
        prior = np.array([0.0, 0.0, 0.0 if ground else -GRAVITY_MPS2])
        sig = np.array([ACCEL_PRIOR_MPS2, ACCEL_PRIOR_MPS2, 0.3 if ground else ACCEL_PRIOR_MPS2])
        info = cb[hi] - cb[lo]
        b = cr[hi] - cr[lo]
        info = info.copy()
        info[6:, 6:] += np.diag(1.0 / sig**2)
        b = b.copy()
        b[6:] += prior / sig**2
        theta = solve(info + 1e-12 * np.eye(9), b)
        return float(cp[hi] - cp[lo] + np.sum(prior**2 / sig**2) - b @ theta)

    whole = chi2(0, n)
    best, best_gain = None, -np.inf
    lo, hi = min_side, n - min_side
    if within is not None:
        lo, hi = max(lo, within[0]), min(hi, within[1])
    for i in range(lo, hi + 1):
        gain = whole - chi2(0, i) - chi2(i, n)
        if gain > best_gain:
            best, best_gain = i, gain
    return best, best_gain


# A ball at rest: in every camera that sees it the blob centre (and radius) stays within
# REST_PX, plus REST_SIGMA_SHARE of the blob's own standard error, of where it is last seen,
# for at least REST_MIN instants. On rendered clips a ball at rest is located to 0.01-0.05 px
# from frame to frame, while one rolling at 0.5 m/s moves 0.3-1.5 px a frame at 240 fps
# (benchmarks/README.md, "A ball at rest 3 mm short judged a goal"). The 3D points cannot
# show this: each carries the blob's whole (bias) error, 5-10 mm in depth, against which a
# stop from 2 m/s within the last 7 frames of a segment leaves no chi-square for
# :func:`best_split` to find.
REST_PX = 0.25
REST_SIGMA_SHARE = 0.25
REST_MIN = 4
# How many instants before the first one at rest the stop itself may be.
REST_BACK = 6


def _rest_tolerance_px(ref, blob) -> float:
    return REST_PX + REST_SIGMA_SHARE * max(ref.sigma_px, blob.sigma_px)


def _still_since(observations: list) -> tuple[int, dict]:
    """The first of the observations that end the list with the ball still in every camera
    (each blob within its tolerance of the camera's last one), and those last blobs."""
    ref: dict[int, object] = {}
    j = len(observations)
    while j > 0:
        for k, b in observations[j - 1].blobs.items():
            r = ref.setdefault(k, b)
            tol = _rest_tolerance_px(r, b)
            if (abs(b.u - r.u) > tol or abs(b.v - r.v) > tol
                    or abs(b.radius_px - r.radius_px) > tol):
                return j, ref
        j -= 1
    return j, ref


def at_rest(observations: list) -> bool:
    """Whether every camera saw the ball still (see ``REST_PX``) at each of these
    observations, at least ``REST_MIN`` of them."""
    return len(observations) >= REST_MIN and _still_since(observations)[0] == 0


def ends_at_rest(observations: list) -> bool:
    """Whether the observations end with the ball still in every camera (see ``REST_PX``)
    for at least ``REST_MIN`` of them, whatever it did before."""
    return len(observations) - _still_since(observations)[0] >= REST_MIN


def rest_start(observations: list, min_before: int = 4) -> int | None:
    """Where the ball came to rest, if it ends a run of observations at rest after moving.

    Arguments:
        observations: a segment's observations (:class:`Observation`), in time order.
        min_before: the fewest observations the moving part before the rest must keep.

    Returns:
        The index of the first observation at rest, or None when the run does not end at
        rest, the rest is shorter than ``REST_MIN``, or the ball was at rest throughout.
    """
    n = len(observations)
    if n < REST_MIN + min_before:
        return None
    j, ref = _still_since(observations)
    if n - j < REST_MIN or j < min_before:
        return None
    # It came to rest from elsewhere: a few instants before, some camera saw it well away
    # (not a jitter within a longer rest).
    before = observations[max(0, j - 2 * min_before)]
    for k, b in before.blobs.items():
        r = ref.get(k)
        if r is not None and max(abs(b.u - r.u), abs(b.v - r.v)) > 3.0 * _rest_tolerance_px(r, b):
            return j
    return None


# A cut must explain this much more than one segment does: the chi-square of 9 more unknowns
# at a false-alarm rate below 1e-6 (and the search over cut positions).
SPLIT_GAIN = 45.0
# The most cuts one refinement makes.
MAX_CUTS = 4


@dataclass
class Track:
    """A candidate ball, or (once confirmed) the ball."""

    id: int
    observations: list[Observation] = field(default_factory=list)
    segments: list[Segment] = field(default_factory=list)
    confirmed: bool = False
    misses: int = 0
    pending: tuple | None = None  # (observation, innovation) of a point the segment missed
    ended: bool = False
    continues: int | None = None  # the id of the track this one carries on (bounded memory)
    # Re-acquired pairs that contradicted a track followed by one camera alone (see
    # :meth:`Tracker._corrects_lone`), the latest within LONE_CORRECTION_S.
    corrections: list[Observation] = field(default_factory=list)
    # The first observation of the motion a candidate is judged on (:meth:`Tracker._is_ball`):
    # after the last jump its motion before could not have made (:func:`_beyond_reach`).
    since: int = 0
    _kin: Kinematics | None = field(default=None, repr=False)
    _kin_key: tuple | None = field(default=None, repr=False)

    @property
    def last(self) -> Observation:
        """The latest observation."""
        return self.observations[-1]

    def observation_at(self, t_s: float) -> Observation | None:
        """The observation at instant ``t_s``, taken or pending (the first point after a
        contact, waiting for the next to start a new segment), else None."""
        for obs in (self.last, None if self.pending is None else self.pending[0]):
            if obs is not None and obs.t_s >= t_s - 1e-9:
                return obs
        return None

    def segment_points(self, index: int | None = None, limit: int | None = None):
        """Observations of a segment (default the current one), the latest ``limit``."""
        seg = self.segments[-1 if index is None else index]
        obs = self.observations[seg.first: seg.last + 1]
        return obs if limit is None else obs[-limit:]

    def kinematics(self, radius_m: float, limit: int = 14) -> Kinematics:
        """The current segment's local kinematic fit (cached until the track changes)."""
        key = (len(self.observations), len(self.segments), self.segments[-1].first, limit)
        if self._kin_key != key:
            obs = self.segment_points(limit=limit)
            contact = self.segments[-1].contact
            if (contact is not None and all(o.ray is not None for o in obs)
                    and all(len(o.blobs) == 1 for o in self.segment_points())):
                # One camera alone since a contact two cameras placed: its points' depths are
                # the prediction's, so its rays are the measurements, and the contact pins
                # where they start (see Tracker._contact).
                point, prior, on_ground = contact
                self._kin = kinematic_fit([point] + [o.ray for o in obs], radius_m,
                                          t_ref=point.t_s, on_ground=on_ground,
                                          velocity_prior=prior).at(obs[-1].t_s)
            else:
                self._kin = kinematic_fit([o.point for o in obs], radius_m)
            self._kin_key = key
        return self._kin

    def append(self, obs: Observation, new_segment: bool = False) -> None:
        """Add an observation (starting a new segment at it when asked)."""
        index = len(self.observations)
        if new_segment or not self.segments:
            if self.segments:
                self.segments[-1].closed = True
            self.segments.append(Segment(len(self.segments), index, index))
        obs.segment = self.segments[-1].index
        self.observations.append(obs)
        self.segments[-1].last = index

    @property
    def span_s(self) -> float:
        """Time from the first to the last observation, s."""
        return self.observations[-1].t_s - self.observations[0].t_s


@dataclass
class StepResult:
    """What one instant changed.

    Attributes:
        t_s: the instant, s.
        ball: the confirmed ball track (None when there is none).
        new_observation: whether the ball was observed at this instant.
        closed_segment: index of a segment the ball's track closed at this instant.
        lost: the ball's track ended (not seen for too long) at this instant.
        confirmed_now: the ball's track was confirmed at this instant.
    """

    t_s: float
    ball: Track | None
    new_observation: bool = False
    closed_segment: int | None = None
    lost: bool = False
    confirmed_now: bool = False


class Tracker:
    """Follows the ball through synchronised frames of every camera.

    Arguments:
        cameras: the calibrated cameras.
        goal: the goal frame.
        detectors: one :class:`BallDetector` per camera.
    """

    def __init__(self, cameras: tuple[Camera, ...], goal: GoalFrame,
                 detectors: list[BallDetector]):
        self.cameras = cameras
        self.goal = goal
        self.detectors = detectors
        # The instants' rate (the fastest camera's: `synchronised`); the counts of instants
        # below are times at this rate.
        self.fps = instant_rate(cameras)
        # Searches pair the cameras' frames of one instant: they wait for an instant at which
        # a slower camera has a frame too, up to that camera's frame interval (`_due`).
        self._slowest_period_s = 1.0 / min(c.fps for c in cameras)
        self.ball: Track | None = None
        self.finished: list[Track] = []
        self.tentative: list[Track] = []
        # Every confirmed ball, the latest HISTORY of them (bounded memory on a live stream).
        self.history: list[Track] = []
        self._next_id = 0
        self._instant = 0
        # Instants at which cameras saw ball-sized blobs whose rays all missed each other
        # (a figure), and whether the rays of the paired instants ever missed persistently:
        # the cameras are then out of sync or miscalibrated (`RAY_DISAGREE`).
        self.ray_rejects = 0
        self.rays_disagree = False
        self._ray_checks: deque[bool] = deque(maxlen=RAY_WINDOW)
        rates = sorted((c.fps for c in cameras), reverse=True)
        pair_share = (rates[1] if len(rates) > 1 else rates[0]) / self.fps
        self.disagree_misses = max(3, int(round(RAY_DISAGREE * pair_share)))
        # Whether measurements near the goal are refined (the judge turns it off once it has
        # decided the play).
        self.precise = True
        # A track is lost after this many instants without the ball.
        self.max_misses = max(4, int(round(0.25 * self.fps)))
        # Whole frames are searched about 60 times a second (every instant at lower rates),
        # every fourth of those while a ball is followed; the times they were last done, s.
        self.search_every = max(1, int(round(self.fps / 60.0)))
        self.search_period_s = self.search_every / self.fps
        # Searches fall on the instants' grid (every ``search_every``-th instant, or every
        # fourth of those while a ball is followed), whatever happened since the last: a
        # search due there waits (``_due``) for an instant at which every camera has a frame,
        # which at one rate is that instant itself. The instant each is pending since.
        self._search_pending: int | None = None
        self._reacquire_pending: int | None = None

    # -------------------------------------------------------------------------- helpers

    def _rays_checked(self, missed: bool) -> None:
        # One instant's pairing of the followed ball's blobs in two cameras, each where the
        # track predicts it: whether their rays missed.
        self.ray_rejects += missed
        self._ray_checks.append(missed)
        if sum(self._ray_checks) >= self.disagree_misses:
            self.rays_disagree = True

    def _new_track(self) -> Track:
        self._next_id += 1
        return Track(self._next_id)

    def _expected_radius(self, cam: Camera, p: np.ndarray) -> float:
        return pinhole_radius_px(cam, p, self.goal.ball_radius_m)

    def _point(self, blobs: dict[int, Blob], t: float, prior=None, shifts=None,
               shift_sigma=None) -> Point3 | None:
        # ``shifts``, ``shift_sigma``: see :func:`triangulate_blobs` (a camera whose frame is
        # not taken at ``t``).
        if len(blobs) >= 2:
            point = triangulate_blobs(self.cameras, blobs, t, shifts, shift_sigma)
            if point is None:
                return None
            # Drop a camera whose ray disagrees with the others (a wrong blob in it).
            if len(blobs) >= 3 and point.ray_gap_m > 0.12:
                worst = max(blobs, key=lambda k: _ray_distance(self.cameras[k], blobs[k],
                                                                 point.position_m))
                rest = {k: b for k, b in blobs.items() if k != worst}
                return self._point(rest, t, prior, shifts, shift_sigma)
            return point
        if len(blobs) == 1:
            (k, blob), = blobs.items()
            if prior is not None:
                # The ray at its own frame time meets the prior moved back to then; the point
                # is moved on to ``t``.
                shift = np.zeros(3) if not shifts or k not in shifts else shifts[k]
                point = point_with_prior(self.cameras[k], k, blob, prior[0] - shift, prior[1],
                                         t, self.goal.ball_radius_m)
                point.position_m = point.position_m + shift
                return point
            return point_from_size(self.cameras[k], k, blob, self.goal.ball_radius_m, t)
        return None

    def _plausible(self, point: Point3) -> bool:
        x, y, z = point.position_m
        g = self.goal
        return (abs(x) < g.outer_half_width_m + 25.0 and -40.0 < y < g.depth_m + 6.0
                and -0.3 < z < g.top_m + 8.0)

    # ----------------------------------------------------------------------------- step

    def step(self, frames: list[Frame | None]) -> StepResult:
        """Process one instant (one frame per camera, None where a camera has none)."""
        self._instant += 1
        if self._instant % self.search_every == 0:
            self._reacquire_pending = self._instant
            if self.ball is None or self._instant % (4 * self.search_every) == 0:
                self._search_pending = self._instant
        present = [f for f in frames if f is not None]
        t = float(np.mean([f.t_s for f in present]))
        frame_no = present[0].index
        result = StepResult(t, self.ball)
        if self.ball is not None and len(self.ball.observations) > MAX_TRACK_OBSERVATIONS:
            self._restart(result)
        if self.ball is not None:
            self._follow(frames, t, frame_no, result)
        if self._due(frames, self._reacquire_pending):
            self._reacquire_pending = None  # (done in _follow where it was wanted)
        if self._due(frames, self._search_pending):
            self._search_pending = None
            self._search(frames, t, frame_no, result)
        result.ball = self.ball
        return result

    def _due(self, frames, pending: int | None) -> bool:
        # Whether a search pending since instant ``pending`` is done at this one: the first
        # instant from then on at which every camera has a frame (its candidates pair across
        # cameras), or any once a slower camera's frame interval has passed since (a camera
        # that has not started or has ended has none). At one rate: the instant it fell due.
        if pending is None:
            return False
        waited_s = (self._instant - pending) / self.fps
        return (all(f is not None for f in frames)
                or waited_s >= self._slowest_period_s - 1.0 / self.fps - 0.5 / self.fps)

    def _follow(self, frames, t, frame_no, result: StepResult) -> None:
        track = self.ball
        kin = track.kinematics(self.goal.ball_radius_m)
        p_pred, cov_pred = kin.predict(t)
        blobs: dict[int, Blob] = {}
        times: dict[int, float] = {}
        spread = math.sqrt(max(np.trace(cov_pred), 0.0))
        # Near the goal every measurement is refined; far from it a coarse one follows the ball.
        near = self.precise and float(self.goal.box_depth_m(p_pred)) > -NEAR_GOAL_M
        # A camera whose frame is not taken at the instant (another rate or start) saw the
        # ball where it was at its own frame time: its ray, moved by the ball's predicted
        # motion from then to the instant (and that motion's error), is used at the instant.
        shifts: dict[int, np.ndarray] = {}
        shift_sigma: dict[int, float] = {}
        sigma_v = math.sqrt(max(float(np.trace(kin.covariance[3:6, 3:6])), 0.0))
        for k, frame in enumerate(frames):
            if frame is None:
                continue
            cam = self.cameras[k]
            p_k = p_pred if abs(frame.t_s - t) < 1e-9 else kin.predict(frame.t_s)[0]
            if abs(frame.t_s - t) >= 1e-9:
                shifts[k] = p_pred - p_k
                shift_sigma[k] = sigma_v * abs(t - frame.t_s)
            depth = float(p_k @ cam.R[2] + cam.tvec[2])
            if depth <= 0.2:
                continue
            uv = project(cam, p_k[None])[0]
            rad = cam.focal_px * self.goal.ball_radius_m / depth
            # The window: the ball's size and its motion in a frame plus the prediction's
            # uncertainty, and wider after misses (a contact may have turned it).
            speed = float(np.linalg.norm(kin.velocity_mps))
            blur = speed / cam.fps * cam.focal_px / depth
            uncertainty = 3.0 * spread * cam.focal_px / depth
            reach = 1.3 * rad + 0.6 * blur + uncertainty + 3.0 + 3.0 * track.misses * rad
            if not (-reach < uv[0] < cam.width + reach and -reach < uv[1] < cam.height + reach):
                continue
            # A streak is at most the ball's motion over a frame interval (no exposure is
            # longer): the edge fit's streak keeps within it, loosened by the velocity's
            # uncertainty (else a shadow or a foot beside the ball stretches it, the centre
            # moved along). None after a miss (a contact may have changed the motion).
            longest = None if track.misses else \
                (speed + 3.0 * sigma_v) / cam.fps * cam.focal_px / depth
            # The radius's error from the depth's (the prediction's along the optical axis),
            # where the depth is triangulated (the last observation seen by two cameras or
            # more): a lone camera's depth error is not what its fit states (None).
            rad_sigma = None if len(track.last.blobs) < 2 else \
                rad * math.sqrt(max(float(cam.R[2] @ cov_pred @ cam.R[2]), 0.0)) / depth
            blob = self.detectors[k].measure(frame, uv[0], uv[1], reach, rad, precise=near,
                                             max_length_px=longest, radius_sigma_px=rad_sigma)
            if blob is None:
                continue
            ratio = blob.radius_px / rad
            if not (EDGE_FIT_MIN_RATIO if blob.edge_fit else 0.35) < ratio < 1.8:
                continue
            if not self._same_colour(track, k, blob):
                continue
            blobs[k] = blob
            times[k] = frame.t_s
        prior = (p_pred, cov_pred + 0.05**2 * np.eye(3))
        lone, empty = None, ()
        if len(blobs) == 1 and sum(f is not None for f in frames) > 1:
            # One camera's point, its depth the prediction's: does another camera show its
            # background alone where it would be?
            lone = self._point(blobs, t, prior, shifts, shift_sigma)
            empty = () if lone is None else self._empty_discs(frames, blobs, lone, shifts)
        reacquired = False
        if (len(blobs) == 1 and len(self.cameras) > 1
                and (empty or self._due(frames, self._reacquire_pending))
                and sum(f is not None for f in frames) > 1):
            # One camera sees the ball where the track says: the others may see it elsewhere
            # (the track's depth from one camera can be wrong; at once where another shows
            # nothing where the depth puts it). Their candidates whose rays meet this one's
            # give the point; a track that was off starts a new segment.
            found = self._reacquire(frames, blobs, t, shifts, shift_sigma)
            if found is not None:
                blobs, times = found
                reacquired = True
                empty = ()  # (the lone point's, no longer the observation's)
        pair = None
        if len(blobs) == 2:
            pair = triangulate_blobs(self.cameras, blobs, t, shifts, shift_sigma)
            missed = pair is not None and pair.ray_gap_m > max(0.03, 4.0 * pair.ray_sigma_m)
            if pair is not None:
                self._rays_checked(missed)
            missed |= pair is not None and self._below_any_ball(pair)
            if missed:
                # The two cameras' rays miss each other: out of sync, or one blob is not the
                # ball. Counted; the blob nearer the prediction is kept.
                keep = min(blobs, key=lambda k: _ray_distance(self.cameras[k], blobs[k], p_pred))
                blobs, times = {keep: blobs[keep]}, {keep: times[keep]}
        if len(blobs) == 2:
            point = pair  # (the pair's triangulation, done once)
        elif lone is not None and not reacquired:
            point = lone  # (done above, for the same blob)
        else:
            # The prediction stands in for a lone camera's depth, loosely (a contact may have
            # changed the motion since).
            point = self._point(blobs, t, prior, shifts, shift_sigma)
            empty = (self._empty_discs(frames, blobs, point, shifts)
                     if point is not None and len(blobs) == 1 else ())
        if point is None or not self._plausible(point):
            self._miss(track, result)
            return
        if (len(blobs) == 1 and sum(f is not None for f in frames) > 1
                and self._into_woodwork(track, kin, t)):
            # The motion followed has run into a post or the bar since two cameras last
            # placed the ball: it hit it, and the prediction that gives a lone camera's point
            # its depth is not its way on (deflected along that camera's rays, its images
            # keep to the old path). A miss: the other cameras' windows widen to find it.
            self._miss(track, result)
            return
        innovation = point.position_m - p_pred
        s = cov_pred + point.covariance + (0.003**2) * np.eye(3)
        chi2 = float(innovation @ solve(s, innovation))
        # Where another camera showed nothing about a lone camera's point (and none of its
        # candidates' rays met this one's): the point is off along the ray (its depth the
        # prediction's), or not the ball (a ghost: one camera's other object carried on by
        # the prediction, mp4g wide-502). Kept, with the discs, for the judge: a fitted path
        # through them is no ball's (`Judge._goal_doubt`).
        obs = Observation(t, frame_no, blobs, times, point, empty=empty)
        if len(blobs) == 1 and track.segments[-1].contact is not None:
            (k_lone,) = blobs
            obs.ray = ray_only(self.cameras[k_lone], obs)
        dt = t - track.last.t_s
        # A jump no ball can make (beyond the fastest kick) is a wrong blob, or a lone
        # camera's depth gone wrong (see _corrects_lone).
        if np.linalg.norm(innovation) > MAX_SPEED_MPS * dt + 0.3 + 3 * spread:
            if reacquired and len(blobs) == 2 and self._corrects_lone(track, obs):
                track.misses = 0
                track.pending = None
                result.new_observation = True
                track.append(obs)
                return
            self._miss(track, result)
            return
        track.misses = 0
        result.new_observation = True
        if chi2 <= BREAK_CHI2 or np.linalg.norm(innovation) < BREAK_MIN_M:
            if track.pending is not None:
                # The pending point was an outlier: the segment goes on without it.
                track.pending = None
            track.append(obs)
            return
        if track.pending is None:
            track.pending = (obs, innovation)
            return
        # Two points in a row the segment cannot explain, deviating the same way and further
        # the later (a velocity changed: the deviation grows with the time since): a contact.
        # Noise does not do that; the earlier point was then an outlier.
        first, first_innovation = track.pending
        track.pending = None
        growing = (np.linalg.norm(innovation) > np.linalg.norm(first_innovation)
                   and float(np.dot(innovation, first_innovation))
                   > 0.5 * np.linalg.norm(innovation) * np.linalg.norm(first_innovation))
        if not growing:
            track.pending = (obs, innovation)
            return
        # The new segment starts at the pending point; earlier points it explains better move
        # to it.
        before = track.segments[-1].index
        track.append(first, new_segment=True)
        track.append(obs)
        self._move_back(track)
        track.segments[-1].contact = self._contact(track)
        if track.segments[-1].contact is not None:
            for o in track.segment_points():
                if len(o.blobs) == 1 and o.ray is None:
                    (k_lone,) = o.blobs
                    o.ray = ray_only(self.cameras[k_lone], o)
        result.closed_segment = before

    def _empty_discs(self, frames, blobs: dict[int, Blob], point: Point3,
                     shifts: dict[int, np.ndarray]) -> tuple[EmptyDisc, ...]:
        """The discs of the cameras other than those of ``blobs`` that show nothing but their
        background where ``point`` would be in their frames: the ball anywhere within twice
        the point's error there, inside the image and not behind the goal frame
        (:meth:`BallDetector.shows_background`). Where that error reaches beyond four radii
        a camera says nothing (a wider disc is likelier to hold something else and say
        nothing anyway)."""
        spread = math.sqrt(max(float(np.trace(point.covariance)), 0.0))
        out = []
        for k, frame in enumerate(frames):
            if frame is None or k in blobs:
                continue
            cam = self.cameras[k]
            # (Where the ball was at that camera's own frame time.)
            p = point.position_m - shifts[k] if k in shifts else point.position_m
            depth = float(p @ cam.R[2] + cam.tvec[2])
            if depth <= 0.2:
                continue
            rad = cam.focal_px * self.goal.ball_radius_m / depth
            reach = 2.0 * spread * cam.focal_px / depth
            if reach > 4.0 * rad:
                continue
            u, v = (float(c) for c in project(cam, p[None])[0])
            if self.detectors[k].shows_background(frame, u, v, rad, reach):
                out.append(EmptyDisc(k, frame.t_s, u, v, reach))
        return tuple(out)

    def _contact(self, track: Track) -> tuple | None:
        """The contact that began the track's latest segment, from the segment before where
        two cameras saw the ball in its latest points: ``(point, velocity_prior,
        on_ground)`` for :meth:`Track.kinematics` (``velocity_prior`` as
        :func:`kinematic_fit` takes it, of the velocity as the ball left the contact), else
        None.

        A contact moves the ball's velocity, never its position: the point is where the
        earlier segment's motion meets the ground, between its last observation and a frame
        after the later one's first (the ball's blob as it lands may leave the earlier motion
        a frame early), or the gap's middle; its error the motion's there, loosened as a lone
        camera's prior is (a contact may have changed the motion since). Off the ground the
        ball bounces (see BOUNCE_*; it rolls on where it came down too slowly to bounce
        visibly); off anything else (a post, the net, a keeper, a boot) it leaves as fast as
        a kick may, in any direction, and rolls on where it rolled.
        """
        new, old = track.segments[-1], track.segments[-2]
        before = track.observations[old.first: old.last + 1][-14:]
        if len(before) < 3 or not any(len(o.blobs) >= 2 for o in before):
            return None
        r = self.goal.ball_radius_m
        kin = kinematic_fit([o.point for o in before], r)
        t_a = before[-1].t_s
        t_b = track.observations[new.first].t_s
        t_c, ground = 0.5 * (t_a + t_b), False
        if not kin.on_ground:
            ts = np.linspace(t_a, t_b + 1.0 / self.fps, 17)
            z = np.array([kin.predict(t)[0][2] for t in ts])
            if np.any(z <= r):
                t_c, ground = min(float(ts[int(np.argmax(z <= r))]), t_b), True
        p, cov = kin.predict(t_c)
        p = p.copy()
        p[2] = max(p[2], r)
        point = Point3(t_c, p, cov + 0.05**2 * np.eye(3), ())
        v = kin.velocity_mps + kin.acceleration_mps2 * (t_c - kin.t_s)
        if ground:
            return point, bounce_prior(v, r), abs(float(v[2])) < ROLL_ON_VZ_MPS
        return point, (np.zeros(3), np.full(3, MAX_SPEED_MPS)), kin.on_ground

    def _same_colour(self, track: Track, k: int, blob: Blob) -> bool:
        # The ball keeps its colour (its chroma: its brightness changes with the light); a
        # keeper's glove, a boot or a head next to it does not share it, as a rule.
        seen = [o.blobs[k].colour for o in track.observations[-12:] if k in o.blobs]
        if len(seen) < 4:
            return True
        u, v = _median(np.array([c[0] for c in seen])), _median(np.array([c[1] for c in seen]))
        return abs(blob.colour[0] - u) + abs(blob.colour[1] - v) < COLOUR_TOLERANCE

    def _reacquire(self, frames, blobs: dict[int, Blob], t: float, shifts=None,
                   shift_sigma=None):
        (k, blob), = blobs.items()
        times = {k: frames[k].t_s}
        best = None
        for j, frame in enumerate(frames):
            if j == k or frame is None or not self.detectors[j].ready:
                continue
            for other in self.detectors[j].search(frame):
                pair = {k: blob, j: other}
                point = triangulate_blobs(self.cameras, pair, t, shifts, shift_sigma)
                if point is None or not self._plausible(point) or not self._size_ok(pair, point):
                    continue
                if point.ray_gap_m > max(0.03, 4.0 * point.ray_sigma_m):
                    continue
                if best is None or point.ray_gap_m < best[0]:
                    best = (point.ray_gap_m, pair, {**times, j: frame.t_s})
        return None if best is None else (best[1], best[2])

    def _corrects_lone(self, track: Track, obs: Observation) -> bool:
        """Whether a re-acquired pair places the ball that one camera alone has followed, and
        if so the lone stretch's points moved to the depths it gives.

        One camera's track takes its depth along the rays from its own prediction, which can
        drift by metres (a camera started late: the ball put on the ground, 2.7 m deep); a
        pair whose rays meet then lies beyond the jump gate. But the other camera's blob may
        be another round object (a ball in the net): its ray meets the ball's wherever the
        ball's ray crosses it. The pair is taken only when (i) another such pair, with the
        same cameras, came within LONE_CORRECTION_S, (ii) a ball could have gone from the
        track's last point placed by two cameras to both (the jump gate, from there), and
        (iii) one motion (constant acceleration, gravity's prior) passes through the pairs'
        points, along every ray of the lone camera since (those rays are measurements;
        their depths were the prediction's) and through the points two cameras placed just
        before in the same segment, its chi-square within 5 standard deviations of its
        degrees of freedom. The lone points are then moved along their rays to that
        motion.

        Arguments:
            track: the followed ball (its last observations one camera's).
            obs: the re-acquired pair's observation (two cameras).

        Returns:
            Whether the track was corrected (``obs`` is to be appended).
        """
        observations = track.observations
        lone_cams = {k for o in observations[-3:] for k in o.blobs}
        if len(lone_cams) != 1 or not all(len(o.blobs) == 1 for o in observations[-3:]):
            return False
        (k,) = lone_cams
        if k not in obs.blobs or len(obs.blobs) != 2:
            return False
        (j,) = set(obs.blobs) - {k}
        track.corrections = [c for c in track.corrections
                             if obs.t_s - c.t_s <= LONE_CORRECTION_S and set(c.blobs) == {k, j}]
        earlier = track.corrections[::-1]
        track.corrections.append(obs)
        # The lone stretch: the latest observations seen by camera k alone.
        i0 = len(observations)
        while i0 > 0 and set(observations[i0 - 1].blobs) == {k}:
            i0 -= 1
        lone = observations[max(i0, len(observations) - LONE_CORRECTION_RAYS):]
        # (An earlier pair of another object does not stop a later one of the ball: each
        # earlier one is tried with this one, the latest first.)
        for other in earlier:
            kin = self._one_motion(track, [other, obs], k, i0, lone)
            if kin is not None:
                break
        else:
            return False
        r = self.goal.ball_radius_m
        for o in lone:
            p_o, cov_o = kin.predict(o.t_s)
            ft = o.frame_times.get(k, o.t_s)
            p_k = kin.predict(ft)[0]
            point = point_with_prior(self.cameras[k], k, o.blobs[k], p_k,
                                     cov_o + 0.05**2 * np.eye(3), o.t_s, r)
            point.position_m = point.position_m + (p_o - p_k)
            o.point = point
        track._kin_key = None
        track.corrections = []
        return True

    def _one_motion(self, track: Track, pairs: list[Observation], k: int, i0: int,
                    lone: list[Observation]) -> Kinematics | None:
        """The motion through re-acquired pairs and a lone camera's rays, if they are one
        ball's (tests (i)-(iii) of :meth:`_corrects_lone`), else None.

        Arguments:
            track: the track.
            pairs: the pairs (the lone camera and another), in time order.
            k: the lone camera.
            i0: the index of the lone stretch's first observation.
            lone: its latest observations.
        """
        observations = track.observations
        anchor = observations[i0 - 1] if i0 > 0 else None
        if anchor is not None:
            for p in pairs:
                reach = (MAX_SPEED_MPS * (p.t_s - anchor.t_s) + 0.3
                         + 3.0 * p.point.sigma_m + 3.0 * anchor.point.sigma_m)
                if np.linalg.norm(p.point.position_m - anchor.point.position_m) > reach:
                    return None
        rays = [ray_only(self.cameras[k], o) for o in lone]
        points = rays + [p.point for p in pairs]
        if anchor is not None and anchor.segment == track.segments[-1].index:
            seg = track.segments[-1]
            before = [o for o in observations[max(seg.first, i0 - 6): i0] if len(o.blobs) > 1]
            points = [o.point for o in before] + points
        r = self.goal.ball_radius_m
        ground = all(p.point.position_m[2] < r + 0.05 for p in pairs)
        kin = kinematic_fit(points, r, t_ref=pairs[-1].t_s, on_ground=ground)
        chi2 = 0.0
        for p in points:
            d = p.position_m - kin.predict(p.t_s)[0]
            chi2 += float(d @ p.information @ d)
        dof = 2 * len(rays) + 3 * (len(points) - len(rays)) - 9 + 3
        if dof <= 0 or chi2 > dof + 5.0 * math.sqrt(2.0 * dof):
            return None
        return kin

    def _move_back(self, track: Track) -> None:
        # Re-home up to 4 points before a break that the new segment's extrapolation explains
        # better than the old segment's (the break is seen a frame or two late).
        if len(track.segments) < 2:
            return
        new, old = track.segments[-1], track.segments[-2]
        for _ in range(4):
            if len(old) <= 3:
                break
            candidate = track.observations[old.last]
            old_pts = [o.point for o in track.observations[old.first: old.last]][-12:]
            new_pts = [o.point for o in track.observations[new.first: new.last + 1]][:12]
            if len(new_pts) < 2:
                break
            k_old = kinematic_fit(old_pts, self.goal.ball_radius_m)
            k_new = kinematic_fit(new_pts, self.goal.ball_radius_m, t_ref=new_pts[0].t_s)
            c = candidate.point

            def chi2(k: Kinematics, c=c) -> float:
                p, cov = k.predict(c.t_s)
                d = c.position_m - p
                return float(d @ solve(cov + c.covariance + 1e-8 * np.eye(3), d))

            if chi2(k_new) < chi2(k_old):
                old.last -= 1
                new.first -= 1
                candidate.segment = new.index
            else:
                break

    def refine(self, track: Track, index: int, every_part: bool = False) -> list[int]:
        """Cut a segment where a contact hides in it (see :func:`best_split`), repeatedly.

        Arguments:
            track: the track.
            index: the segment's index.
            every_part: search the part before each cut again too (a segment may hold more
                than one contact: a bounce and the net); otherwise only the part after it
                (the one a decision near the goal rests on).

        Returns:
            The indices of the segments it now consists of.
        """
        todo, out, cuts = [index], [], 0
        while todo:
            i = todo.pop(0)
            seg = track.segments[i]
            span = (seg.first, seg.last)
            found = None
            if seg.refined != span and cuts < MAX_CUTS:
                obs = track.observations[seg.first: seg.last + 1]
                # A ball that has come to rest (a keeper's stop, a wall) is cut there first:
                # a path fitted across the stop runs on past where the ball lies.
                # The first instants at rest may still jitter (a ball settling, the keeper's
                # hands over it): the stop is where the points best split just before.
                pts = [o.point for o in obs]
                rest = rest_start(obs)
                if rest is not None:
                    found = best_split(pts, self.goal.ball_radius_m,
                                       within=(rest - REST_BACK, rest))
                    found = (rest if found is None or found[0] is None else found[0],
                             math.inf)
                else:
                    found = best_split(pts, self.goal.ball_radius_m)
            if found is None or found[1] < SPLIT_GAIN:
                if cuts < MAX_CUTS:
                    seg.refined = span
                out.append(i)
                continue
            cut = seg.first + found[0]
            cuts += 1
            # Insert a segment: every later segment's index moves up by one.
            for later in track.segments[seg.index + 1:]:
                later.index += 1
                for o in track.observations[later.first: later.last + 1]:
                    o.segment = later.index
            new = Segment(seg.index + 1, cut, seg.last, closed=seg.closed)
            seg.last = cut - 1
            seg.closed = True
            track.segments.insert(seg.index + 1, new)
            for o in track.observations[new.first: new.last + 1]:
                o.segment = new.index
            track._kin_key = None
            # The parts are searched left to right, so ``out`` stays in order.
            if every_part:
                todo = [i, i + 1] + [j + 1 for j in todo]
            else:
                out.append(i)
                todo = [i + 1]
        return out

    def _restart(self, result: StepResult) -> None:
        # Bounded memory on a live stream: a track this long is ended (its plays are decided
        # as at any end) and the ball goes on in a new one from its latest segment's points.
        old = self.ball
        self._miss_out(old, result)
        result.lost, result.closed_segment = False, None  # the old track is decided as finished
        track = self._new_track()
        for obs in old.segment_points(limit=12):
            track.append(Observation(obs.t_s, obs.frame, obs.blobs, obs.frame_times, obs.point,
                                     empty=obs.empty))
        track.confirmed = True
        track.continues = old.id
        self.ball = track
        self.history = (self.history + [track])[-HISTORY:]
        result.confirmed_now = True

    def _miss_out(self, track: Track, result: StepResult) -> None:
        track.ended = True
        track.pending = None
        track.segments[-1].closed = True
        self.finished.append(track)
        self.ball = None
        result.lost = True
        result.closed_segment = track.segments[-1].index

    def _into_woodwork(self, track: Track, kin: Kinematics, t_s: float) -> bool:
        """Whether the track's predicted motion ran into a post or the bar between the
        latest observation two cameras or more placed and ``t_s``."""
        last = next((o for o in reversed(track.observations[-64:]) if len(o.blobs) >= 2), None)
        if last is None or last.t_s >= t_s:
            return False
        r = self.goal.ball_radius_m
        p_now = kin.predict(t_s)[0]
        if float(self.goal.post_bar_distance_m(p_now)) > r + 1.0:
            return False  # (far from the frame: nothing to run into)
        path = np.array([kin.predict(float(s))[0] for s in np.linspace(last.t_s, t_s, 9)])
        return bool(np.any(self.goal.post_bar_distance_m(path) < r))

    def _miss(self, track: Track, result: StepResult) -> None:
        track.misses += 1
        if track.misses > self.max_misses:
            self._miss_out(track, result)

    # --------------------------------------------------------------------------- search

    def _search(self, frames, t, frame_no, result: StepResult) -> None:
        # The followed ball's blobs at this instant are its own, not a candidate's (a post's
        # deflection once gave them to a decoy's track, then "seen outside the goal").
        own_obs = None if self.ball is None else self.ball.observation_at(t)
        per_camera: list[list[Blob]] = []
        for k, frame in enumerate(frames):
            if frame is None or not self.detectors[k].ready:
                per_camera.append([])
                continue
            blobs = self.detectors[k].search(frame)
            if own_obs is not None:
                own = own_obs.blobs.get(k)
                if own is not None:
                    blobs = [b for b in blobs if math.hypot(b.u - own.u, b.v - own.v)
                             > 2.0 * own.radius_px + own.length_px]
            per_camera.append(blobs)
        candidates = self._hypotheses(per_camera, frames, t)
        for track in list(self.tentative):
            track.misses += 1
        used = set()
        for track in self.tentative:
            kin = track.kinematics(self.goal.ball_radius_m)
            p_pred, cov = kin.predict(t)
            dt = t - track.last.t_s
            gate = MAX_SPEED_MPS * dt + 0.25
            best, best_d = None, gate
            for i, (point, _, _) in enumerate(candidates):
                if i in used:
                    continue
                d = float(np.linalg.norm(point.position_m - p_pred))
                if len(track.observations) >= 3:
                    last = track.last.point.position_m
                    d = min(d, float(np.linalg.norm(point.position_m - last)))
                if d < best_d:
                    best, best_d = i, d
            if best is not None:
                used.add(best)
                point, blobs, times = candidates[best]
                if _beyond_reach(kin, track.last.point, point, dt):
                    # Another object (or the ball after a wrong pairing): the candidate is
                    # judged on its motion from here on.
                    track.since = len(track.observations)
                track.append(Observation(t, frame_no, blobs, times, point))
                track.misses = 0
        for i, (point, blobs, times) in enumerate(candidates):
            if i in used:
                continue
            track = self._new_track()
            track.append(Observation(t, frame_no, blobs, times, point))
            self.tentative.append(track)
        keep = []
        # (Counts of searches: 50 ms without the candidate, 30 ms of its observations.)
        patience = max(3, int(round(0.05 / self.search_period_s)))
        for track in self.tentative:
            if track.misses > patience:
                continue
            if (self.ball is None or self._replaceable(self.ball, track)) and \
                    self._is_ball(track):
                if self.ball is not None:
                    # A ball that stayed away from the goal gives way to one that comes to it
                    # (a wrong pairing of blobs followed elsewhere, or another ball).
                    self._miss_out(self.ball, result)
                    result.lost, result.closed_segment = False, None
                track.confirmed = True
                self.ball = track
                self.history = (self.history + [track])[-HISTORY:]
                result.confirmed_now = True
                continue
            keep.append(track)
        # Bounded memory: the freshest few candidates.
        self.tentative = sorted(keep, key=lambda tr: -tr.last.t_s)[:12]

    def _hypotheses(self, per_camera, frames, t):
        """3D candidates from blobs: pairs across cameras (or one camera and the size)."""
        out = []
        cams_with = [k for k, b in enumerate(per_camera) if b]
        if len(self.cameras) == 1 or len(cams_with) == 1:
            for k in cams_with:
                for blob in per_camera[k]:
                    point = point_from_size(self.cameras[k], k, blob, self.goal.ball_radius_m,
                                            t)
                    if self._plausible(point) and self._size_ok({k: blob}, point):
                        out.append((point, {k: blob}, {k: frames[k].t_s}))
            return out
        seen = []
        rejected_by_rays = False
        # A frame not taken at the instant (cameras at other rates or starts) saw the ball
        # where it was then: with no track to say how it moved, as far as the fastest ball
        # goes (a quarter of that a standard error: the rays' 4-sigma gate below lets them
        # miss by it; nothing for frames taken at t).
        spread = {k: 0.25 * MAX_SPEED_MPS * abs(frames[k].t_s - t) for k in cams_with}
        for i, a in enumerate(cams_with):
            for b in cams_with[i + 1:]:
                for blob_a in per_camera[a]:
                    for blob_b in per_camera[b]:
                        blobs = {a: blob_a, b: blob_b}
                        point = triangulate_blobs(self.cameras, blobs, t, None, spread)
                        if point is None or not self._plausible(point) or \
                                self._below_any_ball(point):
                            continue
                        if not self._size_ok(blobs, point):
                            found = self._measured_as_ball(frames, blobs, point, t)
                            if found is None:
                                continue
                            blobs, point = found
                        # The rays must meet within their errors (a wrong pairing meets
                        # only by chance, and seldom that closely).
                        if point.ray_gap_m > max(0.03, 4.0 * point.ray_sigma_m):
                            rejected_by_rays = True
                            continue
                        if any(np.linalg.norm(point.position_m - q) < 0.15 for q in seen):
                            continue
                        seen.append(point.position_m)
                        out.append((point, blobs, {a: frames[a].t_s, b: frames[b].t_s}))
        if rejected_by_rays and not out:
            # (Counted, but not as the rig's disagreement: with no ball followed, two cameras'
            # blobs are often of two different things.)
            self.ray_rejects += 1
        if not out:
            # No pair agrees (a camera sees only part of a low-contrast ball, or none of it):
            # each camera's plausible blobs on their own, the depth from their size.
            for k in cams_with:
                for blob in per_camera[k]:
                    point = point_from_size(self.cameras[k], k, blob, self.goal.ball_radius_m,
                                            t)
                    if self._plausible(point) and self._size_ok({k: blob}, point):
                        out.append((point, {k: blob}, {k: frames[k].t_s}))
        return out

    def _replaceable(self, ball: Track, candidate: Track) -> bool:
        # The followed ball has stayed far from the goal for a while, the candidate is near it.
        if ball.span_s < 0.2:
            return False
        recent = [o.point.position_m for o in ball.observations[-24:]]
        far = float(np.max(self.goal.box_depth_m(np.array(recent)))) < -REPLACE_FAR_M
        near = float(self.goal.box_depth_m(candidate.last.point.position_m)) > -REPLACE_NEAR_M
        return far and near

    def _size_ok(self, blobs, point) -> bool:
        ratios = []
        for k, blob in blobs.items():
            expected = self._expected_radius(self.cameras[k], point.position_m)
            ratio = blob.radius_px / expected
            # A blob whose visible edge a disc of the expected radius runs through may be a
            # part of that ball (hidden, or shaded into the grass): only its upper size counts.
            if not (EDGE_FIT_MIN_RATIO if blob.edge_fit else 0.6) < ratio < 1.6:
                return False
            if not blob.edge_fit:
                ratios.append(ratio)
        # Seen by several cameras, one ball is the same size in each for its distance.
        return len(ratios) < 2 or max(ratios) / min(ratios) < 1.5

    def _measured_as_ball(self, frames, blobs: dict[int, Blob], point: Point3, t: float):
        """A pair whose blobs are too small for the ball their rays put there, measured
        again as that ball: each small blob at full resolution with the radius the point
        gives it, kept where a disc of that radius runs through its visible edge (a ball
        partly hidden or shaded is seen as a part of it: its area says little, its edge
        where it is seen says where it is). Returns ``(blobs, point)`` or None."""
        # The rays of a part of the ball miss each other by up to its radius.
        if point.ray_gap_m > 2.0 * self.goal.ball_radius_m + 4.0 * point.ray_sigma_m:
            return None
        out = dict(blobs)
        parts = False
        for k, blob in blobs.items():
            expected = self._expected_radius(self.cameras[k], point.position_m)
            if blob.radius_px / expected >= 0.6:
                continue
            if blob.radius_px / expected <= EDGE_FIT_MIN_RATIO or frames[k] is None:
                return None
            uv = project(self.cameras[k], point.position_m[None])[0]
            reach = 1.5 * expected + blob.length_px + 3.0
            again = self.detectors[k].measure(frames[k], float(uv[0]), float(uv[1]), reach,
                                              expected, precise=True)
            if again is None:
                return None
            if not again.edge_fit:
                # A part whose edge places no disc: kept only where the rays meet closely.
                if again.radius_px / expected <= PARTS_MIN_RATIO:
                    return None
                parts = True
            out[k] = again
        spread = {k: 0.25 * MAX_SPEED_MPS * abs(frames[k].t_s - t) for k in out}
        point = triangulate_blobs(self.cameras, out, t, None, spread)
        if point is None or not self._plausible(point):
            return None
        if parts:
            if point.ray_gap_m > PARTS_RAY_GAP_M or not self._parts_ok(out, point):
                return None
        elif not self._size_ok(out, point):
            return None
        return out, point

    def _below_any_ball(self, point: Point3) -> bool:
        # Rays that meet lower than a ball's centre can read (LOWEST_CENTRE_RADII of its
        # radius, by 3 standard errors) meet on the ground: the ball in one camera with a
        # shadow or a mark on the grass in another (or two such marks), never the ball.
        sz = math.sqrt(max(float(point.covariance[2, 2]), 0.0))
        return float(point.position_m[2]) + 3.0 * sz < LOWEST_CENTRE_RADII * \
            self.goal.ball_radius_m

    def _parts_ok(self, blobs, point) -> bool:
        # Each blob a part of the ball the point puts there: no larger than the ball, no
        # smaller than PARTS_MIN_RATIO of it. The point no lower than a ball's centre seen
        # that way can read: a part's centre lies within the rest of the radius of the
        # ball's (a shadow on the grass, whose rays meet on the ground in every camera, lies
        # a radius below: woodwork bar-523). And before the line: behind it the net cuts
        # whatever is there into parts (a round object moving in the goal, futsal bar-502),
        # and a ball on its way to the goal is followed from the field.
        ratios = [blob.radius_px / self._expected_radius(self.cameras[k], point.position_m)
                  for k, blob in blobs.items()]
        y, z = float(point.position_m[1]), float(point.position_m[2])
        return all(PARTS_MIN_RATIO < q < 1.6 for q in ratios) and \
            z > self.goal.ball_radius_m * min(ratios) and y < 0.0

    def _part_slack_m(self, observations: list[Observation]) -> float:
        """How far a roll seen as parts of the ball may read above the ground, m: the
        ball's radius times the median over the observations of how far their smallest blob
        falls short of ``PART_SLACK_RATIO`` of the ball. (Its shaded lower side lost to
        compression in every camera, a roll reads up to the part missed high, neither on the
        ground nor flying without it: crf34 stopped-700, 2-3 cm high, blobs 0.6-0.8 of the
        ball; benchmarks/README.md, "Parts of the ball in both cameras".)"""
        short = [max(max(0.0, PART_SLACK_RATIO - b.radius_px / self._expected_radius(
            self.cameras[k], o.point.position_m)) for k, b in o.blobs.items())
            for o in observations]
        return self.goal.ball_radius_m * _median(np.array(short))

    def _is_ball(self, track: Track) -> bool:
        """Whether a candidate moves like a kicked ball (see the module docstring): its motion
        since the last jump no ball could have made (``Track.since``)."""
        obs = track.observations[track.since:]
        n_min = max(5, int(round(0.03 / self.search_period_s)))
        if len(obs) < n_min:
            return False
        pts = [o.point for o in obs]
        p = np.array([q.position_m for q in pts])
        if np.linalg.norm(p[-1] - p[0]) < 0.15:
            return False  # not moving: a ghost, a second ball at rest
        kin = kinematic_fit(pts[-20:], self.goal.ball_radius_m,
                            ground_slack_m=self._part_slack_m(obs[-20:]))
        speed = float(np.linalg.norm(kin.velocity_mps))
        speed_sigma = math.sqrt(max(np.trace(kin.covariance[3:6, 3:6]), 0.0))
        if speed > MAX_SPEED_MPS:
            return False
        if speed - 2.0 * speed_sigma > FAST_SPEED_MPS:
            return True
        span = obs[-1].t_s - obs[0].t_s
        r = self.goal.ball_radius_m
        if kin.on_ground:
            return span >= 0.1 and speed > 0.3
        # Flying freely (off the ground): the vertical acceleration is gravity's (drag adds
        # a little), over at least a tenth of a second.
        flying = [q for q in pts[-40:] if q.position_m[2] > r + 0.05]
        if len(flying) < 5 or flying[-1].t_s - flying[0].t_s < 0.1:
            return False
        az, sigma_az = kinematic_fit_free(flying)
        # Gravity's, and told from none as surely (FALL_SIGMAS): a carried object (a head, a
        # ball in a hand, a sphere carried across the goal) does not fall, and points to 6 mm
        # over a tenth of a second leave az's error at 2-3 m/s^2, where a level path
        # passes the first test alone (benchmarks/README.md, "A carried object").
        return (abs(az + GRAVITY_MPS2) < max(3.5, FALL_SIGMAS * sigma_az) and sigma_az < 3.0
                and az + FALL_SIGMAS * sigma_az < 0.0)


def _reach_speed_mps(kin: Kinematics, dt_s: float) -> float:
    """The fastest a candidate can have moved since its last point, m/s: no contact (a
    bounce, a post, the net) adds speed to a ball and gravity adds at most ``g dt``, so its
    speed is at most its fitted speed, plus 3 standard errors of it, plus that (at most the
    fastest kick)."""
    speed = float(np.linalg.norm(kin.velocity_mps))
    sigma = math.sqrt(max(float(np.trace(kin.covariance[3:6, 3:6])), 0.0))
    return min(MAX_SPEED_MPS, speed + 3.0 * sigma + GRAVITY_MPS2 * dt_s)


def _beyond_reach(kin: Kinematics, last: Point3, point: Point3, dt_s: float) -> bool:
    """Whether a candidate's new point lies beyond where its motion so far could have
    taken it since its last point (:func:`_reach_speed_mps`, plus a ball's diameter and 3
    standard errors of each point): another object that a search paired in its place (a
    sphere carried behind the line after the ball's first points), or the ball after a
    kick. Either way, the motion before says nothing of the one after."""
    jump = float(np.linalg.norm(point.position_m - last.position_m))
    return jump > (_reach_speed_mps(kin, dt_s) * dt_s + 0.25
                   + 3.0 * (last.sigma_m + point.sigma_m))


def kinematic_fit_free(points: list[Point3]) -> tuple[float, float]:
    """Vertical acceleration of points with no prior (value and standard error), m/s^2."""
    t_ref = points[-1].t_s
    a_rows, rhs, weights = [], [], []
    for p in points:
        tau = p.t_s - t_ref
        a_rows.append([1.0, tau, 0.5 * tau * tau])
        rhs.append(p.position_m[2])
        weights.append(1.0 / max(p.covariance[2, 2], 1e-8))
    a = np.array(a_rows)
    w = np.array(weights)
    info = a.T @ (a * w[:, None])
    cov = inv(info + 1e-12 * np.eye(3))
    theta = cov @ (a.T @ (w * np.array(rhs)))
    return float(theta[2]), float(math.sqrt(max(cov[2, 2], 0.0)))


def ray_only(camera: Camera, obs: Observation) -> Point3:
    """A lone camera's observation as what it measured: its ray at its frame time (the point
    moved onto it), with no information along it (its depth was the track's prediction)."""
    from ._camera import pixel_rays

    (k, blob), = obs.blobs.items()
    d = pixel_rays(camera, np.array([[blob.u, blob.v]]))[0]
    c = camera.centre_m
    along = float(np.dot(obs.point.position_m - c, d))
    sigma = blob.sigma_px * max(along, 0.1) / camera.focal_px
    proj = np.eye(3) - np.outer(d, d)
    point = Point3(obs.frame_times.get(k, obs.t_s), c + along * d,
                   sigma**2 * proj + RAY_ONLY_SIGMA_M**2 * np.outer(d, d), (k,))
    point.__dict__["_information"] = proj / sigma**2 + np.outer(d, d) / RAY_ONLY_SIGMA_M**2
    return point


def _ray_distance(camera: Camera, blob: Blob, point: np.ndarray) -> float:
    from ._camera import pixel_rays

    d = pixel_rays(camera, np.array([[blob.u, blob.v]]))[0]
    rel = point - camera.centre_m
    return float(np.linalg.norm(rel - np.dot(rel, d) * d))
