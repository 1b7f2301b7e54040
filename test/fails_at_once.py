"""A test that fails at once (run by test_hang_watch.py: a failure is no hang)."""


def test_fails_at_once():
    assert 1 == 2
