"""Names of evaluated policies, shared by the evaluation (which writes them) and the paper's tables and curves (which
read them back); below both, so neither imports the other."""

from __future__ import annotations


def run_label(controller: str, snake: str, seed, policy: str = "trained") -> str:
    """The name of one evaluated policy in evaluate.py's outputs (metrics.json, episodes_<label>.csv) and in
    success-against-frames CSVs: e.g. dts_3x3_seed0, dts_3x3_seed0_sampled."""
    return f"{controller}_{snake}_seed{seed}" + ("_sampled" if policy == "sampled" else "")
