"""The demo rover's traverse: a true path over the terrain and the path the rover reports.

The true path is driven by a simple autonomous-navigation model over the ground truth
(:class:`~rovermap.demo.terrain.Terrain`): drives of tens of metres toward mission goals
(named craters), steered with a bounded curvature (arcs), turning in place when the goal is far
off the bow, repelled by crater keep-out discs (no drive enters a crater interior) and by the
site's edge, with a slow random wander.  The rover reports a point every 0.5-1 m (a drive
step).

The reported path is dead reckoning (paper section I: "a nominal error margin of 10 %"):
for commanded step ``c_k`` along the true heading ``theta_k``::

    true_{k+1}     = true_k     + c_k (1 - f_d)(1 + e_d) u(theta_k)
    reported_{k+1} = reported_k + c_k u(theta_k + eps_k)

with ``u(a) = (sin a, cos a)`` (headings clockwise from north), per-drive odometry scale error
``e_d ~ N(0, 0.05)``, slip ``f_d`` (small; on a few drives, more on steep slopes, 40-100 %:
the rover reports motion it did not make, as in Eagle crater) and a heading error ``eps`` that
accumulates (a random step per drive plus a gyro drift per metre) and is partly reset by sun
finding at each new site.  The per-drive error ``|D_rep - D_true| / L_rep`` (displacements
over a drive of reported length ``L_rep``) averages about 0.1.

The dense campaign (``dense``) on the wall of Victoria is laid out like Spirit's at Home Plate
(:func:`~rovermap.demo.campaign.campaign_stops`: its step and turn distributions, creeping,
re-imaging from the same spot, runs of longer drives; coverage depth ~14 instead of ~2 for a
uniform walk): the rover turns in place toward each stop and drives straight to it (0.4-0.8 m
points; a shorter drive is one point, a stop at the same spot re-images from the same
position, a point that does not move); stops stay in the 200 x 200 m box, on the wall band
(0.6-1.3 crater radii from the centre) and out of other craters' keep-out discs.

Numbering is MER's: the rover motion counter (site, drive) is unique per point, the drive
counter increasing within a site and a new site declared every few drives; one sol per drive
(sometimes two drives a sol, sometimes sols without a drive).  Navcam locations (3+ stereo
pairs) are the ends of drives; other points have 0-2 pairs.

Examples
--------
>>> from rovermap.demo.terrain import Terrain
>>> tr = generate_traverse(Terrain(0, 512.0), seed=0)
>>> len(tr) > 100, bool((tr.pairs[tr.navcam_idx] >= 3).all())
(True, True)
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt
from tqdm import tqdm

from ..types import FloatArray
from .campaign import MOVE_MIN_M, campaign_stops
from .terrain import Terrain

LONG_POINTS = 50_000
LONG_NAVCAM = 800
DENSE_NAVCAM = 320
DENSE_BOX_M = 200.0
KEEPOUT_MIN_D = 5.0
"""Craters at least this wide are never entered (their rim is)."""


@dataclass(frozen=True)
class DemoTraverse:
    """True and reported rover path (site metres), one row per reported point.

    ``drive_index`` numbers the drive commands (0..); ``navcam_idx`` are the points with 3+
    Navcam pairs; ``azimuth[i]`` is the (start, end) azimuth range in degrees clockwise from
    north of the mosaic at ``navcam_idx[i]`` ((0, 360) for a full panorama), ``dense[i]`` tells
    whether it belongs to the heavy-coverage campaign.  ``slip`` and ``odometry`` are the
    per-drive slip fraction and odometry scale error.
    """

    true_xy: FloatArray
    reported_xy: FloatArray
    true_heading: FloatArray
    heading: FloatArray
    z: FloatArray
    true_z: FloatArray
    sol: np.ndarray
    site: np.ndarray
    drive: np.ndarray
    pairs: np.ndarray
    drive_index: np.ndarray
    navcam_idx: np.ndarray
    azimuth: FloatArray
    dense: np.ndarray
    slip: FloatArray
    odometry: FloatArray
    dense_box: tuple[float, float, float, float] | None = None
    info: dict[str, Any] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.true_xy.shape[0])


def drive_errors(true_xy: FloatArray, reported_xy: FloatArray, drive_index: np.ndarray
                 ) -> tuple[FloatArray, FloatArray]:
    """Per-drive reported length ``L`` and relative dead-reckoning error ``|dR - dT| / L``.

    A drive's displacement is end minus start (its start is the previous drive's last point);
    ``dR``/``dT`` are the reported and true displacements, ``L`` the reported path length.

    Examples
    --------
    >>> t = np.array([[0.0, 0.0], [0.0, 9.0], [0.0, 18.0]])
    >>> r = np.array([[0.0, 0.0], [0.0, 10.0], [0.0, 20.0]])
    >>> length, err = drive_errors(t, r, np.array([0, 0, 0]))
    >>> length.round(3).tolist(), err.round(3).tolist()
    ([20.0], [0.1])
    """
    _, first = np.unique(drive_index, return_index=True)
    last = np.append(first[1:] - 1, drive_index.size - 1)
    start = np.maximum(first - 1, 0)
    seg = np.r_[0.0, np.hypot(*np.diff(reported_xy, axis=0).T)]
    cum = np.cumsum(seg)
    length = cum[last] - cum[start]
    d_rep = reported_xy[last] - reported_xy[start]
    d_true = true_xy[last] - true_xy[start]
    err = np.hypot(*(d_rep - d_true).T) / np.maximum(length, 1e-9)
    return length, err


MOSAIC_HEADING_ERROR_MAX_DEG = 5.0
"""Bound of the heading error a Navcam mosaic is projected with (the imaging sol's sun finding)."""


def mosaic_heading_error(heading_deg: npt.ArrayLike, true_heading_deg: npt.ArrayLike
                         ) -> FloatArray:
    """The heading error (degrees, clockwise) the demo projects a location's Navcam cloud with.

    The rover turns its rover-frame cloud into site east/north with the heading it believes,
    so the cloud is the true one rotated clockwise about the rover by
    ``e = clip(wrap(reported - true), -5, 5)`` degrees (the sun-finding update before a
    mosaic bounds the error to :data:`MOSAIC_HEADING_ERROR_MAX_DEG`).  A correction that
    rotates the mosaic by ``-e`` undoes it.

    Examples
    --------
    >>> mosaic_heading_error([359.0, 10.0, 0.0], [1.0, 2.0, 0.0]).tolist()
    [-2.0, 5.0, 0.0]
    """
    d = (np.asarray(heading_deg, np.float64) - np.asarray(true_heading_deg, np.float64)
         + 180.0) % 360.0 - 180.0
    return np.clip(d, -MOSAIC_HEADING_ERROR_MAX_DEG, MOSAIC_HEADING_ERROR_MAX_DEG)


def rotate_cloud(points: npt.ArrayLike, degrees: float) -> FloatArray:
    """Rotate rover-relative points ``(n, 2+)`` clockwise by ``degrees`` about the origin.

    Azimuths (clockwise from north) grow by ``degrees``: ``x' = x cos a + y sin a``,
    ``y' = -x sin a + y cos a``; other columns (z) are kept.

    Examples
    --------
    >>> rotate_cloud([[0.0, 1.0, 0.5]], 90.0).round(6).tolist()
    [[1.0, 0.0, 0.5]]
    """
    p = np.array(points, dtype=np.float64, copy=True)
    a = math.radians(float(degrees))
    if a == 0.0 or p.size == 0:
        return p
    c, s = math.cos(a), math.sin(a)
    x, y = p[:, 0].copy(), p[:, 1].copy()
    p[:, 0] = x * c + y * s
    p[:, 1] = -x * s + y * c
    return p


def _wrap(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    return (a + math.pi) % (2 * math.pi) - math.pi


class _Planner:
    """Crater keep-out discs and the steering field around them (a per-cell lookup table)."""

    CELL = 16.0

    def __init__(self, terrain: Terrain) -> None:
        c = terrain.craters
        sel = np.flatnonzero(c["diameter"] >= KEEPOUT_MIN_D)
        r = c["diameter"][sel] / 2
        keep = 1.05 * r + 2.0
        rng_ = np.maximum(12.0, 0.5 * r)
        reach = keep + rng_
        self.cells: dict[tuple[int, int], list[tuple[int, float, float, float, float]]] = {}
        for i, x, y, k, g, q in zip(sel.tolist(), c["x"][sel].tolist(), c["y"][sel].tolist(),
                                    keep.tolist(), rng_.tolist(), reach.tolist(), strict=True):
            for ci in range(math.floor((x - q) / self.CELL), math.floor((x + q) / self.CELL) + 1):
                for cj in range(math.floor((y - q) / self.CELL),
                                math.floor((y + q) / self.CELL) + 1):
                    self.cells.setdefault((ci, cj), []).append((i, x, y, k, g))
        self.half = terrain.extent_m / 2
        self.disabled: set[int] = set()

    def _near(self, x: float, y: float) -> list[tuple[int, float, float, float, float]]:
        return self.cells.get((math.floor(x / self.CELL), math.floor(y / self.CELL)), [])

    def blocked(self, x: float, y: float) -> bool:
        """Inside a keep-out disc or off the site."""
        m = self.half - 5.0
        if abs(x) > m or abs(y) > m:
            return True
        return any(i not in self.disabled and math.hypot(x - cx, y - cy) < k
                   for i, cx, cy, k, _ in self._near(x, y))

    def push(self, x: float, y: float) -> tuple[float, float]:
        """Repulsion vector from nearby keep-out discs and the site edge."""
        px = py = 0.0
        for i, cx, cy, k, g in self._near(x, y):
            if i in self.disabled:
                continue
            dx, dy = x - cx, y - cy
            r = max(math.hypot(dx, dy), 1e-6)
            d = r - k
            if d < g:
                w = 3.0 * max(1.0 - d / g, 0.0) ** 2
                px += w * dx / r
                py += w * dy / r
        edge = 40.0
        for v, sgn in ((x, 1.0), (-x, -1.0)):
            if v > self.half - edge:
                px -= sgn * 3.0 * ((v - self.half + edge) / edge) ** 2
        for v, sgn in ((y, 1.0), (-y, -1.0)):
            if v > self.half - edge:
                py -= sgn * 3.0 * ((v - self.half + edge) / edge) ** 2
        return px, py


@dataclass
class _Leg:
    """A list of goals driven with one drive-length law and mosaic policy."""

    goals: list[tuple[float, float]]
    drive_m: tuple[float, float]  # lognormal median, sigma (unused when dense: campaign_stops)
    dense: bool = False
    box: tuple[float, float, float, float] | None = None
    crater: int | None = None  # keep-out disabled for this crater (dense campaign)


def _route(terrain: Terrain, rng: np.random.Generator, long: bool, dense: bool
           ) -> tuple[list[_Leg], tuple[float, float, float, float] | None, int | None]:
    s = terrain.scale
    byname = {c["name"]: c for c in terrain.named_craters}

    def outside(name: str, ang_deg: float, extra: float = 12.0) -> tuple[float, float]:
        c = byname[name]
        a = math.radians(ang_deg)
        r = c["diameter"] / 2 * 1.05 + 2.0 + extra * s + 3.0
        return c["x"] + r * math.sin(a), c["y"] + r * math.cos(a)

    main = [outside("Fram", -40), outside("Endurance", 270), outside("Endurance", 200),
            outside("Endurance", 150), outside("Argo", -20), outside("Beagle", 200)]
    legs = [_Leg(main, (32.0, 0.45))]
    box = None
    vic_idx = None
    if dense:
        v = byname["Victoria"]
        vx, vy, vr = v["x"], v["y"], v["diameter"] / 2
        ang = math.atan2(-vx, -vy)  # toward the landing site
        bx, by = vx + vr * math.sin(ang), vy + vr * math.cos(ang)
        side = min(DENSE_BOX_M, 0.45 * terrain.extent_m)
        box = (bx - side / 2, by - side / 2, bx + side / 2, by + side / 2)
        legs.append(_Leg([outside("Victoria", math.degrees(ang), 15.0)], (32.0, 0.45)))
        vic_idx = len(terrain.crater_d) - len(terrain.named_craters) + [
            c["name"] for c in terrain.named_craters].index("Victoria")
        legs.append(_Leg([], (0.0, 0.0), dense=True, box=box, crater=vic_idx))
    if long:
        legs.append(_Leg([], (35.0, 0.4)))
    return legs, box, vic_idx


class _Rover:
    """The state of one traverse being driven: the true and reported pose, the recorded
    points and per-drive figures, the site counter; one method per step of the model."""

    def __init__(self, terrain: Terrain, rng: np.random.Generator, plan: _Planner,
                 vic: int | None, progress: bool) -> None:
        self.terrain, self.rng, self.plan, self.vic = terrain, rng, plan, vic
        self.s = terrain.scale
        self.half = terrain.extent_m / 2
        self.tx, self.ty = 8.0 * self.s, 0.0
        self.rx, self.ry = self.tx, self.ty
        self.theta = math.radians(100.0)
        self.eps = math.radians(rng.normal(0, 1.0))
        self.tru: list[tuple[float, float]] = [(self.tx, self.ty)]
        self.rep: list[tuple[float, float]] = [(self.rx, self.ry)]
        self.ths: list[float] = [self.theta]
        self.epss: list[float] = [self.eps]
        self.dix: list[int] = [-1]
        self.ends: list[int] = []
        self.end_dense: list[bool] = []
        self.end_dir: list[float] = []
        self.slips: list[float] = []
        self.odos: list[float] = []
        self.wander = 0.0
        self.n_dense = 0
        self.breaks: list[int] = []
        self.drives_in_site = 0
        self.next_site = int(rng.integers(3, 7))
        self.bar = tqdm(total=None, desc="traverse", unit="pt", disable=not progress,
                        leave=False)

    # -- bookkeeping ----------------------------------------------------------------------
    def record(self, drive: int) -> None:
        """Append the rover's current true and reported state as a point of ``drive``."""
        self.tru.append((self.tx, self.ty))
        self.rep.append((self.rx, self.ry))
        self.ths.append(self.theta)
        self.epss.append(self.eps)
        self.dix.append(drive)

    def end_drive(self, dense: bool, steps: int) -> None:
        """Close a drive: its end is a Navcam location; every few drives a new site, where sun
        finding resets the heading error."""
        self.ends.append(len(self.tru) - 1)
        self.drives_in_site += 1
        if self.drives_in_site >= self.next_site:
            self.breaks.append(len(self.tru) - 1)
            self.drives_in_site = 0
            self.next_site = int(self.rng.integers(3, 7))
            self.eps = math.radians(self.rng.normal(0.0, 1.5))
        self.end_dense.append(dense)
        self.end_dir.append(self.theta)
        self.n_dense += int(dense)
        self.bar.update(steps)

    def on_wall(self, x: float, y: float) -> bool:
        """Inside the dense campaign's band on the wall of its crater (0.6-1.3 radii)."""
        if self.vic is None:
            return True
        c = self.terrain.craters
        rho = float(math.hypot(x - c["x"][self.vic], y - c["y"][self.vic]) / (
            c["diameter"][self.vic] / 2))
        return 0.6 < rho < 1.3

    def random_goal(self, in_box: tuple[float, float, float, float] | None
                    ) -> tuple[float, float]:
        """A reachable random goal (in ``in_box`` and on the wall, else anywhere on the site)."""
        rng, half = self.rng, self.half
        for _ in range(200):
            if in_box is not None:
                m = 15.0 * self.s
                gx = rng.uniform(in_box[0] + m, in_box[2] - m)
                gy = rng.uniform(in_box[1] + m, in_box[3] - m)
                if self.vic is not None and not self.on_wall(gx, gy):
                    continue
            else:
                m = 60.0 * self.s + 10.0
                gx, gy = rng.uniform(-half + m, half - m, 2)
            if abs(gx) < half - 10 and abs(gy) < half - 10 and not self.plan.blocked(gx, gy):
                return float(gx), float(gy)
        return float(self.tx), float(self.ty)

    def done(self, leg: _Leg, gi: int) -> bool:
        if leg.dense:
            return self.n_dense >= DENSE_NAVCAM
        if leg.goals:
            return gi >= len(leg.goals)
        return len(self.tru) >= LONG_POINTS and len(self.ends) >= LONG_NAVCAM

    # -- the dense campaign -----------------------------------------------------------------
    def dense_leg(self, leg: _Leg) -> None:
        """The campaign: turn in place toward each stop and drive straight to it."""
        assert leg.box is not None
        rng = self.rng
        stops: list[tuple[float, float]] = []
        entry: tuple[float, float] | None = self.random_goal(leg.box)
        for _ in range(20 * DENSE_NAVCAM):  # bounded: a crowded box ends the leg
            if self.n_dense >= DENSE_NAVCAM:
                break
            if not stops:  # the next batch of the campaign, from where the rover is
                xy, _ = campaign_stops(
                    DENSE_NAVCAM + 1, rng, leg.box, start=entry or (self.tx, self.ty),
                    heading=self.theta,
                    blocked=lambda x, y: self.plan.blocked(x, y) or not self.on_wall(x, y))
                stops = [(float(a), float(b)) for a, b in xy[0 if entry else 1:]]
                entry = None
            gx, gy = stops.pop(0)
            d = len(self.slips)
            f = rng.uniform(0.3, 1.0) if rng.random() < 0.03 else rng.uniform(0.0, 0.03)
            e = rng.normal(0.0, 0.045)
            self.eps += math.radians(rng.normal(0.0, 2.0))
            dist = math.hypot(gx - self.tx, gy - self.ty)
            nsteps = 0 if dist < MOVE_MIN_M else max(1, math.ceil(dist / 0.8))
            c = 0.0
            if nsteps:
                self.theta = math.atan2(gx - self.tx, gy - self.ty)  # turn in place, then go
                c = dist / nsteps
            for _ in range(nsteps):
                heading = math.atan2(gx - self.tx, gy - self.ty)
                step = c * (1 - f) * (1 + e)
                nx = self.tx + step * math.sin(heading)
                ny = self.ty + step * math.cos(heading)
                if self.plan.blocked(nx, ny):
                    break
                self.theta = heading
                self.rx += c * math.sin(self.theta + self.eps)
                self.ry += c * math.cos(self.theta + self.eps)
                self.tx, self.ty = nx, ny
                self.record(d)
            if self.dix[-1] != d:  # re-imaging from the same spot: a point that does not move
                self.record(d)
            self.slips.append(f)
            self.odos.append(e)
            self.end_drive(_in_box(self.tx, self.ty, leg.box), max(nsteps, 1))

    # -- goal legs --------------------------------------------------------------------------
    def goal_leg(self, leg: _Leg) -> None:
        """Drive toward each goal of ``leg`` (or random goals) until the leg is done."""
        gi = 0
        goal = leg.goals[0] if leg.goals else self.random_goal(leg.box)
        budget = 0.0
        stalls, seen = 0, len(self.tru)
        while not self.done(leg, gi):
            gdist = math.hypot(goal[0] - self.tx, goal[1] - self.ty)
            if gdist < (3.0 if leg.dense else 6.0) or budget > 4 * gdist + 300:
                stalls = stalls + 1 if len(self.tru) == seen else 0
                seen = len(self.tru)
                if stalls > 500:  # no reachable goal is left (a tiny or crowded site)
                    break
                gi += 1
                budget = 0.0
                if leg.goals and gi >= len(leg.goals):
                    break
                goal = leg.goals[gi] if leg.goals else self.random_goal(leg.box)
                continue
            moved = self.drive(leg, goal, gdist)
            if moved < 0:  # no step was possible: the drive is abandoned
                gi += 1
                budget = 0.0
                if leg.goals and gi >= len(leg.goals):
                    break
                goal = leg.goals[gi] if leg.goals else self.random_goal(leg.box)
                continue
            budget += moved

    def drive(self, leg: _Leg, goal: tuple[float, float], gdist: float) -> float:
        """One drive toward ``goal``: steered arcs with slip, odometry and heading errors.

        Returns the commanded distance driven, or -1 when no step was possible (the drive is
        dropped).
        """
        rng = self.rng
        d = len(self.slips)
        if leg.dense:
            length = rng.uniform(*leg.drive_m)
        else:
            length = float(np.clip(leg.drive_m[0] * math.exp(rng.normal(0, leg.drive_m[1])),
                                   8.0, 90.0))
        length = min(length, gdist + 2.0)
        c = rng.uniform(0.5, 1.0) if not leg.dense else rng.uniform(0.4, 0.8)
        slope = _slope(self.terrain, self.tx, self.ty)
        p_slip = 0.03 + 0.3 * min(max((slope - 0.08) / 0.2, 0.0), 1.0)
        f = rng.uniform(0.3, 1.0) if rng.random() < p_slip else rng.uniform(0.0, 0.03)
        e = rng.normal(0.0, 0.045)
        self.slips.append(f)
        self.odos.append(e)
        self.eps += math.radians(rng.normal(0.0, 2.0))
        gyro = math.radians(rng.normal(0.0, 0.08))
        # turn in place toward the goal when it is far off the bow
        want = math.atan2(goal[0] - self.tx, goal[1] - self.ty)
        if abs(_wrap(want - self.theta)) > math.radians(60):
            self.theta = want + rng.normal(0, 0.1)
        nsteps = max(2, round(length / c))
        moved = 0.0
        for _ in range(nsteps):
            heading = self.steer(goal, c)
            step = c * (1 - f) * (1 + e)
            nxy = self.free_step(heading, step)
            if nxy is None:
                break
            heading, nx, ny = nxy
            self.theta = heading
            self.eps += gyro * c
            self.rx += c * math.sin(self.theta + self.eps)
            self.ry += c * math.cos(self.theta + self.eps)
            self.tx, self.ty = nx, ny
            self.record(d)
            moved += c
        if self.dix[-1] != d:
            self.slips.pop()
            self.odos.pop()
            return -1.0
        self.end_drive(leg.dense and _in_box(self.tx, self.ty, leg.box), nsteps)
        return moved

    def steer(self, goal: tuple[float, float], c: float) -> float:
        """The next heading: toward the goal, pushed off keep-out discs, with a slow wander,
        turning at most ``c / 4`` radians per step (bounded curvature)."""
        gx, gy = goal[0] - self.tx, goal[1] - self.ty
        gn = math.hypot(gx, gy) or 1.0
        px, py = self.plan.push(self.tx, self.ty)
        self.wander = 0.9 * self.wander + self.rng.normal(0, 0.06)
        des = math.atan2(gx / gn + px, gy / gn + py) + self.wander
        dth = max(-c / 4.0, min(c / 4.0, _wrap(des - self.theta)))
        return self.theta + dth

    def free_step(self, heading: float, step: float) -> tuple[float, float, float] | None:
        """``(heading, x, y)`` of the step, turned by 15-degree increments off a blocked
        direction; None when every direction is blocked."""
        nx = self.tx + step * math.sin(heading)
        ny = self.ty + step * math.cos(heading)
        if not self.plan.blocked(nx, ny):
            return heading, nx, ny
        for k in range(1, 13):
            for sgn in (1, -1):
                h2 = heading + sgn * k * math.radians(15)
                nx = self.tx + step * math.sin(h2)
                ny = self.ty + step * math.cos(h2)
                if not self.plan.blocked(nx, ny):
                    return h2, nx, ny
        return None


def generate_traverse(terrain: Terrain, *, seed: int = 0, long: bool = False,
                      dense: bool = False, progress: bool = False) -> DemoTraverse:
    """The demo traverse over ``terrain`` (see the module docstring for the model).

    Default: ~1.5 km (scaled down on sites smaller than 2048 m) and ~40 Navcam locations;
    ``long``: at least 50,000 points and 800 Navcam locations (the rover winds back and forth
    between random goals); ``dense``: a campaign of 320 Navcam locations, mostly partial
    mosaics, within a 200 x 200 m box on the wall of the crater Victoria, clustered like
    Spirit's at Home Plate (module docstring).  The state lives in a :class:`_Rover`.
    """
    rng = np.random.default_rng([int(seed), 2])
    plan = _Planner(terrain)
    legs, box, vic = _route(terrain, rng, long, dense)
    rover = _Rover(terrain, rng, plan, vic, progress)
    for leg in legs:
        plan.disabled = {leg.crater} if leg.crater is not None else set()
        if leg.dense and leg.box is not None:
            rover.dense_leg(leg)
        else:
            rover.goal_leg(leg)
    rover.bar.close()
    r = rover
    return _finish(terrain, rng, np.array(r.tru), np.array(r.rep), np.array(r.ths),
                   np.array(r.epss), np.array(r.dix), np.array(r.ends),
                   np.array(r.breaks, np.int64), np.array(r.end_dense, bool),
                   np.array(r.end_dir), np.array(r.slips), np.array(r.odos), box, vic)


def _in_box(x: float, y: float, box: tuple[float, float, float, float] | None) -> bool:
    return box is not None and box[0] <= x <= box[2] and box[1] <= y <= box[3]


def _slope(terrain: Terrain, x: float, y: float) -> float:
    """Terrain slope (rise over run) at a 2 m baseline, rocks and ripples left out."""
    h = 2.0
    z = terrain.height(np.array([x + h, x - h, x, x]), np.array([y, y, y + h, y - h]),
                       rocks=False, ripples=False)
    return math.hypot((z[0] - z[1]) / (2 * h), (z[2] - z[3]) / (2 * h))


def _finish(terrain: Terrain, rng: np.random.Generator, tru: FloatArray, rep: FloatArray,
            ths: FloatArray, epss: FloatArray, dix: np.ndarray, ends: np.ndarray,
            breaks: np.ndarray,
            end_dense: np.ndarray, end_dir: FloatArray, slips: FloatArray, odos: FloatArray,
            box: tuple[float, float, float, float] | None, vic: int | None) -> DemoTraverse:
    n = tru.shape[0]
    dix = dix.copy()
    dix[0] = 0
    # -- MER numbering: sol per drive, site every few drives, drive counter per point -------
    ndrv = int(dix.max()) + 1
    gaps = rng.choice([0, 1, 2, 3, 4, 6], size=ndrv, p=[0.12, 0.6, 0.15, 0.06, 0.04, 0.03])
    gaps[0] = 0
    drive_sol = 7 + np.cumsum(gaps)
    sol = drive_sol[dix]
    # the drive counter advances 1-4 per point and restarts at 0 with each new site
    brk = np.zeros(n, bool)
    brk[breaks] = True
    site = 1 + np.cumsum(brk)
    steps = np.asarray(rng.integers(1, 5, size=n))
    steps[0] = 0
    steps[brk] = 0
    cum = np.cumsum(steps)
    site_start = np.maximum.accumulate(np.where(brk | (np.arange(n) == 0), np.arange(n), 0))
    drive = cum - cum[site_start]
    # -- Navcam pairs and mosaic azimuth ranges ---------------------------------------------
    pairs = rng.choice([0, 1, 2], size=n, p=[0.93, 0.05, 0.02]).astype(np.int64)
    m = ends.size
    full = np.where(end_dense, rng.random(m) < 0.25, rng.random(m) < 0.7)
    width = np.where(end_dense, rng.uniform(60, 200, m), rng.uniform(120, 240, m))
    centre = np.degrees(end_dir) % 360
    if vic is not None and m:
        c = terrain.craters
        to_c = np.degrees(np.arctan2(c["x"][vic] - tru[ends, 0],
                                     c["y"][vic] - tru[ends, 1])) % 360
        centre = np.where(end_dense, to_c + rng.normal(0, 30, m), centre)
    az = np.column_stack([(centre - width / 2) % 360, (centre - width / 2) % 360 + width])
    az[full] = (0.0, 360.0)
    tiers = rng.integers(1, 4, size=m)
    pairs[ends] = np.maximum(3, np.ceil(az[:, 1] - az[:, 0]) // 36 * tiers).astype(np.int64)
    # -- heights: truth and a reported z with a random-walk error ---------------------------
    true_z = terrain.height(tru[:, 0], tru[:, 1], rocks=False)
    zerr = np.cumsum(rng.normal(0, 0.01, n))
    return DemoTraverse(
        true_xy=tru, reported_xy=rep, true_heading=np.degrees(ths) % 360,
        heading=np.degrees(ths + epss) % 360, z=true_z + zerr, true_z=true_z,
        sol=sol.astype(np.int64), site=site, drive=drive, pairs=pairs,
        drive_index=dix.astype(np.int64), navcam_idx=ends.astype(np.int64), azimuth=az,
        dense=end_dense, slip=slips, odometry=odos, dense_box=box,
        info={"dense_crater": None if vic is None else "Victoria"},
    )
