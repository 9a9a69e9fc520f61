"""The config's sections: every key a YAML file may hold, with its default and its checks.

Each section is a frozen dataclass whose ``validate`` raises ``ConfigError`` with a one-line
message naming the key; ``Config.validate`` runs them all, and ``mjxwalk.config.load`` runs it
before anything else happens.
"""

from __future__ import annotations

import dataclasses
import functools
import math
from xml.etree import ElementTree

from mjxwalk.atlas import CONTACT_SETS, SCENE_XML
from mjxwalk.errors import ConfigError
from mjxwalk.seeds import SEED_LIMIT, SEED_RANGE
from mjxwalk.sim_impl import IMPLS

PHASES = ("high_level", "mixed_level", "low_level")
#: What the keys that take a count or ``auto`` accept (``env.num_envs``, ``train.devices``,
#: ``train.replay_groups``), for their messages.
POSITIVE_OR_AUTO = "must be a positive integer or 'auto'"
#: The farthest goal ``env.goal_distance`` (and ``mjxwalk.evaluate --goal-distance``) may ask for.
GOAL_DISTANCE_MAX = 1000.0


@dataclasses.dataclass(frozen=True)
class SimConfig:
    """Physics settings."""

    contacts: str = "full"  # "full" (feet and fall geometry), "feet" or "none"
    joint_noise: float = 0.02  # rad, half-width of the start-pose jitter
    # The MJX implementation: "jax" (MJX's JAX code, any device) or "warp" (MJX-Warp, an NVIDIA
    # GPU with warp-lang; mjxwalk.sim_impl checks that when the config meets its device).
    impl: str = "jax"

    def validate(self, where: str) -> None:
        if self.contacts not in CONTACT_SETS:
            raise ConfigError(
                f"{where}.contacts must be one of {list(CONTACT_SETS)}, got {self.contacts!r}"
            )
        if self.impl not in IMPLS:
            raise ConfigError(f"{where}.impl must be one of {list(IMPLS)}, got {self.impl!r}")
        if not 0.0 <= self.joint_noise <= 0.5:
            raise ConfigError(
                f"{where}.joint_noise must be in [0, 0.5] rad, got {self.joint_noise}"
            )


#: What an increase or decrease applies to: the "measured" angle (Sec. 3.6.5), the previous servo
#: "target", or the "stand" pose (a bounded offset from it: the action picks stand - step, stand or
#: stand + step for each joint, so the target needs no memory of earlier actions).
COMMAND_BASES = ("measured", "target", "stand")
KEEP_TARGETS = ("hold", "measured")
ON_GOAL = ("end", "next")
OBSERVATION_FRAMES = ("world", "body")  # of the low-level state (``observe.in_body_frame``)


def _check_range(where: str, name: str, value: float, lo: float, hi: float, unit: str = "") -> None:
    if not lo <= value <= hi:
        raise ConfigError(f"{where}.{name} must be in [{lo}, {hi}]{unit}, got {value}")


def _check_positive(where: str, name: str, value: float, unit: str = "") -> None:
    if not value > 0:
        raise ConfigError(f"{where}.{name} must be > 0{unit}, got {value}")


@functools.cache
def scene_timestep() -> float:
    """The physics step (s) of the Atlas scene: ``scene.xml``'s ``<option timestep>``, which
    every model ``mjxwalk.atlas`` compiles has (the tests check it against the model)."""
    option = ElementTree.parse(SCENE_XML).getroot().find("option")
    return float(option.get("timestep"))


def whole_steps(where: str, period: float, dt: float) -> int:
    """The physics steps of ``dt`` in a command ``period``; a ``ConfigError`` (naming
    ``where.control_hz``) unless the period is a whole number of them."""
    substeps = round(period / dt)
    if substeps < 1 or not math.isclose(substeps * dt, period, rel_tol=1e-6):
        raise ConfigError(
            f"{where}.control_hz: the command period {period} s must be a whole number of"
            f" physics steps of {dt} s"
        )
    return substeps


@dataclasses.dataclass(frozen=True)
class EnvConfig:
    """The low-level environment (Sec. 3.6): commands, episodes, goals and the fall rule."""

    # Episodes stepped in parallel, or "auto": AUTO_NUM_ENVS[backend] (a batch a laptop CPU steps
    # in about a second per env step, and one that fills a GPU; see ``resolve``).
    num_envs: int | str = "auto"
    control_hz: float = 2.0  # action rate (Sec. 3.6.5); one env step lasts 1 / control_hz
    step_fraction: float = 0.05  # joint change per increase/decrease, of its range (Sec. 3.6.1)
    # The angle a change is applied to: the joint's "measured" angle (Sec. 3.6.5) or its previous
    # servo "target".
    command_base: str = "measured"
    # What a kept joint's target does: "hold" its previous target, or reset to the "measured"
    # angle (a variant that lets servo sag compound; benchmarks/RESULTS.md, section 4).
    keep_target: str = "hold"
    history: int = 10  # past actions in the state (Sec. 3.6.2)
    episode_seconds: float = 600.0  # time limit: the paper's 10-minute episode
    goal_square: float = 20.0  # m, side of the square goals are drawn on, centred on the start
    goal_min_distance: float = 1.0  # m, goals are at least this far from the start
    goal_radius: float = 0.5  # m, pelvis within this ground distance of the goal reaches it
    fall_pelvis_z: float = 0.6  # m, a pelvis below this height has fallen
    fall_tilt_deg: float = 60.0  # a torso tilted further than this from upright has fallen
    contact_height: float = 0.005  # m, a sole corner at or below this height touches the floor
    contact_force: float = 1.0  # N, a foot with more normal force than this is in contact
    # m: 0 draws goals on the goal_square (Sec. 4.2); > 0 puts every goal exactly this far from the
    # start, in a uniformly random direction (``mjxwalk.evaluate --goal-distance``).
    goal_distance: float = 0.0
    # Whether reaching the goal is terminal for the learner (no bootstrap, the paper's End
    # Control). False ends the episode all the same but bootstraps from where the robot stands,
    # as at a time limit: with a discount near 1 and positive per-step rewards, a terminal goal
    # is worth less than hovering next to it, so a learner would learn to avoid it.
    goal_terminal: bool = True
    # What reaching the goal does: "end" the episode (the paper's End Control; ``goal_terminal``
    # says how the learner sees it) or, beyond the paper, draw the "next" goal around the pelvis
    # and go on, so episodes last until a fall or the time limit. With "end" and goals a few
    # metres off, a policy that gets there in 5 s is never trained on walking longer, nor on
    # turning to a goal that appears beside or behind it mid-walk. Low level only; needs
    # ``goal_terminal`` false. The evaluation always ends a trial at its goal.
    on_goal: str = "end"
    # The frame of the low-level state's positions: "world" (the start on the floor is the
    # origin) or, beyond the paper, "body": the CoM, centre of pressure, support polygon and feet
    # seen from the pelvis along its heading, with the pelvis's tilt and velocity added (an IMU's
    # reading), so that the state does not change with where the robot is on the floor or which
    # way it faces. Low level only (``observe.in_body_frame``).
    observation_frame: str = "world"
    # m: beyond the paper, the state sees a goal at most this far away, along its true bearing
    # (0: as far as it is). The reward still pays the true approach. A policy trained on goals up
    # to 8.5 m met a 10 m goal as a state it had hardly seen and fell in its first 5 m (RESULTS
    # section 15); with a sight of 5 m, any farther goal reads as a 5 m goal until it is 5 m
    # away. Low level only.
    goal_sight: float = 0.0

    def validate(self, where: str) -> None:
        if self.num_envs != "auto" and (isinstance(self.num_envs, str) or self.num_envs < 1):
            raise ConfigError(f"{where}.num_envs {POSITIVE_OR_AUTO}, got {self.num_envs!r}")
        _check_range(where, "control_hz", self.control_hz, 0.1, 200.0, " Hz")
        _check_range(where, "step_fraction", self.step_fraction, 1e-4, 1.0)
        if self.command_base not in COMMAND_BASES:
            raise ConfigError(
                f"{where}.command_base must be one of {list(COMMAND_BASES)},"
                f" got {self.command_base!r}"
            )
        if self.keep_target not in KEEP_TARGETS:
            raise ConfigError(
                f"{where}.keep_target must be one of {list(KEEP_TARGETS)}, got {self.keep_target!r}"
            )
        if not 0 <= self.history <= 100:
            raise ConfigError(
                f"{where}.history must be in [0, 100] past actions, got {self.history}"
            )
        whole_steps(where, 1.0 / self.control_hz, scene_timestep())
        if self.episode_seconds < 1.0 / self.control_hz:
            raise ConfigError(
                f"{where}.episode_seconds must be at least one command period"
                f" ({1.0 / self.control_hz} s), got {self.episode_seconds}"
            )
        _check_positive(where, "goal_square", self.goal_square, " m")
        _check_range(
            where, "goal_min_distance", self.goal_min_distance, 0.0, 0.45 * self.goal_square, " m"
        )
        _check_positive(where, "goal_radius", self.goal_radius, " m")
        _check_range(where, "fall_pelvis_z", self.fall_pelvis_z, 0.0, 0.9, " m")
        _check_range(where, "fall_tilt_deg", self.fall_tilt_deg, 1.0, 180.0, " deg")
        _check_range(where, "contact_height", self.contact_height, 0.0, 0.05, " m")
        _check_range(where, "contact_force", self.contact_force, 0.0, 1000.0, " N")
        _check_range(where, "goal_distance", self.goal_distance, 0.0, GOAL_DISTANCE_MAX, " m")
        if 0 < self.goal_distance <= self.goal_radius:
            raise ConfigError(
                f"{where}.goal_distance ({self.goal_distance} m) must exceed goal_radius"
                f" ({self.goal_radius} m), or be 0 for goals on the square"
            )
        if self.on_goal not in ON_GOAL:
            raise ConfigError(
                f"{where}.on_goal must be one of {list(ON_GOAL)}, got {self.on_goal!r}"
            )
        if self.observation_frame not in OBSERVATION_FRAMES:
            raise ConfigError(
                f"{where}.observation_frame must be one of {list(OBSERVATION_FRAMES)},"
                f" got {self.observation_frame!r}"
            )
        _check_range(where, "goal_sight", self.goal_sight, 0.0, GOAL_DISTANCE_MAX, " m")
        if 0 < self.goal_sight <= self.goal_radius:
            raise ConfigError(
                f"{where}.goal_sight ({self.goal_sight} m) must exceed goal_radius"
                f" ({self.goal_radius} m), or be 0 to see the goal as far as it is"
            )
        if self.on_goal == "next" and self.goal_terminal:
            raise ConfigError(
                f"{where}.on_goal 'next' goes on past the goal, so it needs goal_terminal: false"
            )


@dataclasses.dataclass(frozen=True)
class RewardConfig:
    """The low-level reward (Sec. 3.6.6, Eq. 10-16); the defaults are the paper's values.

    Each term is clipped to its range (time [0, time_start], distance [-distance, distance],
    angle [angle / 2, angle], the others [0, weight]), so the best total is ``max_total``; a fall
    gets ``-max_total``, and the total is scaled by ``scale / max_total`` (Sec. 3.6.6: +-0.25).
    """

    time_start: float = 60.0  # Eq. 10: 60 - 0.1 t
    time_rate: float = 0.1  # per second of episode time
    distance: float = 15.0  # Eq. 11
    angle: float = 15.0  # Eq. 12
    gradual: float = 15.0  # Eq. 13: 15 - N
    stability: float = 15.0  # Eq. 14
    joint_angle: float = 15.0  # Eq. 15
    joint_torque: float = 15.0  # Eq. 16
    # Eq. 15 thresholds: a joint within this fraction of its range from either limit is penalised,
    # linearly from 0 at the threshold to 1 at the limit (threshold size = margin * range).
    angle_margin: float = 0.1
    # Eq. 16 thresholds: a torque above (1 - margin) of the effort limit is penalised, linearly
    # from 0 at the threshold to 1 at the limit.
    torque_margin: float = 0.2
    scale: float = 0.25  # the scaled reward spans [-scale, +scale]
    # Beyond the paper: pays the speed towards the goal at every control step, in [-progress,
    # progress], full at ``progress_speed`` m/s. 0 (the paper) leaves the term out altogether.
    progress: float = 0.0
    progress_speed: float = 0.5  # m/s towards the goal that earns the whole progress weight
    # Beyond the paper: an approach pays only as far as the pelvis faces the goal (times the
    # cosine of the goal's bearing, nothing from beside or behind); moving away costs in full.
    # Without it the walk config's policy backs and sidesteps towards goals behind it and falls
    # (benchmarks/RESULTS.md, section 10).
    progress_facing: bool = False

    #: The fields holding each term's best value (the time term's is its start value).
    TERM_MAXIMA = (
        "time_start",
        "distance",
        "angle",
        "gradual",
        "stability",
        "joint_angle",
        "joint_torque",
    )

    @property
    def term_maxima(self) -> tuple[str, ...]:
        """The fields of the terms this config uses: the paper's, and ``progress`` when its
        weight is positive."""
        return (*self.TERM_MAXIMA, "progress") if self.progress > 0 else self.TERM_MAXIMA

    @property
    def max_total(self) -> float:
        return sum(getattr(self, name) for name in self.term_maxima)

    def validate(self, where: str) -> None:
        for name in (*self.TERM_MAXIMA, "progress"):
            _check_range(where, name, getattr(self, name), 0.0, 1e4)
        _check_range(where, "progress_speed", self.progress_speed, 1e-3, 10.0, " m/s")
        _check_range(where, "time_rate", self.time_rate, 0.0, 1e3)
        _check_range(where, "angle_margin", self.angle_margin, 1e-3, 0.5)
        _check_range(where, "torque_margin", self.torque_margin, 1e-3, 1.0)
        _check_range(where, "scale", self.scale, 1e-6, 1e3)
        if self.max_total <= 0:
            raise ConfigError(f"{where}: the reward weights must not all be 0")
        if self.progress_facing and self.progress <= 0:
            raise ConfigError(f"{where}.progress_facing needs {where}.progress above 0")


ACTIVATIONS = ("relu", "tanh", "elu", "gelu", "swish")
OPTIMIZERS = ("sgd", "adam")
UPDATE_MODES = ("replay", "paper")
#: How the low level scores actions: the paper's Q(s, a) network with its "greedy" joint-by-joint
#: builder (Sec. 3.6.3), or a "factorised" one whose Q is the mean of per-joint utilities, so the
#: per-joint argmax is the exact argmax over all 3 ** 15 actions (DecQN).
VALUE_KINDS = ("greedy", "factorised")


@dataclasses.dataclass(frozen=True)
class AgentConfig:
    """The Q-network and its learning rule (Sec. 3.3.3, Eq. 5-7)."""

    hidden: tuple[int, ...] = (256, 256)  # widths of the hidden layers
    activation: str = "relu"  # of every hidden layer
    gamma: float = 0.5  # discount (the paper's value)
    l1: float = 0.0  # Eq. 5 weight penalties, over the weights (kernels), not the biases
    l2: float = 0.0  # as l1, for the squared weights
    optimizer: str = "sgd"  # plain SGD at learning_rate is Eq. 7; "adam" is optional
    learning_rate: float = 1e-3  # delta of Eq. 7
    grad_clip: float = 0.0  # global-norm clip; 0 turns it off
    # The acting parameters are a copy refreshed every this many updates: the vectorised form of
    # the paper reloading its network at each simulation cycle (Sec. 3.6.7).
    acting_refresh: int = 100
    # A separate target network for Q(s', .) in the TD target, refreshed every this many updates;
    # 0 means none: the target uses the current parameters, as the paper does.
    target_refresh: int = 0
    # Beyond the paper (each off by default):
    value: str = "greedy"  # how the low level scores actions (VALUE_KINDS)
    layer_norm: bool = False  # LayerNorm before every hidden activation
    # Double Q-learning: the online parameters choose the next action, the target ones score it.
    double_q: bool = False
    # n-step returns: sum n discounted rewards, then bootstrap with gamma ** n (cut at an episode's
    # end). 1 is the one-step target of Eq. 6.
    n_step: int = 1

    def validate(self, where: str) -> None:
        if not self.hidden or any(h < 1 for h in self.hidden):
            raise ConfigError(f"{where}.hidden must be a non-empty list of widths >= 1")
        if self.activation not in ACTIVATIONS:
            raise ConfigError(
                f"{where}.activation must be one of {list(ACTIVATIONS)}, got {self.activation!r}"
            )
        _check_range(where, "gamma", self.gamma, 0.0, 1.0)
        _check_range(where, "l1", self.l1, 0.0, 1.0)
        _check_range(where, "l2", self.l2, 0.0, 1.0)
        if self.optimizer not in OPTIMIZERS:
            raise ConfigError(
                f"{where}.optimizer must be one of {list(OPTIMIZERS)}, got {self.optimizer!r}"
            )
        _check_positive(where, "learning_rate", self.learning_rate)
        _check_range(where, "grad_clip", self.grad_clip, 0.0, 1e6)
        if self.acting_refresh < 1:
            raise ConfigError(f"{where}.acting_refresh must be >= 1, got {self.acting_refresh}")
        if self.target_refresh < 0:
            raise ConfigError(f"{where}.target_refresh must be >= 0, got {self.target_refresh}")
        if self.value not in VALUE_KINDS:
            raise ConfigError(
                f"{where}.value must be one of {list(VALUE_KINDS)}, got {self.value!r}"
            )
        if not 1 <= self.n_step <= 64:
            raise ConfigError(f"{where}.n_step must be in [1, 64], got {self.n_step}")


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    """The training loop: exploration, replay, and the host loop's budget and outputs."""

    total_updates: int = 200_000  # the budget; reaching it saves a checkpoint and exits
    # "replay": sample minibatches from a replay memory (Appendix A). "paper": no replay, one
    # update per transition in arrival order, as the paper's network service did (Sec. 3.3.3.1).
    mode: str = "replay"
    iterations_per_chunk: int = 50  # act-store-update iterations per jitted chunk
    updates_per_iteration: int = 1  # replay ratio: updates per batched env step
    minibatch: int = 256  # transitions per update, over all devices
    replay_capacity: int = 262_144  # transitions
    min_replay: int = 4096  # transitions stored before updates begin
    epsilon_start: float = 0.75  # the paper's run used 0.75 throughout (Sec. 3.6.4)
    epsilon_end: float = 0.75  # reached linearly after epsilon_decay_updates updates
    epsilon_decay_updates: int = 1  # updates from epsilon_start to epsilon_end
    checkpoint_every: int = 20  # chunks between checkpoints
    keep_checkpoints: int = 3  # the newest this many are kept; older ones are deleted
    save_replay: bool = True  # leave the replay memory out of checkpoints when false
    # Leave the env states out of checkpoints when false (about 67 KB per env: 275 MB at 4096);
    # a resumed run then starts every env on a fresh episode.
    save_env_state: bool = True
    episodes_per_chunk: int = 1000  # cap on episodes.jsonl lines per chunk (a uniform sample)
    # Devices the trainer spreads over (a "data" mesh axis): "auto" for every device JAX sees (all
    # local ones, or all of every host's after jax.distributed.initialize), or a count. The env
    # batch, the replay memory and minibatch are split over them; num_envs, minibatch and
    # replay_capacity must divide by the count. Results do not depend on it (mjxwalk.parallel).
    devices: int | str = "auto"
    # Env groups of the replay memory, each with its own ring (mjxwalk.agent.replay.GroupedReplay):
    # "auto" for gcd(num_envs, minibatch, replay_capacity), or a count dividing all three. The
    # device count must divide it. 1 is the single ring of before sharding.
    replay_groups: int | str = "auto"

    def validate(self, where: str) -> None:
        for name in (
            "total_updates",
            "iterations_per_chunk",
            "updates_per_iteration",
            "minibatch",
            "replay_capacity",
            "epsilon_decay_updates",
            "checkpoint_every",
            "keep_checkpoints",
            "episodes_per_chunk",
        ):
            if getattr(self, name) < 1:
                raise ConfigError(f"{where}.{name} must be >= 1, got {getattr(self, name)}")
        if self.mode not in UPDATE_MODES:
            raise ConfigError(
                f"{where}.mode must be one of {list(UPDATE_MODES)}, got {self.mode!r}"
            )
        if self.min_replay < 0:
            raise ConfigError(f"{where}.min_replay must be >= 0, got {self.min_replay}")
        if self.min_replay > self.replay_capacity:
            raise ConfigError(
                f"{where}.min_replay ({self.min_replay} transitions) must not exceed"
                f" replay_capacity ({self.replay_capacity} transitions)"
            )
        if self.mode == "replay" and self.minibatch > self.replay_capacity:
            # sampling with replacement would draw most rows twice or more, every update
            raise ConfigError(
                f"{where}.minibatch ({self.minibatch} transitions) must not exceed"
                f" replay_capacity ({self.replay_capacity} transitions)"
            )
        _check_range(where, "epsilon_start", self.epsilon_start, 0.0, 1.0)
        _check_range(where, "epsilon_end", self.epsilon_end, 0.0, 1.0)
        for name in ("devices", "replay_groups"):
            value = getattr(self, name)
            if value != "auto" and (isinstance(value, str) or value < 1):
                raise ConfigError(f"{where}.{name} {POSITIVE_OR_AUTO}, got {value!r}")
        if self.replay_groups != "auto" and self.mode == "replay":
            for name in ("minibatch", "replay_capacity"):
                if getattr(self, name) % self.replay_groups:
                    raise ConfigError(
                        f"{where}.replay_groups ({self.replay_groups}) must divide"
                        f" {where}.{name} ({getattr(self, name)})"
                    )


@dataclasses.dataclass(frozen=True)
class GaitConfig:
    """The step generator's gait (``mjxwalk.env.stepgen.GaitParams``): lengths in m, durations
    in s. The high and mixed levels execute their six actions with it."""

    step_length: float = 0.2  # forward step of actions 0-3
    step_height: float = 0.03  # swing foot clearance
    stance_width: float = 0.223  # ankle-to-ankle with the feet side by side (the stand pose's)
    turn_deg: float = 10.0  # heading change of the turns, actions 4 and 5 (Sec. 3.4.1)
    turn_creep_deg: float = 1.2  # planned this much less: the feet creep it in double support
    shift: float = 1.2  # the centre of mass moves over the stance foot
    lift: float = 0.2  # the swing foot rises
    swing: float = 0.4  # it moves at height
    place: float = 0.2  # it comes down
    shift_back: float = 1.2  # the centre of mass returns to between the feet

    def validate(self, where: str) -> None:
        _check_range(where, "step_length", self.step_length, 0.0, 0.6, " m")
        _check_range(where, "step_height", self.step_height, 0.0, 0.2, " m")
        _check_range(where, "stance_width", self.stance_width, 0.15, 0.4, " m")
        _check_range(where, "turn_deg", self.turn_deg, 0.0, 45.0, " deg")
        _check_range(where, "turn_creep_deg", self.turn_creep_deg, 0.0, 10.0, " deg")
        for name in ("shift", "lift", "swing", "place", "shift_back"):
            _check_range(where, name, getattr(self, name), 0.05, 10.0, " s")


EXPLORERS = ("epsilon", "annealing")


@dataclasses.dataclass(frozen=True)
class StepsConfig:
    """The high- and mixed-level phases (Sec. 3.4, 3.5): episodes of whole-step actions."""

    max_actions: int = 300  # time limit of an episode, in actions
    angle_threshold_deg: float = 10.0  # Sec. 3.4.5: above it the reward is the angle's decrease
    # Sec. 3.3.2.7 / 4.2: replace dangerous actions by the next-best safe one (counted either way)
    safe_mode: bool = False
    explorer: str = "epsilon"  # epsilon (train.epsilon_*) or annealing (Sec. 3.4.3, Eq. 8-9)
    anneal_iterations: int = 4  # random alternatives tried from the greedy action (Eq. 8)
    anneal_temperature_start: float = 1.0  # T of Eq. 9 at the first update
    anneal_temperature_end: float = 0.1  # T after anneal_decay_updates, cooling linearly
    anneal_decay_updates: int = 20000  # updates from the start temperature to the end one

    def validate(self, where: str) -> None:
        if not 1 <= self.max_actions <= 100_000:
            raise ConfigError(f"{where}.max_actions must be in [1, 100000], got {self.max_actions}")
        _check_range(where, "angle_threshold_deg", self.angle_threshold_deg, 0.0, 180.0, " deg")
        if self.explorer not in EXPLORERS:
            raise ConfigError(
                f"{where}.explorer must be one of {list(EXPLORERS)}, got {self.explorer!r}"
            )
        if not 1 <= self.anneal_iterations <= 1000:
            raise ConfigError(
                f"{where}.anneal_iterations must be in [1, 1000], got {self.anneal_iterations}"
            )
        _check_positive(where, "anneal_temperature_start", self.anneal_temperature_start)
        _check_positive(where, "anneal_temperature_end", self.anneal_temperature_end)
        if self.anneal_decay_updates < 1:
            raise ConfigError(
                f"{where}.anneal_decay_updates must be >= 1, got {self.anneal_decay_updates}"
            )


SHAPING_PER = ("episode", "step")


@dataclasses.dataclass(frozen=True)
class ShapingConfig:
    """Shaping (Sec. 3.6.4, ``mjxwalk.shaping``): step-generator demonstrations, converted to
    low-level actions, replace the network's action in some episodes or steps. Low level only."""

    enabled: bool = False  # shape some episodes (or steps) with demonstrations
    probability: float = 0.5  # chance that an episode (or a step, with per: step) is shaped
    per: str = "episode"  # episode: one coin per episode; step: one per step
    mutation: float = 0.05  # per-joint chance that a shaped action's choice is redrawn at random
    demos: int = 16  # demonstrations recorded, each toward its own goal
    demo_actions: int = 12  # step-generator actions per demonstration (6.4 s each)
    # where the demonstration set lives: empty for demos.npz in the run folder, recorded there
    # when missing; or the path of a file ``python -m mjxwalk.demos`` wrote for this config
    demo_file: str = ""

    def validate(self, where: str) -> None:
        _check_range(where, "probability", self.probability, 0.0, 1.0)
        _check_range(where, "mutation", self.mutation, 0.0, 1.0)
        if self.per not in SHAPING_PER:
            raise ConfigError(f"{where}.per must be one of {list(SHAPING_PER)}, got {self.per!r}")
        if not 1 <= self.demos <= 65536:
            raise ConfigError(f"{where}.demos must be in [1, 65536], got {self.demos}")
        if not 1 <= self.demo_actions <= 1000:
            raise ConfigError(f"{where}.demo_actions must be in [1, 1000], got {self.demo_actions}")


@dataclasses.dataclass(frozen=True)
class Config:
    """A whole run."""

    phase: str = "low_level"  # which of the paper's three phases to train (Sec. 3.4-3.6)
    seed: int = 0  # of every random draw: start poses, goals, exploration, parameters
    env: EnvConfig = dataclasses.field(default_factory=EnvConfig)
    reward: RewardConfig = dataclasses.field(default_factory=RewardConfig)
    sim: SimConfig = dataclasses.field(default_factory=SimConfig)
    agent: AgentConfig = dataclasses.field(default_factory=AgentConfig)
    train: TrainConfig = dataclasses.field(default_factory=TrainConfig)
    gait: GaitConfig = dataclasses.field(default_factory=GaitConfig)
    steps: StepsConfig = dataclasses.field(default_factory=StepsConfig)
    shaping: ShapingConfig = dataclasses.field(default_factory=ShapingConfig)

    def validate(self, where: str = "config") -> None:
        if self.phase not in PHASES:
            raise ConfigError(f"{where}.phase must be one of {list(PHASES)}, got {self.phase!r}")
        if not 0 <= self.seed < SEED_LIMIT:  # jax.random.PRNGKey takes a 32-bit seed
            raise ConfigError(f"{where}.seed must be in {SEED_RANGE}, got {self.seed}")
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            if dataclasses.is_dataclass(value):
                value.validate(f"{where}.{field.name}")
        if self.agent.value == "factorised" and self.phase != "low_level":
            raise ConfigError(
                f"{where}.agent.value: factorised is for the low level's per-joint actions"
                f" (phase is {self.phase})"
            )
        if self.agent.double_q and self.agent.target_refresh == 0:
            # without a target network both halves of the double estimate are the online
            # parameters: plain Q-learning under another name
            raise ConfigError(
                f"{where}.agent.double_q needs agent.target_refresh above 0 (a target network)"
            )
        if self.agent.n_step > 1 and self.train.mode != "replay":
            raise ConfigError(f"{where}.agent.n_step > 1 needs train.mode: replay")
        if self.env.observation_frame != "world" and self.phase != "low_level":
            raise ConfigError(
                f"{where}.env.observation_frame {self.env.observation_frame!r} is for the low"
                f" level only (phase is {self.phase})"
            )
        if self.env.goal_sight > 0 and self.phase != "low_level":
            raise ConfigError(
                f"{where}.env.goal_sight is for the low level only (phase is {self.phase})"
            )
        if self.env.on_goal != "end" and self.phase != "low_level":
            raise ConfigError(
                f"{where}.env.on_goal {self.env.on_goal!r} is for the low level only"
                f" (phase is {self.phase})"
            )
        if self.shaping.enabled and self.phase != "low_level":
            raise ConfigError(
                f"{where}.shaping.enabled is for the low level only (phase is {self.phase})"
            )
