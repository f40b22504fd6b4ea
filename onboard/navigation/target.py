"""A desired view the servo drives to (paper III-B): a map vertex, or the goal image itself."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.vision.localize import Query
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import VertexPose


@dataclass(frozen=True)
class Target:
    """A desired view the servo drives to: a map vertex or the goal image itself."""

    label: str
    vertex: int | None
    descriptors: NDArray[np.uint8]
    canonical: NDArray[np.float64]
    angular_size: NDArray[np.float64]  # rad, in the camera that took the view (the scale vote)
    focal: float
    height_m: float  # of the camera that took the view (the metric baseline: ServoObservation.metric)
    final: bool  # the goal: run stage 4 and stop there
    #: where the mapping robot's odometry put the vertex (for the goal image: its vertex's, if the
    #: map has it; None when unknown or the goal was inserted)
    pose: VertexPose | None = None

    @classmethod
    def of_vertex(cls, mapper: Mapper, vertex: int, final: bool = False) -> Target:
        vf = mapper.features_of(vertex)
        return cls(f"vertex {vertex}", vertex, vf.descriptors, vf.canonical, vf.angular_size, vf.camera.fx,
                   vf.camera.height_m, final, mapper.vertex(vertex).pose)

    @classmethod
    def of_view(cls, label: str, query: Query, vertex: int | None, final: bool = True,
                pose: VertexPose | None = None) -> Target:
        f = query.features
        return cls(label, vertex, f.descriptors, query.canonical, query.camera.angular_size(f.xy, f.scale),
                   query.camera.fx, query.camera.height_m, final, pose)
