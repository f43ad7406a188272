"""The chain sharded over two (forced) host devices with jax.sharding: the unsharded values, bit for bit."""

import os
import subprocess
import sys

CODE = r"""
import jax
jax.config.update("jax_enable_x64", True)
import jax.numpy as jnp
import numpy as np
from jax.sharding import NamedSharding, PartitionSpec
import granjax

assert len(jax.devices()) == 2, jax.devices()
mesh = jax.make_mesh((2,), ("points",))
spread = NamedSharding(mesh, PartitionSpec("points"))
rng = np.random.default_rng(7)
n = 4096
columns = [10 ** rng.uniform(0, 14, n), rng.uniform(0.2, 1.0, n), 10 ** rng.uniform(-2, 2, n), rng.uniform(0.05, 0.73, n)]
columns[1][::7] = 1.0                   # the elastic limit
columns[0][::11] = 1.0                  # clamped points (N below N0)
local = [jnp.asarray(c) for c in columns]
sharded = [jax.device_put(c, spread) for c in local]
for function in (granjax.mu, granjax.restitution):
    here, there = jax.jit(function)(*local), jax.jit(function)(*sharded)
    assert there.sharding.spec == PartitionSpec("points"), there.sharding
    assert np.array_equal(np.asarray(here), np.asarray(there)), function.__name__
# Derivatives: XLA contracts a*b + c into fused multiply-adds differently when it compiles
# the partitioned program, so they agree to a few ulp (well inside their 1e-14 accuracy).
gradient = jax.jit(jax.vmap(jax.grad(granjax.mu, argnums=(1, 2))))
for x, y in zip(gradient(*local), gradient(*sharded)):
    np.testing.assert_allclose(np.asarray(y), np.asarray(x), rtol=1e-14, atol=0)
print("ok")
"""


def test_sharded_equals_unsharded():
    environment = dict(os.environ, XLA_FLAGS="--xla_force_host_platform_device_count=2")
    completed = subprocess.run([sys.executable, "-c", CODE], capture_output=True, text=True, env=environment)
    assert completed.returncode == 0, completed.stderr[-3000:]
    assert completed.stdout.strip() == "ok"
