"""JAX's default keys (Threefry-2x32) with the hash's twenty rounds written out.

On the CPU JAX lowers every Threefry hash as a loop of five steps, to keep compile times down. A
batch-1 VOO ask makes a dozen small random draws (splits, a uniform, the chain's normals), and each
loop step is a separate dispatch of XLA's CPU runtime, so the loops cost more than the draws. This
key type computes the same hash as plain array operations (Salmon et al. 2011, Threefry-2x32 with 20
rounds), which XLA fuses, and follows JAX's default conventions for seeds, splits, `fold_in` and
random bits (with `jax_threefry_partitionable` on, the default; these keys do not follow it off), so
every draw is bit for bit what the default key draws (`tests/test_threefry.py`;
`tests/test_maximize.py` replays the host loop with default keys). `unrolled(key)` re-types a
default key; any other key passes unchanged. The written-out hash compiles slower, so the library
uses it only in `maximize`'s host loop.
"""

from __future__ import annotations

import math

import jax
import jax.numpy as jnp
import numpy as np
from jax.extend import random as jex_random

__all__ = ["IMPL", "uniform_at", "unrolled"]

ROTATIONS = ((13, 15, 26, 6), (17, 29, 16, 24))  # the two alternating groups of four rounds
PARITY = np.uint32(0x1BD11BDA)


def _rotate_left(x: jax.Array, r: int) -> jax.Array:
    return (x << np.uint32(r)) | (x >> np.uint32(32 - r))


def hash_2x32(k0: jax.Array, k1: jax.Array, x0: jax.Array, x1: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Threefry-2x32-20 of the counter pair `(x0, x1)` under the key `(k0, k1)`: five groups of four
    rounds, the key schedule injected after each."""
    schedule = (k0, k1, k0 ^ k1 ^ PARITY)
    x0, x1 = x0 + schedule[0], x1 + schedule[1]
    for s in range(5):
        for r in ROTATIONS[s % 2]:
            x0 = x0 + x1
            x1 = _rotate_left(x1, r) ^ x0
        x0 = x0 + schedule[(s + 1) % 3]
        x1 = x1 + schedule[(s + 2) % 3] + np.uint32(s + 1)
    return x0, x1


def _counters(shape: tuple[int, ...]) -> tuple[jax.Array, jax.Array]:
    """A 64-bit iota over `shape` as its high and low 32-bit words."""
    size = math.prod(shape)
    if size >= 2**32:
        raise NotImplementedError(f"unrolled Threefry keys draw fewer than 2**32 numbers at once, asked {size}")
    low = jax.lax.iota(np.uint32, size).reshape(shape)
    return jnp.zeros_like(low), low


def _split(key: jax.Array, shape: tuple[int, ...]) -> jax.Array:
    high, low = _counters(tuple(shape))
    b0, b1 = hash_2x32(key[0], key[1], high, low)
    return jnp.stack([b0, b1], axis=-1)


def _fold_in(key: jax.Array, data: int | jax.Array) -> jax.Array:
    data = jnp.asarray(data, jnp.uint32)
    b0, b1 = hash_2x32(key[0], key[1], jnp.zeros((1,), jnp.uint32), data.reshape(1))
    return jnp.concatenate([b0, b1])


def _random_bits(key: jax.Array, bit_width: int, shape: tuple[int, ...]) -> jax.Array:
    if bit_width not in (8, 16, 32, 64):
        raise TypeError(f"unrolled Threefry keys draw 8, 16, 32 or 64 bits, asked {bit_width}")
    high, low = _counters(tuple(shape))
    b0, b1 = hash_2x32(key[0], key[1], high, low)
    if bit_width == 64:
        return (b0.astype(jnp.uint64) << np.uint64(32)) | b1.astype(jnp.uint64)
    bits = b0 ^ b1
    return bits if bit_width == 32 else bits.astype(jnp.dtype(f"uint{bit_width}"))


IMPL = jex_random.define_prng_impl(
    key_shape=(2,),
    seed=jex_random.threefry_prng_impl.seed,
    split=_split,
    random_bits=_random_bits,
    fold_in=_fold_in,
    name="threefry2x32_unrolled",
    tag="fru",
)


def unrolled(key: jax.Array) -> jax.Array:
    """`key` (one or an array of them) as an unrolled Threefry key if it is a default one: the same
    draws, without the CPU's hash loops. Traceable; a no-op on keys of any other kind, raw `uint32`
    keys included."""
    if not jnp.issubdtype(key.dtype, jax.dtypes.prng_key) or jax.random.key_impl(key) != "threefry2x32":
        return key
    return jax.random.wrap_key_data(jax.random.key_data(key), impl=IMPL)


def uniform_at(key: jax.Array, index: jax.Array) -> jax.Array:
    """`jax.random.uniform(key, (n,))[index]` for a default key and any `n` past the largest index,
    without drawing the rest: with `jax_threefry_partitionable` on, draw i of a flat shape hashes only
    its own counter. `index` any shape of non-negative integers below 2**32."""
    data = jax.random.key_data(key)
    low = jnp.asarray(index).astype(jnp.uint32)
    b0, b1 = hash_2x32(data[0], data[1], jnp.zeros_like(low), low)
    mantissa = ((b0 ^ b1) >> np.uint32(9)) | np.array(1.0, np.float32).view(np.uint32)
    return jnp.maximum(0.0, jax.lax.bitcast_convert_type(mantissa, jnp.float32) - 1.0)
