"""Datasets: the VGG multiview format loader, the bundled Oxford Corridor sequence, 3D plane labels.

The Corridor ("Basement", prefix ``bt``) data are from the Visual Geometry Group, University of
Oxford ("VGG Multiview Data"); see ``data/corridor/SOURCE.md`` for the provenance, the checks made
and the licence note.
"""

from __future__ import annotations

from pathlib import Path

from .planes3d import plane_labels_from_points3d
from .vgg import Sequence, load_vgg

__all__ = ["corridor", "load_vgg", "Sequence", "plane_labels_from_points3d"]

#: Suggested ``threshold`` (world units of the Corridor reconstruction) for
#: ``plane_labels_from_points3d(seq.points3d, threshold=...)`` on the Corridor. Its points span about
#: 30 x 23 x 80 units, the two corridor walls are about 7 units apart. At 0.3 the three largest planes
#: are the left wall, the floor and the right wall (about 148, 126 and 92 points over seeds); the floor
#: stops growing there (101 points at 0.2, 126 at 0.3, 130 at 0.4) while larger values only make the
#: walls swallow the pipes and pillars next to them, and the labels vary least between seeds.
CORRIDOR_PLANE_THRESHOLD = 0.3

_CORRIDOR = Path(__file__).resolve().parent / "data" / "corridor"


def corridor() -> Sequence:
    """The bundled Oxford Corridor sequence (VGG, prefix "bt").

    11 views of 512 x 512 pixels, 737 tracks (3D points) linking [734, 735, 725, 652, 650, 636, 644,
    642, 647, 710, 678] corners per view, cameras P for every view and the 3D points; reprojection RMS
    of the points through P against the linked corners is about 0.55 px. Images are the PNG copies in
    ``images/``. A fresh :class:`Sequence` is read on every call.
    """
    return load_vgg(_CORRIDOR)
