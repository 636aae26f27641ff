"""Soft discretisers of continuous features (paper Section V): SOM + GMM, 1-D bins + GMM, sparse GP-LVM."""

from taskgrasp_skill.discretize.base import SoftDiscretizer
from taskgrasp_skill.discretize.bins import BinsDiscretizer
from taskgrasp_skill.discretize.latent import LatentDiscretizer
from taskgrasp_skill.discretize.som import SOMDiscretizer

__all__ = ["BinsDiscretizer", "LatentDiscretizer", "SOMDiscretizer", "SoftDiscretizer"]
