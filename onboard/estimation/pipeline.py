"""One agent's estimation pipeline: frames + gyro in, ζᵢ and robot state out.

:class:`AgentEstimator` wires :class:`MarkerDetector` (4.2), the
:class:`RelativePoseEKF` (4.4–4.16) and the reconstruction (4.17–4.25) the
way the agent loop uses them.  Pure: no devices, no clock — the agent calls

* :meth:`on_gyro` at the control rate with the autopilot's body rate,
* :meth:`on_frame` whenever the camera delivers a frame (capture stamp),
* :meth:`agent_state` to get ζᵢ (4.36) and the own part of the state.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
from numpy.typing import ArrayLike, NDArray

from onboard.estimation.aruco import MarkerDetection, MarkerDetector
from onboard.estimation.camera import Frame
from onboard.estimation.config import EstimationConfig
from onboard.estimation.ekf import EkfOutput, RelativePoseEKF
from onboard.estimation.reconstruct import AgentState, reconstruct_agent
from onboard.model.geometry import joint_positions
from onboard.model.params import RobotParams

Array = NDArray[np.float64]

__all__ = ["AgentEstimator"]


class AgentEstimator:
    """Detector + EKF + reconstruction of agent ``agent`` (0-based leg index)."""

    def __init__(self, params: RobotParams, agent: int, cfg: EstimationConfig | None = None) -> None:
        if not 0 <= agent < params.n:
            raise ValueError(f"agent = {agent}: must be in 0..{params.n - 1}")
        self.params = params
        self.agent = agent
        self.cfg = cfg or EstimationConfig()
        self.detector = MarkerDetector(self.cfg.camera, self.cfg.marker)
        self._anchors = joint_positions(params)
        self.ekf = RelativePoseEKF(self.cfg.ekf, self._anchors[agent], params.l)
        self.results: Counter[str] = Counter()
        self.last_detection: MarkerDetection | None = None

    def on_gyro(self, t_s: float, gyro_rad_s: ArrayLike) -> bool:
        """EKF prediction with the body rate ``ᵇⁱωᵢ`` [rad/s] (4.10–4.13)."""
        return self.ekf.predict(t_s, gyro_rad_s)

    def prediction(self, stamp_s: float) -> Array | None:
        """The EKF's ``ᵖT_bᵢ`` to guide the detection of a frame captured at ``stamp_s``, or ``None``.

        The filter's state as predicted (4.15) up to the last gyro sample; a
        frame is at most the camera latency older (tens of ms: a few pixels
        and under a degree at hover rates, well inside the crop margin and the
        IPPE solutions' separation).  ``None`` before initialisation and when
        the filter is stale at ``stamp_s`` (its prediction is then no guide:
        the detector searches the whole frame and takes the IPPE solution of
        smaller reprojection error).
        """
        out = self.ekf.output(stamp_s)
        return out.T if out.initialized and not out.stale else None

    def on_frame(self, frame: Frame) -> str:
        """Detect, chain (4.2) and correct the EKF; returns what happened (counted in ``results``).

        The EKF's prediction is passed to the detector: it is searched for
        around the predicted marker position first and the planar IPPE
        ambiguity is resolved by rotation distance to the prediction
        (:func:`onboard.estimation.ippe.choose_ippe`).
        """
        return self.correct(self.detector.detect(frame, self.prior_for(frame)))

    def prior_for(self, frame: Frame) -> Array | None:
        """The detector's prior for ``frame``: :meth:`prediction` at its capture stamp (None without one)."""
        stamp = frame.stamp_s if isinstance(frame, Frame) and isinstance(frame.stamp_s, (int, float)) else None
        return self.prediction(stamp) if stamp is not None and np.isfinite(stamp) else None

    def correct(self, det: MarkerDetection | None) -> str:
        """Correct the EKF with a detection at its capture stamp (4.16); what happened (counted)."""
        if det is None:
            self.results["no_detection"] += 1
            return "no_detection"
        self.last_detection = det
        res = self.ekf.correct(det.stamp_s, det.z)
        self.results[res] += 1
        return res

    def output(self, t_s: float | None = None) -> EkfOutput:
        return self.ekf.output(t_s)

    def agent_state(
        self, t_s: float, roll_rad: float, pitch_rad: float, v_body_mps: ArrayLike, thrust_n: float = 0.0
    ) -> AgentState | None:
        """θᵢ, platform roll/pitch, ᶠᵖT_bᵢ, ᶠᵖvᵢ and ζᵢ (4.17–4.23, 4.36); ``None`` before the EKF is initialised."""
        out = self.ekf.output(t_s)
        if not out.initialized:
            return None
        return reconstruct_agent(
            self.params, self.agent, out.T, roll_rad, pitch_rad, v_body_mps, t_s, thrust_n, not out.stale, self._anchors
        )
