"""The commit recorded with a result says whether uncommitted code produced it."""
import subprocess

from mjxdoor import provenance


def test_the_recorded_commit_is_head_marked_dirty_while_tracked_files_differ(tmp_path, monkeypatch):
  monkeypatch.delenv("MJXDOOR_COMMIT", raising=False)
  git = lambda *a: subprocess.run(["git", "-c", "user.name=t", "-c", "user.email=t@t", *a],
                                  cwd=tmp_path, check=True, capture_output=True, text=True)
  git("init", "-q")
  (tmp_path / "code.py").write_text("x = 1\n")
  git("add", "code.py")
  git("commit", "-qm", "one")
  head = git("rev-parse", "--short", "HEAD").stdout.strip()
  assert provenance.commit(tmp_path) == head
  (tmp_path / "notes.txt").write_text("untracked files are not the code\n")
  assert provenance.commit(tmp_path) == head
  (tmp_path / "code.py").write_text("x = 2\n")
  assert provenance.commit(tmp_path) == head + "+dirty"
  monkeypatch.setenv("MJXDOOR_COMMIT", "abc1234")  # a copied tree names its commit
  assert provenance.commit(tmp_path) == "abc1234"
  monkeypatch.delenv("MJXDOOR_COMMIT")
  assert provenance.commit(tmp_path.parent / "nowhere") == "unknown"
