"""The exceptions jaxslosh raises on purpose, under one base class.

    JaxsloshError
    ├── SceneError (also a ValueError)        bad scene, override or option: names the field
    │   └── CalibrationError                  bad calibration input: names the option
    ├── RecordError (also a ValueError)       a missing or malformed measured record
    ├── SimulationError (also a RuntimeError) a run that went bad: step, time, cause
    └── SweepError (also a RuntimeError)      some cases of a sweep went bad, the others done

``except jaxslosh.JaxsloshError`` catches every one of them; each is also the built-in
exception it used to be, so existing ``except ValueError`` code keeps working.
"""

__all__ = ["JaxsloshError"]


class JaxsloshError(Exception):
    """Base class of every exception jaxslosh raises on purpose."""
