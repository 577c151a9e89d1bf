"""The persistent compilation cache the compiling commands turn on by default."""
import jax
import pytest

from mjxdoor import cli, compile_cache


@pytest.fixture
def restored_cache_dir():
  """The suite's own cache setting, put back after a test changes JAX's."""
  before = jax.config.jax_compilation_cache_dir
  yield
  jax.config.update("jax_compilation_cache_dir", before)


def test_the_cache_directory_defaults_and_can_be_moved_or_turned_off(monkeypatch, tmp_path,
                                                                      restored_cache_dir):
  monkeypatch.delenv("JAX_COMPILATION_CACHE_DIR", raising=False)
  assert compile_cache.directory() == compile_cache.DEFAULT_DIR
  monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", str(tmp_path / "jax"))
  assert compile_cache.enable() == tmp_path / "jax" and (tmp_path / "jax").is_dir()
  assert jax.config.jax_compilation_cache_dir == str(tmp_path / "jax")
  for off in ("off", "", "None"):
    monkeypatch.setenv("JAX_COMPILATION_CACHE_DIR", off)
    assert compile_cache.enable() is None and jax.config.jax_compilation_cache_dir is None


def test_compiling_commands_turn_the_cache_on_and_others_do_not(monkeypatch, tmp_path,
                                                                restored_cache_dir):
  calls = []
  monkeypatch.setattr(compile_cache, "enable", lambda: calls.append(True))
  assert cli.main(["train", "no_such_experiment"]) == 2  # refused, but the cache was set first
  assert calls == [True]
  assert cli.main(["export", str(tmp_path / "no_run")]) == 2  # numpy only: nothing to compile
  assert calls == [True]
