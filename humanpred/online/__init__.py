"""Online prediction from a live stream of frames, and inference of which goal the person reaches for.

:class:`OnlinePredictor` (:mod:`.predictor`) takes frames one at a time and returns predictions
(:class:`Prediction`, :mod:`.prediction`; eq. (5) re-planned at each, :mod:`.replan`), goal inference in a worker
(:mod:`.worker`);
:mod:`.goals` holds the goal posterior (Dragan & Srinivasa over eq. 5) and its baselines; :mod:`.endpoint`
the learned endpoint model (where the wrist will stop), the other goal likelihood; :mod:`.buffer`
the resampling ring buffer; :mod:`.reach_frame` the reach frame and the warm-started IK; :mod:`.frame_state`
and :mod:`.plausibility` a frame's state and the dropout rules; :mod:`.protocol` the JSON-lines messages,
:mod:`.server` their loopback server, :mod:`.session` the sessions of a stream and where predictions go,
:mod:`.lsl` Lab Streaming Layer input and output.
"""

from __future__ import annotations

from humanpred.online.buffer import ResampledBuffer
from humanpred.online.endpoint import EndpointModel
from humanpred.online.goals import GoalCosts, calibrate_tau, nearest_goal, posterior, velocity_ray_goal
from humanpred.online.predictor import OnlinePredictor, Prediction

__all__ = ["EndpointModel", "GoalCosts", "OnlinePredictor", "Prediction", "ResampledBuffer", "calibrate_tau",
           "nearest_goal", "posterior", "velocity_ray_goal"]
