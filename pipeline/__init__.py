"""Drop impact on elastic strips, end to end.

Stages (one subpackage each; data flows io -> track -> fit -> bridge -> report,
and bridge -> sim):

* :mod:`pipeline.io`      readers for high-speed recordings and their metadata
* :mod:`pipeline.track`   drop, contact lines and strip centreline from video
* :mod:`pipeline.fit`     the spreading law with per-radius Delta0
* :mod:`pipeline.sim`     dynamic planar elastica coupled to a quasi-static drop
* :mod:`pipeline.synth`   synthetic recordings with ground truth
* :mod:`pipeline.bridge`  experiment -> scene, comparison, batch runs
* :mod:`pipeline.report`  figures and the HTML report
* :mod:`pipeline.bench`   benchmarks writing to ``reports/bench/``
"""

__version__ = "0.1.0"
