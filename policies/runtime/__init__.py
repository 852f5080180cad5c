"""What a companion computer needs to run a policy, and nothing that needs torch:

- `protocol`: the Policy interface and PolicyError;
- `loader`: policies by name (heuristics) or file (`load_policy`, `scenario_policy`);
- `features`: the uasnet-obs/1 observation encoding of exported policies;
- `onnx_policy`: exported policy files (uasnet-policy/1) run by onnxruntime.

The agent interface itself (Observation, Action) is the world model's: sitl.model.interface.
"""
