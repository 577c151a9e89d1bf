"""Behaviour cloning of the scripted opener: data is collected and the fit lowers the loss."""
import jax
import numpy as np

import envs
from agents import bc


def test_behaviour_cloning_collects_and_fits():
  env = envs.make("door_push_ccw", episode={"steps": 6})
  obs, act, success = bc.collect(env, 4, jax.random.PRNGKey(0))
  assert obs.shape[1] == 53 and act.shape == (obs.shape[0], 9) and 4 <= obs.shape[0] <= 24
  assert np.all(np.abs(act) <= 1.0) and 0.0 <= success <= 1.0
  _, _, early = bc.train(obs, act, steps=100, batch=32)
  _, _, late = bc.train(obs, act, steps=1500, batch=32)
  assert late < 0.5 * early
