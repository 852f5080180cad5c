"""Writing a trained policy as a uasnet-policy/1 ONNX file (policies.runtime.onnx_policy),
and the same graph as an in-process torch Policy (what the export is checked against)."""

from __future__ import annotations

import io
import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import onnx
import torch
from numpy.typing import NDArray

from policies.runtime.features import encode, feature_size
from policies.runtime.onnx_policy import OUTPUTS, decode_outputs, format_metadata
from scenarios.files import atomic_path
from scenarios.schema import Scenario
from sitl.model.interface import Action, Observation

ONNX_OPSET = 17


def policy_metadata(
    scenario: Scenario, algorithm: str, trained_frames: int, extra: dict[str, str] | None = None
) -> dict[str, str]:
    return format_metadata(scenario, algorithm, trained_frames=str(trained_frames), **(extra or {}))


def write_onnx(
    module: torch.nn.Module,
    scenario: Scenario,
    metadata: dict[str, str],
    out: str | Path,
    state_width: int = 0,
) -> Path:
    """Export `module` (obs [N, F] float32, uav_index [N] int64 [, state_in [N, state_width]])
    -> the problem's outputs [, state_out], with `metadata`, atomically to `out`."""
    f = feature_size(scenario.sensors.count)
    names = list(OUTPUTS[scenario.problem]) + (["state_out"] if state_width else [])
    inputs = ["obs", "uav_index"] + (["state_in"] if state_width else [])
    example: tuple[torch.Tensor, ...] = (torch.zeros(2, f), torch.zeros(2, dtype=torch.int64))
    if state_width:
        example = (*example, torch.zeros(2, state_width))
    buf = io.BytesIO()
    module = module.eval()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the TorchScript exporter's deprecation notice
        torch.onnx.export(
            module,
            example,
            buf,  # type: ignore[arg-type]  # a file object works (documented), the hint says path
            dynamo=False,
            input_names=inputs,
            output_names=names,
            dynamic_axes={n: {0: "n"} for n in [*inputs, *names]},
            opset_version=ONNX_OPSET,
        )
    model = onnx.load_from_string(buf.getvalue())
    del model.metadata_props[:]
    for key, value in metadata.items():
        entry = model.metadata_props.add()
        entry.key, entry.value = key, value
    onnx.checker.check_model(model)
    out = Path(out)
    with atomic_path(out) as tmp:
        onnx.save(model, str(tmp))
    return out


class TorchGreedyPolicy:
    """A greedy policy graph (obs, uav_index [, state]) -> logits [, state], run in-process
    with torch: the same decisions as its exported file under OnnxPolicy (the recurrent state
    carried from frame to frame, zeros after every reset, as OnnxPolicy does)."""

    def __init__(
        self, module: torch.nn.Module, scenario: Scenario, name: str, state_width: int = 0
    ) -> None:
        self.module = module.eval()
        self.scenario = scenario
        self.problem = scenario.problem
        self.name = name
        self.state_width = state_width
        self._state: torch.Tensor | None = None

    def reset(self, seed: int | Sequence[int]) -> None:
        self._state = None

    def act(self, obs: Observation) -> Action:
        return decode_outputs(self.scenario, self.raw_outputs(obs), obs.batch_shape)

    def raw_outputs(self, obs: Observation) -> dict[str, NDArray[np.float32]]:
        """The graph's outputs for `obs` by name (one row per UAV), the state carried on."""
        x = encode(obs, self.scenario).reshape(-1, feature_size(obs.n_sensors))
        idx = np.asarray(obs.uav_index, dtype=np.int64).reshape(-1)
        args = [torch.from_numpy(x), torch.from_numpy(idx)]
        if self.state_width:
            if self._state is None or self._state.shape[0] != x.shape[0]:
                self._state = torch.zeros(x.shape[0], self.state_width)
            args.append(self._state)
        with torch.no_grad():
            out = self.module(*args)
        if self.state_width:
            *out, self._state = out
        names = OUTPUTS[self.scenario.problem]
        return {n: o.numpy() for n, o in zip(names, out, strict=True)}
