"""The counts that ``gcs run --repeat`` prints after every mission of a soak run."""


def test_resource_counts_see_this_process():
    import subprocess
    import sys

    from gcs.run.resources import resource_counts

    before = resource_counts()
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(5)"])
    try:
        during = resource_counts()
    finally:
        child.kill()
        child.wait()
    after = resource_counts()
    assert during.children == (before.children or 0) + 1 and after.children == before.children
    assert before.fds is not None and before.fds > 2 and before.rss_mb and before.py_blocks > 0
    assert "fds" in before.line() and "python blocks" in before.line()
