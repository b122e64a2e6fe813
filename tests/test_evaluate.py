"""The shape padding and the quick compile that keep a search's compiles few and short."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gtamp_jax.evaluate import bucket, compiled, quick_jit


def test_buckets_are_powers_of_the_growth_from_the_least_size():
    assert [bucket(n) for n in (1, 2, 3, 5, 9)] == [1, 2, 4, 8, 16]
    assert [bucket(n, 16) for n in (1, 16, 17)] == [16, 16, 32]
    assert [bucket(n, 16, growth=4) for n in (1, 17, 64, 65, 300)] == [16, 64, 64, 256, 1024]
    assert bucket(5, 6) == 8  # the least size is taken to its power of two


def _chain(key, x):
    """A small rejection-style loop with draws inside, like the proposers'."""

    def body(carry):
        i, k, v = carry
        k, sub = jax.random.split(k)
        return i + 1, k, v + jax.random.normal(sub, v.shape) * jnp.exp(-i.astype(jnp.float32))

    return jax.lax.while_loop(lambda c: (c[0] < 8) & (jnp.sum(c[2]) < 100.0), body, (0, key, x))[2]


@pytest.mark.slow
def test_quick_jit_gives_jits_draws_and_counts_its_compiles():
    quick = quick_jit(_chain)
    keys = jax.random.split(jax.random.key(0), 4)
    x = np.arange(12, dtype=np.float32).reshape(4, 3)
    want = np.asarray(jax.jit(jax.vmap(_chain))(keys, x))
    batched = quick_jit(jax.vmap(_chain))
    np.testing.assert_array_equal(np.asarray(batched(keys, x)), want)
    assert compiled(batched) == 1
    batched(keys, x + 1.0)
    assert compiled(batched) == 1  # same shapes, no new compile
    batched(keys[:2], x[:2])
    assert compiled(batched) == 2
    assert "while" in batched.lower(keys, x).as_text() and quick.__doc__ == _chain.__doc__


def test_quick_jit_takes_jits_options_as_a_decorator():
    @quick_jit(static_argnames=("n",))
    def repeat(x, n: int):
        return jnp.tile(x, n)

    np.testing.assert_array_equal(np.asarray(repeat(np.ones(2), n=3)), np.ones(6))
    np.testing.assert_array_equal(np.asarray(repeat(np.ones(2), n=2)), np.ones(4))
    assert compiled(repeat) == 2
