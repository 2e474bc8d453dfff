"""The modal tier: linear modal theory of sloshing with its second-order mode-2 correction
(PHYSICS_NOTES s.2), integrated with diffrax, and ``model = "auto"``'s choice between it and
SPH (:func:`choose_model`). See :mod:`jaxslosh.modal.solve` for the equations."""

from jaxslosh.modal.solve import *  # noqa: F403
from jaxslosh.modal.solve import __all__  # noqa: F401
