"""MuJoCo digital twin of the six-wheel lunar rover.

``Twin(params, settings)`` implements the plant contract of ``docs/architecture.md``:
``reset``, ``step``, ``sensors`` (a :class:`rovertrac.measurement.Measurement`), ``truth``
(a :class:`sil.plants.truth.Truth`), ``t``, ``dt``, ``model``, ``data``, ``visual_poses``.
Friction acts in the wheel frame through an override step between ``mj_step1`` and
``mj_step2`` (:mod:`sil.twin.override`).
"""

from sil.twin.build import export_xml
from sil.twin.settings import FrictionPatch, SensorNoise, TwinTerrain, TwinSettings
from sil.twin.twin import Twin

__all__ = ["Twin", "TwinSettings", "TwinTerrain", "FrictionPatch", "SensorNoise", "export_xml"]
