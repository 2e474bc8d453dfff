"""Files and figures: ``results.h5`` writers and readers (:mod:`~jaxslosh.output.results`),
ParaView XDMF (:mod:`~jaxslosh.output.xdmf`), plots (:mod:`~jaxslosh.output.plot`),
animations (:mod:`~jaxslosh.output.animate`) and measured records
(:mod:`~jaxslosh.output.records`)."""
