"""Saving and restoring the training state with orbax, with one-line errors for the user.

``Checkpoints`` stores any pytree of arrays (flax struct dataclasses, dicts, tuples) with leaves
of any dtype, PRNG keys included (raw ``uint32`` keys, or typed keys, which orbax records as
such). A restored state is bit-identical to the saved one, dtypes included; every array leaf comes
back as a ``jax.Array`` on the default device and Python scalars as Python scalars.

``save_state``, ``restore_state`` and ``restore_policy`` apply it to the trainer's
``TrainState``: lean checkpoints (without the replay memory or the env states, as the config
says), any device count on either side, and the parameters alone for evaluation (into the
config's ``mjxwalk.policy.GreedyPolicy``, with no ``TrainState`` built);
``save_policy`` writes those alone (a shipped policy, ``mjxwalk.export``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import TYPE_CHECKING, Any

import jax
import jax.numpy as jnp
import numpy as np
import orbax.checkpoint as ocp

from mjxwalk import parallel
from mjxwalk.errors import UserError
from mjxwalk.orbax_quiet import quiet_absl, quiet_reads

if TYPE_CHECKING:  # annotations only: the trainer imports this module
    from mjxwalk.config import Config
    from mjxwalk.trainer import Trainer, TrainState

# Orbax keeps a single saved item in this sub-folder of each step's folder.
_ITEM = "default"
_REASON_CHARS = 160
_TENSORSTORE_READ = re.compile(r'(?P<code>[A-Z_]+): .*?Error reading "(?P<array>[^"]+?)/\.z')


class Checkpoints:
    """The checkpoints of one run: one folder per saved step, keeping the newest ``keep``.

    Args:
        directory: Where the step folders live (created unless ``read_only``).
        keep: How many of the newest checkpoints to keep; older ones are deleted after each save.
        read_only: Only restore (evaluation, playback): a missing folder is an error rather than
            created, and ``save`` refuses.
    """

    def __init__(self, directory: str | Path, keep: int = 3, *, read_only: bool = False):
        if keep < 1:
            raise ValueError(f"keep must be >= 1, got {keep}")
        multiprocessing = ocp.options.MultiprocessingOptions()
        if jax.process_count() > 1:
            # In a multi-host run each process has a manager of its own: process 0 alone saves
            # (the state gathered to it, save_state), and every process restores
            # its own shards; no manager waits on another process.
            me = jax.process_index()
            multiprocessing = ocp.options.MultiprocessingOptions(
                primary_host=me, active_processes={me}
            )
            read_only = read_only or me != 0
        # Orbax resolves paths itself; an absolute one keeps messages unambiguous.
        self.directory = Path(directory).absolute()
        self.read_only = read_only
        if read_only and not self.directory.is_dir():
            raise UserError(f"no checkpoints in {self.directory} (no such folder)")
        # orbax logs warnings on opening read-only, and on every step folder without its
        # metadata file (which restore reports in one line)
        with quiet_absl():
            options = ocp.CheckpointManagerOptions(
                max_to_keep=None if read_only else keep,
                create=not read_only,
                read_only=read_only,
                multiprocessing_options=multiprocessing,
            )
            # The handler is named so that a fresh manager can read a step's metadata (shapes,
            # dtypes) before restoring; without it orbax only learns the item type from the save.
            self._manager = ocp.CheckpointManager(
                self.directory, options=options, item_handlers=ocp.StandardCheckpointHandler()
            )

    def save(self, step: int, state: Any, *, wait: bool = True) -> bool:
        """Saves ``state`` as checkpoint ``step`` and drops the oldest beyond ``keep``.

        Saving a step that is already saved is skipped and returns False: a step's checkpoint is
        written once and never replaced, because replacing means deleting first, and a crash in
        between would lose it (a trainer that saves on a schedule and again on exit may well hit
        the same step twice, from the same state).

        Args:
            step: The training step (number of updates) the state belongs to.
            state: The pytree to save.
            wait: Block until the files are written. With False, only the copy of the arrays off
                the device happens now; the writing goes on in the background, and the next
                ``save``, ``restore`` or ``close`` waits for it.

        Returns:
            Whether a checkpoint was written.

        Raises:
            UserError: The checkpoints are read-only, or ``step`` is older than the newest
                checkpoint (orbax would silently drop it, losing the training since).
            ValueError: ``state`` has an array with no elements, which orbax cannot save.
        """
        step = int(step)
        if self.read_only:
            raise UserError(f"cannot save checkpoint {step}: {self.directory} was opened read-only")
        latest = self.latest_step()
        if latest is not None and step <= latest:
            if step in self.all_steps():
                return False
            raise UserError(
                f"cannot save checkpoint {step} in {self.directory}: it already holds the newer "
                f"checkpoint {latest}; resume from the latest one or use a new run folder"
            )
        _check_savable(state)
        saved = self._manager.save(step, args=ocp.args.StandardSave(state))
        if wait:
            self._manager.wait_until_finished()
        return bool(saved)

    def latest_step(self) -> int | None:
        """The newest saved step, or None when there is none."""
        with quiet_absl():
            return self._manager.latest_step()

    def all_steps(self) -> list[int]:
        """The saved steps, oldest first."""
        with quiet_absl():
            return sorted(self._manager.all_steps())

    def stored_layout(self, step: int) -> Any:
        """The tree checkpoint ``step`` holds, with a ``jax.ShapeDtypeStruct`` per array, read
        from its metadata alone: a template to restore it by without knowing its config.

        Raises:
            UserError: ``step`` is not saved, or its metadata cannot be read.
        """
        steps = self.all_steps()
        if step not in steps:
            available = ", ".join(map(str, steps)) or "none"
            raise UserError(
                f"checkpoint step {step} not found in {self.directory} (available: {available})"
            )
        with quiet_reads() as quiet:
            try:
                metadata = self._manager.item_metadata(step)
            except Exception as err:  # noqa: BLE001 - orbax raises bare Exception too
                quiet.failed()
                metadata, reason = None, _short_reason(err)
            else:
                reason = "it has no metadata"
        if metadata is None:
            raise UserError(f"checkpoint {step} in {self.directory} cannot be read: {reason}")
        return jax.tree.map(
            lambda leaf: jax.ShapeDtypeStruct(tuple(leaf.shape), leaf.dtype),
            _stored_tree(metadata),
            is_leaf=lambda leaf: hasattr(leaf, "shape") and hasattr(leaf, "dtype"),
        )

    def restore(
        self,
        template: Any,
        step: int | None = None,
        *,
        partial: bool = False,
        resuming: bool = False,
    ) -> Any:
        """Reads a checkpoint back into the structure of ``template``.

        This is the one place where orbax and tensorstore read a checkpoint: every exception
        they raise while reading becomes a one-line ``UserError``, and the noise of the reads a
        failure abandons (absl and asyncio log records, unraisable errors, unawaited
        coroutines) is dropped. A checkpoint whose files cannot be read (damaged, truncated, an
        empty step folder left by a crash) is reported with the newest older one that can: the
        choice of falling back stays the user's, since the run folder is never changed here.

        Args:
            template: A pytree like the saved one: real arrays (e.g. a freshly initialised state)
                or ``jax.ShapeDtypeStruct`` leaves (e.g. from ``jax.eval_shape``). Only its
                structure, shapes and dtypes are used.
            step: The step to restore; the newest when None.
            partial: Read only the leaves ``template`` has (leaves it sets to None, or leaves
                out, are skipped): evaluation reads the parameters without the replay memory
                and the env states, which may no longer fit a changed model.
            resuming: Word the fallback for ``train --resume`` (move the unreadable step aside)
                rather than for ``evaluate`` (``--step N``).

        Returns:
            The restored pytree.

        Raises:
            UserError: There are no checkpoints, ``step`` is not among them, or the checkpoint
                cannot be read into ``template`` (damaged files, another structure, shape or
                dtype).
        """
        self._manager.wait_until_finished()
        steps = self.all_steps()
        if not steps:
            raise UserError(f"no checkpoints in {self.directory}")
        if step is None:
            step = steps[-1]
        elif step not in steps:
            raise UserError(
                f"checkpoint step {step} not found in {self.directory} "
                f"(available: {', '.join(map(str, steps))})"
            )
        abstract = jax.tree.map(_abstract_leaf, template)
        restored, problem, damaged = self._read(step, template, abstract, partial)
        if problem is None:
            return restored
        if damaged:
            older = [s for s in steps if s < step]
            problem += "; " + self._fallback(step, older, template, abstract, partial, resuming)
        raise UserError(f"checkpoint {step} in {self.directory} cannot be restored: {problem}")

    def _read(
        self, step: int, template: Any, abstract: Any, partial: bool
    ) -> tuple[Any, str | None, bool]:
        """``(restored, None, False)``, or ``(None, why not, damaged)``: ``damaged`` when the
        files cannot be read, rather than holding another layout than ``template``'s."""
        item = self.directory / str(step) / _ITEM
        # Orbax's own message for a missing item folder talks about Composite arguments.
        if not item.is_dir():
            if not any((self.directory / str(step)).iterdir()):
                return None, "its step folder is empty (a save that never finished)", True
            return None, f"its data folder {_ITEM}/ is missing", True
        with quiet_reads() as quiet:
            try:
                # Comparing against the stored metadata first names the leaf that differs, and
                # keeps orbax from starting reads it would abandon.
                metadata = self._manager.item_metadata(step)
                if metadata is not None:
                    problem = _layout_problem(_stored_tree(metadata), template, partial=partial)
                    if problem is not None:
                        return None, problem, False
                if partial:
                    return self._restore_partial(step, abstract), None, False
                restored = self._manager.restore(step, args=ocp.args.StandardRestore(abstract))
                return restored, None, False
            except Exception as err:  # noqa: BLE001 - orbax raises bare Exception too
                # Anything orbax or tensorstore raise while reading is the checkpoint's fault:
                # JSON and tensorstore read errors are ValueErrors, missing files OSErrors, a
                # structure that does not match ValueError or KeyError, and some orbax paths
                # raise a bare Exception.
                quiet.failed()
                return None, _short_reason(err), True

    def _fallback(
        self,
        broken: int,
        older: list[int],
        template: Any,
        abstract: Any,
        partial: bool,
        resuming: bool,
    ) -> str:
        """What the user can do instead: the newest of ``older`` that reads, or that none does."""
        for step in reversed(older):
            if self._read(step, template, abstract, partial)[1] is None:
                if resuming:
                    aside = self.directory / str(broken)
                    return (
                        f"the newest readable checkpoint is {step}: move {aside} out of the"
                        f" run folder to resume from it"
                    )
                return f"the newest readable checkpoint is {step} (--step {step} reads it)"
        if not older:
            return "there is no older checkpoint"
        return f"no older checkpoint ({', '.join(map(str, older))}) is readable either"

    def _restore_partial(self, step: int, abstract: Any) -> Any:
        # The standard handler restores whole trees only; the PyTree handler reads the same
        # files and can skip the leaves the template leaves out.
        manager = ocp.CheckpointManager(
            self.directory,
            options=ocp.CheckpointManagerOptions(read_only=True),
            item_handlers=ocp.PyTreeCheckpointHandler(),
        )
        try:
            restore_args = ocp.checkpoint_utils.construct_restore_args(abstract)
            return manager.restore(
                step,
                args=ocp.args.PyTreeRestore(
                    abstract, restore_args=restore_args, partial_restore=True
                ),
            )
        finally:
            manager.close()

    def close(self) -> None:
        """Waits for any background write and releases orbax's threads."""
        self._manager.wait_until_finished()
        self._manager.close()

    def __enter__(self) -> Checkpoints:
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()


# --- the training state ---------------------------------------------------------------------


def _strip_empty(tree):
    """Orbax cannot store arrays with no elements (MJX data has several): drop them."""
    return jax.tree.map(lambda x: None if np.prod(x.shape) == 0 else x, tree)


def _fill_empty(stripped, template):
    """Puts back the empty arrays ``_strip_empty`` dropped, from the abstract state (with its
    sharding, where it has one)."""
    leaves, treedef = jax.tree.flatten(template)
    kept = iter(jax.tree.leaves(stripped))

    def empty(leaf):
        sharding = getattr(leaf, "sharding", None)
        make = lambda: jnp.zeros(leaf.shape, leaf.dtype)  # noqa: E731
        return jax.jit(make, out_shardings=sharding)() if sharding is not None else make()

    out = [empty(leaf) if np.prod(leaf.shape) == 0 else next(kept) for leaf in leaves]
    return treedef.unflatten(out)


def _lean(state, cfg: Config):
    """``state`` without the parts the config leaves out of checkpoints."""
    if not cfg.train.save_replay:
        state = state.replace(replay=None)
    if not cfg.train.save_env_state:
        # the n-step window holds the envs' last steps: it goes with them
        state = state.replace(env=None, window=None)
    return state


def save_state(ckpts, state: TrainState, cfg: Config) -> None:
    """Saves the state under its update count, without the replay memory when
    ``train.save_replay`` is false (a resumed run refills it) and without the env states when
    ``train.save_env_state`` is false (a resumed run starts fresh episodes).

    The arrays are saved whole, whatever the device count, so any device count can restore them
    (``restore_state`` re-shards them). In a multi-host run every process must call this (the
    sharded arrays are gathered first), and only process 0 writes."""
    lean = parallel.to_host(_strip_empty(_lean(state, cfg)))
    if parallel.is_writer():
        ckpts.save(int(state.updates), lean)


def restore_state(
    ckpts, abstract: TrainState, trainer: Trainer, cfg: Config, step=None, *, refill=True
):
    """The state of checkpoint ``step`` (the latest when None), shaped like ``abstract``.

    With ``abstract`` from ``Trainer.abstract_state`` each array is read straight into this
    trainer's sharding (orbax reads each device's slice), so a checkpoint written on any device
    count resumes on any other that divides the batch sizes.

    With ``refill`` false, the parts the config leaves out of checkpoints stay None (evaluation
    needs only the parameters, and a fresh replay memory and env batch cost memory and a compile).

    A checkpoint that cannot be read is a ``UserError`` worded for ``train --resume``: it names
    the newest older checkpoint that reads, and the step folder to move aside to resume from it.
    """
    template = _lean(abstract, cfg)
    restored = _fill_empty(ckpts.restore(_strip_empty(template), step, resuming=True), template)
    if not refill or (cfg.train.save_replay and cfg.train.save_env_state):
        return restored
    # The left-out parts come from a fresh init; its key is derived from the restored one, so a
    # resumed run's new episodes differ from the first run's.
    fresh = trainer.jit_init()(jax.random.fold_in(restored.key, 1))
    if not cfg.train.save_replay:
        restored = restored.replace(replay=fresh.replay)
    if not cfg.train.save_env_state:
        restored = restored.replace(env=fresh.env, window=fresh.window)
    return restored


#: The fields of a ``TrainState`` that a policy is: the parameters and the counters that say how
#: much training made them; not the acting and target copies, the optimiser state, the replay
#: memory, the env states, the key or the coverage map.
POLICY_FIELDS = ("params", "updates", "env_steps", "episodes")


def policy_tree(state) -> dict:
    """The ``POLICY_FIELDS`` of ``state`` (a ``TrainState``, or a checkpoint's tree as a dict),
    by name: what a policy checkpoint stores."""
    if isinstance(state, dict):
        return {name: state[name] for name in POLICY_FIELDS if name in state}
    return {name: getattr(state, name) for name in POLICY_FIELDS}


def read_policy(ckpts, step: int) -> dict:
    """The ``POLICY_FIELDS`` of checkpoint ``step``, a training or a policy checkpoint, read by
    its own layout (no config or trainer needed): what ``mjxwalk.export`` ships."""
    return ckpts.restore(policy_tree(ckpts.stored_layout(step)), step, partial=True)


def save_policy(ckpts, step: int, policy: dict) -> None:
    """Saves ``policy`` (``read_policy``'s fields) as checkpoint ``step``: a few MB where a
    training checkpoint also holds the optimiser state, two more copies of the parameters and,
    usually, the replay memory and the env states. ``restore_policy`` reads it as it reads a
    training checkpoint."""
    ckpts.save(step, parallel.to_host(policy_tree(policy)))


def restore_policy(ckpts, abstract_params: Any, step: int) -> dict:
    """The ``POLICY_FIELDS`` of checkpoint ``step``: the parameters shaped like
    ``abstract_params`` (the config's network, ``GreedyPolicy.abstract_params``: a checkpoint of
    another network is refused), the counters as stored. What evaluation needs: a training
    checkpoint and a policy checkpoint (``save_policy``) read alike, and only these leaves are
    read, so a model change that alters the env state's layout does not matter either."""
    template = {"params": abstract_params, **COUNTERS}
    return ckpts.restore(_strip_empty(template), step, partial=True)


#: The counters among the ``POLICY_FIELDS``, as ``Trainer.init`` makes them (a (high, low)
#: uint32 pair for each 64-bit count): ``restore_policy``'s template for them, which
#: ``tests/test_policy.py`` keeps equal to the trainer's.
COUNTERS = {
    "updates": jax.ShapeDtypeStruct((), jnp.int32),
    "env_steps": jax.ShapeDtypeStruct((2,), jnp.uint32),
    "episodes": jax.ShapeDtypeStruct((2,), jnp.uint32),
}


# --- orbax helpers ---------------------------------------------------------------------------


def _check_savable(state: Any) -> None:
    """Refuses what orbax cannot save before it starts, so no half-written step is left behind.

    Raises:
        ValueError: A leaf is an array with no elements (orbax refuses those).
    """
    leaves, _ = jax.tree_util.tree_flatten_with_path(state)
    empty = [jax.tree_util.keystr(path) for path, leaf in leaves if getattr(leaf, "size", 1) == 0]
    if empty:
        raise ValueError(f"cannot checkpoint arrays with no elements: {', '.join(empty)}")


def _stored_tree(metadata: Any) -> Any:
    """The tree of per-leaf metadata (shape, dtype) inside orbax's item metadata."""
    return getattr(metadata, "tree", metadata)


def _leaf_name(path: tuple) -> str:
    """A leaf's dotted name, as orbax names it on disk (``inner.weights``, ``buffers.pair.0``)."""
    parts = []
    for key in path:
        for attribute in ("name", "key", "idx"):  # GetAttrKey, DictKey, SequenceKey
            if hasattr(key, attribute):
                parts.append(str(getattr(key, attribute)))
                break
        else:
            parts.append(str(key))
    return ".".join(parts)


def _leaf_layout(leaf: Any) -> str | None:
    """``dtype[shape]`` as stored, or None for a Python scalar (stored without an array dtype)."""
    if isinstance(leaf, bool | int | float | complex):
        return None
    shape, dtype = tuple(leaf.shape), leaf.dtype
    if jax.dtypes.issubdtype(dtype, jax.dtypes.prng_key):
        # Typed keys are stored as their raw uint32 data.
        raw = jax.eval_shape(jax.random.key_data, jax.ShapeDtypeStruct(shape, dtype))
        shape, dtype = raw.shape, raw.dtype
    return f"{np.dtype(dtype).name}[{','.join(map(str, shape))}]"


def _layout_problem(stored: Any, template: Any, partial: bool = False) -> str | None:
    """How the stored tree and the template differ in leaves, shapes or dtypes; None if not.
    With ``partial``, stored leaves the template does not have are no difference."""
    stored_leaves = dict(
        (_leaf_name(path), leaf) for path, leaf in jax.tree_util.tree_flatten_with_path(stored)[0]
    )
    wanted = dict(
        (_leaf_name(path), leaf) for path, leaf in jax.tree_util.tree_flatten_with_path(template)[0]
    )
    problems = [f"{name} is missing from it" for name in sorted(set(wanted) - set(stored_leaves))]
    if not partial:
        problems += [
            f"it holds {name}, which the state does not have"
            for name in sorted(set(stored_leaves) - set(wanted))
        ]
    for name in sorted(set(wanted) & set(stored_leaves)):
        want = _leaf_layout(wanted[name])
        have = None if want is None else _leaf_layout(stored_leaves[name])
        if want != have:
            problems.append(f"{name} is {have} in it but {want} in the state")
    if not problems:
        return None
    more = f" (and {len(problems) - 1} more differences)" if len(problems) > 1 else ""
    return problems[0] + more


def _abstract_leaf(leaf: Any) -> Any:
    """A leaf as orbax's restore template: shape, dtype and a device for every array.

    Without a sharding orbax would hand back numpy arrays, so abstract leaves without one are
    placed on the default device.
    """
    abstract = ocp.utils.to_shape_dtype_struct(leaf)
    if isinstance(abstract, jax.ShapeDtypeStruct) and abstract.sharding is None:
        device = jax.sharding.SingleDeviceSharding(jax.devices()[0])
        abstract = jax.ShapeDtypeStruct(abstract.shape, abstract.dtype, sharding=device)
    return abstract


def _short_reason(err: BaseException) -> str:
    """The first line of an error, without tensorstore's spec dump, cut to a readable length."""
    lines = [line.strip() for line in str(err).splitlines() if line.strip()]
    text = lines[0] if lines else ""
    if text.endswith(":") and len(lines) > 1:
        # "... tree structures do not match:" says which key only on the next line.
        text = f"{text} {lines[1]}"
    text = text.split(" [tensorstore_spec", 1)[0]
    read = _TENSORSTORE_READ.match(text)
    if read:
        # 'CODE: Error opening "zarr" driver: Error reading "<array>/.zarray" in OCDBT database
        # at local file "...": [Error reading ... of local file "...": ]<what went wrong>'
        detail = re.split(r'local file "[^"]*": ', text)[-1]
        # its first clause: "Error decoding b-tree node", not the bytes it expected
        detail = _cut(re.split(r"[:;] ", detail, maxsplit=1)[0], _REASON_CHARS // 2)
        return f"{read['array']} cannot be read ({read['code']}: {detail})"
    return _cut(text, _REASON_CHARS) if text else type(err).__name__


def _cut(text: str, limit: int) -> str:
    """``text``, or its first ``limit`` characters ending in "..." when it is longer."""
    return text if len(text) <= limit else text[: limit - 3] + "..."
