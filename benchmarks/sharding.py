"""The model chain sharded across devices with jax.sharding: equal results, and the speed-up.

    python -m benchmarks.sharding [--devices 2] [--points 4000000] [--quick]

On a CPU-only machine the devices are XLA host devices (XLA_FLAGS=
--xla_force_host_platform_device_count=D, set here before JAX starts). The inputs are
laid out with a NamedSharding over a one-axis Mesh; jax.jit then runs the elementwise
chain on each shard where it lives. Nothing in granjax is specific to this: it is JAX's
own machinery applied to granjax.mu and its Jacobian.
"""

import argparse
import json
import os
import sys
import time


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--devices", type=int, default=2)
    parser.add_argument("--points", type=int, default=4_000_000)
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    if args.quick:
        args.points = 40_000
    os.environ["XLA_FLAGS"] = (os.environ.get("XLA_FLAGS", "") +
                               f" --xla_force_host_platform_device_count={args.devices}").strip()

    import _common
    import jax

    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp
    import numpy as np
    from jax.sharding import NamedSharding, PartitionSpec

    import granjax

    devices = jax.devices()
    if len(devices) < args.devices:
        sys.exit(f"only {len(devices)} devices; XLA_FLAGS was set too late")
    mesh = jax.make_mesh((args.devices,), ("points",))
    spread = NamedSharding(mesh, PartitionSpec("points"))

    rng = np.random.default_rng(0)
    n = args.points - args.points % args.devices
    N = 10 ** rng.uniform(1, 12, n)
    eps = rng.uniform(0.3, 1.0, n)
    a = 10 ** rng.uniform(-1, 1, n)
    nu = rng.uniform(0.1, 0.7, n)
    local = [jnp.asarray(x) for x in (N, eps, a, nu)]
    sharded = [jax.device_put(x, spread) for x in local]

    mu = jax.jit(granjax.mu)
    jacobian = jax.jit(jax.vmap(jax.grad(granjax.mu, argnums=(1, 2))))
    restitution = jax.jit(granjax.restitution)
    equal = bool(np.array_equal(np.asarray(mu(*local)), np.asarray(mu(*sharded))))
    equal &= bool(np.array_equal(np.asarray(restitution(*local)), np.asarray(restitution(*sharded))))
    # The derivatives agree to an ulp or two, not bit for bit: XLA contracts a*b + c into
    # fused multiply-adds differently when it compiles the partitioned program.
    ulps = max(
        float(np.max(np.abs(np.asarray(x) - np.asarray(y)) / np.spacing(np.abs(np.asarray(x)))))
        for x, y in zip(jacobian(*local), jacobian(*sharded))
    )
    result = {
        "devices": args.devices,
        "points": n,
        "values_bit_for_bit_equal": equal,
        "jacobian_max_difference_ulp": ulps,
        "mu_seconds_one_device": _common.seconds(mu, *local),
        "mu_seconds_sharded": _common.seconds(mu, *sharded),
        "jacobian_seconds_one_device": _common.seconds(jacobian, *local),
        "jacobian_seconds_sharded": _common.seconds(jacobian, *sharded),
        "output_sharding": str(mu(*sharded).sharding),
        "machine": _common.machine(),
    }
    result["mu_speedup"] = result["mu_seconds_one_device"] / result["mu_seconds_sharded"]
    result["jacobian_speedup"] = result["jacobian_seconds_one_device"] / result["jacobian_seconds_sharded"]
    print(json.dumps(result, indent=1))
    if not args.quick:
        _common.RESULTS.mkdir(parents=True, exist_ok=True)
        (_common.RESULTS / "sharding.json").write_text(json.dumps(result, indent=1) + "\n")
    return 0 if equal else 1


if __name__ == "__main__":
    started = time.perf_counter()
    sys.exit(main())
