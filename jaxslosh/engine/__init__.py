"""The one engine that advances a batch of C >= 1 cases of one compiled program: the per-case
inputs (:mod:`~jaxslosh.engine.inputs`), the device loops, forward and differentiated
(:mod:`~jaxslosh.engine.program`), the host chunk loop that owns neighbour-list growth,
health stops, failed cases, checkpoints and the writer (:mod:`~jaxslosh.engine.host`), the
health rules (:mod:`~jaxslosh.engine.health`) and checkpoints
(:mod:`~jaxslosh.engine.checkpoint`). A run is the engine with C = 1, a sweep with C cases, a
calibration its gradient mode (:mod:`jaxslosh.studies`)."""
