"""Tank motion: harmonic tables, irregular sea states and measured records, and the body force
they induce in the tank frame.

- :mod:`jaxslosh.motion.frame`: :class:`Motion`, the body force (eqs. 12-15 with heave),
  :func:`make_motion` from a scene, the bound of the frame acceleration for dt;
- :mod:`jaxslosh.motion.harmonic`: sine / start-from-rest motions and the start-up ramp;
- :mod:`jaxslosh.motion.spectrum`: random-phase sums over a JONSWAP spectrum;
- :mod:`jaxslosh.motion.tabulated`: the twice-differentiable interpolant of a record;
- :mod:`jaxslosh.motion.readers`: table, DualSPHysics and OpenFOAM motion files.
"""

from jaxslosh.motion.frame import (
    Motion,
    body_force,
    derivatives,
    has_record,
    load_motion_record,
    make_motion,
    max_frame_acceleration,
    max_wall_stroke,
    record_span,
    with_record,
)
from jaxslosh.motion.harmonic import Harmonic, harmonic, ramp_factor
from jaxslosh.motion.readers import (
    MotionRecord,
    MotionRecordError,
    read_dualsphysics,
    read_openfoam,
    read_table,
)
from jaxslosh.motion.spectrum import Irregular, irregular, spectral_density
from jaxslosh.motion.tabulated import Tabulated, tabulated

__all__ = ["Motion", "body_force", "derivatives", "load_motion_record", "make_motion",
           "max_frame_acceleration", "max_wall_stroke", "record_span", "has_record",
           "with_record", "Harmonic",
           "harmonic", "ramp_factor",
           "MotionRecord", "MotionRecordError", "read_dualsphysics", "read_openfoam",
           "read_table", "Irregular", "irregular", "spectral_density", "Tabulated",
           "tabulated"]
