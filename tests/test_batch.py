"""simulate_batch: chunked and device-sharded batches equal one-by-one simulation."""

import os
import subprocess
import sys
import textwrap

import jax

SCRIPT = textwrap.dedent(
    """
    import jax
    jax.config.update("jax_enable_x64", True)
    import numpy as np
    import kickopt as ko
    rng = np.random.default_rng(7)
    n = 11
    kicks = ko.Kick.from_cli_units(rng.uniform(20, 30, n), rng.uniform(5, 15, n),
                                   rng.uniform(-8, 8, n), rng.uniform(-6, 6, n), np.zeros(n),
                                   np.zeros(n))
    scenario = ko.penalty()
    batch = ko.simulate_batch(kicks, scenario, chunk_size=2)
    for i in range(n):
        one = ko.simulate(jax.tree.map(lambda a, i=i: a[i], kicks), scenario)
        np.testing.assert_allclose(batch.crossing_position_m[i], one.crossing_position_m,
                                   rtol=1e-12, atol=1e-12)
        assert int(batch.outcome[i]) == int(one.outcome)
    print(len(jax.devices()), batch.outcome.shape[0])
    """
)


def test_batch_equals_one_by_one_on_one_device():
    exec(compile(SCRIPT, "batch", "exec"), {})  # noqa: S102
    assert len(jax.devices()) == 1


def test_batch_sharded_over_two_host_devices():
    # Two host devices on top of the suite's XLA flags (conftest's fast-compiling ones).
    flags = os.environ.get("XLA_FLAGS", "")
    env = dict(os.environ, XLA_FLAGS=f"{flags} --xla_force_host_platform_device_count=2")
    proc = subprocess.run([sys.executable, "-c", SCRIPT], env=env, capture_output=True,
                          text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert proc.stdout.split() == ["2", "11"]
