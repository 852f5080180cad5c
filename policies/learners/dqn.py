"""MADRL-SA and DRL-SA (thesis ch. 3, Algorithm 1), and MADQN (the ch. 4 baseline): one DQN
per UAV, cost-minimising.

Each UAV i has a Q network Q_i(s, a) (its own, or one shared with a UAV id input) estimating
the discounted cost of taking a = (sensor, modulation, speed) (MADQN: sensor, heading, speed)
in its state s (its uasnet-obs/1 features, which include the visit records delta = t - TVR
as the time since any UAV last visited each sensor), a target network copied from it every
`target_update_every` updates, and its own replay memory. The UAVs act epsilon-greedily
(argmin Q) every frame and learn from the team's cost or their own (`cost_signal`).

- `madrl_sa_thesis` is Algorithm 1 as written: a flat Q head over J+1 x M x L joint actions,
  2 hidden layers of 400 and 300 ReLU units, lr 1e-3, discount 0.99, batch 100, squared TD
  error, epsilon 0.05, one update per frame, one world at a time.
- `madrl_sa` (the default) is the same family with each change a switch of DqnConfig: the
  per-sensor network with each sensor's row valued as Q(j) + Q(j, m) + Q(j, l) (`head:
  additive`), each UAV's own cost, masking unreachable sensors when acting and in the
  TD target, never scheduling nobody while a sensor is in range, double DQN, 3-step returns,
  decaying epsilon, B worlds stepped at once, and parameter sharing: one network for every
  UAV with a one-hot UAV id in its input (each UAV still acts on its own state and learns
  from its own cost). The thesis' flat head (one value per joint action) and a factored
  (branching) head Q = Q_sensor + Q_modulation + Q_speed for the whole field are switches
  too (docs/results.md, the ablation).
- `drl_sa` is the thesis' single-agent baseline: the same DQN with the visit records removed
  from its input and one network per UAV, so each UAV learns as if alone.
- `madqn` is the thesis' ch. 4 baseline on the AoI problem, "each agent running DQN
  cooperate to reduce average AoI following circular trajectories", i.e. trajectory planning
  in a discrete space: the same learner with the action (sensor, heading, speed), the motion
  one of `motion_headings` compass headings at one of the `motion_speeds` fractions of v_max
  (a closed loop is flown as a polygon of such legs: at 8 headings, turning by one heading a
  frame flies an octagon). The cost is the frame's mean AoI ('team') or, 'local', minus the
  AoI the UAV's own delivery took off it (policies.learners.aoi_credit, MF-HPPO's 'own').
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from policies.envs.vector import UasnetVectorEnv
from policies.learners.aoi_credit import own_aoi_credit, sensor_aoi_s
from policies.learners.networks import AgentMLPs, SensorQNets
from policies.learners.replay import FrameReplay
from policies.runtime.features import OWN_FEATURES, PER_SENSOR_FEATURES, feature_size
from scenarios.schema import Problem, Scenario
from sitl.model.world import FADED

LEARNER_STREAM = 0x5EED_D0E5
"""Second entropy word of the learner's numpy stream (exploration, replay sampling)."""
VISIT_BLOCK = 10
"""Index of the visit-record block among uasnet-obs/1's per-sensor blocks."""
MASKED = 1e9
"""Cost added to an unreachable sensor's Q (finite, so exported logits stay finite)."""


def doc(text: str, *, neutral: Any = None, **kwargs: Any) -> Any:
    """A documented config field. `neutral`, for a field added after training runs were made:
    the value at which the field reproduces the code before it. A field at its neutral value
    is left out of the config hash, and a run folder written before the field existed reads
    it as that value (policies.learners.runs), so those runs still resume and export."""
    metadata = {"doc": text} if neutral is None else {"doc": text, "neutral": neutral}
    return field(metadata=metadata, **kwargs)


def neutral_values(config_type: type) -> dict[str, Any]:
    """The fields of a config dataclass that declare a neutral value (`doc`), and the value."""
    return {f.name: f.metadata["neutral"] for f in fields(config_type) if "neutral" in f.metadata}


def config_docs(config_type: type) -> dict[str, str]:
    """Each field of a config dataclass built with `doc`, and its doc."""
    return {f.name: f.metadata.get("doc", "") for f in fields(config_type)}


@dataclass(frozen=True)
class DqnConfig:
    """The MADRL-SA family's settings; every field is documented and can be set from
    `uasnet train --config FILE.yaml`."""

    cost_signal: str = doc(
        "What each UAV learns to minimise: 'team' (the frame's packet loss or mean AoI, the "
        "same for all, thesis) or 'local' (packet loss: its own failed transmissions plus the "
        "overflow at the sensors in its range this frame, sensors in several UAVs' ranges "
        "counting for each; AoI: minus the age, divided by J, of the update it delivered)."
    )
    visit_records: bool = doc(
        "Feed the visit records (time since any UAV last visited each sensor) to the network; "
        "off: DRL-SA, each UAV ignores the others."
    )
    architecture: str = doc(
        "'mlp': the thesis' fully connected network on the whole feature vector; "
        "'per_sensor': one scorer shared by all sensors (policies.learners.networks."
        "SensorQNets)."
    )
    head: str = doc(
        "'flat': one Q per joint action (J+1) x M x L (thesis); 'branching': a factored "
        "Q = Q_sensor + Q_modulation + Q_speed, (J+1) + M + L outputs; 'additive' "
        "(per_sensor only): the branching sum inside each sensor's row, Q(j) + Q(j, m) + "
        "Q(j, l), (J+1) x (1 + M + L) outputs."
    )
    mask_unreachable: bool = doc(
        "Never choose a sensor out of range, neither when acting nor in the TD target's min."
    )
    work_conserving: bool = doc(
        "Never schedule nobody while a sensor is in range (when acting, in the TD target's "
        "min and in the exported policy); off: 'nobody' is always allowed."
    )
    double_dqn: bool = doc("TD target with the online network's argmin, valued by the target.")
    n_step: int = doc("Frames summed in the TD target's cost before bootstrapping.")
    share_parameters: bool = doc(
        "One network for all UAVs with a one-hot UAV id in its input (off: one per UAV)."
    )
    batching: str = doc(
        "How the per-UAV networks are evaluated: 'vmap' (torch.vmap over stacked weights) or "
        "'loop' (one after the other, as I separate DQNs)."
    )
    hidden: tuple[int, ...] = doc("Hidden layer widths (ReLU).", default=(400, 300))
    sensor_hidden: tuple[int, ...] = doc(
        "The per_sensor network's two hidden widths.", default=(64, 64)
    )
    motion_headings: int = doc(
        "AoI problem (madqn): compass headings of the discrete motion, evenly spaced from "
        "north, clockwise.",
        default=8,
    )
    motion_speeds: tuple[float, ...] = doc(
        "AoI problem (madqn): the discrete motion's speeds as fractions of v_max (0: hover).",
        default=(0.0, 0.5, 1.0),
    )
    learning_rate: float = doc("Adam step size.", default=1e-3)
    gamma: float = doc("Discount factor.", default=0.99)
    batch_size: int = doc("Transitions per UAV per update.", default=100)
    buffer_size: int = doc("Replay memory per UAV, transitions.", default=100_000)
    learning_starts: int = doc("Transitions per UAV stored before the first update.", default=1_000)
    train_every: int = doc("Env steps (of num_envs worlds) between updates.", default=1)
    updates_per_step: int = doc("Updates at each of those env steps.", default=1)
    target_update_every: int = doc("Updates between copies into the target network.", default=500)
    epsilon_start: float = doc("Exploration rate of the first episode.", default=1.0)
    epsilon_end: float = doc("Exploration rate after the decay.", default=0.05)
    epsilon_decay_fraction: float = doc(
        "Share of the run's episodes over which epsilon decays linearly.", default=0.5
    )
    num_envs: int = doc("Worlds stepped at once (episodes played in parallel).", default=8)
    loss: str = doc("'mse' (the thesis' squared TD error) or 'huber'.", default="mse")
    cost_scale: float = doc("Costs are multiplied by this in the TD target.", default=1.0)
    checkpoint_every: int = doc(
        "Episodes between checkpoints (rounded up to num_envs).", default=20
    )
    checkpoint_replay_mb: int = doc(
        "Largest replay memory (MB) saved in checkpoints; larger ones are left out, and a resume "
        "then refills the memory (no longer bit-identical).",
        default=512,
    )

    def __post_init__(self) -> None:
        checks = [
            (self.cost_signal in ("team", "local"), "cost_signal must be 'team' or 'local'"),
            (self.head in ("flat", "branching", "additive"),
             "head must be 'flat', 'branching' or 'additive'"),
            (self.head != "additive" or self.architecture == "per_sensor",
             "head 'additive' needs architecture 'per_sensor' (with 'mlp': head 'flat' or "
             "'branching')"),
            (self.architecture in ("mlp", "per_sensor"),
             "architecture must be 'mlp' or 'per_sensor'"),
            (len(self.sensor_hidden) == 2 and all(1 <= h <= 4096 for h in self.sensor_hidden),
             "sensor_hidden must be two widths in 1..4096"),
            (self.batching in ("vmap", "loop"), "batching must be 'vmap' or 'loop'"),
            (1 <= self.motion_headings <= 64, "motion_headings must be in 1..64"),
            (1 <= len(self.motion_speeds) <= 16 and all(0 <= v <= 1 for v in self.motion_speeds),
             "motion_speeds must be 1 to 16 fractions of v_max in [0, 1]"),
            (self.loss in ("mse", "huber"), "loss must be 'mse' or 'huber'"),
            (1 <= self.n_step <= 100, "n_step must be in 1..100"),
            (len(self.hidden) >= 1 and all(1 <= h <= 8192 for h in self.hidden),
             "hidden must be 1 or more widths in 1..8192"),
            (0 < self.learning_rate <= 1, "learning_rate must be in (0, 1]"),
            (0 <= self.gamma <= 1, "gamma must be in [0, 1]"),
            (1 <= self.batch_size <= 65_536, "batch_size must be in 1..65536"),
            (100 <= self.buffer_size <= 10_000_000, "buffer_size must be in 100..10000000"),
            (0 <= self.learning_starts, "learning_starts must be >= 0"),
            (1 <= self.train_every, "train_every must be >= 1"),
            (1 <= self.updates_per_step <= 64, "updates_per_step must be in 1..64"),
            (1 <= self.target_update_every, "target_update_every must be >= 1"),
            (0 <= self.epsilon_end <= self.epsilon_start <= 1,
             "need 0 <= epsilon_end <= epsilon_start <= 1"),
            (0 < self.epsilon_decay_fraction <= 1, "epsilon_decay_fraction must be in (0, 1]"),
            (1 <= self.num_envs <= 1024, "num_envs must be in 1..1024"),
            (0 < self.cost_scale <= 1e6, "cost_scale must be in (0, 1e6]"),
            (1 <= self.checkpoint_every, "checkpoint_every must be >= 1"),
            (0 <= self.checkpoint_replay_mb, "checkpoint_replay_mb must be >= 0"),
        ]  # fmt: skip
        for ok, why in checks:
            if not ok:
                raise ValueError(why)


PRESETS: dict[str, dict[str, Any]] = {
    "madrl_sa": dict(
        architecture="per_sensor", head="additive", cost_signal="local", visit_records=True,
        mask_unreachable=True, work_conserving=True, double_dqn=True, n_step=3,
        share_parameters=True, batching="vmap", num_envs=4, updates_per_step=2,
        target_update_every=250,
    ),
    "madrl_sa_thesis": dict(
        architecture="mlp", head="flat", cost_signal="team", visit_records=True,
        mask_unreachable=False, work_conserving=False, double_dqn=False, n_step=1,
        share_parameters=False, batching="loop", epsilon_start=0.05, epsilon_end=0.05,
        num_envs=1, buffer_size=1_000_000, target_update_every=100,
    ),
    "drl_sa": dict(
        architecture="per_sensor", head="additive", cost_signal="local", visit_records=False,
        mask_unreachable=True, work_conserving=True, double_dqn=True, n_step=3,
        share_parameters=False, batching="vmap", num_envs=4, updates_per_step=2,
        target_update_every=250,
    ),
    "madqn": dict(
        architecture="per_sensor", head="flat", cost_signal="local", visit_records=True,
        mask_unreachable=True, work_conserving=False, double_dqn=True, n_step=3,
        share_parameters=False, batching="vmap", num_envs=4, updates_per_step=2,
        target_update_every=250,
    ),
}  # fmt: skip
"""The named algorithms of this file: DqnConfig field values."""


def motion_table(config: DqnConfig) -> NDArray[np.float64]:
    """(H, S, 2) the (north, east) velocity, as a fraction of v_max, of each discrete motion
    (heading h, speed s) of the AoI problem."""
    angle = 2 * np.pi * np.arange(config.motion_headings) / config.motion_headings
    unit = np.stack([np.cos(angle), np.sin(angle)], axis=-1)
    return unit[:, None, :] * np.asarray(config.motion_speeds, dtype=np.float64)[None, :, None]


class DqnLearner:
    """I cost-minimising DQN agents on one scenario. Each UAV's action has three discrete
    parts: (sensor, modulation, speed level) for packet loss, (sensor, heading, speed) for
    AoI (motion_table)."""

    def __init__(self, scenario: Scenario, config: DqnConfig, seed: int, device: str) -> None:
        self.scenario = scenario
        self.problem = scenario.problem
        self.config = config
        self.device = torch.device(device)
        self.n_agents = scenario.fleet.count
        self.n_sensors = scenario.sensors.count
        self.motion = motion_table(config)
        self.heads: tuple[int, int, int] = (
            (
                self.n_sensors + 1,
                scenario.channel.max_modulation,
                len(scenario.fleet.speed_levels_m_s),
            )
            if self.problem is Problem.PACKET_LOSS
            else (self.n_sensors + 1, config.motion_headings, len(config.motion_speeds))
        )
        self.n_features = feature_size(self.n_sensors)
        self.flat_layout = config.head != "branching"
        """The network gives one value per joint action (flat and additive heads)."""
        out = math.prod(self.heads) if self.flat_layout else sum(self.heads)
        generator = torch.Generator().manual_seed(int(seed))
        self.q: AgentMLPs | SensorQNets
        if config.architecture == "per_sensor":
            self.q = SensorQNets(
                self.n_agents,
                OWN_FEATURES,
                PER_SENSOR_FEATURES,
                self.n_sensors,
                config.sensor_hidden,
                self.heads[1] * self.heads[2],
                config.share_parameters,
                generator,
                self.heads[1:] if config.head == "branching" else None,
                self.heads[1:] if config.head == "additive" else None,
            ).to(self.device)
        else:
            self.q = AgentMLPs(
                self.n_agents,
                self.n_features,
                config.hidden,
                out,
                config.share_parameters,
                config.batching,
                generator,
            ).to(self.device)
        self.q_target = copy.deepcopy(self.q)
        for p in self.q_target.parameters():
            p.requires_grad_(False)
        self.optimizer = torch.optim.Adam(self.q.parameters(), lr=config.learning_rate, fused=True)
        rows = max(2, math.ceil(config.buffer_size / config.num_envs))
        self.replay = FrameReplay(
            rows, config.num_envs, self.n_agents, self.n_features, 3, self.n_sensors + 1
        )
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), LEARNER_STREAM]))
        self.input_mask = torch.ones(self.n_features, device=self.device)
        if not config.visit_records:
            start = OWN_FEATURES + VISIT_BLOCK * self.n_sensors
            self.input_mask[start : start + self.n_sensors] = 0.0
        self.episodes_done = 0
        self.env_steps = 0
        self.updates = 0

    # ------------------------------------------------------------- values
    def _inputs(self, obs: NDArray[np.float32] | NDArray[np.float16]) -> torch.Tensor:
        """(A, N, F) numpy (float32, or the replay's float16) -> masked float32 tensor on the
        device."""
        return torch.as_tensor(obs, device=self.device).to(torch.float32) * self.input_mask

    def allowed_sensors(self, mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
        """(..., J + 1) in-range mask -> the sensor choices the config allows: the in-range
        ones (mask_unreachable) or all, and "nobody" only while none is in range
        (work_conserving) or always."""
        cfg = self.config
        allowed = mask.copy() if cfg.mask_unreachable else np.ones_like(mask)
        if cfg.work_conserving:
            allowed[..., self.n_sensors] = ~mask[..., : self.n_sensors].any(axis=-1)
        return allowed

    def _sensor_penalty(self, mask: NDArray[np.bool_]) -> torch.Tensor | None:
        """(A, N, J + 1) MASKED where a sensor choice is not allowed (None if all are)."""
        if not (self.config.mask_unreachable or self.config.work_conserving):
            return None
        allowed = torch.as_tensor(self.allowed_sensors(mask), device=self.device)
        return (~allowed).float() * MASKED

    def joint_values(
        self, net: torch.nn.Module, x: torch.Tensor, penalty: torch.Tensor | None = None
    ) -> list[torch.Tensor]:
        """Flat (and additive) head: [(A, N, J+1, M, L)]; branching: [(A, N, J+1), (A, N, M),
        (A, N, L)], the sensor values with the unreachable ones penalised."""
        out = net(x)
        a, n = out.shape[:2]
        if self.flat_layout:
            q = out.reshape(a, n, *self.heads)
            return [q if penalty is None else q + penalty[..., None, None]]
        qs, qm, ql = torch.split(out, list(self.heads), dim=-1)
        return [qs if penalty is None else qs + penalty, qm, ql]

    def greedy_from_values(self, values: list[torch.Tensor]) -> torch.Tensor:
        """(A, N, 3) argmin actions."""
        if self.flat_layout:
            q = values[0]
            a, n = q.shape[:2]
            idx = q.reshape(a, n, -1).argmin(dim=-1)
            _, m, ls = self.heads
            return torch.stack([idx // (m * ls), (idx // ls) % m, idx % ls], dim=-1)
        return torch.stack([v.argmin(dim=-1) for v in values], dim=-1)

    def greedy_actions(
        self, net: torch.nn.Module, x: torch.Tensor, penalty: torch.Tensor | None
    ) -> torch.Tensor:
        """(A, N, 3) argmin actions of `net`: greedy_from_values(joint_values(...)), ties
        aside, and for the additive head without forming the (J + 1) x M x L values. A row's
        values are Q(j) + Q(j, m) + Q(j, l), so its best is at the row's best modulation and
        best speed (floating-point addition is monotonic, so the rounded sums agree), and the
        sensor is the argmin of those bests. Only the rows the penalty allows (0) are scored
        (SensorQNets.row_scores); the others are +inf, never the argmin while one is allowed."""
        if not (isinstance(net, SensorQNets) and net.additive):
            return self.greedy_from_values(self.joint_values(net, x, penalty))
        m = self.heads[1]
        rows = None if penalty is None else penalty == 0
        scores = net.row_scores(x, rows)  # (A, N, J + 1, 1 + M + L)
        best_m = scores[..., 1 : 1 + m].min(dim=-1)
        best_l = scores[..., 1 + m :].min(dim=-1)
        row_best = scores[..., 0] + best_m.values + best_l.values
        sensor = (row_best if penalty is None else row_best + penalty).argmin(dim=-1)
        pick = sensor[..., None]
        return torch.stack(
            [
                sensor,
                best_m.indices.gather(-1, pick)[..., 0],
                best_l.indices.gather(-1, pick)[..., 0],
            ],
            dim=-1,
        )

    def taken_values(self, values: list[torch.Tensor], action: torch.Tensor) -> torch.Tensor:
        if self.flat_layout:
            q = values[0]
            a, n = q.shape[:2]
            _, m, ls = self.heads
            idx = (action[..., 0] * m + action[..., 1]) * ls + action[..., 2]
            return q.reshape(a, n, -1).gather(-1, idx[..., None])[..., 0]
        return sum(
            (v.gather(-1, action[..., k : k + 1])[..., 0] for k, v in enumerate(values)),
            torch.zeros(action.shape[:2], device=self.device),
        )

    def values_at(
        self,
        net: torch.nn.Module,
        x: torch.Tensor,
        action: torch.Tensor,
        penalty: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """(A, N) values of `action` (A, N, 3): what taken_values(joint_values(...)) gives,
        scoring only each row's one sensor where the per-sensor network allows it."""
        if not (isinstance(net, SensorQNets) and self.flat_layout):
            return self.taken_values(self.joint_values(net, x, penalty), action)
        ls = self.heads[2]
        rows = net.forward_at(x, action[..., 0])  # (A, N, M * L)
        value = rows.gather(-1, (action[..., 1] * ls + action[..., 2])[..., None])[..., 0]
        if penalty is not None:
            value = value + penalty.gather(-1, action[..., :1])[..., 0]
        return value

    # ------------------------------------------------------------- acting
    def greedy(self, obs: NDArray[np.float32], mask: NDArray[np.bool_]) -> NDArray[np.int64]:
        """(B, I, F), (B, I, J+1) -> (B, I, 3) greedy raw actions."""
        with torch.no_grad():
            x = self._inputs(np.ascontiguousarray(np.swapaxes(obs, 0, 1)))
            values = self.joint_values(self.q, x, self._sensor_penalty(np.swapaxes(mask, 0, 1)))
            act = self.greedy_from_values(values)
        return np.swapaxes(act.cpu().numpy(), 0, 1).astype(np.int64)

    def act(
        self, obs: NDArray[np.float32], mask: NDArray[np.bool_], epsilon: float
    ) -> NDArray[np.int64]:
        action = self.greedy(obs, mask)
        b, i = action.shape[:2]
        explore = self.rng.random((b, i)) < epsilon
        u = self.rng.random((b, i, self.heads[0]))
        allowed = self.allowed_sensors(mask)
        random_sensor = np.argmax(np.where(allowed, u, -1.0), axis=-1)
        random_mod = self.rng.integers(0, self.heads[1], (b, i))
        random_speed = self.rng.integers(0, self.heads[2], (b, i))
        rand = np.stack([random_sensor, random_mod, random_speed], axis=-1)
        return np.where(explore[..., None], rand, action).astype(np.int64)

    # ----------------------------------------------------------- learning
    def update(self) -> float:
        cfg = self.config
        batch = self.replay.sample(self.rng, cfg.batch_size, cfg.n_step, cfg.gamma)
        x = self._inputs(batch.obs)
        action = torch.as_tensor(batch.action, device=self.device)
        q_taken = self.values_at(self.q, x, action)
        with torch.no_grad():
            xn = self._inputs(batch.next_obs)
            penalty = self._sensor_penalty(batch.next_mask)
            if cfg.double_dqn:
                best = self.greedy_actions(self.q, xn, penalty)
                next_value = self.values_at(self.q_target, xn, best, penalty)
            else:
                target_values = self.joint_values(self.q_target, xn, penalty)
                if self.flat_layout:
                    q = target_values[0]
                    next_value = q.reshape(*q.shape[:2], -1).min(dim=-1).values
                else:
                    next_value = torch.stack([v.min(dim=-1).values for v in target_values]).sum(0)
            returns = torch.as_tensor(batch.returns, device=self.device) * cfg.cost_scale
            discount = torch.as_tensor(batch.discount, device=self.device)
            target = returns + discount * next_value
        if cfg.loss == "mse":
            per = (q_taken - target) ** 2
        else:
            per = torch.nn.functional.smooth_l1_loss(q_taken, target, reduction="none")
        # each UAV's own mean loss (separate networks: the sum keeps their gradients apart)
        loss = per.mean(dim=1).sum() if not cfg.share_parameters else per.mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()
        self.updates += 1
        if self.updates % cfg.target_update_every == 0:
            self.q_target.load_state_dict(self.q.state_dict())
        return float(loss.detach()) / (1 if cfg.share_parameters else self.n_agents)

    def env_action(self, raw: NDArray[np.int64]) -> Any:
        """(B, I, 3) raw actions -> the env's action (AoI: the motion as a velocity)."""
        if self.problem is Problem.PACKET_LOSS:
            return raw
        velocity = self.motion[raw[..., 1], raw[..., 2]].astype(np.float32)
        return {"sensor": raw[..., 0], "velocity": velocity}

    def agent_costs(
        self,
        reward: NDArray[np.float64],
        mask: NDArray[np.bool_],
        info: dict[str, Any],
        obs: NDArray[np.float32],
        action: NDArray[np.int64],
    ) -> NDArray[np.float64]:
        """(B, I) what each UAV learns from this frame (cost_signal), given the frame's
        observation and raw actions."""
        b = reward.shape[0]
        if self.config.cost_signal == "team":
            return np.broadcast_to(-reward[:, None], (b, self.n_agents))
        if self.problem is Problem.AOI:
            aoi_before = sensor_aoi_s(obs, self.scenario)
            gained = own_aoi_credit(aoi_before, action[..., 0], info["outcome"], self.n_sensors)
            return -gained.T
        faded = (info["outcome"] == FADED).astype(np.float64)
        in_range = mask[..., : self.n_sensors].astype(np.float64)
        overflow = np.einsum("bij,bj->bi", in_range, info["overflow_by_sensor"].astype(np.float64))
        return faded + overflow

    def epsilon(self, total_episodes: int) -> float:
        cfg = self.config
        span = max(1.0, cfg.epsilon_decay_fraction * total_episodes)
        frac = min(1.0, self.episodes_done / span)
        return cfg.epsilon_start + (cfg.epsilon_end - cfg.epsilon_start) * frac

    def play_round(self, env: UasnetVectorEnv, total_episodes: int) -> list[dict[str, float]]:
        """num_envs episodes at once, learning as they go; one metrics row per episode."""
        cfg = self.config
        eps = self.epsilon(total_episodes)
        obs, info = env.reset()
        b = env.num_envs
        names = (
            ("fading_loss", "overflow") if self.problem is Problem.PACKET_LOSS else ("aoi_mean_s",)
        )
        parts = {k: np.zeros(b) for k in names}
        losses: list[float] = []
        start_rows = math.ceil(cfg.learning_starts / b)
        frames = 0
        while True:
            mask = info["sensor_mask"]
            action = self.act(obs, mask, eps)
            next_obs, reward, terminated, truncated, next_info = env.step(self.env_action(action))
            done = bool(terminated[0] or truncated[0])
            costs = self.agent_costs(reward, mask, next_info, obs, action)
            self.replay.add(obs, action, costs, done, mask)
            for k in parts:
                parts[k] += next_info[k]
            frames += 1
            self.env_steps += 1
            if (
                self.replay.written >= start_rows
                and self.replay.sampleable(cfg.n_step) > 0
                and self.env_steps % cfg.train_every == 0
            ):
                losses.extend(self.update() for _ in range(cfg.updates_per_step))
            obs, info = next_obs, next_info
            if done:
                break
        seeds = info["episode_seed"]
        loss = float(np.mean(losses)) if losses else float("nan")
        if self.problem is Problem.AOI:
            parts["aoi_mean_s"] /= frames
        rows = []
        for w in range(b):
            rows.append(
                {
                    "episode": self.episodes_done + w,
                    "episode_seed": int(seeds[w]),
                    "cost": float(sum(v[w] for v in parts.values())),
                    **{k: float(v[w]) for k, v in parts.items()},
                    "epsilon": eps,
                    "loss": loss,
                    "updates": self.updates,
                }
            )
        self.episodes_done += b
        return rows

    # ------------------------------------------------------- checkpoints
    def state_dict(self, include_replay: bool) -> dict[str, Any]:
        state: dict[str, Any] = {
            "q": self.q.state_dict(),
            "q_target": self.q_target.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "rng": json.dumps(self.rng.bit_generator.state),
            "torch_rng": torch.get_rng_state(),
            "episodes_done": self.episodes_done,
            "env_steps": self.env_steps,
            "updates": self.updates,
        }
        if include_replay:
            state["replay"] = {
                k: torch.from_numpy(np.ascontiguousarray(v)) if isinstance(v, np.ndarray) else v
                for k, v in self.replay.state().items()
            }
        return state

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.q.load_state_dict(state["q"])
        self.q_target.load_state_dict(state["q_target"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = json.loads(state["rng"])
        torch.set_rng_state(state["torch_rng"])
        self.episodes_done = int(state["episodes_done"])
        self.env_steps = int(state["env_steps"])
        self.updates = int(state["updates"])
        if "replay" in state:
            self.replay.load_state(
                {
                    k: v.numpy() if isinstance(v, torch.Tensor) else v
                    for k, v in state["replay"].items()
                }
            )

    def replay_fits_checkpoint(self) -> bool:
        return self.replay.nbytes <= self.config.checkpoint_replay_mb * 2**20


class DqnGreedyModule(torch.nn.Module):
    """The greedy policy of a DqnLearner as a standalone graph, what `uasnet export` writes:
    (obs [N, F], uav_index [N]) -> sensor_logits [N, J+1], modulation_logits [N, M],
    speed_logits [N, L] (packet loss) or sensor_logits and velocity_ne_m_s [N, 2] (AoI: the
    chosen motion in m/s), whose argmaxes are the argmin-Q action of each row's UAV (with
    the sensor choices the config does not allow masked as when training). Every UAV's
    network runs on every row and each row keeps its own UAV's values; plain matmuls, so it
    exports to ONNX."""

    def __init__(self, learner: DqnLearner) -> None:
        super().__init__()
        cfg = learner.config
        self.flat = learner.flat_layout
        self.mask_unreachable = cfg.mask_unreachable
        self.work_conserving = cfg.work_conserving
        self.n_agents = learner.n_agents
        self.n_sensors = learner.n_sensors
        self.heads = learner.heads
        self.net = copy.deepcopy(learner.q).cpu().eval()
        if isinstance(self.net, AgentMLPs):
            self.net.batching = "matmul"
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.register_buffer("input_mask", learner.input_mask.detach().clone().cpu())
        self.aoi = learner.problem is Problem.AOI
        v_max = float(learner.scenario.fleet.limits.v_max_m_s)
        table = torch.as_tensor(learner.motion.reshape(-1, 2) * v_max, dtype=torch.float32)
        self.register_buffer("velocity_ne_m_s", table)

    def forward(self, obs: torch.Tensor, uav_index: torch.Tensor) -> tuple[torch.Tensor, ...]:
        x = obs * self.get_buffer("input_mask")
        agents = torch.arange(self.n_agents, device=obs.device)
        onehot = (uav_index[:, None] == agents[None, :]).to(obs.dtype)  # (N, A)
        every = self.net(x.unsqueeze(0).expand(self.n_agents, -1, -1))  # (A, N, out)
        q = (onehot.transpose(0, 1)[..., None] * every).sum(dim=0)  # each row's own UAV
        j1, m, ls = self.heads
        in_range = obs[:, OWN_FEATURES : OWN_FEATURES + self.n_sensors]
        unreachable = (1.0 - in_range) * MASKED if self.mask_unreachable else in_range * 0.0
        any_in_range = in_range.amax(dim=1, keepdim=True)
        nobody = any_in_range * MASKED if self.work_conserving else any_in_range * 0.0
        penalty = torch.cat([unreachable, nobody], dim=1)
        if self.flat:
            joint = q.reshape(-1, j1, m, ls) + penalty[:, :, None, None]
            idx = joint.reshape(joint.shape[0], -1).argmin(dim=1)
            sensor = torch.div(idx, m * ls, rounding_mode="floor")
            mod = torch.remainder(torch.div(idx, ls, rounding_mode="floor"), m)
            speed = torch.remainder(idx, ls)

            def one_hot(k: torch.Tensor, width: int) -> torch.Tensor:
                return (k[:, None] == torch.arange(width, device=obs.device)[None, :]).to(obs.dtype)

            if self.aoi:
                return one_hot(sensor, j1), self._velocity(mod, speed)
            return one_hot(sensor, j1), one_hot(mod, m), one_hot(speed, ls)
        qs, qm, ql = torch.split(q, [j1, m, ls], dim=-1)
        if self.aoi:
            return -(qs + penalty), self._velocity(qm.argmin(dim=1), ql.argmin(dim=1))
        return -(qs + penalty), -qm, -ql

    def _velocity(self, heading: torch.Tensor, speed: torch.Tensor) -> torch.Tensor:
        """(N,) motion indices -> (N, 2) their velocity in m/s."""
        return self.get_buffer("velocity_ne_m_s")[heading * self.heads[2] + speed]
