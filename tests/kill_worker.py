"""The train CLI on the toy ``PointEnv``, stopping at a chosen point to be killed there.

For ``tests/test_resume_logs.py``: ``$MJXWALK_TEST_PAUSE`` set to ``PHASE:N`` makes the process
stop at the N-th time (counted in this process) it reaches ``PHASE``, create the file named by
``$MJXWALK_TEST_PAUSED`` and sleep until the test kills it. Pausing where the test asks, rather
than killing after a guessed delay, keeps the test deterministic on a loaded machine. The phases,
in the order a chunk reaches them:

* ``metrics``: the chunk's ``metrics.jsonl`` row is written, nothing else of the chunk;
* ``logged``: its ``episodes.jsonl`` rows and its TensorBoard event are written too, and flushed;
* ``save``: inside a checkpoint save (every ``train.checkpoint_every`` chunks): its files are in
  orbax's temporary folder, which is not yet renamed to the step's folder (committed);
* ``saved``: the checkpoint is committed.

``compile`` (not among ``PHASES``: it comes once, before every chunk) pauses as the chunk's
compile starts, the run folder made and locked (``tests/test_signals.py``).

Without ``$MJXWALK_TEST_PAUSE`` it is a plain training run.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

from orbax.checkpoint._src.path import atomicity

from mjxwalk import checkpoint, host_loop, metrics_log, train
from mjxwalk.cli import run_main
from tests.testing_envs import PointEnv

PHASES = ("metrics", "logged", "save", "saved")
PAUSES = (*PHASES, "compile")


def _install(phase: str, count: int, marker: Path) -> None:
    seen = dict.fromkeys(PAUSES, 0)

    def reached(name: str, before_pause=lambda: None) -> None:
        seen[name] += 1
        if name == phase and seen[name] == count:
            before_pause()
            marker.write_text(f"{phase}:{count}\n")
            while True:  # until SIGKILL
                time.sleep(60)

    write = metrics_log.JsonlWriter.write

    def write_and_check(self, record):
        write(self, record)
        if self.path.name == "metrics.jsonl":
            reached("metrics")

    scalars = metrics_log.TensorBoardWriter.scalars

    def scalars_and_check(self, metrics, step):
        scalars(self, metrics, step)
        reached("logged", self.flush)

    save = checkpoint.Checkpoints.save

    def save_and_check(self, step, state, **kwargs):
        saved = save(self, step, state, **kwargs)
        if saved:
            reached("saved")
        return saved

    finalize = atomicity.AtomicRenameTemporaryPath.finalize

    async def finalize_and_check(self, *args, **kwargs):
        # Orbax finalizes the item folder inside the temporary step folder first, then renames
        # the step folder itself (named by its number) into place: pause before that rename.
        if self.get_final().name.isdigit():
            reached("save")
        return await finalize(self, *args, **kwargs)

    compile_chunk = host_loop.compile_chunk

    def pause_and_compile(trainer, state):
        reached("compile")
        return compile_chunk(trainer, state)

    host_loop.compile_chunk = pause_and_compile
    metrics_log.JsonlWriter.write = write_and_check
    metrics_log.TensorBoardWriter.scalars = scalars_and_check
    checkpoint.Checkpoints.save = save_and_check
    atomicity.AtomicRenameTemporaryPath.finalize = finalize_and_check


if __name__ == "__main__":
    pause = os.environ.get("MJXWALK_TEST_PAUSE")
    if pause:
        phase, count = pause.split(":")
        assert phase in PAUSES, phase
        _install(phase, int(count), Path(os.environ["MJXWALK_TEST_PAUSED"]))
    run_main(lambda: train.main(sys.argv[1:], make_env=PointEnv), "mjxwalk.train")
