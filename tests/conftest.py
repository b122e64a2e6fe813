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
