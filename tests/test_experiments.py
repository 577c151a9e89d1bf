"""Every shipped experiment file parses and validates, so none is found broken only when a
user launches it."""
import pytest

from mjxdoor import experiment as exp
from mjxdoor.seg import config as seg_config

FILES = sorted(exp.EXPERIMENTS_DIR.glob("*.toml"))


def test_the_shipped_experiments_are_there():
  names = {f.stem for f in FILES}
  assert {"paper_push_ccw", "door_any_real", "seg_handles"} <= names


@pytest.mark.parametrize("path", FILES, ids=lambda p: p.stem)
def test_experiment_file_loads(path):
  if path.stem.startswith("seg_"):
    cfg = seg_config.load(str(path), [])
    assert cfg.train.steps > 0
  else:
    cfg = exp.load(str(path))
    assert cfg.name == path.stem  # the run directory is named after it
    assert cfg.train.total_env_steps > 0


def test_a_warp_run_with_more_worlds_than_its_contact_pool_is_refused_when_it_loads():
  """Warp's contact pool is allocated once for ``env.physics.worlds``: a training batch larger
  than that would overflow it, so the experiment says so before anything is built."""
  with pytest.raises(ValueError, match=r"num_envs 4096 .*\(env.physics.worlds 1024\)"):
    exp.load("scale_push_ccw", ['env.physics.impl="warp"', "env.physics.worlds=1024"])
  # ... and the grid evaluator's batch (12 cells x 4 episodes) beside a small training batch
  with pytest.raises(ValueError, match=r"grid's 48 evaluation episodes.*>= 48"):
    exp.load("scale_push_ccw", ['env.physics.impl="warp"', "env.physics.worlds=16",
                                "train.num_envs=16"])
  cfg = exp.load("scale_push_ccw", ['env.physics.impl="warp"', "env.physics.worlds=4096"])
  assert cfg.env_overrides["physics"]["impl"] == "warp"
