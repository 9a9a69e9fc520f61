"""Training behaviour is pinned, and old checkpoints still restore for evaluation.

Three chunks of the tiny config (``tests/data/tiny.yaml``, seed 0), trained through the CLI, must
give parameters whose hash is ``PARAMS_SHA256``: the hash of the same run at commit 0d0c3c6,
before the refactor of issue 15, re-pinned once since for a guard that moves a few ulp (see
``PARAMS_SHA256``). A change that alters training by one bit fails here; a change meant to alter
it updates the hash (``python -m tests.test_refactor_invariance`` prints it) and says why.

``tests/data/ckpt_0d0c3c6`` is that run's folder as 0d0c3c6 wrote it (config and one lean
checkpoint, no replay memory or env states); evaluation must still restore it, to the hash it
had then (``OLD_PARAMS_SHA256``).
"""

from __future__ import annotations

import hashlib
import shutil
import sys
from pathlib import Path

import jax
import numpy as np

from mjxwalk import evaluation

from .conftest import REPO, train_cli

#: sha256 of the parameters after 3 chunks (12 updates), computed by ``params_sha256``.
#: Re-pinned for issue 19's non-finite guard, which also judges an update's result (new
#: parameters and optimiser state): the run skips nothing and its losses agree to 1e-7, but once
#: the keep-or-skip choice depends on the update's result XLA compiles the update differently, and
#: about 170 of the 12,097 parameters move by a few ulp (at most 1.5e-8). The hash at 0d0c3c6,
#: and up to that change, was 7d885e6248ae6096ac8bc5f52f627d023d61cb245559b0ee41288d384b8bc15b.
PARAMS_SHA256 = "743151fd680f388b9ba3855d8f5745b64c21c371595c441fd882083a5a25aa78"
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
    train_cli("--run-dir", str(run_dir), *FLAGS)


def test_three_chunks_train_the_pinned_parameters(tmp_path):
    run = tmp_path / "pinned"
    train(run)
    policy = restored(run)
    assert (policy.step, policy.updates) == (UPDATES, UPDATES)
    assert params_sha256(policy.params) == PARAMS_SHA256


def test_a_checkpoint_of_0d0c3c6_restores_for_evaluation(tmp_path):
    run = tmp_path / "old"
    shutil.copytree(OLD_RUN, run)  # orbax may write metadata next to what it reads
    policy = restored(run)
    assert (policy.step, policy.updates) == (UPDATES, UPDATES)
    assert params_sha256(policy.params) == OLD_PARAMS_SHA256


if __name__ == "__main__":
    # python -m tests.test_refactor_invariance [RUN_DIR]: trains the run and prints its hash
    out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path("/tmp/mjxwalk-pinned")
    if out.exists():
        shutil.rmtree(out)
    train(out)
    policy = restored(out)
    digest = params_sha256(policy.params)
    print(f"step {policy.step}, {policy.updates} updates, params sha256 {digest}")
