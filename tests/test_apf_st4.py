"""APF ST4 alone, from the RL environment's start (``mjxdoor.sim.apf_run.run_st4_apf``)."""
import numpy as np

from mjxdoor import robot_spec as rs
from mjxdoor.sim.apf_run import run_st4_apf


def test_apf_opens_a_wide_push_door_from_the_rl_start():
  r = run_st4_apf(1.25, 0.0, "push_ccw")
  assert r.success and not r.collided
  assert rs.clear_width(1.25, r.final_angle) >= rs.ROBOT_WIDTH
  assert 0 < r.time_to_open_s <= r.steps * 0.2
  assert r.peak_force >= r.mean_force > 0 and np.isfinite(r.mean_joint_acc)


def test_apf_opens_a_pull_door_by_backing_off():
  r = run_st4_apf(1.25, 0.0, "pull_cw")
  assert r.success and not r.collided
