"""The policy contract: made by the environment's config, written by export, read by the robot.

numpy and the config only: nothing here compiles or trains.
"""
import dataclasses
import json
import math
import subprocess
import sys

import numpy as np
import pytest

from envs.config import ActionConfig, DoorEnvConfig, EpisodeConfig, ObservationConfig
from mjxdoor import overrides
from mjxdoor.onboard import ContractError, Policy, PolicyContract, PolicyFileError, layout, npzfile
from mjxdoor.onboard.policy import LEGACY_SCHEMA_VERSION, SCHEMA_VERSION

HAND_GUARDED = PolicyContract(observe_wrench=True, observe_door_signs=True,
                              action_space=layout.HAND_ACTIONS, action_speed=0.4,
                              open_angle=1.75, pull_handover_angle=1.0, wrist_guard=True)

# Actions of the older generalists (schema 1, kept as test fixtures) on one fixed observation (rng 32: obs, then the wrench),
# told the signs (1, −1), computed by the schema-1 runtime before the contract existed.
SHIPPED_ACTIONS = {
    "door_any_handover": [-0.66451444, 0.37848842, 0.99471391, -0.85494667, -0.94513977,
                          -0.77191251, -0.9895918, -0.94672605, 0.92282723],
    "door_any_handover_guard": [-0.9905383, -0.11974702, 0.99999991, -0.57755975, -0.98613905,
                                -0.94311921, 0.99952196, -0.9996708, 0.94411106],
    "door_any_signs": [0.76588561, -0.97198879, 0.98576513, 0.22830716, 0.10075112, 0.95555483,
                       -0.84333349, -0.99952802, 0.9698799],
}
SHIPPED_CONTRACTS = {
    "door_any_handover": dataclasses.replace(HAND_GUARDED, observe_wrench=False,
                                             wrist_guard=False),
    "door_any_handover_guard": dataclasses.replace(HAND_GUARDED, observe_wrench=False),
    "door_any_signs": PolicyContract(observe_door_signs=True, open_angle=math.pi / 2),
}


def _fixed_inputs():
  rng = np.random.default_rng(32)
  return rng.normal(size=53), rng.normal(scale=10, size=6)


def _network(contract: PolicyContract, seed: int = 0):
  """Random float32 weights of the exported shape for ``contract``'s inputs."""
  rng = np.random.default_rng(seed)
  sizes = [contract.observation_size, 16, layout.ACTION_SIZE]
  names = ["hidden_0", "mean"]
  arrays = {}
  for name, (a, b) in zip(names, zip(sizes, sizes[1:])):
    arrays[f"{name}_kernel"] = rng.normal(0, 1 / np.sqrt(a), (a, b)).astype(np.float32)
    arrays[f"{name}_bias"] = rng.normal(0, 0.1, b).astype(np.float32)
  arrays["obs_mean"] = rng.normal(size=sizes[0]).astype(np.float32)
  arrays["obs_std"] = rng.uniform(0.5, 2, sizes[0]).astype(np.float32)
  return arrays, names


def _write(path, contract, meta_change=None, seed: int = 0):
  from mjxdoor import export
  arrays, names = _network(contract, seed)
  path = export.write_policy(path, arrays, names, contract, {"source": "test"}, "door_any",
                             DoorEnvConfig())
  if meta_change is not None:  # changed and signed anew: a whole file with a bad contract
    with np.load(path, allow_pickle=False) as f:
      arrays = {k: f[k] for k in f.files}
    meta = json.loads(str(arrays.pop("metadata")))
    meta_change(meta)
    npzfile.write(path, meta, arrays)
  return path


@pytest.mark.parametrize("contract", [PolicyContract(), HAND_GUARDED,
                                      PolicyContract(observe_wrench=True, open_angle=1.2)])
def test_a_contract_round_trips_through_its_record_and_json(contract):
  assert PolicyContract.from_dict(contract.to_dict()) == contract
  assert PolicyContract.from_json(contract.to_json()) == contract
  record = contract.to_dict()
  assert [f["name"] for f in record["observation"]["fields"]] == [
      n for n, _, _ in layout.observation_fields(contract.observe_door_signs,
                                                 contract.observe_wrench)]
  assert record["action"]["scale_to_physical"] == pytest.approx(
      [s * contract.action_speed for s in layout.action_scale(contract.action_space)])


def test_the_environments_flags_make_its_contract():
  cfg = DoorEnvConfig(opening="any", observation=ObservationConfig(wrench=True, door_signs=True),
                      action=ActionConfig(space="hand", speed=0.4, wrist_guard=True),
                      episode=EpisodeConfig(open_angle=1.75, pull_handover_angle=1.0))
  assert cfg.policy_contract() == HAND_GUARDED
  c = DoorEnvConfig().policy_contract()
  assert c == PolicyContract(open_angle=math.pi / 2) and c.observation_size == layout.OBS_SIZE
  assert [n for n, _, _ in HAND_GUARDED.observation_fields][-2:] == [layout.WRENCH_FIELD,
                                                                    layout.DOOR_SIGNS_FIELD]
  # An evaluation built from a policy's contract trains the same contract (its own open angle).
  settings = HAND_GUARDED.env_settings()
  assert settings["action.speed"] == 0.4 and settings["observation.wrench"] is True
  evaluated = overrides.apply(DoorEnvConfig(opening="any"),
                              {**settings, "episode.open_angle": 1.75})
  assert evaluated.policy_contract() == HAND_GUARDED


def _without(table_path, key):
  def change(record):
    table = record
    for k in table_path:
      table = table[k]
    del table[key]
  return change


def _set(table_path, key, value):
  def change(record):
    table = record
    for k in table_path:
      table = table[k]
    table[key] = value
  return change


def _swap_extras(record):
  fields = record["observation"]["fields"]
  fields[-2]["name"], fields[-1]["name"] = fields[-1]["name"], fields[-2]["name"]


@pytest.mark.parametrize("change, match", [
    (_set(["action"], "space", "cartesian"), "unknown action space 'cartesian'"),
    (_swap_extras, "contract.observation.fields .* not the robot's layout"),
    (_set(["observation"], "fields", []), "contract.observation.fields .* not the robot's layout"),
    (_set([], "observation", {"size": 53, "fields": [{"name": "joint_pos", "start": 0, "stop": 7},
                                                     {"name": "gripper", "start": 7, "stop": 8}]}),
     "unknown field 'gripper'"),
    (_without([], "wrist_guard"), "contract: missing key 'wrist_guard'"),
    (_without(["action"], "speed"), "contract.action: missing key 'speed'"),
    (_set(["action"], "sped", 0.4), "contract.action: unknown key 'sped'"),
    (_set([], "wrist_guard", "yes"), "wrist_guard must be true or false"),
    (_set(["action"], "speed", 1.5), "action_speed must be a number in \\(0, 1\\]"),
    (_set([], "open_angle", -1.0), "open_angle must be a finite angle > 0"),
    (_set(["observation"], "size", 53),
     "contract.observation.size is 53; the contract.s settings imply 61"),
    (_set(["action"], "scale_to_physical", list(layout.HAND_ACTION_SCALE)),
     "scale_to_physical .* hand-space velocity limits times speed 0.4"),
    (_set([], "action", "joint"), "contract.action must be a table"),
])
def test_a_bad_contract_is_refused_naming_the_key(change, match):
  record = HAND_GUARDED.to_dict()
  change(record)
  with pytest.raises(ContractError, match=match):
    PolicyContract.from_dict(record)
  with pytest.raises(ContractError, match="not valid JSON"):
    PolicyContract.from_json("{")


def test_the_contract_round_trips_through_export_and_load(tmp_path):
  path = _write(tmp_path / "p.npz", HAND_GUARDED)
  policy = Policy.load(path)
  assert policy.contract == HAND_GUARDED and policy.metadata["schema_version"] == SCHEMA_VERSION
  np.testing.assert_allclose(policy.to_physical(np.ones(9)), HAND_GUARDED.action_scale)
  obs, wrench = _fixed_inputs()
  # The extras join the readings in the contract's order, as the environment builds them.
  arrays, _ = _network(HAND_GUARDED)
  x = np.concatenate([obs, wrench, [1.0, -1.0]])
  x = np.clip((x - arrays["obs_mean"]) / arrays["obs_std"], -10, 10)
  want = np.tanh(np.maximum(x @ arrays["hidden_0_kernel"] + arrays["hidden_0_bias"], 0)
                 @ arrays["mean_kernel"] + arrays["mean_bias"])
  np.testing.assert_allclose(policy.act(obs, (1.0, -1.0), wrench), want, atol=1e-5)


def test_a_file_with_a_bad_or_no_contract_is_refused_by_name(tmp_path):
  with pytest.raises(PolicyFileError, match="unknown action space 'cartesian'"):
    Policy.load(_write(tmp_path / "a.npz", HAND_GUARDED,
                       lambda m: m["contract"]["action"].update(space="cartesian")))
  with pytest.raises(PolicyFileError, match="b.npz: metadata has no 'contract' record"):
    Policy.load(_write(tmp_path / "b.npz", HAND_GUARDED, lambda m: m.pop("contract")))
  with pytest.raises(PolicyFileError, match="not the robot's layout"):
    Policy.load(_write(tmp_path / "c.npz", HAND_GUARDED, lambda m: _swap_extras(m["contract"])))
  # A contract of other inputs than the network's first layer is never written...
  from mjxdoor import export
  arrays, names = _network(PolicyContract())
  with pytest.raises(ValueError, match="reads 61 inputs, the network 53"):
    export.write_policy(tmp_path / "d.npz", arrays, names, HAND_GUARDED, {})
  # ...nor read.
  def claim_wrench(meta):
    meta["contract"] = HAND_GUARDED.to_dict()
  with pytest.raises(PolicyFileError, match="layer 'hidden_0' has shape"):
    Policy.load(_write(tmp_path / "e.npz", PolicyContract(), claim_wrench))


@pytest.mark.parametrize("name", sorted(SHIPPED_ACTIONS))
def test_the_schema_1_policies_load_and_act_as_before(name):
  """The older generalists stay in schema 1 (their checksums are on record; now test fixtures):
  ``Policy.load`` builds their contract from the old metadata, and they act as they always did."""
  path = f"tests/fixtures/{name}.npz"
  policy = Policy.load(path)
  assert policy.metadata["schema_version"] == LEGACY_SCHEMA_VERSION
  assert policy.contract == SHIPPED_CONTRACTS[name]
  obs, wrench = _fixed_inputs()
  np.testing.assert_allclose(policy.act(obs, (1.0, -1.0), wrench), SHIPPED_ACTIONS[name],
                             atol=1e-7)
  # The physical scale is the file's own, to the bit.
  assert policy.to_physical(np.ones(9)).tolist() == policy.metadata["action"]["scale_to_physical"]


def test_the_shipped_push_ccw_policy_carries_its_contract():
  policy = Policy.load("artifacts/door_push_ccw.npz")  # exported by training, schema 2
  assert policy.metadata["schema_version"] == SCHEMA_VERSION
  assert policy.contract == PolicyContract(action_speed=0.15, open_angle=math.pi / 2)
  # ... the contract the committed experiment trains to: the file is that experiment's.
  import envs
  from mjxdoor import experiment
  cfg = experiment.load("paper_push_ccw")
  assert policy.contract == envs.registry.config(cfg.env, **cfg.env_overrides).policy_contract()


def test_a_garbled_schema_1_file_is_refused_by_name(tmp_path):
  shipped = "tests/fixtures/door_any_signs.npz"
  with np.load(shipped, allow_pickle=False) as f:
    arrays = {k: f[k] for k in f.files}
  base = json.loads(str(arrays.pop("metadata")))
  cases = {"env": ("door_any", "metadata env must be a table"),
           "env.config.pull_handover_angle": (-0.5, "env.config.pull_handover_angle"),
           "action.space": ("cartesian", "unknown action space 'cartesian'"),
           "observation.size": (base["observation"]["size"] + 2,
                                f"policy for {base['observation']['size'] + 2} inputs")}
  for key, (value, match) in cases.items():
    meta = json.loads(json.dumps(base))
    *head, last = key.split(".")
    table = meta
    for k in head:
      table = table[k]
    table[last] = value
    path = npzfile.write(tmp_path / f"{key}.npz", meta, arrays)
    with pytest.raises(PolicyFileError, match=match):
      Policy.load(path)


def test_export_imports_no_trainer():
  code = ("import sys\nimport mjxdoor.export\n"
          "print(sorted(m for m in sys.modules if m.startswith('agents.sac')))\n")
  out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
  assert out.stdout.strip() == "[]"
