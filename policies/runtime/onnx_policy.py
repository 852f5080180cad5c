"""Exported policies: an ONNX file run with onnxruntime on the companion (no torch here).

The file format "uasnet-policy/1", which the learners' exporters write:

- metadata (ONNX `metadata_props`): `uasnet_format` = "uasnet-policy/1"; `problem`
  ("packet_loss" or "aoi"); `n_sensors` (J); `features` (the observation encoding,
  policies.runtime.features, e.g. "uasnet-obs/1") and `feature_size` (F); packet-loss
  policies also `max_modulation` (M) and `speed_levels_m_s` (a JSON list, L levels);
  optional and only reported: `algorithm`, `scenario`, `n_uavs`, `trained_frames`.
- input `obs`: float32 [N, F], one row per UAV (policies.runtime.features.encode);
  optional input `uav_index` int64 [N], the row's UAV (Observation.uav_index), for policies
  with a network per UAV or a UAV id input (such a file must name `n_uavs`, and flies only a
  fleet of that size); optional recurrent state: input `state_in` float32 [N, H] and output
  `state_out` of the same shape (zeros at every reset; MF-HPPO's LSTM state, both halves
  concatenated).
- outputs, greedy (argmax) at run time:
  packet loss: `sensor_logits` [N, J + 1] (column J: schedule nobody),
  `modulation_logits` [N, M] (column m: phi = m + 1), `speed_logits` [N, L];
  AoI: `sensor_logits` [N, J + 1] and `velocity_ne_m_s` [N, 2] (the mean of the motion
  head, m/s; the vehicle's limits clip it).

Everything is checked when the file is loaded, against the scenario it is to fly: a file
for another scenario (sensor count, problem, modulations, speed levels) or another encoding
is refused with a PolicyError naming the file, the field, what it holds and what was
expected.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from policies.runtime.features import FEATURES_VERSION, encode, feature_size
from policies.runtime.protocol import PolicyError
from scenarios.schema import Problem, Scenario
from sitl.model.interface import NO_SENSOR, Action, Observation

FORMAT = "uasnet-policy/1"
OUTPUTS = {
    Problem.PACKET_LOSS: ("sensor_logits", "modulation_logits", "speed_logits"),
    Problem.AOI: ("sensor_logits", "velocity_ne_m_s"),
}


def format_metadata(scenario: Scenario, algorithm: str, **extra: str) -> dict[str, str]:
    """The metadata of a uasnet-policy/1 file for `scenario` (plus `extra` fields)."""
    meta = {
        "uasnet_format": FORMAT,
        "algorithm": algorithm,
        "scenario": scenario.name,
        "problem": scenario.problem.value,
        "n_sensors": str(scenario.sensors.count),
        "n_uavs": str(scenario.fleet.count),
        "features": FEATURES_VERSION,
        "feature_size": str(feature_size(scenario.sensors.count)),
    }
    if scenario.problem is Problem.PACKET_LOSS:
        meta["max_modulation"] = str(scenario.channel.max_modulation)
        meta["speed_levels_m_s"] = json.dumps([float(v) for v in scenario.fleet.speed_levels_m_s])
    meta.update(extra)
    return meta


def decode_outputs(scenario: Scenario, outputs: dict[str, Any], shape: tuple[int, ...]) -> Action:
    """The greedy Action of a policy's outputs (the names of OUTPUTS, one row per UAV) for
    an observation of leading shape `shape`."""
    j = scenario.sensors.count
    pick = np.argmax(outputs["sensor_logits"], axis=-1)
    sensor = np.where(pick >= j, NO_SENSOR, pick).reshape(shape)
    if scenario.problem is Problem.PACKET_LOSS:
        levels = np.asarray(scenario.fleet.speed_levels_m_s, dtype=np.float64)
        phi = (np.argmax(outputs["modulation_logits"], axis=-1) + 1).reshape(shape)
        speed = levels[np.argmax(outputs["speed_logits"], axis=-1)].reshape(shape)
        return Action.packet_loss(sensor, phi, speed)
    vel = np.asarray(outputs["velocity_ne_m_s"], dtype=np.float64).reshape(*shape, 2)
    return Action.aoi(sensor, vel, scenario.aoi_modulation)


class OnnxPolicy:
    """A policy from an exported ONNX file (format above), for one scenario."""

    def __init__(self, path: str | Path, scenario: Scenario) -> None:
        self.path = Path(path)
        self.scenario = scenario
        self.problem = scenario.problem
        where = str(self.path)
        if not self.path.is_file():
            raise PolicyError(f"policy file {where} does not exist")
        try:
            import onnxruntime as ort
        except ImportError as exc:  # pragma: no cover - a dependency of the package
            raise PolicyError(f"policy file {where}: onnxruntime is not installed") from exc
        options = ort.SessionOptions()
        options.intra_op_num_threads = 1  # one decision per frame: threads only add latency
        options.inter_op_num_threads = 1
        options.log_severity_level = 3
        try:
            self.session = ort.InferenceSession(
                where, sess_options=options, providers=["CPUExecutionProvider"]
            )
        except Exception as exc:  # onnxruntime raises its own error types for a bad file
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            raise PolicyError(f"policy file {where} is not a usable ONNX model: {first}") from exc
        self.meta: dict[str, str] = dict(self.session.get_modelmeta().custom_metadata_map)
        self.name = f"{self.meta.get('algorithm', 'onnx')}:{self.path.name}"
        self._check_metadata()
        self._check_io()
        self._state: np.ndarray | None = None

    # ------------------------------------------------------------ checks
    def _field(self, key: str) -> str:
        if key not in self.meta:
            raise PolicyError(
                f"policy file {self.path}: metadata field {key!r} is missing (expected a "
                f"{FORMAT} export; found fields: {', '.join(sorted(self.meta)) or 'none'})"
            )
        return self.meta[key]

    def _int_field(self, key: str) -> int:
        text = self._field(key)
        try:
            return int(text)
        except ValueError:
            raise PolicyError(
                f"policy file {self.path}: metadata field {key!r} must be an integer, got {text!r}"
            ) from None

    def _mismatch(self, what: str, file_value: object, expected: object) -> PolicyError:
        made_for = self.meta.get("scenario")
        origin = f" (exported for scenario {made_for!r})" if made_for else ""
        return PolicyError(
            f"policy file {self.path}{origin} does not fit scenario {self.scenario.name!r}: "
            f"{what} is {file_value} in the file, {expected} in the scenario"
        )

    def _check_metadata(self) -> None:
        sc = self.scenario
        fmt = self._field("uasnet_format")
        if fmt != FORMAT:
            raise PolicyError(
                f"policy file {self.path}: format {fmt!r}, this version reads {FORMAT!r}"
            )
        problem = self._field("problem")
        if problem != sc.problem.value:
            raise self._mismatch("the problem", repr(problem), repr(sc.problem.value))
        j = self._int_field("n_sensors")
        if j != sc.sensors.count:
            raise self._mismatch("the number of sensors", j, sc.sensors.count)
        features = self._field("features")
        if features != FEATURES_VERSION:
            raise PolicyError(
                f"policy file {self.path}: observation encoding {features!r}, this version "
                f"encodes {FEATURES_VERSION!r}"
            )
        f = self._int_field("feature_size")
        if f != feature_size(j):
            raise PolicyError(
                f"policy file {self.path}: feature_size {f}, but {FEATURES_VERSION} with {j} "
                f"sensors has {feature_size(j)}"
            )
        if sc.problem is Problem.PACKET_LOSS:
            m = self._int_field("max_modulation")
            if m != sc.channel.max_modulation:
                raise self._mismatch("the number of modulations", m, sc.channel.max_modulation)
            try:
                levels = [float(v) for v in json.loads(self._field("speed_levels_m_s"))]
            except (ValueError, TypeError):
                raise PolicyError(
                    f"policy file {self.path}: metadata field 'speed_levels_m_s' must be a JSON "
                    f"list of speeds, got {self.meta['speed_levels_m_s']!r}"
                ) from None
            want = [float(v) for v in sc.fleet.speed_levels_m_s]
            if len(levels) != len(want) or not np.allclose(levels, want):
                raise self._mismatch("the speed levels (m/s)", levels, want)

    def _check_io(self) -> None:
        j = int(self.meta["n_sensors"])
        inputs = {i.name: i for i in self.session.get_inputs()}
        outputs = {o.name: o for o in self.session.get_outputs()}
        if "obs" not in inputs:
            raise PolicyError(
                f"policy file {self.path}: no input named 'obs' (inputs: {', '.join(inputs)})"
            )
        self.recurrent = "state_in" in inputs
        self.per_uav = "uav_index" in inputs
        if self.per_uav:
            n = self._int_field("n_uavs")
            if n != self.scenario.fleet.count:
                raise self._mismatch(
                    "the number of UAVs (its networks are per UAV)", n, self.scenario.fleet.count
                )
        extra = set(inputs) - {"obs", "state_in", "uav_index"}
        if extra:
            raise PolicyError(f"policy file {self.path}: unexpected inputs {sorted(extra)}")
        if self.recurrent and "state_out" not in outputs:
            raise PolicyError(f"policy file {self.path}: input 'state_in' without 'state_out'")
        want_width = {"obs": feature_size(j)}
        if self.recurrent:
            h = inputs["state_in"].shape[-1]
            if not isinstance(h, int):
                raise PolicyError(f"policy file {self.path}: 'state_in' needs a fixed width")
            self.state_width = h
        names = OUTPUTS[self.scenario.problem]
        missing = [n for n in names if n not in outputs]
        if missing:
            raise PolicyError(
                f"policy file {self.path}: outputs {missing} missing for the "
                f"{self.scenario.problem.value} problem (outputs: {', '.join(outputs)})"
            )
        widths = {"sensor_logits": j + 1}
        if self.scenario.problem is Problem.PACKET_LOSS:
            widths["modulation_logits"] = self.scenario.channel.max_modulation
            widths["speed_logits"] = len(self.scenario.fleet.speed_levels_m_s)
        else:
            widths["velocity_ne_m_s"] = 2
        for name, width in [*want_width.items(), *widths.items()]:
            node = inputs.get(name) or outputs[name]
            got = node.shape[-1] if node.shape else None
            if isinstance(got, int) and got != width:
                raise PolicyError(
                    f"policy file {self.path}: {name!r} has width {got}, expected {width}"
                )
        self.output_names = [*names, *(["state_out"] if self.recurrent else [])]

    # ----------------------------------------------------------- running
    def reset(self, seed: int | Sequence[int]) -> None:
        self._state = None

    def act(self, obs: Observation) -> Action:
        shape = obs.batch_shape
        x = encode(obs, self.scenario).reshape(-1, feature_size(obs.n_sensors))
        feeds: dict[str, Any] = {"obs": x}
        if self.per_uav:
            feeds["uav_index"] = np.asarray(obs.uav_index, dtype=np.int64).reshape(-1)
        if self.recurrent:
            if self._state is None or self._state.shape[0] != x.shape[0]:
                self._state = np.zeros((x.shape[0], self.state_width), dtype=np.float32)
            feeds["state_in"] = self._state
        out = dict(zip(self.output_names, self.session.run(self.output_names, feeds), strict=True))
        for name, value in out.items():
            if not np.all(np.isfinite(value)):
                raise PolicyError(f"policy file {self.path}: output {name!r} is not finite")
        if self.recurrent:
            self._state = np.asarray(out["state_out"], dtype=np.float32)
        return decode_outputs(self.scenario, out, shape)
