"""Multi-host training: one process per host, joined by ``jax.distributed``.

Every process runs the same ``mjxdoor train`` command with ``--distributed``; the trainer's
mesh then spans the devices of all hosts (``jax.devices()``), environments and the replay
buffer are split over them and gradients are averaged across hosts. Process 0 writes the
run's files; all processes take part in checkpoints (orbax coordinates them), so the run
directory must be on a filesystem every host sees.

Without arguments ``jax.distributed.initialize`` finds the cluster itself (SLURM, Open MPI,
cloud TPU) or reads ``JAX_COORDINATOR_ADDRESS``, ``JAX_NUM_PROCESSES`` and
``JAX_PROCESS_ID``; the arguments name it explicitly.
"""
from __future__ import annotations


def initialize(coordinator: str | None = None, num_processes: int | None = None,
               process_id: int | None = None) -> tuple[int, int]:
  """Join the cluster before anything else touches JAX; returns (process index, count)."""
  import jax
  try:  # CPU hosts exchange collectives through gloo; GPU hosts use NCCL regardless
    jax.config.update("jax_cpu_collectives_implementation", "gloo")
  except (AttributeError, KeyError, ValueError):  # an option this jax does not have
    pass
  jax.distributed.initialize(coordinator_address=coordinator, num_processes=num_processes,
                             process_id=process_id)
  return jax.process_index(), jax.process_count()


def is_primary() -> bool:
  """Whether this process writes files and prints (process 0, or the only one)."""
  import jax
  return jax.process_index() == 0
