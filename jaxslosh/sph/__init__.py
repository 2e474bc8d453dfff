"""Weakly-compressible SPH (Cui & Liu 2008): kernels (eqs. 10-11), rates (eqs. 7-9, 16),
wall particles and sensors (eq. 17), initial particles, neighbour lists, the time step, the
kick-drift-kick system step (eqs. 18-19), probes, the energy budget, and physical
dissipation (laminar viscosity, boundary-layer damping).

One module per concept: :mod:`~jaxslosh.sph.kernels`, :mod:`~jaxslosh.sph.forces`,
:mod:`~jaxslosh.sph.boundaries`, :mod:`~jaxslosh.sph.particles` (with
:mod:`~jaxslosh.sph.potential` for the impulsive start), :mod:`~jaxslosh.sph.neighbors`,
:mod:`~jaxslosh.sph.viscosity`, :mod:`~jaxslosh.sph.timestep`,
:mod:`~jaxslosh.sph.integrate`, :mod:`~jaxslosh.sph.probes`, :mod:`~jaxslosh.sph.energy`.
How a system is driven (loops, batches, gradients) lives in :mod:`jaxslosh.engine`, not
here."""
