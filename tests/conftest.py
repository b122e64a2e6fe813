import os

import jax
import pytest


@pytest.fixture
def key():
    return jax.random.key(0)


def _mappings() -> tuple[int, int]:
    """This process's memory mappings and the kernel's limit on them (0, 0 where /proc has neither)."""
    try:
        with open("/proc/sys/vm/max_map_count") as f:
            limit = int(f.read())
        with open("/proc/self/maps") as f:
            return sum(1 for _ in f), limit
    except OSError:
        return 0, 0


@pytest.fixture(autouse=True)
def _compilations_within_the_mapping_limit():
    """Drops every compiled executable once the process holds half the mappings Linux allows: an XLA
    CPU executable holds about 20, the suite compiles thousands, and past the limit (65,530 by
    default) the next `mmap` fails and XLA's compiler segfaults, as the whole suite did at 80%."""
    yield
    held, limit = _mappings()
    if limit and held > limit // 2:
        jax.clear_caches()


EXTRAS = {"bbob": ("cocoex", "cocopp"), "ray": ("ray",)}  # the optional extras tests use, by their modules
SKIPPED_FOR = "needs the '"  # how a skip for a missing extra begins its reason


def _needs_extra(extra: str) -> None:
    import importlib.util

    absent = [m for m in EXTRAS[extra] if importlib.util.find_spec(m) is None]
    if absent:
        pytest.skip(f"{SKIPPED_FOR}{extra}' extra ({', '.join(absent)} missing): pip install -e '.[{extra}]'")


@pytest.fixture
def needs_extra():
    """`needs_extra(name)` skips the test, naming the extra and how to install it, when its modules are
    missing; such skips are counted in the summary (`pytest_terminal_summary`). The README's install has
    every extra, so there they never happen."""
    return _needs_extra


def pytest_terminal_summary(terminalreporter):
    """A line counting the tests skipped for want of an optional extra, by extra (worker processes too)."""
    extras = []
    for report in terminalreporter.stats.get("skipped", []):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        if SKIPPED_FOR in reason:
            extras.append(reason.split(SKIPPED_FOR, 1)[1].split("'", 1)[0])
    if extras:
        counts = ", ".join(f"{e}: {extras.count(e)}" for e in sorted(set(extras)))
        terminalreporter.write_line(
            f"{len(extras)} tests skipped for want of an optional extra ({counts}); "
            'the README\'s install (python -m pip install -e ".[dev]" -c constraints.txt) has them all',
            yellow=True,
        )


def pytest_configure(config):
    """The suite's processes keep no compiled programs on disk (the command line would, by default): tests
    of the cache name their own folder."""
    os.environ["GTAMP_JAX_CACHE"] = "off"
