"""Example irl_bench plugin: maximum-likelihood IRL with one shared rationality beta."""

from __future__ import annotations

from irl_bench_mlirl.estimator import (
    MLIRLConfig,
    SharedBetaMLIRL,
    action_counts,
    fit_weights,
    log_likelihood,
)

__all__ = ["MLIRLConfig", "SharedBetaMLIRL", "action_counts", "fit_weights", "log_likelihood"]
