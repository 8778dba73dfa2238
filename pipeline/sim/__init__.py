"""Dynamic planar elastica coupled to a quasi-static drop (see docs/sim.md).

Public API::

    from pipeline.sim import Scene, Strip, Drop, Forces, Run, simulate, SimResult, write_outputs
    from pipeline.sim.drop import drop_geometry, drop_shape, capillary_energy, capillary_gradient, solve_phi
    from pipeline.sim.rod import bending_energy, bending_gradient, add_bending_hessian
"""

from pipeline.sim.scene import Drop, Forces, Run, Scene, Strip
from pipeline.sim.simulate import ENCAPSULATION_THRESHOLD, SimResult, classify, encapsulation, simulate
from pipeline.sim.outputs import write_outputs

__all__ = ["Scene", "Strip", "Drop", "Forces", "Run", "simulate", "SimResult", "write_outputs",
           "encapsulation", "classify", "ENCAPSULATION_THRESHOLD"]
