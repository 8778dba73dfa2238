"""Writing a simulation's outputs (contracts.md, ``pipeline simulate``)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pandas as pd

from pipeline.outputs import atomic_output_dir, write_json
from pipeline.sim.simulate import SimResult


def write_outputs(res: SimResult, outdir: str | os.PathLike) -> dict:
    """Write ``summary.json``, ``final_centerline.csv``, ``trajectory.npz`` and ``trajectory.csv``.

    The folder is written atomically (complete or not at all).

    * ``final_centerline.csv``: ``s, x, z`` at the nodes at the end of the run.
    * ``trajectory.npz``: ``t`` (n_out,), ``x`` (n_out, N+1, 2), ``v`` (n_out, N+1, 2),
      ``s`` (N+1,), ``contact`` (n_out, 2, 2) = x(S1), x(S2), ``energy`` (n_out,).
    * ``trajectory.csv``: one row per output time and node: ``t, node, s, x, z``;
      plus ``contact.csv``: ``t, x1, z1, x2, z2`` (contact points; empty without drop).

    Returns
    -------
    dict
        Name -> path of the written files.
    """
    outdir = Path(outdir)
    with atomic_output_dir(outdir) as d:
        write_json(d / "summary.json", res.summary())
        xf = res.x[-1]
        pd.DataFrame({"s": res.s, "x": xf[:, 0], "z": xf[:, 1]}).to_csv(d / "final_centerline.csv", index=False,
                                                                      float_format="%.10g")
        np.savez_compressed(d / "trajectory.npz", t=res.t, x=res.x, v=res.v, s=res.s, contact=res.contact,
                            energy=res.energy)
        nt, nn = res.x.shape[:2]
        pd.DataFrame({"t": np.repeat(res.t, nn), "node": np.tile(np.arange(nn), nt),
                      "s": np.tile(res.s, nt), "x": res.x[:, :, 0].ravel(), "z": res.x[:, :, 1].ravel()}
                     ).to_csv(d / "trajectory.csv", index=False, float_format="%.8g")
        c = res.contact
        pd.DataFrame({"t": res.t, "x1": c[:, 0, 0], "z1": c[:, 0, 1], "x2": c[:, 1, 0], "z2": c[:, 1, 1]}
                     ).to_csv(d / "contact.csv", index=False, float_format="%.8g")
    names = ("summary.json", "final_centerline.csv", "trajectory.npz", "trajectory.csv", "contact.csv")
    return {n: outdir / n for n in names}
