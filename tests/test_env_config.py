"""The environment config's groups and the reading of the flat names they replaced
(``envs.config.LEGACY_KEYS``). Configs only: nothing here builds a model or compiles."""
import dataclasses

import pytest

import envs
from envs.config import (LEGACY_KEYS, ActionConfig, DoorDrawConfig, DoorEnvConfig,
                         EpisodeConfig, ObservationConfig, nest_legacy_keys)
from mjxdoor import experiment, overrides

GROUPS = {"doors": DoorDrawConfig, "observation": ObservationConfig, "action": ActionConfig,
          "episode": EpisodeConfig}

# One changed value for every knob that moved, under its old flat name: all valid together.
FLAT = {
    "width_range": [0.8, 1.2], "yaw_range": [-0.2, 0.1], "initial_angle_range": [0.05, 0.1],
    "door_dynamics": "fixed", "opening_weights": [1.0, 1.0, 2.0, 2.0],
    "start_postures": "artifacts/handover_postures.npz", "start_postures_share": 0.5,
    "lidar_rays_per_sector": 3, "lidar_noise_std": 0.01, "observe_door_signs": True,
    "observe_wrench": True, "action_space": "hand", "action_speed": 0.4, "wrist_guard": True,
    "episode_steps": 50, "open_angle": 1.75, "success_width": 0.6, "hold_time": 0.4,
    "pull_handover_angle": 1.0, "collision_revokes_success": False,
    "collision_clearance": 0.01, "force_stop": 75.0, "torque_stop": 12.0,
}


def _nested(flat: dict) -> dict:
  out: dict = {}
  for old, value in flat.items():
    group, knob = LEGACY_KEYS[old].split(".")
    out.setdefault(group, {})[knob] = value
  return out


def test_every_moved_knob_has_its_old_name_and_every_old_name_a_knob():
  moved = {f"{g}.{f.name}" for g, cls in GROUPS.items() for f in dataclasses.fields(cls)}
  assert set(LEGACY_KEYS.values()) == moved and len(LEGACY_KEYS) == len(moved)
  assert set(FLAT) == set(LEGACY_KEYS)
  top = {f.name for f in dataclasses.fields(DoorEnvConfig)}
  assert top == {"opening", "handle", "control_dt", *GROUPS, "reward", "physics"}
  assert not top & set(LEGACY_KEYS)  # no old name is still a field of its own


def test_the_defaults_are_the_flat_configs_defaults():
  """A pure regrouping: each knob's default where the flat config had it."""
  cfg = DoorEnvConfig()
  assert cfg.episode.steps == 100 and cfg.action.speed == 1.0 and cfg.action.space == "joint"
  assert cfg.doors.dynamics == "real" and cfg.doors.start_postures_share == 0.75
  assert cfg.episode.force_stop == 90.0 and cfg.episode.torque_stop == 15.0
  assert not cfg.observation.wrench and not cfg.observation.door_signs
  assert cfg.substeps == 15 and cfg.hold_steps == 3


def test_legacy_flat_keys_give_the_config_the_nested_ones_give():
  flat = envs.registry.config("door_any", **FLAT)
  assert flat == envs.registry.config("door_any", **_nested(FLAT))
  dotted = {LEGACY_KEYS[k]: v for k, v in FLAT.items()}
  assert flat == envs.registry.config("door_any", **dotted)
  assert flat.action.speed == 0.4 and flat.episode.steps == 50 and flat.doors.dynamics == "fixed"
  assert flat.observation.door_signs and flat.action.wrist_guard
  # Old and new names mix, as long as no knob is given twice.
  mixed = envs.registry.config("door_push_ccw", action_speed=0.5, action={"space": "hand"},
                               **{"episode.steps": 3})
  assert mixed.action == ActionConfig(space="hand", speed=0.5) and mixed.episode.steps == 3


def test_nest_legacy_keys_moves_only_the_old_names_and_copies_the_tables():
  table = {"space": "hand"}
  given = {"handle": "any", "action_speed": 0.5, "action": table, "reward.opening": 3.0}
  assert nest_legacy_keys(given) == {"handle": "any", "action": {"space": "hand", "speed": 0.5},
                                     "reward.opening": 3.0}
  assert table == {"space": "hand"} and "action_speed" in given  # the caller's left as it was
  assert nest_legacy_keys({}) == {}


@pytest.mark.parametrize("changes, named", [
    ({"action_speed": 0.5, "action.speed": 0.3}, "'action.speed'"),
    ({"action_speed": 0.5, "action": {"speed": 0.3}}, r"\[action\] speed"),
    ({"episode_steps": 5, "episode": EpisodeConfig(steps=7)}, "episode given whole"),
])
def test_a_knob_given_both_ways_is_refused_naming_both(changes, named):
  old = next(k for k in changes if k in LEGACY_KEYS)
  with pytest.raises(ValueError, match=rf"env key '{old}' is the old name of .*{named}"):
    envs.registry.config("door_push_ccw", **changes)


def test_an_unknown_key_is_still_refused_by_name():
  with pytest.raises(ValueError, match=r"unknown key\(s\) \['action_sped'\]: DoorEnvConfig has "
                                       r"opening, handle, control_dt, doors, observation"):
    envs.registry.config("door_push_ccw", action_sped=0.5)
  with pytest.raises(ValueError, match=r"unknown key\(s\) \['episode.step'\]: episode has steps"):
    envs.registry.config("door_push_ccw", **{"episode.step": 3})
  with pytest.raises(ValueError, match=r"unknown key\(s\) \['wrench'\]"):  # a knob out of its group
    envs.registry.config("door_push_ccw", wrench=True)


def test_each_group_checks_its_own_knobs_and_the_config_the_rules_between_them():
  with pytest.raises(ValueError, match=r"action\.speed 0.0 must lie in \(0, 1\]"):
    ActionConfig(speed=0.0)
  with pytest.raises(ValueError, match=r"episode\.steps 0 must be >= 1"):
    EpisodeConfig(steps=0)
  with pytest.raises(ValueError, match=r"doors\.width_range"):
    DoorDrawConfig(width_range=(1.2, 0.8))
  with pytest.raises(ValueError, match=r"observation\.lidar_noise_std must be >= 0"):
    ObservationConfig(lidar_noise_std=-1.0)
  with pytest.raises(ValueError, match=r"pull_handover_angle 1.8 outside \[0, open_angle 1.75\)"):
    EpisodeConfig(open_angle=1.75, pull_handover_angle=1.8)
  # Between groups: the success width against the narrowest door, the hold against the period.
  with pytest.raises(ValueError, match=r"success_width 0.8 must lie in \(0, min width 0.75\)"):
    DoorEnvConfig(episode=EpisodeConfig(success_width=0.8))
  with pytest.raises(ValueError, match="whole number of control periods"):
    DoorEnvConfig(episode=EpisodeConfig(hold_time=0.3))
  with pytest.raises(ValueError, match="doors.opening_weights"):
    DoorEnvConfig(opening="push_ccw", doors=DoorDrawConfig(opening_weights=(1.0, 1.0)))


def test_an_old_experiment_file_loads_as_its_nested_rewrite(tmp_path):
  """A run directory's config.toml or an experiment file written before the groups: its flat
  ``[env]`` keys load to the same config, and the experiment holds them nested from then on
  (its run directory is written nested)."""
  old = tmp_path / "old.toml"
  old.write_text('[experiment]\nname = "old"\nenv = "door_push_ccw"\n\n[env]\n'
                 'width_range = [0.75, 1.5]\naction_speed = 0.15\ncollision_clearance = 0.015\n'
                 '\n[env.reward]\ninteraction = 1.0\n', encoding="utf-8")
  cfg = experiment.load(str(old), ["env.episode_steps=40"])
  assert cfg.env_overrides == {"doors": {"width_range": [0.75, 1.5]}, "action": {"speed": 0.15},
                               "episode": {"collision_clearance": 0.015, "steps": 40},
                               "reward": {"interaction": 1.0}}
  text = experiment.dumps(cfg)
  assert "[env.action]\nspeed = 0.15" in text and "action_speed" not in text
  again = tmp_path / "again.toml"
  again.write_text(text, encoding="utf-8")
  env_cfg = envs.registry.config(cfg.env, **cfg.env_overrides)
  assert envs.registry.config(cfg.env, **experiment.load(str(again)).env_overrides) == env_cfg
  assert env_cfg.action.speed == 0.15 and env_cfg.episode.steps == 40
  # A --set by the old name of a knob the file gives by the new one is refused, naming both.
  with pytest.raises(ValueError, match=r"'action_speed' is the old name of 'action.speed'"):
    experiment.load(str(again), ["env.action_speed=0.3"])


def test_a_warm_start_reads_the_old_runs_wrench_by_either_name(tmp_path):
  """``grown_inputs`` reads the old run's ``[env]``: ``[env.observation] wrench`` or, from a
  run written before the groups, ``observe_wrench``."""
  from types import SimpleNamespace
  from agents.sac import runner
  observing = SimpleNamespace(config=overrides.apply(DoorEnvConfig(), {"observation.wrench": True}))
  blind = SimpleNamespace(config=DoorEnvConfig())
  for name, table in (("flat", "[env]\nobserve_wrench = true\n"),
                      ("nested", "[env.observation]\nwrench = true\n"),
                      ("none", "[env]\nhandle = \"lever\"\n")):
    run = tmp_path / name
    run.mkdir()
    (run / "config.toml").write_text(f'[experiment]\nname = "{name}"\n\n{table}',
                                     encoding="utf-8")
    if name == "none":
      assert runner.grown_inputs(observing, run) == 6 and runner.grown_inputs(blind, run) == 0
    else:
      assert runner.grown_inputs(observing, run) == 0
      with pytest.raises(ValueError, match=r"env\.observation\.wrench = true"):
        runner.grown_inputs(blind, run)
