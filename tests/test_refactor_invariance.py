"""Training behaviour is pinned, and old checkpoints still restore for evaluation.

Three chunks of the tiny config (``tests/data/tiny.yaml``, seed 0), trained through the CLI, must
give parameters whose hash is this machine type's entry of ``PINS``. A change that alters
training by one bit fails here; a change meant to alter it updates the hashes (``python -m
tests.test_refactor_invariance`` prints this machine's) and says why.

The bits of a CPU run depend on the processor, not only on the code and the versions, so the run
is pinned (``PINNED_ENV``): XLA's CPU code to AVX2 and FMA (``--xla_cpu_max_isa=AVX2``), and the
LAPACK kernels to OpenBLAS's Haswell ones (``OPENBLAS_CORETYPE``; jaxlib's CPU Cholesky and
triangular solves, which MJX's solver uses, are scipy's OpenBLAS, which otherwise picks its
kernels by the processor). Measured with this run on a 2-core Intel Xeon with AVX-512 (jax
0.9.2, scipy 1.17.1, OpenBLAS 0.3.30): unpinned 98e6acbb, ISA capped at AVX2 98e6acbb too (XLA
keeps to 256-bit vectors by default), capped at AVX (no FMA) 504f3d85, AVX2 with the Haswell
kernels (OpenBLAS picked its SkylakeX ones) 84ef261c, the same on one core as on two. So each pin
changes bits that the other leaves alone. They are not all there is: a 2-core AMD EPYC (AVX2 and
FMA, no AVX-512; jax 0.9.2, mujoco 4.2.0) gives 2476bcc1 under the same pins, and unpinned too,
although its ``tests.numerics_probe`` equals the Intel machine's. So the pin is a table
(``PINS``), one hash per processor vendor and probe, each measured on such a machine; the test
runs the probe under the same pins and compares the hash where the table has the machine's pair,
and elsewhere skips, saying why (as it does on a processor without AVX2 and FMA, which cannot run
the pinned code). A change that alters training by one bit fails on either machine type.

``tests/data/ckpt_0d0c3c6`` is a run folder as commit 0d0c3c6 wrote it (config and one lean
checkpoint, no replay memory or env states); evaluation must still restore it, to the hash it
had then (``OLD_PARAMS_SHA256``): reading needs no arithmetic, so that holds on any machine.
"""

from __future__ import annotations

import hashlib
import platform
import shutil
import sys
from pathlib import Path

import jax
import numpy as np
import pytest

from mjxwalk import evaluation

from .conftest import REPO, run_python, train_cli

#: sha256 of the parameters after 3 chunks (12 updates) under ``PINNED_ENV``, computed by
#: ``params_sha256``, by (processor vendor, ``tests.numerics_probe`` under ``PINNED_ENV``): the
#: machine types that measured them. Re-pinned for issue 34, when the run was first pinned to an
#: instruction set and LAPACK kernels: the earlier hash, 743151fd (and 7d885e62 before issue 19's
#: guard), was of whatever the machine that made it computed, and no other processor reproduced
#: it. ``python -m tests.test_refactor_invariance`` prints a machine's pair and hash.
PINNED_PROBE = "7c88f1300d9032da2cbf6fd509f98801ee07159bdfce299c762df29c1283e3b0"
#: a 2-core Intel Xeon with AVX-512 ("Intel(R) Xeon(R) Processor @ 2.00GHz")
INTEL_XEON = ("GenuineIntel", PINNED_PROBE)
#: a 2-core AMD EPYC with AVX2 and FMA, no AVX-512
AMD_EPYC = ("AuthenticAMD", PINNED_PROBE)
PINS = {
    INTEL_XEON: "84ef261c137dae80c4044a9dd1029e84ebb3db79618e6a968e7efed952cccacb",
    AMD_EPYC: "2476bcc1fc3bfdcc1969df9e97486c5344c399659906ee3f3663bde8327e3f40",
}
#: The environment of the pinned run and of the probe (it replaces any XLA_FLAGS of the caller,
#: which could change the code too).
PINNED_ENV = {"XLA_FLAGS": "--xla_cpu_max_isa=AVX2", "OPENBLAS_CORETYPE": "Haswell"}
#: The same run's hash as 0d0c3c6 trained and saved it: what its checkpoint must restore to.
OLD_PARAMS_SHA256 = "7d885e6248ae6096ac8bc5f52f627d023d61cb245559b0ee41288d384b8bc15b"
CHUNKS = 3
UPDATES = 12  # 3 chunks of 2 iterations x 2 updates (the memory is warm after the first step)
OLD_RUN = REPO / "tests" / "data" / "ckpt_0d0c3c6"
#: The run's flags: 12 updates, and a lean checkpoint (the training itself is the tiny config's).
FLAGS = (
    "--set",
    f"train.total_updates={UPDATES}",
    "--set",
    "train.save_replay=false",
    "--set",
    "train.save_env_state=false",
    "--set",
    "train.keep_checkpoints=1",
)
#: A cold compile of the pinned programs on a loaded 2-core CPU took up to 16 minutes.
TIMEOUT_S = 1800


def cpuinfo_field(name: str) -> str | None:
    """The first ``name`` line of ``/proc/cpuinfo`` (``flags``, ``vendor_id``), or None where
    it cannot be read."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                key, sep, value = line.partition(":")
                if sep and key.strip() == name:
                    return value.strip()
    except OSError:
        pass
    return None


def machine_type() -> tuple[str | None, str]:
    """This machine's key in ``PINS``: its processor vendor and ``tests.numerics_probe`` under
    ``PINNED_ENV``."""
    result = run_python("-m", "tests.numerics_probe", env=PINNED_ENV, timeout=TIMEOUT_S)
    assert result.returncode == 0, result.stderr[-3000:]
    return cpuinfo_field("vendor_id"), result.stdout.split()[-1]


def pinned_hash() -> tuple[str | None, str | None]:
    """This machine's pinned parameter hash (``PINS``), or None and why it has none."""
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return None, f"the pin is of x86-64 arithmetic; this machine is {platform.machine()}"
    flags = cpuinfo_field("flags")
    if flags is not None and not {"avx2", "fma"} <= set(flags.split()):
        return None, "this processor lacks AVX2 or FMA, so it cannot run the pinned code"
    machine = machine_type()
    if machine not in PINS:
        return None, (
            f"no pin was measured on a machine like this one (vendor {machine[0]},"
            f" tests.numerics_probe {machine[1][:8]}), so its training cannot be compared"
        )
    return PINS[machine], None


def params_sha256(params) -> str:
    """sha256 over every leaf of ``params`` in tree order: its path, dtype, shape and bytes."""
    digest = hashlib.sha256()
    for path, leaf in jax.tree_util.tree_flatten_with_path(params)[0]:
        array = np.ascontiguousarray(np.asarray(leaf))
        digest.update(jax.tree_util.keystr(path).encode())
        digest.update(f"{array.dtype}{array.shape}".encode())
        digest.update(array.tobytes())
    return digest.hexdigest()


def restored(run_dir: Path) -> evaluation.Policy:
    """The latest checkpoint of a run, restored the way ``mjxwalk.evaluate`` restores it."""
    cfg = evaluation.load_config(run_dir, jax.default_backend())
    return evaluation.load_policy(run_dir, cfg, None)


def train(run_dir: Path) -> None:
    train_cli("--run-dir", str(run_dir), *FLAGS, env=PINNED_ENV, timeout=TIMEOUT_S)


def test_three_chunks_train_the_pinned_parameters(tmp_path):
    expected, reason = pinned_hash()
    if expected is None:
        pytest.skip(reason)
    run = tmp_path / "pinned"
    train(run)
    policy = restored(run)
    assert (policy.step, policy.updates) == (UPDATES, UPDATES)
    assert params_sha256(policy.params) == expected


def test_a_checkpoint_of_0d0c3c6_restores_for_evaluation(tmp_path):
    run = tmp_path / "old"
    shutil.copytree(OLD_RUN, run)  # orbax may write metadata next to what it reads
    policy = restored(run)
    assert (policy.step, policy.updates) == (UPDATES, UPDATES)
    assert params_sha256(policy.params) == OLD_PARAMS_SHA256


if __name__ == "__main__":
    # python -m tests.test_refactor_invariance [RUN_DIR]: trains the pinned run and prints its
    # hash and the probe's, the two to pin
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("/tmp/mjxwalk-pinned")
    if out.exists():
        shutil.rmtree(out)
    train(out)
    policy = restored(out)
    digest = params_sha256(policy.params)
    vendor, probe = machine_type()
    print(
        f"step {policy.step}, {policy.updates} updates, params sha256 {digest},"
        f" vendor {vendor}, probe {probe}"
    )
