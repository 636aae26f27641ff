"""Soft discretisers of continuous features (paper Section V): SOM + GMM, 1-D bins + GMM, sparse GP-LVM; and 1-D
states cut where a label changes (beyond the paper, for the robot networks' contact-centre height)."""

from taskgrasp_skill.discretize.base import SoftDiscretizer
from taskgrasp_skill.discretize.bins import BinsDiscretizer
from taskgrasp_skill.discretize.label_bins import LabelBinsDiscretizer
from taskgrasp_skill.discretize.latent import LatentDiscretizer
from taskgrasp_skill.discretize.som import SOMDiscretizer

__all__ = ["BinsDiscretizer", "LabelBinsDiscretizer", "LatentDiscretizer", "SOMDiscretizer", "SoftDiscretizer"]
