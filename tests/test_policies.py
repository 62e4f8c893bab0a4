"""The policy seam: the oracle sees the simulated mesh through the rig and acts in pixels."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from app.engine import TrialEngine
from app.policies import PolicyContext, available_policies, make_policy
from perception import MwordConfig
from perception.errors import ConfigError
from robot.geometry import pixels_to_plane
from robot.protocols import Push
from robot.recorded import open_recorded_rig
from robot.sim.rig import open_sim_rig

ROOT = Path(__file__).resolve().parents[1]


def test_the_oracle_refuses_a_rig_without_a_simulated_world(tmp_path):
    cv2.imwrite(str(tmp_path / "0.png"), np.full((240, 320, 3), 120, np.uint8))
    with open_recorded_rig(str(tmp_path)) as rig, pytest.raises(ConfigError, match="simulated world only"):
        make_policy("oracle", PolicyContext(MwordConfig(), 0, rig))
    assert {"mword", "random", "oracle"} <= set(available_policies())


def test_the_oracles_pixels_map_back_onto_the_push_it_planned(tmp_path):
    with open_sim_rig() as rig:
        engine = TrialEngine(rig, sessions_root=tmp_path)
        engine.start_trial("oracle", "easy", 0)
        oracle = make_policy("oracle", PolicyContext(engine.config.mword, 0, rig))
        action = oracle.decide(engine.last)
        frame = engine.last.frame
        assert action.source == "oracle" and action.frame_index == frame.index
        start, end = pixels_to_plane(
            frame.intrinsics, frame.base_T_cam, np.array([action.start, action.end]), rig.table.cloth_top_z
        )
        push = engine.execute(action).action.metres
        assert push.distance == pytest.approx(push.requested_distance)  # only whole pushes are planned
        assert np.allclose(push.point[:2], start[:2], atol=1e-6)
        assert np.linalg.norm(end[:2] - start[:2]) == pytest.approx(push.distance, abs=1e-6)
        engine.close()


def test_the_oracle_only_plans_pushes_the_engine_accepts_from_the_camera_frame(tmp_path):
    """The mesh reaches where the camera does not: a push from a point the robot reaches but the
    camera cannot see (y = 0.40 m; the view ends at ±0.35 m) is one the engine refuses, so the
    oracle must not plan it."""
    with open_sim_rig() as rig:
        engine = TrialEngine(rig, sessions_root=tmp_path)
        engine.start_trial("oracle", "easy", 0)
        oracle = make_policy("oracle", PolicyContext(engine.config.mword, 0, rig))
        frame = engine.last.frame
        in_view = oracle._fit(np.array([0.5, 0.30]), np.array([0.5, 0.34]), frame)
        assert in_view == pytest.approx([0.5, 0.34])
        assert oracle._fit(np.array([0.5, 0.40]), np.array([0.5, 0.44]), frame) is None
        rig.robot.check_push(Push.of((0.5, 0.40, rig.table.finger_center_z), (0.0, 1.0), 0.04))  # reachable
        engine.close()
