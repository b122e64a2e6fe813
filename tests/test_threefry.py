import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gtamp_jax.threefry import IMPL, hash_2x32, unrolled

DRAWS = {
    "split": lambda k: jax.random.key_data(jax.random.split(k, 7)),
    "split into a grid": lambda k: jax.random.key_data(jax.random.split(k, (3, 4))),
    "fold_in": lambda k: jax.random.key_data(jax.random.fold_in(k, 99)),
    "uniform": lambda k: jax.random.uniform(k, (5, 3)),
    "uniform, odd size": lambda k: jax.random.uniform(k, (7,)),
    "uniform, scalar": lambda k: jax.random.uniform(k),
    "normal": lambda k: jax.random.normal(k, (2, 16, 20)),
    "bernoulli": lambda k: jax.random.bernoulli(k, 0.3, (11,)),
    "8-bit": lambda k: jax.random.bits(k, (13,), jnp.uint8),
    "16-bit": lambda k: jax.random.bits(k, (13,), jnp.uint16),
    "choice": lambda k: jax.random.choice(k, 50, (5,), replace=False),
}


@pytest.mark.parametrize("draw", list(DRAWS), ids=list(DRAWS))
def test_every_draw_is_the_default_keys_bit_for_bit(draw):
    f = DRAWS[draw]
    jitted = jax.jit(f)
    for seed in (0, 12345, -5, 2**31 - 1):
        key = jax.random.key(seed)
        expected = np.asarray(f(key))
        np.testing.assert_array_equal(np.asarray(f(unrolled(key))), expected)
        np.testing.assert_array_equal(np.asarray(jitted(unrolled(key))), expected)
        np.testing.assert_array_equal(jax.random.key_data(jax.random.key(seed, impl=IMPL)), jax.random.key_data(key))


@pytest.mark.slow
def test_keys_vmapped_and_chained_draw_the_same():
    keys = jax.vmap(jax.random.key)(jnp.arange(4))

    def chain(k):
        k1, k2 = jax.random.split(jax.random.fold_in(k, 3))
        return jax.random.normal(k1, (6,)) + jax.random.uniform(jax.random.split(k2, 3)[2], (6,))

    np.testing.assert_array_equal(np.asarray(jax.vmap(chain)(unrolled(keys))), np.asarray(jax.vmap(chain)(keys)))


@pytest.mark.parametrize(
    "word,expected", [(0x00000000, (0x6B200159, 0x99BA4EFE)), (0xFFFFFFFF, (0x1CB996FC, 0xBB002BE7))]
)
def test_the_hash_matches_the_published_known_answers(word, expected):
    """Random123's known-answer vectors for Threefry-2x32-20, key and counter words all `word`."""
    w = jnp.full((1,), word, jnp.uint32)
    x0, x1 = hash_2x32(w[0], w[0], w, w)
    assert (int(x0[0]), int(x1[0])) == expected


def test_other_keys_pass_unchanged():
    rbg = jax.random.key(0, impl="rbg")
    assert jax.random.key_impl(unrolled(rbg)) == jax.random.key_impl(rbg)
    raw = jax.random.PRNGKey(0)
    assert unrolled(raw) is raw
    twice = unrolled(unrolled(jax.random.key(0)))
    assert jax.random.key_impl(twice) == IMPL
