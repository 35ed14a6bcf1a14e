"""flexwarp.provenance: the commit that bench tables name."""
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_commit_override_names_a_copied_tree(monkeypatch):
    """Bench tables name $FLEXWARP_COMMIT where it is set (the device machine's copy carries a stale .git), else the
    checkout's own commit."""
    from flexwarp.provenance import git_commit

    monkeypatch.setenv("FLEXWARP_COMMIT", "abc1234")
    assert git_commit() == "abc1234"
    monkeypatch.delenv("FLEXWARP_COMMIT")
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, capture_output=True, text=True)
    if head.returncode == 0:
        assert git_commit().split("+")[0] == head.stdout.strip()
