"""One control step as Foxglove messages: the 3D scene and each vehicle's time series.

The scene uses Foxglove's well-known schemas, so that its 3D panel draws it as it is:

=====================  ====================================================================
``/tf``                FrameTransforms: ``world`` (the mission's ENU frame, z up, as
                       Foxglove's) to each vehicle's body frame ``<name>`` (FLU), every step
``/mission``           SceneUpdate: each desired path x_d,i(gamma), gamma in [0, t_f], as a
                       line, and each vehicle's body and name, locked to its frame
``/references``        SceneUpdate: x_d,i(gamma_i) of this step, a sphere per vehicle
``/links``             SceneUpdate: the links that the schedule has up at this instant, as
                       lines between the vehicles at their ends
``/vehicles/<name>``   this vehicle's state at this step (:mod:`gcs.viewer.series`)
=====================  ====================================================================

Colours follow ``gcs plot``'s (matplotlib's ten-colour cycle), so a vehicle has one colour in
the PNG figures and in Foxglove. This module only builds messages; :mod:`gcs.viewer.recorder`
logs them.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from foxglove.messages import (
    Color,
    CubePrimitive,
    FrameTransform,
    FrameTransforms,
    LinePrimitive,
    LinePrimitiveLineType,
    Point3,
    Pose,
    Quaternion,
    SceneEntity,
    SceneUpdate,
    SpherePrimitive,
    TextPrimitive,
    Timestamp,
    Vector3,
)
from numpy.typing import NDArray

from gcs.control.paths import PathSet
from gcs.control.so3 import Array, rot_to_quat

__all__ = ["WORLD_FRAME", "Scene", "colour", "colour_hex", "stamp"]

WORLD_FRAME = "world"
"""The mission's ENU frame (x east, y north, z up), Foxglove's own convention."""
PATH_SAMPLES = 200
"""Points per desired path in ``/mission``."""
BODY_M = (0.35, 0.35, 0.08)
"""The box drawn for a vehicle's body, m (front-left-up)."""
REFERENCE_M = 0.12
"""The diameter of the sphere drawn at x_d(gamma), m."""
LINK_MASKS_KEPT = 256
"""Link masks whose ``/links`` pairs are kept for the next step that has the same."""
_CYCLE = (
    "1f77b4", "ff7f0e", "2ca02c", "d62728", "9467bd",
    "8c564b", "e377c2", "7f7f7f", "bcbd22", "17becf",
)  # fmt: skip


def stamp(ns: int) -> Timestamp:
    return Timestamp(ns // 1_000_000_000, ns % 1_000_000_000)


def colour_hex(k: int) -> str:
    """Vehicle k's colour: matplotlib's C{k % 10}, as ``gcs plot`` draws it."""
    return "#" + _CYCLE[k % len(_CYCLE)]


def colour(k: int, alpha: float = 1.0) -> Color:
    h = colour_hex(k)
    return Color(r=int(h[1:3], 16) / 255, g=int(h[3:5], 16) / 255, b=int(h[5:7], 16) / 255, a=alpha)


def _point(p: Sequence[float]) -> Point3:
    return Point3(x=p[0], y=p[1], z=p[2])


_IDENTITY = Quaternion(w=1.0)
_LINK_COLOUR = Color(r=0.3, g=0.3, b=0.3, a=0.6)


class Scene:
    """The scene messages of the vehicles ``names`` (their desired paths as ``paths``' rows).
    What does not change from step to step (colours, the path lines, the bodies) is built
    once: a step of 64 vehicles builds some 200 message objects, not 20,000."""

    def __init__(self, names: Sequence[str], paths: PathSet) -> None:
        self.names = list(names)
        n = len(self.names)
        self.colours = [colour(k) for k in range(n)]
        xd = paths.sample(np.linspace(0.0, paths.duration_s, PATH_SAMPLES)).tolist()
        self._paths = [
            LinePrimitive(
                type=LinePrimitiveLineType.LineStrip,
                thickness=2.0,
                scale_invariant=True,
                points=[_point(p) for p in xd[k]],
                color=colour(k, 0.8),
            )
            for k in range(n)
        ]
        self._bodies = [
            (
                CubePrimitive(
                    pose=Pose(position=Vector3(), orientation=_IDENTITY),
                    size=Vector3(x=BODY_M[0], y=BODY_M[1], z=BODY_M[2]),
                    color=self.colours[k],
                ),
                TextPrimitive(
                    pose=Pose(position=Vector3(z=0.3), orientation=_IDENTITY),
                    billboard=True,
                    font_size=14.0,
                    scale_invariant=True,
                    color=self.colours[k],
                    text=name,
                ),
            )
            for k, name in enumerate(self.names)
        ]
        self._sphere = Vector3(x=REFERENCE_M, y=REFERENCE_M, z=REFERENCE_M)
        self._link_pairs: dict[tuple[bytes, tuple[int, ...]], list[int]] = {}
        """The index pairs of ``/links`` by link mask."""

    def mission(self, ns: int) -> SceneUpdate:
        """``/mission``: the desired paths (in world), the bodies and names (in their frames)."""
        ts = stamp(ns)
        entities = []
        for name, line, (cube, text) in zip(self.names, self._paths, self._bodies, strict=True):
            entities.append(
                SceneEntity(timestamp=ts, frame_id=WORLD_FRAME, id=f"path/{name}", lines=[line])
            )
            entities.append(
                SceneEntity(
                    timestamp=ts,
                    frame_id=name,
                    id=f"body/{name}",
                    frame_locked=True,
                    cubes=[cube],
                    texts=[text],
                )
            )
        return SceneUpdate(entities=entities)

    def transforms(self, x: Array, R: Array, ns: int) -> FrameTransforms:
        """``/tf``: world -> each body frame, position x (ENU m), attitude R (FLU in ENU)."""
        q = rot_to_quat(R)  # (w, x, y, z)
        ts = stamp(ns)
        return FrameTransforms(
            transforms=[
                FrameTransform(
                    timestamp=ts,
                    parent_frame_id=WORLD_FRAME,
                    child_frame_id=name,
                    translation=Vector3(x=p[0], y=p[1], z=p[2]),
                    rotation=Quaternion(x=qi[1], y=qi[2], z=qi[3], w=qi[0]),
                )
                for name, p, qi in zip(self.names, x.tolist(), q.tolist(), strict=True)
            ]
        )

    def references(self, x_d: Array, ns: int) -> SceneUpdate:
        """``/references``: x_d,i(gamma_i) of one step, a sphere per vehicle in its colour."""
        spheres = [
            SpherePrimitive(
                pose=Pose(position=Vector3(x=p[0], y=p[1], z=p[2]), orientation=_IDENTITY),
                size=self._sphere,
                color=c,
            )
            for p, c in zip(x_d.tolist(), self.colours, strict=True)
        ]
        return SceneUpdate(
            entities=[
                SceneEntity(
                    timestamp=stamp(ns), frame_id=WORLD_FRAME, id="references", spheres=spheres
                )
            ]
        )

    def links(
        self, x: Array, links_up: NDArray[np.bool_], cols: Sequence[int], ns: int
    ) -> SceneUpdate:
        """``/links``: the links up now between the vehicles of this process. Row i of
        ``links_up`` is vehicle i, its columns the whole fleet; ``cols[i]`` is vehicle i's
        column. A pair is drawn once, if either end hears the other."""
        key = (links_up.tobytes(), tuple(cols))
        indices = self._link_pairs.get(key)
        if indices is None:  # the links change seldom: their pairs are found once each
            up = links_up[:, np.asarray(cols)]
            indices = np.argwhere(np.triu(up | up.T, k=1)).ravel().tolist()
            if len(self._link_pairs) >= LINK_MASKS_KEPT:
                self._link_pairs.clear()  # a range radio's links may change every step
            self._link_pairs[key] = indices
        # one point per vehicle and the pairs as indices into them: 64 points, not 4,032
        line = LinePrimitive(
            type=LinePrimitiveLineType.LineList,
            thickness=1.5,
            scale_invariant=True,
            points=[_point(p) for p in x.tolist()] if indices else [],
            indices=indices,
            color=_LINK_COLOUR,
        )
        return SceneUpdate(
            entities=[
                SceneEntity(timestamp=stamp(ns), frame_id=WORLD_FRAME, id="links", lines=[line])
            ]
        )
