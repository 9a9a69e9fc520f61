"""A PPO run's saved policies, and the actor the evaluation steps them with.

A PPO run folder (``python -m mjxwalk.baselines.ppo``)::

    config.yaml        the resolved env config (the Q-learner's format: mjxwalk.evaluate reads it)
    ppo.yaml           the PPO hyper-parameters (``PPOSettings``)
    metrics.jsonl      one JSON object per training epoch
    policies.jsonl     one JSON object per saved policy: env steps, updates, training seconds
    policies/<env steps, 12 digits>/   Brax's own PPO checkpoint: the observation normaliser,
                       the policy and the value parameters, and ppo_network_config.json

Each policy folder is written by ``brax.training.agents.ppo.checkpoint.save`` (its network config
without the null initialisers Brax 0.14.2 cannot read back), so Brax's ``checkpoint.load_policy``
reads it too. ``PPOActor`` is what ``mjxwalk.evaluation`` needs of a
trainer (``env``, ``space``, ``act``): its greedy action is the policy's mean action (the mode
of Brax's tanh-normal, ``tanh`` of the mean), through the same continuous env.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import tempfile
from pathlib import Path

import jax
import jax.numpy as jnp
from brax.training import checkpoint as brax_checkpoint
from brax.training.agents.ppo import checkpoint as ppo_checkpoint
from brax.training.agents.ppo import networks as ppo_networks

from mjxwalk.baselines.continuous import ACTION_SIZE, ContinuousLowLevel
from mjxwalk.baselines.settings import PPOSettings
from mjxwalk.errors import UserError
from mjxwalk.policy import Acted

POLICIES = "policies"
POLICIES_LOG = "policies.jsonl"
NETWORK_CONFIG = "ppo_network_config.json"  # Brax's name for it


def network_factory(settings: PPOSettings):
    """Brax's PPO networks of ``settings``' widths (Brax's defaults otherwise)."""
    return functools.partial(
        ppo_networks.make_ppo_networks,
        policy_hidden_layer_sizes=tuple(settings.policy_hidden),
        value_hidden_layer_sizes=tuple(settings.value_hidden),
    )


def policy_dir(run_root: Path, env_steps: int) -> Path:
    """Where the policy after ``env_steps`` env steps lies (Brax's checkpoint naming)."""
    return Path(run_root) / POLICIES / f"{env_steps:012d}"


def save(run_root: Path, params, settings: PPOSettings, observation_size: int, record: dict):
    """Saves ``params`` (normaliser, policy, value) as ``record["env_steps"]``'s policy and
    appends ``record`` to ``policies.jsonl``. An existing policy folder is never replaced.

    Raises:
        UserError: That policy folder exists already.
    """
    env_steps = int(record["env_steps"])
    folder = policy_dir(run_root, env_steps)
    if folder.exists():
        raise UserError(f"{folder} exists already; it is not overwritten")
    config = ppo_checkpoint.network_config(
        observation_size=observation_size,
        action_size=ACTION_SIZE,
        normalize_observations=settings.normalize_observations,
        network_factory=network_factory(settings),
    )
    ppo_checkpoint.save(Path(run_root) / POLICIES, env_steps, params, config)
    _drop_null_initialisers(folder / NETWORK_CONFIG)
    with open(Path(run_root) / POLICIES_LOG, "a") as log:
        log.write(json.dumps({**record, "path": str(folder.relative_to(run_root))}) + "\n")


def _drop_null_initialisers(path: Path) -> None:
    """Brax 0.14.2 writes an initialiser it was not given (``mean_kernel_init_fn``) as null,
    which its own ``load_config`` cannot read back (it looks the name up); without the entry
    the network factory takes its default, None, as when it was saved."""
    config = json.loads(path.read_text())
    kwargs = config["network_factory_kwargs"]
    for name in [k for k, v in kwargs.items() if k.endswith("_init_fn") and v is None]:
        del kwargs[name]
    path.write_text(json.dumps(config))


def saved_records(run_root: Path) -> list[dict]:
    """The ``policies.jsonl`` records of a run, oldest first; [] when it has none.

    Raises:
        UserError: ``policies.jsonl`` is not one JSON object a line.
    """
    path = Path(run_root) / POLICIES_LOG
    if not path.is_file():
        return []
    records = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            raise UserError(f"{path} line {n} is not JSON") from None
        if not isinstance(record, dict) or not isinstance(record.get("env_steps"), int):
            raise UserError(f"{path} line {n} has no env_steps")
        records.append(record)
    return records


@dataclasses.dataclass(frozen=True)
class ContinuousSpace:
    """What the evaluation reads of an action space: one action is float32 (15,)."""

    dtype: type = jnp.float32
    shape: tuple[int, ...] = (ACTION_SIZE,)


class PPOActor:
    """A PPO policy acting greedily (its mean action) on a batch of ``ContinuousLowLevel``
    states: the trainer-like object ``mjxwalk.evaluation.make_rollout`` steps."""

    def __init__(self, env: ContinuousLowLevel, network):
        self.env = env
        self.space = ContinuousSpace()
        self._make_policy = ppo_networks.make_inference_fn(network)

    def mean_action(self, params, obs: jax.Array) -> jax.Array:
        """float32 (N, 15): the deterministic action for a batch of raw observations."""
        policy = self._make_policy(params, deterministic=True)
        action, _ = policy(jax.vmap(self.env.network_input)(obs), jax.random.PRNGKey(0))
        return action

    def act(self, params, env_state, key, updates, explore_on: bool = False) -> Acted:
        """The mean action; never exploration. ``key`` and ``updates`` are unused (the trainer's
        signature)."""
        del key, updates
        if explore_on:
            raise ValueError("a PPO actor only acts greedily here")
        action = self.mean_action(params, env_state.obs)
        n = action.shape[0]
        attempted = jax.vmap(self.env.dangerous)(env_state, action)
        no = jnp.zeros(n, bool)
        return Acted(action, no, attempted, no, no, jnp.zeros(n, jnp.float32))


def _network_config(path: Path):
    """Brax's network config of a saved policy, read by Brax (``load_config``) from a copy
    without null initialisers (``_drop_null_initialisers``), so that policies saved as Brax
    writes them read too; the file itself is left as it is."""
    with tempfile.TemporaryDirectory() as tmp:
        copy = Path(tmp) / NETWORK_CONFIG
        copy.write_text(path.read_text())
        _drop_null_initialisers(copy)
        return brax_checkpoint.load_config(copy)


@dataclasses.dataclass(frozen=True)
class Restored:
    """A restored policy: its actor, Brax's parameters and its record in policies.jsonl."""

    actor: PPOActor
    params: tuple
    record: dict


def load(run_root: Path, env: ContinuousLowLevel, env_steps: int | None = None) -> Restored:
    """The saved policy after ``env_steps`` env steps (the latest when None).

    Raises:
        UserError: No policy saved, no such one, or files that do not read as one.
    """
    records = saved_records(run_root)
    if not records:
        raise UserError(f"no PPO policy in {run_root} (no {POLICIES_LOG})")
    by_steps = {r["env_steps"]: r for r in records}
    if env_steps is not None and env_steps not in by_steps:
        raise UserError(
            f"no policy after {env_steps} env steps in {run_root}"
            f" (available: {', '.join(map(str, sorted(by_steps)))})"
        )
    record = by_steps[max(by_steps) if env_steps is None else env_steps]
    folder = policy_dir(run_root, record["env_steps"])
    try:
        config = _network_config(folder / NETWORK_CONFIG)
        params = ppo_checkpoint.load(folder)
        network = brax_checkpoint.get_network(config, ppo_networks.make_ppo_networks)
    except Exception as err:  # orbax and Brax raise many kinds for missing or damaged files
        raise UserError(f"cannot read the PPO policy {folder}: {type(err).__name__}") from None
    if config.observation_size != env.observation_size or config.action_size != ACTION_SIZE:
        raise UserError(
            f"the PPO policy {folder} takes {config.observation_size} observations and"
            f" {config.action_size} actions; the run's config has {env.observation_size} and"
            f" {ACTION_SIZE}"
        )
    return Restored(PPOActor(env, network), tuple(params), record)
