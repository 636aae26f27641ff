"""Discrete Bayesian networks of the paper (Section IV-B): learning, exact inference, TaskNetwork."""

from taskgrasp_skill.bn.infer import (
    BatchPosterior,
    Inference,
    likelihood_from_log_density,
    likelihood_from_memberships,
    posterior,
)
from taskgrasp_skill.bn.learn import chow_liu_arcs, fit_parameters, learn_bn, mutual_information
from taskgrasp_skill.bn.network import TaskNetwork, Variable, default_discretizer

__all__ = [
    "BatchPosterior",
    "Inference",
    "TaskNetwork",
    "Variable",
    "chow_liu_arcs",
    "default_discretizer",
    "fit_parameters",
    "learn_bn",
    "likelihood_from_log_density",
    "likelihood_from_memberships",
    "mutual_information",
    "posterior",
]
