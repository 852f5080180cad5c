"""MF-HPPO (thesis ch. 4, Algorithm "MF-HPPO Characterized by LSTM Layer"): one hybrid-action
PPO agent per UAV, minimising the age of information.

Each UAV i has an actor-critic (policies.learners.recurrent.HybridActorCritic): its
uasnet-obs/1 features, which hold the mean field o_i (the other UAVs' mean velocity command
and the share of them that scheduled each sensor, MODEL.md section 8), go through a hidden
layer and an LSTM layer into two actors and a critic. The discrete actor is a categorical
over the J + 1 sensor choices, masked to the sensors in range ("nobody" always allowed); the
continuous actor a Gaussian over the 2-D velocity (a fraction of v_max, the env clips it),
with tanh on its mean and a state-independent log std. The policy is their product, so the
log-probs add and so do the entropies.

A round plays one episode in each of num_envs worlds (the thesis' rollout of 40 frames =
one episode), every UAV sharing the team's reward -(mean AoI of the frame). Then GAE, and
`epochs` passes over the rollout in minibatches of whole sequences: chunks of
`sequence_length` frames of one (world, UAV), each re-run through the LSTM from the state
stored when the rollout reached its first frame (the pattern of CleanRL's
ppo_atari_lstm.py), so that before the first update the minibatch reproduces the rollout's
log-probs exactly. The loss is the thesis' L^total = L^clip - K1 L^VF + K2 H, negated.

- `mf_hppo_thesis`: the thesis' table (K1 0.2, K2 3, lr 3e-4, clip 0.2, 8 epochs, one world,
  "mini batch size 4" read as chunks of 4 frames, one chunk per UAV per gradient step).
- `mf_hppo` (the default): the same family with each change a switch (value normalisation,
  separate or joint clipped ratios, parameter sharing, vmap), the entropy weight of common
  PPO practice and several worlds per round.
- `mf_hppo_no_lstm`: the same without the LSTM layer; `ppo`: the thesis' single-agent PPO,
  each UAV an independent hybrid PPO agent that sees neither the mean field nor has an LSTM.
"""

from __future__ import annotations

import copy
import json
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from numpy.typing import NDArray

from policies.envs.vector import UasnetVectorEnv
from policies.learners.aoi_credit import own_aoi_credit, sensor_aoi_s
from policies.learners.dqn import doc
from policies.learners.recurrent import HybridActorCritic
from policies.runtime.features import OWN_FEATURES, feature_size
from scenarios.schema import Problem, Scenario

LEARNER_STREAM = 0x0A01_99F0
"""Second entropy word of the learner's numpy stream (action sampling, minibatch order)."""
MEAN_FIELD_OWN = (6, 7)
"""uasnet-obs/1 own features holding the mean-field velocity."""
MEAN_FIELD_BLOCK = 9
"""Index of the mean-field sensor-share block among the per-sensor blocks."""
MASKED_LOGIT = -1e9
"""Logit of a sensor out of range (finite, so the exported logits stay finite)."""


@dataclass(frozen=True)
class HppoConfig:
    """The MF-HPPO family's settings; every field is documented and can be set from
    `uasnet train --config FILE.yaml`."""

    reward_signal: str = doc(
        "What each UAV learns from: 'team' (-(the frame's mean AoI), the same for all, thesis) "
        "or 'own' (the age, divided by J, of the update it delivered this frame: what its own "
        "collection took off the mean AoI; a sensor two UAVs collect counts for the first)."
    )
    lstm: bool = doc("An LSTM layer between the hidden layer and the heads (off: no_lstm).")
    mean_field: bool = doc(
        "Feed the mean field o_i (the other UAVs' mean velocity command, the share of them per "
        "sensor) to the actors and the critic; off: each UAV ignores the others (ppo)."
    )
    value_norm: bool = doc(
        "Learn the value of returns scaled by a running mean and sd (off: raw AoI sums)."
    )
    joint_ratio: bool = doc(
        "Clip the ratio of the product policy (on), or clip the sensor and velocity ratios "
        "separately and add the two surrogate terms (off)."
    )
    share_parameters: bool = doc(
        "One network for all UAVs with a one-hot UAV id in its input (off: one per UAV)."
    )
    batching: str = doc("'vmap' (torch.vmap over stacked weights) or 'loop' over the UAVs.")
    per_sensor_actor: bool = doc(
        "Score each sensor with one network shared by the sensors (its feature block, the "
        "UAV's own features and the body's output; policies.learners.networks.SensorQNets), "
        "off: one fully connected head with J + 1 outputs (thesis)."
    )
    hidden: int = doc("Width of the hidden layers (ReLU), thesis 256.", default=256)
    sensor_hidden: int = doc("Width of the per-sensor actor's two hidden layers.", default=64)
    lstm_size: int = doc("Width of the LSTM layer's state.", default=256)
    lstm_skip: bool = doc(
        "Feed the heads the hidden layer's output beside the LSTM's, a skip connection around "
        "the LSTM (off: the LSTM's output alone, thesis). Without the LSTM it does nothing.",
        default=False,
        neutral=False,
    )
    learning_rate: float = doc("Adam step size (actors and critic), thesis 3e-4.", default=3e-4)
    gamma: float = doc("Discount factor.", default=0.99)
    gae_lambda: float = doc("GAE lambda.", default=0.95)
    clip: float = doc("PPO clip threshold epsilon.", default=0.2)
    epochs: int = doc("Passes over each rollout.", default=8)
    sequence_length: int = doc(
        "Frames per training sequence (chunks of one (world, UAV) rollout, each re-run from "
        "the LSTM state stored at its first frame), a divisor of the episode's frames; 0: the "
        "whole episode.",
        default=0,
    )
    minibatches: int = doc("Minibatches per epoch (of the num_envs x chunks sequences).", default=4)
    value_coef: float = doc("K1, the weight of the critic loss in L^total.", default=0.5)
    entropy_coef: float = doc("K2, the weight of the entropy bonus in L^total.", default=0.01)
    log_std_init: float = doc("Initial log std of the velocity Gaussian.", default=-0.5)
    log_std_anneal_episodes: int = doc(
        "0: the velocity Gaussian's log std is learned (thesis). N > 0: it is not learned but "
        "set before each round, linear in the episodes played from log_std_init to "
        "log_std_final over the first N episodes and held at log_std_final after them.",
        default=0,
        neutral=0,
    )
    log_std_final: float = doc(
        "The log std the schedule of log_std_anneal_episodes ends at (unused when it is 0).",
        default=-2.0,
        neutral=-2.0,
    )
    max_grad_norm: float = doc("Gradient norm clip (0: none).", default=0.5)
    normalize_advantages: bool = doc(
        "Scale advantages to mean 0, sd 1 per minibatch.", default=True
    )
    num_envs: int = doc("Worlds per round (episodes played in parallel).", default=8)
    checkpoint_every: int = doc(
        "Episodes between checkpoints (rounded up to num_envs).", default=40
    )

    def __post_init__(self) -> None:
        checks = [
            (self.reward_signal in ("team", "own"), "reward_signal must be 'team' or 'own'"),
            (self.batching in ("vmap", "loop"), "batching must be 'vmap' or 'loop'"),
            (1 <= self.hidden <= 4096, "hidden must be in 1..4096"),
            (1 <= self.sensor_hidden <= 4096, "sensor_hidden must be in 1..4096"),
            (1 <= self.lstm_size <= 4096, "lstm_size must be in 1..4096"),
            (0 < self.learning_rate <= 1, "learning_rate must be in (0, 1]"),
            (0 <= self.gamma <= 1, "gamma must be in [0, 1]"),
            (0 <= self.gae_lambda <= 1, "gae_lambda must be in [0, 1]"),
            (0 < self.clip < 1, "clip must be in (0, 1)"),
            (1 <= self.epochs <= 100, "epochs must be in 1..100"),
            (0 <= self.sequence_length <= 10_000, "sequence_length must be in 0..10000"),
            (1 <= self.minibatches <= 10_000, "minibatches must be in 1..10000"),
            (0 <= self.value_coef <= 100, "value_coef must be in [0, 100]"),
            (0 <= self.entropy_coef <= 100, "entropy_coef must be in [0, 100]"),
            (-10 <= self.log_std_init <= 2, "log_std_init must be in [-10, 2]"),
            (0 <= self.log_std_anneal_episodes, "log_std_anneal_episodes must be >= 0"),
            (-10 <= self.log_std_final <= 2, "log_std_final must be in [-10, 2]"),
            (0 <= self.max_grad_norm, "max_grad_norm must be >= 0"),
            (1 <= self.num_envs <= 1024, "num_envs must be in 1..1024"),
            (1 <= self.checkpoint_every, "checkpoint_every must be >= 1"),
        ]
        for ok, why in checks:
            if not ok:
                raise ValueError(why)


_IMPROVED: dict[str, Any] = dict(
    reward_signal="own", per_sensor_actor=True, lstm=True, mean_field=True,
    value_norm=True, joint_ratio=True, share_parameters=False, batching="vmap",
    epochs=8, sequence_length=0, minibatches=4, value_coef=0.5, entropy_coef=0.01,
    num_envs=8,
)  # fmt: skip
PRESETS: dict[str, dict[str, Any]] = {
    "mf_hppo": _IMPROVED,
    "mf_hppo_thesis": dict(
        reward_signal="team", per_sensor_actor=False, lstm=True, mean_field=True,
        value_norm=False, joint_ratio=True, share_parameters=False, batching="loop",
        epochs=8, sequence_length=4, minibatches=10, value_coef=0.2, entropy_coef=3.0,
        num_envs=1, max_grad_norm=0.0,
    ),
    "mf_hppo_no_lstm": {**_IMPROVED, "lstm": False},
    "ppo": {**_IMPROVED, "lstm": False, "mean_field": False},
}  # fmt: skip
"""The named algorithms of this file: HppoConfig field values."""


class RunningScale:
    """Running mean and variance of the returns (parallel Welford), for value_norm."""

    def __init__(self) -> None:
        self.mean, self.var, self.count = 0.0, 1.0, 1e-4

    def update(self, x: NDArray[np.float64]) -> None:
        m, v, n = float(x.mean()), float(x.var()), x.size
        total = self.count + n
        delta = m - self.mean
        self.mean += delta * n / total
        self.var = (self.var * self.count + v * n + delta**2 * self.count * n / total) / total
        self.count = total

    @property
    def sd(self) -> float:
        return math.sqrt(max(self.var, 1e-8))


def hybrid_log_prob(
    logits: torch.Tensor,
    mean: torch.Tensor,
    log_std: torch.Tensor,
    sensor: torch.Tensor,
    velocity: torch.Tensor,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """log pi_d(sensor), log pi_c(velocity), H_d, H_c: a categorical over (masked) logits
    and a diagonal Gaussian; the hybrid policy's log-prob and entropy are the sums."""
    logp_all = torch.log_softmax(logits, dim=-1)
    logp_d = logp_all.gather(-1, sensor[..., None])[..., 0]
    ent_d = -(logp_all.exp() * logp_all).sum(-1)
    std = log_std.exp()
    z = (velocity - mean) / std
    logp_c = (-0.5 * z**2 - log_std - 0.5 * math.log(2 * math.pi)).sum(-1)
    ent_c = (0.5 + 0.5 * math.log(2 * math.pi) + log_std).sum(-1).expand_as(logp_c)
    return logp_d, logp_c, ent_d, ent_c


@dataclass
class Rollout:
    """One round, time-major: (T, A, B, ...)."""

    obs: torch.Tensor
    mask: torch.Tensor
    sensor: torch.Tensor
    velocity: torch.Tensor
    logp_d: torch.Tensor
    logp_c: torch.Tensor
    value: torch.Tensor
    reward: NDArray[np.float64]
    """(T, A, B) what each UAV learns from (reward_signal)"""
    h: torch.Tensor | None
    c: torch.Tensor | None


class HppoLearner:
    """I hybrid-action PPO agents on one AoI scenario."""

    problem = Problem.AOI

    def __init__(self, scenario: Scenario, config: HppoConfig, seed: int, device: str) -> None:
        if scenario.problem is not Problem.AOI:
            raise ValueError("the MF-HPPO learners solve the AoI problem")
        self.check_fits(scenario, config)
        self.sequence_length = config.sequence_length or scenario.frames
        self.scenario = scenario
        self.config = config
        self.device = torch.device(device)
        self.n_agents = scenario.fleet.count
        self.n_sensors = scenario.sensors.count
        self.n_features = feature_size(self.n_sensors)
        generator = torch.Generator().manual_seed(int(seed))
        self.net = HybridActorCritic(
            self.n_agents,
            self.n_features,
            self.n_sensors + 1,
            config.hidden,
            config.lstm_size if config.lstm else 0,
            config.share_parameters,
            config.batching,
            generator,
            config.sensor_hidden if config.per_sensor_actor else 0,
            config.lstm_skip,
        ).to(self.device)
        copies = 1 if config.share_parameters else self.n_agents
        self.log_std = torch.nn.Parameter(
            torch.full((copies, 2), config.log_std_init, device=self.device),
            requires_grad=not config.log_std_anneal_episodes,
        )
        self.optimizer = torch.optim.Adam(  # fused: one pass over the 19M weights of mfhppo_paper
            [*self.net.parameters(), self.log_std], lr=config.learning_rate, eps=1e-5, fused=True
        )
        self.rng = np.random.default_rng(np.random.SeedSequence([int(seed), LEARNER_STREAM]))
        self.input_mask = torch.ones(self.n_features, device=self.device)
        if not config.mean_field:
            self.input_mask[list(MEAN_FIELD_OWN)] = 0.0
            start = OWN_FEATURES + MEAN_FIELD_BLOCK * self.n_sensors
            self.input_mask[start : start + self.n_sensors] = 0.0
        self.returns_scale = RunningScale()
        self.episodes_done = 0
        self.env_steps = 0
        self.updates = 0

    @staticmethod
    def check_fits(scenario: Scenario, config: HppoConfig) -> None:
        """ValueError if `config` cannot train on `scenario`."""
        if config.sequence_length and scenario.frames % config.sequence_length:
            raise ValueError(
                f"sequence_length {config.sequence_length} does not divide the scenario's "
                f"{scenario.frames}-frame episodes (0: the whole episode)"
            )

    @property
    def state_width(self) -> int:
        """Width of the exported recurrent state (h and c concatenated), 0 without LSTM."""
        return 2 * self.config.lstm_size if self.config.lstm else 0

    # ------------------------------------------------------------- acting
    def _inputs(self, obs: NDArray[np.float32]) -> torch.Tensor:
        """(B, I, F) -> (A, B, F) masked tensor."""
        x = torch.as_tensor(np.ascontiguousarray(np.swapaxes(obs, 0, 1)), device=self.device)
        return x * self.input_mask

    def _masked(self, logits: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        return torch.where(mask, logits, torch.full_like(logits, MASKED_LOGIT))

    def _log_std(self, like: torch.Tensor) -> torch.Tensor:
        """(A, 1, 2) broadcastable over the rows."""
        return self.log_std[:, None, :].expand(like.shape[0], 1, 2)

    def sample(self, logits: torch.Tensor, mean: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Gumbel-max over the (masked) logits and a Gaussian draw, from the learner's numpy
        stream (so a resumed run draws the same)."""
        u = self.rng.random(tuple(logits.shape))
        gumbel = torch.as_tensor(-np.log(-np.log(np.clip(u, 1e-12, 1 - 1e-12))), device=self.device)
        sensor = (logits + gumbel.to(logits.dtype)).argmax(dim=-1)
        noise = torch.as_tensor(self.rng.standard_normal(tuple(mean.shape)), device=self.device)
        velocity = mean + self._log_std(mean).exp() * noise.to(mean.dtype)
        return sensor, velocity

    def collect(self, env: UasnetVectorEnv) -> tuple[Rollout, NDArray[np.float64], Any]:
        """One episode in each of the env's worlds under the current policy: the rollout,
        each world's mean AoI and the last infos."""
        obs, info = env.reset()
        b, t_len = env.num_envs, self.scenario.frames
        state = self.net.zero_state(b, self.device)
        names = ("obs", "mask", "sensor", "velocity", "logp_d", "logp_c", "value", "h", "c")
        steps: dict[str, list[torch.Tensor]] = {k: [] for k in names}
        rewards = np.zeros((t_len, self.n_agents, b))
        aoi = np.zeros(b)
        with torch.no_grad():
            for t in range(t_len):
                x = self._inputs(obs)
                mask = torch.as_tensor(
                    np.ascontiguousarray(np.swapaxes(info["sensor_mask"], 0, 1)), device=self.device
                )
                if state is not None:
                    steps["h"].append(state[0])
                    steps["c"].append(state[1])
                z, state = self.net.body(x, state)
                logits, mean, value = self.net.heads(z, x)
                logits = self._masked(logits, mask)
                sensor, velocity = self.sample(logits, mean)
                logp_d, logp_c, _, _ = hybrid_log_prob(
                    logits, mean, self._log_std(mean), sensor, velocity
                )
                for k, v in (("obs", x), ("mask", mask), ("sensor", sensor),
                             ("velocity", velocity), ("logp_d", logp_d), ("logp_c", logp_c),
                             ("value", value)):  # fmt: skip
                    steps[k].append(v)
                chosen = np.swapaxes(sensor.cpu().numpy(), 0, 1).astype(np.int64)
                action = {
                    "sensor": chosen,
                    "velocity": np.swapaxes(velocity.cpu().numpy(), 0, 1).astype(np.float32),
                }
                aoi_before = sensor_aoi_s(obs, self.scenario)
                obs, reward, _, _, info = env.step(action)
                rewards[t] = self.agent_rewards(reward, aoi_before, chosen, info)
                aoi += info["aoi_mean_s"]
                self.env_steps += 1
        roll = Rollout(
            **{k: torch.stack(v) for k, v in steps.items() if k not in ("h", "c")},
            reward=rewards,
            h=torch.stack(steps["h"]) if steps["h"] else None,
            c=torch.stack(steps["c"]) if steps["c"] else None,
        )
        return roll, aoi / t_len, info

    def agent_rewards(
        self,
        reward: NDArray[np.float64],
        aoi_before: NDArray[np.float64],
        sensor: NDArray[np.int64],
        info: dict[str, Any],
    ) -> NDArray[np.float64]:
        """(A, B) each UAV's reward for this frame (reward_signal)."""
        b = reward.shape[0]
        if self.config.reward_signal == "team":
            return np.broadcast_to(reward[None, :], (self.n_agents, b))
        return own_aoi_credit(aoi_before, sensor, info["outcome"], self.n_sensors)

    def play_round(self, env: UasnetVectorEnv, total_episodes: int) -> list[dict[str, float]]:
        """num_envs episodes at once, then the PPO update; one metrics row per episode."""
        if self.config.log_std_anneal_episodes:
            with torch.no_grad():
                self.log_std.fill_(self.scheduled_log_std())
        roll, aoi, info = self.collect(env)
        stats = self.update(roll)
        seeds = info["episode_seed"]
        rows = [
            {
                "episode": self.episodes_done + w,
                "episode_seed": int(seeds[w]),
                "cost": float(aoi[w]),
                "aoi_mean_s": float(aoi[w]),
                "loss": stats["loss"],
                "entropy": stats["entropy"],
                "updates": self.updates,
            }
            for w in range(env.num_envs)
        ]
        self.episodes_done += env.num_envs
        return rows

    def scheduled_log_std(self) -> float:
        """The log std of log_std_anneal_episodes' schedule after the episodes played."""
        cfg = self.config
        progress = min(1.0, self.episodes_done / cfg.log_std_anneal_episodes)
        return cfg.log_std_init + (cfg.log_std_final - cfg.log_std_init) * progress

    # ----------------------------------------------------------- learning
    def advantages(self, roll: Rollout) -> tuple[torch.Tensor, torch.Tensor]:
        """GAE over the episode (it ends with the rollout: no bootstrap), time-major
        (T, A, B); also the returns the critic learns (scaled when value_norm)."""
        cfg = self.config
        scale = self.returns_scale
        values = roll.value.cpu().numpy().astype(np.float64)
        if cfg.value_norm:
            values = values * scale.sd + scale.mean
        t_len = values.shape[0]
        reward = roll.reward
        adv = np.zeros_like(values)
        last = np.zeros(values.shape[1:])
        for t in reversed(range(t_len)):
            next_value = values[t + 1] if t + 1 < t_len else 0.0
            delta = reward[t] + cfg.gamma * next_value - values[t]
            last = delta + cfg.gamma * cfg.gae_lambda * last
            adv[t] = last
        returns = adv + values
        if cfg.value_norm:
            scale.update(returns)
            returns = (returns - scale.mean) / scale.sd
        as_t = lambda v: torch.as_tensor(v, dtype=torch.float32, device=self.device)  # noqa: E731
        return as_t(adv), as_t(returns)

    def evaluate_chunks(
        self, roll: Rollout, world: torch.Tensor, start: torch.Tensor
    ) -> dict[str, torch.Tensor]:
        """Re-run the network over the chunks (world[k], frames start[k] ..) of every agent,
        the LSTM from the state stored at each chunk's first frame: (L, A, K) values."""
        length = self.sequence_length
        frames = start[None, :] + torch.arange(length, device=self.device)[:, None]  # (L, K)

        def take(x: torch.Tensor) -> torch.Tensor:  # (T, A, B, ...) -> (L, A, K, ...)
            return x[frames, :, world[None, :]].movedim(2, 1)

        state = None
        if roll.h is not None and roll.c is not None:
            state = (
                roll.h[start, :, world].transpose(0, 1),
                roll.c[start, :, world].transpose(0, 1),
            )
        logits, mean, value = (
            v.movedim(1, 0) for v in self.net.unroll(take(roll.obs).movedim(0, 1), state)
        )
        logits = self._masked(logits, take(roll.mask))
        log_std = self.log_std[None, :, None, :].expand(length, mean.shape[1], 1, 2)
        logp_d, logp_c, ent_d, ent_c = hybrid_log_prob(
            logits, mean, log_std, take(roll.sensor), take(roll.velocity)
        )
        return {
            "logp_d": logp_d,
            "logp_c": logp_c,
            "entropy": ent_d + ent_c,
            "value": value,
            "old_d": take(roll.logp_d),
            "old_c": take(roll.logp_c),
            "frames": frames,
        }

    def update(self, roll: Rollout) -> dict[str, float]:
        cfg = self.config
        adv_all, ret_all = self.advantages(roll)
        t_len, _, b = roll.value.shape
        per_world = t_len // self.sequence_length
        worlds = np.repeat(np.arange(b), per_world)
        starts = np.tile(np.arange(per_world) * self.sequence_length, b)
        n_chunks = worlds.size
        losses, entropies = [], []
        for _ in range(cfg.epochs):
            order = self.rng.permutation(n_chunks)
            for mb in np.array_split(order, min(cfg.minibatches, n_chunks)):
                world = torch.as_tensor(worlds[mb], device=self.device)
                start = torch.as_tensor(starts[mb], device=self.device)
                ev = self.evaluate_chunks(roll, world, start)
                frames = ev["frames"]
                adv = adv_all[frames, :, world[None, :]].movedim(2, 1)
                ret = ret_all[frames, :, world[None, :]].movedim(2, 1)
                if cfg.normalize_advantages and adv.numel() > 1:
                    adv = (adv - adv.mean()) / (adv.std() + 1e-8)
                if cfg.joint_ratio:
                    ratios = [(ev["logp_d"] + ev["logp_c"] - ev["old_d"] - ev["old_c"]).exp()]
                else:
                    ratios = [
                        (ev["logp_d"] - ev["old_d"]).exp(),
                        (ev["logp_c"] - ev["old_c"]).exp(),
                    ]
                surrogate = torch.zeros_like(adv)
                for r in ratios:
                    surrogate = surrogate + torch.min(
                        r * adv, r.clamp(1 - cfg.clip, 1 + cfg.clip) * adv
                    )
                value_loss = 0.5 * (ev["value"] - ret) ** 2
                per = -surrogate + cfg.value_coef * value_loss - cfg.entropy_coef * ev["entropy"]
                # each UAV's own mean loss (separate networks: the sum keeps them apart)
                loss = per.mean(dim=(0, 2)).sum() if not cfg.share_parameters else per.mean()
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                if cfg.max_grad_norm > 0:
                    torch.nn.utils.clip_grad_norm_(
                        [*self.net.parameters(), self.log_std], cfg.max_grad_norm
                    )
                self.optimizer.step()
                self.updates += 1
                losses.append(float(per.mean().detach()))
                entropies.append(float(ev["entropy"].mean().detach()))
        return {"loss": float(np.mean(losses)), "entropy": float(np.mean(entropies))}

    # ------------------------------------------------------- checkpoints
    def state_dict(self, include_replay: bool) -> dict[str, Any]:
        return {
            "net": self.net.state_dict(),
            "log_std": self.log_std.detach().clone(),
            "optimizer": self.optimizer.state_dict(),
            "rng": json.dumps(self.rng.bit_generator.state),
            "torch_rng": torch.get_rng_state(),
            "returns_scale": [
                self.returns_scale.mean,
                self.returns_scale.var,
                self.returns_scale.count,
            ],
            "episodes_done": self.episodes_done,
            "env_steps": self.env_steps,
            "updates": self.updates,
        }

    def load_state_dict(self, state: dict[str, Any]) -> None:
        self.net.load_state_dict(state["net"])
        with torch.no_grad():
            self.log_std.copy_(state["log_std"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.rng.bit_generator.state = json.loads(state["rng"])
        torch.set_rng_state(state["torch_rng"])
        mean, var, count = (float(v) for v in state["returns_scale"])
        self.returns_scale.mean, self.returns_scale.var, self.returns_scale.count = mean, var, count
        self.episodes_done = int(state["episodes_done"])
        self.env_steps = int(state["env_steps"])
        self.updates = int(state["updates"])

    def replay_fits_checkpoint(self) -> bool:
        return False  # on-policy: nothing to keep between rounds


class HppoGreedyModule(torch.nn.Module):
    """The deterministic policy of an HppoLearner as a standalone graph, what `uasnet export`
    writes: (obs [N, F], uav_index [N], state_in [N, 2H] with the LSTM) -> sensor_logits
    [N, J + 1] (the unreachable sensors at -1e9), velocity_ne_m_s [N, 2] (the Gaussian's
    mean, its norm capped at v_max as the env caps it) [, state_out [N, 2H]]. Every UAV's
    network runs on every row and each row keeps its own UAV's outputs."""

    def __init__(self, learner: HppoLearner) -> None:
        super().__init__()
        self.n_agents = learner.n_agents
        self.n_sensors = learner.n_sensors
        self.lstm_size = learner.config.lstm_size if learner.config.lstm else 0
        self.v_max_m_s = float(learner.scenario.fleet.limits.v_max_m_s)
        self.net = copy.deepcopy(learner.net).cpu().eval()
        self.net.set_batching("matmul")
        for p in self.net.parameters():
            p.requires_grad_(False)
        self.register_buffer("input_mask", learner.input_mask.detach().clone().cpu())

    def forward(self, obs: torch.Tensor, uav_index: torch.Tensor, *state_in: torch.Tensor) -> Any:
        x = (obs * self.get_buffer("input_mask")).unsqueeze(0).expand(self.n_agents, -1, -1)
        agents = torch.arange(self.n_agents, device=obs.device)
        own = (uav_index[:, None] == agents[None, :]).to(obs.dtype).transpose(0, 1)[..., None]
        state = None
        if self.lstm_size:
            h, c = torch.split(state_in[0], self.lstm_size, dim=-1)
            state = (h.unsqueeze(0).expand(self.n_agents, -1, -1),
                     c.unsqueeze(0).expand(self.n_agents, -1, -1))  # fmt: skip
        z, new_state = self.net.body(x, state)
        logits, mean, _ = self.net.heads(z, x)
        logits = (own * logits).sum(dim=0)
        mean = (own * mean).sum(dim=0)
        in_range = obs[:, OWN_FEATURES : OWN_FEATURES + self.n_sensors]
        reachable = torch.cat([in_range, torch.ones_like(in_range[:, :1])], dim=1) > 0.5
        logits = torch.where(reachable, logits, torch.full_like(logits, MASKED_LOGIT))
        norm = torch.sqrt((mean**2).sum(dim=-1, keepdim=True))
        velocity = mean / torch.clamp(norm, min=1.0) * self.v_max_m_s
        if new_state is None:
            return logits, velocity
        state_out = torch.cat([(own * new_state[0]).sum(0), (own * new_state[1]).sum(0)], dim=-1)
        return logits, velocity, state_out
