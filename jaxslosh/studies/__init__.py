"""What users do with the engine: single runs (:mod:`~jaxslosh.studies.run`), sweeps
(:mod:`~jaxslosh.studies.sweep`), gradient calibration (:mod:`~jaxslosh.studies.calibration`)
and the speed-accuracy chart (:mod:`~jaxslosh.studies.chart`)."""
