"""The one override path (``mjxdoor.overrides``): every bad key or value refused by name, and
the same change giving the same config whichever way it comes (env, APF, an experiment's
``--set``). Fast: builds configs only, no MJX program."""
from __future__ import annotations

import sys
from dataclasses import dataclass, field

import numpy as np
import pytest

import envs.registry
from mjxdoor import experiment, overrides
from mjxdoor.onboard.apf.config import APFConfig


@dataclass(frozen=True)
class Inner:
  flag: bool = False
  count: int = 1
  gain: float = 0.5
  pair: tuple[float, float] = (0.0, 1.0)
  names: tuple[str, ...] = ()
  limit: float | None = 2.0


@dataclass(frozen=True)
class Outer:
  rate: float = 1.0
  inner: Inner = field(default_factory=Inner)


@pytest.mark.parametrize("changes, match", [
    ({"colour": 1}, r"unknown key\(s\) \['colour'\]: Outer has rate, inner; .*GROUP one of inner"),
    ({"inner.colour": 1}, r"\['inner.colour'\]: inner has flag, count, gain, pair, names, limit"),
    ({"outer.flag": True}, "Outer has no group 'outer'"),
    ({"rate.x": 1.0}, "'rate' has no sub-keys"),
    ({"inner.flag": "yes"}, "inner.flag must be True or False"),
    ({"inner.flag": 1}, "inner.flag must be True or False"),
    ({"inner.gain": True}, "inner.gain must be a number"),
    ({"inner.count": True}, "inner.count must be a number"),
    ({"inner.count": 2.0}, "inner.count must be an integer"),
    ({"inner.gain": "fast"}, "inner.gain must be a number"),
    ({"inner.pair": 0.5}, "inner.pair must be a list"),
    ({"inner.pair": [0.5]}, "inner.pair must be a list of 2"),
    ({"inner.pair": [0.5, "x"]}, r"inner.pair\[1\] must be a number"),
    ({"inner.names": ["a", 2]}, r"inner.names\[1\] must be a string"),
    ({"inner": 5}, "inner is a group: give it a whole Inner"),
    ({"inner": {"count": 1.5}}, "inner.count must be an integer"),
])
def test_bad_changes_are_refused_by_name(changes, match):
  with pytest.raises(ValueError, match=match):
    overrides.apply(Outer(), changes)


def test_good_changes_are_converted_and_the_rest_kept():
  cfg = overrides.apply(Outer(), {"rate": 2, "inner.pair": [0.2, 1], "inner.names": ["a", "b"],
                                  "inner.limit": None, "inner.flag": np.bool_(True),
                                  "inner.count": np.int64(3)})
  assert cfg == Outer(rate=2.0, inner=Inner(flag=True, count=3, pair=(0.2, 1.0),
                                            names=("a", "b"), limit=None))
  assert type(cfg.rate) is float and type(cfg.inner.flag) is bool and type(cfg.inner.count) is int
  assert overrides.apply(Outer(), {"inner": {"gain": 0.1}}) == overrides.apply(
      Outer(), {"inner.gain": 0.1}) == Outer(inner=Inner(gain=0.1))
  assert overrides.apply(Outer(), {"inner": Inner(count=4)}).inner.count == 4
  assert overrides.apply(Outer(), {}) == Outer()


def test_a_table_builds_its_dataclass_with_bad_keys_and_values_named():
  assert overrides.build(Inner, {"pair": [1, 2], "limit": None}, "inner") == Inner(
      pair=(1.0, 2.0), limit=None)
  assert overrides.build(Outer, {"inner": {"count": 2}}, "outer") == Outer(inner=Inner(count=2))
  with pytest.raises(ValueError, match=r"unknown key\(s\) \['cuont'\]: \[inner\] has flag"):
    overrides.build(Inner, {"cuont": 2}, "inner")
  with pytest.raises(ValueError, match="inner.count must be an integer"):
    overrides.build(Inner, {"count": 2.5}, "inner")
  with pytest.raises(ValueError, match=r"\['bogus'\]: \[outer.inner\] has"):
    overrides.build(Outer, {"inner": {"bogus": 1}}, "outer")


def test_set_values_parse_as_toml_and_land_in_their_tables():
  assert overrides.parse_set("train.num_envs=64") == ("train.num_envs", 64)
  assert overrides.parse_set("env.doors.width_range = [0.8, 1.2]") == ("env.doors.width_range",
                                                                        [0.8, 1.2])
  assert overrides.parse_set("train.init_from=runs/x") == ("train.init_from", "runs/x")
  with pytest.raises(ValueError, match="key=value"):
    overrides.parse_set("train.num_envs")
  tables = {"env": {"reward": {"passing": 1.0}}}
  out = overrides.with_sets(tables, ["env.reward.opening=3", "sac.tau=0.01"], ["env", "sac"])
  assert out == {"env": {"reward": {"passing": 1.0, "opening": 3}}, "sac": {"tau": 0.01}}
  assert tables == {"env": {"reward": {"passing": 1.0}}}  # the caller's tables untouched
  with pytest.raises(ValueError, match="must start with one of"):
    overrides.with_sets({}, ["model.width=3"], ["env"])
  with pytest.raises(ValueError, match=r"unknown section\(s\) \['model'\]"):
    overrides.with_sets({"model": {}}, [], ["env"])


def test_one_change_gives_one_config_through_every_kind():
  env = envs.registry.config("door_push_ccw", **{"reward.opening": 3})
  assert env == envs.registry.config("door_push_ccw", reward={"opening": 3.0})
  assert env.reward.opening == 3.0 and type(env.reward.opening) is float
  via_set = experiment.load("paper_push_ccw", ["env.reward.opening=3"])
  assert envs.registry.config(via_set.env, **via_set.env_overrides).reward.opening == 3.0
  apf = APFConfig().with_changes({"guard.rl_guard_force": 30})
  assert apf == APFConfig().with_changes({"guard": {"rl_guard_force": 30.0}})
  assert apf == overrides.apply(APFConfig(), {"guard.rl_guard_force": 30.0})
  assert type(apf.guard.rl_guard_force) is float


@pytest.mark.parametrize("make, match", [
    (lambda: envs.registry.config("door_push_ccw", **{"reward.opening": True}),
     "reward.opening must be a number"),
    (lambda: APFConfig().with_changes({"guard.rl_guard_force": True}),
     "guard.rl_guard_force must be a number"),
    (lambda: experiment.load("paper_push_ccw", ["env.reward.opening=true"]),
     "reward.opening must be a number"),
    (lambda: experiment.load("paper_push_ccw", ["sac.tau=true"]), "sac.tau must be a number"),
    (lambda: envs.registry.config("door_push_ccw", **{"reward.openin": 1.0}),
     r"\['reward.openin'\]: reward has opening, passing"),
    (lambda: APFConfig().with_changes({"guard.rl_guard_forc": 1.0}),
     r"\['guard.rl_guard_forc'\]: guard has rl_guard_force"),
    (lambda: experiment.load("paper_push_ccw", ["env.reward.openin=1"]),
     r"\['reward.openin'\]: reward has opening"),
    (lambda: experiment.load("paper_push_ccw", ["train.num_envz=4"]),
     r"\['num_envz'\]: \[train\] has"),
])
def test_one_bad_change_is_refused_alike_through_every_kind(make, match):
  with pytest.raises(ValueError, match=match):
    make()


def test_the_module_needs_no_jax():
  """``mjxdoor.onboard`` imports it on the robot, which has numpy alone."""
  assert {"jax", "mujoco", "flax", "brax"}.isdisjoint(
      m.partition(".")[0] for m in _imports_of("mjxdoor.overrides"))


def _imports_of(module: str) -> set[str]:
  import subprocess
  code = (f"import sys; before = set(sys.modules); import {module}; "
          "print(' '.join(sorted(set(sys.modules) - before)))")
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
  return set(out.stdout.split())
