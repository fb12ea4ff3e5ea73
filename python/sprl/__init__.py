"""sprl: singular-perturbation reinforcement learning of fixed-endpoint
optimal control for linear time-varying systems."""
from .errors import *  # noqa: F401,F403  (temporary during bring-up)
