"""humanpred: predict human arm motion with Gaussian-process dynamics and trajectory optimisation.

Implements Kratzer, Toussaint & Mainprice, "Towards Combining Motion Optimization and Data Driven
Dynamical Models for Human Motion Prediction" (IEEE-RAS Humanoids 2018).
"""

from humanpred.errors import HumanPredError

__version__ = "0.1.0"

__all__ = ["HumanPredError", "__version__"]
