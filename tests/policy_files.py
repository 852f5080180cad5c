"""Small exported policies for the tests, built with onnx's helper (no torch): linear heads on
the policies.runtime.features encoding, in the uasnet-policy/1 format, with the numpy
reference of what they compute."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import onnx
from onnx import TensorProto, helper, numpy_helper

from policies.runtime.features import encode, feature_size
from policies.runtime.onnx_policy import format_metadata
from scenarios.schema import Problem, Scenario
from sitl.model.interface import Observation

ONNX_IR_VERSION = 9  # what every onnxruntime >= 1.15 reads
OPSET = 17


@dataclass
class LinearPolicyFile:
    path: Path
    weights: dict[str, tuple[np.ndarray, np.ndarray]]
    """head name -> (W (F, width), b (width,)), float32 (the sensor head without the recurrent
    part)."""
    state_width: int = 0

    def logits(self, obs: Observation, scenario: Scenario) -> dict[str, np.ndarray]:
        x = encode(obs, scenario).reshape(-1, feature_size(obs.n_sensors))
        return {name: x @ w + b for name, (w, b) in self.weights.items()}


def metadata(scenario: Scenario, **overrides: Any) -> dict[str, str]:
    meta = format_metadata(scenario, "test_linear")
    meta.update({k: str(v) for k, v in overrides.items() if v is not None})
    for k in [k for k, v in overrides.items() if v is None]:
        meta.pop(k, None)
    return meta


def write_linear_policy(
    path: Path,
    scenario: Scenario,
    seed: int = 0,
    recurrent: int = 0,
    **meta_overrides: Any,
) -> LinearPolicyFile:
    """A linear policy for `scenario` (heads from its problem); `recurrent=H` adds a state
    input/output of width H (state_out = tanh(obs Wx + state_in Wh), added to the sensor
    head through Wo). meta_overrides change (or, with None, remove) metadata fields."""
    rng = np.random.default_rng(seed)
    j = scenario.sensors.count
    f = feature_size(j)
    widths = {"sensor_logits": j + 1}
    if scenario.problem is Problem.PACKET_LOSS:
        widths["modulation_logits"] = scenario.channel.max_modulation
        widths["speed_logits"] = len(scenario.fleet.speed_levels_m_s)
    else:
        widths["velocity_ne_m_s"] = 2
    weights = {
        name: (
            rng.normal(0.0, 1.0, (f, w)).astype(np.float32),
            rng.normal(0.0, 0.1, w).astype(np.float32),
        )
        for name, w in widths.items()
    }
    inits, nodes = [], []
    inputs = [helper.make_tensor_value_info("obs", TensorProto.FLOAT, ["N", f])]
    outputs = []
    for name, (w, b) in weights.items():
        inits += [numpy_helper.from_array(w, f"{name}_W"), numpy_helper.from_array(b, f"{name}_b")]
        raw = name if not (recurrent and name == "sensor_logits") else "sensor_linear"
        nodes += [
            helper.make_node("MatMul", ["obs", f"{name}_W"], [f"{name}_xw"]),
            helper.make_node("Add", [f"{name}_xw", f"{name}_b"], [raw]),
        ]
        outputs.append(helper.make_tensor_value_info(name, TensorProto.FLOAT, ["N", widths[name]]))
    if recurrent:
        h = recurrent
        wx = rng.normal(0.0, 0.3, (f, h)).astype(np.float32)
        wh = rng.normal(0.0, 0.3, (h, h)).astype(np.float32)
        wo = rng.normal(0.0, 1.0, (h, j + 1)).astype(np.float32)
        inits += [numpy_helper.from_array(a, n) for a, n in ((wx, "Wx"), (wh, "Wh"), (wo, "Wo"))]
        inputs.append(helper.make_tensor_value_info("state_in", TensorProto.FLOAT, ["N", h]))
        nodes += [
            helper.make_node("MatMul", ["obs", "Wx"], ["sx"]),
            helper.make_node("MatMul", ["state_in", "Wh"], ["sh"]),
            helper.make_node("Add", ["sx", "sh"], ["spre"]),
            helper.make_node("Tanh", ["spre"], ["state_out"]),
            helper.make_node("MatMul", ["state_out", "Wo"], ["so"]),
            helper.make_node("Add", ["sensor_linear", "so"], ["sensor_logits"]),
        ]
        outputs.append(helper.make_tensor_value_info("state_out", TensorProto.FLOAT, ["N", h]))
    graph = helper.make_graph(nodes, "uasnet_test_policy", inputs, outputs, inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)])
    model.ir_version = ONNX_IR_VERSION
    helper.set_model_props(model, metadata(scenario, **meta_overrides))
    onnx.checker.check_model(model)
    onnx.save(model, str(path))
    return LinearPolicyFile(path, weights, recurrent)
