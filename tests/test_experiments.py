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
