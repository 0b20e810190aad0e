"""What the end-to-end tests allow for a server built slower than Release (.ci/sanitize): a time
scale for their own waits and margins, and which sanitizer runtimes a started server carries."""
import os


def _time_scale():
    text = os.environ.get("RADALIGN_TEST_TIME_SCALE", "1")
    try:
        value = float(text)
    except ValueError:
        value = 0.0
    if not value >= 1.0:
        raise SystemExit(f"RADALIGN_TEST_TIME_SCALE={text!r}: not a number of at least 1")
    return value


# RADALIGN_TEST_TIME_SCALE: how many times slower than a Release build the server may run (ASan:
# 3). It scales what the tests wait for and their margins, not the bounds a test exists to check.
TIME_SCALE = _time_scale()


def sanitizers(pid):
    """The sanitizer runtimes mapped into process `pid`: a subset of {"asan", "ubsan", "tsan"}."""
    with open(f"/proc/{pid}/maps") as maps:
        text = maps.read()
    return {name for name in ("asan", "ubsan", "tsan") if f"/lib{name}.so" in text}
