"""Baselines of the paper: kernel logistic regression for task classification, GP regression for fcon."""

from taskgrasp_skill.baselines.gp_regression import GPRegression
from taskgrasp_skill.baselines.klr import KLRCV, KernelLogisticRegression

__all__ = ["GPRegression", "KLRCV", "KernelLogisticRegression"]
